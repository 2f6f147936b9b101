//! The committed routes (hil-sim/routes/) on the full plant with the paper's controller, within
//! the 2 cm of steady RMS position error while the route moves, at p = 0 and 0.875:
//! - through the direct transport (the node's own cursor, no bus), and from a start off the
//!   route; where the tracking hands over to the node's stop on the goal's approach, within
//!   the arrival tolerance of the goal;
//! - through the firmware on the in-process bus, on both drive profiles: the host uploads each
//!   route over the node's SDO server, commits it after its first segments and streams the
//!   rest (`firmware::stream`); the node drives it to its goal, where its posture law brings
//!   the robot onto the goal and holds it (Arrived): arrival and hold as the issue judges them. A kilometre
//!   streams through the 256-segment buffer without running dry, within the SDO allowance; a
//!   host that falls silent on a corner ends in the underrun stop, on the path.

use std::path::PathBuf;

use controller_core::ControllerKind;
use hil_sim::log::Row;
use hil_sim::nodes::DriveProfileKind;
use hil_sim::report::{BusRun, Pacing, What};
use hil_sim::route::PlannedRoute;
use hil_sim::route_table::moving;
use hil_sim::scenario::{At, Scenario};
use hil_sim::transport::direct::simulate;
use hil_sim::transport::memory::simulate_bus;
use rayon::prelude::*;

fn route_scenario(file: &str, p: f64) -> Scenario {
    let mut sc = Scenario::preset("paper-circle").unwrap();
    sc.controller = ControllerKind::VfoPidSmc;
    sc.perturbation = p;
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("routes")
        .join(file);
    let planned = PlannedRoute::read(&path, &sc.route_limits().unwrap()).unwrap();
    sc.follow(planned, true);
    sc
}

/// RMS and max of the true COM's distance from the reference (m), over the rows from 10 s on
/// whose reference moves at 0.1 m/s or more (settled, and not yet on the goal's approach); and
/// where the tracking hands over to the node's stop (the last row whose reference moves at the
/// node's minimum speed): the distance to the goal, m, and the heading error, rad.
fn moving_errors(sc: &Scenario) -> (f64, f64, usize) {
    let run = simulate(sc, |_| {}).unwrap();
    assert_eq!(run.summary.step_errors, 0, "{}", sc.preset);
    let route = sc.route.as_ref().unwrap();
    let goal = route.segments.last().unwrap().end.p.map(f64::from);
    let handover = run
        .rows
        .iter()
        .rfind(|r| r.reference.v_d >= controller_core::route::MIN_SPEED_MPS)
        .unwrap();
    let d = f64::from(sc.vehicle.d);
    let theta = handover.truth.theta;
    // the COG's distance to the goal (the route's knots are the COG's)
    let cog = handover.truth.cog(d);
    let to_goal = (cog[0] - goal[0]).hypot(cog[1] - goal[1]);
    let heading = (theta - f64::from(handover.reference.q_d[2]) + std::f64::consts::PI)
        .rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI;
    // the arrival: within 1 cm and 0.02 rad (braking from under 0.05 m/s adds well
    // under a millimetre)
    assert!(
        to_goal <= 0.01 && heading.abs() <= 0.02,
        "{}: at the handover {to_goal} m from the goal, heading off by {heading} rad",
        route.file
    );
    moving(&run.rows)
}

fn distance(r: &Row) -> f64 {
    let [x, y, _] = r.reference.q_d.map(f64::from);
    (r.truth.x - x).hypot(r.truth.y - y)
}

/// The true COG's distance from `p` at the last row, m.
fn cog_to(sc: &Scenario, rows: &[Row], p: [f32; 2]) -> f64 {
    let cog = rows.last().unwrap().truth.cog(f64::from(sc.vehicle.d));
    (cog[0] - f64::from(p[0])).hypot(cog[1] - f64::from(p[1]))
}

/// The run ended as it expected, in Arrived, arrived and held as [`assert_held`] says.
fn assert_arrived(case: &str, r: &hil_sim::report::BusReport) {
    assert_eq!(r.unasked_stop, None, "{case}");
    assert_eq!(
        r.final_state,
        can_protocol::ControllerState::Arrived,
        "{case}"
    );
    assert_held(case, r.arrival);
}

/// The arrival and hold, judged on the plant's true motion: arrived within 1 cm and
/// 0.02 rad; for 5 s after, within them still, the wheels below 0.01 rad/s RMS, and no wheel
/// torque reversing more than twice at 1 N m or more.
fn assert_held(case: &str, arrival: Option<hil_sim::arrival::ArrivalReport>) {
    let a = arrival.unwrap_or_else(|| panic!("{case}: no arrival"));
    assert!(
        a.goal_error_m <= 0.01 && a.heading_error_rad <= 0.02,
        "{case}: arrived off the goal: {a:?}"
    );
    assert!(a.hold_s >= hil_sim::arrival::HOLD_S - 0.01, "{case}: {a:?}");
    assert!(
        a.hold_max_error_m <= 0.01
            && a.hold_max_heading_error_rad <= 0.02
            && a.hold_wheel_rms_radps < 0.01
            && a.hold_torque_reversals <= 2,
        "{case}: the hold: {a:?}"
    );
}

fn on_the_bus(
    file: &str,
    p: f64,
    profile: DriveProfileKind,
    law: ControllerKind,
) -> (Scenario, BusRun) {
    let mut sc = route_scenario(file, p);
    (sc.drive_profile, sc.controller) = (profile, law);
    let run = simulate_bus(&sc, Pacing::Lockstep, |_| {}).unwrap();
    (sc, run)
}

fn events<'a>(
    run: &'a BusRun,
    pick: impl Fn(&What) -> bool + 'a,
) -> impl Iterator<Item = &'a hil_sim::report::Event> {
    run.report.events.iter().filter(move |e| pick(&e.what))
}

#[test]
fn every_committed_route_is_followed_within_two_centimetres_while_it_moves() {
    let files = [
        "warehouse-loop.toml",
        "s-curve.toml",
        "lane-change.toml",
        "dock-approach.toml",
    ];
    let cases: Vec<(&str, f64)> = files
        .iter()
        .flat_map(|f| [(*f, 0.0), (*f, 0.875)])
        .collect();
    let results: Vec<_> = cases
        .par_iter()
        .map(|&(f, p)| (f, p, moving_errors(&route_scenario(f, p))))
        .collect();
    for (f, p, (rms, max, n)) in results {
        // at least 5 s of moving rows after the first 10 s
        assert!(n >= 5000, "{f} p={p}: {n} rows");
        assert!(rms <= 0.02, "{f} p={p}: RMS {rms} m (max {max} m)");
    }
}

/// From 0.3 m to the side of the warehouse loop's start and 0.5 rad off its heading: settled
/// within the first 10 s, then as above.
#[test]
fn the_warehouse_loop_from_a_start_off_it_settles_and_follows_it() {
    let mut sc = route_scenario("warehouse-loop.toml", 0.875);
    sc.initial.y_m += 0.3;
    sc.initial.theta_rad += 0.5;
    let (rms, max, _) = moving_errors(&sc);
    assert!(rms <= 0.02, "RMS {rms} m (max {max} m)");
}

/// Every committed route through the firmware on the in-process bus, both drive profiles, p =
/// 0 and 0.875, the paper's law and the robust law the README recommends (vfo-eso): uploaded and streamed whole, never run dry, followed within 2 cm while it moves,
/// arrived at its goal and held there (the tolerance and hold). The
/// node's SDO channel carried the upload and nothing else, no request refused, within its 30
/// pairs a second, and bus.log shows every request.
#[test]
fn every_route_is_uploaded_streamed_and_driven_to_its_goal_through_the_node_on_the_bus() {
    let files = [
        "warehouse-loop.toml",
        "s-curve.toml",
        "lane-change.toml",
        "dock-approach.toml",
    ];
    let cases: Vec<_> = files
        .iter()
        .flat_map(|f| [(*f, 0.0), (*f, 0.875)])
        .flat_map(|(f, p)| {
            [
                (f, p, DriveProfileKind::Native),
                (f, p, DriveProfileKind::Cia402),
            ]
        })
        .flat_map(|(f, p, d)| {
            [
                (f, p, d, ControllerKind::VfoPidSmc),
                (f, p, d, ControllerKind::VfoEso),
            ]
        })
        .collect();
    let results: Vec<_> = cases
        .par_iter()
        .map(|&(f, p, profile, law)| (f, p, profile, law, on_the_bus(f, p, profile, law)))
        .collect();
    for (f, p, profile, law, (sc, run)) in results {
        let case = format!("{f} p={p} {profile:?} {}", law.name());
        let n = sc.route.as_ref().unwrap().segments.len() as u32;
        let r = &run.report;
        assert_arrived(&case, r);
        let streamed: Vec<_> = events(&run, |w| matches!(w, What::RouteStreamed { .. })).collect();
        assert!(
            matches!(streamed[..], [e] if e.what == What::RouteStreamed { segments: n }),
            "{case}: {streamed:?}"
        );
        assert_eq!(
            events(&run, |w| *w == What::RouteUnderrun).count(),
            0,
            "{case}"
        );
        let (rms, max, rows) = moving(&run.rows);
        assert!(
            rows >= 4000 && rms <= 0.02,
            "{case}: RMS {rms} m (max {max} m) over {rows} rows"
        );
        let goal = sc.route.as_ref().unwrap().segments.last().unwrap().end.p;
        let to_goal = cog_to(&sc, &run.rows, goal);
        assert!(
            to_goal <= 0.01,
            "{case}: ended {to_goal} m from the goal's knot"
        );
        // ten pairs a segment, the begin and the commit (no room read: 256 segments of room)
        let sdo = r.node_sdo.unwrap();
        assert_eq!(sdo.requests, 10 * u64::from(n) + 2, "{case}: {sdo:?}");
        assert_eq!(
            (sdo.answers, sdo.aborts),
            (sdo.requests, 0),
            "{case}: {sdo:?}"
        );
        let allowance = can_protocol::canopen::layout::NODE_SDO_ANSWERS_PER_S as u64;
        assert!(sdo.busiest_second_answers <= allowance, "{case}: {sdo:?}");
        let logged = run.candump.lines().filter(|l| l.contains(" 605#")).count() as u64;
        assert_eq!(logged, sdo.requests, "{case}: bus.log's requests");
    }
}

/// The kilometre route (five laps, 2,077 half-second segments at 1 m/s) through the node's
/// 256-segment buffer: the host streams it as the node makes room, within the SDO allowance;
/// it never runs dry, and the robot follows it as well as the loop (within 2 cm), to its goal.
#[test]
fn a_kilometre_streams_through_the_buffer_without_running_dry() {
    let mut sc = route_scenario("kilometre.toml", 0.875);
    sc.drive_profile = DriveProfileKind::Native;
    let n = sc.route.as_ref().unwrap().segments.len() as u32;
    assert!(n >= 2000 && sc.route.as_ref().unwrap().summary.length_m >= 1000.0);
    // (a million rows: the summary alone is kept)
    let keep = hil_sim::record::Keep::default();
    let run = hil_sim::transport::memory::simulate_bus_with(&sc, Pacing::Lockstep, &keep, |_| {})
        .unwrap();
    let r = &run.report;
    assert_eq!(r.unasked_stop, None);
    assert_held("kilometre", r.arrival);
    assert!(r
        .events
        .iter()
        .any(|e| e.what == What::RouteStreamed { segments: n }));
    assert!(!r.events.iter().any(|e| e.what == What::RouteUnderrun));
    let s = &run.summary;
    assert!(
        s.steady_rms_pos_err_m <= 0.02 && s.max_pos_err_m <= 0.03,
        "RMS {} m, max {} m",
        s.steady_rms_pos_err_m,
        s.max_pos_err_m
    );
    let sdo = r.node_sdo.unwrap();
    let allowance = can_protocol::canopen::layout::NODE_SDO_ANSWERS_PER_S as u64;
    assert!(
        sdo.busiest_second_answers <= allowance && sdo.aborts == 0,
        "{sdo:?}"
    );
    // every segment once (ten pairs), the begin, the commit and the room reads
    assert!(sdo.requests >= 10 * u64::from(n) + 2, "{sdo:?}");
}

/// The host falls silent 4.5 s into the warehouse loop: the node's buffer runs dry on the
/// first corner (0.5 m radius); the robot slows along the corner and stops on it, within
/// 1.5 v^2 / (2 a_path) + 0.05 m of travel after the node saw the underrun (a_path =
/// `route::underrun_decel`, 1.47 m/s^2), never more than 2 cm off the reference path, and the
/// stop cause names the underrun. Both drive profiles.
#[test]
fn a_host_that_falls_silent_on_a_corner_ends_in_the_underrun_stop_on_the_path() {
    for profile in [DriveProfileKind::Native, DriveProfileKind::Cia402] {
        let mut sc = route_scenario("warehouse-loop.toml", 0.875);
        sc.drive_profile = profile;
        sc.faults.host_silent = Some(At { at_s: 4.5 });
        assert_eq!(sc.expected(), hil_sim::scenario::Expect::UnderrunStop);
        let run = simulate_bus(&sc, Pacing::Lockstep, |_| {}).unwrap();
        let r = &run.report;
        assert_eq!(r.unasked_stop, None, "{profile:?}");
        assert_eq!(
            r.stop_cause,
            Some(firmware::StopCause::RouteUnderrun),
            "{profile:?}"
        );
        let seen = events(&run, |w| *w == What::RouteUnderrun).next().unwrap();
        let at = seen.t.unwrap();
        let row = run.rows.iter().find(|x| x.t >= at).unwrap();
        let kappa = row.reference.w_d / row.reference.v_d;
        assert!(
            kappa > 1.0,
            "{profile:?}: the underrun at {at} s is on no corner (kappa {kappa})"
        );
        let stop = r.stop.as_ref().unwrap();
        assert!(stop.time_to_standstill_s.is_some(), "{profile:?}: {stop:?}");
        let bound = 1.5 * stop.floor_m + 0.05;
        assert!(
            stop.distance_m <= bound,
            "{profile:?}: {stop:?}, bound {bound} m"
        );
        let off = run.rows.iter().map(distance).fold(0.0, f64::max);
        assert!(off < 0.02, "{profile:?}: {off} m off the reference path");
    }
}

/// Go-to-pose missions through the node on the bus (the host writes the goal to 0x2303 and
/// starts it), both drive profiles, p = 0 and 0.875: from 5 cm and 0.1 rad off the goal, from
/// 1 m off it facing away (a half turn on the spot, a metre's drive), and from beside it or
/// across it, where the goal's heading needs large turns of its own (through the staging
/// point; at p = 0.875 these did not arrive while every turn ran without the robust term):
/// arrival and hold as the issue judges them, so the posture law is tested and not only
/// braking.
#[test]
fn a_goal_pose_is_reached_and_held_from_nearby_from_a_metre_away_and_from_beside_it() {
    use std::f64::consts::PI;
    let goal = hil_sim::scenario::Goal {
        x_m: 1.0,
        y_m: -0.5,
        theta_rad: 0.3,
    };
    // (what, the COG's start pose relative to the goal's frame)
    let starts = [
        ("5 cm and 0.1 rad off", [-0.05, 0.0, 0.1]),
        ("1 m off, facing away", [-1.0, 0.0, PI]),
        ("beside it, on its heading", [0.0, 0.5, 0.0]),
        ("across it, turned a quarter", [0.3, -0.3, PI / 2.0]),
        ("ahead of it, turned round", [0.6, 0.1, PI]),
    ];
    let mut cases = vec![];
    for (what, rel) in starts {
        for p in [0.0, 0.875] {
            for profile in [DriveProfileKind::Native, DriveProfileKind::Cia402] {
                cases.push((what, rel, p, profile));
            }
        }
    }
    let results: Vec<_> = cases
        .par_iter()
        .map(|&(what, [dx, dy, dth], p, profile)| {
            let mut sc = Scenario::preset("paper-circle").unwrap();
            sc.controller = ControllerKind::VfoPidSmc;
            (sc.perturbation, sc.drive_profile, sc.duration_s) = (p, profile, 30.0);
            let (s, c) = goal.theta_rad.sin_cos();
            let th = goal.theta_rad + dth;
            let d = f64::from(sc.vehicle.d);
            let cog = [goal.x_m + c * dx - s * dy, goal.y_m + s * dx + c * dy];
            sc.initial = hil_sim::scenario::Initial {
                x_m: cog[0] + d * th.cos(),
                y_m: cog[1] + d * th.sin(),
                theta_rad: th,
            };
            sc.goal = Some(goal);
            let run = simulate_bus(&sc, Pacing::Lockstep, |_| {}).unwrap();
            (format!("{what} p={p} {profile:?}"), run)
        })
        .collect();
    for (case, run) in results {
        let r = &run.report;
        assert_arrived(&case, r);
    }
}

/// The warehouse loop under the table's named measurement noise (2 mm, 2 mrad, 5 mm/s,
/// 5 mrad/s), both drive profiles, p = 0 and 0.875: arrived within the 1.5 cm and
/// 0.03 rad for a noisy run, and held without hunting (one arrival, no approach again, no
/// torque reversal to speak of): the robust term does not dither at standstill.
#[test]
fn under_measurement_noise_the_warehouse_loop_arrives_and_holds_without_hunting() {
    let mut cases = vec![];
    for p in [0.0, 0.875] {
        for profile in [DriveProfileKind::Native, DriveProfileKind::Cia402] {
            cases.push((p, profile));
        }
    }
    let results: Vec<_> = cases
        .par_iter()
        .map(|&(p, profile)| {
            let mut sc = route_scenario("warehouse-loop.toml", p);
            sc.drive_profile = profile;
            sc.noise = hil_sim::scenario::Noise {
                position_m: 0.002,
                theta_rad: 0.002,
                v_x_mps: 0.005,
                w_radps: 0.005,
            };
            let run = simulate_bus(&sc, Pacing::Lockstep, |_| {}).unwrap();
            (format!("p={p} {profile:?}"), run)
        })
        .collect();
    for (case, run) in results {
        let r = &run.report;
        assert_eq!(
            r.final_state,
            can_protocol::ControllerState::Arrived,
            "{case}"
        );
        let arrivals = events(&run, |w| {
            matches!(
                w,
                What::Controller {
                    to: can_protocol::ControllerState::Arrived,
                    ..
                }
            )
        });
        assert_eq!(arrivals.count(), 1, "{case}: hunting");
        let a = r.arrival.unwrap();
        assert!(
            a.goal_error_m <= 0.015
                && a.heading_error_rad <= 0.03
                && a.hold_max_error_m <= 0.015
                && a.hold_max_heading_error_rad <= 0.03
                && a.hold_wheel_rms_radps < 0.01
                && a.hold_torque_reversals <= 2,
            "{case}: {a:?}"
        );
    }
}

/// The route rows of hil-sim/README.md are what `hil-sim routes` prints now, and every run in
/// them arrived at its goal within the 1 cm and 0.02 rad, and held it.
#[test]
fn the_readme_route_table_is_what_the_code_prints_and_every_run_arrived() {
    use hil_sim::route_table::{markdown, route_scenarios, run_routes};
    let scenarios = route_scenarios().unwrap();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rows = run_routes(&scenarios, threads, &|_| {}).unwrap();
    for r in &rows {
        let case = format!("{} {} p = {}", r.route, r.controller.name(), r.perturbation);
        assert!(!r.unasked_stop, "{case}: stopped");
        let a = r
            .arrival
            .unwrap_or_else(|| panic!("{case}: did not arrive"));
        assert!(
            a.goal_error_m <= 0.01 && a.heading_error_rad <= 0.02 && a.hold_max_error_m <= 0.01,
            "{case}: {a:?}"
        );
    }
    let md: String = markdown(&rows)
        .lines()
        .map(|l| format!("  {l}\n"))
        .collect();
    let readme = include_str!("../README.md");
    if !readme.contains(&md) {
        let out = concat!(env!("CARGO_MANIFEST_DIR"), "/../target/routes-table.md");
        std::fs::write(out, &md).unwrap();
        panic!("hil-sim/README.md's route table differs from `hil-sim routes`: paste {out}");
    }
}
