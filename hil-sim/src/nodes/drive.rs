//! A torque servo drive node: its state machine, command watchdog, fault reactions and
//! feedback, over the drive physics of `world::drive`.

use can_protocol::{
    CanFrame, DecodedFrame, Drive, DriveCommand, DriveFault, DriveFeedback, DriveState,
    DriveStatus, Message, Receiver, RxStats, Transmitter,
};

use can_protocol::spec::id;
use embedded_can::{Frame, Id};

use super::Period;
use crate::world::drive::{self, DriveParams, QuickStop};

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
    /// Its physics: torque limit, lag, encoder, quick stop.
    pub params: DriveParams,
}

impl DriveNode {
    /// The node of `drive` with the physics `params` and a command watchdog of `watchdog_s`.
    pub fn new(drive: Drive, watchdog_s: f64, params: DriveParams) -> Self {
        Self {
            drive,
            params,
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

    fn trip(&mut self, fault: DriveFault) {
        let p = &self.params;
        self.state = DriveState::Fault;
        self.fault = fault;
        self.quick_stop = None;
        self.torque.command(p, 0.0);
    }

    /// The IDs it acts on, which its CAN controller's acceptance filter passes (as a real
    /// drive's does): emergency stop, torque command, and its own drive control.
    pub fn accepted_ids(&self) -> [u16; 3] {
        let own = id::DRIVE_CONTROL + u16::from(self.drive.raw());
        [id::EMERGENCY_STOP, id::TORQUE_COMMAND, own]
    }

    /// A frame seen on the bus at time `t`, s: past the acceptance filter
    /// ([`DriveNode::accepted_ids`]), its receiver checks and counts it. `decoded` is the
    /// frame's decode when another node made it (else this one makes it there).
    pub fn on_frame(&mut self, frame: &CanFrame, decoded: &mut Option<DecodedFrame>, t: f64) {
        // borrowed, not copied: a copy of the 13 numbers was 50 instructions a frame
        let p = &self.params;
        let passes =
            matches!(frame.id(), Id::Standard(s) if self.accepted_ids().contains(&s.as_raw()));
        if !passes {
            return;
        }
        let decoded = decoded.get_or_insert_with(|| DecodedFrame::of(frame));
        let Ok(r) = self.rx.receive_decoded(decoded) else {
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

    /// The drive's frames for `period`, appended to `out`, at wheel angle `phi_rad`: feedback
    /// every period, status at 10 Hz (when the period says it is due); and its watchdog and
    /// injected faults.
    pub fn tick(&mut self, period: Period, phi_rad: f64, out: &mut Vec<CanFrame>) {
        let Period {
            t_s: t,
            len_s: period_s,
            status,
        } = period;
        let params = self.params;
        let p = &params;
        // an injected fault happens once: a fault cleared afterwards stays cleared
        if let Some((_, fault)) = self.fault_at.filter(|(at, _)| t >= *at) {
            self.fault_at = None;
            if self.state != DriveState::Fault {
                self.trip(fault);
            }
        }
        let sto_due = self
            .estop_at_s
            .is_some_and(|at| t - at >= p.estop_sto_delay_s);
        if sto_due && self.state == DriveState::Enabled {
            self.trip(DriveFault::EmergencyStop);
        }
        let counts = drive::encoder_counts(p, phi_rad);
        let before = self.counts_before.replace(counts).unwrap_or(counts);
        let speed = drive::encoder_speed(p, counts, before, period_s);
        self.last_speed_radps = speed;
        if self.state == DriveState::Enabled && t - self.last_command_s > self.watchdog_s {
            self.trip(DriveFault::CommandTimeout);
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
            return;
        }
        let drive = self.drive;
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
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use can_protocol::{DriveControl, EmergencyStop, Node, Receiver, TorqueCommand};

    const P: DriveParams = DriveParams::DEFAULT;
    const PERIOD: f64 = 1e-3;

    /// The period starting at `t`, without the status frame.
    fn period(t: f64) -> Period {
        Period {
            t_s: t,
            len_s: PERIOD,
            status: false,
        }
    }

    fn frame(tx: &mut Transmitter, m: Message) -> CanFrame {
        tx.encode(&m).unwrap()
    }

    /// An enabled FL drive.
    fn enabled(tx: &mut Transmitter) -> DriveNode {
        let mut d = DriveNode::new(Drive::Fl, 0.005, P);
        let enable = DriveControl {
            drive: Drive::Fl,
            command: DriveCommand::Enable,
        };
        d.on_frame(&frame(tx, Message::DriveControl(enable)), &mut None, 0.0);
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
            d.tick(period(t), phi, &mut vec![]);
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
        d.on_frame(&command(&mut tx, 40.0), &mut None, t);
        d.tick(period(t), phi, &mut vec![]);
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
            let mut frames = vec![];
            d.tick(period(k as f64 * PERIOD), phi, &mut frames);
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
        d.on_frame(
            &frame(&mut tx, Message::EmergencyStop(stop)),
            &mut None,
            0.0,
        );
        let mut t = 0.0;
        while t < P.estop_sto_delay_s - 0.01 {
            d.on_frame(&command(&mut tx, -20.0), &mut None, t);
            d.tick(period(t), 0.0, &mut vec![]);
            assert_eq!(d.state, DriveState::Enabled, "at {t} s");
            assert_eq!(d.torque.setpoint_nm, -20.0);
            t += PERIOD;
        }
        for _ in 0..20 {
            d.on_frame(&command(&mut tx, -20.0), &mut None, t);
            d.tick(period(t), 0.0, &mut vec![]);
            t += PERIOD;
        }
        assert_eq!(
            (d.state, d.fault),
            (DriveState::Fault, DriveFault::EmergencyStop)
        );
        assert_eq!(d.torque.setpoint_nm, 0.0);
    }
}
