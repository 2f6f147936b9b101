//! Closed-loop results that the acceptance list and the paper's claims rest on.

use controller_core::ControllerKind;
use hil_sim::scenario::Scenario;
use hil_sim::scenario::PRESETS;
use hil_sim::table::{run_table, table_scenarios, PERTURBATIONS};
use hil_sim::transport::direct::simulate;
use hil_sim::world::plant::PlantModel;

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
    // every controller on every preset at every perturbation, each row naming them
    assert_eq!(
        rows.len(),
        PRESETS.len() * ControllerKind::ALL.len() * PERTURBATIONS.len()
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
        assert!(r.steady_rms_pos_err_m.is_finite() && r.run.plant == PlantModel::Full);
    }
    let find = |c: &str, p: f64| {
        rows.iter()
            .find(|r| {
                r.run.preset == "paper-circle"
                    && r.run.controller.name() == c
                    && r.run.perturbation == p
            })
            .unwrap_or_else(|| panic!("no row {c} {p}"))
    };
    // the paper's robustness claim: at 87.5 % SMC holds the circle, CTM alone drifts off it
    let orig = find("vfo-smc", 0.875);
    let ctm = find("vfo-ctm", 0.875);
    assert!(
        ctm.steady_rms_pos_err_m > 3.0 * orig.steady_rms_pos_err_m,
        "{ctm:?} vs {orig:?}"
    );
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
        "paths differ by {worst} m between 10 kHz and 20 kHz"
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
    // between a wheel's measured speed and the cut torque (any_path.rs uses the same bound)
    assert!(with.max_wheel_slip_mps <= 0.5, "{with:?}");
    sc.traction.slip_mps = 1e3;
    let without = simulate(&sc, |_| {}).unwrap().summary;
    assert!(without.max_wheel_slip_mps > 2.0, "{without:?}");
}
