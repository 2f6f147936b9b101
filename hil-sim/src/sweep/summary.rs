//! A sweep's summary, per controller: how its runs ended, and quantiles of the steady errors,
//! the chattering and the yaw ripple over the runs that went to their end.

use super::runs::{RunRow, Status, METRICS};
use serde::Serialize;
use std::collections::BTreeMap;

/// The metrics summarised, by their runs.csv column.
pub const SUMMARISED: [&str; 4] = [
    "steady_rms_pos_err_m",
    "steady_rms_heading_err_rad",
    "chattering_index_n",
    "steady_yaw_ripple_radps",
];

/// The quantiles given, as fractions.
pub const QUANTILES: [(&str, f64); 4] = [("p50", 0.5), ("p90", 0.9), ("p99", 0.99), ("max", 1.0)];

/// One controller's share of the sweep.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ControllerSummary {
    pub controller: String,
    pub runs: u64,
    /// Runs per status (`ok`, `safe-stop`, ...).
    pub status: BTreeMap<&'static str, u64>,
    /// Share of runs whose position error settled under 5 cm (and stayed).
    pub settled_share: f64,
    /// Share of runs that ended in SafeStop or Fault.
    pub safe_stop_share: f64,
    /// Per metric, its quantiles over the runs that went to their end with a value (NaN, in
    /// JSON null, when none did).
    pub quantiles: BTreeMap<&'static str, BTreeMap<&'static str, f64>>,
}

/// The q-quantile of sorted values, linear between order statistics (type 7); NaN when empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        n => {
            let at = q * (n - 1) as f64;
            let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
            sorted[lo] + (at - lo as f64) * (sorted[hi] - sorted[lo])
        }
    }
}

/// Per controller, in the order they first appear.
pub fn summarise(rows: &[RunRow]) -> Vec<ControllerSummary> {
    let mut order: Vec<&str> = vec![];
    for r in rows {
        if !order.contains(&r.controller.as_str()) {
            order.push(&r.controller);
        }
    }
    let col = |name: &str| METRICS.iter().position(|m| *m == name).unwrap_or(0);
    order
        .into_iter()
        .map(|c| {
            let mine: Vec<&RunRow> = rows.iter().filter(|r| r.controller == c).collect();
            let n = mine.len() as u64;
            let count = |f: &dyn Fn(&RunRow) -> bool| mine.iter().filter(|r| f(r)).count() as u64;
            let status = Status::ALL
                .into_iter()
                .map(|s| (s.name(), count(&|r| r.status == s)))
                .collect();
            let settled = count(&|r| r.metrics[col("settling_time_s")].is_finite());
            let stopped = count(&|r| r.status == Status::SafeStop);
            let quantiles = SUMMARISED
                .into_iter()
                .map(|m| {
                    let mut xs: Vec<f64> = mine
                        .iter()
                        .filter(|r| r.status.ran_to_the_end())
                        .map(|r| r.metrics[col(m)])
                        .filter(|x| x.is_finite())
                        .collect();
                    xs.sort_by(f64::total_cmp);
                    (
                        m,
                        QUANTILES
                            .into_iter()
                            .map(|(name, q)| (name, quantile(&xs, q)))
                            .collect(),
                    )
                })
                .collect();
            ControllerSummary {
                controller: c.to_string(),
                runs: n,
                status,
                settled_share: settled as f64 / n as f64,
                safe_stop_share: stopped as f64 / n as f64,
                quantiles,
            }
        })
        .collect()
}

/// The summary as Markdown: how the runs ended, then a table of quantiles per metric.
pub fn markdown(s: &[ControllerSummary]) -> String {
    let mut md = String::from(
        "| controller | runs | ok | settled | safe stop | step errors | diverged | invalid | error |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in s {
        let st = |k: &str| c.status.get(k).copied().unwrap_or(0);
        md += &format!(
            "| {} | {} | {} | {:.1} % | {:.1} % | {} | {} | {} | {} |\n",
            c.controller,
            c.runs,
            st("ok"),
            100.0 * c.settled_share,
            100.0 * c.safe_stop_share,
            st("step-errors"),
            st("diverged"),
            st("invalid"),
            st("error"),
        );
    }
    md += "\nQuantiles over the runs that went to their end:\n\n| controller | metric | p50 | p90 | p99 | max |\n|---|---|---|---|---|---|\n";
    for c in s {
        for m in SUMMARISED {
            let q = &c.quantiles[m];
            md += &format!(
                "| {} | {m} | {:.4} | {:.4} | {:.4} | {:.4} |\n",
                c.controller, q["p50"], q["p90"], q["p99"], q["max"]
            );
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let xs = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&xs, 0.5), 3.0);
        assert_eq!(quantile(&xs, 0.9), 4.6);
        assert_eq!(quantile(&xs, 1.0), 5.0);
        assert_eq!(quantile(&[7.0], 0.99), 7.0);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn failed_runs_count_in_the_shares_but_not_in_the_quantiles() {
        let row = |status, err: f64, settle: f64| RunRow {
            index: 0,
            sample: 0,
            controller: "vfo-ctm".into(),
            values: vec![],
            status,
            final_state: "-".into(),
            metrics: [err, 0.0, 0.0, 0.0, 0.0, settle, 0.0, 0.0],
            cause: String::new(),
        };
        let rows = [
            row(Status::Ok, 0.001, 1.0),
            row(Status::Ok, 0.003, 2.0),
            row(Status::SafeStop, f64::NAN, f64::NAN),
            row(Status::Diverged, 9.0, f64::NAN),
        ];
        let s = &summarise(&rows)[0];
        assert_eq!((s.runs, s.status["ok"], s.status["diverged"]), (4, 2, 1));
        assert_eq!((s.settled_share, s.safe_stop_share), (0.5, 0.25));
        assert_eq!(s.quantiles["steady_rms_pos_err_m"]["max"], 0.003);
    }
}
