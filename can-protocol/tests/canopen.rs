//! The CANopen / CiA 402 module: frames against the byte layouts of CiA 301 and the drive
//! manuals (hand-checked vectors), every message through encode and decode, any frame through
//! decode, the statusword table, the state machine both ways, PDO maps and the SDO client.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use can_protocol::canopen::cia402::{next_state, Command, State};
use can_protocol::canopen::pdo::{sign_extend, MapEntry, PdoConfig, PdoMap, RPDO1, TPDO1, TPDO2};
use can_protocol::canopen::sdo::{SdoClient, SdoDone, SdoError, SdoValue};
use can_protocol::canopen::{
    decode, encode, objects, CanOpenError, Emcy, Function, Message, NmtCommand, NmtState, NodeId,
    PdoData, PdoNumber, SdoAbort, SdoRequest, SdoResponse,
};
use can_protocol::frame::id_from_raw;
use can_protocol::CanFrame;
use embedded_can::{Frame, StandardId};
use proptest::prelude::*;

fn frame(id: u16, data: &[u8]) -> CanFrame {
    CanFrame::new(StandardId::new(id).unwrap(), data).unwrap()
}

fn node(n: u8) -> NodeId {
    NodeId::new(n).unwrap()
}

/// Frames as CiA 301 and the EPOS4 / Elmo manuals print them, and the message each is.
#[test]
fn frames_match_the_byte_layouts_of_cia_301() {
    let n5 = node(5);
    let cases: [(u16, &[u8], Message); 9] = [
        (
            0x000,
            &[0x01, 0x00],
            Message::Nmt {
                command: NmtCommand::Start,
                node: None,
            },
        ),
        (
            0x000,
            &[0x02, 0x00],
            Message::Nmt {
                command: NmtCommand::Stop,
                node: None,
            },
        ),
        (
            0x000,
            &[0x80, 0x05],
            Message::Nmt {
                command: NmtCommand::EnterPreOperational,
                node: Some(n5),
            },
        ),
        (0x080, &[], Message::Sync),
        (0x705, &[0x00], Message::Heartbeat(n5, NmtState::BootUp)),
        (
            0x705,
            &[0x05],
            Message::Heartbeat(n5, NmtState::Operational),
        ),
        // read 0x1000 sub 0, and its answer: device type 0x00020192 (CiA 402, servo drive)
        (
            0x605,
            &[0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0],
            Message::SdoRequest(
                n5,
                SdoRequest::Upload {
                    index: 0x1000,
                    sub: 0,
                },
            ),
        ),
        (
            0x585,
            &[0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00],
            Message::SdoResponse(
                n5,
                SdoResponse::Uploaded {
                    index: 0x1000,
                    sub: 0,
                    value: SdoValue::u32(0x0002_0192),
                },
            ),
        ),
        // write 0x6060 = 10 (cyclic synchronous torque), one byte
        (
            0x605,
            &[0x2F, 0x60, 0x60, 0x00, 0x0A, 0, 0, 0],
            Message::SdoRequest(
                n5,
                SdoRequest::Download {
                    index: 0x6060,
                    sub: 0,
                    value: SdoValue::u8(10),
                },
            ),
        ),
    ];
    for (id, data, msg) in cases {
        assert_eq!(decode(&frame(id, data)), Ok(msg), "{id:#05x} {data:02x?}");
        assert_eq!(
            encode::<CanFrame>(&msg).unwrap(),
            frame(id, data),
            "{msg:?}"
        );
    }
    // abort 0x06020000 (no such object) on 0x2000 sub 1
    let abort = frame(0x585, &[0x80, 0x00, 0x20, 0x01, 0x00, 0x00, 0x02, 0x06]);
    assert_eq!(
        decode(&abort),
        Ok(Message::SdoResponse(
            n5,
            SdoResponse::Abort {
                index: 0x2000,
                sub: 1,
                code: SdoAbort::NoObject
            }
        ))
    );
    // EMCY 0x2310 (continuous over-current), error register 0x03 (generic, current)
    let emcy = decode(&frame(0x085, &[0x10, 0x23, 0x03, 1, 2, 3, 4, 5])).unwrap();
    assert_eq!(
        emcy,
        Message::Emcy(
            n5,
            Emcy {
                code: Emcy::OVER_CURRENT,
                register: 0x03,
                vendor: [1, 2, 3, 4, 5]
            }
        )
    );
}

#[test]
fn bad_frames_get_typed_errors_naming_what_is_wrong() {
    let n5 = node(5);
    let cases: [(CanFrame, CanOpenError); 8] = [
        (
            frame(0x000, &[0x01]),
            CanOpenError::Length {
                cob_id: 0,
                len: 1,
                expected: 2,
            },
        ),
        (
            frame(0x000, &[0x03, 0x00]),
            CanOpenError::UnknownNmtCommand { command: 3 },
        ),
        (
            frame(0x000, &[0x01, 0x80]),
            CanOpenError::NmtNode { node: 0x80 },
        ),
        (
            frame(0x080, &[0x01]),
            CanOpenError::Length {
                cob_id: 0x080,
                len: 1,
                expected: 0,
            },
        ),
        (
            frame(0x705, &[0x06]),
            CanOpenError::UnknownNmtState { node: n5, state: 6 },
        ),
        // a segmented upload's initiate (0x41): not taken
        (
            frame(0x585, &[0x41, 0x08, 0x10, 0, 12, 0, 0, 0]),
            CanOpenError::UnsupportedSdo {
                node: n5,
                command: 0x41,
            },
        ),
        (
            frame(0x100, &[0; 6]),
            CanOpenError::UnknownCobId { cob_id: 0x100 },
        ),
        (
            frame(0x700, &[0x05]),
            CanOpenError::UnknownCobId { cob_id: 0x700 },
        ),
    ];
    for (f, want) in cases {
        assert_eq!(decode(&f), Err(want), "{f:?}");
    }
    let remote = CanFrame::new_remote(StandardId::new(0x705).unwrap(), 1).unwrap();
    assert_eq!(
        decode(&remote),
        Err(CanOpenError::RemoteFrame { cob_id: 0x705 })
    );
    let ext = CanFrame::new(id_from_raw(0x705, true).unwrap(), &[5]).unwrap();
    assert_eq!(decode(&ext), Err(CanOpenError::ExtendedId { id: 0x705 }));
}

fn node_id() -> impl Strategy<Value = NodeId> {
    (1u8..=127).prop_map(node)
}

fn pdo_number() -> impl Strategy<Value = PdoNumber> {
    prop_oneof![
        Just(PdoNumber::P1),
        Just(PdoNumber::P2),
        Just(PdoNumber::P3),
        Just(PdoNumber::P4)
    ]
}

fn sdo_value() -> impl Strategy<Value = SdoValue> {
    (any::<[u8; 4]>(), 1u8..=4).prop_map(|(b, n)| SdoValue::new(b, n).unwrap())
}

fn pdo_data() -> impl Strategy<Value = PdoData> {
    proptest::collection::vec(any::<u8>(), 0..=8).prop_map(|d| PdoData::new(&d).unwrap())
}

fn message() -> impl Strategy<Value = Message> {
    let abort = any::<u32>().prop_map(SdoAbort::of_code);
    prop_oneof![
        (
            proptest::sample::select(NmtCommand::ALL.to_vec()),
            proptest::option::of(node_id())
        )
            .prop_map(|(command, node)| Message::Nmt { command, node }),
        Just(Message::Sync),
        (node_id(), any::<u16>(), any::<u8>(), any::<[u8; 5]>()).prop_map(
            |(n, code, register, vendor)| Message::Emcy(
                n,
                Emcy {
                    code,
                    register,
                    vendor
                }
            )
        ),
        (node_id(), proptest::sample::select(NmtState::ALL.to_vec()))
            .prop_map(|(n, s)| Message::Heartbeat(n, s)),
        (node_id(), any::<u16>(), any::<u8>())
            .prop_map(|(n, index, sub)| Message::SdoRequest(n, SdoRequest::Upload { index, sub })),
        (node_id(), any::<u16>(), any::<u8>(), sdo_value()).prop_map(|(n, index, sub, value)| {
            Message::SdoRequest(n, SdoRequest::Download { index, sub, value })
        }),
        (node_id(), any::<u16>(), any::<u8>(), abort.clone()).prop_map(|(n, index, sub, code)| {
            Message::SdoRequest(n, SdoRequest::Abort { index, sub, code })
        }),
        (node_id(), any::<u16>(), any::<u8>(), sdo_value()).prop_map(|(n, index, sub, value)| {
            Message::SdoResponse(n, SdoResponse::Uploaded { index, sub, value })
        }),
        (node_id(), any::<u16>(), any::<u8>()).prop_map(|(n, index, sub)| Message::SdoResponse(
            n,
            SdoResponse::Downloaded { index, sub }
        )),
        (node_id(), any::<u16>(), any::<u8>(), abort).prop_map(|(n, index, sub, code)| {
            Message::SdoResponse(n, SdoResponse::Abort { index, sub, code })
        }),
        (pdo_number(), node_id(), pdo_data()).prop_map(|(p, n, d)| Message::Tpdo(p, n, d)),
        (pdo_number(), node_id(), pdo_data()).prop_map(|(p, n, d)| Message::Rpdo(p, n, d)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { failure_persistence: None, cases: 2048, ..ProptestConfig::default() })]

    /// Every message encodes to a frame that decodes to it.
    #[test]
    fn every_message_survives_encode_and_decode(m in message()) {
        let f: CanFrame = encode(&m).unwrap();
        prop_assert_eq!(decode(&f), Ok(m));
    }

    /// Any standard frame decodes to a message or an error, never a panic; a message it gives
    /// encodes to a frame that decodes to the same message (bytes CiA 301 leaves unspecified,
    /// such as an expedited SDO's unused ones, may differ).
    #[test]
    fn any_frame_decodes_to_a_message_that_encodes_back(id in 0u16..0x800, data in proptest::collection::vec(any::<u8>(), 0..=8)) {
        let f = frame(id, &data);
        if let Ok(m) = decode(&f) {
            let again: CanFrame = encode(&m).unwrap();
            prop_assert_eq!(again.raw_id(), f.raw_id());
            prop_assert_eq!(decode(&again), Ok(m));
        }
    }

    /// A statusword maps to at most the one state whose pattern it matches.
    #[test]
    fn a_statusword_is_the_state_whose_pattern_it_matches(word in any::<u16>()) {
        let matching: Vec<State> = State::ALL.into_iter().filter(|s| { let (m, v) = s.pattern(); word & m == v }).collect();
        prop_assert!(matching.len() <= 1, "{:#06x} matches {:?}", word, matching);
        prop_assert_eq!(State::of_statusword(word).ok(), matching.first().copied());
    }

    /// A PDO of a map gives back the values packed in it, each cut to its entry's bits.
    #[test]
    fn pdo_maps_pack_and_unpack(values in any::<[u32; 3]>()) {
        for entries in [&RPDO1[..], &TPDO1[..], &TPDO2[..]] {
            let map = PdoMap::new(entries).unwrap();
            let data = map.pack(&values);
            prop_assert_eq!(data.as_slice().len(), map.len());
            let back = map.unpack(&data).unwrap();
            for (k, e) in map.entries().iter().enumerate() {
                let mask = if e.bits == 32 { u32::MAX } else { (1 << e.bits) - 1 };
                prop_assert_eq!(back[k], values[k] & mask);
            }
        }
    }
}

#[test]
fn cob_ids_of_the_predefined_set_map_both_ways() {
    let mut known = 0;
    for id in 0u16..0x800 {
        if let Some(f) = Function::of_cob_id(id) {
            assert_eq!(f.cob_id(), id, "{f:?}");
            known += 1;
        }
    }
    // NMT, SYNC, then 127 nodes x (EMCY, 4 TPDO, 4 RPDO, 2 SDO, heartbeat)
    assert_eq!(known, 2 + 127 * 12);
    assert_eq!(Function::Tpdo(PdoNumber::P2, node(3)).cob_id(), 0x283);
    assert_eq!(Function::Rpdo(PdoNumber::P4, node(127)).cob_id(), 0x57F);
}

#[test]
fn every_state_reads_back_from_its_statusword_and_real_drive_words_read_right() {
    for s in State::ALL {
        assert_eq!(State::of_statusword(s.statusword()), Ok(s));
    }
    // as drives send them: bit 9 remote, bit 5 quick stop off, bit 4 voltage, bit 7 warning
    for (word, state) in [
        (0x0250, State::SwitchOnDisabled),
        (0x0231, State::ReadyToSwitchOn),
        (0x0233, State::SwitchedOn),
        (0x0237, State::OperationEnabled),
        (0x02B7, State::OperationEnabled),
        (0x0217, State::QuickStopActive),
        (0x0218, State::Fault),
        (0x0238, State::Fault),
        (0x021F, State::FaultReactionActive),
    ] {
        assert_eq!(State::of_statusword(word), Ok(state), "{word:#06x}");
    }
    // bit 5 (quick stop, active low) tells the four power-on states from quick stop active,
    // and is ignored by the others (CiA 402 Table 30's masks 0x6F and 0x4F)
    for (word, state) in [
        (0x0021, Some(State::ReadyToSwitchOn)),
        (0x0001, None),
        (0x0023, Some(State::SwitchedOn)),
        (0x0003, None),
        (0x0027, Some(State::OperationEnabled)),
        (0x0007, Some(State::QuickStopActive)),
        (0x0060, Some(State::SwitchOnDisabled)),
        (0x0028, Some(State::Fault)),
        (0x002F, Some(State::FaultReactionActive)),
        (0x0020, Some(State::NotReadyToSwitchOn)),
    ] {
        assert_eq!(State::of_statusword(word).ok(), state, "{word:#06x}");
    }
}

#[test]
fn the_master_walk_reaches_operation_enabled_from_every_state_it_may_command() {
    for start in State::ALL {
        let (mut s, mut previous, mut steps) = (start, 0u16, 0);
        while let Some(c) = s.toward_enabled() {
            if s == State::OperationEnabled {
                break;
            }
            s = next_state(s, c.word(), previous);
            previous = c.word();
            steps += 1;
            assert!(
                steps <= 4,
                "{start:?}: no Operation Enabled after 4 commands, at {s:?}"
            );
        }
        let left_alone = matches!(
            start,
            State::NotReadyToSwitchOn | State::FaultReactionActive | State::Fault
        );
        assert_eq!(
            s == State::OperationEnabled,
            !left_alone,
            "{start:?} ended in {s:?}"
        );
    }
}

#[test]
fn a_fault_resets_on_the_rising_edge_of_bit_7_only() {
    let reset = Command::FaultReset.word();
    assert_eq!(
        next_state(State::Fault, reset, 0x00),
        State::SwitchOnDisabled
    );
    assert_eq!(
        next_state(State::Fault, reset, reset),
        State::Fault,
        "held, not rising"
    );
    assert_eq!(
        next_state(State::Fault, Command::EnableOperation.word(), 0),
        State::Fault
    );
    // quick stop and disable voltage from Operation Enabled, disable voltage first
    assert_eq!(
        next_state(State::OperationEnabled, Command::QuickStop.word(), 0x0F),
        State::QuickStopActive
    );
    assert_eq!(
        next_state(State::OperationEnabled, 0x04, 0x0F),
        State::SwitchOnDisabled
    );
    assert_eq!(
        next_state(
            State::QuickStopActive,
            Command::EnableOperation.word(),
            0x02
        ),
        State::QuickStopActive
    );
}

#[test]
fn our_pdo_maps_fit_their_frames_and_configure_in_cia_301_order() {
    assert_eq!(PdoMap::new(&RPDO1).unwrap().len(), 4);
    assert_eq!(PdoMap::new(&TPDO1).unwrap().len(), 8);
    assert_eq!(PdoMap::new(&TPDO2).unwrap().len(), 4);
    assert_eq!(
        MapEntry::of_raw(0x6077_0010),
        MapEntry {
            index: 0x6077,
            sub: 0,
            bits: 16
        }
    );
    assert_eq!(sign_extend(0xFC18, 16), -1000);
    let too_long = [MapEntry {
        index: 0x6064,
        sub: 0,
        bits: 32,
    }; 3];
    assert!(PdoMap::new(&too_long).is_err());
    assert!(PdoMap::new(&[MapEntry {
        index: 0x6040,
        sub: 0,
        bits: 12
    }])
    .is_err());
    let map = PdoMap::new(&TPDO1).unwrap();
    assert!(
        map.unpack(&PdoData::new(&[0; 4]).unwrap()).is_err(),
        "a short TPDO"
    );
    let cfg = PdoConfig {
        pdo: Function::Tpdo(PdoNumber::P1, node(3)),
        map,
        transmission: objects::EVERY_SYNC,
        event_timer_ms: 0,
    };
    let writes: Vec<SdoRequest> = (0..PdoConfig::MAX_WRITES)
        .map_while(|k| cfg.write(k))
        .collect();
    let w = |index, sub, value| SdoRequest::Download { index, sub, value };
    assert_eq!(
        writes,
        [
            w(0x1800, 1, SdoValue::u32(0x8000_0183)),
            w(0x1A00, 0, SdoValue::u8(0)),
            w(0x1A00, 1, SdoValue::u32(0x6041_0010)),
            w(0x1A00, 2, SdoValue::u32(0x6077_0010)),
            w(0x1A00, 3, SdoValue::u32(0x606C_0020)),
            w(0x1A00, 0, SdoValue::u8(3)),
            w(0x1800, 2, SdoValue::u8(1)),
            w(0x1800, 5, SdoValue::u16(0)),
            w(0x1800, 1, SdoValue::u32(0x183)),
        ]
    );
}

#[test]
fn the_sdo_client_takes_only_the_answer_to_its_request() {
    let n = node(7);
    let mut c = SdoClient::new(n);
    let read = SdoRequest::Upload {
        index: 0x6076,
        sub: 0,
    };
    assert_eq!(c.request(read), Ok(Message::SdoRequest(n, read)));
    assert_eq!(c.request(read), Err(SdoError::Busy { node: n }));
    let value = SdoValue::u32(2500);
    let other = SdoResponse::Uploaded {
        index: 0x6077,
        sub: 0,
        value,
    };
    assert!(matches!(
        c.answer(other),
        Err(SdoError::Mismatch { index: 0x6076, .. })
    ));
    assert!(
        matches!(c.answer(other), Err(SdoError::Unsolicited { .. })),
        "idle after a mismatch"
    );
    c.request(read).unwrap();
    assert_eq!(
        c.answer(SdoResponse::Uploaded {
            index: 0x6076,
            sub: 0,
            value
        }),
        Ok(SdoDone::Uploaded(value))
    );
    let write = SdoRequest::Download {
        index: 0x6060,
        sub: 0,
        value: SdoValue::u8(10),
    };
    c.request(write).unwrap();
    let refused = SdoResponse::Abort {
        index: 0x6060,
        sub: 0,
        code: SdoAbort::InvalidValue,
    };
    let e = c.answer(refused).unwrap_err();
    assert_eq!(
        e,
        SdoError::Abort {
            node: n,
            index: 0x6060,
            sub: 0,
            code: SdoAbort::InvalidValue
        }
    );
    assert!(
        e.to_string().contains("0x6060") && e.to_string().contains("invalid value"),
        "{e}"
    );
    c.request(write).unwrap();
    let (e, abort) = c.time_out().unwrap();
    assert_eq!(
        e,
        SdoError::Timeout {
            node: n,
            index: 0x6060,
            sub: 0
        }
    );
    assert_eq!(
        abort,
        Message::SdoRequest(
            n,
            SdoRequest::Abort {
                index: 0x6060,
                sub: 0,
                code: SdoAbort::Timeout
            }
        )
    );
    assert!(!c.busy() && c.time_out().is_none());
}
