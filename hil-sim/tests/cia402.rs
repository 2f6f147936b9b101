//! The CiA 402 drive profile through the firmware application on two in-process buses: the
//! paper scenario tracks as the native profile does, repeats byte for byte, and its bus log
//! shows CANopen's start-up and cycle; the faults the CiA 402 drives answer stop the robot in
//! the time their mechanism allows.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use can_protocol::canopen::layout::{self, LostController, MASTER_HEARTBEAT_MS};
use can_protocol::{ControllerState, Drive, DriveFault, DriveState};
use hil_sim::nodes::DriveProfileKind;
use hil_sim::report::{BusRun, What};
use hil_sim::scenario::Scenario;

mod common;
use common::{assert_rides_through, assert_still_tracking, run, PERIOD_S};

fn cia402(file: Option<&str>, preset: &str, p: f64) -> Scenario {
    common::scenario(file, preset, p, DriveProfileKind::Cia402)
}

fn paper_cia402(duration_s: f64) -> Scenario {
    common::paper(DriveProfileKind::Cia402, duration_s)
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
    let (sc, r) = common::paper_tracked(DriveProfileKind::Cia402, 20.0);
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

/// How a CiA 402 fault must stop the robot, counted from the fault.
enum Stop {
    /// The controller decides the stop, for this cause, within `within_s` and not before
    /// `not_before_s`.
    Decided {
        cause: fn(&firmware::StopCause) -> bool,
        within_s: f64,
        not_before_s: f64,
    },
    /// Every drive stops on its own within `within_s` (for `fault`, when given).
    EveryDrive {
        within_s: f64,
        fault: Option<DriveFault>,
    },
}

/// A fault of the CiA 402 profile: its scenario on a preset at a perturbation, when it comes,
/// the stop it must bring, and the presets and perturbations it runs on.
struct StopCase {
    name: &'static str,
    scenario: fn(&str, f64) -> Scenario,
    at_s: f64,
    stop: Stop,
    on: &'static [(&'static str, f64)],
}

const EVERY_PRESET: &[(&str, f64)] = &[
    ("paper-circle", 0.0),
    ("paper-circle", 0.875),
    ("line", 0.0),
    ("line", 0.875),
];

/// The paper circle at p = 0.875 for 8 s, with `fault` set on it.
fn paper_with(fault: impl Fn(&mut hil_sim::scenario::FaultSection)) -> Scenario {
    let mut sc = paper_cia402(8.0);
    fault(&mut sc.faults);
    sc
}

/// A drive's event 5 s into the run, as the stop cases' faults that name a drive take it.
fn at_5_s(drive: Drive) -> Option<hil_sim::scenario::DriveAt> {
    Some(hil_sim::scenario::DriveAt { drive, at_s: 5.0 })
}

fn stop_cases() -> Vec<StopCase> {
    use firmware::StopCause;
    // the application's heartbeat limit, counted from the last heartbeat (one 100 ms producer
    // period at most before the fault)
    let heartbeat = firmware::AppConfig::paper().heartbeat_timeout_s as f64;
    vec![
        // the host's NMT stop-all: each drive quick-stops on the frame, in its period
        StopCase {
            name: "emergency-stop",
            scenario: |preset, p| cia402(Some("emergency-stop"), preset, p),
            at_s: 5.0,
            stop: Stop::EveryDrive {
                within_s: PERIOD_S,
                fault: None,
            },
            on: EVERY_PRESET,
        },
        // an EMCY (over-current): the stop is decided in the EMCY's period
        StopCase {
            name: "drive-fault",
            scenario: |preset, p| cia402(Some("drive-fault"), preset, p),
            at_s: 5.0,
            stop: Stop::Decided {
                cause: |c| matches!(c, StopCause::DriveEmcy { code: 0x2310, .. }),
                within_s: PERIOD_S,
                not_before_s: 0.0,
            },
            on: EVERY_PRESET,
        },
        // a drive's TPDO lost: the feedback time-out, 3 periods
        StopCase {
            name: "drive-silent",
            scenario: |preset, p| cia402(Some("drive-silent"), preset, p),
            at_s: 5.0,
            stop: Stop::Decided {
                cause: |c| matches!(c, StopCause::FeedbackTimeout(_)),
                within_s: 3.0 * PERIOD_S,
                not_before_s: 0.0,
            },
            on: EVERY_PRESET,
        },
        // the controller killed: no RPDO, SYNC or heartbeat; no drive holds its torque
        // command more than its 5 ms RPDO deadline, plus the period in which it notices
        // (EMCY 0x8250)
        StopCase {
            name: "controller-dead",
            scenario: |preset, p| cia402(Some("controller-dead"), preset, p),
            at_s: 5.0,
            stop: Stop::EveryDrive {
                within_s: 0.005 + PERIOD_S,
                fault: Some(DriveFault::CommandTimeout),
            },
            on: EVERY_PRESET,
        },
        // a drive reboots (its configuration lost): the stop in its boot-up message's period,
        // naming it
        StopCase {
            name: "drive_reboot FR",
            scenario: |_, _| paper_with(|f| f.drive_reboot = at_5_s(Drive::Fr)),
            at_s: 5.0,
            stop: Stop::Decided {
                cause: |c| *c == StopCause::DriveRebooted(Drive::Fr),
                within_s: PERIOD_S,
                not_before_s: 0.0,
            },
            on: &[("paper-circle", 0.875)],
        },
        // a drive's heartbeat lost (its PDOs go on): the heartbeat limit, not before
        StopCase {
            name: "drive_heartbeat_lost RL",
            scenario: |_, _| paper_with(|f| f.drive_heartbeat_lost = at_5_s(Drive::Rl)),
            at_s: 5.0,
            stop: Stop::Decided {
                cause: |c| *c == StopCause::HeartbeatTimeout(can_protocol::Node::DriveRl),
                within_s: heartbeat + PERIOD_S,
                not_before_s: heartbeat - 0.1,
            },
            on: &[("paper-circle", 0.875)],
        },
    ]
}

/// Every CiA 402 fault stops the robot by its mechanism, in the time that mechanism allows,
/// and the robot comes to standstill; each on the presets and perturbations its case names.
#[test]
fn every_cia402_fault_stops_the_robot_within_its_mechanisms_time() {
    for case in stop_cases() {
        for &(preset, p) in case.on {
            let what = format!("{} on {preset} at p = {p}", case.name);
            let r = run(&(case.scenario)(preset, p));
            match case.stop {
                Stop::Decided {
                    cause,
                    within_s,
                    not_before_s,
                } => {
                    assert!(
                        r.report.stop_cause.as_ref().is_some_and(cause),
                        "{what}: {:?}",
                        r.report.stop_cause
                    );
                    let began = r.report.stop_decided_after_s().expect("a stop decided");
                    assert!(
                        began <= within_s + 1e-9 && began >= not_before_s - 1e-9,
                        "{what}: decided {began} s after the fault"
                    );
                }
                Stop::EveryDrive { within_s, fault } => {
                    let stops = drive_events_after(&r, case.at_s, DriveState::Disabled);
                    assert_eq!(stops.len(), 4, "{what}: {:?}", r.report.events);
                    assert!(
                        stops.iter().all(|(_, dt, f)| *dt <= within_s + 1e-9
                            && fault.is_none_or(|want| *f == want)),
                        "{what}: {stops:?}"
                    );
                }
            }
            assert_eq!(r.report.final_state, ControllerState::SafeStop, "{what}");
            let s = r.report.stop.as_ref().expect("a stop report");
            assert!(s.time_to_standstill_s.is_some(), "{what}: {s:?}");
        }
    }
}

#[test]
fn a_lossy_bus_is_ridden_through_on_cia402_drives() {
    let mut sc = cia402(Some("lossy-bus"), "paper-circle", 0.875);
    sc.duration_s = 20.0; // half the file's 40 s: about 4,000 frames lost or corrupted
    let r = run(&sc);
    assert_rides_through(&r);
    assert!(
        r.report.bus.dropped > 0 && r.report.bus.corrupted > 0,
        "{:?}",
        r.report.bus
    );
}

#[test]
fn a_drive_that_boots_two_seconds_late_is_configured_and_enabled_when_it_appears() {
    use hil_sim::scenario::LateBoot;
    let mut sc = paper_cia402(5.0);
    sc.faults.drive_late_boot = Some(LateBoot {
        drive: Drive::Rr,
        boot_at_s: 2.0,
    });
    let r = run(&sc);
    assert_still_tracking(&r);
    assert!(
        r.report.startup_s >= 2.0 && r.report.startup_s < 2.5,
        "{}",
        r.report.startup_s
    );
    // RR's boot-up only at 2 s, its NMT start after its configuration
    let boot = r
        .candump
        .lines()
        .find(|l| l.contains(" sim1 704#00"))
        .expect("a boot-up");
    let start = r
        .candump
        .lines()
        .find(|l| l.contains(" sim1 000#0104"))
        .expect("NMT start of RR");
    let time = |l: &str| l[1..18].parse::<f64>().unwrap();
    assert!(
        time(boot) >= 2.0 - 1e-6 && time(start) > time(boot),
        "{boot} / {start}"
    );
}

#[test]
fn a_refused_sdo_write_is_a_fault_naming_the_object_and_the_abort_code() {
    use hil_sim::scenario::SdoRefused;
    let mut sc = paper_cia402(5.0);
    sc.faults.sdo_refused = Some(SdoRefused {
        drive: Drive::Fl,
        index: 0x6060,
        sub: 0,
    });
    let r = run(&sc);
    assert_eq!(r.report.final_state, ControllerState::Fault);
    let want = firmware::ConfigFailure {
        drive: Drive::Fl,
        index: 0x6060,
        sub: 0,
        abort: 0x0800_0021,
    };
    assert_eq!(
        r.report.stop_cause,
        Some(firmware::StopCause::DriveConfig(want))
    );
    assert!(r.report.unasked_stop.is_none(), "the refusal was injected");
    // no torque ever reached a drive: nothing was started
    assert!(
        !r.candump.lines().any(|l| l.contains("000#0101")),
        "FL was started"
    );
}

#[test]
fn a_host_reset_from_safe_stop_starts_over_and_is_ignored_while_tracking_on_either_profile() {
    use hil_sim::scenario::{At, DriveAt};
    let states = |r: &BusRun| -> Vec<ControllerState> {
        r.report
            .events
            .iter()
            .filter_map(|e| match e.what {
                What::Controller { to, .. } => Some(to),
                _ => None,
            })
            .collect()
    };
    for profile in [DriveProfileKind::Native, DriveProfileKind::Cia402] {
        // a rebooted CiA 402 drive (it lost its configuration) or a native drive's fault: the
        // robot stops; the host's reset in SafeStop reconfigures or clears it, and the robot
        // tracks again
        let mut sc = paper_cia402(12.0);
        sc.drive_profile = profile;
        let at = DriveAt {
            drive: Drive::Fr,
            at_s: 3.0,
        };
        match profile {
            DriveProfileKind::Cia402 => sc.faults.drive_reboot = Some(at),
            _ => sc.faults.drive_fault = Some(at),
        }
        sc.faults.host_reset = Some(At { at_s: 6.0 });
        let r = run(&sc);
        let s = states(&r);
        let safe = s.iter().position(|x| *x == ControllerState::SafeStop);
        let boot = s.iter().position(|x| *x == ControllerState::Boot);
        assert!(
            matches!((safe, boot), (Some(a), Some(b)) if a < b),
            "{profile:?}: {s:?}"
        );
        assert_eq!(
            s.last(),
            Some(&ControllerState::Tracking),
            "{profile:?}: {s:?}"
        );
        assert_eq!(r.report.final_state, ControllerState::Tracking);
        if profile == DriveProfileKind::Cia402 {
            // FR configured and started twice: at power-up and after the reset (NMT reset node)
            assert_eq!(count(&r, "sim1", "000#0103"), 2);
            assert_eq!(count(&r, "sim1", "000#8100"), 1);
        }
        // while tracking, a reset means nothing
        let mut sc = paper_cia402(6.0);
        sc.drive_profile = profile;
        sc.faults.host_reset = Some(At { at_s: 2.0 });
        let r = run(&sc);
        assert_eq!(
            states(&r).last(),
            Some(&ControllerState::Tracking),
            "{profile:?}"
        );
        assert!(
            !states(&r).contains(&ControllerState::Boot),
            "{profile:?}: {:?}",
            states(&r)
        );
    }
}

#[test]
fn torque_off_on_a_lost_controller_cuts_every_drive_within_its_rpdo_deadline_and_the_quick_stop_stops_shorter(
) {
    for preset in ["paper-circle", "line"] {
        for p in [0.0, 0.875] {
            for file in ["controller-dead", "emergency-stop"] {
                let what = format!("{file} on {preset} at p = {p}");
                let mut sc = cia402(Some(file), preset, p);
                let braked = run(&sc);
                sc.on_lost_controller = LostController::TorqueOff;
                let r = run(&sc);
                // the RPDO deadline (5 ms) and the period in which the drive notices it; an NMT
                // stop acts in its own period
                let deadline = 0.005 + PERIOD_S + 1e-9;
                let zero = r.report.time_to_zero_torque_s;
                assert!(zero.is_some_and(|z| z <= deadline), "{what}: {zero:?}");
                let disabled = drive_events_after(&r, 5.0, DriveState::Disabled);
                assert_eq!(disabled.len(), 4, "{what}: {:?}", r.report.events);
                assert!(
                    disabled.iter().all(|(_, dt, _)| *dt <= deadline),
                    "{what}: {disabled:?}"
                );
                // the braking drives (the default) hold torque until the wheels stand still,
                // and stop the robot in less distance than the coasting ones
                let (coast, brake) = (r.report.stop.unwrap(), braked.report.stop.unwrap());
                assert!(
                    braked.report.time_to_zero_torque_s.unwrap_or(f64::INFINITY) > deadline,
                    "{what}: {:?}",
                    braked.report.time_to_zero_torque_s
                );
                assert!(brake.time_to_standstill_s.is_some(), "{what}: {brake:?}");
                assert!(
                    brake.distance_m < coast.distance_m,
                    "{what}: braked {brake:?}, coasting {coast:?}"
                );
            }
        }
    }
}
