//! The emulated drive against a scripted master that configures it with can-protocol's
//! configuration table and walks it to Operation Enabled, then against every fault it reacts
//! to.

use super::*;
use can_protocol::canopen::cia402::Command;
use can_protocol::canopen::layout::{self, config_step, ConfigStep, LostController};
use can_protocol::canopen::sdo::{SdoClient, SdoDone, SdoValue};
use can_protocol::canopen::{SdoAbort, SdoRequest};

const PERIOD: f64 = 1e-3;
const MASTER: NodeId = NodeId::MASTER;

/// One drive and the time: frames to it, its frames back, one period at a time, on a wheel
/// whose speed follows the drive's torque.
struct Bench {
    d: Cia402DriveNode,
    t: f64,
    phi: f64,
    omega: f64,
    got: Vec<Message>,
}

impl Bench {
    fn new() -> Self {
        let node = layout::drive_node(Drive::Fl);
        Self {
            d: Cia402DriveNode::new(Drive::Fl, node, DriveParams::DEFAULT, 0.0),
            t: 0.0,
            phi: 0.0,
            omega: 0.0,
            got: vec![],
        }
    }

    fn send_drive(&mut self, m: Message) {
        let f: CanFrame = encode(&m).unwrap();
        self.d.on_frame(&f, self.t);
    }

    /// One period: the drive's tick (its frames kept), then the wheel moves (1.6 kg m^2 of
    /// a quarter robot).
    fn period(&mut self) {
        let mut frames = vec![];
        self.d.tick(self.t, PERIOD, self.phi, &mut frames);
        self.got.extend(frames.iter().map(|f| decode(f).unwrap()));
        self.omega += self.d.torque.setpoint_nm / 1.6 * PERIOD;
        self.phi += self.omega * PERIOD;
        self.t += PERIOD;
    }

    fn take(&mut self) -> Vec<Message> {
        std::mem::take(&mut self.got)
    }

    /// An SDO transfer: request, a period, the answer.
    fn sdo(&mut self, r: SdoRequest) -> Result<SdoDone, can_protocol::canopen::sdo::SdoError> {
        let mut c = SdoClient::new(self.d.node);
        let m = c.request(r).unwrap();
        self.send_drive(m);
        self.period();
        let answer = self
            .take()
            .into_iter()
            .find_map(|m| match m {
                Message::SdoResponse(_, a) => Some(a),
                _ => None,
            })
            .expect("an SDO answer");
        c.answer(answer)
    }

    /// Every configuration step of the master, each answered.
    fn configure(&mut self) {
        for k in 0..layout::MAX_CONFIG_STEPS {
            let Some(step) = config_step(Drive::Fl, k, 3000, LostController::QuickStop) else {
                break;
            };
            let r = match step {
                ConfigStep::Read { index, sub, .. } => SdoRequest::Upload { index, sub },
                ConfigStep::Write(r) => r,
            };
            self.sdo(r).unwrap_or_else(|e| panic!("step {k}: {e}"));
        }
    }

    /// A period of the control cycle: the master's heartbeat (every 20 ms), RPDO, SYNC.
    fn cycle(&mut self, controlword: u16, target_per_mille: i16) {
        if ((self.t * 1000.0).round() as u64).is_multiple_of(20) {
            self.send_drive(Message::Heartbeat(MASTER, NmtState::Operational));
        }
        let data = PdoData::new(&[
            controlword.to_le_bytes()[0],
            controlword.to_le_bytes()[1],
            target_per_mille.to_le_bytes()[0],
            target_per_mille.to_le_bytes()[1],
        ])
        .unwrap();
        self.send_drive(Message::Rpdo(PdoNumber::P1, self.d.node, data));
        self.send_drive(Message::Sync);
        self.period();
    }

    /// Configured, started, and walked to Operation Enabled by the master's walk.
    fn enabled() -> Self {
        let mut b = Self::new();
        b.period();
        b.configure();
        b.send_drive(Message::Nmt {
            command: NmtCommand::Start,
            node: None,
        });
        b.period();
        for _ in 0..10 {
            let word = b.d.state.toward_enabled().map_or(0, Command::word);
            b.cycle(word, 0);
        }
        assert_eq!(b.d.state, State::OperationEnabled);
        b.take();
        b
    }

    fn emcy_codes(&self) -> Vec<u16> {
        self.got
            .iter()
            .filter_map(|m| match m {
                Message::Emcy(_, e) => Some(e.code),
                _ => None,
            })
            .collect()
    }
}

#[test]
fn it_boots_answers_sdo_and_maps_its_pdos_as_the_master_wrote_them() {
    let mut b = Bench::new();
    b.period();
    assert_eq!(b.take(), [Message::Heartbeat(b.d.node, NmtState::BootUp)]);
    let device = b.sdo(SdoRequest::Upload {
        index: obj::DEVICE_TYPE,
        sub: 0,
    });
    assert_eq!(device, Ok(SdoDone::Uploaded(SdoValue::u32(0x0002_0192))));
    // the default TPDO1 is the statusword alone (2 bytes); after the master's mapping, 8
    assert_eq!(b.d.dictionary.map(obj::TPDO_MAPPING).len(), 2);
    b.configure();
    assert_eq!(b.d.dictionary.map(obj::TPDO_MAPPING).len(), 8);
    assert_eq!(b.d.dictionary.map(obj::RPDO_MAPPING).len(), 4);
    b.send_drive(Message::Nmt {
        command: NmtCommand::Start,
        node: Some(b.d.node),
    });
    b.send_drive(Message::Sync);
    b.period();
    let got = b.take();
    let tpdo = got.iter().find_map(|m| match m {
        Message::Tpdo(PdoNumber::P1, _, d) => Some(*d),
        _ => None,
    });
    let tpdo = tpdo.expect("TPDO1 on SYNC");
    assert_eq!(tpdo.as_slice().len(), 8);
    let status = u16::from_le_bytes([tpdo.as_slice()[0], tpdo.as_slice()[1]]);
    assert_eq!(State::of_statusword(status), Ok(State::SwitchOnDisabled));
    // its heartbeat, at the producer time the master wrote (100 ms)
    for _ in 0..1000 {
        b.period();
    }
    let beat = Message::Heartbeat(b.d.node, NmtState::Operational);
    assert_eq!(b.take().iter().filter(|m| **m == beat).count(), 10);
}

#[test]
fn refused_writes_get_their_cia_301_abort_codes_and_change_nothing() {
    let mut b = Bench::new();
    b.period();
    let w = |index, sub, value| SdoRequest::Download { index, sub, value };
    let cases = [
        (w(0x2000, 0, SdoValue::u8(1)), SdoAbort::NoObject),
        (w(obj::IDENTITY, 9, SdoValue::u32(1)), SdoAbort::NoSubIndex),
        (w(obj::DEVICE_TYPE, 0, SdoValue::u32(1)), SdoAbort::ReadOnly),
        (
            w(obj::MODES_OF_OPERATION, 0, SdoValue::u8(9)),
            SdoAbort::InvalidValue,
        ),
        (
            w(obj::MODES_OF_OPERATION, 0, SdoValue::u16(10)),
            SdoAbort::TooLong,
        ),
        (
            w(obj::MAX_TORQUE, 0, SdoValue::u16(4000)),
            SdoAbort::ValueTooHigh,
        ),
        // the mapping of a valid PDO
        (
            w(obj::TPDO_MAPPING, 0, SdoValue::u8(0)),
            SdoAbort::DeviceState,
        ),
    ];
    for (request, code) in cases {
        let before = b.d.dictionary.clone();
        let SdoRequest::Download { index, sub, .. } = request else {
            unreachable!()
        };
        let e = b.sdo(request).unwrap_err();
        assert!(
            matches!(e, can_protocol::canopen::sdo::SdoError::Abort { code: c, .. } if c == code),
            "{index:#06x} sub {sub}: {e}"
        );
        assert_eq!(
            b.d.dictionary, before,
            "{index:#06x} sub {sub} changed something"
        );
    }
    // an object the statusword cannot be: not mappable with another length
    b.sdo(w(obj::TPDO_COMMUNICATION, 1, SdoValue::u32(0x8000_0181)))
        .unwrap();
    b.sdo(w(obj::TPDO_MAPPING, 0, SdoValue::u8(0))).unwrap();
    b.sdo(w(obj::TPDO_MAPPING, 1, SdoValue::u32(0x6041_0020)))
        .unwrap();
    let e = b.sdo(w(obj::TPDO_MAPPING, 0, SdoValue::u8(1))).unwrap_err();
    assert!(
        matches!(
            e,
            can_protocol::canopen::sdo::SdoError::Abort {
                code: SdoAbort::NotMappable,
                ..
            }
        ),
        "{e}"
    );
    // a write the scenario makes it refuse
    b.d.refuse = Some((obj::MODES_OF_OPERATION, 0));
    let e = b
        .sdo(w(obj::MODES_OF_OPERATION, 0, SdoValue::u8(10)))
        .unwrap_err();
    assert!(
        matches!(
            e,
            can_protocol::canopen::sdo::SdoError::Abort {
                code: SdoAbort::LocalControl,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn enabled_it_follows_the_target_torque_in_per_mille_of_its_rated_torque() {
    let mut b = Bench::enabled();
    b.cycle(Command::EnableOperation.word(), 200);
    // 200 per mille of 1 N m at the motor, through 50:1: 10 N m at the wheel
    assert!(
        (b.d.torque.setpoint_nm - 10.0).abs() < 1e-9,
        "{}",
        b.d.torque.setpoint_nm
    );
    b.cycle(Command::EnableOperation.word(), -4000);
    assert!(
        (b.d.torque.setpoint_nm + 150.0).abs() < 1e-9,
        "held at 0x6072 = 3000"
    );
}

#[test]
fn a_missing_rpdo_quick_stops_it_with_an_emcy_then_it_holds_zero_torque() {
    let mut b = Bench::enabled();
    for _ in 0..200 {
        b.cycle(Command::EnableOperation.word(), 400);
    }
    assert!(b.omega > 1.0, "the wheel turns: {} rad/s", b.omega);
    b.take();
    // SYNC and heartbeats go on, the RPDOs stop
    let mut braking = 0;
    for k in 0..2000 {
        if k % 20 == 0 {
            b.send_drive(Message::Heartbeat(MASTER, NmtState::Operational));
        }
        b.send_drive(Message::Sync);
        b.period();
        if k == 6 {
            assert_eq!(
                b.emcy_codes(),
                [Emcy::RPDO_TIMEOUT],
                "EMCY within the 5 ms deadline"
            );
            assert_eq!(b.d.state, State::QuickStopActive);
        }
        if b.d.state == State::QuickStopActive {
            assert!(b.d.torque.setpoint_nm <= 0.0, "brakes against the motion");
            braking += 1;
        }
    }
    assert!(braking > 0);
    assert_eq!(b.d.state, State::SwitchOnDisabled);
    assert!(b.omega.abs() < 0.05, "{} rad/s", b.omega);
    assert_eq!(b.d.torque.setpoint_nm, 0.0);
}

#[test]
fn a_silent_controller_trips_the_heartbeat_consumer_to_stopped() {
    let mut b = Bench::enabled();
    let mut stopped_at = None;
    for k in 0..200 {
        b.send_drive(Message::Sync);
        b.period();
        if stopped_at.is_none() && b.d.nmt == Some(NmtState::Stopped) {
            stopped_at = Some(k);
        }
    }
    let at = stopped_at.expect("Stopped");
    // the last heartbeat was within the 20 ms before: Stopped by 60 ms + a period after it
    assert!(
        at <= layout::MASTER_HEARTBEAT_TIMEOUT_MS as usize + 1,
        "Stopped after {at} ms"
    );
    assert!(
        b.emcy_codes().contains(&Emcy::HEARTBEAT),
        "{:?}",
        b.emcy_codes()
    );
    assert!(!b.d.state.power_on() || b.d.state == State::QuickStopActive);
}

#[test]
fn nmt_stop_all_quick_stops_it_without_the_controller() {
    let mut b = Bench::enabled();
    b.cycle(Command::EnableOperation.word(), 300);
    b.send_drive(Message::Nmt {
        command: NmtCommand::Stop,
        node: None,
    });
    assert_eq!(b.d.nmt, Some(NmtState::Stopped));
    assert_eq!(b.d.state, State::QuickStopActive, "0x6007 = quick stop");
    // RPDOs are not taken in Stopped
    b.cycle(Command::EnableOperation.word(), 300);
    assert!(b.d.torque.setpoint_nm <= 0.0);
}

#[test]
fn an_over_current_sends_its_emcy_and_faults_with_the_torque_off() {
    let mut b = Bench::enabled();
    b.cycle(Command::EnableOperation.word(), 300);
    b.d.fault_at_s = Some(b.t);
    b.cycle(Command::EnableOperation.word(), 300);
    assert_eq!(b.emcy_codes(), [Emcy::OVER_CURRENT]);
    assert_eq!(b.d.state, State::Fault);
    assert_eq!(b.d.torque.setpoint_nm, 0.0);
    // the master's walk leaves a fault alone; a fault reset (rising bit 7) clears it
    assert_eq!(b.d.state.toward_enabled(), None);
    b.cycle(0, 0);
    b.cycle(Command::FaultReset.word(), 0);
    assert_eq!(b.d.state, State::SwitchOnDisabled);
}

#[test]
fn a_reboot_sends_boot_up_and_forgets_its_mapping() {
    let mut b = Bench::enabled();
    b.d.reboot_at_s = Some(b.t);
    b.period();
    assert!(b
        .take()
        .contains(&Message::Heartbeat(b.d.node, NmtState::BootUp)));
    assert_eq!(b.d.nmt, Some(NmtState::PreOperational));
    assert_eq!(
        b.d.dictionary.map(obj::TPDO_MAPPING).len(),
        2,
        "the default mapping"
    );
    assert_eq!(b.d.torque.setpoint_nm, 0.0);
}

#[test]
fn late_boot_says_nothing_before_its_time() {
    let mut b = Bench::new();
    b.d.boot_at_s = 2.0;
    b.send_drive(Message::Sync);
    for _ in 0..2000 {
        b.period();
    }
    assert!(b.take().is_empty());
    b.period();
    assert_eq!(b.take(), [Message::Heartbeat(b.d.node, NmtState::BootUp)]);
}

#[test]
fn the_eds_lists_every_entry_of_the_dictionary() {
    let eds = dictionary::eds();
    for e in dictionary::ENTRIES {
        let single = dictionary::ENTRIES
            .iter()
            .filter(|x| x.index == e.index)
            .count()
            == 1;
        let section = if single {
            format!("[{:04X}]", e.index)
        } else {
            format!("[{:04X}sub{:X}]", e.index, e.sub)
        };
        assert!(eds.contains(&section), "{section} missing");
    }
    let committed = include_str!("../../../cia402-drive.eds");
    assert!(committed.trim_end() == eds.trim_end(), "hil-sim/cia402-drive.eds is out of date: cargo run -p hil-sim -- eds > hil-sim/cia402-drive.eds");
}
