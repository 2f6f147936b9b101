//! Closed-loop results that the acceptance list and the paper's claims rest on.

use controller_core::ControllerKind;
use hil_sim::metrics::{Case, Summary};
use hil_sim::report::Pacing;
use hil_sim::scenario::Scenario;
use hil_sim::scenario::PRESETS;
use hil_sim::table::{run_table, table_scenarios, PERTURBATIONS};
use hil_sim::transport::direct::simulate;
use hil_sim::transport::memory::simulate_bus;
use hil_sim::world::plant::PlantModel;
use rayon::prelude::*;

fn circle(controller: &str, p: f64, duration_s: f64) -> Scenario {
    let mut sc = Scenario::preset("paper-circle").unwrap();
    sc.controller = controller_core::ControllerKind::from_name(controller).unwrap();
    sc.perturbation = p;
    sc.duration_s = duration_s;
    sc
}

#[test]
fn the_table_covers_every_preset_and_smc_is_robust_where_ctm_is_not() {
    let scenarios = table_scenarios(None).unwrap();
    let rows = run_table(&scenarios, 2, &|_| {}).unwrap();
    // every controller on every preset at every perturbation, each row naming them; and at
    // 0.875 the noise, step and reduced-plant rows
    assert_eq!(
        rows.len(),
        PRESETS.len() * ControllerKind::ALL.len() * (PERTURBATIONS.len() + 3)
    );
    for preset in PRESETS {
        for kind in ControllerKind::ALL {
            for p in PERTURBATIONS {
                let n = rows
                    .iter()
                    .filter(|r| {
                        r.run.preset == preset
                            && r.run.controller == kind
                            && r.run.perturbation == p
                            && r.run.case == Case::Nominal
                            && r.run.plant == PlantModel::Full
                    })
                    .count();
                assert_eq!(n, 1, "{preset} {} {p}", kind.name());
            }
        }
    }
    let tau_max = scenarios[0].drive.tau_max_nm;
    for r in &rows {
        assert_eq!(r.step_errors, 0, "{r:?}");
        assert!(
            r.max_abs_wheel_torque_nm <= tau_max,
            "torque limit {tau_max} N m exceeded: {r:?}"
        );
        assert!(r.steady_rms_pos_err_m.is_finite());
    }
    let find = |c: &str, p: f64| {
        row(
            &rows,
            "paper-circle",
            c,
            (p, Case::Nominal, PlantModel::Full),
        )
    };
    // the paper's robustness claim: at 87.5 % SMC holds the circle, CTM alone drifts off it
    let orig = find("vfo-smc", 0.875);
    let ctm = find("vfo-ctm", 0.875);
    assert!(
        ctm.steady_rms_pos_err_m > 3.0 * orig.steady_rms_pos_err_m,
        "{ctm:?} vs {orig:?}"
    );
    // issue 14 asks the table to say so where an observer turns stiction into stick-slip:
    // the reduced plant's line counts the continuous laws' cycles (w held at 0, then bursts)
    // and none of vfo-pid-smc's, which holds w at 0; the full plant's tyres creep instead of
    // sticking, and no row of it counts one
    let reduced_line = |c: &str| {
        row(
            &rows,
            "line",
            c,
            (0.875, Case::Nominal, PlantModel::Reduced),
        )
        .steady_stick_slip_cycles
    };
    for law in ["vfo-sta", "vfo-eso"] {
        assert!(
            reduced_line(law) >= Some(1),
            "{law}: {:?}",
            reduced_line(law)
        );
    }
    assert_eq!(reduced_line("vfo-pid-smc"), Some(0));
    for r in rows.iter().filter(|r| r.run.plant == PlantModel::Full) {
        assert_eq!(r.steady_stick_slip_cycles, Some(0), "{r:?}");
    }
    // issue 14: the continuous laws against the paper's SMC, in the same table. vfo-eso, the
    // better law, misses one bound: it turns the reduced plant's stiction on the line into a
    // stick-slip cycle, as vfo-sta does. vfo-sta also misses the heading bound on the
    // figure-eight at 1.5, where the force limit caps the loops' yaw rate, and is 2-6 % behind
    // on the figure-eight's position at p <= 0.875 (README). Nothing else may miss.
    let stick_slip = "line reduced:";
    for (law, known) in [
        (
            "vfo-sta",
            &[
                stick_slip,
                "figure-eight p=1.5 nominal: heading",
                "figure-eight p=0 nominal: position",
                "figure-eight p=0.3 nominal: position",
                "figure-eight p=0.875 nominal: position",
            ][..],
        ),
        ("vfo-eso", &[stick_slip][..]),
    ] {
        let misses = robust_law_misses(&rows, law);
        let other: Vec<&str> = misses
            .iter()
            .map(String::as_str)
            .filter(|m| !known.iter().any(|k| m.starts_with(k)))
            .collect();
        assert!(other.is_empty(), "{law}:\n{}", other.join("\n"));
        // and each miss the README reports is still one: a law that gets better says so
        for k in known {
            assert!(
                misses.iter().any(|m| m.starts_with(k)),
                "{law} no longer misses `{k}`: the README's claims section says it does"
            );
        }
    }
}

#[test]
fn the_continuous_laws_hold_the_circle_with_ten_milliseconds_of_pose_latency() {
    // On the bus (the firmware App and the emulated sensor) with the longest pose latency the
    // campaigns sample: no limit cycle (std of w - w_d under 5 mrad/s and of v_x - v_d under
    // 3 mm/s, issue 14's floors) and less chattering than vfo-pid-smc in the same run. A
    // super-twisting core at 50 rad/s failed this with 0.17 rad/s and 364 N at p = 0.
    let cases: Vec<(&str, f64)> = ["vfo-pid-smc", "vfo-sta", "vfo-eso"]
        .into_iter()
        .flat_map(|c| [(c, 0.0), (c, 0.875)])
        .collect();
    let runs: Vec<_> = cases
        .par_iter()
        .map(|&(c, p)| {
            let mut sc = circle(c, p, 20.0);
            sc.bus.pose_latency_s = 0.01;
            simulate_bus(&sc, Pacing::Lockstep, |_| {}).unwrap().summary
        })
        .collect();
    let mut miss = Vec::new();
    for p in [0.0, 0.875] {
        let of = |c: &str| &runs[cases.iter().position(|k| *k == (c, p)).unwrap()];
        let smc = of("vfo-pid-smc");
        for law in ["vfo-sta", "vfo-eso"] {
            let s = of(law);
            println!(
                "{law} p={p}: w ripple {:.4} rad/s, v ripple {:.4} m/s, chattering {:.1} N (vfo-pid-smc {:.1}), position {:.4} m",
                s.steady_yaw_ripple_radps, s.steady_v_ripple_mps, s.chattering_index, smc.chattering_index, s.steady_rms_pos_err_m
            );
            if !(s.steady_yaw_ripple_radps < 0.005
                && s.steady_v_ripple_mps < 0.003
                && s.chattering_index < smc.chattering_index)
            {
                miss.push(format!("{law} p={p}: {s:?}"));
            }
        }
    }
    assert!(miss.is_empty(), "{}", miss.join("\n"));
}

/// The row of (preset, controller) at (perturbation, case, plant).
fn row<'a>(
    rows: &'a [Summary],
    preset: &str,
    controller: &str,
    (p, case, plant): (f64, Case, PlantModel),
) -> &'a Summary {
    rows.iter()
        .find(|r| {
            r.run.preset == preset
                && r.run.controller.name() == controller
                && r.run.perturbation == p
                && r.run.case == case
                && r.run.plant == plant
        })
        .unwrap_or_else(|| panic!("no row {preset} {controller} {p} {case:?} {plant:?}"))
}

/// Where `law` misses issue 14's bounds against vfo-pid-smc in the same table, one line each.
///
/// One bound carries a floor that the numbers do not: the chattering index may reach
/// vfo-ctm's in the same row. The index is what a first-order 50 ms high-pass leaves of the
/// side forces, 0.05 s x dF/dt of a force that merely ramps: on the figure-eight the path's
/// own force ramps give computed torque alone 6.5 and 12.1 N at 0.875 and 1.5 (README).
/// The yaw-rate bounds (no limit cycle at p = 0, w ripple) apply on the circle and the line:
/// on the figure-eight, w - w_d is the crab angle's rate that the VFO commands, about
/// 0.05 rad/s for every controller (fl-ctm included), not a ripple.
///
/// So on every preset the same bounds also hold, without floor, in the two metrics that leave
/// the path out (README, Results): the yaw ripple above 1 Hz (w ripple, and no limit cycle at
/// p = 0) and the chattering against a centred mean, which a ramp passes.
fn robust_law_misses(rows: &[Summary], law: &str) -> Vec<String> {
    let mut miss = Vec::new();
    let mut check = |ok: bool, what: String| {
        if !ok {
            miss.push(what);
        }
    };
    let full = PlantModel::Full;
    for preset in PRESETS {
        let eight = preset == "figure-eight";
        for p in PERTURBATIONS {
            let r = row(rows, preset, law, (p, Case::Nominal, full));
            let smc = row(rows, preset, "vfo-pid-smc", (p, Case::Nominal, full));
            let ctm = row(rows, preset, "vfo-ctm", (p, Case::Nominal, full));
            let mut check =
                |ok: bool, what: String| check(ok, format!("{preset} p={p} nominal: {what}"));
            let pos_bound = smc.steady_rms_pos_err_m;
            check(
                r.steady_rms_pos_err_m <= pos_bound,
                format!("position {:.5} m > {pos_bound:.5}", r.steady_rms_pos_err_m),
            );
            let heading = smc.steady_rms_heading_err_rad + 0.001;
            check(
                r.steady_rms_heading_err_rad <= heading,
                format!(
                    "heading {:.4} rad > {heading:.4}",
                    r.steady_rms_heading_err_rad
                ),
            );
            let chatter = (smc.chattering_index / 5.0)
                .max(5.0)
                .max(ctm.chattering_index);
            check(
                r.chattering_index <= chatter,
                format!("chattering {:.1} N > {chatter:.1}", r.chattering_index),
            );
            let v_ripple = (smc.steady_v_ripple_mps / 5.0).max(0.003);
            check(
                r.steady_v_ripple_mps <= v_ripple,
                format!("v ripple {:.4} m/s > {v_ripple:.4}", r.steady_v_ripple_mps),
            );
            if !eight {
                let w_ripple = (smc.steady_yaw_ripple_radps / 5.0).max(0.005);
                check(
                    r.steady_yaw_ripple_radps <= w_ripple,
                    format!(
                        "w ripple {:.4} rad/s > {w_ripple:.4}",
                        r.steady_yaw_ripple_radps
                    ),
                );
            }
            let w_fast = (smc.steady_yaw_ripple_fast_radps / 5.0).max(0.005);
            check(
                r.steady_yaw_ripple_fast_radps <= w_fast,
                format!(
                    "w ripple > 1 Hz {:.4} rad/s > {w_fast:.4}",
                    r.steady_yaw_ripple_fast_radps
                ),
            );
            if p == 0.0 {
                check(
                    r.steady_yaw_ripple_fast_radps < 0.005,
                    format!(
                        "limit cycle: w ripple > 1 Hz {:.4}",
                        r.steady_yaw_ripple_fast_radps
                    ),
                );
            }
            let chatter_centred = (smc.chattering_centred_n / 5.0).max(5.0);
            check(
                r.chattering_centred_n <= chatter_centred,
                format!(
                    "centred chattering {:.1} N > {chatter_centred:.1}",
                    r.chattering_centred_n
                ),
            );
            if preset == "line" {
                check(
                    r.steady_yaw_ripple_radps <= 0.01,
                    format!("yaw ripple {:.4} rad/s", r.steady_yaw_ripple_radps),
                );
            }
            if p == 0.0 && !eight {
                check(
                    r.steady_yaw_ripple_radps < 0.005,
                    format!("limit cycle: w ripple {:.4}", r.steady_yaw_ripple_radps),
                );
            }
            if preset == "paper-circle" && p == 0.875 {
                check(
                    r.steady_rms_pos_err_m <= 0.003,
                    format!("position {:.4} m > 3 mm", r.steady_rms_pos_err_m),
                );
            }
        }
        let p = hil_sim::table::CASE_PERTURBATION;
        // under noise
        let r = row(rows, preset, law, (p, Case::Noise, full));
        let smc = row(rows, preset, "vfo-pid-smc", (p, Case::Noise, full));
        let ctm = row(rows, preset, "vfo-ctm", (p, Case::Noise, full));
        let chatter = (smc.chattering_index / 2.0).max(ctm.chattering_index + 10.0);
        check(
            r.chattering_index <= chatter,
            format!(
                "{preset} noise: chattering {:.1} N > {chatter:.1}",
                r.chattering_index
            ),
        );
        check(
            r.steady_rms_pos_err_m <= 1.2 * smc.steady_rms_pos_err_m,
            format!(
                "{preset} noise: position {:.4} m > 1.2 x {:.4}",
                r.steady_rms_pos_err_m, smc.steady_rms_pos_err_m
            ),
        );
        // after the disturbance step: back under 5 mm no later than vfo-pid-smc (where it was
        // under 5 mm before the step: not on the figure-eight, whose error is ~10 mm)
        let r = row(rows, preset, law, (p, Case::Step, full));
        let smc = row(rows, preset, "vfo-pid-smc", (p, Case::Step, full));
        let recovered = match (r.recovery_s.flatten(), smc.recovery_s.flatten()) {
            (Some(a), Some(b)) => a <= b,
            (None, None) => eight,
            _ => false,
        };
        check(
            recovered,
            format!(
                "{preset} step: recovery {:?} s against {:?}",
                r.recovery_s, smc.recovery_s
            ),
        );
        // on the reduced plant: 1 mm on the circle, and no worse than vfo-pid-smc elsewhere
        let r = row(rows, preset, law, (p, Case::Nominal, PlantModel::Reduced));
        let smc = row(
            rows,
            preset,
            "vfo-pid-smc",
            (p, Case::Nominal, PlantModel::Reduced),
        );
        let bound = if preset == "paper-circle" {
            0.001
        } else {
            smc.steady_rms_pos_err_m
        };
        check(
            r.steady_rms_pos_err_m <= bound,
            format!(
                "{preset} reduced: position {:.4} m > {bound}",
                r.steady_rms_pos_err_m
            ),
        );
    }
    miss
}

#[test]
fn halving_the_plant_step_barely_changes_the_run() {
    let coarse = circle("vfo-pid-smc", 0.875, 10.0);
    let fine = Scenario {
        plant_steps_per_tick: 2 * coarse.plant_steps_per_tick,
        ..coarse.clone()
    };
    let a = simulate(&coarse, |_| {}).unwrap();
    let b = simulate(&fine, |_| {}).unwrap();
    let worst = a
        .rows
        .iter()
        .zip(&b.rows)
        .map(|(r, s)| (r.truth.x - s.truth.x).hypot(r.truth.y - s.truth.y))
        .fold(0.0, f64::max);
    // 1 mm over 10 s of a 0.5 m/s run with a switching controller
    assert!(
        worst < 1e-3,
        "paths differ by {worst} m between {} and {} plant steps per tick",
        coarse.plant_steps_per_tick,
        fine.plant_steps_per_tick
    );
    let da = a.summary.steady_rms_pos_err_m - b.summary.steady_rms_pos_err_m;
    assert!(da.abs() < 2e-4, "steady error moves by {da} m");
}

#[test]
fn the_icr_constraint_holds_in_the_reduced_plant_and_emerges_roughly_in_the_full_one() {
    let mut reduced = circle("vfo-ctm", 0.0, 20.0);
    reduced.plant.model = PlantModel::Reduced;
    let r = simulate(&reduced, |_| {}).unwrap();
    let d = reduced.vehicle.d as f64;
    let worst = r
        .rows
        .iter()
        .map(|x| (x.truth.vy - d * x.truth.w).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-12, "reduced plant: v_y - d w reached {worst}");
    let f = simulate(&circle("vfo-ctm", 0.0, 20.0), |_| {}).unwrap();
    let lat = f.summary.steady_mean_cog_lateral_speed_mps;
    // not imposed, so not zero; but the COG slides sideways at under 2 % of the forward speed
    assert!(
        lat.abs() > 1e-4 && lat.abs() < 0.01,
        "full plant COG lateral speed {lat} m/s"
    );
}

#[test]
fn measurement_noise_degrades_tracking_gracefully() {
    let mut noisy = circle("vfo-pid-smc", 0.875, 20.0);
    noisy.noise.position_m = 0.002;
    noisy.noise.theta_rad = 0.002;
    noisy.noise.v_x_mps = 0.01;
    noisy.noise.w_radps = 0.01;
    let run = simulate(&noisy, |_| {}).unwrap();
    let s = &run.summary;
    assert!(s.steady_rms_pos_err_m < 0.02 && s.step_errors == 0, "{s:?}");
    // the same seed gives the same run, another seed another one
    let again = simulate(&noisy, |_| {}).unwrap();
    assert_eq!(again.summary, run.summary);
    noisy.seed = 2;
    let other = simulate(&noisy, |_| {}).unwrap();
    assert_ne!(other.summary.steady_rms_pos_err_m, s.steady_rms_pos_err_m);
}

#[test]
fn a_disturbance_force_is_rejected_by_smc() {
    let mut sc = circle("vfo-pid-smc", 0.3, 30.0);
    sc.disturbance.force_x_n = -100.0;
    sc.disturbance.moment_nm = 80.0;
    sc.disturbance.start_s = 10.0;
    sc.disturbance.end_s = 30.0;
    let s = simulate(&sc, |_| {}).unwrap().summary;
    assert!(s.steady_rms_pos_err_m < 0.02, "{s:?}");
}

#[test]
fn the_motors_torque_speed_curve_keeps_the_wheels_under_their_no_load_speed() {
    // The figure-eight at nominal grip asks for more torque than the tyres carry at the start
    // (issue 11): without the curve the wheels spun up to 1,500 rad/s.
    let mut sc = Scenario::preset("figure-eight").unwrap();
    sc.perturbation = 0.0;
    sc.duration_s = 10.0;
    // the traction control off, so that the curve alone has to hold the wheels
    sc.traction.slip_mps = 1e3;
    let run = simulate(&sc, |_| {}).unwrap();
    let w0 = sc.drive.no_load_speed_radps;
    let fastest = run
        .rows
        .iter()
        .flat_map(|r| r.truth.omega)
        .fold(0.0f64, |m, w| m.max(w.abs()));
    assert!(fastest <= w0, "{fastest} rad/s past the no-load speed {w0}");
    // The curve acts: the spinning wheels reach well past what the path needs (~3 rad/s).
    assert!(fastest > 10.0, "{fastest} rad/s");
}

#[test]
fn the_traction_control_keeps_the_figure_eight_start_from_spinning_the_wheels() {
    // At nominal grip the start asks for more torque than the rear tyres carry (issue 11).
    let mut sc = Scenario::preset("figure-eight").unwrap();
    sc.perturbation = 0.0;
    sc.duration_s = 5.0;
    let with = simulate(&sc, |_| {}).unwrap().summary;
    // the traction control's torque is gone at 0.4 m/s of slip; 0.5 allows for the period
    // between a wheel's measured speed and the cut torque (any_path.rs's bound on every run
    // adds the drive's torque lag)
    assert!(with.max_wheel_slip_mps <= 0.5, "{with:?}");
    sc.traction.slip_mps = 1e3;
    let without = simulate(&sc, |_| {}).unwrap().summary;
    assert!(without.max_wheel_slip_mps > 2.0, "{without:?}");
}
