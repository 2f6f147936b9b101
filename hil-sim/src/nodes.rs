//! The bus nodes the simulator stands in for: four torque servo drives, the pose sensor and
//! the host. Each speaks can-protocol through its own transmitter and receiver, so a bad frame
//! is rejected and counted by the node that receives it, as on the robot.

use can_protocol::{
    CanFrame, ControllerState, Drive, DriveCommand, DriveFault, DriveFeedback, DriveState,
    DriveStatus, EmergencyStop, Message, MissionCommand, Node, Pose, Receiver, RxStats,
    SensorState, SensorStatus, Transmitter, YawRate,
};

use crate::drive::{self, DriveParams, QuickStop};
use crate::plant::PlantState;
use crate::rng::Rng;

/// A torque servo drive: its state machine, command watchdog and feedback.
///
/// Its own safety reactions, as real servo drives have them:
/// - **command watchdog:** no valid torque command for `watchdog_s` latches CommandTimeout, and
///   the fault reaction brakes the wheel down a quick-stop ramp to standstill (its own speed
///   loop on its encoder), then holds zero torque;
/// - **emergency stop:** a frame on 0x000 lets the controller brake for at most
///   `estop_sto_delay_s` (SS1-t), then latches EmergencyStop with the torque off;
/// - an injected over-current fault cuts the torque at once.
pub struct DriveNode {
    pub drive: Drive,
    pub state: DriveState,
    pub fault: DriveFault,
    /// The physical torque loop (limit, quantisation, lag).
    pub torque: drive::Drive,
    rx: Receiver,
    tx: Transmitter,
    /// When the last valid torque command arrived, s.
    last_command_s: f64,
    watchdog_s: f64,
    /// From this time on the node sends nothing (it still listens).
    pub silent_from_s: Option<f64>,
    /// At this time the node latches this fault.
    pub fault_at: Option<(f64, DriveFault)>,
    counts_before: Option<i64>,
    /// The encoder speed of the last feedback, rad/s.
    pub last_speed_radps: f64,
    /// The quick-stop fault reaction, while it runs.
    pub quick_stop: Option<QuickStop>,
    /// When the first emergency-stop frame arrived, s.
    estop_at_s: Option<f64>,
    /// Feedback frames sent with the speed at its range end, flagged.
    pub clamped_speeds: u64,
}

impl DriveNode {
    pub fn new(drive: Drive, watchdog_s: f64) -> Self {
        Self {
            drive,
            state: DriveState::Disabled,
            fault: DriveFault::None,
            torque: drive::Drive::default(),
            // Up to 4 lost commands pass the counter check; the watchdog decides.
            rx: Receiver::new(4),
            tx: Transmitter::default(),
            last_command_s: f64::NEG_INFINITY,
            watchdog_s,
            silent_from_s: None,
            fault_at: None,
            counts_before: None,
            last_speed_radps: 0.0,
            quick_stop: None,
            estop_at_s: None,
            clamped_speeds: 0,
        }
    }

    pub fn rx_stats(&self) -> RxStats {
        self.rx.stats()
    }

    fn trip(&mut self, fault: DriveFault, p: &DriveParams) {
        self.state = DriveState::Fault;
        self.fault = fault;
        self.quick_stop = None;
        self.torque.command(p, 0.0);
    }

    /// A frame seen on the bus at time `t`, s.
    pub fn on_frame(&mut self, frame: &CanFrame, t: f64, p: &DriveParams) {
        let Ok(r) = self.rx.receive(frame) else {
            return;
        };
        match r.message {
            Message::EmergencyStop(_) => {
                self.estop_at_s.get_or_insert(t);
            }
            Message::TorqueCommand(c) => {
                self.last_command_s = t;
                let tau = c.torque_nm[self.drive as usize];
                if self.state == DriveState::Enabled {
                    self.torque.command(p, f64::from(tau));
                } else if self.quick_stop.is_none() {
                    self.torque.command(p, 0.0);
                }
            }
            Message::DriveControl(c) if c.drive == self.drive => match (c.command, self.state) {
                (DriveCommand::Enable, DriveState::Disabled) => {
                    self.state = DriveState::Enabled;
                    // The watchdog starts with the enable.
                    self.last_command_s = t;
                }
                (DriveCommand::Disable, DriveState::Enabled) => {
                    self.state = DriveState::Disabled;
                    self.torque.command(p, 0.0);
                }
                (DriveCommand::ClearFault, DriveState::Fault) => {
                    self.state = DriveState::Disabled;
                    self.fault = DriveFault::None;
                    self.quick_stop = None;
                    self.torque.command(p, 0.0);
                }
                _ => {}
            },
            _ => {}
        }
    }

    /// The drive's frames for the period starting at `t`: feedback every period, status at
    /// 10 Hz (when `status` is set); and its watchdog and injected faults.
    pub fn tick(
        &mut self,
        t: f64,
        period_s: f64,
        phi_rad: f64,
        status: bool,
        p: &DriveParams,
    ) -> Vec<CanFrame> {
        if let Some((at, fault)) = self.fault_at {
            if t >= at && self.state != DriveState::Fault {
                self.trip(fault, p);
            }
        }
        let sto_due = self
            .estop_at_s
            .is_some_and(|at| t - at >= p.estop_sto_delay_s);
        if sto_due && self.state == DriveState::Enabled {
            self.trip(DriveFault::EmergencyStop, p);
        }
        let counts = drive::encoder_counts(p, phi_rad);
        let before = self.counts_before.replace(counts).unwrap_or(counts);
        let speed = drive::encoder_speed(p, counts, before, period_s);
        self.last_speed_radps = speed;
        if self.state == DriveState::Enabled && t - self.last_command_s > self.watchdog_s {
            self.trip(DriveFault::CommandTimeout, p);
            self.quick_stop = Some(QuickStop::start(speed));
        }
        if let Some(q) = self.quick_stop.as_mut() {
            let tau = q.torque(p, speed, period_s);
            self.torque.command(p, tau.unwrap_or(0.0));
            if tau.is_none() {
                self.quick_stop = None;
            }
        }
        if self.silent_from_s.is_some_and(|s| t >= s) {
            return vec![];
        }
        let drive = self.drive;
        let mut out = vec![];
        // A speed beyond the signal's range goes out at the range's end, flagged: the drive
        // never falls silent because of what it measures.
        let range = &can_protocol::spec::FEEDBACK_SPEED;
        let speed_clamped = !(range.min()..=range.max()).contains(&(speed as f32));
        let sent = (speed as f32).clamp(range.min(), range.max());
        self.clamped_speeds += u64::from(speed_clamped);
        let feedback = DriveFeedback {
            drive,
            state: self.state,
            speed_radps: sent,
            speed_clamped,
            torque_nm: self.torque.applied_nm as f32,
        };
        out.extend(
            self.tx
                .encode::<CanFrame>(&Message::DriveFeedback(feedback))
                .ok(),
        );
        if status {
            let angle = phi_rad.rem_euclid(std::f64::consts::TAU) as f32;
            let s = DriveStatus {
                drive,
                state: self.state,
                fault: self.fault,
                angle_rad: angle,
            };
            out.extend(self.tx.encode::<CanFrame>(&Message::DriveStatus(s)).ok());
        }
        out
    }
}

/// Pose sensor settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseSensorParams {
    /// Pose and yaw-rate frames per second.
    pub rate_hz: f64,
    /// Time from measurement to the frame entering the bus, s.
    pub latency_s: f64,
}

/// The pose sensor node: measures the COM pose with noise, sends it after its latency.
pub struct PoseSensorNode {
    pub params: PoseSensorParams,
    tx: Transmitter,
    /// Measured, not yet sent: (send time, frames).
    pending: Vec<(f64, [Message; 2])>,
    next_sample_s: f64,
    /// No measurements in this window (time since power-up), s.
    pub dropout: Option<(f64, f64)>,
}

impl PoseSensorNode {
    pub fn new(params: PoseSensorParams) -> Self {
        Self {
            params,
            tx: Transmitter::default(),
            pending: vec![],
            next_sample_s: 0.0,
            dropout: None,
        }
    }

    /// Frames for the period starting at `t`: samples due, sent once their latency has passed,
    /// and the heartbeat at 10 Hz.
    pub fn tick(
        &mut self,
        t: f64,
        s: &PlantState,
        noise: &crate::scenario::Noise,
        rng: &mut Rng,
        status: bool,
    ) -> Vec<CanFrame> {
        let eps = 1e-9;
        if t + eps >= self.next_sample_s {
            self.next_sample_s += 1.0 / self.params.rate_hz;
            let out = self.dropout.is_some_and(|(a, b)| t >= a && t < b);
            if !out {
                let theta = s.theta + rng.normal(noise.theta_rad);
                let pose = Pose {
                    x_m: (s.x + rng.normal(noise.position_m)) as f32,
                    y_m: (s.y + rng.normal(noise.position_m)) as f32,
                    theta_rad: controller_core::math::wrap_angle(theta as f32),
                };
                let yaw = YawRate {
                    w_radps: (s.w + rng.normal(noise.w_radps)) as f32,
                };
                let due = t + self.params.latency_s;
                self.pending
                    .push((due, [Message::Pose(pose), Message::YawRate(yaw)]));
            }
        }
        let mut out = vec![];
        let (due, later): (Vec<_>, Vec<_>) =
            self.pending.drain(..).partition(|(at, _)| *at <= t + eps);
        self.pending = later;
        for (_, messages) in due {
            for m in messages {
                out.extend(self.tx.encode::<CanFrame>(&m).ok());
            }
        }
        if status {
            let s = SensorStatus {
                state: SensorState::Valid,
            };
            out.extend(self.tx.encode::<CanFrame>(&Message::SensorStatus(s)).ok());
        }
        out
    }
}

/// The host: starts tracking once the controller reports Ready; sends an emergency stop when
/// the scenario says so.
pub struct HostNode {
    tx: Transmitter,
    rx: Receiver,
    started: bool,
    pub emergency_stop_at_s: Option<f64>,
    stopped: bool,
}

impl HostNode {
    pub fn new() -> Self {
        Self {
            tx: Transmitter::default(),
            rx: Receiver::new(2),
            started: false,
            emergency_stop_at_s: None,
            stopped: false,
        }
    }

    pub fn rx_stats(&self) -> RxStats {
        self.rx.stats()
    }

    /// Whether it has sent the start command.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Frames for this period, given the frames it saw.
    pub fn tick(&mut self, seen: &[CanFrame], tracking_t: Option<f64>) -> Vec<CanFrame> {
        let mut out = vec![];
        for f in seen {
            if let Ok(r) = self.rx.receive(f) {
                if let Message::ControllerStatus(s) = r.message {
                    if s.state == ControllerState::Ready && !self.started {
                        self.started = true;
                        out.extend(
                            self.tx
                                .encode::<CanFrame>(&Message::MissionCommand(MissionCommand::Start))
                                .ok(),
                        );
                    }
                }
            }
        }
        if let (Some(at), Some(t)) = (self.emergency_stop_at_s, tracking_t) {
            if t >= at && !self.stopped {
                self.stopped = true;
                let stop = EmergencyStop { source: Node::Host };
                out.extend(
                    self.tx
                        .encode::<CanFrame>(&Message::EmergencyStop(stop))
                        .ok(),
                );
            }
        }
        out
    }
}

impl Default for HostNode {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use can_protocol::{DriveControl, Receiver, TorqueCommand};

    const P: DriveParams = DriveParams::DEFAULT;
    const PERIOD: f64 = 1e-3;

    fn frame(tx: &mut Transmitter, m: Message) -> CanFrame {
        tx.encode(&m).unwrap()
    }

    /// An enabled FL drive.
    fn enabled(tx: &mut Transmitter) -> DriveNode {
        let mut d = DriveNode::new(Drive::Fl, 0.005);
        let enable = DriveControl {
            drive: Drive::Fl,
            command: DriveCommand::Enable,
        };
        d.on_frame(&frame(tx, Message::DriveControl(enable)), 0.0, &P);
        assert_eq!(d.state, DriveState::Enabled);
        d
    }

    fn command(tx: &mut Transmitter, tau: f32) -> CanFrame {
        frame(
            tx,
            Message::TorqueCommand(TorqueCommand {
                torque_nm: [tau; 4],
            }),
        )
    }

    #[test]
    fn a_fired_watchdog_brakes_the_wheel_to_standstill_then_holds_zero_torque() {
        let mut tx = Transmitter::default();
        let mut d = enabled(&mut tx);
        // The wheel of a quarter of the robot (I_w + m r^2 / 4 = 1.6 kg m^2) at 2.5 rad/s.
        let (inertia, mut omega, mut phi) = (1.6, 2.5, 0.0);
        let mut t = 0.0;
        let mut braked = false;
        for _ in 0..2000 {
            d.tick(t, PERIOD, phi, false, &P);
            if d.state == DriveState::Fault && d.quick_stop.is_some() {
                braked = true;
                assert!(d.torque.setpoint_nm <= 0.0, "brakes against the motion");
            }
            omega += d.torque.setpoint_nm / inertia * PERIOD;
            phi += omega * PERIOD;
            t += PERIOD;
        }
        assert!(braked);
        assert_eq!(d.fault, DriveFault::CommandTimeout);
        assert!(omega.abs() < 0.05, "{omega} rad/s");
        assert_eq!(d.torque.setpoint_nm, 0.0);
        // Commands that come back later do not drive a faulted wheel.
        d.on_frame(&command(&mut tx, 40.0), t, &P);
        d.tick(t, PERIOD, phi, false, &P);
        assert_eq!(d.torque.setpoint_nm, 0.0);
    }

    #[test]
    fn a_speed_past_its_range_is_sent_at_the_range_end_flagged_and_counted() {
        let mut tx = Transmitter::default();
        let mut d = enabled(&mut tx);
        let mut rx = Receiver::new(4);
        let mut phi = 0.0;
        for k in 0..5 {
            // 45 rad/s: past the 40.95 rad/s of the signal.
            let frames = d.tick(k as f64 * PERIOD, PERIOD, phi, false, &P);
            phi += 45.0 * PERIOD;
            let fb = frames
                .iter()
                .find_map(|f| match rx.receive(f).map(|r| r.message) {
                    Ok(Message::DriveFeedback(fb)) => Some(fb),
                    _ => None,
                })
                .expect("a feedback frame every period");
            if k > 0 {
                assert!(fb.speed_clamped && fb.speed_radps == 40.95, "{fb:?}");
            }
        }
        assert_eq!(d.clamped_speeds, 4);
    }

    #[test]
    fn an_emergency_stop_leaves_the_controller_its_braking_time_then_cuts_the_torque() {
        let mut tx = Transmitter::default();
        let mut d = enabled(&mut tx);
        let stop = EmergencyStop { source: Node::Host };
        d.on_frame(&frame(&mut tx, Message::EmergencyStop(stop)), 0.0, &P);
        let mut t = 0.0;
        while t < P.estop_sto_delay_s - 0.01 {
            d.on_frame(&command(&mut tx, -20.0), t, &P);
            d.tick(t, PERIOD, 0.0, false, &P);
            assert_eq!(d.state, DriveState::Enabled, "at {t} s");
            assert_eq!(d.torque.setpoint_nm, -20.0);
            t += PERIOD;
        }
        for _ in 0..20 {
            d.on_frame(&command(&mut tx, -20.0), t, &P);
            d.tick(t, PERIOD, 0.0, false, &P);
            t += PERIOD;
        }
        assert_eq!(
            (d.state, d.fault),
            (DriveState::Fault, DriveFault::EmergencyStop)
        );
        assert_eq!(d.torque.setpoint_nm, 0.0);
    }
}
