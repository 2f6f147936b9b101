//! The bus contract through the public API: round trips of every message, rejection of bad
//! frames with the right error, the receiver's counter checks and counts.

// The workspace lints keep panics off the robot's code paths; a test's helpers may panic.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use can_protocol::message::pack_raw;
use can_protocol::signal::Signal;
use can_protocol::spec::{self, MessageSpec, MESSAGES};
use can_protocol::*;
use embedded_can::{ExtendedId, Frame, StandardId};
use proptest::prelude::*;

fn std_id(id: u16) -> StandardId {
    StandardId::new(id).unwrap()
}

/// Every (message, instance) of the plan.
fn all_ids() -> Vec<(&'static MessageSpec, u16)> {
    MESSAGES
        .iter()
        .flat_map(|s| (0..s.instances()).map(move |k| (*s, k)))
        .collect()
}

/// A raw value in range, from a uniform draw in [0, 1).
fn raw_in_range(s: &Signal, u: f64) -> i32 {
    let span = f64::from(s.max_raw) - f64::from(s.min_raw) + 1.0;
    (f64::from(s.min_raw) + (u * span).floor()).min(f64::from(s.max_raw)) as i32
}

/// A valid frame: raw values in range, and (the one rule across signals) a mission command's
/// trajectory 0 unless it selects one.
fn frame(spec: &MessageSpec, instance: u16, counter: u8, draws: &[f64]) -> CanFrame {
    let (mut k, mut action) = (0, 0);
    pack_raw(spec, instance, counter, |s| {
        k += 1;
        let raw = raw_in_range(s, draws[k - 1]);
        match s.name {
            "Action" => action = raw,
            "Trajectory" if action != i32::from(MissionAction::Select.raw()) => return 0,
            _ => {}
        }
        raw
    })
    .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::default() })]

    /// Every message of the plan, every ID: any valid frame decodes, and encoding the decoded
    /// message gives the same bytes back; every frame fits 8 bytes.
    #[test]
    fn every_message_round_trips_through_its_frame(
        draws in prop::collection::vec(0.0f64..1.0, 8),
        counter in 0u8..16,
    ) {
        for (spec, instance) in all_ids() {
            let f = frame(spec, instance, counter, &draws);
            prop_assert!(f.dlc() <= 8);
            let decoded = decode(&f).map_err(|e| TestCaseError::fail(format!("{}: {e}", spec.name)))?;
            prop_assert_eq!(decoded.counter, spec.e2e.then_some(counter));
            prop_assert_eq!(decoded.message.id(), spec.id + instance);
            let again: CanFrame = decoded.message.encode(counter).unwrap();
            prop_assert_eq!(again, f, "{}", spec.name);
        }
    }

    /// Physical values anywhere in range come back within half a count.
    #[test]
    fn physical_values_round_trip_within_half_an_lsb(
        tau in prop::array::uniform4(-204.8f32..204.7),
        (speed, speed_clamped) in (-40.96f32..40.95, any::<bool>()),
        angle in 0.0f32..core::f32::consts::TAU,
        (x, y) in (-32.768f32..32.767, -32.768f32..32.767),
        theta in -core::f32::consts::PI..core::f32::consts::PI,
        w in -32.768f32..32.767,
        (pos, heading, overruns) in (0.0f32..65.5, 0.0f32..core::f32::consts::PI, any::<u16>()),
    ) {
        let close = |a: f32, b: f32, s: &Signal| (a - b).abs() <= 0.5 * s.lsb * (1.0 + 1e-3) + 1e-6 * b.abs();
        let back = |m: Message| decode(&m.encode::<CanFrame>(3).unwrap()).unwrap().message;

        let Message::TorqueCommand(t) = back(Message::TorqueCommand(TorqueCommand { torque_nm: tau })) else { panic!() };
        for ((got, want), sig) in t.torque_nm.iter().zip(tau).zip(&spec::TORQUE) {
            prop_assert!(close(*got, want, sig));
        }

        let fb = DriveFeedback { drive: Drive::Fr, state: DriveState::Enabled, speed_radps: speed, speed_clamped, torque_nm: tau[0] };
        let Message::DriveFeedback(f) = back(Message::DriveFeedback(fb)) else { panic!() };
        prop_assert!(close(f.speed_radps, speed, &spec::FEEDBACK_SPEED) && close(f.torque_nm, tau[0], &spec::FEEDBACK_TORQUE));
        prop_assert_eq!((f.drive, f.state, f.speed_clamped), (Drive::Fr, DriveState::Enabled, speed_clamped));

        let st = DriveStatus { drive: Drive::Rr, state: DriveState::Fault, fault: DriveFault::OverCurrent, angle_rad: angle };
        let Message::DriveStatus(s) = back(Message::DriveStatus(st)) else { panic!() };
        prop_assert!(close(s.angle_rad, angle, &spec::STATUS_ANGLE));
        prop_assert_eq!((s.drive, s.fault), (Drive::Rr, DriveFault::OverCurrent));

        let Message::Pose(p) = back(Message::Pose(Pose { x_m: x, y_m: y, theta_rad: theta })) else { panic!() };
        prop_assert!(close(p.x_m, x, &spec::POSE_X) && close(p.y_m, y, &spec::POSE_Y) && close(p.theta_rad, theta, &spec::POSE_THETA));

        let Message::YawRate(r) = back(Message::YawRate(YawRate { w_radps: w })) else { panic!() };
        prop_assert!(close(r.w_radps, w, &spec::YAW_RATE));

        let Message::VelocityCommand(v) = back(Message::VelocityCommand(VelocityCommand { v_mps: x, w_radps: w })) else { panic!() };
        prop_assert!(close(v.v_mps, x, &spec::SETPOINT_V) && close(v.w_radps, w, &spec::SETPOINT_W));

        let cs = ControllerStatus { state: ControllerState::Tracking, pos_err_m: pos, heading_err_rad: heading, deadline_overruns: overruns };
        let Message::ControllerStatus(c) = back(Message::ControllerStatus(cs)) else { panic!() };
        prop_assert!(close(c.pos_err_m, pos, &spec::POS_ERROR) && close(c.heading_err_rad, heading, &spec::HEADING_ERROR));
        prop_assert_eq!(c.deadline_overruns, overruns);
    }

    /// Whatever arrives, decoding returns; what it accepts is exactly what the encoder makes.
    #[test]
    fn arbitrary_frames_are_rejected_or_canonical(
        id in 0u16..0x800,
        data in prop::collection::vec(any::<u8>(), 0..=8),
    ) {
        let f = CanFrame::new(std_id(id), &data).unwrap();
        if let Ok(d) = decode(&f) {
            let again: CanFrame = d.message.encode(d.counter.unwrap_or(0)).unwrap();
            prop_assert_eq!(again, f);
        }
    }
}

#[test]
fn every_standard_id_is_located_where_the_plan_puts_it() {
    // the definition: the messages in plan order, each owning `instances` IDs from its own,
    // the slots numbered across them in that order
    let mut want = vec![None; 0x800];
    let mut slot = 0;
    for spec in MESSAGES {
        for instance in 0..spec.instances() {
            want[usize::from(spec.id + instance)] = Some((spec.id, instance, slot));
            slot += 1;
        }
    }
    assert_eq!(slot, spec::SLOTS);
    for id in 0..0x800u16 {
        let got = MessageSpec::locate(id).map(|l| (l.spec.id, l.instance, l.slot));
        assert_eq!(got, want[usize::from(id)], "ID {id:#05x}");
        if let Some(l) = MessageSpec::locate(id) {
            assert_eq!(Some(l.used_bits), l.spec.used_bits(), "ID {id:#05x}");
        }
    }
    for id in [0x800, 0x7FFF, u16::MAX] {
        assert!(MessageSpec::locate(id).is_none(), "ID {id:#x}");
    }
}

#[test]
fn enumerated_messages_round_trip_every_value() {
    let mut messages = vec![];
    messages.extend(
        Node::ALL
            .iter()
            .map(|&source| Message::EmergencyStop(EmergencyStop { source })),
    );
    for &drive in Drive::ALL {
        messages.extend(
            DriveCommand::ALL
                .iter()
                .map(|&command| Message::DriveControl(DriveControl { drive, command })),
        );
    }
    messages.extend(
        SensorState::ALL
            .iter()
            .map(|&state| Message::SensorStatus(SensorStatus { state })),
    );
    messages.extend(
        [
            MissionCommand::Stop,
            MissionCommand::Start,
            MissionCommand::Reset,
        ]
        .map(Message::MissionCommand),
    );
    messages.extend(
        Trajectory::ALL
            .iter()
            .map(|&t| Message::MissionCommand(MissionCommand::Select(t))),
    );
    for m in messages {
        let f: CanFrame = m.encode(9).unwrap();
        assert_eq!(decode(&f).unwrap().message, m);
    }
}

#[test]
fn out_of_range_and_non_finite_values_are_encode_errors_naming_the_signal() {
    let torque = |t: f32| {
        Message::TorqueCommand(TorqueCommand {
            torque_nm: [0.0, 0.0, t, 0.0],
        })
    };
    for bad in [204.8, -204.9, f32::NAN, f32::INFINITY] {
        match torque(bad).encode::<CanFrame>(0) {
            Err(EncodeError::OutOfRange {
                signal: "Torque_FR",
                ..
            }) => {}
            other => panic!("{bad}: {other:?}"),
        }
    }
    let pose = Message::Pose(Pose {
        x_m: 0.0,
        y_m: 0.0,
        theta_rad: 3.2,
    });
    let err = pose.encode::<CanFrame>(0).unwrap_err();
    assert_eq!(err.to_string(), "Theta = 3.2 is outside [-3.1416, 3.1416]");
    let angle = Message::DriveStatus(DriveStatus {
        drive: Drive::Fl,
        state: DriveState::Enabled,
        fault: DriveFault::None,
        angle_rad: -0.01,
    });
    assert!(matches!(
        angle.encode::<CanFrame>(0),
        Err(EncodeError::OutOfRange {
            signal: "Angle",
            ..
        })
    ));
}

#[test]
fn every_single_and_double_bit_error_in_a_protected_frame_is_caught() {
    for (spec, instance) in all_ids().into_iter().filter(|(s, _)| s.e2e) {
        let good = frame(spec, instance, 5, &[0.3, 0.7, 0.1, 0.9, 0.5, 0.2, 0.8, 0.4]);
        let bits = 8 * good.dlc();
        for i in 0..bits {
            for j in i..bits {
                let mut data = good.data().to_vec();
                data[i / 8] ^= 1 << (i % 8);
                if j != i {
                    data[j / 8] ^= 1 << (j % 8);
                }
                let bad = CanFrame::new(good.id(), &data).unwrap();
                assert!(
                    decode(&bad).is_err(),
                    "{} bits {i},{j} flipped and accepted",
                    spec.name
                );
            }
        }
    }
}

#[test]
fn bad_frames_get_typed_errors() {
    let cmd: CanFrame = Message::TorqueCommand(TorqueCommand {
        torque_nm: [1.0; 4],
    })
    .encode(0)
    .unwrap();
    let short = CanFrame::new(cmd.id(), &cmd.data()[..7]).unwrap();
    assert_eq!(
        decode(&short),
        Err(DecodeError::BadLength {
            id: 0x010,
            expected: 8,
            got: 7
        })
    );
    let mut data = cmd.data().to_vec();
    data[0] ^= 0xFF;
    assert!(matches!(
        decode(&CanFrame::new(cmd.id(), &data).unwrap()),
        Err(DecodeError::BadCrc { id: 0x010, .. })
    ));
    assert_eq!(
        decode(&CanFrame::new(std_id(0x7FF), &[]).unwrap()),
        Err(DecodeError::UnknownId {
            id: 0x7FF,
            extended: false
        })
    );
    let ext = CanFrame::new(ExtendedId::new(0x010).unwrap(), cmd.data()).unwrap();
    assert_eq!(
        decode(&ext),
        Err(DecodeError::UnknownId {
            id: 0x010,
            extended: true
        })
    );
    assert_eq!(
        decode(&CanFrame::new_remote(cmd.id(), 8).unwrap()),
        Err(DecodeError::RemoteFrame { id: 0x010 })
    );
    // A valid CRC over an unnamed state (3: the one value of its 2 bits that names none), an
    // out-of-range angle and a reserved bit.
    let state = pack_raw::<CanFrame>(&spec::DRIVE_FEEDBACK, 2, 1, |s| {
        if s.name == "State" {
            3
        } else {
            0
        }
    })
    .unwrap();
    assert_eq!(
        decode(&state),
        Err(DecodeError::OutOfRange {
            signal: "State",
            raw: 3
        })
    );
    let angle = pack_raw::<CanFrame>(&spec::DRIVE_STATUS, 0, 1, |s| {
        if s.name == "Angle" {
            65535
        } else {
            0
        }
    })
    .unwrap();
    assert_eq!(
        decode(&angle),
        Err(DecodeError::OutOfRange {
            signal: "Angle",
            raw: 65535
        })
    );
    let mut yaw = Message::YawRate(YawRate { w_radps: 0.5 })
        .encode::<CanFrame>(0)
        .unwrap()
        .data()
        .to_vec();
    yaw[1] |= 0x80; // the reserved high nibble of byte 1
    yaw[0] = can_protocol::e2e::crc8(0x031, &yaw[1..]);
    assert_eq!(
        decode(&CanFrame::new(std_id(0x031), &yaw).unwrap()),
        Err(DecodeError::ReservedBits {
            id: 0x031,
            bits: 0x8000
        })
    );
}

#[test]
fn an_emergency_stop_typed_with_cansend_decodes() {
    // `cansend vcan0 000#06`: no CRC to compute by hand.
    let f = CanFrame::new(std_id(0x000), &[0x06]).unwrap();
    assert_eq!(
        decode(&f).unwrap().message,
        Message::EmergencyStop(EmergencyStop { source: Node::Host })
    );
}

fn feedback(speed: f32) -> Message {
    Message::DriveFeedback(DriveFeedback {
        drive: Drive::Rl,
        state: DriveState::Enabled,
        speed_radps: speed,
        speed_clamped: false,
        torque_nm: 0.0,
    })
}

#[test]
fn one_decode_shared_by_two_receivers_leaves_each_its_own_counters_and_counts() {
    let mut tx = Transmitter::default();
    let frames: Vec<CanFrame> = (0..3)
        .map(|k| tx.encode(&feedback(k as f32)).unwrap())
        .collect();
    let mut corrupt = frames[2].data().to_vec();
    corrupt[3] ^= 0x10;
    let corrupt = CanFrame::new(frames[2].id(), &corrupt).unwrap();
    // `early` sees frame 0 and the corrupted copy of 2; `late` joins at frame 1; both see 2
    let (mut early, mut late) = (Receiver::new(2), Receiver::new(2));
    let shared = |f: &CanFrame, to: &mut [&mut Receiver]| -> Vec<Result<Received, RxError>> {
        let decoded = DecodedFrame::of(f);
        to.iter_mut()
            .map(|rx| rx.receive_decoded(&decoded))
            .collect()
    };
    assert!(shared(&frames[0], &mut [&mut early])[0].is_ok());
    let both = shared(&frames[1], &mut [&mut early, &mut late]);
    assert_eq!((both[0].unwrap().lost, both[1].unwrap().lost), (0, 0));
    assert!(matches!(
        shared(&corrupt, &mut [&mut early])[0],
        Err(RxError::Decode(DecodeError::BadCrc { .. }))
    ));
    let again = shared(&frames[1], &mut [&mut early, &mut late]);
    assert!(again
        .iter()
        .all(|r| matches!(r, Err(RxError::Sequence(SequenceError::Repeated { .. })))));
    let both = shared(&frames[2], &mut [&mut early, &mut late]);
    assert_eq!(both[0].unwrap().message, feedback(2.0));
    // each receiver's counts are what `receive` of the same frames would give it
    let mut alone = Receiver::new(2);
    for f in [&frames[0], &frames[1], &corrupt, &frames[1], &frames[2]] {
        let _ = alone.receive(f);
    }
    assert_eq!(early.stats(), alone.stats());
    assert_eq!(
        late.stats(),
        RxStats {
            accepted: 2,
            repeated: 1,
            ..RxStats::default()
        }
    );
}

#[test]
fn receiver_drops_and_counts_repeated_stale_and_corrupted_frames() {
    let mut tx = Transmitter::default();
    let mut rx = Receiver::new(2);
    let frames: Vec<CanFrame> = (0..6)
        .map(|k| tx.encode(&feedback(k as f32)).unwrap())
        .collect();
    assert_eq!(rx.receive(&frames[0]).unwrap().message, feedback(0.0));
    assert_eq!(
        rx.receive(&frames[0]),
        Err(RxError::Sequence(SequenceError::Repeated {
            id: 0x021,
            counter: 0
        }))
    );
    let mut corrupt = frames[1].data().to_vec();
    corrupt[3] ^= 0x10;
    assert!(matches!(
        rx.receive(&CanFrame::new(frames[1].id(), &corrupt).unwrap()),
        Err(RxError::Decode(DecodeError::BadCrc { .. }))
    ));
    // The corrupted frame changed nothing: its genuine copy is still in sequence.
    assert_eq!(rx.receive(&frames[1]).unwrap().lost, 0);
    assert_eq!(
        rx.receive(&frames[4]).unwrap().lost,
        2,
        "frames 2 and 3 lost"
    );
    assert_eq!(
        rx.receive(&frames[2]),
        Err(RxError::Sequence(SequenceError::Stale {
            id: 0x021,
            expected: 5,
            got: 2
        }))
    );
    // Other IDs keep their own counters.
    let pose: CanFrame = tx
        .encode(&Message::YawRate(YawRate { w_radps: 0.1 }))
        .unwrap();
    assert!(rx.receive(&pose).is_ok());
    assert!(rx
        .receive(&CanFrame::new(std_id(0x123), &[]).unwrap())
        .is_err());
    let stats = rx.stats();
    assert_eq!(
        stats,
        RxStats {
            accepted: 4,
            lost: 2,
            unknown_id: 1,
            bad_crc: 1,
            repeated: 1,
            stale: 1,
            ..RxStats::default()
        }
    );
    assert_eq!(stats.rejected(), 4);
}

#[test]
fn transmitter_keeps_a_counter_per_id_and_skips_failed_encodes() {
    let mut tx = Transmitter::default();
    let counter = |f: &CanFrame| f.data()[1] & 0x0F;
    let a: Vec<CanFrame> = (0..17)
        .map(|_| tx.encode(&feedback(1.0)).unwrap())
        .collect();
    assert_eq!(a.iter().map(counter).collect::<Vec<_>>()[14..], [14, 15, 0]);
    assert!(tx.encode::<CanFrame>(&feedback(f32::NAN)).is_err());
    assert_eq!(
        counter(&tx.encode(&feedback(1.0)).unwrap()),
        1,
        "the failed encode used no counter"
    );
    let other = Message::DriveFeedback(DriveFeedback {
        drive: Drive::Fl,
        ..match feedback(1.0) {
            Message::DriveFeedback(f) => f,
            _ => unreachable!(),
        }
    });
    assert_eq!(
        counter(&tx.encode(&other).unwrap()),
        0,
        "FL has its own counter"
    );
}

/// A decoder used from an application: every error goes into `Box<dyn Error>` with `?` and
/// reports what was wrong.
fn decode_in_an_application(frame: &CanFrame) -> Result<Message, Box<dyn std::error::Error>> {
    Ok(decode(frame)?.message)
}

#[test]
fn decode_errors_are_std_errors_that_say_what_was_wrong() {
    // a drive feedback one byte short
    let f = CanFrame::new(std_id(spec::id::DRIVE_FEEDBACK), &[0, 0, 0, 0]).unwrap();
    let e = decode_in_an_application(&f).unwrap_err();
    let text = e.to_string();
    assert_eq!(text, "ID 0x020: 4 data bytes, expected 5");
    assert!(e.downcast_ref::<DecodeError>().is_some(), "{e:?}");
}
