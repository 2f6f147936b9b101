//! The robot on the simulated bus through the firmware application: the default run tracks as
//! required, lockstep runs repeat byte for byte, and each injected fault has the outcome the
//! safety rules require (zero torque within 3 control periods) or is ridden through.

use hil_sim::hil::{simulate_bus, BusRun, Pacing};
use hil_sim::scenario::Scenario;

const PERIOD_S: f64 = 1e-3;

fn paper(duration_s: f64) -> Scenario {
    let mut sc = Scenario::preset("paper-circle").unwrap();
    sc.perturbation = 0.875;
    sc.duration_s = duration_s;
    sc
}

fn run(sc: &Scenario) -> BusRun {
    simulate_bus(sc, Pacing::Lockstep, |_| {}).unwrap()
}

fn csv(run: &BusRun, sc: &Scenario) -> String {
    run.rows
        .iter()
        .map(|r| r.csv(sc.vehicle.d as f64) + "\n")
        .collect()
}

/// The fault was ridden through: still tracking at the end, within the 0.02 m bound.
fn assert_rides_through(r: &BusRun) {
    assert_eq!(
        r.report.final_state, "Tracking",
        "{:?}",
        r.report.stop_cause
    );
    assert!(r.summary.steady_rms_pos_err_m <= 0.02, "{:?}", r.summary);
}

/// The commanded torques from tracking time `t` on are all zero.
fn zero_from(run: &BusRun, t: f64) -> bool {
    run.rows
        .iter()
        .filter(|r| r.t >= t - 1e-9)
        .all(|r| r.tau == [0.0; 4])
}

#[test]
fn the_default_run_tracks_through_firmware_protocol_and_drives() {
    let sc = paper(40.0);
    let r = run(&sc);
    assert!(r.summary.steady_rms_pos_err_m <= 0.02, "{:?}", r.summary);
    assert!(
        r.summary.steady_rms_heading_err_rad <= 0.02,
        "{:?}",
        r.summary
    );
    assert_eq!(r.report.final_state, "Tracking");
    assert_eq!(r.rows.len(), 40_000);
    // Every frame went through the codec: the controller accepted thousands and rejected none;
    // the log has the command and the four feedbacks of every period.
    let controller = &r.report.frames[0];
    assert!(
        controller.accepted > 150_000 && controller.rejected == 0,
        "{controller:?}"
    );
    let lines = r.candump.lines().count() as u64;
    assert_eq!(lines, r.report.bus.sent);
    let commands = r.candump.lines().filter(|l| l.contains(" 010#")).count();
    assert!(
        commands >= 40_000,
        "{commands} torque commands in the bus log"
    );
}

#[test]
fn two_lockstep_runs_are_byte_identical() {
    let mut sc = paper(3.0);
    sc.noise.position_m = 0.002;
    sc.faults.drop_rate = 0.01;
    let (a, b) = (run(&sc), run(&sc));
    assert_eq!(csv(&a, &sc), csv(&b, &sc));
    assert_eq!(a.candump, b.candump);
    sc.seed += 1;
    assert_ne!(csv(&run(&sc), &sc), csv(&a, &sc), "the seed must matter");
}

#[test]
fn a_silent_drive_means_zero_torque_within_three_periods() {
    let mut sc = paper(3.0);
    sc.faults.drive_silent = "FR".into();
    sc.faults.drive_silent_at_s = 2.0;
    let r = run(&sc);
    let ttz = r.report.time_to_zero_torque_s.expect("torque reached zero");
    assert!(ttz <= 3.0 * PERIOD_S + 1e-9, "{ttz} s");
    assert!(zero_from(&r, 2.0 + ttz));
    assert!(
        r.report
            .stop_cause
            .as_deref()
            .unwrap()
            .contains("FeedbackTimeout(Fr)"),
        "{:?}",
        r.report.stop_cause
    );
}

#[test]
fn a_drive_fault_means_zero_torque_within_three_periods() {
    let mut sc = paper(3.0);
    sc.faults.drive_fault = "RL".into();
    sc.faults.drive_fault_at_s = 1.5;
    let r = run(&sc);
    let ttz = r.report.time_to_zero_torque_s.unwrap();
    assert!(ttz <= 3.0 * PERIOD_S + 1e-9, "{ttz} s");
    assert!(r
        .report
        .stop_cause
        .as_deref()
        .unwrap()
        .contains("DriveFault(Rl)"));
}

#[test]
fn a_pose_dropout_past_its_timeout_stops_and_a_short_one_is_ridden_through() {
    let mut sc = paper(3.0);
    sc.faults.pose_dropout_start_s = 1.0;
    sc.faults.pose_dropout_end_s = 2.0;
    let r = run(&sc);
    // The last pose before the dropout is at most one pose period (10 ms) old when it starts;
    // the rule allows 50 ms; then zero torque within 3 periods.
    let ttz = r.report.time_to_zero_torque_s.unwrap();
    assert!(ttz <= 0.05 + 0.01 + 0.002 + 3.0 * PERIOD_S, "{ttz} s");
    assert!(r.report.stop_cause.as_deref() == Some("PoseTimeout"));

    sc.faults.pose_dropout_end_s = 1.03;
    let r = run(&sc);
    assert_eq!(
        r.report.final_state, "Tracking",
        "{:?}",
        r.report.stop_cause
    );
}

#[test]
fn an_emergency_stop_zeroes_the_torque_on_the_next_tick() {
    let mut sc = paper(3.0);
    sc.faults.emergency_stop = true;
    sc.faults.emergency_stop_at_s = 1.0;
    let r = run(&sc);
    assert!(r.report.time_to_zero_torque_s.unwrap() <= PERIOD_S + 1e-9);
    assert!(zero_from(&r, 1.0 + PERIOD_S));
    assert_eq!(r.report.stop_cause.as_deref(), Some("EmergencyStop"));
}

#[test]
fn corrupted_and_dropped_frames_are_counted_and_ridden_through() {
    let mut sc = paper(20.0);
    sc.faults.corrupt_rate = 0.01;
    sc.faults.drop_rate = 0.01;
    let r = run(&sc);
    assert_rides_through(&r);
    let corrupted = r.report.bus.corrupted;
    let rejected: u32 = r
        .report
        .frames
        .iter()
        .filter(|n| n.node == "controller")
        .map(|n| n.rejected)
        .sum();
    assert!(corrupted > 1000, "{corrupted}");
    // Frames to the controller are a share of all; every corrupted one it saw was rejected.
    assert!(
        rejected > 300,
        "{rejected} rejected of {corrupted} corrupted"
    );
}

#[test]
fn a_babbling_node_starves_the_bus_and_the_drives_zero_their_torque() {
    let mut sc = paper(2.0);
    sc.faults.babbler_id = 0x001;
    sc.faults.babbler_rate_hz = 20_000.0;
    sc.faults.babbler_start_s = 1.0;
    sc.faults.babbler_end_s = 2.0;
    let r = run(&sc);
    // Nothing else gets through: the drives' command watchdogs (3 ms) zero them.
    let ttz = r.report.time_to_zero_torque_s.unwrap();
    assert!(ttz <= sc.bus.drive_watchdog_s + 2.0 * PERIOD_S, "{ttz} s");
    assert!(r
        .report
        .events
        .iter()
        .any(|e| e.what.contains("CommandTimeout")));
    assert!(r.report.bus.babbled > 10_000);
}

#[test]
fn a_slippery_patch_changes_the_ride_and_is_ridden_through() {
    let plain = run(&paper(40.0));
    let mut sc = paper(40.0);
    sc.faults.patch_x_min_m = 0.0;
    sc.faults.patch_x_max_m = 10.0;
    sc.faults.patch_y_min_m = -10.0;
    sc.faults.patch_y_max_m = 10.0;
    sc.faults.patch_mu_scale = 0.5;
    let r = run(&sc);
    assert_rides_through(&r);
    // Half the friction on half the circle: the heading error (the crab angle of the sliding
    // COG) grows measurably, so the patch does act.
    let (a, b) = (
        plain.summary.steady_rms_heading_err_rad,
        r.summary.steady_rms_heading_err_rad,
    );
    assert!(
        b > 1.2 * a,
        "heading error {a} without the patch, {b} with it"
    );
}

#[test]
fn latency_and_jitter_within_the_time_outs_are_ridden_through() {
    let mut sc = paper(20.0);
    sc.faults.latency_s = 0.001;
    sc.faults.jitter_s = 0.001;
    let r = run(&sc);
    assert_rides_through(&r);
    // Frames do arrive late: some feedback shows up a period after it was sent.
    let on_time = run(&paper(20.0));
    assert_ne!(r.candump, on_time.candump);
}
