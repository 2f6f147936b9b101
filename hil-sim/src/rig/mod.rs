//! The robot on a CAN bus. `Rig` is the simulated side that the bus transports share
//! (`transport::memory` in one process, `transport::socketcan` against a controller node on a
//! real bus): the world, the emulated drives, pose sensor and host, the injected faults, the
//! log and the report. Each period: `send`, then `receive` every frame seen, then `observe`
//! the controller, then `advance`.

use can_protocol::spec::id;
use can_protocol::{CanFrame, ControllerState, Drive, DriveFault, RxStats};
use controller_core::route::Progress;
use controller_core::{Diagnostics, Measurement};
use embedded_can::{Frame, Id};

use crate::arrival::ArrivalTally;
use crate::course::Course;
use crate::error::ScenarioError;
use crate::nodes::babbler::Babbler;
use crate::nodes::{
    GoalWrite, HostNode, Period, PoseSensorNode, PoseSensorParams, RouteStream, SetpointStream,
    SimDrive,
};
use crate::record::{Keep, Recorder};
use crate::report::{BusCounts, Event, Injected, Pacing, What};
use crate::rng::Rng;
use crate::scenario::{Scenario, EXTERNAL_STARTUP_LIMIT_S, STARTUP_LIMIT_S};
use crate::world::plant::Plant;
use crate::world::{divergence, integrate, plant_at, Divergence, Physics};
use can_protocol::canopen::layout::Bus;
use firmware::StopCause;

mod faults;
mod finish;
mod observe;

/// How the controller's side ended, for [`Rig::finish`].
pub struct Ending {
    /// The controller's frame counts, when they are known (in-process).
    pub controller: Option<RxStats>,
    pub state: ControllerState,
    pub cause: Option<StopCause>,
    pub bus: BusCounts,
    pub clock: Pacing,
    pub overruns: u64,
    /// The controller's link counts, when they are known (in-process).
    pub link: Option<crate::report::LinkReport>,
}

/// What the controller did in a period, as far as the simulator can see it.
pub struct ControllerView<'a> {
    pub state: ControllerState,
    pub cause: Option<StopCause>,
    /// The torque command that reached the bus this period.
    pub commanded: Option<[f32; 4]>,
    /// In-process: the measurement, diagnostics and e_a integral of its step, when it made one.
    /// Over SocketCAN its steps are not visible: `None`, and a tracking period counts as a
    /// good step when its torque command arrived.
    pub step: Option<(&'a Measurement, &'a Diagnostics, f32)>,
    /// Whether `step` can be seen at all (in-process).
    pub steps_visible: bool,
    /// In-process: where the node's cursor is on its route, when it drives one.
    pub route: Option<Progress>,
}

/// The simulated robot around the controller: the plant, the four drive nodes, the pose
/// sensor and the host, the injected faults, and the log, events and report they produce.
/// Both transports drive it the same way each period: `send`, then `receive` every frame seen,
/// then `observe` the controller, then `advance`.
pub struct Rig<'s> {
    sc: &'s Scenario,
    period: f64,
    status_every: u64,
    ticks: u64,
    pub plant: Plant,
    physics: Physics,
    rng: Rng,
    pub drives: [SimDrive; 4],
    pose_sensor: PoseSensorNode,
    pub host: HostNode,
    babbler: Option<Babbler>,
    /// Injected faults in tracking time, announced as events when their time comes.
    scheduled: Vec<(f64, Injected)>,
    k: u64,
    tracking_start: Option<u64>,
    first_fault: Option<f64>,
    /// A fault injected from power-up (a drive that boots late, refuses an SDO write): a stop
    /// before tracking is then no surprise.
    startup_fault: bool,
    zero_at: Option<f64>,
    last_state: ControllerState,
    last_cause: Option<StopCause>,
    drive_states: [(can_protocol::DriveState, DriveFault); 4],
    seen: Vec<CanFrame>,
    /// Scratch of `send`: one node's frames.
    frames: Vec<CanFrame>,
    events: Vec<Event>,
    record: Recorder,
    diverged: Option<Divergence>,
    last_command: [f32; 4],
    /// The reference the node follows, from the tracking start: its path, or its route with
    /// the segments the host streamed.
    course: Option<Course>,
    /// The route's stream reported: committed, then streamed or failed.
    route_said: (bool, bool),
    underrun_seen: bool,
    sdo: crate::report::SdoTraffic,
    /// From the first Arrived on: the arrival and the hold after it.
    arrival: Option<ArrivalTally>,
    /// Velocity mode's response to its script, and its deadman.
    teleop: Option<crate::teleop::TeleopTally>,
}

impl<'s> Rig<'s> {
    /// The rig of a scenario; its rows and frames are kept as `keep` says.
    pub fn new(sc: &'s Scenario, keep: &Keep) -> Result<Self, ScenarioError> {
        sc.validate()?;
        sc.check_schedule_fits_the_bus()?;
        let f = &sc.faults;
        let period = 1.0 / sc.control_rate_hz;
        let mut drives = [Drive::Fl, Drive::Rl, Drive::Fr, Drive::Rr]
            .map(|d| SimDrive::new(sc.drive_profile, d, sc.bus.drive_watchdog_s, sc.drive));
        let mut host = HostNode::new(sc.drive_profile);
        host.emergency_stop_at_s = f.emergency_stop.map(|e| e.at_s);
        host.reset_at_s = f.host_reset.map(|r| r.at_s);
        let silent_at = f.host_silent.map(|a| a.at_s);
        let external = sc.route.as_ref().is_some_and(|r| r.external);
        host.route = sc
            .route
            .as_ref()
            .filter(|_| !external)
            .map(|r| RouteStream::new(r.segments.clone(), silent_at));
        // another client uploads the route and starts it
        host.starts = !external;
        host.goal = sc
            .goal
            .and_then(|g| GoalWrite::new(g.pose().map(|v| v as f32)));
        host.teleop = sc.teleop.clone().map(|t| SetpointStream::new(t, silent_at));
        let babbler = f.babbler;
        let scheduled = faults::scheduled(f);
        let startup = faults::at_power_up(f, &mut drives);
        let ticks = (sc.duration_s * sc.control_rate_hz).round() as u64;
        let physics = sc.physics();
        let mut rig = Self {
            sc,
            period,
            status_every: ((0.1 / period).round() as u64).max(1),
            ticks,
            plant: plant_at(&physics, sc.initial.pose()),
            physics,
            rng: Rng::new(sc.seed),
            drive_states: drives.each_ref().map(SimDrive::status),
            drives,
            pose_sensor: PoseSensorNode::new(PoseSensorParams {
                rate_hz: sc.bus.pose_rate_hz,
                latency_s: sc.bus.pose_latency_s,
                noise: sc.noise,
            }),
            host,
            babbler,
            scheduled,
            k: 0,
            tracking_start: None,
            first_fault: None,
            startup_fault: !startup.is_empty(),
            zero_at: None,
            last_state: ControllerState::Boot,
            last_cause: None,
            seen: vec![],
            frames: vec![],
            events: vec![],
            record: Recorder::new(sc, ticks, true, keep)?,
            diverged: None,
            last_command: [0.0; 4],
            course: None,
            route_said: (false, false),
            underrun_seen: false,
            sdo: Default::default(),
            arrival: None,
            teleop: sc
                .teleop
                .as_ref()
                .map(|t| crate::teleop::TeleopTally::new(t, silent_at, sc.duration_s)),
        };
        for fault in startup {
            rig.event(None, What::Injected { fault });
        }
        Ok(rig)
    }

    /// Time since power-up, s.
    pub fn t_sim(&self) -> f64 {
        self.k as f64 * self.period
    }

    pub fn period(&self) -> f64 {
        self.period
    }

    /// Tracking time, s, once tracking has started.
    pub fn tracking_t(&self) -> Option<f64> {
        self.tracking_start
            .map(|s| (self.k - s) as f64 * self.period)
    }

    /// The run is over: `duration_s` of tracking logged, or the plant diverged. An error when
    /// tracking never started or a log could not be written.
    pub fn done(&self) -> Result<bool, ScenarioError> {
        if let Some(e) = self.record.error() {
            return Err(e);
        }
        if self.diverged.is_some() {
            return Ok(true);
        }
        // a configuration that failed (a drive's, or the controller's own): the report says
        // which, there is nothing to track
        if self.tracking_start.is_none() && self.last_state == ControllerState::Fault {
            return Ok(true);
        }
        let limit = match self.sc.route.as_ref().is_some_and(|r| r.external) {
            true => EXTERNAL_STARTUP_LIMIT_S,
            false => STARTUP_LIMIT_S,
        };
        if self.tracking_start.is_none() && self.t_sim() > limit {
            return Err(ScenarioError(format!(
                "the controller did not start tracking within {limit} s (last state {}, cause {:?})",
                self.last_state.name(),
                self.last_cause
            )));
        }
        Ok(self.record.rows() >= self.ticks)
    }

    /// An event now, at tracking time `t`.
    fn event(&mut self, t: Option<f64>, what: What) {
        self.events.push(Event {
            power_up_s: self.t_sim(),
            t,
            what,
        });
    }

    /// Whether `log_frame` keeps anything (a bus log or run.mcap is written).
    pub fn logs_frames(&self) -> bool {
        self.record.keeps_frames()
    }

    /// A frame on the bus, to the bus log: `us` since power-up.
    pub fn log_frame(&mut self, us: u64, iface: &str, frame: &CanFrame) {
        self.record.frame(us, iface, frame);
    }

    /// The babbler's window in time since power-up, once tracking has started.
    pub fn babbler(&self) -> Option<Babbler> {
        let t0 = self.tracking_start? as f64 * self.period;
        self.babbler.map(|b| Babbler {
            start_s: t0 + b.start_s,
            end_s: t0 + b.end_s,
            ..b
        })
    }

    /// The simulated nodes' frames for this period, each with its bus, in `out` (its earlier
    /// contents cleared; the caller keeps it from period to period).
    pub fn send(&mut self, out: &mut Vec<(Bus, CanFrame)>) {
        out.clear();
        let (t_sim, t) = (self.t_sim(), self.tracking_t());
        if let Some(tt) = t {
            for k in 0..self.scheduled.len() {
                let (at, fault) = self.scheduled[k];
                if (tt - at).abs() < self.period / 2.0 {
                    self.event(Some(at), What::Injected { fault });
                    match fault {
                        // a reset is the way out of a stop, not the start of one
                        Injected::HostReset => {}
                        // a silent host stops nothing itself: the stop is measured from the
                        // underrun the node sees when its route runs dry
                        Injected::HostSilent => self.first_fault = self.first_fault.or(Some(at)),
                        _ => self.fault_at(at),
                    }
                }
            }
        }
        // Heartbeats at 10 Hz, each node at its own phase (as independent nodes would be):
        // drives at 10, 30, 50, 70 ms, the pose sensor at 90 ms of every 100 ms.
        let (k, every) = (self.k, self.status_every);
        let status = |slot: u64| (k + every - slot * every / 10).is_multiple_of(every);
        let len_s = self.period;
        let period = |slot: u64| Period {
            t_s: t_sim,
            len_s,
            status: status(slot),
        };
        let s = self.plant.state;
        let frames = &mut self.frames;
        for ((node, phi), slot) in self.drives.iter_mut().zip(s.phi).zip([1, 3, 5, 7]) {
            let bus = node.bus();
            node.tick(period(slot), phi, frames);
            out.extend(frames.drain(..).map(|f| (bus, f)));
        }
        self.pose_sensor.tick(period(9), &s, &mut self.rng, frames);
        out.extend(frames.drain(..).map(|f| (Bus::Fdcan1, f)));
        self.host.tick(&self.seen, t_sim, (t, self.period), out);
        self.seen.clear();
        self.route_events();
    }

    /// A frame on `bus`'s wire, counted (the node's SDO channel): each one [`Rig::receive`]
    /// takes, and those the simulated nodes put on the bus over SocketCAN, where they do not
    /// read their own frames back.
    pub fn sent(&mut self, bus: Bus, frame: &CanFrame) {
        if let (Bus::Fdcan1, Id::Standard(s)) = (bus, frame.id()) {
            self.sdo.see(self.t_sim(), s.as_raw(), frame.data());
        }
    }

    /// A frame seen on `bus` this period. An emergency-stop frame from any node (the host,
    /// or `cansend` on a real bus) starts the stop that the report measures.
    pub fn receive(&mut self, bus: Bus, frame: &CanFrame) {
        let t = self.t_sim();
        let estop = matches!(frame.id(), Id::Standard(s) if s.as_raw() == id::EMERGENCY_STOP);
        self.sent(bus, frame);
        if let (true, Some(tt)) = (estop, self.tracking_t()) {
            if self.first_fault.is_none() {
                self.fault_at(tt);
                self.event(Some(tt), What::EmergencyStopFrame);
            }
        }
        // decoded once for the drives that take it (the torque command: all four)
        let mut decoded = None;
        for node in self.drives.iter_mut().filter(|n| n.bus() == bus) {
            node.on_frame(frame, &mut decoded, t);
        }
        if bus == Bus::Fdcan1 {
            self.seen.push(*frame);
        }
    }

    /// The plant advances one period with what the drives apply.
    pub fn advance(&mut self) {
        let mut torque = self.drives.each_ref().map(SimDrive::torque);
        let t = self.t_sim();
        integrate(&self.physics, &mut self.plant, &mut torque, t);
        for (node, tq) in self.drives.iter_mut().zip(torque) {
            node.set_torque(tq);
        }
        self.k += 1;
        self.diverged = divergence(&self.physics, &self.plant.state, self.tracking_t());
    }
}
