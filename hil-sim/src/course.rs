//! What the robot is to follow, period by period: a preset's closed-form path on its clock, or
//! a planned route (`route-planner`) through the node's own cursor (`controller_core::route`),
//! its buffer filled with the segments a host has streamed so far. One source of the
//! reference for the direct transport (whose host streams all at once) and for the logs of
//! the bus transports (the node's segments, as its host counted them taken); or a go-to-pose
//! mission's goal at rest.

use controller_core::kinematic::{ramp_toward, setpoint_ramp, CommandLimits};
use controller_core::route::{Checker, Cursor, Route, RouteLimits, Segment, SegmentError};
use controller_core::trajectory::{reference, Path, PathClock, Reference};
use firmware::mission::ROUTE_CAPACITY;

use crate::error::ScenarioError;
use crate::scenario::Scenario;

/// The reference source of a run.
pub enum Course {
    /// A closed-form path on its clock (whole periods, reduced by the path's period).
    Path { path: Path, clock: PathClock },
    /// A route through the node's cursor, and the measurement's time: periods driven.
    Route {
        feed: Feed,
        cursor: Cursor,
        ticks: u64,
        dt: f32,
    },
    /// A goal pose at rest (a go-to-pose mission: the bus transports only).
    Goal(Reference),
    /// Velocity mode's script (the bus transports only).
    Velocity(Box<Ramp>),
}

/// Velocity mode's script through the command limits, and the COG pose it integrates to.
pub struct Ramp {
    script: crate::scenario::Teleop,
    silent_at_s: Option<f64>,
    limits: CommandLimits,
    /// The ramped command [v, w] and the COG pose [x, y, theta].
    eta: [f32; 2],
    cog: [f64; 3],
    ticks: u64,
    dt: f32,
}

impl Ramp {
    fn next(&mut self, d: f32) -> (f32, Reference) {
        let t = self.ticks as f64 * f64::from(self.dt);
        self.ticks += 1;
        // what the node holds: the last set-point sent (none before the first, or after the
        // host fell silent: the last one, until the deadman)
        let heard = self
            .silent_at_s
            .map_or(t, |at| t.min(at - f64::from(self.dt)));
        let sp = self
            .script
            .at(heard)
            .map_or([0.0; 2], |s| [s.v_mps as f32, s.w_radps as f32]);
        let eta = ramp_toward(&self.limits, sp, self.eta, self.dt);
        let rate = [0, 1].map(|k| (eta[k] - self.eta[k]) / self.dt);
        self.eta = eta;
        let [x, y, theta] = &mut self.cog;
        let dt = f64::from(self.dt);
        *x += f64::from(eta[0]) * theta.cos() * dt;
        *y += f64::from(eta[0]) * theta.sin() * dt;
        *theta += f64::from(eta[1]) * dt;
        let cog = self.cog.map(|v| v as f32);
        let mut r = Reference::at_rest(cog, d);
        (r.v_d, r.w_d, r.v_d_dot, r.w_d_dot) = (eta[0], eta[1], rate[0], rate[1]);
        (t as f32, r)
    }
}

/// A route's segments, and the buffer of the node's capacity they stream through.
pub struct Feed {
    segments: Vec<Segment>,
    next: usize,
    checker: Checker,
    limits: RouteLimits,
    held: Box<Route<ROUTE_CAPACITY>>,
}

impl Feed {
    /// The buffer filled with the segments not yet taken, of the first `available`, as far as
    /// it has room.
    fn fill(&mut self, available: usize) -> Result<(), SegmentError> {
        while self.held.free() > 0 && self.next < available {
            let Some(seg) = self.segments.get(self.next) else {
                break;
            };
            self.checker.append(seg, &self.limits, &mut self.held)?;
            self.next += 1;
        }
        Ok(())
    }
}

impl Course {
    /// `sc`'s route if it has one (its first `available` segments held), else its trajectory,
    /// stepped by `dt` (s) each period.
    pub fn of(sc: &Scenario, dt: f32, available: usize) -> Result<Self, ScenarioError> {
        if let Some(script) = &sc.teleop {
            let [x, y, theta] = sc.initial.pose();
            let d = f64::from(sc.vehicle.d);
            return Ok(Course::Velocity(Box::new(Ramp {
                script: script.clone(),
                silent_at_s: sc.faults.host_silent.map(|a| a.at_s),
                limits: setpoint_ramp(&sc.controller_config()?.commands),
                eta: [0.0; 2],
                cog: [x - d * theta.cos(), y - d * theta.sin(), theta],
                ticks: 0,
                dt,
            })));
        }
        if let Some(g) = sc.goal {
            let [x, y, theta] = g.pose().map(|v| v as f32);
            return Ok(Course::Goal(Reference::at_rest(
                [x, y, theta],
                sc.vehicle.d,
            )));
        }
        let Some(route) = &sc.route else {
            return Ok(Course::Path {
                path: sc.trajectory,
                clock: PathClock::new(&sc.trajectory, dt),
            });
        };
        let mut feed = Feed {
            segments: route.segments.clone(),
            next: 0,
            checker: Checker::new(),
            limits: sc.route_limits()?,
            held: Box::new(Route::new()),
        };
        feed.fill(available)
            .map_err(|e| ScenarioError(format!("{}: {e}", route.file)))?;
        let a_stop = controller_core::route::underrun_decel(&sc.controller_config()?.commands);
        let cursor = Cursor::start(&feed.held, a_stop, dt)
            .ok_or_else(|| ScenarioError(format!("{}: no segment", route.file)))?;
        Ok(Course::Route {
            feed,
            cursor,
            ticks: 0,
            dt,
        })
    }

    /// This period's measurement time (s: along the path's period, or since the route's
    /// start) and reference for a vehicle whose COM is `d` (m) ahead of its COG, with the
    /// route's first `available` segments streamed; then one period on.
    pub fn next(&mut self, d: f32, available: usize) -> (f32, Reference) {
        match self {
            Course::Path { path, clock } => {
                let t = clock.t();
                clock.advance();
                (t, reference(path, d, t))
            }
            Course::Route {
                feed,
                cursor,
                ticks,
                dt,
            } => {
                // the whole route passed these checks when it was planned, so a refusal only
                // ends the feed
                let _ = feed.fill(available);
                let t = *ticks as f32 * *dt;
                *ticks += 1;
                (t, cursor.next(&mut feed.held, d))
            }
            Course::Goal(r) => (0.0, *r),
            Course::Velocity(ramp) => ramp.next(d),
        }
    }

    /// The goal COG pose [x, y, theta] it ends on: a go-to-pose mission's, or a route's once
    /// its cursor has ended on the goal's approach.
    pub fn goal(&self) -> Option<[f32; 3]> {
        match self {
            Course::Path { .. } | Course::Velocity(_) => None,
            Course::Route { cursor, .. } => cursor.goal(),
            Course::Goal(r) => Some([r.q_cd[0], r.q_cd[1], r.q_d[2]]),
        }
    }

    /// Whether a route's cursor has ended (where the node's posture law, or its stop, takes
    /// over: the direct transport has neither).
    pub fn ended(&self) -> bool {
        matches!(self, Course::Route { cursor, .. } if cursor.progress() == controller_core::route::Progress::Ended)
    }
}
