//! The results table: every controller on every preset (the paper circle, the figure-eight,
//! the line) at perturbations 0, 0.3, 0.875 and 1.5, with the full plant; and at 0.875, each
//! under measurement noise, after a disturbance step, and on the reduced plant (hard Coulomb
//! friction: stiction).

use crate::metrics::{Case, Summary};
use crate::record::Keep;
use crate::scenario::{Noise, Scenario, ScenarioError, PRESETS};
use crate::transport::direct::simulate_with;
use crate::world::plant::PlantModel;
use crate::world::DisturbanceSection;
use controller_core::ControllerKind;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// The paper's 0, 0.3 and 0.875, and 1.5 beyond it.
pub const PERTURBATIONS: [f64; 4] = [0.0, 0.3, 0.875, 1.5];

/// The perturbation of the noise and disturbance-step rows: the paper's.
pub const CASE_PERTURBATION: f64 = 0.875;

/// The noise of the noise rows (standard deviations): a pose sensor of 2 mm and 2 mrad, speeds
/// to 5 mm/s and 5 mrad/s.
pub const TABLE_NOISE: Noise = Noise {
    position_m: 0.002,
    theta_rad: 0.002,
    v_x_mps: 0.005,
    w_radps: 0.005,
};

/// The disturbance of the step rows: a 100 N drag and an 80 N m yaw moment from half the run
/// to its end, so that the steady window (the last quarter) is under it.
pub fn table_step(duration_s: f64) -> DisturbanceSection {
    DisturbanceSection {
        force_x_n: -100.0,
        force_y_n: 0.0,
        moment_nm: 80.0,
        start_s: duration_s / 2.0,
        end_s: duration_s,
    }
}

/// The scenarios of the table, in row order: (preset, controller, perturbation) without noise
/// or disturbance, then (preset, controller) at [`CASE_PERTURBATION`] with [`TABLE_NOISE`],
/// then with [`table_step`], then on the reduced plant. Each runs for its preset's duration
/// unless `duration_s` is given.
pub fn table_scenarios(duration_s: Option<f64>) -> Result<Vec<Scenario>, ScenarioError> {
    let run = |preset: &str, kind, p| {
        let mut sc = Scenario::preset(preset)?;
        sc.controller = kind;
        sc.perturbation = p;
        if let Some(d) = duration_s {
            sc.duration_s = d;
        }
        Ok::<_, ScenarioError>(sc)
    };
    let mut out = Vec::new();
    for preset in PRESETS {
        for kind in ControllerKind::ALL {
            for p in PERTURBATIONS {
                out.push(run(preset, kind, p)?);
            }
        }
    }
    let cases: [fn(&mut Scenario); 3] = [
        |sc| sc.noise = TABLE_NOISE,
        |sc| sc.disturbance = table_step(sc.duration_s),
        |sc| sc.plant.model = PlantModel::Reduced,
    ];
    for case in cases {
        for preset in PRESETS {
            for kind in ControllerKind::ALL {
                let mut sc = run(preset, kind, CASE_PERTURBATION)?;
                case(&mut sc);
                out.push(sc);
            }
        }
    }
    Ok(out)
}

/// Runs the scenarios on `threads` worker threads; `progress` gets the total of control ticks
/// done so far. Rows come back in the order of `scenarios`.
pub fn run_table(
    scenarios: &[Scenario],
    threads: usize,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Vec<Summary>, ScenarioError> {
    in_parallel(scenarios, threads, progress, |sc, on_tick| {
        simulate_with(sc, &Keep::default(), on_tick).map(|run| run.summary)
    })
}

/// `one` of each scenario on `threads` worker threads, in the order of `scenarios`; `progress`
/// gets the control ticks done so far, from each run's tick count (`one`'s second argument).
pub fn in_parallel<T: Send>(
    scenarios: &[Scenario],
    threads: usize,
    progress: &(dyn Fn(u64) + Sync),
    one: impl Fn(&Scenario, &mut dyn FnMut(u64)) -> Result<T, ScenarioError> + Sync,
) -> Result<Vec<T>, ScenarioError> {
    let ticks = AtomicU64::new(0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| ScenarioError(format!("cannot start {threads} worker threads: {e}")))?;
    pool.install(|| {
        scenarios
            .par_iter()
            .map(|sc| {
                one(sc, &mut |k| {
                    if k % 1000 == 999 {
                        progress(ticks.fetch_add(1000, Ordering::Relaxed) + 1000);
                    }
                })
            })
            .collect()
    })
}

fn opt(x: Option<f64>) -> String {
    x.map_or("never".to_string(), |v| format!("{v:.2}"))
}

/// The table as Markdown.
pub fn markdown(rows: &[Summary]) -> String {
    let mut s = String::from(
        "| preset | controller | p | plant | case | steady RMS pos [m] | steady RMS heading [rad] | crab floor [rad] | yaw ripple [rad/s] | yaw ripple > 1 Hz [rad/s] | v ripple [m/s] | stick-slip [cycles] | max pos [m] | settling [s] | recovery [s] | max torque [N m] | chattering [N] | chattering, centred [N] | saturated | COG lateral [m/s] |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let recovery = match (r.run.case, r.recovery_s) {
            (Case::Step | Case::NoiseAndStep, x) => opt(x.flatten()),
            _ => "-".to_string(),
        };
        s += &format!(
            "| {} | {} | {} | {} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {} | {:.3} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} % | {:.4} |\n",
            r.run.preset,
            r.run.controller.name(),
            r.run.perturbation,
            r.run.plant.name(),
            r.run.case.name(),
            r.steady_rms_pos_err_m,
            r.steady_rms_heading_err_rad,
            r.steady_crab_floor_rad,
            r.steady_yaw_ripple_radps,
            r.steady_yaw_ripple_fast_radps,
            r.steady_v_ripple_mps,
            r.steady_stick_slip_cycles
                .map_or("-".to_string(), |n| n.to_string()),
            r.max_pos_err_m,
            opt(r.settling_time_s),
            recovery,
            r.max_abs_wheel_torque_nm,
            r.chattering_index,
            r.chattering_centred_n,
            100.0 * r.frac_time_saturated,
            r.steady_mean_cog_lateral_speed_mps,
        );
    }
    s
}
