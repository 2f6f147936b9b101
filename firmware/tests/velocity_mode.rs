//! Velocity mode (teleop) on the node, frame by frame: the host's set-points taken only in the
//! mode and within the command limits (the rest refused and counted in 0x2200:12-14), route
//! uploads refused while it drives, and the deadman's stop after its time without a valid
//! set-point, not one period before.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

mod common;

use can_protocol::canopen::sdo_segments::request as req;
use can_protocol::{
    CanFrame, ControllerState as State, Message, MissionCommand, Trajectory, VelocityCommand,
};
use common::*;
use embedded_can::{Frame, Id, StandardId};
use firmware::mission::control;
use firmware::od::{self, status};
use firmware::{AppConfig, StopCause};

fn setpoint(rig: &mut Rig, v_mps: f32, w_radps: f32) {
    let f = rig
        .nodes
        .frame(Message::VelocityCommand(VelocityCommand { v_mps, w_radps }));
    rig.node.on_frame(&f);
}

/// One SDO request's answer (the node paces them: it may take some periods).
fn sdo(rig: &mut Rig, data: [u8; 8]) -> [u8; 8] {
    let f = CanFrame::new(StandardId::new(0x605).unwrap(), &data).unwrap();
    rig.node.on_frame(&f);
    let answer = Id::Standard(StandardId::new(SDO_ANSWER).unwrap());
    for _ in 0..200 {
        if let Some(a) = rig.step().frames().find(|f| f.id() == answer) {
            return a.data().try_into().unwrap();
        }
    }
    panic!("no answer to {data:02x?}");
}

/// 0x2200:12-14, as of the node's next view of itself (10 Hz).
fn counts(rig: &mut Rig) -> [u32; 3] {
    for _ in 0..100 {
        rig.step();
    }
    [
        status::SETPOINTS_TAKEN,
        status::SETPOINTS_OUT_OF_RANGE,
        status::SETPOINTS_OUTSIDE_MODE,
    ]
    .map(|sub| {
        let a = sdo(rig, req(0x40, od::STATUS, sub, [0; 4]));
        assert_eq!(a[0] & 0xF0, 0x40, "0x2200:{sub}: {a:02x?}");
        u32::from_le_bytes([a[4], a[5], a[6], a[7]])
    })
}

/// A rig in Ready whose wheels turn with their torque.
fn ready() -> Rig {
    let mut rig = Rig::new();
    rig.nodes.physical = true;
    rig.nodes.speeds = [0.0; 4];
    rig.run_until(State::Ready, 400);
    rig
}

fn start_velocity_mode(rig: &mut Rig) {
    rig.mission(MissionCommand::Select(Trajectory::Velocity));
    rig.mission(MissionCommand::Start);
    rig.run_until(State::Tracking, 2);
}

#[test]
fn set_points_are_taken_in_velocity_mode_within_the_limits_and_refused_and_counted_otherwise() {
    let mut rig = ready();
    let limits = AppConfig::paper().controller.commands;
    // before the mode: refused, counted, and nothing moves
    setpoint(&mut rig, 0.5, 0.0);
    assert_eq!(torques(&rig.step()), [0.0; 4]);
    assert_eq!(counts(&mut rig), [0, 0, 1]);

    start_velocity_mode(&mut rig);
    setpoint(&mut rig, 0.5, 0.0);
    for _ in 0..20 {
        rig.step();
    }
    // accelerating forward: every wheel's torque drives forward
    let tau = torques(&rig.step());
    assert!(tau.iter().all(|t| *t > 0.0), "{tau:?}");
    // beyond each limit, by one count of the signal: refused, never clamped
    let over = [
        (limits.v_mps + 0.001, 0.0),
        (-limits.v_mps - 0.001, 0.0),
        (0.0, limits.w_radps + 0.001),
        (0.0, -limits.w_radps - 0.001),
    ];
    for (v, w) in over {
        setpoint(&mut rig, v, w);
    }
    // and at the limits: taken
    setpoint(&mut rig, -limits.v_mps, 0.0);
    setpoint(&mut rig, 0.5, 0.0);
    assert_eq!(counts(&mut rig), [3, 4, 1]);
    assert_eq!(rig.node.app.state(), State::Tracking);
    let mut moving = rig.nodes.speeds;
    for _ in 0..200 {
        rig.step();
        moving = rig.nodes.speeds;
    }
    assert!(
        moving.iter().all(|w| *w > 0.0),
        "the wheels turn forward: {moving:?}"
    );
}

#[test]
fn a_route_upload_is_refused_while_the_robot_drives_in_velocity_mode() {
    let mut rig = ready();
    start_velocity_mode(&mut rig);
    for k in 0..300 {
        if k % 20 == 0 {
            setpoint(&mut rig, 0.2, 0.1);
        }
        rig.step();
    }
    for value in [control::BEGIN, control::COMMIT] {
        let a = sdo(&mut rig, req(0x2F, od::ROUTE_CONTROL, 0, [value, 0, 0, 0]));
        assert_eq!(
            (a[0], u32::from_le_bytes([a[4], a[5], a[6], a[7]])),
            (0x80, 0x0800_0022),
            "0x2302 = {value}"
        );
    }
    assert_eq!(rig.node.app.state(), State::Tracking);
}

/// The deadman runs from the last valid set-point (from the start before the first one): the
/// node stops, braking, with its own cause once the time is past, and not a period before.
#[test]
fn the_deadman_stops_the_robot_after_its_time_without_a_valid_set_point() {
    let deadman = (AppConfig::paper().deadman_s / DT).round() as u32;
    // no set-point at all since the start
    let mut rig = ready();
    start_velocity_mode(&mut rig);
    for _ in 0..deadman - 1 {
        rig.step();
    }
    assert_eq!(rig.node.app.state(), State::Tracking);
    rig.run_until(State::Stopping, 3);
    assert_eq!(rig.node.app.cause(), Some(StopCause::Deadman));

    // set-points at 50 Hz for a second, then out-of-range ones only: those do not hold it
    let mut rig = ready();
    start_velocity_mode(&mut rig);
    for k in 0..1000 {
        if k % 20 == 0 {
            setpoint(&mut rig, 0.3, 0.0);
        }
        rig.step();
    }
    for k in 0..deadman - 20 {
        if k % 20 == 0 {
            setpoint(&mut rig, 9.0, 0.0);
        }
        rig.step();
        assert_eq!(rig.node.app.state(), State::Tracking, "{k}");
    }
    rig.run_until(State::Stopping, 25);
    assert_eq!(rig.node.app.cause(), Some(StopCause::Deadman));
    // braked to standstill, then SafeStop as after any stop
    rig.run_until(State::SafeStop, 3000);
}
