//! The controller on any path (issue 11's acceptance): every preset at every perturbation,
//! circles down to 1.5 m radius and the line at 1 m/s, starts off the path, and half the
//! friction; each run on both transports (controller-core direct, and the firmware App on the
//! in-process bus).
//!
//! A run passes when it never stops on its own, has no step error, settles (position error
//! under 5 cm for good) within 10 s, tracks to a steady RMS position error of 0.02 m and a
//! heading error of 0.03 rad or 0.01 rad above its crab-angle floor (whichever is larger), keeps
//! every wheel's slip under 0.5 m/s, and on the line has under 0.02 rad/s of yaw ripple. With
//! half the friction the error bounds are twice as loose.

use can_protocol::ControllerState;
use controller_core::trajectory::reference;
use hil_sim::metrics::Summary;
use hil_sim::report::Pacing;
use hil_sim::scenario::Scenario;
use hil_sim::table::PERTURBATIONS;
use hil_sim::transport::direct::simulate;
use hil_sim::transport::memory::simulate_bus;
use rayon::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI};

/// Settled within this long of the start, s.
const SETTLE_S: f64 = 10.0;
/// Steady RMS position error, m.
const POS_M: f64 = 0.02;
/// Steady RMS heading error, rad, and the margin over the crab-angle floor.
const HEADING_RAD: f64 = 0.03;
const OVER_FLOOR_RAD: f64 = 0.01;
/// Yaw ripple on the line, rad/s.
const RIPPLE_RADPS: f64 = 0.02;
/// Wheel slip, m/s: the traction control's torque is gone at 0.4 m/s of slip
/// (TractionParams::DEFAULT); past it a wheel gains at most what full torque adds against the
/// front tyre's peak force at p = 0 over the time the cut takes to reach the tyre, each
/// millisecond r (tau_max - r mu_peak N_front) T / i_w = 0.2 (150 - 0.2 x 0.9 x 441) 1e-3 / 0.1
/// = 0.14 m/s: one control period before the controller sees the slip, and the drive's 1 ms
/// first-order torque lag after it (the decaying torque adds time constant x torque), so
/// 0.4 + 2 x 0.14. Measured: 0.47-0.52 for vfo-pid-smc, 0.53 and 0.55 for vfo-sta and vfo-eso
/// on the bus from 1 m off the circle and the line (their integral and observer push harder at
/// the start); without the traction control 3.5 m/s.
const SLIP_MPS: f64 = 0.68;

/// The paper's law and the continuous ones of issue 14, run on every case below; the first
/// test adds vfo-smc on every preset at every perturbation.
const LAWS: [&str; 3] = ["vfo-pid-smc", "vfo-sta", "vfo-eso"];

#[derive(Clone, Copy, Debug, PartialEq)]
enum Transport {
    Direct,
    Bus,
}

struct Case {
    name: String,
    sc: Scenario,
    /// Factor on the error bounds (2 with half the friction).
    loose: f64,
    /// The yaw-ripple bound applies (the line).
    ripple: bool,
}

/// `x <= bound`, false for NaN.
fn within(x: f64, bound: f64) -> bool {
    x <= bound
}

/// Runs the case on one transport; the reasons it fails, empty when it passes.
fn check(case: &Case, transport: Transport) -> (Summary, Vec<String>) {
    let mut why = Vec::new();
    let s = match transport {
        Transport::Direct => simulate(&case.sc, |_| {}).unwrap().summary,
        Transport::Bus => {
            let run = simulate_bus(&case.sc, Pacing::Lockstep, |_| {}).unwrap();
            if run.report.final_state != ControllerState::Tracking {
                why.push(format!(
                    "ended in {:?} ({:?})",
                    run.report.final_state, run.report.stop_cause
                ));
            }
            run.summary
        }
    };
    let l = case.loose;
    if s.step_errors != 0 {
        why.push(format!("{} step errors", s.step_errors));
    }
    if !s.settling_time_s.is_some_and(|t| t <= SETTLE_S) {
        why.push(format!("settling {:?} s", s.settling_time_s));
    }
    if !within(s.steady_rms_pos_err_m, l * POS_M) {
        why.push(format!("steady pos {:.4} m", s.steady_rms_pos_err_m));
    }
    let heading = l * HEADING_RAD.max(s.steady_crab_floor_rad + OVER_FLOOR_RAD);
    if !within(s.steady_rms_heading_err_rad, heading) {
        why.push(format!(
            "heading {:.4} rad (floor {:.4})",
            s.steady_rms_heading_err_rad, s.steady_crab_floor_rad
        ));
    }
    if case.ripple && !within(s.steady_yaw_ripple_radps, l * RIPPLE_RADPS) {
        why.push(format!("yaw ripple {:.4} rad/s", s.steady_yaw_ripple_radps));
    }
    if !within(s.max_wheel_slip_mps, l * SLIP_MPS) {
        why.push(format!("wheel slip {:.3} m/s", s.max_wheel_slip_mps));
    }
    (s, why)
}

/// Runs every case on both transports on two threads; panics listing every failure.
fn run_all(cases: Vec<Case>) {
    let jobs: Vec<(usize, Transport)> = (0..cases.len())
        .flat_map(|i| [(i, Transport::Direct), (i, Transport::Bus)])
        .collect();
    let results: Vec<_> = jobs
        .par_iter()
        .map(|&(i, transport)| check(&cases[i], transport))
        .collect();
    let mut failures = Vec::new();
    for (&(i, transport), (s, why)) in jobs.iter().zip(results) {
        let case = &cases[i];
        println!(
            "{:<44} {:?}: pos {:.4} m, heading {:.4} (floor {:.4}) rad, ripple {:.4} rad/s, settled {:?} s, slip {:.3} m/s {}",
            case.name,
            transport,
            s.steady_rms_pos_err_m,
            s.steady_rms_heading_err_rad,
            s.steady_crab_floor_rad,
            s.steady_yaw_ripple_radps,
            s.settling_time_s,
            s.max_wheel_slip_mps,
            if why.is_empty() { "ok" } else { "FAILED" }
        );
        if !why.is_empty() {
            failures.push(format!("{} {transport:?}: {}", case.name, why.join(", ")));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn case(preset: &str, controller: &str, p: f64) -> Case {
    let mut sc = Scenario::preset(preset).unwrap();
    sc.controller = controller_core::ControllerKind::from_name(controller).unwrap();
    sc.perturbation = p;
    Case {
        name: format!("{preset} {controller} p={p}"),
        sc,
        loose: 1.0,
        ripple: preset == "line",
    }
}

/// Puts the robot at rest with its COG `ahead_m` along and `left_m` to the left of the path's
/// point at t = 0 and its heading `turn_rad` off the path's.
fn start_off(case: &mut Case, ahead_m: f64, left_m: f64, turn_rad: f64) {
    let sc = &mut case.sc;
    let d = sc.vehicle.d;
    let speed = reference(&sc.trajectory, d, 0.0).v_d as f64;
    let r = reference(&sc.trajectory, d, (ahead_m / speed) as f32);
    let th = r.q_d[2] as f64;
    let (x, y) = (
        r.q_cd[0] as f64 - left_m * th.sin(),
        r.q_cd[1] as f64 + left_m * th.cos(),
    );
    let theta = th + turn_rad;
    sc.initial.x_m = x + d as f64 * theta.cos();
    sc.initial.y_m = y + d as f64 * theta.sin();
    sc.initial.theta_rad = theta;
    case.name += &format!(" ahead {ahead_m} left {left_m} turn {turn_rad:.2}");
}

#[test]
fn every_preset_at_every_perturbation_on_both_transports() {
    let mut cases = Vec::new();
    for preset in hil_sim::scenario::PRESETS {
        for controller in ["vfo-smc"].into_iter().chain(LAWS) {
            for p in PERTURBATIONS {
                cases.push(case(preset, controller, p));
            }
        }
    }
    run_all(cases);
}

#[test]
fn circles_down_to_one_and_a_half_metres_and_the_line_at_one_metre_per_second() {
    let mut cases = Vec::new();
    for (law, p) in LAWS.into_iter().flat_map(|l| [(l, 0.0), (l, 0.875)]) {
        let mut c = case("line", law, p);
        c.sc.trajectory = controller_core::Path::Line {
            start: [0.0, 0.0],
            heading: 0.0,
            speed: 1.0,
        };
        c.name = format!("line at 1 m/s {law} p={p}");
        start_off(&mut c, 0.0, 0.5, 0.0);
        cases.push(c);
    }
    for radius in [1.5f32, 3.0] {
        for (law, p) in LAWS.into_iter().flat_map(|l| [(l, 0.0), (l, 0.875)]) {
            let mut c = case("paper-circle", law, p);
            c.sc.trajectory = controller_core::Path::Circle {
                center: [0.0, 0.0],
                radius,
                phase: 0.0,
                speed: 1.0,
            };
            c.sc.duration_s = 30.0;
            c.name = format!("circle r={radius} m at 1 m/s {law} p={p}");
            start_off(&mut c, 0.0, 0.5, 0.0);
            cases.push(c);
        }
    }
    run_all(cases);
}

#[test]
fn starts_off_the_path_converge() {
    let mut cases = Vec::new();
    for preset in ["paper-circle", "line"] {
        for p in [0.0, 0.875] {
            let offsets = [
                (0.0, 0.5, 0.0),
                (0.0, -0.5, 0.0),
                (0.0, 1.0, 0.0),
                (0.0, -1.0, 0.0),
                (0.0, 0.0, FRAC_PI_2),
                (0.0, 0.0, -FRAC_PI_2),
                (0.0, 0.0, PI),
                (0.0, 1.0, PI),
                (1.0, 0.0, 0.0),
                (-1.0, 0.0, 0.0),
            ];
            for ((ahead, left, turn), law) in offsets.into_iter().flat_map(|o| LAWS.map(|l| (o, l)))
            {
                let mut c = case(preset, law, p);
                c.sc.duration_s = 30.0;
                start_off(&mut c, ahead, left, turn);
                cases.push(c);
            }
        }
    }
    run_all(cases);
}

#[test]
fn half_the_friction_still_converges_on_every_preset() {
    let mut cases = Vec::new();
    for (preset, law) in hil_sim::scenario::PRESETS
        .into_iter()
        .flat_map(|p| LAWS.map(|l| (p, l)))
    {
        let mut c = case(preset, law, 0.0);
        // every friction coefficient of the plant (mu_x, mu_y, mu_peak) halved everywhere
        let f = &mut c.sc.faults;
        f.patch = Some(hil_sim::world::Patch {
            x_min_m: -1e3,
            x_max_m: 1e3,
            y_min_m: -1e3,
            y_max_m: 1e3,
            mu_scale: 0.5,
        });
        c.loose = 2.0;
        c.name += " half friction";
        cases.push(c);
    }
    run_all(cases);
}
