//! One run of a sweep and its line of runs.csv: the run's index, sample, controller and drawn
//! values, how it ended, its summary numbers and, last, the cause of a failure (the one quoted
//! cell, so that a line splits on its first commas).

use super::spec::{show, Plan, SweepTransport};
use crate::metrics::Summary;
use crate::record::Keep;
use crate::report::Pacing;
use crate::scenario::ScenarioError;
use crate::transport::direct::simulate_with;
use crate::transport::memory::simulate_bus_with;
use can_protocol::ControllerState;

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// To the end, every step computed, not stopped.
    Ok,
    /// Some steps returned an error (their ticks had zero torque).
    StepErrors,
    /// The controller ended in SafeStop (or Fault).
    SafeStop,
    /// The plant left its physical bounds.
    Diverged,
    /// The drawn parameters make no valid scenario.
    Invalid,
    /// The simulation itself failed.
    Error,
}

impl Status {
    pub const ALL: [Status; 6] = [
        Status::Ok,
        Status::StepErrors,
        Status::SafeStop,
        Status::Diverged,
        Status::Invalid,
        Status::Error,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::StepErrors => "step-errors",
            Status::SafeStop => "safe-stop",
            Status::Diverged => "diverged",
            Status::Invalid => "invalid",
            Status::Error => "error",
        }
    }

    /// Whether the run went to its end, so that its numbers describe the whole duration.
    pub fn ran_to_the_end(self) -> bool {
        matches!(self, Status::Ok | Status::StepErrors | Status::SafeStop)
    }
}

/// The summary numbers in runs.csv, in column order (NaN where the run has none).
pub const METRICS: [&str; 8] = [
    "steady_rms_pos_err_m",
    "steady_rms_heading_err_rad",
    "chattering_index_n",
    "steady_yaw_ripple_radps",
    "max_pos_err_m",
    "settling_time_s",
    "frac_time_saturated",
    "max_abs_wheel_torque_nm",
];

fn metrics_of(s: &Summary) -> [f64; 8] {
    [
        s.steady_rms_pos_err_m,
        s.steady_rms_heading_err_rad,
        s.chattering_index,
        s.steady_yaw_ripple_radps,
        s.max_pos_err_m,
        s.settling_time_s.unwrap_or(f64::NAN),
        s.frac_time_saturated,
        s.max_abs_wheel_torque_nm,
    ]
}

/// One line of runs.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct RunRow {
    pub index: u64,
    pub sample: u64,
    pub controller: String,
    /// The drawn values, one per `vary` key, as written.
    pub values: Vec<String>,
    pub status: Status,
    /// The controller's last state (bus runs), or `-`.
    pub final_state: String,
    pub metrics: [f64; 8],
    /// Why it failed or stopped, or empty.
    pub cause: String,
}

/// runs.csv's header for these `vary` keys.
pub fn header(keys: &[String]) -> String {
    let mut cols = vec!["index".to_string(), "sample".into(), "controller".into()];
    cols.extend(keys.iter().cloned());
    cols.extend(["status".into(), "final_state".into()]);
    cols.extend(METRICS.iter().map(|m| m.to_string()));
    cols.push("cause".into());
    cols.join(",")
}

/// Runs run `i` of the plan (no files, summary only); `on_tick` counts its control ticks.
/// A scenario over `max_plant_steps` is refused as invalid. Never fails: a failure is a row.
pub fn run_one(plan: &Plan, i: u64, max_plant_steps: u64, on_tick: impl FnMut(u64)) -> RunRow {
    let (sample, kind) = plan.run_of(i);
    let values = plan.values_of(sample);
    let mut row = RunRow {
        index: i,
        sample,
        controller: kind.name().to_string(),
        values: match &values {
            Ok(v) => v.iter().map(show).collect(),
            Err(_) => vec![String::new(); plan.spec.vary.len()],
        },
        status: Status::Invalid,
        final_state: "-".into(),
        metrics: [f64::NAN; 8],
        cause: String::new(),
    };
    let sc = match plan.scenario_of(i) {
        Ok(sc) if sc.plant_steps() > max_plant_steps as f64 => {
            row.cause = format!(
                "{:.3e} plant steps: over the cap of {max_plant_steps} (--max-plant-steps)",
                sc.plant_steps()
            );
            return row;
        }
        Ok(sc) => sc,
        Err(e) => {
            row.cause = e.to_string();
            return row;
        }
    };
    let ran: Result<(Summary, Option<(ControllerState, String)>), ScenarioError> =
        match plan.spec.transport {
            SweepTransport::Direct => {
                simulate_with(&sc, &Keep::default(), on_tick).map(|r| (r.summary, None))
            }
            SweepTransport::InProcess => {
                simulate_bus_with(&sc, Pacing::Lockstep, &Keep::default(), on_tick).map(|r| {
                    let cause = r
                        .report
                        .stop_cause
                        .map_or(String::new(), |c| format!("{c:?}"));
                    (r.summary, Some((r.report.final_state, cause)))
                })
            }
        };
    let (summary, bus) = match ran {
        Ok(x) => x,
        Err(e) => {
            row.status = Status::Error;
            row.cause = e.to_string();
            return row;
        }
    };
    row.metrics = metrics_of(&summary);
    let stopped = bus
        .as_ref()
        .filter(|(state, _)| matches!(state, ControllerState::SafeStop | ControllerState::Fault));
    if let Some((state, _)) = &bus {
        row.final_state = state.name().to_string();
    }
    (row.status, row.cause) = if let Some(d) = &summary.diverged {
        (Status::Diverged, d.what.clone())
    } else if let Some((_, cause)) = stopped {
        (Status::SafeStop, cause.clone())
    } else if summary.step_errors > 0 {
        (
            Status::StepErrors,
            format!("{} steps refused", summary.step_errors),
        )
    } else {
        (Status::Ok, String::new())
    };
    row
}

impl RunRow {
    /// The line, without a newline: floats in shortest round-trip form, the cause quoted.
    pub fn line(&self) -> String {
        let mut floats = zmij::Buffer::new();
        let mut cells = vec![
            self.index.to_string(),
            self.sample.to_string(),
            self.controller.clone(),
        ];
        cells.extend(self.values.iter().cloned());
        cells.extend([self.status.name().to_string(), self.final_state.clone()]);
        cells.extend(self.metrics.iter().map(|x| floats.format(*x).to_string()));
        let cause = self.cause.replace(['\n', '\r'], " ").replace('"', "\"\"");
        cells.push(format!("\"{cause}\""));
        cells.join(",")
    }

    /// Reads a line of a runs.csv with `n_values` drawn values.
    pub fn parse(line: &str, n_values: usize) -> Result<Self, String> {
        let fixed = 3 + n_values + 2 + METRICS.len();
        let cells: Vec<&str> = line.splitn(fixed + 1, ',').collect();
        if cells.len() != fixed + 1 {
            return Err(format!("{} cells, expected {}", cells.len(), fixed + 1));
        }
        let num = |k: usize| -> Result<u64, String> {
            cells[k]
                .parse()
                .map_err(|e| format!("cell {k} `{}`: {e}", cells[k]))
        };
        let status_cell = cells[3 + n_values];
        let status = Status::ALL
            .into_iter()
            .find(|s| s.name() == status_cell)
            .ok_or_else(|| format!("status `{status_cell}` is not one of ok, safe-stop, ..."))?;
        let mut metrics = [0.0; 8];
        for (k, m) in metrics.iter_mut().enumerate() {
            let cell = cells[5 + n_values + k];
            *m = cell
                .parse()
                .map_err(|e| format!("{} `{cell}`: {e}", METRICS[k]))?;
        }
        let quoted = cells[fixed];
        let cause = quoted
            .strip_prefix('"')
            .and_then(|c| c.strip_suffix('"'))
            .ok_or_else(|| format!("cause `{quoted}` is not quoted"))?
            .replace("\"\"", "\"");
        Ok(Self {
            index: num(0)?,
            sample: num(1)?,
            controller: cells[2].to_string(),
            values: cells[3..3 + n_values]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            status,
            final_state: cells[4 + n_values].to_string(),
            metrics,
            cause,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_reads_back_as_its_row_whatever_the_cause_holds() {
        let row = RunRow {
            index: 12,
            sample: 6,
            controller: "vfo-ctm".into(),
            values: vec!["0.25".into(), "line".into()],
            status: Status::SafeStop,
            final_state: "SafeStop".into(),
            metrics: [0.001, f64::NAN, 3.5, 1e-7, 0.5, f64::NAN, 0.0, 150.0],
            cause: "a \"quoted\", comma-separated cause".into(),
        };
        let back = RunRow::parse(&row.line(), 2).unwrap();
        assert_eq!(back.line(), row.line());
        assert_eq!(back.cause, row.cause);
        assert!(back.metrics[1].is_nan() && back.metrics[3] == 1e-7);
        assert!(RunRow::parse(&row.line(), 3).is_err());
        assert!(RunRow::parse(&row.line().replace("safe-stop", "fine"), 2).is_err());
    }
}
