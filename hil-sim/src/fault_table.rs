//! The fault table: every scenario file of a folder (`hil-sim/scenarios/faults/`) on the
//! in-process bus, on the paper circle and the line, with its outcome and how the robot
//! stopped, measured from the plant's true motion.

use crate::metrics::Summary;
use crate::nodes::DriveProfileKind;
use crate::record::Keep;
use crate::report::{BusReport, Pacing};
use crate::scenario::{Scenario, ScenarioError};
use crate::transport::memory::simulate_bus_with;
use serde::Serialize;
use std::path::Path;

/// The presets each fault runs on.
pub const PRESETS: [&str; 2] = ["paper-circle", "line"];

/// One row: the scenario, its preset and what came of it.
#[derive(Serialize)]
pub struct FaultRow {
    pub scenario: String,
    pub preset: String,
    pub perturbation: f64,
    pub summary: Summary,
    pub bus: BusReport,
}

/// The scenario files of `dir`, by name; a folder with none is an error (an empty table is
/// no answer).
pub fn scenario_files(dir: &Path) -> Result<Vec<std::path::PathBuf>, ScenarioError> {
    let read = std::fs::read_dir(dir)
        .map_err(|e| ScenarioError(format!("cannot read {}: {e}", dir.display())))?;
    let mut files: Vec<_> = read
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    if files.is_empty() {
        return Err(ScenarioError(format!(
            "{} holds no scenario file (*.toml): nothing to run",
            dir.display()
        )));
    }
    files.sort();
    Ok(files)
}

/// Runs every file of `dir` on every preset, on `profile`'s drives when given (else the
/// file's); `progress` gets each row's label when it starts.
pub fn run_faults(
    dir: &Path,
    profile: Option<DriveProfileKind>,
    progress: impl Fn(&str),
) -> Result<Vec<FaultRow>, ScenarioError> {
    let mut rows = vec![];
    for file in scenario_files(dir)? {
        let name = file
            .file_stem()
            .map_or(String::new(), |s| s.to_string_lossy().into_owned());
        for preset in PRESETS {
            progress(&format!("{name} on {preset}"));
            let mut sc = Scenario::from_file(&file, preset)?;
            if let Some(p) = profile {
                sc.drive_profile = p;
            }
            let run = simulate_bus_with(&sc, Pacing::Lockstep, &Keep::default(), |_| {})?;
            rows.push(FaultRow {
                scenario: name.clone(),
                preset: preset.to_string(),
                perturbation: sc.perturbation,
                summary: run.summary,
                bus: run.report,
            });
        }
    }
    Ok(rows)
}

/// The table as Markdown.
pub fn markdown(rows: &[FaultRow]) -> String {
    let mut s = String::from(
        "| scenario | preset | outcome | fault to stop decision [ms] | fault to zero torque [ms] | to standstill [s] | stopping distance [m] | floor v^2/(2 a_max) [m] | heading change [rad] | peak wheel slip [m/s] | longest wheel lock [ms] |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let outcome = match &r.bus.stop_cause {
            Some(cause) => format!("{}: {cause:?}", r.bus.final_state.name()),
            None => format!(
                "{}: {:.1} mm, {:.4} rad",
                r.bus.final_state.name(),
                1e3 * r.summary.steady_rms_pos_err_m,
                r.summary.steady_rms_heading_err_rad
            ),
        };
        let ms = |x: Option<f64>| x.map_or("-".into(), |v| format!("{:.0}", 1e3 * v));
        // How it stopped, for the runs that did.
        let stop: [String; 6] = match &r.bus.stop {
            Some(st) if r.bus.stop_cause.is_some() => [
                st.time_to_standstill_s
                    .map_or("never".into(), |t| format!("{t:.2}")),
                format!("{:.3}", st.distance_m),
                format!("{:.3}", st.floor_m),
                format!("{:.3}", st.max_heading_change_rad),
                format!("{:.3}", st.peak_wheel_slip_mps),
                format!("{:.0}", 1e3 * st.longest_wheel_lock_s),
            ],
            _ => std::array::from_fn(|_| "-".into()),
        };
        s += &format!(
            "| {} | {} | {outcome} | {} | {} | {} |\n",
            r.scenario,
            r.preset,
            ms(r.bus.stop_decided_after_s()),
            ms(r.bus.time_to_zero_torque_s),
            stop.join(" | "),
        );
    }
    s
}
