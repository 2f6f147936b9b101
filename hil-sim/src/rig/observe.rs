//! What the rig sees of the controller each period: its state changes and the drives', the
//! time to zero torque, the route's milestones, and the log row.

use super::{ControllerView, Rig};
use crate::arrival::ArrivalTally;
use crate::course::Course;
use crate::error::ScenarioError;
use crate::log::Row;
use crate::nodes::{RouteStream, SimDrive};
use crate::report::What;
use can_protocol::ControllerState;
use controller_core::route::Progress;

impl Rig<'_> {
    /// What the controller did this period: state changes, the tracking start (which arms the
    /// injected faults), the time to zero torque, and the log row.
    pub fn observe(
        &mut self,
        c: &ControllerView,
        mut on_tick: impl FnMut(u64),
    ) -> Result<(), ScenarioError> {
        let t_sim = self.t_sim();
        if let Some(tau) = c.commanded {
            self.last_command = tau;
        }
        self.last_cause = c.cause;
        if c.state != self.last_state {
            self.controller_changed(c, t_sim);
        }
        let t = self.tracking_t();
        self.drive_changes(t);
        if let (Some(f0), Some(tt)) = (self.first_fault, t) {
            if self.zero_at.is_none() && self.drives.iter().all(|n| n.torque().setpoint_nm == 0.0) {
                self.zero_at = Some(tt);
                self.event(
                    t,
                    What::TorqueZero {
                        after_fault_s: tt - f0,
                    },
                );
            }
        }
        if let (Some(tt), Some(Progress::Underrun), false) = (t, c.route, self.underrun_seen) {
            self.underrun_seen = true;
            self.event(t, What::RouteUnderrun);
            let decel =
                controller_core::route::underrun_decel(&self.sc.controller_config()?.commands);
            self.record.arm_stop(&self.sc.vehicle, tt, f64::from(decel));
        }
        if let Some(tt) = t {
            let row = self.row(tt, c)?;
            if c.state == ControllerState::Arrived && self.arrival.is_none() {
                let goal = self.course.as_ref().and_then(Course::goal);
                self.arrival = goal
                    .map(|g| ArrivalTally::new(g.map(f64::from), f64::from(self.sc.vehicle.d), tt));
            }
            if let Some(a) = &mut self.arrival {
                a.push(&row);
            }
            if let Some(tally) = &mut self.teleop {
                tally.push(&row);
            }
            self.record.row(row);
            on_tick(self.record.rows());
        }
        Ok(())
    }

    /// The controller's state changed this period (at `t_sim`, s since power-up): the
    /// tracking start arms the injected faults, velocity mode's stop is measured, an event.
    fn controller_changed(&mut self, c: &ControllerView, t_sim: f64) {
        if c.state == ControllerState::Tracking && self.tracking_start.is_none() {
            self.tracking_start = Some(self.k);
            self.record.tracking_starts(self.t_sim());
            self.arm_faults(t_sim);
        }
        // velocity mode's stop (its deadman after a silence), measured from the node's
        // stop at the brake's deceleration
        let tt = self.tracking_t();
        if let (Some(tally), Some(tt), ControllerState::Tracking) =
            (&mut self.teleop, tt, self.last_state)
        {
            tally.stopped(tt);
            let decel = f64::from(self.sc.app_config().brake.decel_mps2);
            self.record.arm_stop(&self.sc.vehicle, tt, decel);
        }
        let what = What::Controller {
            from: self.last_state,
            to: c.state,
            cause: c.cause,
        };
        self.event(self.tracking_t(), what);
        self.last_state = c.state;
    }

    /// Each drive whose state or fault changed this period, as an event at tracking time `t`.
    fn drive_changes(&mut self, t: Option<f64>) {
        for k in 0..self.drives.len() {
            let (node, before) = (&self.drives[k], self.drive_states[k]);
            let (state, fault) = node.status();
            if (state, fault) != before {
                let what = What::Drive {
                    drive: node.drive(),
                    from: before.0,
                    to: state,
                    fault,
                };
                self.drive_states[k] = (state, fault);
                self.event(t, what);
            }
        }
    }

    /// The reference of this tracking period: the node's time along its path (the ticks
    /// since tracking started), or its cursor on the route's segments streamed so far.
    fn reference(&mut self) -> Result<controller_core::trajectory::Reference, ScenarioError> {
        let available = self
            .host
            .route
            .as_ref()
            .map_or(usize::MAX, RouteStream::taken);
        let course = match &mut self.course {
            Some(c) => c,
            None => self
                .course
                .insert(Course::of(self.sc, self.period as f32, available)?),
        };
        Ok(course.next(self.sc.vehicle.d, available).1)
    }

    fn row(&mut self, tt: f64, c: &ControllerView) -> Result<Row, ScenarioError> {
        let s = self.plant.state;
        let r = self.reference()?;
        let omega_m = self.drives.each_ref().map(SimDrive::last_speed_radps);
        let mut row = Row::of(tt, &s, &r, self.last_command, omega_m);
        // (holding its goal, the node steps no controller: a good period too)
        row.step_ok = c.state == ControllerState::Arrived
            || (!c.steps_visible && c.state == ControllerState::Tracking && c.commanded.is_some());
        if let Some((m, diag, e_a_int)) = c.step {
            row.measured = m.state;
            row.step = Some(*diag);
            row.e_a_int = e_a_int;
            row.step_ok = true;
        }
        Ok(row)
    }

    /// The route stream's milestones, as events.
    pub(super) fn route_events(&mut self) {
        let Some(r) = &self.host.route else { return };
        let (taken, failed) = (r.taken() as u32, r.failed);
        let (committed, done) = (r.committed(), r.done());
        let t = self.tracking_t();
        if !self.route_said.0 && committed {
            self.route_said.0 = true;
            self.event(t, What::RouteCommitted { segments: taken });
        }
        if self.route_said.1 {
            return;
        }
        if done {
            self.route_said.1 = true;
            self.event(t, What::RouteStreamed { segments: taken });
        } else if let Some(e) = failed {
            self.route_said.1 = true;
            let (object, segment, abort_code) = match e {
                firmware::stream::StreamError::Refused {
                    object,
                    segment,
                    code,
                } => (object, segment, Some(code.code())),
                firmware::stream::StreamError::Unexpected { object, .. }
                | firmware::stream::StreamError::Unanswered { object } => (object, None, None),
            };
            let what = What::RouteStreamFailed {
                object,
                segment,
                abort_code,
            };
            self.event(t, what);
        }
    }
}
