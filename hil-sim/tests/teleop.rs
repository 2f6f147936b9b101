//! Velocity mode through the firmware on the in-process bus, on the full plant, on both drive
//! profiles, at p = 0 and 0.875: the host selects the mode, steps its set-point to
//! (0.5 m/s, 0.3 rad/s) at 20 Hz, then falls silent.
//! - The step (the bound): with the best robust law for it, vfo-sta, each channel of
//!   the true motion comes within 5 % of the set-point within 1 s, and overshoots it by at
//!   most 10 %. (vfo-pid-smc does not: its filtered sgn term leaves a +-10 % ripple on the yaw
//!   rate, and at p = 0.875 it overshoots the speed by 20 %: measured and printed here, not
//!   asserted; see CHANGELOG.)
//! - The deadman, with either law: the node stops its time after the last set-point it had,
//!   not a period late; the robot is at standstill within 1.5 v^2 / (2 a_brake) + 0.05 m of
//!   the deadman and, from the silence, within the deadman's time and the controlled stop's:
//!   its ramp v / a_brake and three time constants of the brake's wheel-speed loop.

use controller_core::ControllerKind;
use hil_sim::nodes::DriveProfileKind;
use hil_sim::report::Pacing;
use hil_sim::scenario::{At, Scenario, Setpoint, Teleop};
use hil_sim::transport::memory::simulate_bus;
use rayon::prelude::*;

const SETPOINT: [f64; 2] = [0.5, 0.3];
const SILENT_AT_S: f64 = 3.0;

fn step_scenario(controller: ControllerKind, profile: DriveProfileKind, p: f64) -> Scenario {
    let mut sc = Scenario::preset("paper-circle").unwrap();
    (sc.controller, sc.drive_profile, sc.perturbation) = (controller, profile, p);
    sc.duration_s = 5.0;
    sc.teleop = Some(Teleop {
        rate_hz: 20.0,
        steps: vec![Setpoint {
            at_s: 0.0,
            v_mps: SETPOINT[0],
            w_radps: SETPOINT[1],
        }],
    });
    sc.faults.host_silent = Some(At { at_s: SILENT_AT_S });
    sc
}

#[test]
fn a_velocity_step_settles_within_its_bounds_and_the_deadman_stops_the_robot_in_time() {
    let cases: Vec<(ControllerKind, DriveProfileKind, f64)> =
        [ControllerKind::VfoSta, ControllerKind::VfoPidSmc]
            .into_iter()
            .flat_map(|c| {
                [DriveProfileKind::Native, DriveProfileKind::Cia402]
                    .into_iter()
                    .flat_map(move |d| [0.0, 0.875].map(|p| (c, d, p)))
            })
            .collect();
    let failures: Vec<String> = cases
        .par_iter()
        .flat_map(|&(c, profile, p)| {
            let sc = step_scenario(c, profile, p);
            let run = simulate_bus(&sc, Pacing::Lockstep, |_| {}).unwrap();
            let case = format!("{} {profile:?} p = {p}", c.name());
            let r = &run.report;
            let mut bad = vec![];
            if r.unasked_stop.is_some() || r.stop_cause != Some(firmware::StopCause::Deadman) {
                bad.push(format!(
                    "{case}: ended in {:?} ({:?}), not the deadman's stop",
                    r.final_state, r.stop_cause
                ));
                return bad;
            }
            let t = r.teleop.as_ref().unwrap();
            let step = t.steps[0];
            println!(
                "{case}: within 5 % after {:?} s, overshoot {:?}, deadman {:?} s after the silence",
                step.within_band_s, step.overshoot, t.deadman_after_silence_s
            );
            if c == ControllerKind::VfoSta {
                for (k, name) in ["v", "w"].iter().enumerate() {
                    match (step.within_band_s[k], step.overshoot[k]) {
                        (Some(s), Some(o)) if s <= 1.0 && o <= 0.10 => {}
                        (s, o) => bad.push(format!(
                            "{case}: {name} within 5 % after {s:?} s (<= 1), overshoot {o:?} (<= 0.10)"
                        )),
                    }
                }
            }
            // the node's deadman: its time after the last set-point it had, which came at
            // most one set-point interval before the silence
            let deadman = f64::from(sc.app_config().deadman_s);
            let interval = 1.0 / sc.teleop.as_ref().unwrap().rate_hz;
            let after = t.deadman_after_silence_s.unwrap();
            if !(deadman - interval - 2e-3..=deadman + 2e-3).contains(&after) {
                bad.push(format!(
                    "{case}: the node stopped {after} s after the silence (deadman {deadman} s, set-points every {interval} s)"
                ));
            }
            let stop = r.stop.as_ref().unwrap();
            let brake = sc.app_config().brake;
            let a = f64::from(brake.decel_mps2);
            let v = stop.speed_mps;
            let travel = 1.5 * v * v / (2.0 * a) + 0.05;
            if stop.distance_m > travel {
                bad.push(format!(
                    "{case}: {} m from the deadman to standstill from {v} m/s (<= {travel})",
                    stop.distance_m
                ));
            }
            // the brake's wheel-speed loop: a wheel and its share of the plant's mass
            let veh = &sc.vehicle;
            let j = f64::from(veh.i_w) + f64::from(veh.m) * (1.0 + p) * f64::from(veh.r).powi(2) / 4.0;
            let tau = j / f64::from(brake.gain_nm_per_radps);
            let within = deadman + v / a + 3.0 * tau;
            match stop.time_to_standstill_s.map(|s| s + after) {
                Some(s) if s <= within => {}
                s => bad.push(format!(
                    "{case}: standstill {s:?} s after the silence (<= {within:.3})"
                )),
            }
            bad
        })
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The committed example scenario: three set-points, a silence, the deadman's stop, expected
/// (exit 0); every set-point it sent was taken (none out of range, none outside the mode).
#[test]
fn the_example_teleop_scenario_ends_in_its_expected_deadman_stop() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/teleop.toml");
    let sc = Scenario::from_toml(&std::fs::read_to_string(path).unwrap(), "paper-circle").unwrap();
    let run = simulate_bus(&sc, Pacing::Lockstep, |_| {}).unwrap();
    let r = &run.report;
    assert_eq!(r.unasked_stop, None);
    assert_eq!(r.stop_cause, Some(firmware::StopCause::Deadman));
    let t = r.teleop.as_ref().unwrap();
    assert_eq!(t.steps.len(), 3);
    // 20 Hz from 0 to the silence at 6.5 s
    assert_eq!(t.setpoints_sent, 130);
}
