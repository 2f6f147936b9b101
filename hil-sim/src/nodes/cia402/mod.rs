//! An emulated CANopen CiA 402 torque servo drive, over the same drive physics as the native
//! drive node (`world::drive`): its object dictionary and SDO server ([`dictionary`]), NMT
//! states with boot-up and a heartbeat producer, a heartbeat consumer of the controller, the
//! 402 state machine, synchronous PDOs mapped as the master wrote them, RPDO deadline
//! monitoring, and EMCY on every fault.
//!
//! Its reactions, as configured by the master (what a real drive's manual describes):
//! - the controller's heartbeat missing for its consumer time (0x1016): EMCY 0x8130, the
//!   communication error behaviour (0x1029 sub 1: 2 = Stopped) and the abort connection option
//!   (0x6007: 3 = quick stop);
//! - no RPDO for its event timer (0x1400 sub 5) in Operational: EMCY 0x8250 and 0x6007;
//! - leaving Operational (an NMT stop, from the master or the host): 0x6007;
//! - an injected over-current: EMCY 0x2310, Fault Reaction Active, torque off, Fault.
//!
//! A quick stop follows 0x605A: 2 brakes the wheel down the quick-stop ramp of
//! `DriveParams` with the drive's own speed loop, then Switch On Disabled with zero torque; 0
//! cuts the torque at once.

pub mod dictionary;

use can_protocol::canopen::cia402::{next_state, State};
use can_protocol::canopen::objects as obj;
use can_protocol::canopen::pdo::sign_extend;
use can_protocol::canopen::{
    decode, encode, Emcy, Message, NmtCommand, NmtState, NodeId, PdoData, PdoNumber, SdoAbort,
    SdoRequest, SdoResponse,
};
use can_protocol::{CanFrame, Drive};

use crate::world::drive::{self, DriveParams, QuickStop};
use dictionary::{Dictionary, GEAR_RATIO, RATED_TORQUE_MNM};

/// Wheel torque of 1 per mille of the rated motor torque, N m.
pub const NM_PER_MILLE: f64 = RATED_TORQUE_MNM as f64 / 1e6 * GEAR_RATIO;

/// The wheel torques of a period's RPDOs (target torque, bytes 2-3, per mille of the
/// emulated drive's rated torque), once all four came.
pub fn rpdo_torques<'a>(frames: impl Iterator<Item = &'a CanFrame>) -> Option<[f32; 4]> {
    let mut tau = [None; 4];
    for f in frames {
        if let Ok(can_protocol::canopen::Message::Rpdo(_, node, data)) =
            can_protocol::canopen::decode(f)
        {
            let drive = can_protocol::canopen::layout::drive_at(node)? as usize;
            let b = data.as_slice();
            let per_mille = i16::from_le_bytes([*b.get(2)?, *b.get(3)?]);
            tau[drive] = Some((f64::from(per_mille) * NM_PER_MILLE) as f32);
        }
    }
    let [a, b, c, d] = tau;
    Some([a?, b?, c?, d?])
}

/// What the drive's last EMCY said, and when.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EmcySent {
    pub code: u16,
    pub at_s: f64,
}

/// An emulated CiA 402 drive.
pub struct Cia402DriveNode {
    pub drive: Drive,
    pub node: NodeId,
    pub dictionary: Dictionary,
    /// `None` until it has booted.
    pub nmt: Option<NmtState>,
    pub state: State,
    /// The physical torque loop (limit, quantisation, lag).
    pub torque: drive::Drive,
    pub params: DriveParams,
    /// It boots (sends its boot-up message) at this time since power-up, s.
    pub boot_at_s: f64,
    /// It reboots (loses its configuration, boots again) at this time, s.
    pub reboot_at_s: Option<f64>,
    /// From this time on the node sends nothing (it still listens).
    pub silent_from_s: Option<f64>,
    /// From this time on it sends no heartbeat (everything else goes on).
    pub heartbeat_lost_from_s: Option<f64>,
    /// At this time the drive's power stage reports an over-current.
    pub fault_at_s: Option<f64>,
    /// A write to this entry is refused with this abort code (a drive in local control).
    pub refuse: Option<(u16, u8)>,
    pending_rpdo: Option<PdoData>,
    last_rpdo_s: Option<f64>,
    rpdo_timed_out: bool,
    controlword: u16,
    master_heard_s: Option<f64>,
    consumer_timed_out: bool,
    next_heartbeat_s: f64,
    syncs: u32,
    quick_stop: Option<QuickStop>,
    counts_before: Option<i64>,
    /// The encoder speed at the last SYNC, rad/s at the wheel.
    pub last_speed_radps: f64,
    pub last_emcy: Option<EmcySent>,
    outbox: Vec<CanFrame>,
    /// Frames taken, and frames dropped by reason; IDs outside the predefined connection set
    /// are not counted (a drive's acceptance filter never lets them in).
    pub rx: can_protocol::RxStats,
}

/// Time since power-up that rounds like a control period's, s.
const EPS: f64 = 1e-9;

impl Cia402DriveNode {
    /// The drive of `drive` at node `node`, booting at `boot_at_s`.
    pub fn new(drive: Drive, node: NodeId, params: DriveParams, boot_at_s: f64) -> Self {
        Self {
            drive,
            node,
            dictionary: Dictionary::new(node),
            nmt: None,
            state: State::NotReadyToSwitchOn,
            torque: drive::Drive::default(),
            params,
            boot_at_s,
            reboot_at_s: None,
            silent_from_s: None,
            heartbeat_lost_from_s: None,
            fault_at_s: None,
            refuse: None,
            pending_rpdo: None,
            last_rpdo_s: None,
            rpdo_timed_out: false,
            controlword: 0,
            master_heard_s: None,
            consumer_timed_out: false,
            next_heartbeat_s: f64::INFINITY,
            syncs: 0,
            quick_stop: None,
            counts_before: None,
            last_speed_radps: 0.0,
            last_emcy: None,
            outbox: vec![],
            rx: can_protocol::RxStats::default(),
        }
    }

    fn send(&mut self, m: Message) {
        if let Ok(f) = encode::<CanFrame>(&m) {
            self.outbox.push(f);
        }
    }

    fn emcy(&mut self, code: u16, register: u8, t: f64) {
        let e = Emcy {
            code,
            register,
            vendor: [0; 5],
        };
        self.dictionary
            .set(obj::ERROR_REGISTER, 0, u32::from(register));
        self.dictionary.set(obj::ERROR_CODE, 0, u32::from(code));
        self.last_emcy = Some(EmcySent { code, at_s: t });
        self.send(Message::Emcy(self.node, e));
    }

    /// (Re)boot: the dictionary at its defaults, Pre-operational, Switch On Disabled, torque
    /// off, and the boot-up message.
    fn boot(&mut self) {
        self.dictionary = Dictionary::new(self.node);
        self.nmt = Some(NmtState::PreOperational);
        self.state = State::SwitchOnDisabled;
        self.cut_torque();
        self.pending_rpdo = None;
        self.last_rpdo_s = None;
        self.rpdo_timed_out = false;
        self.controlword = 0;
        self.master_heard_s = None;
        self.consumer_timed_out = false;
        self.syncs = 0;
        self.next_heartbeat_s = f64::INFINITY;
        self.publish_statusword();
        self.send(Message::Heartbeat(self.node, NmtState::BootUp));
    }

    /// The statusword of the drive's state into the dictionary, before anything reads it (an
    /// SDO upload, a TPDO).
    fn publish_statusword(&mut self) {
        let word = u32::from(self.state.statusword());
        self.dictionary.set(obj::STATUSWORD, 0, word);
    }

    fn cut_torque(&mut self) {
        let p = self.params;
        self.quick_stop = None;
        self.torque.command(&p, 0.0);
    }

    /// The abort connection option (0x6007) on a lost controller or a left Operational state.
    fn abort_connection(&mut self) {
        if !self.state.power_on() {
            return;
        }
        match sign_extend(self.dictionary.get(obj::ABORT_CONNECTION, 0), 16) {
            1 => self.fault_reaction(),
            2 => {
                self.state = State::SwitchOnDisabled;
                self.cut_torque();
            }
            3 if self.state == State::OperationEnabled => self.quick_stop(),
            _ => {}
        }
    }

    /// Quick Stop Active, braking as 0x605A says.
    fn quick_stop(&mut self) {
        self.state = State::QuickStopActive;
        match sign_extend(self.dictionary.get(obj::QUICK_STOP_OPTION, 0), 16) {
            0 => {
                self.state = State::SwitchOnDisabled;
                self.cut_torque();
            }
            _ => self.quick_stop = Some(QuickStop::start(self.last_speed_radps)),
        }
    }

    fn fault_reaction(&mut self) {
        // the power stage off at once: Fault Reaction Active is over within the period
        self.state = State::Fault;
        self.cut_torque();
    }

    fn leave_operational(&mut self, to: NmtState) {
        if self.nmt == Some(NmtState::Operational) && to != NmtState::Operational {
            self.abort_connection();
        }
        self.nmt = Some(to);
    }

    /// A frame seen on the bus at `t`, s since power-up. Its answers (SDO responses, the
    /// TPDOs of a SYNC) go out with the next [`Cia402DriveNode::tick`].
    pub fn on_frame(&mut self, frame: &CanFrame, t: f64) {
        let Some(nmt) = self.nmt else { return };
        let m = match decode(frame) {
            Ok(m) => m,
            Err(e) => {
                use can_protocol::canopen::CanOpenError as E;
                let r = &mut self.rx;
                match e {
                    E::UnknownCobId { .. } | E::ExtendedId { .. } => {}
                    E::RemoteFrame { .. } => r.remote += 1,
                    E::Length { .. } => r.bad_length += 1,
                    _ => r.out_of_range += 1,
                }
                return;
            }
        };
        self.rx.accepted += 1;
        match m {
            Message::Nmt { command, node } if node.is_none() || node == Some(self.node) => {
                match command {
                    NmtCommand::ResetNode | NmtCommand::ResetCommunication => self.boot(),
                    c => self.leave_operational(nmt.after(c)),
                }
            }
            Message::Heartbeat(from, _) if Some(from) == self.consumed_node() => {
                self.master_heard_s = Some(t);
            }
            Message::SdoRequest(to, request) if to == self.node && nmt != NmtState::Stopped => {
                let refused = self.refuse.filter(|r| {
                    matches!(request, SdoRequest::Download { index, sub, .. } if (index, sub) == *r)
                });
                let response = match (refused, request) {
                    (Some((index, sub)), _) => Some(SdoResponse::Abort {
                        index,
                        sub,
                        code: SdoAbort::LocalControl,
                    }),
                    (None, r) => {
                        self.publish_statusword();
                        self.dictionary.serve(&r)
                    }
                };
                if let Some(r) = response {
                    self.send(Message::SdoResponse(self.node, r));
                }
            }
            Message::Rpdo(PdoNumber::P1, to, data)
                if to == self.node && nmt == NmtState::Operational && self.rpdo_valid() =>
            {
                self.pending_rpdo = Some(data);
                self.last_rpdo_s = Some(t);
                self.rpdo_timed_out = false;
            }
            Message::Sync if nmt == NmtState::Operational => self.on_sync(t),
            _ => {}
        }
    }

    fn consumed_node(&self) -> Option<NodeId> {
        let v = self.dictionary.get(obj::HEARTBEAT_CONSUMER, 1);
        NodeId::new((v >> 16) as u8).filter(|_| v & 0xFFFF != 0)
    }

    fn rpdo_valid(&self) -> bool {
        self.dictionary.get(obj::RPDO_COMMUNICATION, 1) & obj::PDO_INVALID == 0
    }

    /// SYNC: the RPDO received since the last one takes effect, then the TPDOs due go out.
    fn on_sync(&mut self, t: f64) {
        self.syncs = self.syncs.wrapping_add(1);
        if let Some(data) = self.pending_rpdo.take() {
            let map = self.dictionary.map(obj::RPDO_MAPPING);
            if let Ok(values) = map.unpack(&data) {
                for (e, v) in map.entries().iter().zip(values) {
                    self.dictionary.set(e.index, e.sub, v);
                }
            } else {
                self.emcy(Emcy::PDO_LENGTH, 0x11, t);
            }
            let word = self.dictionary.get(obj::CONTROLWORD, 0) as u16;
            let was = self.state;
            self.state = next_state(self.state, word, self.controlword);
            self.controlword = word;
            if was == State::QuickStopActive && self.state != State::QuickStopActive {
                self.quick_stop = None;
            }
            if self.state == State::QuickStopActive && was == State::OperationEnabled {
                self.quick_stop();
            }
        }
        if self.state == State::OperationEnabled {
            let p = self.params;
            let target = sign_extend(self.dictionary.get(obj::TARGET_TORQUE, 0), 16);
            let max = f64::from(self.dictionary.get(obj::MAX_TORQUE, 0));
            let per_mille = f64::from(target).clamp(-max, max);
            self.torque.command(&p, per_mille * NM_PER_MILLE);
            self.dictionary.set(
                obj::MODES_DISPLAY,
                0,
                self.dictionary.get(obj::MODES_OF_OPERATION, 0),
            );
        } else if self.quick_stop.is_none() {
            self.cut_torque();
        }
        self.publish_actuals();
        for (k, p) in [(0u16, PdoNumber::P1), (1, PdoNumber::P2)] {
            let cob = self.dictionary.get(obj::TPDO_COMMUNICATION + k, 1);
            let every = self.dictionary.get(obj::TPDO_COMMUNICATION + k, 2);
            let due = cob & obj::PDO_INVALID == 0
                && (1..=240).contains(&every)
                && self.syncs.is_multiple_of(every);
            if due {
                let map = self.dictionary.map(obj::TPDO_MAPPING + k);
                let mut values = [0u32; 8];
                for (v, e) in values.iter_mut().zip(map.entries()) {
                    *v = self.dictionary.get(e.index, e.sub);
                }
                self.send(Message::Tpdo(p, self.node, map.pack(&values)));
            }
        }
    }

    /// The statusword and the actual values, into the dictionary (what a TPDO or an SDO read
    /// gives).
    fn publish_actuals(&mut self) {
        self.publish_statusword();
        let d = &mut self.dictionary;
        let torque = (self.torque.applied_nm / NM_PER_MILLE).round() as i16;
        d.set(obj::TORQUE_ACTUAL, 0, u32::from(torque as u16));
        // velocity actual: milli-rad/s at the motor
        let v = (self.last_speed_radps * GEAR_RATIO * 1000.0).round() as i32;
        d.set(obj::VELOCITY_ACTUAL, 0, v as u32);
        let counts = self.counts_before.unwrap_or(0);
        d.set(
            obj::POSITION_ACTUAL,
            0,
            (counts as f64 * GEAR_RATIO) as i64 as i32 as u32,
        );
    }

    /// The drive's period starting at `t`: its timers, faults and quick stop, and the frames
    /// it sends (answers to what it received, heartbeats, EMCY), appended to `out`.
    pub fn tick(&mut self, t: f64, period_s: f64, phi_rad: f64, out: &mut Vec<CanFrame>) {
        let p = self.params;
        let counts = drive::encoder_counts(&p, phi_rad);
        let before = self.counts_before.replace(counts).unwrap_or(counts);
        self.last_speed_radps = drive::encoder_speed(&p, counts, before, period_s);
        if self.nmt.is_none() && t + EPS >= self.boot_at_s {
            self.boot();
        }
        if self.reboot_at_s.is_some_and(|at| t + EPS >= at) {
            self.reboot_at_s = None;
            self.boot();
        }
        if self.nmt.is_some() {
            self.timers(t);
        }
        if let Some(q) = self.quick_stop.as_mut() {
            let tau = q.torque(&p, self.last_speed_radps, period_s);
            self.torque.command(&p, tau.unwrap_or(0.0));
            if tau.is_none() {
                self.quick_stop = None;
                if self.state == State::QuickStopActive {
                    self.state = State::SwitchOnDisabled;
                }
            }
        }
        if self.silent_from_s.is_some_and(|s| t >= s) {
            self.outbox.clear();
        } else {
            out.append(&mut self.outbox);
        }
    }

    fn timers(&mut self, t: f64) {
        if self.fault_at_s.is_some_and(|at| t + EPS >= at) && self.state != State::Fault {
            self.fault_at_s = None;
            self.emcy(Emcy::OVER_CURRENT, 0x03, t);
            self.fault_reaction();
        }
        let consumer_ms = self.dictionary.get(obj::HEARTBEAT_CONSUMER, 1) & 0xFFFF;
        if let Some(heard) = self.master_heard_s.filter(|_| consumer_ms > 0) {
            if t - heard > f64::from(consumer_ms) / 1000.0 + EPS && !self.consumer_timed_out {
                self.consumer_timed_out = true;
                self.emcy(Emcy::HEARTBEAT, 0x11, t);
                self.abort_connection();
                match self.dictionary.get(obj::ERROR_BEHAVIOUR, 1) {
                    0 => self.leave_operational(NmtState::PreOperational),
                    2 => self.leave_operational(NmtState::Stopped),
                    _ => {}
                }
            }
        }
        let deadline_ms = self.dictionary.get(obj::RPDO_COMMUNICATION, 5);
        let operational = self.nmt == Some(NmtState::Operational);
        if let Some(last) = self.last_rpdo_s.filter(|_| deadline_ms > 0 && operational) {
            if t - last > f64::from(deadline_ms) / 1000.0 + EPS && !self.rpdo_timed_out {
                self.rpdo_timed_out = true;
                self.emcy(Emcy::RPDO_TIMEOUT, 0x11, t);
                self.abort_connection();
            }
        }
        let producer_ms = self.dictionary.get(obj::HEARTBEAT_PRODUCER, 0);
        if producer_ms == 0 {
            self.next_heartbeat_s = f64::INFINITY;
            return;
        }
        if self.next_heartbeat_s.is_infinite() {
            self.next_heartbeat_s = t;
        }
        if t + EPS >= self.next_heartbeat_s {
            let lost = self
                .heartbeat_lost_from_s
                .is_some_and(|from| t + EPS >= from);
            if let (Some(state), false) = (self.nmt, lost) {
                self.send(Message::Heartbeat(self.node, state));
            }
            self.next_heartbeat_s = t + f64::from(producer_ms) / 1000.0;
        }
    }
}

#[cfg(test)]
mod tests;
