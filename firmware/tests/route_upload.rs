//! Routes uploaded to the node over its SDO channel, frame by frame as a client sends them:
//! a route driven from its first knot to the underrun that ends it, and each refusal of the
//! validation list with its abort code and 0x2301's account of it, while the robot goes on
//! driving the active route.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

mod common;

use can_protocol::canopen::sdo_segments as seg;
use can_protocol::{CanFrame, ControllerState as State, MissionCommand, Trajectory};
use common::*;
use controller_core::route::{Knot, Progress, Segment};
use embedded_can::{Frame, Id, StandardId};
use firmware::mission::{self, control, SEGMENT_BYTES};
use firmware::od::{self, route_status as rs};
use firmware::StopCause;
use seg::request as req;

fn abort_code(r: [u8; 8]) -> Option<u32> {
    (r[0] == 0x80).then(|| u32::from_le_bytes([r[4], r[5], r[6], r[7]]))
}

/// A client of the node's SDO channel on a rig.
struct Client {
    rig: Rig,
}

impl Client {
    fn send(&mut self, data: &[u8]) -> [u8; 8] {
        let f = CanFrame::new(StandardId::new(0x605).unwrap(), data).unwrap();
        self.rig.node.on_frame(&f);
        for _ in 0..100 {
            let out = self.rig.step();
            let answer: Option<[u8; 8]> = out
                .frames()
                .find(|f| f.id() == Id::Standard(StandardId::new(0x585).unwrap()))
                .map(|a| a.data().try_into().unwrap());
            if let Some(a) = answer {
                return a;
            }
        }
        panic!("no answer to {data:02x?}");
    }

    fn control(&mut self, value: u8) -> Result<(), u32> {
        let r = self.send(&req(0x2F, od::ROUTE_CONTROL, 0, [value, 0, 0, 0]));
        abort_code(r).map_or(Ok(()), Err)
    }

    fn read(&mut self, sub: u8) -> u32 {
        let r = self.send(&req(0x40, od::ROUTE_STATUS, sub, [0; 4]));
        assert_eq!(abort_code(r), None, "0x2301:{sub}");
        u32::from_le_bytes([r[4], r[5], r[6], r[7]])
    }

    /// A segmented download of `record` to 0x2300: the abort code, if any.
    fn record(&mut self, record: &[u8]) -> Result<(), u32> {
        self.download(od::ROUTE_SEGMENT, record)
    }

    /// A segmented download of `record` to `index`: the abort code, if any.
    fn download(&mut self, index: u16, record: &[u8]) -> Result<(), u32> {
        let size = (record.len() as u32).to_le_bytes();
        let r = self.send(&req(0x21, index, 0, size));
        abort_code(r).map_or(Ok(()), Err)?;
        for f in seg::download_segments(record) {
            abort_code(self.send(&f)).map_or(Ok(()), Err)?;
        }
        Ok(())
    }

    fn segment(&mut self, s: &Segment) -> Result<(), u32> {
        self.record(&mission::encode(s))
    }

    fn mission(&mut self, m: MissionCommand) {
        self.rig.mission(m);
    }
}

/// The paper circle's COG state `t` s along it.
fn circle_knot(t: f32) -> Knot {
    let (r, v) = (2.5f32, 0.5f32);
    let (s, c) = (v * t / r).sin_cos();
    Knot {
        p: [r * c, r * s],
        v: [-v * s, v * c],
        a: [-v * v / r * c, -v * v / r * s],
    }
}

fn circle(index: u32) -> Segment {
    let t = index as f32 * 0.5;
    Segment {
        index,
        duration_s: 0.5,
        start: circle_knot(t),
        end: circle_knot(t + 0.5),
    }
}

/// A rig in Ready (the robot at (2.1, 0), 0.4 m inside the circle) with `n` segments of the
/// paper circle uploaded and committed.
fn with_circle(n: u32) -> Client {
    let mut rig = Rig::new();
    rig.run_until(State::Ready, 400);
    let mut c = Client { rig };
    c.control(control::BEGIN).unwrap();
    for i in 0..n {
        c.segment(&circle(i)).unwrap();
    }
    c.control(control::COMMIT).unwrap();
    c
}

/// Eight half-second segments: the robot starts on them, drives them, and the route runs dry
/// at the eighth; it slows along the circle and stops on it, the stop cause naming the
/// underrun.
#[test]
fn an_uploaded_route_is_driven_until_it_runs_dry_and_the_stop_names_the_underrun() {
    let mut c = with_circle(8);
    assert_eq!(c.read(rs::TAKEN), 8);
    assert_eq!(c.read(rs::NEXT), 8);
    c.mission(MissionCommand::Select(Trajectory::Route));
    c.mission(MissionCommand::Start);
    c.rig.run_until(State::Tracking, 5);
    assert_eq!(c.rig.node.app.route_progress(), Some(Progress::Driving));
    // 4 s of route: at 0.5 m/s and half the command deceleration (1.47 m/s^2) the slowing
    // begins 0.085 m before its end, 0.17 s early, and takes 0.34 s
    let mut slowed_at = None;
    for tick in 0..5000u32 {
        c.rig.step();
        let p = c.rig.node.app.route_progress();
        if p == Some(Progress::Underrun) && slowed_at.is_none() {
            slowed_at = Some(tick);
        }
        if c.rig.node.app.state() != State::Tracking {
            break;
        }
    }
    let slowed = slowed_at.expect("an underrun") as f32 * 1e-3;
    assert!((slowed - 3.83).abs() < 0.02, "slowing from {slowed} s");
    assert_eq!(c.rig.node.app.cause(), Some(StopCause::RouteUnderrun));
    assert_eq!(c.rig.node.app.state(), State::Stopping);
}

/// Each refusal of the validation list, sent as raw SDO frames into a new upload while the
/// robot drives a committed route: its abort code, 0x2301's account (the code, the segment,
/// the quantity), nothing taken, and the robot still on its route.
#[test]
fn each_refused_segment_gets_its_abort_and_the_robot_keeps_driving_its_route() {
    let mut c = with_circle(200);
    c.mission(MissionCommand::Select(Trajectory::Route));
    c.mission(MissionCommand::Start);
    c.rig.run_until(State::Tracking, 5);
    // a commit while it drives a route
    assert_eq!(c.control(control::BEGIN), Ok(()));
    assert_eq!(
        c.control(control::COMMIT),
        Err(0x0800_0020),
        "nothing uploaded"
    );
    assert_eq!(c.read(rs::REFUSAL), 4);
    c.segment(&circle(0)).unwrap();
    assert_eq!(c.control(control::COMMIT), Err(0x0800_0022), "while moving");
    assert_eq!(c.read(rs::REFUSAL), 5);
    let ok = circle(1);
    let with = |f: &dyn Fn(&mut Segment)| {
        let mut s = ok;
        f(&mut s);
        s
    };
    // (what, record, abort, 0x2301:4, its quantity)
    let mut crc = mission::encode(&ok);
    crc[10] ^= 1;
    let cases: Vec<(&str, Vec<u8>, u32, u32, u32)> = vec![
        (
            "out of order",
            mission::encode(&with(&|s| s.index = 3)).to_vec(),
            0x0604_0043,
            6,
            0,
        ),
        (
            "NaN",
            mission::encode(&with(&|s| s.end.p[0] = f32::NAN)).to_vec(),
            0x0609_0030,
            7,
            0,
        ),
        (
            "inf",
            mission::encode(&with(&|s| s.start.a[1] = f32::INFINITY)).to_vec(),
            0x0609_0030,
            7,
            0,
        ),
        (
            "too short",
            mission::encode(&with(&|s| s.duration_s = 0.1)).to_vec(),
            0x0609_0032,
            8,
            1,
        ),
        (
            "back in time",
            mission::encode(&with(&|s| s.duration_s = -0.5)).to_vec(),
            0x0609_0032,
            8,
            1,
        ),
        (
            "position jump",
            mission::encode(&with(&|s| s.start.p[1] += 0.05)).to_vec(),
            0x0609_0031,
            8,
            2,
        ),
        (
            "velocity jump",
            mission::encode(&with(&|s| s.start.v[0] += 0.05)).to_vec(),
            0x0609_0031,
            8,
            3,
        ),
        (
            "acceleration jump",
            mission::encode(&with(&|s| s.start.a[0] += 0.05)).to_vec(),
            0x0609_0031,
            8,
            4,
        ),
        ("CRC", crc.to_vec(), 0x0609_0030, 2, 0),
    ];
    for (what, record, abort, refusal, quantity) in cases {
        assert_eq!(c.record(&record), Err(abort), "{what}");
        assert_eq!(c.read(rs::REFUSAL), refusal, "{what}");
        assert_eq!(c.read(rs::QUANTITY), quantity, "{what}");
        if refusal >= 6 {
            assert_eq!(
                c.read(rs::SEGMENT),
                u32::from_le_bytes(record[..4].try_into().unwrap()),
                "{what}"
            );
        }
        assert_eq!(c.read(rs::TAKEN), 1, "{what}: nothing taken");
        assert_eq!(c.rig.node.app.state(), State::Tracking, "{what}");
        assert_eq!(
            c.rig.node.app.route_progress(),
            Some(Progress::Driving),
            "{what}"
        );
    }
    // a record of the wrong length is refused at its initiate
    assert_eq!(c.record(&[0; SEGMENT_BYTES - 1]), Err(0x0607_0010));
    // the bounds on the motion, each on a first segment of a new upload
    let line = |v0: f32, v1: f32, a: f32, d: f32| Segment {
        index: 0,
        duration_s: d,
        start: Knot {
            p: [0.0, 0.0],
            v: [v0, 0.0],
            a: [a, 0.0],
        },
        end: Knot {
            p: [(v0 + v1) / 2.0 * d, 0.0],
            v: [v1, 0.0],
            a: [a, 0.0],
        },
    };
    let arc = |v: f32, r: f32| {
        let k = |t: f32| {
            let (s, co) = (v * t / r).sin_cos();
            Knot {
                p: [r * co, r * s],
                v: [-v * s, v * co],
                a: [-v * v / r * co, -v * v / r * s],
            }
        };
        Segment {
            index: 0,
            duration_s: 0.5,
            start: k(0.0),
            end: k(0.5),
        }
    };
    let motion = [
        (
            "too fast",
            line(3.5, 3.5, 0.0, 1.0),
            0x0609_0031,
            5,
            3.5,
            3.0,
        ),
        (
            "too slow",
            line(0.01, 0.01, 0.0, 1.0),
            0x0609_0032,
            5,
            0.01,
            0.05,
        ),
        (
            "braking too hard",
            line(2.5, 0.5, -4.0, 0.5),
            0x0609_0031,
            7,
            4.0,
            2.943,
        ),
        ("yaw rate", arc(0.3, 0.0375), 0x0609_0031, 6, 8.0, 6.67),
        ("lateral", arc(2.0, 1.0), 0x0609_0031, 8, 4.0, 2.943),
    ];
    for (what, s, abort, quantity, value, bound) in motion {
        assert_eq!(c.control(control::BEGIN), Ok(()));
        assert_eq!(c.segment(&s), Err(abort), "{what}");
        assert_eq!(
            (c.read(rs::REFUSAL), c.read(rs::QUANTITY)),
            (8, quantity),
            "{what}"
        );
        let got = f32::from_bits(c.read(rs::VALUE));
        let limit = f32::from_bits(c.read(rs::BOUND));
        assert!((got - value).abs() < 0.05 * value, "{what}: value {got}");
        assert!((limit - bound).abs() < 0.01, "{what}: bound {limit}");
        assert_eq!(c.read(rs::TAKEN), 0, "{what}");
        assert_eq!(
            c.rig.node.app.route_progress(),
            Some(Progress::Driving),
            "{what}"
        );
    }
    assert_eq!(c.rig.node.app.state(), State::Tracking);
}

/// An upload that was never begun, a full buffer, and a start too far from the route's first
/// knot: each refused, and the node as it was.
#[test]
fn no_upload_no_room_and_a_start_too_far_are_refused() {
    let mut rig = Rig::new();
    rig.run_until(State::Ready, 400);
    let mut c = Client { rig };
    assert_eq!(c.segment(&circle(0)), Err(0x0800_0022), "no upload begun");
    assert_eq!(c.read(rs::REFUSAL), 3);
    assert_eq!(c.control(control::COMMIT), Err(0x0800_0022));
    assert_eq!(c.control(9), Err(0x0609_0030), "no such control value");
    // a start on no route stays in Ready
    c.mission(MissionCommand::Select(Trajectory::Route));
    c.mission(MissionCommand::Start);
    for _ in 0..150 {
        c.rig.step();
    }
    assert_eq!(c.rig.node.app.state(), State::Ready);
    assert_eq!(c.read(rs::START_REFUSED), 1);
    // a route whose first knot is 1.5 m from the robot (at (2.1, 0)): refused at its start
    c.control(control::BEGIN).unwrap();
    let far = |i: u32| {
        let mut s = circle(i);
        for k in [&mut s.start, &mut s.end] {
            k.p[1] += 1.5;
        }
        s
    };
    for i in 0..3 {
        c.segment(&far(i)).unwrap();
    }
    c.control(control::COMMIT).unwrap();
    c.mission(MissionCommand::Start);
    for _ in 0..150 {
        c.rig.step();
    }
    assert_eq!(c.rig.node.app.state(), State::Ready);
    assert_eq!(c.read(rs::START_REFUSED), 2);
    // the buffer's 256 segments, then one more
    c.control(control::BEGIN).unwrap();
    for i in 0..256 {
        c.segment(&circle(i)).unwrap();
    }
    assert_eq!(c.read(rs::FREE), 0);
    assert_eq!(c.segment(&circle(256)), Err(0x0504_0005));
    assert_eq!(c.read(rs::REFUSAL), 9);
    assert_eq!(c.read(rs::TAKEN), 256);
}

/// A route 2.3 times the node's buffer, streamed by the host's `Streamer` as the node makes
/// room, frame by frame, while the robot drives it: started after its first 8 segments, it
/// never runs dry, and a lost answer mid-segment (the streamer's time-out, its abort and its
/// read of where the node is) loses no segment and sends none twice.
#[test]
fn a_route_longer_than_the_buffer_streams_through_it_and_a_lost_answer_resyncs() {
    use firmware::stream::{Milestone, Streamer};
    let route: Vec<Segment> = (0..600).map(circle).collect();
    let mut rig = Rig::new();
    rig.run_until(State::Ready, 400);
    let mut streamer = Streamer::new(route.len(), 8);
    let sdo = |data: [u8; 8]| CanFrame::new(StandardId::new(0x605).unwrap(), &data).unwrap();
    let (mut answer, mut lost, mut started, mut requests) = (None, false, false, 0u32);
    let mut taken_at = vec![];
    for tick in 0..400_000u32 {
        let now = f64::from(tick) * 1e-3;
        if let Some(a) = answer.take() {
            match streamer.answer(now, &a).unwrap() {
                Some(Milestone::Committed) => {
                    rig.mission(MissionCommand::Select(Trajectory::Route));
                    rig.mission(MissionCommand::Start);
                }
                Some(Milestone::Segment { taken }) => taken_at.push((taken, tick)),
                None => {}
            }
        }
        if let Some(r) = streamer.request(now, &route).unwrap() {
            rig.node.on_frame(&sdo(r));
            requests += 1;
        }
        let out = rig.step();
        answer = out
            .frames()
            .find(|f| f.id() == Id::Standard(StandardId::new(0x585).unwrap()))
            .map(|a| a.data().try_into().unwrap());
        // the answer to the fourth part of segment 300, lost on the bus
        if !lost && streamer.taken() == 300 && answer.is_some_and(|a: [u8; 8]| a[0] == 0x30) {
            answer = None;
            lost = true;
        }
        let state = rig.node.app.state();
        started |= state == State::Tracking;
        // (the route's last knot is no goal: its end is an underrun, once all is sent)
        if started && !streamer.done() {
            assert_ne!(
                rig.node.app.route_progress(),
                Some(Progress::Underrun),
                "at {now} s, {} segments taken",
                streamer.taken()
            );
        }
        if started && state != State::Tracking {
            break;
        }
    }
    assert!(lost && streamer.done(), "{streamer:?}");
    // all 600 taken, each once: the node expects the 601st
    assert_eq!(streamer.taken(), 600);
    let mut c = Client { rig };
    assert_eq!(c.read(rs::NEXT), 600);
    assert_eq!(c.read(rs::REFUSAL), 0, "no refusal");
    assert_eq!(c.rig.node.app.cause(), Some(StopCause::RouteUnderrun));
    // ten pairs a segment, a room report each time the buffer had room, one time-out's
    // abort and resync: at most 12 requests a segment on average
    assert!(requests < 12 * 600, "{requests} requests");
    // the first 8 before the start, in well under the controller's 5 s start-up allowance
    let (_, eighth) = taken_at[7];
    assert!(eighth < 3000, "8 segments took {eighth} ms");
}

/// A go-to-pose goal through 0x2303 as raw SDO frames: a start with none is refused (no
/// goal), a goal that is not three finite numbers is refused with its abort and the goal as it
/// was, a goal read back as written, one 1.5 m from the robot refused at its start, and one
/// within the envelope started: Tracking under the posture law.
#[test]
fn a_goal_pose_is_written_read_back_refused_when_bad_or_far_and_started_when_near() {
    let mut rig = Rig::new();
    rig.run_until(State::Ready, 400);
    let mut c = Client { rig };
    let goal = |x: f32, y: f32, theta: f32| {
        let mut b = vec![];
        for v in [x, y, theta] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b
    };
    c.mission(MissionCommand::Select(Trajectory::GoToPose));
    c.mission(MissionCommand::Start);
    for _ in 0..150 {
        c.rig.step();
    }
    assert_eq!(c.rig.node.app.state(), State::Ready);
    assert_eq!(c.read(rs::START_REFUSED), 1, "no goal written");
    assert_eq!(c.download(od::ROUTE_GOAL, &goal(2.0, 0.1, 1.6)), Ok(()));
    assert_eq!(
        c.download(od::ROUTE_GOAL, &goal(f32::NAN, 0.0, 0.0)),
        Err(0x0609_0030),
        "NaN"
    );
    assert_eq!(
        c.download(od::ROUTE_GOAL, &goal(1.0, 0.0, 0.0)[..8]),
        Err(0x0607_0010),
        "8 bytes"
    );
    assert_eq!(
        c.rig.node.routes.goal(),
        Some([2.0, 0.1, 1.6]),
        "as written first"
    );
    // read back (a segmented upload of 12 bytes)
    let r = c.send(&req(0x40, od::ROUTE_GOAL, 0, [0; 4]));
    assert_eq!(
        (r[0], u32::from_le_bytes([r[4], r[5], r[6], r[7]])),
        (0x41, 12)
    );
    let mut back = vec![];
    for k in 0..2 {
        let r = c.send(&seg::upload_segment(k));
        let (data, last) = seg::upload_segment_data(&r, k).unwrap();
        back.extend_from_slice(data);
        if last {
            break;
        }
    }
    assert_eq!(back, goal(2.0, 0.1, 1.6));
    // the robot is at (2.1, 0) (its COG 5 cm behind): 1.5 m away is too far
    assert_eq!(c.download(od::ROUTE_GOAL, &goal(2.05, 1.5, 0.0)), Ok(()));
    c.mission(MissionCommand::Start);
    for _ in 0..150 {
        c.rig.step();
    }
    assert_eq!(c.rig.node.app.state(), State::Ready);
    assert_eq!(c.read(rs::START_REFUSED), 2, "too far");
    assert_eq!(c.download(od::ROUTE_GOAL, &goal(2.0, 0.1, 1.6)), Ok(()));
    c.mission(MissionCommand::Start);
    c.rig.run_until(State::Tracking, 150);
    assert_eq!(c.read(rs::START_REFUSED), 0);
}

/// A robot that holds its goal and is asked to start what cannot start (a route, with none
/// uploaded) is refused and goes on holding: the refused start leaves the goal, the state and
/// the torque (none, at the goal) as they were.
#[test]
fn a_start_refused_on_the_goal_leaves_the_robot_holding_it() {
    let mut rig = Rig::new();
    rig.run_until(State::Ready, 400);
    // at rest on the pose the sensor reports: the goal is where the robot's COG is
    rig.nodes.speeds = [0.0; 4];
    let d = firmware::AppConfig::paper().controller.vehicle.d;
    let theta = 1.5;
    let cog = controller_core::kinematic::cog(d, 2.1, 0.0, theta);
    let mut c = Client { rig };
    let mut goal = vec![];
    for v in [cog[0], cog[1], theta] {
        goal.extend_from_slice(&v.to_le_bytes());
    }
    assert_eq!(c.download(od::ROUTE_GOAL, &goal), Ok(()));
    c.mission(MissionCommand::Select(Trajectory::GoToPose));
    c.mission(MissionCommand::Start);
    c.rig.run_until(State::Arrived, 500);
    c.mission(MissionCommand::Select(Trajectory::Route));
    c.mission(MissionCommand::Start);
    for k in 0..200 {
        assert_eq!(torques(&c.rig.step()), [0.0; 4], "period {k}");
        assert_eq!(c.rig.node.app.state(), State::Arrived, "period {k}");
    }
    assert_eq!(c.read(rs::START_REFUSED), 1, "no route");
}
