//! The committed routes (hil-sim/routes/) on the full plant, through the direct transport: the
//! paper's controller follows each through the node's own cursor, within the 2 cm of
//! steady RMS position error while the route moves, at p = 0 and 0.875, and from a start off
//! the route. (The goal itself, where v_d falls to zero, is the posture law's, not built yet:
//! these runs stop counting there.)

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
/// whose reference moves at 0.1 m/s or more (settled, and not yet on the goal's approach).
fn moving_errors(sc: &Scenario) -> (f64, f64, usize) {
    let run = simulate(sc, |_| {}).unwrap();
    assert_eq!(run.summary.step_errors, 0, "{}", sc.preset);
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
