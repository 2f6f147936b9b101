//! The controller node's application: a state machine driven by a fixed-rate `tick` and by
//! `on_frame` for every frame received. Hardware independent: the MCU binary and the Linux
//! twin only move frames and call these two functions.
//!
//! The state carries its data (`Mode`: a stop's cause, the braking); the host's requests
//! since the last tick (`Asked`) are taken whole by the tick.
//!
//! Boot -> WaitForNodes (heartbeats of the four drives and the pose sensor) -> Enabling (enable
//! each drive, wait for its confirmation) -> Ready -> Tracking (the host's mission command) ->
//! Stopping -> SafeStop. A route that ends at its goal, and a go-to-pose mission, end in
//! Arrived instead: the posture law (`controller_core::posture`) brings the robot onto the goal
//! and then holds it, with no torque while it stays within the tolerance (back to Tracking
//! when pushed out of it); a start there starts the next mission. Any timeout, drive fault, emergency stop or controller error stops
//! the robot by its stop category (`AppConfig::stop_categories`): category 1 brakes to
//! standstill in Stopping (`crate::brake`) while the drives still answer, then SafeStop;
//! category 0, or braking that is impossible, is SafeStop at once. SafeStop commands zero
//! torque and tells every drive to disable.

use can_protocol::spec::id;
use can_protocol::{
    BusState, CanFrame, ControllerState as State, ControllerStatus, Drive, DriveCommand,
    DriveControl, DriveState, Message, MissionCommand, Node, Receiver, ResetCause, RxStats,
    SensorState, TorqueCommand, Trajectory, Transmitter, VelocityCommand,
};
use controller_core::posture::{Posture, PostureGains};
use controller_core::range::Edge;
use controller_core::route::{Cursor, Progress};
use controller_core::trajectory::{PathClock, Reference};
#[cfg(feature = "sim-diagnostics")]
use controller_core::Diagnostics;
use controller_core::{ConfigError, Controller, ControllerConfig, Measurement, Path, Range};
use embedded_can::{Frame, Id};

use crate::brake::{brake_speeds, Brake, BrakeConfig, StopCategories, StopCategory};
use crate::cia402::{Ask, Cia402Config, Cia402Master, ConfigFailure, Seen};
use crate::estimator::Estimator;
use crate::link::{LinkCounts, TrySend};
use crate::mission::RouteAccess;
pub use crate::od::SetpointCounts;
use crate::od::{Published, View, SDO_REQUEST_ID};
use crate::params::{NodeParams, ProfileKind};

/// Frames of an ordinary period: the torque command (native); four RPDOs and a SYNC on each
/// bus (CiA 402).
const NATIVE_CYCLIC_FRAMES: usize = 1;
const CIA402_CYCLIC_FRAMES: usize = 6;
use can_protocol::canopen::layout::Bus;

/// Timing and safety parameters of the node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AppConfig {
    /// The controller; its `dt` is the control period.
    pub controller: ControllerConfig,
    /// A drive's feedback may be missing for this many control periods; one more and the
    /// node goes to SafeStop.
    pub feedback_timeout_periods: u32,
    /// The pose may be this old, s, before SafeStop (the sensor sends at 100 Hz).
    pub pose_timeout_s: f32,
    /// A node's heartbeat may be this old, s (heartbeats come at 10 Hz).
    pub heartbeat_timeout_s: f32,
    /// Enabling may take this long, s, before SafeStop.
    pub enable_timeout_s: f32,
    /// Stopping brakes the wheels for at most this long, s, before disabling the drives.
    pub stop_timeout_s: f32,
    /// Velocity mode's deadman: no valid set-point for this long stops the robot, s.
    pub deadman_s: f32,
    /// Controlled braking to standstill (category-1 stops).
    pub brake: BrakeConfig,
    /// The stop category of each cause.
    pub stop_categories: StopCategories,
    /// Frames of one ID that may go missing between two accepted ones; at least the feedback
    /// time-out, so that a gap the time-out rides through is not then rejected as stale.
    pub max_lost_frames: u8,
    /// What the drives speak.
    pub drives: DriveProfile,
    /// The parameter set the fields above were built from ([`AppConfig::from_params`]): what
    /// the object dictionary reads and a new set starts from.
    pub params: NodeParams,
}

/// The drives' protocol.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DriveProfile {
    /// can-protocol's own messages, all four drives on FDCAN1.
    Native,
    /// CANopen CiA 402, cyclic synchronous torque, two drives on each of FDCAN1 and FDCAN2.
    Cia402(Cia402Config),
}

impl AppConfig {
    /// The paper's controller (VFO + multi-parameter law + SMC) at 1 kHz with the bus's rates:
    /// the compiled-in parameter set.
    pub fn paper() -> Self {
        Self::from_params(&NodeParams::DEFAULT)
    }

    /// The node built from a parameter set (checked by [`NodeParams::validate`]), with the
    /// default stop categories.
    pub fn from_params(p: &NodeParams) -> Self {
        let mut controller = ControllerConfig::tuned(p.controller, &p.tuning);
        controller.vehicle = p.vehicle;
        controller.traction = p.traction;
        controller.commands = p.command_limits();
        controller.dt = p.dt;
        let t = &p.timeouts;
        Self {
            controller,
            feedback_timeout_periods: t.feedback_periods,
            pose_timeout_s: t.pose_s,
            heartbeat_timeout_s: t.heartbeat_s,
            enable_timeout_s: t.enable_s,
            stop_timeout_s: t.stop_s,
            deadman_s: t.deadman_s,
            brake: p.brake,
            stop_categories: StopCategories::DEFAULT,
            max_lost_frames: t.max_lost_frames,
            drives: match p.profile {
                ProfileKind::Native => DriveProfile::Native,
                ProfileKind::Cia402 => DriveProfile::Cia402(p.cia402),
            },
            params: *p,
        }
    }

    /// A time limit in whole control periods, to the nearest one: 0.5 s at 1 kHz is 500
    /// periods, where truncating `0.5 / 1e-3 = 499.99997` would give 499. `validate` keeps
    /// both positive and finite, so adding one half and truncating rounds.
    fn periods(&self, seconds: f32) -> u64 {
        (seconds / self.controller.dt + 0.5) as u64
    }

    /// Periods between 10 Hz messages (a u32: the schedule's phase is counted in u32; a u64
    /// division is a libcall on the Cortex-M4F).
    fn ten_hz(&self) -> u32 {
        u32::try_from(self.periods(0.1)).unwrap_or(u32::MAX).max(1)
    }

    fn limits(&self) -> Limits {
        Limits {
            feedback: u64::from(self.feedback_timeout_periods),
            pose: self.periods(self.pose_timeout_s),
            heartbeat: self.periods(self.heartbeat_timeout_s),
            enable: self.periods(self.enable_timeout_s),
            stop: self.periods(self.stop_timeout_s),
            deadman: self.periods(self.deadman_s),
            ten_hz: self.ten_hz(),
        }
    }

    /// The controller this configuration runs, at rest; or its first value that cannot work,
    /// named (the node's own time limits and brake, then the controller's).
    fn accept(&self) -> Result<Controller, ConfigError> {
        self.validate()?;
        Controller::new(self.controller)
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let checks = [
            ("pose_timeout_s", self.pose_timeout_s),
            ("heartbeat_timeout_s", self.heartbeat_timeout_s),
            ("enable_timeout_s", self.enable_timeout_s),
            ("stop_timeout_s", self.stop_timeout_s),
            ("deadman_s", self.deadman_s),
            ("brake.decel_mps2", self.brake.decel_mps2),
            ("brake.gain_nm_per_radps", self.brake.gain_nm_per_radps),
            ("brake.torque_nm", self.brake.torque_nm),
            ("brake.standstill_radps", self.brake.standstill_radps),
            ("brake.standstill_s", self.brake.standstill_s),
        ];
        for (field, value) in checks {
            Range::new(Edge::Ex(0.0), Edge::Ex(1e6)).check(field, value)?;
        }
        let periods = self.feedback_timeout_periods as f32;
        Range::from(Edge::In(1.0)).check("feedback_timeout_periods", periods)
    }
}

/// The time limits in control periods.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Limits {
    feedback: u64,
    pose: u64,
    heartbeat: u64,
    enable: u64,
    stop: u64,
    deadman: u64,
    /// Periods between 10 Hz messages.
    ten_hz: u32,
}

/// Why the node went to SafeStop (or Fault); kept until reset, and reported by the tests and
/// the Linux twin. Serialized (feature `serde`) by variant name, with its drive or node:
/// `"EmergencyStop"`, `{"FeedbackTimeout": "FR"}`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum StopCause {
    /// The host asked to stop.
    Requested,
    EmergencyStop,
    FeedbackTimeout(Drive),
    PoseTimeout,
    HeartbeatTimeout(Node),
    EnableTimeout,
    DriveFault(Drive),
    /// A drive's speed came flagged as beyond its range for longer than the feedback
    /// time-out: the drive answers, but what it measures cannot be trusted.
    MeasurementOutOfRange(Drive),
    /// The controller rejected its measurement or produced no torque.
    ControllerError,
    /// The configuration cannot run.
    Config(ConfigError),
    /// A CiA 402 drive sent an EMCY with this error code.
    DriveEmcy {
        drive: Drive,
        code: u16,
    },
    /// A CiA 402 drive sent its boot-up message after it was started: it rebooted and lost
    /// its configuration.
    DriveRebooted(Drive),
    /// A CiA 402 drive's configuration failed: the object and the abort code.
    DriveConfig(ConfigFailure),
    /// The node's CAN controller went off this bus: nothing it sends arrives (the drives'
    /// own command watchdogs stop the wheels), so there is no braking to command.
    BusOff(Bus),
    /// The route ran dry: the host sent no more segments in time, and the robot slowed along
    /// the route to a stop on it (`route::Cursor`).
    RouteUnderrun,
    /// Velocity mode had no valid set-point for the deadman time (`AppConfig::deadman_s`).
    Deadman,
}

impl StopCause {
    /// Its number in the object dictionary (0x2200:2; 0 is none), in declaration order from 1.
    pub fn code(self) -> u8 {
        match self {
            StopCause::Requested => 1,
            StopCause::EmergencyStop => 2,
            StopCause::FeedbackTimeout(_) => 3,
            StopCause::PoseTimeout => 4,
            StopCause::HeartbeatTimeout(_) => 5,
            StopCause::EnableTimeout => 6,
            StopCause::DriveFault(_) => 7,
            StopCause::MeasurementOutOfRange(_) => 8,
            StopCause::ControllerError => 9,
            StopCause::Config(_) => 10,
            StopCause::DriveEmcy { .. } => 11,
            StopCause::DriveRebooted(_) => 12,
            StopCause::DriveConfig(_) => 13,
            StopCause::BusOff(_) => 14,
            StopCause::RouteUnderrun => 15,
            StopCause::Deadman => 16,
        }
    }

    /// Its stop category in `c`.
    pub fn category(self, c: &StopCategories) -> StopCategory {
        match self {
            StopCause::Requested => c.requested,
            StopCause::EmergencyStop => c.emergency_stop,
            StopCause::FeedbackTimeout(_) => c.feedback_timeout,
            StopCause::PoseTimeout => c.pose_timeout,
            StopCause::HeartbeatTimeout(_) => c.heartbeat_timeout,
            StopCause::EnableTimeout => c.enable_timeout,
            StopCause::DriveFault(_) => c.drive_fault,
            StopCause::MeasurementOutOfRange(_) => c.measurement_out_of_range,
            StopCause::ControllerError => c.controller_error,
            // the route, or the host by its silence, asked for the stop, as a host's Stop does
            StopCause::RouteUnderrun | StopCause::Deadman => c.requested,
            StopCause::DriveEmcy { .. } | StopCause::DriveRebooted(_) => c.drive_fault,
            StopCause::Config(_) | StopCause::DriveConfig(_) | StopCause::BusOff(_) => {
                StopCategory::Cat0
            }
        }
    }
}

/// Frames one tick sends, each with its bus, in the order they go out: room for the CiA 402
/// profile's busiest period (an NMT reset, SDO, RPDO, SYNC and heartbeat on two buses). Reused
/// from tick to tick by [`App::tick_into`], so a period does not clear and copy all of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outbox {
    frames: [CanFrame; 20],
    buses: [Bus; 20],
    len: usize,
    /// Frames of this period it had no room for.
    overflowed: u32,
}

impl Default for Outbox {
    fn default() -> Self {
        Self {
            frames: [CanFrame::EMPTY; 20],
            buses: [Bus::Fdcan1; 20],
            len: 0,
            overflowed: 0,
        }
    }
}

impl Outbox {
    fn push(&mut self, bus: Bus, frame: CanFrame) {
        if let (Some(f), Some(b)) = (self.frames.get_mut(self.len), self.buses.get_mut(self.len)) {
            (*f, *b) = (frame, bus);
            self.len += 1;
        } else {
            self.overflowed = self.overflowed.saturating_add(1);
        }
    }

    fn sent(&self) -> impl Iterator<Item = (&Bus, &CanFrame)> {
        self.buses.iter().zip(&self.frames).take(self.len)
    }

    /// The frames to send, on every bus.
    pub fn frames(&self) -> impl Iterator<Item = &CanFrame> {
        self.sent().map(|(_, f)| f)
    }

    /// The frames to send on `bus`.
    pub fn on(&self, bus: Bus) -> impl Iterator<Item = &CanFrame> {
        self.sent().filter(move |(b, _)| **b == bus).map(|(_, f)| f)
    }
}

/// What the node knows of one drive.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct DriveView {
    /// Tick stamp of the last feedback and of the last status (heartbeat).
    feedback_at: Option<u64>,
    status_at: Option<u64>,
    state: Option<DriveState>,
    /// The last trusted speed: a flagged (clamped) one is not taken.
    speed_radps: f32,
    /// Tick stamp of the last feedback whose speed was in range.
    trusted_at: Option<u64>,
}

impl DriveView {
    /// A feedback at tick `now`: the drive's state, and its speed unless it came flagged.
    fn feedback(&mut self, now: u64, state: DriveState, speed_radps: Option<f32>) {
        self.feedback_at = Some(now);
        self.state = Some(state);
        if let Some(speed) = speed_radps {
            self.speed_radps = speed;
            self.trusted_at = Some(now);
        }
    }
}

/// Why a start stays in Ready (or Arrived).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum StartRefused {
    /// No route is committed, or it holds no segment (no goal written, for a go-to-pose).
    NoRoute,
    /// Its first knot (or the goal) is further from the robot than [`START_ENVELOPE_M`].
    TooFar,
    /// The robot's pose is not known yet.
    NoPose,
    /// The dictionary's pending set gives a configuration the node's own checks refuse
    /// (`AppConfig`'s time limits and brake, the controller's values), named; the node keeps
    /// the set it runs.
    Set(ConfigError),
}

impl StartRefused {
    /// Its code (0x2301:11; 0 for a start that started).
    pub fn code(self) -> u8 {
        match self {
            StartRefused::NoRoute => 1,
            StartRefused::TooFar => 2,
            StartRefused::NoPose => 3,
            StartRefused::Set(_) => 4,
        }
    }
}

/// What a start drives: a preset path, a route, a goal (the COG's [x, y, theta], reached from
/// [v, w]) or the host's set-points.
enum Plan {
    Path,
    Route(Cursor),
    Goal([f32; 3], [f32; 2]),
    Teleop(Teleop),
}

/// Velocity mode while it drives: the host's last valid set-point [v, w] (m/s, rad/s) and
/// the tick it came, the deadman's start; the reference at rest the steps are reported
/// against (where the mode began).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Teleop {
    eta: [f32; 2],
    at: u64,
    /// The set-point ramped through `controller_core::kinematic::setpoint_ramp`.
    ramped: [f32; 2],
    reference: Reference,
}

/// A route starts from up to this far from its first knot, m, in any heading: the any-path
/// envelope the controller is tested from.
pub const START_ENVELOPE_M: f32 = 1.0;

/// The node's state with what belongs to it: a stop's cause, and the braking while it brakes.
#[derive(Clone, Copy, Debug, PartialEq)]
// a tag byte of its own: each test of the state one byte load and compare, not a decoding of
// the cause's niche (about 30 instructions a period on the Cortex-M4F)
#[repr(u8)]
enum Mode {
    Boot,
    WaitForNodes,
    Enabling,
    Ready,
    Tracking,
    Arrived,
    /// A category-1 stop braking to standstill. Its cause is the first fault (a fault during
    /// a requested stop becomes the cause).
    Stopping {
        cause: StopCause,
        brake: Brake,
    },
    /// Stopped until the host's reset.
    SafeStop(StopCause),
    /// Stopped for good.
    Fault(StopCause),
}

impl Mode {
    /// The state the bus and the dictionary are told.
    fn state(&self) -> State {
        match self {
            Mode::Boot => State::Boot,
            Mode::WaitForNodes => State::WaitForNodes,
            Mode::Enabling => State::Enabling,
            Mode::Ready => State::Ready,
            Mode::Tracking => State::Tracking,
            Mode::Arrived => State::Arrived,
            Mode::Stopping { .. } => State::Stopping,
            Mode::SafeStop(_) => State::SafeStop,
            Mode::Fault(_) => State::Fault,
        }
    }

    fn cause(&self) -> Option<StopCause> {
        match *self {
            Mode::Stopping { cause, .. } | Mode::SafeStop(cause) | Mode::Fault(cause) => {
                Some(cause)
            }
            _ => None,
        }
    }

    /// `next` in place of this one from tick `now`; `entered_at`, the tick the state was
    /// entered, moves to `now` for a state it was not in (a stop's cause or its braking moving
    /// on within Stopping is not a new state). A function of the fields, not of the App: the
    /// posture hold changes the state while the controller is borrowed.
    fn enter(&mut self, next: Mode, entered_at: &mut u64, now: u64) {
        if next.state() != self.state() {
            *entered_at = now;
        }
        *self = next;
    }

    /// The drives are enabled (and take torque).
    fn enabled(&self) -> bool {
        matches!(
            self,
            Mode::Ready | Mode::Tracking | Mode::Arrived | Mode::Stopping { .. }
        )
    }
}

/// What the host asked for since the last tick (its mission commands, an emergency stop
/// frame). The tick takes it whole and acts on what its state has a use for: a start in Ready
/// and Arrived, a stop while driving, a reset in SafeStop, an emergency stop anywhere but in
/// SafeStop and Fault (and over a reset that came with it). The rest is for no state it was
/// sent in and is dropped: a start is not kept for a later Ready (the host repeats it at each
/// Ready status until the node tracks).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Asked {
    emergency_stop: bool,
    start: bool,
    stop: bool,
    reset: bool,
}

/// The controller node.
#[derive(Clone, Debug)]
pub struct App {
    config: AppConfig,
    limits: Limits,
    /// Built from the configuration when it was accepted ([`App::new`], a new set at a start),
    /// and restarted on its path at each start of tracking; `None` only in the Fault of a
    /// configuration that cannot run, which nothing leaves.
    controller: Option<Controller>,
    /// Time along the tracked path, from whole periods (restarted with each tracking).
    clock: PathClock,
    mode: Mode,
    /// What the host asked for since the last tick.
    asked: Asked,
    rx: Receiver,
    tx: Transmitter,
    /// Ticks modulo one 10 Hz period: the status's phase.
    cycle: u32,
    /// Ticks done; frames received before tick n are stamped n. A u64: it does not wrap in
    /// 584 million years at 1 kHz.
    ticks: u64,
    /// Tick at which the current state was entered.
    entered_at: u64,
    drives: [DriveView; 4],
    pose_at: Option<u64>,
    sensor_at: Option<u64>,
    estimator: Estimator,
    /// The host's choice; without one, tracking follows the configured path.
    trajectory: Option<Trajectory>,
    /// Where the robot is on the route it drives (`Trajectory::Route`).
    route: Option<Cursor>,
    /// Why the last start did not start, if it did not.
    start_refused: Option<StartRefused>,
    /// Velocity mode, while the robot drives in it.
    teleop: Option<Teleop>,
    setpoints: SetpointCounts,
    /// The goal the robot goes to and holds: its route's, once the tracking hands over on the
    /// goal's approach, or a go-to-pose mission's; with its reference at rest (for the step's
    /// report and the status's errors), computed once.
    posture: Option<(Posture, Reference)>,
    /// The last tracking step's reference pose q_d and measured pose [x, y, theta], for the
    /// 10 Hz status's tracking errors.
    last_poses: Option<([f32; 3], [f32; 3])>,
    /// The last tracking step's measurement (its diagnostics stay in the controller), for a
    /// simulator's log.
    #[cfg(feature = "sim-diagnostics")]
    last_measurement: Option<Measurement>,
    overruns: u16,
    last_errors: (f32, f32),
    /// This period's 10 Hz status, for the next [`App::view_into`].
    status: Option<ControllerStatus>,
    /// The CiA 402 master, when the drives speak CiA 402.
    master: Option<Cia402Master>,
    /// What did not reach a bus or came too many, and the buses' error states; whether they
    /// changed since the last view took them.
    link: LinkCounts,
    link_changed: bool,
    /// The dictionary's next frame ([`crate::od::Server::serve`]), for the next quiet period.
    relayed: Option<CanFrame>,
    /// The dictionary's pending set, offered for a start of tracking ([`App::offer_set`]).
    offered: Option<Published>,
    /// The generation of the set taken at the last start of tracking, and the state the last
    /// [`App::view_into`] told.
    taken: u32,
    viewed: Option<State>,
}

impl App {
    /// A node in Boot; with a configuration that cannot run, in Fault, naming its first bad
    /// value ([`StopCause::Config`]).
    pub fn new(config: AppConfig) -> Self {
        let (controller, mode) = match config.accept() {
            Ok(c) => (Some(c), Mode::Boot),
            Err(e) => (None, Mode::Fault(StopCause::Config(e))),
        };
        Self {
            config,
            limits: config.limits(),
            controller,
            clock: PathClock::new(&config.controller.path, config.controller.dt),
            mode,
            asked: Asked::default(),
            rx: Receiver::new(config.max_lost_frames),
            tx: Transmitter::default(),
            ticks: 0,
            cycle: 0,
            entered_at: 0,
            drives: [DriveView::default(); 4],
            pose_at: None,
            sensor_at: None,
            estimator: Estimator::default(),
            trajectory: None,
            route: None,
            start_refused: None,
            teleop: None,
            setpoints: SetpointCounts::default(),
            posture: None,
            last_poses: None,
            #[cfg(feature = "sim-diagnostics")]
            last_measurement: None,
            overruns: 0,
            last_errors: (0.0, 0.0),
            status: None,
            master: match config.drives {
                DriveProfile::Native => None,
                DriveProfile::Cia402(c) => Some(Cia402Master::new(c, config.controller.dt)),
            },
            link: LinkCounts::default(),
            link_changed: true,
            relayed: None,
            offered: None,
            taken: 0,
            viewed: None,
        }
    }

    /// The set the node runs.
    pub fn running_params(&self) -> &NodeParams {
        &self.config.params
    }

    /// Periods ticked since boot: the dictionary's clock.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Whether the slot for the dictionary's next frame is free ([`App::relay`]).
    pub fn relay_free(&self) -> bool {
        self.relayed.is_none()
    }

    /// A frame the dictionary encoded (the 10 Hz status, an SDO answer, the link health), sent
    /// on FDCAN1 in the next period that sends no more than its cyclic frames: not with a
    /// drive command or the CiA 402 master's heartbeat, whose encoding makes those periods the
    /// costliest. One waits a period or two for it. A frame into a full slot replaces the one
    /// there (a platform asks [`App::relay_free`] first).
    pub fn relay(&mut self, frame: CanFrame) {
        self.relayed = Some(frame);
    }

    fn send_relayed(&mut self, out: &mut Outbox) {
        let cyclic = match self.master {
            Some(_) => CIA402_CYCLIC_FRAMES,
            None => NATIVE_CYCLIC_FRAMES,
        };
        if out.len > cyclic {
            return;
        }
        if let Some(frame) = self.relayed.take() {
            out.push(Bus::Fdcan1, frame);
        }
    }

    /// Whether this period may start tracking (a start is asked for in Ready): the platform
    /// then offers the dictionary's pending set before the tick ([`App::offer_set`]).
    pub fn wants_set(&self) -> bool {
        matches!(self.mode, Mode::Ready) && self.asked.start
    }

    /// The dictionary's pending set as it last published it, taken if this tick starts tracking
    /// (its boot rows wait for a boot; its generation goes back in [`App::view_into`]), dropped if it
    /// does not.
    pub fn offer_set(&mut self, published: &Published) {
        self.offered = Some(*published);
    }

    /// The state and counters for the dictionary ([`crate::od::Server::observe`]), written into
    /// `view` after a tick, in place (the link counts' 152 bytes copied once, not through a
    /// returned value: about 600 instructions that way; and only when they changed since the
    /// last write, so the caller passes the same `view` each time): at 10 Hz, halfway between
    /// two statuses, and after each change of state. Whether it wrote; `view` is left as it was
    /// after the other ticks.
    pub fn view_into(&mut self, view: &mut View) -> bool {
        let state = self.mode.state();
        if self.cycle != self.limits.ten_hz / 2 && self.viewed == Some(state) {
            return false;
        }
        self.viewed = Some(state);
        view.state = state;
        view.cause = self.mode.cause().map_or(0, StopCause::code);
        view.overruns = self.overruns;
        // (152 bytes, copied only when they changed: the view's copy is the last one taken)
        if core::mem::take(&mut self.link_changed) {
            view.link = self.link;
        }
        view.taken = self.taken;
        view.start_refused = self.start_refused.map_or(0, StartRefused::code);
        view.velocity_mode = self.teleop.is_some();
        view.setpoints = self.setpoints;
        true
    }

    pub fn state(&self) -> State {
        self.mode.state()
    }

    /// Why the node stopped, once it has.
    pub fn cause(&self) -> Option<StopCause> {
        self.mode.cause()
    }

    /// Frames accepted and dropped (by reason) so far; CiA 402 TPDOs dropped as implausible
    /// count as out of range.
    pub fn rx_stats(&self) -> RxStats {
        let mut s = self.rx.stats();
        // CiA 402 TPDOs dropped as implausible (CANopen has no CRC of its own to fail)
        let dropped = self.master.as_ref().map_or(0, Cia402Master::rejected);
        s.out_of_range = s.out_of_range.saturating_add(dropped);
        s
    }

    /// The last tracking step's measurement and controller diagnostics (for a simulator's log;
    /// the `sim-diagnostics` feature, off on the board).
    #[cfg(feature = "sim-diagnostics")]
    pub fn last_step(&self) -> Option<(&Measurement, &Diagnostics)> {
        Some((
            self.last_measurement.as_ref()?,
            self.controller.as_ref()?.diagnostics(),
        ))
    }

    /// The controller's internal state (for logs).
    pub fn controller_state(&self) -> Option<&controller_core::ControllerState> {
        self.controller.as_ref().map(|c| c.state())
    }

    /// Deadline overruns reported by the platform.
    pub fn overruns(&self) -> u16 {
        self.overruns
    }

    /// The platform missed `n` control deadlines; reported in the controller status.
    pub fn record_overruns(&mut self, n: u32) {
        let n = u16::try_from(n).unwrap_or(u16::MAX);
        self.overruns = self.overruns.saturating_add(n);
    }

    /// The frames of `out` for `bus`, handed to `tx` in the order the period made them (the
    /// torque command or the RPDOs first), never waiting: what `tx` refuses or pushes out is
    /// dropped and counted by message.
    pub fn transmit(&mut self, out: &Outbox, bus: Bus, tx: &mut impl TrySend) {
        self.link_changed |= self.link.transmit(out.on(bus), tx);
    }

    /// The CAN controller of `bus` is in `state` this period (the platform reads it once a
    /// period). Off the bus, a running node stops: [`StopCause::BusOff`].
    pub fn on_bus_state(&mut self, bus: Bus, state: BusState) {
        self.link_changed |= self.link.bus_mut(bus).report(state);
    }

    /// The platform's receive queue had no room for `n` frames.
    pub fn record_rx_overflows(&mut self, n: u32) {
        self.link.rx_overflows = self.link.rx_overflows.saturating_add(n);
        self.link_changed |= n > 0;
    }

    /// Why the node started (the MCU's reset flags), kept with the link counts.
    pub fn set_reset_cause(&mut self, cause: ResetCause) {
        self.link.reset_cause = cause;
        self.link_changed = true;
    }

    /// What the node lost so far, and its buses' states.
    pub fn link(&self) -> &LinkCounts {
        &self.link
    }

    /// One received frame. A frame that fails decoding or the counter check is dropped and
    /// counted; any frame on the emergency-stop ID stops the robot, decoded or not.
    pub fn on_frame(&mut self, frame: &impl Frame) {
        let raw = match frame.id() {
            Id::Standard(s) => Some(s.as_raw()),
            Id::Extended(_) => None,
        };
        if raw == Some(id::EMERGENCY_STOP) {
            self.asked.emergency_stop = true;
        }
        let now = self.ticks;
        // CANopen's connections are 0x080 and up; can-protocol's own IDs are under it.
        if let Some(r) = raw.filter(|&r| r >= 0x080) {
            if r == SDO_REQUEST_ID {
                // the dictionary's ([`crate::od::Server::on_request`]): the platform routes it there
                return;
            }
            if let Some(master) = self.master.as_mut() {
                match master.on_frame(frame) {
                    Some(Seen::Feedback {
                        drive,
                        state,
                        speed_radps,
                    }) => {
                        drive_mut(&mut self.drives, drive).feedback(now, state, Some(speed_radps))
                    }
                    Some(Seen::Alive(drive)) => {
                        drive_mut(&mut self.drives, drive).status_at = Some(now)
                    }
                    None => {}
                }
                return;
            }
        }
        let Ok(received) = self.rx.receive(frame) else {
            return;
        };
        match received.message {
            Message::EmergencyStop(_) => self.asked.emergency_stop = true,
            Message::DriveFeedback(f) => {
                let speed = (!f.speed_clamped).then_some(f.speed_radps);
                drive_mut(&mut self.drives, f.drive).feedback(now, f.state, speed);
            }
            Message::DriveStatus(s) => {
                let d = drive_mut(&mut self.drives, s.drive);
                d.status_at = Some(now);
                d.state = Some(s.state);
            }
            Message::Pose(p) => {
                let dt = self.config.controller.dt;
                let since = self
                    .pose_at
                    .map(|at| periods_f32(now.wrapping_sub(at)) * dt);
                self.estimator.on_pose(&p, since);
                self.pose_at = Some(now);
            }
            Message::YawRate(y) => self.estimator.on_yaw_rate(&y),
            Message::VelocityCommand(v) => self.on_setpoint(now, v),
            Message::SensorStatus(s) if s.state == SensorState::Valid => {
                self.sensor_at = Some(now);
            }
            Message::MissionCommand(m) => match m {
                MissionCommand::Select(t) => self.trajectory = Some(t),
                MissionCommand::Start => self.asked.start = true,
                MissionCommand::Stop => self.asked.stop = true,
                MissionCommand::Reset => self.asked.reset = true,
            },
            // Our own messages, seen on a bus that echoes them: nothing to do.
            Message::TorqueCommand(_) | Message::DriveControl(_) | Message::ControllerStatus(_) => {
            }
            // Messages the protocol may add for other nodes (Message is non_exhaustive).
            _ => {}
        }
    }

    /// A velocity set-point at tick `now`: taken in velocity mode within the command limits,
    /// refused and counted otherwise.
    fn on_setpoint(&mut self, now: u64, v: VelocityCommand) {
        let l = &self.config.controller.commands;
        let c = &mut self.setpoints;
        // a limit as the host writes it, in whole counts of the signal: -3.000 m/s decodes
        // as -3000 * 0.001 = -3.0000002 (NaN cannot come off the bus: the signals are integers)
        let (v_lsb, w_lsb) = (
            can_protocol::spec::SETPOINT_V.lsb,
            can_protocol::spec::SETPOINT_W.lsb,
        );
        let within =
            v.v_mps.abs() <= l.v_mps + v_lsb / 2.0 && v.w_radps.abs() <= l.w_radps + w_lsb / 2.0;
        match self.teleop.as_mut() {
            _ if !within => c.out_of_range = c.out_of_range.saturating_add(1),
            Some(t) => {
                (t.eta, t.at) = ([v.v_mps, v.w_radps], now);
                c.taken = c.taken.saturating_add(1);
            }
            None => c.outside_mode = c.outside_mode.saturating_add(1),
        }
    }

    /// Velocity set-points taken and refused since boot.
    pub fn setpoints(&self) -> SetpointCounts {
        self.setpoints
    }

    /// One control period: check the rules, move the state machine, compute; the frames to
    /// send. `routes`: the node's route buffers (`crate::mission`), which a route is driven
    /// from.
    pub fn tick(&mut self, routes: &mut impl RouteAccess) -> Outbox {
        let mut out = Outbox::default();
        self.tick_into(&mut out, routes);
        out
    }

    /// [`App::tick`] into an outbox the caller keeps (what it held before is dropped).
    pub fn tick_into(&mut self, out: &mut Outbox, routes: &mut impl RouteAccess) {
        out.len = 0;
        out.overflowed = 0;
        self.last_poses = None;
        #[cfg(feature = "sim-diagnostics")]
        {
            self.last_measurement = None;
        }
        let asked = core::mem::take(&mut self.asked);
        let was_ready = matches!(self.mode, Mode::Ready);
        if let Some(mut next) = self.transition(asked) {
            if matches!(next, Mode::Tracking) && matches!(self.mode, Mode::Ready | Mode::Arrived) {
                if let Err(refused) = self.start(routes) {
                    self.start_refused = Some(refused);
                    self.viewed = None;
                    next = self.mode;
                }
            }
            self.mode.enter(next, &mut self.entered_at, self.ticks);
        }
        if was_ready && matches!(self.mode, Mode::Ready) {
            // a committed route becomes the one to drive only here, never under a moving robot
            routes.with(|r| r.take_commit());
        }
        if !matches!(self.mode, Mode::Tracking) {
            self.teleop = None;
        }
        let torques = self.torques(routes);
        if let Some(master) = self.master.as_mut() {
            let ask = match self.mode {
                Mode::Enabling => Ask::Enable,
                m if m.enabled() => Ask::Torque(torques),
                Mode::SafeStop(StopCause::EmergencyStop) => Ask::QuickStop,
                _ => Ask::Disable,
            };
            master.tick(ask, |bus, f| out.push(bus, f));
        } else {
            self.send(
                out,
                Message::TorqueCommand(TorqueCommand { torque_nm: torques }),
            );
            self.drive_controls(out);
        }
        if self.cycle == 0 {
            // The tracking errors of this tick's step, or of the last one.
            if let Some(([x_d, y_d, theta_d], [x, y, theta])) = self.last_poses {
                let (ex, ey) = (x_d - x, y_d - y);
                self.last_errors = (
                    controller_core::math::sqrt(ex * ex + ey * ey),
                    controller_core::math::wrap_angle(theta_d - theta).abs(),
                );
            }
            let (pos, heading) = self.last_errors;
            // encoded by the dictionary (`App::status`), not in this period
            self.status = Some(ControllerStatus {
                state: self.mode.state(),
                pos_err_m: pos.min(65.535),
                heading_err_rad: heading.min(core::f32::consts::PI),
                deadline_overruns: self.overruns,
            });
        }
        self.send_relayed(out);
        self.offered = None;
        self.link.outbox_overflows = self.link.outbox_overflows.saturating_add(out.overflowed);
        self.link_changed |= out.overflowed > 0;
        self.ticks += 1;
        self.cycle += 1;
        if self.cycle >= self.limits.ten_hz {
            self.cycle = 0;
        }
    }

    /// A start in Ready (or Arrived): on a preset, on the committed route from its first knot
    /// (a commit waiting is taken first), to the goal pose of a go-to-pose mission, or in
    /// velocity mode; with the dictionary's pending set if it differs, and the controller at
    /// rest on its path. Or why it cannot start ([`StartRefused`], in the next
    /// [`App::view_into`]), with nothing changed: the robot stays in its state, on its set.
    fn start(&mut self, routes: &mut impl RouteAccess) -> Result<(), StartRefused> {
        let c = &self.config.controller;
        let (a_stop, dt, d) = (
            controller_core::route::underrun_decel(&c.commands),
            c.dt,
            c.vehicle.d,
        );
        let q = self.estimator.state();
        // the COG's distance from a point (x, y), within the start envelope
        let near = |x: f32, y: f32, q: &controller_core::RobotState| {
            let cog = controller_core::kinematic::cog(d, q.x, q.y, q.theta);
            let (ex, ey) = (x - cog[0], y - cog[1]);
            if controller_core::math::sqrt(ex * ex + ey * ey) > START_ENVELOPE_M {
                return Err(StartRefused::TooFar);
            }
            Ok(())
        };
        let plan = match self.trajectory {
            Some(Trajectory::Route) => {
                let cursor = routes.with(|r| {
                    r.take_commit();
                    Cursor::start(r.active(), a_stop, dt)
                });
                let cursor = cursor.ok_or(StartRefused::NoRoute)?;
                let q = q.ok_or(StartRefused::NoPose)?;
                let r = cursor.reference(d);
                near(r.q_cd[0], r.q_cd[1], &q)?;
                Plan::Route(cursor)
            }
            Some(Trajectory::GoToPose) => {
                let goal = routes.with(|r| r.goal()).ok_or(StartRefused::NoRoute)?;
                let q = q.ok_or(StartRefused::NoPose)?;
                near(goal[0], goal[1], &q)?;
                Plan::Goal(goal, [q.v_x, q.w])
            }
            Some(Trajectory::Velocity) => {
                let q = q.ok_or(StartRefused::NoPose)?;
                // from rest, until the host's first set-point; the deadman runs from now
                let cog = controller_core::kinematic::cog(d, q.x, q.y, q.theta);
                Plan::Teleop(Teleop {
                    eta: [0.0; 2],
                    at: self.ticks,
                    ramped: [q.v_x, q.w],
                    reference: Reference::at_rest([cog[0], cog[1], q.theta], d),
                })
            }
            _ => Plan::Path,
        };
        let set = self.offered_config();
        if let Some(new) = &set {
            new.validate().map_err(StartRefused::Set)?;
            // the last check: a controller that refuses its configuration stays as it was
            if let Some(c) = self.controller.as_mut() {
                c.reconfigure(new.controller).map_err(StartRefused::Set)?;
            }
        }
        self.start_refused = None;
        (self.route, self.posture, self.teleop) = (None, None, None);
        match plan {
            Plan::Path => {}
            Plan::Route(cursor) => self.route = Some(cursor),
            Plan::Goal(goal, eta) => self.aim_at(goal, eta),
            Plan::Teleop(t) => self.teleop = Some(t),
        }
        if let Some(p) = &self.offered {
            self.taken = p.generation;
        }
        if let Some(config) = set {
            self.config = config;
            self.limits = config.limits();
            self.rx.set_max_lost(config.max_lost_frames);
        }
        let path = match self.trajectory {
            Some(t) => path_of(t).unwrap_or(self.config.controller.path),
            None => self.config.controller.path,
        };
        if let Some(controller) = self.controller.as_mut() {
            controller.restart(path);
        }
        self.clock = PathClock::new(&path, self.config.controller.dt);
        Ok(())
    }

    /// The configuration of the dictionary's pending set offered for this start, when it
    /// differs from the running one (its boot rows wait for a boot); not checked yet.
    fn offered_config(&self) -> Option<AppConfig> {
        let pending = &self.offered.as_ref()?.set;
        if *pending == self.config.params {
            return None;
        }
        let set = pending.with_rows_of(&self.config.params, crate::params::Access::Boot);
        let old = &self.config;
        let mut new = AppConfig::from_params(&set);
        new.stop_categories = old.stop_categories;
        new.controller.path = old.controller.path;
        new.controller.limits = old.controller.limits;
        Some(new)
    }

    /// The posture law towards `goal` (the COG's [x, y, theta]), for a robot moving at `eta`
    /// = [v, w].
    fn aim_at(&mut self, goal: [f32; 3], eta: [f32; 2]) {
        let c = &self.config.controller;
        self.posture = Some((
            Posture::new(goal, c.dt, eta),
            Reference::at_rest(goal, c.vehicle.d),
        ));
    }

    /// The 10 Hz ControllerStatus after the tick that made it, for the dictionary to encode
    /// ([`crate::od::Server::send_status`]) and the App to relay: its encoding, about 250
    /// instructions, out of the control step.
    pub fn status(&mut self) -> Option<ControllerStatus> {
        self.status.take()
    }

    /// Why the last start did not start, if it did not (its code is 0x2301:11).
    pub fn start_refused(&self) -> Option<StartRefused> {
        self.start_refused
    }

    /// Where the robot is on the route it drives.
    pub fn route_progress(&self) -> Option<Progress> {
        self.route.as_ref().map(Cursor::progress)
    }

    fn age(&self, stamp: Option<u64>) -> u64 {
        stamp.map_or(u64::MAX, |s| self.ticks.wrapping_sub(s))
    }

    fn in_state(&self) -> u64 {
        self.ticks.wrapping_sub(self.entered_at)
    }

    /// The state this tick runs in, if it is not the one it was in, with what the host asked
    /// for since the last tick. (`None` for no change: the state is not copied out and back in
    /// every period, about 30 instructions on the Cortex-M4F.)
    fn transition(&mut self, asked: Asked) -> Option<Mode> {
        use Mode::*;
        match self.mode {
            // an emergency stop with the reset: the reset is not taken
            SafeStop(_) if asked.reset && !asked.emergency_stop => return Some(self.reset()),
            SafeStop(_) | Fault(_) => return None,
            _ => {}
        }
        if let Some(f) = self.master.as_ref().and_then(Cia402Master::config_failure) {
            return Some(Fault(StopCause::DriveConfig(f)));
        }
        if asked.emergency_stop {
            return Some(self.stop(StopCause::EmergencyStop));
        }
        if let Some(cause) = self.safety_violation() {
            return Some(self.stop(cause));
        }
        let l = self.limits;
        let all_alive = self
            .drives
            .iter()
            .all(|d| self.age(d.status_at) <= l.heartbeat)
            && self.age(self.sensor_at) <= l.heartbeat
            && self.age(self.pose_at) <= l.pose
            && self.master.as_ref().is_none_or(Cia402Master::all_started);
        let all_enabled = self
            .drives
            .iter()
            .all(|d| d.state == Some(DriveState::Enabled));
        // after a reset, a drive still in Fault has its fault cleared first (native drives)
        let none_faulted = self
            .drives
            .iter()
            .all(|d| d.state != Some(DriveState::Fault));
        let next = match self.mode {
            Boot => WaitForNodes,
            WaitForNodes if all_alive && none_faulted => Enabling,
            Enabling if all_enabled => Ready,
            Enabling if self.in_state() > l.enable => SafeStop(StopCause::EnableTimeout),
            // a stop that came with the start, or before it, is not for this run
            Ready if asked.start => Tracking,
            Tracking | Arrived if asked.stop => self.stop(StopCause::Requested),
            Tracking
                if self
                    .teleop
                    .is_some_and(|t| self.ticks.wrapping_sub(t.at) > l.deadman) =>
            {
                self.stop(StopCause::Deadman)
            }
            Arrived if asked.start => Tracking,
            Stopping { cause, brake } if self.stopped(&brake) => SafeStop(cause),
            _ => return None,
        };
        Some(next)
    }

    /// The host's reset from SafeStop: the stop forgotten, every drive to report again (native
    /// ones get their faults cleared while the node waits for them, CiA 402 ones are reset by
    /// NMT and configured again), then the start-up as at power-up.
    fn reset(&mut self) -> Mode {
        self.drives = [DriveView::default(); 4];
        if let Some(m) = self.master.as_mut() {
            m.restart();
        }
        Mode::Boot
    }

    /// The state a stop for `cause` goes to: Stopping (braking) for a category-1 cause while
    /// the drives are enabled and braking is possible, SafeStop otherwise. A stop already
    /// braking goes on braking; its cause stays the first fault (a fault during a requested
    /// stop becomes the cause).
    fn stop(&self, cause: StopCause) -> Mode {
        let (braking, first) = match self.mode {
            Mode::Stopping { cause: was, brake } if was != StopCause::Requested => {
                (Some(brake), was)
            }
            Mode::Stopping { brake, .. } => (Some(brake), cause),
            _ => (None, cause),
        };
        // CiA 402 drives stop themselves on an emergency stop (each by its quick stop ramp).
        let drives_stop = self.master.is_some() && first == StopCause::EmergencyStop;
        let cat1 =
            first.category(&self.config.stop_categories) == StopCategory::Cat1 && !drives_stop;
        match (self.brake_speeds(), braking) {
            (Some(_), Some(brake)) if self.stopped(&brake) => Mode::SafeStop(first),
            (Some(speeds), braking) if self.mode.enabled() && cat1 => Mode::Stopping {
                cause: first,
                brake: braking.unwrap_or_else(|| Brake::start(speeds)),
            },
            _ => Mode::SafeStop(first),
        }
    }

    /// Each wheel's speed for braking; `None` when braking is impossible (a side lost).
    fn brake_speeds(&self) -> Option<[f32; 4]> {
        let limit = self.limits.feedback;
        let known = self
            .drives
            .map(|d| (self.age(d.trusted_at) <= limit).then_some(d.speed_radps));
        brake_speeds(known)
    }

    /// The first broken safety rule, in the states where it applies.
    fn safety_violation(&self) -> Option<StopCause> {
        let enabling = matches!(self.mode, Mode::Enabling);
        if !(enabling || self.mode.enabled()) {
            return None;
        }
        if let Some(bus) = self.link.off_bus() {
            return Some(StopCause::BusOff(bus));
        }
        if let Some(cause) = self.master.as_ref().and_then(Cia402Master::violation) {
            return Some(cause);
        }
        let l = self.limits;
        for (d, view) in Drive::ALL.iter().zip(&self.drives) {
            if view.state == Some(DriveState::Fault) {
                return Some(StopCause::DriveFault(*d));
            }
            // While enabling, only the heartbeat counts: feedback may start with the enable.
            let feedback_late = self.age(view.feedback_at) > l.feedback;
            if !enabling && feedback_late {
                return Some(StopCause::FeedbackTimeout(*d));
            }
            if !enabling && self.age(view.trusted_at) > l.feedback {
                return Some(StopCause::MeasurementOutOfRange(*d));
            }
            if self.age(view.status_at) > l.heartbeat {
                return Some(StopCause::HeartbeatTimeout(d.node()));
            }
        }
        if self.age(self.pose_at) > l.pose {
            return Some(StopCause::PoseTimeout);
        }
        if self.age(self.sensor_at) > l.heartbeat {
            return Some(StopCause::HeartbeatTimeout(Node::PoseSensor));
        }
        None
    }

    /// Stopping with `brake` is over at standstill, or when it took too long.
    fn stopped(&self, brake: &Brake) -> bool {
        let dt = self.config.controller.dt;
        brake.at_standstill(&self.config.brake, dt) || self.in_state() > self.limits.stop
    }

    /// This tick's wheel torques: the controller while tracking, the brake while stopping,
    /// zero otherwise.
    fn torques(&mut self, routes: &mut impl RouteAccess) -> [f32; 4] {
        let dt = self.config.controller.dt;
        let speeds = self.drives.map(|d| d.speed_radps);
        self.estimator
            .on_wheel_speeds(speeds, &self.config.controller.vehicle);
        let measured = self.estimator.state();
        self.estimator.predict(dt);
        match self.mode {
            Mode::Tracking | Mode::Arrived => {
                let t = self.clock.t();
                self.clock.advance();
                let (Some(controller), Some(state)) = (self.controller.as_mut(), measured) else {
                    return [0.0; 4];
                };
                let measurement = Measurement {
                    t,
                    state,
                    omega: speeds,
                };
                let d = self.config.controller.vehicle.d;
                let q = &measurement.state;
                let step = match (self.posture.as_mut(), self.route.as_mut()) {
                    (Some((p, r)), _) => {
                        let cog = controller_core::kinematic::cog(d, q.x, q.y, q.theta);
                        let command = p.step(
                            &PostureGains::DEFAULT,
                            &[cog[0], cog[1], q.theta],
                            [q.v_x, q.w],
                        );
                        // Arrived while it holds the goal (no torque), Tracking while it moves
                        let holding = if command.is_some() {
                            Mode::Tracking
                        } else {
                            Mode::Arrived
                        };
                        self.mode.enter(holding, &mut self.entered_at, self.ticks);
                        let Some(eta_c) = command else {
                            self.last_poses = Some((r.q_d, [q.x, q.y, q.theta]));
                            return [0.0; 4];
                        };
                        // settling on the goal, the robot is all but at rest: no switching
                        controller.step_command(&measurement, eta_c, r, !p.settling())
                    }
                    (None, Some(cursor)) => {
                        let r = routes.with(|rt| cursor.next(rt.active(), d));
                        controller.step_to(&measurement, &r)
                    }
                    // velocity mode: the set-point, ramped through the command limits (its
                    // errors are none: it has no path)
                    (None, None) => match self.teleop.as_mut() {
                        Some(t) => {
                            let ramp = controller_core::kinematic::setpoint_ramp(
                                &self.config.controller.commands,
                            );
                            t.ramped =
                                controller_core::kinematic::ramp_toward(&ramp, t.eta, t.ramped, dt);
                            controller.step_command(&measurement, t.ramped, &t.reference, true)
                        }
                        None => controller.step(&measurement),
                    },
                };
                match step.outcome {
                    Ok(()) => {
                        let pose = [q.x, q.y, q.theta];
                        let q_d = if self.teleop.is_some() {
                            pose
                        } else {
                            step.q_d
                        };
                        self.last_poses = Some((q_d, pose));
                        if let Some(c) = self
                            .route
                            .as_ref()
                            .filter(|c| c.progress() == Progress::Ended)
                        {
                            // on its goal's approach: the posture law takes the robot onto the
                            // goal from the next tick; slowed by an underrun: braked there
                            match c.goal() {
                                Some(goal) => self.aim_at(goal, [q.v_x, q.w]),
                                None => {
                                    let stop = self.stop(StopCause::RouteUnderrun);
                                    self.mode.enter(stop, &mut self.entered_at, self.ticks);
                                }
                            }
                            self.route = None;
                        }
                        #[cfg(feature = "sim-diagnostics")]
                        {
                            self.last_measurement = Some(measurement);
                        }
                        step.torques
                    }
                    Err(_) => {
                        // Zero for this tick; braking from the next.
                        let stop = self.stop(StopCause::ControllerError);
                        self.mode.enter(stop, &mut self.entered_at, self.ticks);
                        [0.0; 4]
                    }
                }
            }
            Mode::Stopping { .. } => {
                let speeds = self.brake_speeds();
                let c = &self.config;
                match (&mut self.mode, speeds) {
                    (Mode::Stopping { brake, .. }, Some(speeds)) => {
                        brake.torques(&c.brake, &c.controller.vehicle, speeds, dt)
                    }
                    // A side lost while braking: torque off (SafeStop from the next tick).
                    _ => [0.0; 4],
                }
            }
            _ => [0.0; 4],
        }
    }

    /// Enable requests while enabling, disable requests once stopped, to each drive not yet
    /// in the wanted state, at 10 Hz.
    fn drive_controls(&mut self, out: &mut Outbox) {
        let (command, wanted) = match self.mode {
            Mode::Enabling => (DriveCommand::Enable, DriveState::Enabled),
            // after a reset: a faulted drive's fault cleared (the others are left alone)
            Mode::WaitForNodes
                if self
                    .drives
                    .iter()
                    .any(|d| d.state == Some(DriveState::Fault)) =>
            {
                (DriveCommand::ClearFault, DriveState::Disabled)
            }
            Mode::SafeStop(_) | Mode::Fault(_) => (DriveCommand::Disable, DriveState::Disabled),
            _ => return,
        };
        // (the phase in u32: past 49.7 days in one state one interval is short, harmlessly)
        if !(self.in_state() as u32).is_multiple_of(self.limits.ten_hz) {
            return;
        }
        for (drive, view) in Drive::ALL.iter().zip(self.drives) {
            if view.state != Some(wanted) || command == DriveCommand::Disable {
                let m = Message::DriveControl(DriveControl {
                    drive: *drive,
                    command,
                });
                self.send(out, m);
            }
        }
    }

    fn send(&mut self, out: &mut Outbox, message: Message) {
        // Values are in range by construction (torques are capped by the controller); a
        // message that still fails to encode is not sent, and the drives' command watchdogs
        // then zero their torque.
        if let Ok(frame) = self.tx.encode(&message) {
            out.push(Bus::Fdcan1, frame);
        }
    }
}

/// A count of periods as an f32, through a saturating u32: the FPU converts 32-bit integers,
/// a u64's conversion is a libcall (about 40 instructions on the Cortex-M4F, four times a
/// CiA 402 cycle). The gaps this measures are far under 2^32 periods (49.7 days at 1 kHz).
pub(crate) fn periods_f32(n: u64) -> f32 {
    u32::try_from(n).unwrap_or(u32::MAX) as f32
}

fn drive_mut(drives: &mut [DriveView; 4], drive: Drive) -> &mut DriveView {
    let [fl, rl, fr, rr] = drives;
    match drive {
        Drive::Fl => fl,
        Drive::Rl => rl,
        Drive::Fr => fr,
        Drive::Rr => rr,
    }
}

/// The path of a preset the host can choose (`None` for the uploaded route, a goal pose and
/// velocity mode).
pub fn path_of(t: Trajectory) -> Option<Path> {
    match t {
        Trajectory::PaperCircle => Some(Path::PAPER_CIRCLE),
        Trajectory::FigureEight => Some(Path::FIGURE_EIGHT),
        Trajectory::Line => Some(Path::LINE),
        Trajectory::Route | Trajectory::GoToPose | Trajectory::Velocity => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_outbox_counts_the_frames_it_has_no_room_for() {
        let mut out = Outbox::default();
        for _ in 0..25 {
            out.push(Bus::Fdcan1, CanFrame::EMPTY);
        }
        assert_eq!((out.frames().count(), out.overflowed), (20, 5));
        // a tick starts it afresh, and the App keeps the sum (none in a normal period)
        let mut app = App::new(AppConfig::paper());
        app.link.outbox_overflows = 5;
        app.tick_into(&mut out, &mut crate::mission::Routes::new());
        assert_eq!(out.overflowed, 0);
        assert_eq!(app.link().outbox_overflows, 5);
    }
}
