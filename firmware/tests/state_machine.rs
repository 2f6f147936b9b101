//! The node's state machine and safety rules against scripted drives and pose sensor, frame
//! by frame through can-protocol, one control period per tick.

// The workspace lints keep panics off the robot's code paths; a test's helpers may panic.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

mod common;

use can_protocol::{
    CanFrame, ControllerState as State, Drive, DriveCommand, DriveFeedback, DriveState, Message,
    MissionCommand, Pose,
};
use common::*;
use embedded_can::{Frame, StandardId};
use firmware::{App, AppConfig, Outbox, StopCategory, StopCause};

/// A category-1 stop: from the stop on, every wheel is braked (torque against its motion, no
/// disable requested) until the wheels stand still, then SafeStop with zero torque and the
/// drives disabled. The wheels turn with their torque from the stop on. Braking 2 rad/s at
/// 2 m/s^2 (10 rad/s^2 at r = 0.2 m) takes 200 periods; the wheels then trail the ramp by the
/// speed filter's lag, which the speed loop (critically damped with the 20 ms filter on this
/// inertia) takes about 130 periods to bring under 0.05 rad/s; standstill is 50 more. SafeStop
/// must come within 400, long before the 3 s braking time limit.
fn assert_brakes_to_standstill(rig: &mut Rig, cause: StopCause) {
    assert_eq!(rig.node.app.state(), State::Stopping);
    assert_eq!(rig.node.app.cause(), Some(cause));
    rig.nodes.physical = true;
    for k in 0..400 {
        let out = rig.step();
        if rig.node.app.state() == State::SafeStop {
            assert!(zero_and_disabling(&out));
            assert!(
                rig.nodes.speeds.iter().all(|s| s.abs() < 0.05),
                "{:?}",
                rig.nodes.speeds
            );
            assert!(
                k > 200,
                "standstill after {k} periods: too soon for the ramp"
            );
            assert_eq!(rig.node.app.cause(), Some(cause), "the first cause is kept");
            return;
        }
        assert_eq!(rig.node.app.state(), State::Stopping);
        let tau = torques(&out);
        let moving = rig.nodes.speeds.iter().any(|s| *s > 0.1);
        assert!(
            !moving || tau.iter().all(|t| *t <= 0.0 && t.abs() <= 50.0),
            "period {k}: {tau:?} at {:?}",
            rig.nodes.speeds
        );
    }
    panic!("no standstill within 400 periods: {:?}", rig.nodes.speeds);
}

fn zero_and_disabling(out: &Outbox) -> bool {
    let disables = messages(out)
        .iter()
        .filter(|m| matches!(m, Message::DriveControl(c) if c.command == DriveCommand::Disable))
        .count();
    torques(out) == [0.0; 4] && disables == 4
}

#[test]
fn starts_up_tracks_and_stops_on_request() {
    let mut rig = Rig::new();
    assert_eq!(rig.node.app.state(), State::Boot);
    rig.run_until(State::WaitForNodes, 1);
    rig.run_until(State::Enabling, 200);
    rig.run_until(State::Ready, 200);
    assert_eq!(rig.nodes.drives, [DriveState::Enabled; 4]);
    // Start without a selection tracks the paper circle.
    rig.mission(MissionCommand::Start);
    rig.run_until(State::Tracking, 2);
    let out = (0..500).map(|_| rig.step()).last().unwrap();
    let tau = torques(&out);
    assert!(
        tau.iter().all(|t| t.abs() > 0.1 && t.abs() <= 150.0),
        "{tau:?}"
    );
    rig.mission(MissionCommand::Stop);
    rig.run_until(State::Stopping, 2);
    // The scripted wheels keep turning, so stopping ends by its 3 s time-out.
    let out = rig.run_until(State::SafeStop, 3100);
    assert!(zero_and_disabling(&out));
    assert_eq!(rig.node.app.cause(), Some(StopCause::Requested));
    assert_eq!(rig.nodes.drives, [DriveState::Disabled; 4]);
}

#[test]
fn a_silent_drive_means_braking_three_periods_after_its_first_missing_frame() {
    let mut rig = Rig::tracking();
    rig.nodes.silent[Drive::Fr as usize] = true;
    // Periods 1, 2, 3 without FR's feedback: still tracking.
    for k in 1..=3 {
        rig.step();
        assert_eq!(rig.node.app.state(), State::Tracking, "period {k}");
    }
    let out = rig.step();
    assert_eq!(rig.node.app.state(), State::Stopping);
    // FR, which may still listen, gets the torque of its side partner RR.
    let tau = torques(&out);
    assert_eq!(tau[Drive::Fr as usize], tau[Drive::Rr as usize], "{tau:?}");
    assert_brakes_to_standstill(&mut rig, StopCause::FeedbackTimeout(Drive::Fr));
    for _ in 0..50 {
        assert_eq!(torques(&rig.step()), [0.0; 4], "SafeStop is latched");
    }
}

#[test]
fn a_flagged_speed_is_not_trusted_and_when_it_persists_the_robot_brakes() {
    let mut rig = Rig::tracking();
    // Two flagged frames are ridden through.
    rig.nodes.clamped[Drive::Rr as usize] = true;
    rig.step();
    rig.step();
    rig.nodes.clamped[Drive::Rr as usize] = false;
    for _ in 0..10 {
        rig.step();
    }
    assert_eq!(rig.node.app.state(), State::Tracking);
    // Persisting: the drive answers, but its speed is out of range. Three periods of feedback
    // time-out, then braking, with RR given its partner FR's torque (its 40.95 rad/s would
    // otherwise ask for all the braking torque there is).
    rig.nodes.clamped[Drive::Rr as usize] = true;
    for k in 1..=3 {
        rig.step();
        assert_eq!(rig.node.app.state(), State::Tracking, "period {k}");
    }
    let out = rig.step();
    let tau = torques(&out);
    assert_eq!(tau[Drive::Rr as usize], tau[Drive::Fr as usize], "{tau:?}");
    assert_brakes_to_standstill(&mut rig, StopCause::MeasurementOutOfRange(Drive::Rr));
}

#[test]
fn with_both_drives_of_one_side_lost_braking_is_impossible_and_the_torque_goes_off() {
    let mut rig = Rig::tracking();
    rig.nodes.silent[Drive::Fl as usize] = true;
    rig.nodes.silent[Drive::Rl as usize] = true;
    let out = rig.run_until(State::SafeStop, 4);
    assert!(zero_and_disabling(&out));
    assert_eq!(
        rig.node.app.cause(),
        Some(StopCause::FeedbackTimeout(Drive::Fl))
    );
}

#[test]
fn a_cause_of_category_0_stops_with_the_torque_off_at_once() {
    let mut config = AppConfig::paper();
    config.stop_categories.emergency_stop = StopCategory::Cat0;
    let mut rig = Rig::tracking_with(config);
    rig.node
        .app
        .on_frame(&CanFrame::new(StandardId::ZERO, &[0x06]).unwrap());
    assert!(zero_and_disabling(&rig.node.tick()));
    assert_eq!(rig.node.app.state(), State::SafeStop);
}

#[test]
fn a_lost_pose_means_braking_after_its_time_out() {
    let mut rig = Rig::tracking();
    rig.nodes.pose = false;
    // The last pose came in the 10 ms before: stopping within its 50 ms limit plus that.
    let limit = (AppConfig::paper().pose_timeout_s / 1e-3) as u32 + 10;
    rig.run_until(State::Stopping, limit + 1);
    // Braking needs only the wheel speeds.
    assert_brakes_to_standstill(&mut rig, StopCause::PoseTimeout);
}

#[test]
fn a_lost_heartbeat_stops_when_it_is_one_period_older_than_its_limit() {
    // 0.5 s at 1 kHz is 500 periods; 0.5 / 1e-3 in f32 is 499.99997, and truncating it made
    // every limit given in seconds one period short.
    let limit = 500;
    assert_eq!(AppConfig::paper().heartbeat_timeout_s, 0.5);
    let mut rig = Rig::tracking();
    // Statuses come at ticks that are multiples of 100: stop RL's just after one.
    while rig.tick % 100 != 1 {
        rig.step();
    }
    rig.nodes.no_heartbeat[1] = true;
    // The last status arrived before the tick one period ago: it is 1 period old now.
    for age in 1..=limit {
        rig.step();
        assert_eq!(
            rig.node.app.state(),
            State::Tracking,
            "heartbeat {age} periods old"
        );
    }
    rig.step();
    assert_brakes_to_standstill(&mut rig, StopCause::HeartbeatTimeout(Drive::Rl.node()));
}

#[test]
fn an_emergency_stop_frame_brakes_from_the_next_tick() {
    // A decodable stop, as `cansend can0 000#06` sends it, and an undecodable one.
    for payload in [&[0x06u8][..], &[]] {
        let mut rig = Rig::tracking();
        let frame = CanFrame::new(StandardId::ZERO, payload).unwrap();
        rig.node.app.on_frame(&frame);
        rig.step();
        assert_brakes_to_standstill(&mut rig, StopCause::EmergencyStop);
    }
}

#[test]
fn corrupted_replayed_and_stale_frames_are_dropped_counted_and_never_used() {
    let mut rig = Rig::tracking();
    let before = rig.node.app.rx_stats();
    // FR reports a fault, but the frame is corrupted on the way: the CRC no longer matches.
    let fault = DriveFeedback {
        drive: Drive::Fr,
        state: DriveState::Fault,
        speed_radps: 0.0,
        speed_clamped: false,
        torque_nm: 0.0,
    };
    let good = rig.nodes.frame(Message::DriveFeedback(fault));
    let mut data = good.data().to_vec();
    data[2] ^= 0x01;
    rig.node
        .app
        .on_frame(&CanFrame::new(good.id(), &data).unwrap());
    // A replay of the last pose frame, and a pose with a counter that jumped back.
    let pose = rig.nodes.frame(Message::Pose(Pose {
        x_m: 9.0,
        y_m: 9.0,
        theta_rad: 0.0,
    }));
    rig.node.app.on_frame(&pose);
    rig.node.app.on_frame(&pose);
    let mut stale = pose.data().to_vec();
    stale[1] = (stale[1] & 0xF0) | ((stale[1].wrapping_sub(3)) & 0x0F);
    stale[0] = can_protocol::e2e::crc8(0x030, &stale[1..]);
    rig.node
        .app
        .on_frame(&CanFrame::new(pose.id(), &stale).unwrap());
    let after = rig.node.app.rx_stats();
    assert_eq!(after.bad_crc - before.bad_crc, 1);
    assert_eq!(after.repeated - before.repeated, 1);
    assert_eq!(after.stale - before.stale, 1);
    let out = rig.step();
    assert_eq!(
        rig.node.app.state(),
        State::Tracking,
        "the corrupted fault was used: {:?}",
        rig.node.app.cause()
    );
    assert_ne!(torques(&out), [0.0; 4]);
}

#[test]
fn a_drive_sending_only_corrupted_frames_is_a_silent_drive() {
    let mut rig = Rig::tracking();
    rig.nodes.silent[Drive::Rl as usize] = true;
    let mut stopped_after = None;
    for k in 1..=10 {
        let fb = DriveFeedback {
            drive: Drive::Rl,
            state: DriveState::Enabled,
            speed_radps: 2.0,
            speed_clamped: false,
            torque_nm: 0.0,
        };
        let f = rig.nodes.frame(Message::DriveFeedback(fb));
        let mut data = f.data().to_vec();
        data[4] ^= 0x80;
        rig.node
            .app
            .on_frame(&CanFrame::new(f.id(), &data).unwrap());
        rig.step();
        if rig.node.app.state() != State::Tracking {
            stopped_after = Some(k);
            break;
        }
    }
    assert_eq!(stopped_after, Some(4));
    assert_brakes_to_standstill(&mut rig, StopCause::FeedbackTimeout(Drive::Rl));
}

#[test]
fn a_drive_fault_stops_and_an_enable_that_never_comes_times_out() {
    // A faulted drive cuts its own torque and keeps reporting: the other three brake.
    let mut rig = Rig::tracking();
    rig.nodes.drives[Drive::Rr as usize] = DriveState::Fault;
    rig.step();
    assert_brakes_to_standstill(&mut rig, StopCause::DriveFault(Drive::Rr));

    let mut rig = Rig::new();
    rig.nodes.never_enable[Drive::Fl as usize] = true;
    rig.run_until(State::Enabling, 200);
    let out = rig.run_until(State::SafeStop, 1100);
    assert!(zero_and_disabling(&out));
    assert_eq!(rig.node.app.cause(), Some(StopCause::EnableTimeout));
}

#[test]
fn deadline_overruns_are_reported_in_the_controller_status() {
    let mut rig = Rig::tracking();
    rig.node.app.record_overruns(3);
    let status = (0..100)
        .flat_map(|_| messages(&rig.step()))
        .find_map(|m| match m {
            Message::ControllerStatus(s) => Some(s),
            _ => None,
        })
        .expect("a status every 100 ms");
    assert_eq!(
        (status.state, status.deadline_overruns),
        (State::Tracking, 3)
    );
    assert!(
        status.pos_err_m > 0.1 && status.pos_err_m < 1.0,
        "{status:?}"
    );
}

#[test]
fn nodes_that_never_appear_keep_it_waiting_with_zero_torque() {
    let mut rig = Rig::new();
    rig.nodes.silent = [true; 4];
    for _ in 0..1000 {
        assert_eq!(torques(&rig.step()), [0.0; 4]);
    }
    assert_eq!(rig.node.app.state(), State::WaitForNodes);
}

#[test]
fn a_configuration_that_cannot_run_is_a_fault_naming_the_value() {
    let mut config = AppConfig::paper();
    config.pose_timeout_s = f32::NAN;
    let mut app = App::new(config);
    assert!(zero_and_disabling(
        &app.tick(&mut firmware::mission::Routes::new())
    ));
    assert_eq!(app.state(), State::Fault);
    match app.cause() {
        Some(StopCause::Config(e)) => assert_eq!(e.field, "pose_timeout_s"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_stop_sent_before_the_start_does_not_end_the_run() {
    let mut rig = Rig::new();
    rig.run_until(State::Ready, 400);
    rig.mission(MissionCommand::Stop);
    rig.mission(MissionCommand::Start);
    rig.run_until(State::Tracking, 2);
    for _ in 0..10 {
        rig.step();
    }
    assert_eq!(rig.node.app.state(), State::Tracking);
}

#[test]
fn a_bus_off_stops_a_tracking_node_at_once_and_its_periods_are_counted() {
    use can_protocol::canopen::layout::Bus;
    use can_protocol::BusState;
    let mut rig = Rig::tracking();
    // error-passive: the node still sends, and tracks on
    rig.node
        .app
        .on_bus_state(Bus::Fdcan1, BusState::ErrorPassive);
    assert_ne!(torques(&rig.step()), [0.0; 4]);
    assert_eq!(rig.node.app.state(), State::Tracking);
    // off the bus: nothing it sends arrives, so no braking to command (category 0)
    for _ in 0..5 {
        rig.node.app.on_bus_state(Bus::Fdcan1, BusState::BusOff);
        assert!(zero_and_disabling(&rig.step()) || rig.node.app.state() == State::SafeStop);
    }
    assert_eq!(rig.node.app.state(), State::SafeStop);
    assert_eq!(rig.node.app.cause(), Some(StopCause::BusOff(Bus::Fdcan1)));
    let h = rig.node.app.link().bus(Bus::Fdcan1);
    assert_eq!(
        (h.error_passive_events, h.bus_off_events, h.bus_off_periods),
        (1, 1, 5)
    );
    assert_eq!(rig.node.app.link().bus(Bus::Fdcan2).bus_off_events, 0);
    // back on the bus it waits for the host, as after a feedback loss; a reset starts over
    rig.node
        .app
        .on_bus_state(Bus::Fdcan1, BusState::ErrorActive);
    for _ in 0..50 {
        rig.step();
    }
    assert_eq!(rig.node.app.state(), State::SafeStop);
    rig.mission(MissionCommand::Reset);
    rig.run_until(State::Ready, 600);
}

#[test]
fn every_frame_a_transmitter_refuses_or_pushes_out_is_counted_by_its_message() {
    use can_protocol::canopen::layout::Bus;
    use can_protocol::spec::id;
    use embedded_can::Id;
    use firmware::{Outgoing, Sent, TrySend};
    /// Refuses everything while `refuse`, else queues, pushing out one DriveControl frame
    /// for each ControllerStatus it takes.
    struct Scripted {
        refuse: bool,
        queued: u32,
    }
    impl TrySend for Scripted {
        fn try_send(&mut self, f: &CanFrame) -> Sent {
            if self.refuse {
                return Sent::Refused;
            }
            self.queued += 1;
            match f.id() {
                Id::Standard(s) if s.as_raw() == id::CONTROLLER_STATUS => {
                    Sent::PushedOut(StandardId::new(id::DRIVE_CONTROL).unwrap().into())
                }
                _ => Sent::Queued,
            }
        }
    }
    let mut rig = Rig::tracking();
    let mut tx = Scripted {
        refuse: true,
        queued: 0,
    };
    let (mut statuses, mut healths, mut last_health) = (0, 0, None);
    for period in 0..2000 {
        tx.refuse = period < 1000;
        let out = rig.step();
        let sent = messages(&out);
        let status = sent
            .iter()
            .any(|m| matches!(m, Message::ControllerStatus(_)));
        if status && tx.refuse {
            statuses += 1;
        }
        for m in &sent {
            if let Message::ControllerHealth(h) = m {
                healths += 1;
                last_health = Some(*h);
            }
        }
        rig.node.app.transmit(&out, Bus::Fdcan1, &mut tx);
    }
    let drops = rig.node.app.link().tx;
    let of = |m: Outgoing| m as usize;
    assert_eq!(drops.refused[of(Outgoing::TorqueCommand)], 1000);
    assert_eq!(drops.refused[of(Outgoing::ControllerStatus)], statuses);
    assert_eq!(statuses, 10, "a status every 100 ms");
    assert_eq!(healths, 2, "the link health every second");
    assert_eq!(drops.refused[of(Outgoing::ControllerHealth)], 1);
    assert_eq!(drops.refused_total(), 1011);
    // the second 1000 periods: every frame queued, one pushed out per status taken
    assert_eq!(tx.queued, 1011);
    // the second second's health, on the bus, tells the first second's refusals
    assert_eq!(last_health.map(|h| h.tx_refused), Some(1011));
    assert_eq!(drops.pushed_out[of(Outgoing::DriveControl)], 10);
    assert_eq!(drops.pushed_out_total(), 10);
    // the receive queue's overflows, as the platform reports them, saturating
    rig.node.app.record_rx_overflows(7);
    assert_eq!(rig.node.app.link().rx_overflows, 7);
    rig.node.app.record_rx_overflows(u32::MAX);
    assert_eq!(rig.node.app.link().rx_overflows, u32::MAX);
}

/// A request is for the tick after it: a start sent while the node still enables is not kept
/// for its Ready (the robot must not move off by itself later), a stop sent in Ready is not
/// kept for the run, and an emergency stop that comes with a reset is not reset away.
#[test]
fn a_request_is_for_the_next_tick_and_an_emergency_stop_beats_a_reset_that_comes_with_it() {
    let mut rig = Rig::new();
    rig.run_until(State::Enabling, 200);
    rig.mission(MissionCommand::Start);
    rig.run_until(State::Ready, 200);
    for _ in 0..100 {
        assert_eq!(torques(&rig.step()), [0.0; 4]);
    }
    assert_eq!(rig.node.app.state(), State::Ready, "a stale start moved it");
    rig.mission(MissionCommand::Stop);
    rig.step();
    rig.mission(MissionCommand::Start);
    rig.run_until(State::Tracking, 1);
    for _ in 0..100 {
        rig.step();
    }
    assert_eq!(
        rig.node.app.state(),
        State::Tracking,
        "a stale stop ended it"
    );
    rig.mission(MissionCommand::Stop);
    rig.step();
    assert_brakes_to_standstill(&mut rig, StopCause::Requested);
    let estop = CanFrame::new(StandardId::ZERO, &[0x06]).unwrap();
    rig.node.app.on_frame(&estop);
    rig.mission(MissionCommand::Reset);
    for _ in 0..10 {
        assert!(zero_and_disabling(&rig.step()) || rig.node.app.state() == State::SafeStop);
    }
    assert_eq!(rig.node.app.state(), State::SafeStop);
    assert_eq!(rig.node.app.cause(), Some(StopCause::Requested));
    // the reset alone is taken
    rig.mission(MissionCommand::Reset);
    rig.run_until(State::Ready, 600);
}

/// A set the node's own checks refuse, offered at a start (a dictionary's set is checked row
/// by row and across rows before it is published; the App checks its own time limits and the
/// controller's values again, as when it booted): the start is refused, naming the value, and
/// the node stays in Ready on the set it runs; the next good set starts.
#[test]
fn a_set_the_node_refuses_at_a_start_is_named_and_changes_nothing() {
    use firmware::app::StartRefused;
    use firmware::od::Published;
    let mut rig = Rig::new();
    rig.run_until(State::Ready, 400);
    let running = *rig.node.app.running_params();
    let mut bad = running;
    bad.timeouts.pose_s = 0.0;
    let mut good = running;
    good.timeouts.pose_s = 0.06;
    // one period as `Rig::step`, with `set` offered in place of the dictionary's
    let step = |rig: &mut Rig, set: firmware::params::NodeParams, generation| {
        for f in rig.nodes.frames(rig.tick) {
            rig.node.on_frame(&f);
        }
        assert!(rig.node.app.wants_set());
        rig.node.app.offer_set(&Published { set, generation });
        let out = rig.node.app.tick(&mut rig.node.routes);
        rig.nodes.obey(&out);
        rig.tick += 1;
    };
    rig.mission(MissionCommand::Start);
    step(&mut rig, bad, 1);
    assert_eq!(rig.node.app.state(), State::Ready);
    match rig.node.app.start_refused() {
        Some(StartRefused::Set(e)) => {
            assert_eq!((e.field, e.value), ("pose_timeout_s", 0.0));
            assert_eq!(StartRefused::Set(e).code(), 4);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(*rig.node.app.running_params(), running);
    // one the controller refuses (the node's time limits pass)
    let mut massless = running;
    massless.vehicle.m = 0.0;
    rig.mission(MissionCommand::Start);
    step(&mut rig, massless, 2);
    assert_eq!(rig.node.app.state(), State::Ready);
    match rig.node.app.start_refused() {
        Some(StartRefused::Set(e)) => assert_eq!((e.field, e.value), ("vehicle.m", 0.0)),
        other => panic!("{other:?}"),
    }
    assert_eq!(*rig.node.app.running_params(), running);
    for _ in 0..200 {
        assert_eq!(torques(&rig.step()), [0.0; 4]);
    }
    assert_eq!(rig.node.app.state(), State::Ready);
    rig.mission(MissionCommand::Start);
    step(&mut rig, good, 3);
    assert_eq!(rig.node.app.state(), State::Tracking);
    assert_eq!(rig.node.app.start_refused(), None);
    assert_eq!(*rig.node.app.running_params(), good);
}
