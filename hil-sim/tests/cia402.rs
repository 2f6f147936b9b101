//! The CiA 402 drive profile through the firmware application on two in-process buses: the
//! paper scenario tracks as the native profile does, repeats byte for byte, and its bus log
//! shows CANopen's start-up and cycle; the faults the CiA 402 drives answer stop the robot in
//! the time their mechanism allows.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use can_protocol::canopen::layout::{self, MASTER_HEARTBEAT_MS};
use can_protocol::{ControllerState, Drive, DriveFault, DriveState};
use hil_sim::nodes::DriveProfileKind;
use hil_sim::report::{BusRun, Pacing, What};
use hil_sim::scenario::Scenario;
use hil_sim::transport::memory::simulate_bus;

const PERIOD_S: f64 = 1e-3;

fn cia402(file: Option<&str>, preset: &str, p: f64) -> Scenario {
    let mut sc = match file {
        Some(f) => {
            let path = format!("{}/scenarios/faults/{f}.toml", env!("CARGO_MANIFEST_DIR"));
            Scenario::from_toml(&std::fs::read_to_string(path).unwrap(), preset).unwrap()
        }
        None => Scenario::preset(preset).unwrap(),
    };
    sc.drive_profile = DriveProfileKind::Cia402;
    sc.perturbation = p;
    sc
}

fn run(sc: &Scenario) -> BusRun {
    simulate_bus(sc, Pacing::Lockstep, |_| {}).unwrap()
}

/// Lines of the bus log on `iface` whose ID and data start with `prefix` (`080#`, `000#0101`).
fn count(r: &BusRun, iface: &str, prefix: &str) -> usize {
    r.candump
        .lines()
        .filter(|l| l.contains(&format!(" {iface} {prefix}")))
        .count()
}

#[test]
fn the_paper_scenario_tracks_on_cia402_drives_and_its_bus_log_shows_canopen() {
    let mut sc = cia402(None, "paper-circle", 0.875);
    sc.duration_s = 20.0;
    let r = run(&sc);
    assert_eq!(
        r.report.final_state,
        ControllerState::Tracking,
        "{:?}",
        r.report.stop_cause
    );
    assert!(r.summary.steady_rms_pos_err_m <= 0.02, "{:?}", r.summary);
    assert!(
        r.summary.steady_rms_heading_err_rad <= 0.02,
        "{:?}",
        r.summary
    );
    let again = run(&sc);
    assert!(
        again.candump == r.candump,
        "two lockstep runs gave different bus logs"
    );
    assert_eq!(again.summary, r.summary);
    let ticks = (sc.duration_s / PERIOD_S) as usize;
    for (iface, drives) in [
        ("sim0", [Drive::Fl, Drive::Rl]),
        ("sim1", [Drive::Fr, Drive::Rr]),
    ] {
        // SYNC every period from power-up, on each bus
        let syncs = count(&r, iface, "080#");
        assert!(
            syncs >= ticks && syncs <= ticks + 1000,
            "{iface}: {syncs} SYNCs in {ticks} periods"
        );
        let beats = count(&r, iface, "705#05");
        assert!(
            beats >= ticks / usize::from(MASTER_HEARTBEAT_MS),
            "{iface}: {beats} controller heartbeats"
        );
        for d in drives {
            let n = layout::drive_node(d).get();
            assert_eq!(
                count(&r, iface, &format!("000#01{n:02X}")),
                1,
                "{iface}: NMT start of node {n}"
            );
            let sdo_requests = count(&r, iface, &format!("{:03X}#", 0x600 + u16::from(n)));
            let sdo_answers = count(&r, iface, &format!("{:03X}#", 0x580 + u16::from(n)));
            assert!(
                sdo_requests >= layout::MAX_CONFIG_STEPS / 2 && sdo_answers == sdo_requests,
                "{iface} node {n}: {sdo_requests} SDO requests, {sdo_answers} answers"
            );
            for (base, what) in [(0x180, "TPDO1"), (0x200, "RPDO1"), (0x700, "heartbeat")] {
                let frames = count(&r, iface, &format!("{:03X}#", base + u16::from(n)));
                assert!(frames > 0, "{iface} node {n}: no {what}");
            }
            let tpdo = count(&r, iface, &format!("{:03X}#", 0x180 + u16::from(n)));
            assert!(
                tpdo >= ticks,
                "{iface} node {n}: {tpdo} TPDO1s in {ticks} periods"
            );
        }
    }
}

/// The first drive event after the fault's time `at_s` (tracking time) to `to` for each drive.
fn drive_events_after(r: &BusRun, at_s: f64, to: DriveState) -> Vec<(Drive, f64, DriveFault)> {
    r.report
        .events
        .iter()
        .filter_map(|e| match (e.t, &e.what) {
            (
                Some(t),
                What::Drive {
                    drive,
                    to: s,
                    fault,
                    ..
                },
            ) if t >= at_s - 1e-9 && *s == to => Some((*drive, t - at_s, *fault)),
            _ => None,
        })
        .collect()
}

#[test]
fn cia402_faults_stop_the_robot_within_their_mechanisms_time() {
    for preset in ["paper-circle", "line"] {
        for p in [0.0, 0.875] {
            let what = |f: &str| format!("{f} on {preset} at p = {p}");
            // the host's NMT stop-all: each drive quick-stops on the frame, in its period
            let r = run(&cia402(Some("emergency-stop"), preset, p));
            let at = 5.0;
            let stops = drive_events_after(&r, at, DriveState::Disabled);
            assert_eq!(
                stops.len(),
                4,
                "{}: {:?}",
                what("emergency stop"),
                r.report.events
            );
            assert!(
                stops.iter().all(|(_, dt, _)| *dt <= PERIOD_S + 1e-9),
                "{}: {stops:?}",
                what("emergency stop")
            );
            assert_eq!(r.report.final_state, ControllerState::SafeStop);
            let s = r.report.stop.as_ref().expect("a stop report");
            assert!(
                s.time_to_standstill_s.is_some(),
                "{}: {s:?}",
                what("emergency stop")
            );
            // an EMCY (over-current): the stop is decided in the EMCY's period
            let r = run(&cia402(Some("drive-fault"), preset, p));
            assert!(
                matches!(
                    r.report.stop_cause,
                    Some(firmware::StopCause::DriveEmcy { code: 0x2310, .. })
                ),
                "{}: {:?}",
                what("EMCY"),
                r.report.stop_cause
            );
            let began = r.report.stop_decided_after_s().expect("a stop decided");
            assert!(began <= PERIOD_S + 1e-9, "{}: {began} s", what("EMCY"));
            // a drive's TPDO lost: the feedback time-out, 3 periods
            let r = run(&cia402(Some("drive-silent"), preset, p));
            assert!(
                matches!(
                    r.report.stop_cause,
                    Some(firmware::StopCause::FeedbackTimeout(_))
                ),
                "{}: {:?}",
                what("TPDO lost"),
                r.report.stop_cause
            );
            let began = r.report.stop_decided_after_s().expect("a stop decided");
            assert!(
                began <= 3.0 * PERIOD_S + 1e-9,
                "{}: {began} s",
                what("TPDO lost")
            );
            // the controller killed: no RPDO, SYNC or heartbeat; every drive's RPDO deadline
            // quick-stops it (EMCY 0x8250), and the wheels come to standstill
            let r = run(&cia402(Some("controller-dead"), preset, p));
            let stops = drive_events_after(&r, at, DriveState::Disabled);
            // the requirement: no drive holds its torque command more than 5 ms (its RPDO
            // deadline), plus the period in which the drive notices
            let deadline = 0.005 + PERIOD_S;
            assert_eq!(
                stops.len(),
                4,
                "{}: {:?}",
                what("controller dead"),
                r.report.events
            );
            assert!(
                stops
                    .iter()
                    .all(|(_, dt, f)| *dt <= deadline + 1e-9 && *f == DriveFault::CommandTimeout),
                "{}: {stops:?}",
                what("controller dead")
            );
            let s = r.report.stop.as_ref().expect("a stop report");
            assert!(
                s.time_to_standstill_s.is_some(),
                "{}: {s:?}",
                what("controller dead")
            );
        }
    }
}

#[test]
fn a_lossy_bus_is_ridden_through_on_cia402_drives() {
    let mut sc = cia402(Some("lossy-bus"), "paper-circle", 0.875);
    sc.duration_s = 20.0;
    let r = run(&sc);
    assert_eq!(
        r.report.final_state,
        ControllerState::Tracking,
        "{:?}",
        r.report.stop_cause
    );
    assert!(r.summary.steady_rms_pos_err_m <= 0.02, "{:?}", r.summary);
    assert!(
        r.report.bus.dropped > 0 && r.report.bus.corrupted > 0,
        "{:?}",
        r.report.bus
    );
}
