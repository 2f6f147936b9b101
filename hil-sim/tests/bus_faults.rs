//! The robot on the simulated bus through the firmware application: the default run tracks as
//! required, lockstep runs repeat byte for byte, and each injected fault has the outcome the
//! safety rules require (zero torque within 3 control periods) or is ridden through.

use can_protocol::{ControllerState, DriveFault, DriveState};
use hil_sim::nodes::DriveProfileKind;
use hil_sim::report::{BusRun, What};
use hil_sim::scenario::Scenario;

mod common;
use common::{assert_rides_through, assert_still_tracking, run, PERIOD_S};

fn paper(duration_s: f64) -> Scenario {
    common::paper(DriveProfileKind::Native, duration_s)
}

fn csv(run: &BusRun, sc: &Scenario) -> String {
    run.rows
        .iter()
        .map(|r| r.csv(sc.vehicle.d as f64) + "\n")
        .collect()
}

#[test]
fn the_default_run_tracks_through_firmware_protocol_and_drives() {
    let (_, r) = common::paper_tracked(DriveProfileKind::Native, 40.0);
    assert_eq!(r.rows.len(), 40_000);
    // nothing lost: no frame refused or pushed out, no overflow, no bus off
    let link = r.report.controller_link.as_ref().unwrap();
    assert_eq!(link.total(), 0, "{link:?}");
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

/// A fault scenario of `hil-sim/scenarios/faults/` on `preset` at perturbation `p`.
fn fault_scenario(file: &str, preset: &str, p: f64) -> Scenario {
    common::scenario(Some(file), preset, p, DriveProfileKind::Native)
}

/// The stop measured from the true motion is within `k` times the braking bound
/// v^2 / (2 a_max) x 1.5 + 0.05 m, turns the robot less than `max_turn_rad`, locks no wheel for
/// more than 50 ms, and ends with every drive's torque set-point at zero (the robot then
/// stays at standstill to the end: the report's standstill is for good).
fn assert_stops_within(r: &BusRun, k: f64, max_turn_rad: f64, what: &str) {
    let s = r.report.stop.as_ref().expect("a stop report");
    let bound = k * (1.5 * s.floor_m + 0.05);
    assert!(
        s.time_to_standstill_s.is_some(),
        "{what}: never at standstill: {s:?}"
    );
    assert!(
        s.distance_m <= bound,
        "{what}: {} m > {bound} m: {s:?}",
        s.distance_m
    );
    assert!(s.max_heading_change_rad < max_turn_rad, "{what}: {s:?}");
    assert!(s.longest_wheel_lock_s <= 0.05, "{what}: {s:?}");
    assert!(
        s.speed_mps > 0.3,
        "{what}: the fault must come while driving: {s:?}"
    );
    assert!(r.report.time_to_zero_torque_s.is_some(), "{what}");
}

#[test]
fn every_fault_the_drives_answer_brakes_to_standstill_within_the_bound() {
    // (scenario, detection time limit s, bound factor, heading change limit rad). A silent
    // drive is noticed after its 3-period time-out; a lost pose after its 50 ms time-out plus
    // the age of the last pose (a 10 ms period and 2 ms latency) and 3 periods. With a drive
    // lost or faulted the three others brake, within twice the bound, turning under 0.5 rad.
    let cases = [
        ("emergency-stop", PERIOD_S, 1.0, 0.2),
        (
            "pose-dropout",
            0.05 + 0.01 + 0.002 + 3.0 * PERIOD_S,
            1.0,
            0.2,
        ),
        ("drive-silent", 3.0 * PERIOD_S, 2.0, 0.5),
        ("drive-fault", PERIOD_S, 2.0, 0.5),
    ];
    for (file, detect_s, k, turn) in cases {
        for preset in ["paper-circle", "line"] {
            for p in [0.0, 0.875] {
                let sc = fault_scenario(file, preset, p);
                let what = format!("{file} on {preset} at p = {p}");
                let r = run(&sc);
                assert_eq!(r.report.final_state, ControllerState::SafeStop, "{what}");
                let began = r.report.stop_decided_after_s().expect("a stop decided");
                assert!(
                    began <= detect_s + 1e-9,
                    "{what}: braking began {began} s after the fault"
                );
                assert_stops_within(&r, k, turn, &what);
                // The controller ended it: zero torque commanded, the drives disabled.
                assert_eq!(r.rows.last().unwrap().tau, [0.0; 4], "{what}");
                let disabled = r
                    .report
                    .events
                    .iter()
                    .filter(|e| {
                        matches!(
                            e.what,
                            What::Drive {
                                to: DriveState::Disabled,
                                ..
                            }
                        )
                    })
                    .count();
                assert!(disabled >= 3, "{what}: {:?}", r.report.events);
            }
        }
    }
}

#[test]
fn a_pose_dropout_shorter_than_its_timeout_is_ridden_through() {
    let mut sc = paper(3.0);
    sc.faults.pose_dropout = Some(hil_sim::scenario::Window {
        start_s: 1.0,
        end_s: 1.03,
    });
    let r = run(&sc);
    assert_still_tracking(&r);
}

#[test]
fn a_dead_controller_is_stopped_by_the_drives_own_quick_stops() {
    // Every drive's watchdog fires and its own ramp (2 m/s^2 at the wheel, like the
    // controller's) brakes its wheel. Its speed loop has no feed-forward and lags the ramp, so
    // the bound is twice the controller's.
    for preset in ["paper-circle", "line"] {
        for p in [0.0, 0.875] {
            let sc = fault_scenario("controller-dead", preset, p);
            let what = format!("dead controller on {preset} at p = {p}");
            let r = run(&sc);
            let timeouts = r
                .report
                .events
                .iter()
                .filter(|e| {
                    matches!(
                        e.what,
                        What::Drive {
                            to: DriveState::Fault,
                            fault: DriveFault::CommandTimeout,
                            ..
                        }
                    )
                })
                .count();
            assert_eq!(timeouts, 4, "{what}: {:?}", r.report.events);
            assert_stops_within(&r, 2.0, 0.2, &what);
        }
    }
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
fn a_babbling_node_starves_the_bus_and_the_drives_brake_by_themselves() {
    let mut sc = paper(3.0);
    sc.faults.babbler = Some(hil_sim::nodes::babbler::Babbler {
        id: 0x001,
        rate_hz: 20_000.0,
        start_s: 1.0,
        end_s: 3.0,
    });
    let r = run(&sc);
    // Nothing else gets through: the drives' command watchdogs fire within their 5 ms and
    // their quick stops bring the robot to standstill.
    assert!(r
        .report
        .events
        .iter()
        .filter(|e| e
            .t
            .is_some_and(|t| t <= 1.0 + sc.bus.drive_watchdog_s + 2.0 * PERIOD_S))
        .any(|e| matches!(
            e.what,
            What::Drive {
                fault: DriveFault::CommandTimeout,
                ..
            }
        )));
    assert!(r.report.bus.babbled > 10_000);
    assert_stops_within(&r, 2.0, 0.2, "babbler");
}

#[test]
fn a_slippery_patch_changes_the_ride_and_is_ridden_through() {
    let plain = run(&paper(40.0));
    let mut sc = paper(40.0);
    sc.faults.patch = Some(hil_sim::world::Patch {
        x_min_m: 0.0,
        x_max_m: 10.0,
        y_min_m: -10.0,
        y_max_m: 10.0,
        mu_scale: 0.5,
    });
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

#[test]
fn pose_noise_on_the_bus_stays_out_of_the_speed_estimate() {
    // 2 mm of position noise is 0.28 m/s between two poses 10 ms apart: the firmware uses the
    // poses' speed only where the wheels disagree (a slip), or the noise reaches v_x and the
    // torques (when it always did, the chattering index here was 153 N: 6 times the direct
    // run's). What remains comes from the estimator taking each noisy pose as it is and
    // holding it for 10 ms (seen: 1.8 times the direct run's).
    let mut sc = paper(20.0);
    sc.noise.position_m = 0.002;
    sc.noise.theta_rad = 0.002;
    let bus = run(&sc).summary;
    let direct = hil_sim::transport::direct::simulate(&sc, |_| {})
        .unwrap()
        .summary;
    assert!(
        bus.steady_rms_pos_err_m <= 0.02 && bus.steady_rms_heading_err_rad <= 0.02,
        "{bus:?}"
    );
    assert!(
        bus.chattering_index <= 2.0 * direct.chattering_index,
        "chattering {} N on the bus against {} N direct",
        bus.chattering_index,
        direct.chattering_index
    );
}

/// The controller's transmitters refuse every frame for 100 ms (full mailboxes, as with no node
/// to acknowledge): the node never waits, counts every refused frame by message, and ends in
/// the stop the fault table gives a silent controller on its profile (native drives trip their
/// command watchdog and fault; CiA 402 drives get no SYNC and send no TPDO); a reset once frames
/// flow again brings it back to tracking.
#[test]
fn a_transmitter_that_refuses_everything_for_100_ms_is_counted_and_recovered_from_by_a_reset() {
    use firmware::StopCause;
    use hil_sim::nodes::DriveProfileKind;
    use hil_sim::scenario::{At, Window};
    for profile in [DriveProfileKind::Native, DriveProfileKind::Cia402] {
        let mut sc = paper(9.0);
        sc.drive_profile = profile;
        sc.faults.controller_tx_refused = Some(Window {
            start_s: 3.0,
            end_s: 3.1,
        });
        sc.faults.host_reset = Some(At { at_s: 5.0 });
        let r = run(&sc);
        let link = r.report.controller_link.as_ref().unwrap();
        // the period's torque frames, each of the 100 periods: one command, or four RPDOs
        let (message, per_period) = match profile {
            DriveProfileKind::Native => ("torque_command", 1),
            DriveProfileKind::Cia402 => ("rpdo", 4),
        };
        assert_eq!(
            link.tx_refused[message],
            100 * per_period,
            "{profile:?}: {link:?}"
        );
        assert_eq!(link.tx_pushed_out.values().sum::<u32>(), 0);
        let stop = r.report.events.iter().find_map(|e| match e.what {
            What::Controller {
                from: ControllerState::Tracking,
                cause,
                ..
            } => Some(cause),
            _ => None,
        });
        let expected = matches!(
            (profile, stop.flatten()),
            (DriveProfileKind::Native, Some(StopCause::DriveFault(_)))
                | (
                    DriveProfileKind::Cia402,
                    Some(StopCause::FeedbackTimeout(_))
                )
        );
        assert!(expected, "{profile:?}: the stop was {stop:?}");
        assert_eq!(
            r.report.final_state,
            ControllerState::Tracking,
            "{profile:?}"
        );
    }
}
