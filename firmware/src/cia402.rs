//! The CiA 402 drive profile: the controller as CANopen master of four off-the-shelf torque
//! servo drives, two on each of FDCAN1 and FDCAN2 (`can_protocol::canopen::layout`).
//!
//! Start: NMT reset communication to every node, then each drive on its own: its boot-up
//! message (none within `boot_timeout_periods`: that drive is reset again, alone), the configuration of `layout::config_step` by SDO (one request at a time, each
//! answer checked; a refusal, a failed check or no answer within `sdo_timeout_periods` after
//! `sdo_retries` repeats is a Fault naming the object), NMT start (again after a heartbeat that
//! says pre-operational before the drive's first TPDO: the start was lost). Each period, in this order on each bus: the RPDO of
//! each started drive (controlword and target torque for the next SYNC), then SYNC; the
//! drives' TPDOs answer the SYNC and are read before the next period's compute. The
//! controller's heartbeat goes out every `layout::MASTER_HEARTBEAT_MS`.
//!
//! What stops the robot, besides the application's rules on feedback and heartbeats: an EMCY
//! with an error code, a statusword in Fault, a boot-up message from a drive once it was
//! started (it lost its mapping), a configuration failure, a torque the drive's per-mille range
//! cannot carry.

use can_protocol::canopen::cia402::{Command, State as State402};
use can_protocol::canopen::layout::{self, config_step, Bus, ConfigStep, Expect, LostController};
use can_protocol::canopen::sdo::{SdoClient, SdoDone, SdoError};
use can_protocol::canopen::{
    decode, encode, Function, Message, NmtCommand, NmtState, NodeId, PdoNumber, SdoAbort,
    SdoRequest, SdoResponse,
};
use can_protocol::{CanFrame, Drive, DriveState};
use embedded_can::{Frame, Id, StandardId};

/// The CiA 402 profile's settings: what the firmware must know of its drives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cia402Config {
    /// Motor turns per wheel turn.
    pub gear_ratio: f32,
    /// 0x606C (velocity actual) units per rad/s at the motor: 1000 for milli-rad/s.
    pub velocity_units_per_radps: f32,
    /// An SDO request may wait this many control periods for its answer.
    pub sdo_timeout_periods: u32,
    /// A request that timed out is sent again this many times before the drive has failed (a
    /// lost frame is no fault).
    pub sdo_retries: u8,
    /// A drive not booted this many control periods after its NMT reset is reset again (reset
    /// communication, to that node alone): the reset or the boot-up may have been lost, a
    /// frame refused by the transmitter or lost on the bus, and a drive that is not there yet
    /// boots whenever it comes.
    pub boot_timeout_periods: u32,
    /// The wheel torque limit the drives are configured to (0x6072), N m.
    pub tau_max_nm: f32,
    /// A TPDO's wheel speed past this, rad/s, is not plausible and is dropped.
    pub max_wheel_speed_radps: f32,
    /// Nor is a wheel speed that changed faster than this since the last one taken, rad/s^2.
    pub max_wheel_accel_radps2: f32,
    /// What each drive does by itself when it loses the controller (0x6007).
    pub lost_controller: LostController,
}

impl Cia402Config {
    /// Drives set up like hil-sim's emulated ones: 50:1, milli-rad/s, 150 N m at the wheel;
    /// 50 ms for an SDO answer.
    pub const DEFAULT: Self = Self {
        gear_ratio: 50.0,
        velocity_units_per_radps: 1000.0,
        sdo_timeout_periods: 50,
        sdo_retries: 3,
        boot_timeout_periods: 1000,
        tau_max_nm: controller_core::presets::TAU_MAX_NM,
        // the drives' no-load speed is 30 rad/s at the wheel; 150 N m on a free wheel of the
        // paper's 0.1 kg m^2 inertia... and the robot's quarter mass is ~400 rad/s^2: 2000
        max_wheel_speed_radps: 45.0,
        max_wheel_accel_radps2: 2000.0,
        lost_controller: LostController::QuickStop,
    };
}

/// Why a drive could not be configured: the object, and the abort code (the drive's;
/// `DeviceIncompatible` for a value that failed its check; `Timeout` for no answer).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ConfigFailure {
    pub drive: Drive,
    pub index: u16,
    pub sub: u8,
    pub abort: u32,
}

/// Where one drive is in its start-up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// Waiting for its boot-up message.
    Booting,
    /// At configuration step `step`.
    Configuring { step: u16 },
    /// Configured, NMT start sent: its PDOs flow.
    Started,
    /// Its configuration failed.
    Failed(ConfigFailure),
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Link {
    drive: Drive,
    /// Its bus, and its RPDO1's identifier.
    bus: Bus,
    rpdo1: Option<StandardId>,
    phase: Phase,
    sdo: SdoClient,
    /// Periods the outstanding SDO request has waited.
    waited: u32,
    /// Times the current step's request timed out.
    retried: u8,
    /// Per mille of 0x6076 (the rated torque at the motor) per N m at the wheel, once 0x6076
    /// is read.
    per_mille_per_nm: f32,
    /// The 0x6072 limit, per mille of the rated torque: set with it.
    max_per_mille: u16,
    /// The last statusword's state.
    state: Option<State402>,
    /// The first EMCY with an error code.
    emcy: Option<u16>,
    /// A boot-up came after it was started.
    rebooted: bool,
    /// Started, but its heartbeat says pre-operational and no TPDO came yet: the NMT start was
    /// lost, and goes again in the next period.
    start_again: bool,
    /// The last wheel speed taken, rad/s, and the tick it came.
    speed: Option<(f32, u64)>,
    /// The last TPDO's statusword said Fault, not yet confirmed by a second one or an EMCY.
    fault_pending: bool,
    /// TPDOs in a row out of Operation Enabled while torque was asked.
    dropped_out: u8,
}

/// What a frame told of a drive, for the application's view of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Seen {
    /// TPDO1: the drive's state and wheel speed, rad/s.
    Feedback {
        drive: Drive,
        state: DriveState,
        speed_radps: f32,
    },
    /// A heartbeat or boot-up: the drive is alive.
    Alive(Drive),
}

/// What the application asks of every drive this period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Ask {
    /// Walk each drive to Operation Enabled, no torque.
    Enable,
    /// Operation Enabled with these wheel torques [fl, rl, fr, rr], N m.
    Torque([f32; 4]),
    /// Quick stop, each by its own ramp.
    QuickStop,
    /// Power stage off.
    Disable,
}

/// The master of the four drives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cia402Master {
    config: Cia402Config,
    links: [Link; 4],
    /// Periods since the start (u64: never wraps, so the start's NMT reset comes once).
    ticks: u64,
    /// A torque the per-mille range could not carry was asked for.
    torque_out_of_range: bool,
    /// TPDOs dropped: a statusword of no state, a speed past its bounds.
    rejected: u32,
    /// Torque was asked last period.
    asked_torque: bool,
    /// The NMT command every node gets at the start: reset communication at power-up, reset
    /// node (the drives' faults too) after the host's reset.
    start_with: NmtCommand,
    /// The control period, s.
    dt: f32,
    /// The SYNC frame, sent every period on each bus.
    sync: Option<CanFrame>,
}

/// The statusword and velocity of a TPDO1 as `pdo::TPDO1` maps it: bytes 0-1, 4-7 of 8.
fn tpdo1(data: &[u8]) -> Option<(u16, i32)> {
    let &[s0, s1, _, _, v0, v1, v2, v3] = data else {
        return None;
    };
    Some((
        u16::from_le_bytes([s0, s1]),
        i32::from_le_bytes([v0, v1, v2, v3]),
    ))
}

impl Cia402Master {
    /// The master of drives set up by `config`, ticked every `dt` seconds.
    pub fn new(config: Cia402Config, dt: f32) -> Self {
        let link = |drive: Drive| Link {
            drive,
            bus: Bus::of(drive),
            rpdo1: StandardId::new(
                Function::Rpdo(PdoNumber::P1, layout::drive_node(drive)).cob_id(),
            ),
            phase: Phase::Booting,
            sdo: SdoClient::new(layout::drive_node(drive)),
            waited: 0,
            retried: 0,
            per_mille_per_nm: 0.0,
            max_per_mille: 0,
            state: None,
            emcy: None,
            rebooted: false,
            start_again: false,
            speed: None,
            fault_pending: false,
            dropped_out: 0,
        };
        Self {
            config,
            links: [Drive::Fl, Drive::Rl, Drive::Fr, Drive::Rr].map(link),
            ticks: 0,
            torque_out_of_range: false,
            rejected: 0,
            asked_torque: false,
            start_with: NmtCommand::ResetCommunication,
            dt,
            sync: encode(&Message::Sync).ok(),
        }
    }

    /// Starts over, for the host's reset from SafeStop: every drive reset by NMT (reset node:
    /// its faults cleared, its configuration lost), then booted and configured as at power-up.
    pub fn restart(&mut self) {
        *self = Self {
            start_with: NmtCommand::ResetNode,
            ..Self::new(self.config, self.dt)
        };
    }

    /// Every drive configured and started.
    pub fn all_started(&self) -> bool {
        self.links.iter().all(|l| l.phase == Phase::Started)
    }

    /// The first drive fault that stops the robot: a reboot, an EMCY.
    pub fn violation(&self) -> Option<crate::StopCause> {
        use crate::StopCause;
        if self.torque_out_of_range {
            return Some(StopCause::ControllerError);
        }
        self.links.iter().find_map(|l| match (l.rebooted, l.emcy) {
            (true, _) => Some(StopCause::DriveRebooted(l.drive)),
            (false, Some(code)) => Some(StopCause::DriveEmcy {
                drive: l.drive,
                code,
            }),
            // out of Operation Enabled for two TPDOs while it should follow its torque: no
            // torque comes from it any more
            _ if l.dropped_out >= 2 => Some(StopCause::DriveFault(l.drive)),
            _ => None,
        })
    }

    /// A drive's failed configuration.
    pub fn config_failure(&self) -> Option<ConfigFailure> {
        self.links.iter().find_map(|l| match l.phase {
            Phase::Failed(f) => Some(f),
            _ => None,
        })
    }

    /// TPDOs dropped as implausible.
    pub fn rejected(&self) -> u32 {
        self.rejected
    }

    /// A received frame; what it tells of a drive. CANopen has no end-to-end check, so a TPDO
    /// is taken only when it is plausible: a statusword of a CiA 402 state, a wheel speed within
    /// its bound and within what the wheel can gain since the last one; a statusword in Fault
    /// counts when a second TPDO or an EMCY confirms it (a drive's fault sends both).
    pub fn on_frame(&mut self, frame: &impl Frame) -> Option<Seen> {
        // TPDO1, four in every period, straight from the frame's bytes
        let Id::Standard(id) = frame.id() else {
            return None;
        };
        if let Some(Function::Tpdo(PdoNumber::P1, node)) = Function::of_cob_id(id.as_raw()) {
            return (!frame.is_remote_frame())
                .then(|| self.on_tpdo1(node, frame.data()))
                .flatten();
        }
        let c = self.config;
        let m = decode(frame).ok()?;
        let (drive, l) = match m {
            Message::Heartbeat(node, _)
            | Message::Emcy(node, _)
            | Message::SdoResponse(node, _) => {
                let d = layout::drive_at(node)?;
                (d, self.links.get_mut(d as usize)?)
            }
            _ => return None,
        };
        match m {
            Message::Heartbeat(_, NmtState::BootUp) => {
                match l.phase {
                    Phase::Booting => {
                        l.phase = Phase::Configuring { step: 0 };
                        l.waited = 0;
                    }
                    Phase::Started => l.rebooted = true,
                    _ => {}
                }
                Some(Seen::Alive(drive))
            }
            Message::Heartbeat(_, NmtState::PreOperational) => {
                l.start_again = l.phase == Phase::Started && l.state.is_none();
                Some(Seen::Alive(drive))
            }
            Message::Heartbeat(..) => Some(Seen::Alive(drive)),
            Message::Emcy(_, e) if e.is_error() => {
                l.emcy.get_or_insert(e.code);
                None
            }
            Message::SdoResponse(_, r) => {
                on_sdo(l, r, &c);
                None
            }
            _ => None,
        }
    }

    /// A TPDO1 of `node` with the bytes `data`, taken when plausible.
    fn on_tpdo1(&mut self, node: NodeId, data: &[u8]) -> Option<Seen> {
        let (c, dt, now) = (self.config, self.dt, self.ticks);
        let drive = layout::drive_at(node)?;
        let l = self.links.get_mut(drive as usize)?;
        let plausible = tpdo1(data).and_then(|(status, velocity)| {
            let state = State402::of_statusword(status).ok()?;
            let speed = velocity as f32 / (c.velocity_units_per_radps * c.gear_ratio);
            let gain = l.speed.map_or(f32::INFINITY, |(s, at)| {
                (speed - s).abs() / crate::app::periods_f32((now - at).max(1))
            });
            let ok = speed.abs() <= c.max_wheel_speed_radps
                && (gain.is_infinite() || gain <= c.max_wheel_accel_radps2 * dt);
            ok.then_some((state, speed))
        });
        let Some((state, speed)) = plausible else {
            self.rejected = self.rejected.saturating_add(1);
            return None;
        };
        let faulty = state.drive_state() == DriveState::Fault;
        let confirmed = !faulty || l.fault_pending || l.emcy.is_some();
        l.fault_pending = faulty && !confirmed;
        let state = match (confirmed, l.state) {
            (false, Some(before)) => before,
            _ => state,
        };
        l.state = Some(state);
        l.speed = Some((speed, now));
        let out = self.asked_torque && state != State402::OperationEnabled;
        l.dropped_out = if out {
            l.dropped_out.saturating_add(1)
        } else {
            0
        };
        Some(Seen::Feedback {
            drive,
            state: state.drive_state(),
            speed_radps: speed,
        })
    }

    /// A wheel torque in per mille of a drive's rated torque, `per_nm` per mille per N m;
    /// `None` outside what its 0x6072 limit `max` carries (never clamped).
    fn per_mille(per_nm: f32, max: u16, tau_nm: f32) -> Option<i16> {
        let p = tau_nm * per_nm;
        // to the nearest (`as i32` is one saturating conversion; NaN fails the range check)
        let rounded = if p < 0.0 { p - 0.5 } else { p + 0.5 } as i32;
        let fits = p.abs() <= f32::from(max) + 0.5;
        fits.then(|| i16::try_from(rounded).ok()).flatten()
    }

    /// This period's frames, `push(bus, frame)` in the order they go out on each bus.
    pub fn tick(&mut self, ask: Ask, mut push: impl FnMut(Bus, CanFrame)) {
        self.asked_torque = matches!(ask, Ask::Torque(_));
        fn send(push: &mut impl FnMut(Bus, CanFrame), bus: Bus, m: Message) {
            if let Ok(f) = encode::<CanFrame>(&m) {
                push(bus, f);
            }
        }
        if self.ticks == 0 {
            // Every node from the start, whatever it did before: a boot-up before this one
            // does not count, the one after it starts the drive's configuration.
            for bus in Bus::ALL {
                let reset = Message::Nmt {
                    command: self.start_with,
                    node: None,
                };
                send(&mut push, bus, reset);
            }
            for l in &mut self.links {
                l.phase = Phase::Booting;
            }
        }
        for k in 0..self.links.len() {
            let Some(&Link {
                bus,
                rpdo1,
                phase,
                state,
                per_mille_per_nm,
                max_per_mille,
                ..
            }) = self.links.get(k)
            else {
                continue;
            };
            match phase {
                Phase::Configuring { step } => {
                    if let Some(m) = self.configure(k, step) {
                        send(&mut push, bus, m);
                    }
                }
                Phase::Started => {
                    if let Some(l) = self.links.get_mut(k).filter(|l| l.start_again) {
                        l.start_again = false;
                        let start = Message::Nmt {
                            command: NmtCommand::Start,
                            node: Some(layout::drive_node(l.drive)),
                        };
                        send(&mut push, bus, start);
                    }
                    let (command, tau) = match ask {
                        Ask::Enable => (state.and_then(State402::toward_enabled), None),
                        Ask::Torque(t) => (Some(Command::EnableOperation), t.get(k).copied()),
                        Ask::QuickStop => (Some(Command::QuickStop), None),
                        Ask::Disable => (Some(Command::DisableVoltage), None),
                    };
                    let target = match tau {
                        Some(t) => Self::per_mille(per_mille_per_nm, max_per_mille, t)
                            .unwrap_or_else(|| {
                                self.torque_out_of_range = true;
                                0
                            }),
                        None => 0,
                    };
                    let word = command.map_or(Command::DisableVoltage.word(), Command::word);
                    let [c0, c1] = word.to_le_bytes();
                    let [t0, t1] = target.to_le_bytes();
                    // RPDO1 as `pdo::RPDO1` maps it: controlword, target torque
                    if let Some(f) = rpdo1.and_then(|id| CanFrame::new(id, &[c0, c1, t0, t1])) {
                        push(bus, f);
                    }
                }
                Phase::Booting => {
                    if let Some(m) = self.boot_wait(k) {
                        send(&mut push, bus, m);
                    }
                }
                Phase::Failed(_) => {}
            }
        }
        // (the low 32 bits: a u64 division is a libcall on the Cortex-M4F; at the wrap, every
        // 49.7 days, one beat comes early)
        let beat = (self.ticks as u32).is_multiple_of(u32::from(layout::MASTER_HEARTBEAT_MS));
        for bus in Bus::ALL {
            if let Some(f) = self.sync {
                push(bus, f);
            }
            if beat {
                send(
                    &mut push,
                    bus,
                    Message::Heartbeat(NodeId::MASTER, NmtState::Operational),
                );
            }
        }
        self.ticks += 1;
    }

    /// One more period without drive `k`'s boot-up: past the boot time-out, its NMT reset
    /// again.
    fn boot_wait(&mut self, k: usize) -> Option<Message> {
        let timeout = self.config.boot_timeout_periods;
        let link = self.links.get_mut(k)?;
        link.waited += 1;
        if link.waited < timeout {
            return None;
        }
        link.waited = 0;
        Some(Message::Nmt {
            command: NmtCommand::ResetCommunication,
            node: Some(layout::drive_node(link.drive)),
        })
    }

    /// The frame that moves drive `k`'s configuration on: the next SDO request, NMT start after
    /// the last, an abort on a time-out (the drive then failed).
    fn configure(&mut self, k: usize, step: u16) -> Option<Message> {
        let (timeout, retries) = (self.config.sdo_timeout_periods, self.config.sdo_retries);
        let link = self.links.get_mut(k)?;
        if link.sdo.busy() {
            link.waited += 1;
            if link.waited <= timeout {
                return None;
            }
            let (e, abort) = link.sdo.time_out()?;
            link.waited = 0;
            if link.retried < retries {
                // the abort now, the same step again next period
                link.retried += 1;
                return Some(abort);
            }
            if let SdoError::Timeout { index, sub, .. } = e {
                link.phase = Phase::Failed(ConfigFailure {
                    drive: link.drive,
                    index,
                    sub,
                    abort: SdoAbort::Timeout.code(),
                });
            }
            return Some(abort);
        }
        let lost = self.config.lost_controller;
        let request = match config_step(link.drive, usize::from(step), link.max_per_mille, lost) {
            Some(ConfigStep::Read { index, sub, .. }) => SdoRequest::Upload { index, sub },
            Some(ConfigStep::Write(r)) => r,
            None => {
                link.phase = Phase::Started;
                return Some(Message::Nmt {
                    command: NmtCommand::Start,
                    node: Some(layout::drive_node(link.drive)),
                });
            }
        };
        link.sdo.request(request).ok()
    }
}

/// The 0x6072 limit that `c.tau_max_nm` at the wheel is, `per_nm` per mille of the rated
/// torque per N m (0 when it does not fit the object).
fn max_torque_per_mille(c: &Cia402Config, per_nm: f32) -> u16 {
    let per_mille = c.tau_max_nm * per_nm;
    if per_mille.is_finite() && (1.0..=32767.0).contains(&per_mille) {
        per_mille as u16
    } else {
        0
    }
}

/// An SDO answer during configuration: the next step, or the failure naming the object.
fn on_sdo(l: &mut Link, r: SdoResponse, c: &Cia402Config) {
    let Phase::Configuring { step } = l.phase else {
        return;
    };
    let fail = |index, sub, abort: SdoAbort| ConfigFailure {
        drive: l.drive,
        index,
        sub,
        abort: abort.code(),
    };
    let (index, sub) = r.entry();
    let outcome = match (
        l.sdo.answer(r),
        config_step(l.drive, usize::from(step), 0, c.lost_controller),
    ) {
        (Ok(SdoDone::Uploaded(v)), Some(ConfigStep::Read { expect, .. })) => {
            let value = v.as_u32();
            let ok = match expect {
                Expect::Profile402 => value & 0xFFFF == 402,
                Expect::RatedTorque => value > 0,
                Expect::Any => true,
            };
            if expect == Expect::RatedTorque {
                l.per_mille_per_nm = 1e6 / (c.gear_ratio * value as f32);
                l.max_per_mille = max_torque_per_mille(c, l.per_mille_per_nm);
            }
            ok.then_some(())
                .ok_or(fail(index, sub, SdoAbort::DeviceIncompatible))
        }
        (Ok(SdoDone::Downloaded), Some(ConfigStep::Write(_))) => Ok(()),
        (Err(SdoError::Abort { code, .. }), _) => Err(fail(index, sub, code)),
        _ => Err(fail(index, sub, SdoAbort::UnknownCommand)),
    };
    l.retried = 0;
    l.phase = match outcome {
        Ok(()) => Phase::Configuring { step: step + 1 },
        Err(f) => Phase::Failed(f),
    };
}

#[cfg(test)]
mod tests {
    use super::Cia402Master as M;

    #[test]
    fn a_torque_goes_to_the_nearest_per_mille_within_the_limit_and_is_never_clamped() {
        // 50:1 and a 500 mN m rated motor: 1 N m at the wheel is 40 per mille
        let per_nm = 1e6 / (50.0 * 500.0);
        for (tau, max, want) in [
            (1.0, 3000, Some(40)),
            (-1.0, 3000, Some(-40)),
            (0.0124, 3000, Some(0)),
            (0.0126, 3000, Some(1)),
            (-0.0126, 3000, Some(-1)),
            (75.0, 3000, Some(3000)),
            // 3004 per mille: past the drive's 0x6072 limit, refused rather than clamped
            (75.1, 3000, None),
            (-75.1, 3000, None),
            (819.18, 32767, Some(32767)),
            // 32767.5 rounds to 32768, which INTEGER16 cannot carry
            (819.1875, 32767, None),
            (1e6, 32767, None),
            (f32::NAN, 32767, None),
            (f32::INFINITY, 32767, None),
            (f32::NEG_INFINITY, 32767, None),
        ] {
            assert_eq!(M::per_mille(per_nm, max, tau), want, "{tau} N m, max {max}");
        }
    }

    /// The NMT start after a drive's configuration lost: its next heartbeat says
    /// pre-operational, and the start goes again, to that drive alone; once the drive sent a
    /// TPDO, a pre-operational heartbeat is no lost start and brings none.
    #[test]
    fn a_lost_nmt_start_is_sent_again_when_the_drive_says_it_is_pre_operational() {
        use super::*;
        use can_protocol::canopen::sdo::{SdoRequest, SdoResponse, SdoValue};
        let mut m = M::new(Cia402Config::DEFAULT, 1e-3);
        let fl = layout::drive_node(Drive::Fl);
        let frame = |msg: &Message| encode::<CanFrame>(msg).unwrap();
        // one period: the master's messages; every SDO request answered as a 402 drive would
        let period = |m: &mut M| {
            let mut out = std::vec::Vec::new();
            m.tick(Ask::Disable, |_, f| out.push(decode(&f).unwrap()));
            for msg in &out {
                if let Message::SdoRequest(node, r) = msg {
                    let answer = match *r {
                        SdoRequest::Upload { index, sub } => SdoResponse::Uploaded {
                            index,
                            sub,
                            value: SdoValue::u32(402),
                        },
                        SdoRequest::Download { index, sub, .. } => {
                            SdoResponse::Downloaded { index, sub }
                        }
                        SdoRequest::Abort { .. } => continue,
                    };
                    m.on_frame(&frame(&Message::SdoResponse(*node, answer)));
                }
            }
            out
        };
        let starts = |out: &[Message]| {
            out.iter()
                .filter(|msg| {
                    matches!(msg, Message::Nmt { command: NmtCommand::Start, node } if *node == Some(fl))
                })
                .count()
        };
        period(&mut m);
        m.on_frame(&frame(&Message::Heartbeat(fl, NmtState::BootUp)));
        // configured: its start, which this bus loses
        let mut started = false;
        for _ in 0..200 {
            if starts(&period(&mut m)) == 1 {
                started = true;
                break;
            }
        }
        assert!(started, "no NMT start after the configuration");
        assert_eq!(
            starts(&period(&mut m)),
            0,
            "one start, until the drive tells"
        );
        let pre_op = frame(&Message::Heartbeat(fl, NmtState::PreOperational));
        m.on_frame(&pre_op);
        assert_eq!(starts(&period(&mut m)), 1, "the start again");
        assert_eq!(starts(&period(&mut m)), 0, "once per heartbeat");
        // its TPDO1 (statusword Switch on disabled, torque and speed 0): it is operational
        let tpdo = CanFrame::new(
            StandardId::new(0x180 + u16::from(fl.get())).unwrap(),
            &[0x40, 0, 0, 0, 0, 0, 0, 0],
        )
        .unwrap();
        m.on_frame(&tpdo);
        m.on_frame(&pre_op);
        assert_eq!(
            starts(&period(&mut m)),
            0,
            "a drive heard from is not started again"
        );
    }

    /// The start's NMT reset (or a drive's boot-up) lost: each drive not booted within the
    /// boot time-out is reset again, alone, and its boot-up then starts its configuration.
    #[test]
    fn a_drive_whose_boot_up_never_came_is_reset_again_and_then_configured() {
        use super::*;
        let config = Cia402Config::DEFAULT;
        let mut m = M::new(config, 1e-3);
        let mut sent = std::vec::Vec::new();
        let period = |m: &mut M| {
            let mut out = std::vec::Vec::new();
            m.tick(Ask::Disable, |bus, f| out.push((bus, f)));
            out.into_iter()
                .filter_map(|(bus, f)| Some((bus, decode(&f).ok()?)))
                .collect::<std::vec::Vec<_>>()
        };
        let nmt = |out: &[(Bus, Message)]| {
            out.iter()
                .filter_map(|(bus, m)| match m {
                    Message::Nmt { command, node } => Some((*bus, *command, *node)),
                    _ => None,
                })
                .collect::<std::vec::Vec<_>>()
        };
        // the start: reset communication to every node on both buses, then silence
        assert_eq!(nmt(&period(&mut m)).len(), 2);
        // (the start's period is the first of the time-out)
        for _ in 2..config.boot_timeout_periods {
            sent.extend(nmt(&period(&mut m)));
        }
        assert!(sent.is_empty(), "{sent:?}");
        // the time-out's last period: each drive reset again, alone, on its own bus
        let again = nmt(&period(&mut m));
        let want: std::vec::Vec<_> = [Drive::Fl, Drive::Rl, Drive::Fr, Drive::Rr]
            .map(|d| {
                (
                    Bus::of(d),
                    NmtCommand::ResetCommunication,
                    Some(layout::drive_node(d)),
                )
            })
            .into();
        assert_eq!(again, want);
        // FL's boot-up now: its configuration starts with an SDO request next period
        let boot = encode::<CanFrame>(&Message::Heartbeat(
            layout::drive_node(Drive::Fl),
            NmtState::BootUp,
        ))
        .unwrap();
        m.on_frame(&boot);
        let out = period(&mut m);
        assert!(out.iter().any(|(_, m)| matches!(m, Message::SdoRequest(n, _) if *n == layout::drive_node(Drive::Fl))), "{out:?}");
    }
}
