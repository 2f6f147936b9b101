//! The committed routes (hil-sim/routes/) on the full plant, through the direct transport: the
//! paper's controller follows each through the node's own cursor, within the 2 cm of
//! steady RMS position error while the route moves, at p = 0 and 0.875, and from a start off
//! the route; and where the tracking hands over to the node's stop on the goal's approach,
//! within the arrival tolerance of the goal (the braking itself, and the hold, are the
//! node's: not in the direct transport).

use std::path::PathBuf;

use controller_core::ControllerKind;
use hil_sim::route::PlannedRoute;
use hil_sim::scenario::Scenario;
use hil_sim::transport::direct::simulate;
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
    let cog = [
        handover.truth.x - d * theta.cos(),
        handover.truth.y - d * theta.sin(),
    ];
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
    let e: Vec<f64> = run
        .rows
        .iter()
        .filter(|r| r.t >= 10.0 && r.reference.v_d >= 0.1)
        .map(|r| {
            let [x, y, _] = r.reference.q_d.map(f64::from);
            (r.truth.x - x).hypot(r.truth.y - y)
        })
        .collect();
    let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
    (rms, e.iter().copied().fold(0.0, f64::max), e.len())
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
