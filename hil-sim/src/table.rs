//! The results table: every controller on every preset (the paper circle, the figure-eight,
//! the line) at perturbations 0, 0.3, 0.875 and 1.5, with the full plant.

use crate::metrics::Summary;
use crate::record::Keep;
use crate::scenario::{Scenario, ScenarioError, PRESETS};
use crate::transport::direct::simulate_with;
use controller_core::ControllerKind;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// The paper's 0, 0.3 and 0.875, and 1.5 beyond it.
pub const PERTURBATIONS: [f64; 4] = [0.0, 0.3, 0.875, 1.5];

/// The scenarios of the table, in row order (preset, controller, perturbation); each runs for
/// its preset's duration unless `duration_s` is given.
pub fn table_scenarios(duration_s: Option<f64>) -> Result<Vec<Scenario>, ScenarioError> {
    let mut out = Vec::new();
    for preset in PRESETS {
        for kind in ControllerKind::ALL {
            for p in PERTURBATIONS {
                let mut sc = Scenario::preset(preset)?;
                sc.controller = kind;
                sc.perturbation = p;
                if let Some(d) = duration_s {
                    sc.duration_s = d;
                }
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
    let ticks = AtomicU64::new(0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| ScenarioError(format!("cannot start {threads} worker threads: {e}")))?;
    pool.install(|| {
        scenarios
            .par_iter()
            .map(|sc| {
                simulate_with(sc, &Keep::default(), |k| {
                    if k % 1000 == 999 {
                        progress(ticks.fetch_add(1000, Ordering::Relaxed) + 1000);
                    }
                })
                .map(|run| run.summary)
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
        "| preset | controller | p | steady RMS pos [m] | steady RMS heading [rad] | crab floor [rad] | yaw ripple [rad/s] | max pos [m] | settling [s] | max torque [N m] | chattering [N] | saturated | COG lateral [m/s] |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.3} | {} | {:.1} | {:.1} | {:.1} % | {:.4} |\n",
            r.run.preset,
            r.run.controller.name(),
            r.run.perturbation,
            r.steady_rms_pos_err_m,
            r.steady_rms_heading_err_rad,
            r.steady_crab_floor_rad,
            r.steady_yaw_ripple_radps,
            r.max_pos_err_m,
            opt(r.settling_time_s),
            r.max_abs_wheel_torque_nm,
            r.chattering_index,
            100.0 * r.frac_time_saturated,
            r.steady_mean_cog_lateral_speed_mps,
        );
    }
    s
}
