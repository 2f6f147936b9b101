//! The fault table: every scenario file of a folder (`hil-sim/scenarios/faults/`) on the
//! in-process bus, on the paper circle and the line, with its outcome and how the robot
//! stopped, measured from the plant's true motion.

use crate::limits::MAX_SCENARIO_FILES;
use crate::metrics::Summary;
use crate::nodes::DriveProfileKind;
use crate::record::Keep;
use crate::report::{BusReport, Pacing};
use crate::scenario::{Flag, Scenario, ScenarioError};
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
        .take(MAX_SCENARIO_FILES + 1)
        .collect();
    if files.len() > MAX_SCENARIO_FILES {
        return Err(ScenarioError(format!(
            "{} holds more than {MAX_SCENARIO_FILES} scenario files, the cap of one fault table",
            dir.display()
        )));
    }
    if files.is_empty() {
        return Err(ScenarioError(format!(
            "{} holds no scenario file (*.toml): nothing to run",
            dir.display()
        )));
    }
    files.sort();
    Ok(files)
}

/// Every file of `dir` on every preset, on `profile`'s drives when given (else the file's),
/// each labelled "NAME on PRESET"; all read and checked before any runs.
pub fn fault_scenarios(
    dir: &Path,
    profile: Option<DriveProfileKind>,
) -> Result<Vec<(String, Scenario)>, ScenarioError> {
    let flags: Vec<Flag> = profile
        .and_then(|p| toml::Value::try_from(p).ok())
        .map(|value| Flag {
            key: "drive_profile",
            flag: "--drive-profile",
            value,
        })
        .into_iter()
        .collect();
    let mut all = vec![];
    for file in scenario_files(dir)? {
        let name = file
            .file_stem()
            .map_or(String::new(), |s| s.to_string_lossy().into_owned());
        for preset in PRESETS {
            let sc = Scenario::from_file_and_flags(Some(&file), &flags, preset)?;
            all.push((name.clone(), sc));
        }
    }
    Ok(all)
}

/// Runs the scenarios of [`fault_scenarios`]; `progress` gets each label when it starts.
pub fn run_faults(
    scenarios: &[(String, Scenario)],
    progress: impl Fn(&str),
) -> Result<Vec<FaultRow>, ScenarioError> {
    scenarios
        .iter()
        .map(|(name, sc)| {
            progress(&format!("{name} on {}", sc.preset));
            let run = simulate_bus_with(sc, Pacing::Lockstep, &Keep::default(), |_| {})?;
            Ok(FaultRow {
                scenario: name.clone(),
                preset: sc.preset.clone(),
                perturbation: sc.perturbation,
                summary: run.summary,
                bus: run.report,
            })
        })
        .collect()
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
