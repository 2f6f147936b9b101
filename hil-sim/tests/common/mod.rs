//! What the bus tests share: the paper's scenario and the committed fault scenarios on either
//! drive profile, run on the in-process bus in lockstep.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use can_protocol::ControllerState;
use hil_sim::nodes::DriveProfileKind;
use hil_sim::report::{BusRun, Pacing};
use hil_sim::scenario::Scenario;
use hil_sim::transport::memory::simulate_bus;

/// The control period of every preset, s.
pub const PERIOD_S: f64 = 1e-3;

/// `file` of hil-sim/scenarios/faults/ (or `preset` alone) on `profile`'s drives at
/// perturbation `p`.
pub fn scenario(file: Option<&str>, preset: &str, p: f64, profile: DriveProfileKind) -> Scenario {
    let mut sc = match file {
        Some(f) => {
            let path = format!("{}/scenarios/faults/{f}.toml", env!("CARGO_MANIFEST_DIR"));
            Scenario::from_toml(&std::fs::read_to_string(path).unwrap(), preset).unwrap()
        }
        None => Scenario::preset(preset).unwrap(),
    };
    sc.drive_profile = profile;
    sc.perturbation = p;
    sc
}

/// The paper's scenario (its circle at p = 0.875) on `profile`'s drives for `duration_s`.
pub fn paper(profile: DriveProfileKind, duration_s: f64) -> Scenario {
    let mut sc = scenario(None, "paper-circle", 0.875, profile);
    sc.duration_s = duration_s;
    sc
}

/// `sc` through the firmware on the in-process bus, in lockstep, every row and frame kept.
pub fn run(sc: &Scenario) -> BusRun {
    simulate_bus(sc, Pacing::Lockstep, |_| {}).unwrap()
}

/// The run is still tracking at the end (the stop cause shown when it is not).
pub fn assert_still_tracking(r: &BusRun) {
    assert_eq!(
        r.report.final_state,
        ControllerState::Tracking,
        "{:?}",
        r.report.stop_cause
    );
}

/// The run was ridden through: still tracking at the end, within the paper's 0.02 m bound on
/// the steady RMS position error.
pub fn assert_rides_through(r: &BusRun) {
    assert_still_tracking(r);
    assert!(r.summary.steady_rms_pos_err_m <= 0.02, "{:?}", r.summary);
}

/// The run tracked as the paper requires: ridden through, and the steady RMS heading error
/// within 0.02 rad as well.
pub fn assert_tracks(r: &BusRun) {
    assert_rides_through(r);
    assert!(
        r.summary.steady_rms_heading_err_rad <= 0.02,
        "{:?}",
        r.summary
    );
}

/// The paper's scenario on `profile`'s drives for `duration_s`, run, and held to the paper's
/// tracking bounds ([`assert_tracks`]): the scenario and its run.
pub fn paper_tracked(profile: DriveProfileKind, duration_s: f64) -> (Scenario, BusRun) {
    let sc = paper(profile, duration_s);
    let r = run(&sc);
    assert_tracks(&r);
    (sc, r)
}
