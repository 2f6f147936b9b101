//! `hil-sim sweep`: many runs of perturbed scenarios from a spec ([`spec`]), on every core
//! (rayon), or one shard of them per task of a cluster's job array; then `sweep merge` of the
//! shards' folders. Each run is a line of runs.csv ([`runs`]); the summary ([`summary`]) and
//! the plots ([`plots`]) are computed from those lines, so a merged sweep and an unsharded one
//! give the same files.

pub mod plots;
pub mod runs;
pub mod spec;
pub mod summary;

use crate::limits::{read_text, MAX_RUNS, MAX_RUNS_CSV_BYTES, MAX_SWEEP_JSON_BYTES};
use crate::output::Staging;
use crate::scenario::ScenarioError;
use rayon::prelude::*;
use runs::{header, run_one, RunRow};
use serde::{Deserialize, Serialize};
use spec::Plan;
use std::path::Path;

/// The files a sweep folder has; an earlier sweep's plots of other keys are removed.
pub const SWEEP_FILES: [&str; 6] = [
    "runs.csv",
    "sweep.json",
    "summary.md",
    "summary.json",
    "cdf.png",
    "error-vs-*.png",
];

/// Which share of the runs this process runs: those whose index is `index` modulo `count`
/// (interleaved, so that every shard gets a like mix of the grid).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl std::str::FromStr for Shard {
    type Err = String;

    /// `I/N` with 0 <= I < N (Slurm's `$SLURM_ARRAY_TASK_ID/N`, Kubernetes'
    /// `$JOB_COMPLETION_INDEX/N`).
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("--shard {s}: expected I/N with 0 <= I < N, as in 3/8");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (i.parse().map_err(|_| bad())?, n.parse().map_err(|_| bad())?);
        if index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

/// What a sweep folder says about itself, for `sweep merge`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepInfo {
    /// The spec's text.
    pub spec: String,
    /// This folder's shard, or none for all the runs.
    pub shard: Option<Shard>,
    /// Runs of the whole sweep.
    pub runs_total: u64,
    /// Runs in this folder's runs.csv.
    pub runs_here: u64,
    /// The sampled keys, as runs.csv's columns after `controller`.
    pub keys: Vec<String>,
    /// The command-line options that change a run's row, as given: shards run with other
    /// values do not merge into a sweep that one command could give.
    pub options: RunOptions,
}

/// The `hil-sim sweep` options that change results (the others: where it writes, how many
/// threads, which shard, the plots).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunOptions {
    /// `--max-plant-steps`: a run over it is a row with that cause.
    pub max_plant_steps: u64,
}

/// The indices of the runs of `shard` (all without one).
pub fn indices(plan: &Plan, shard: Option<Shard>) -> Vec<u64> {
    let s = shard.unwrap_or(Shard { index: 0, count: 1 });
    (s.index..plan.runs()).step_by(s.count as usize).collect()
}

/// Runs `indices` of the plan on `jobs` threads, in index order; `done` is called once per
/// finished run.
pub fn run_all(
    plan: &Plan,
    indices: &[u64],
    jobs: usize,
    max_plant_steps: u64,
    done: &(dyn Fn() + Sync),
) -> Result<Vec<RunRow>, ScenarioError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| ScenarioError(format!("cannot start {jobs} worker threads: {e}")))?;
    Ok(pool.install(|| {
        indices
            .par_iter()
            .map(|&i| {
                let row = run_one(plan, i, max_plant_steps, |_| {});
                done();
                row
            })
            .collect()
    }))
}

/// The folder's files: runs.csv, sweep.json, summary.md and summary.json, and the plots
/// (`plots`), into the staging folder; gives summary.md's text.
pub fn write(
    staging: &Staging,
    info: &SweepInfo,
    rows: &[RunRow],
    plots: bool,
) -> Result<String, Box<dyn std::error::Error>> {
    let mut csv = header(&info.keys) + "\n";
    for r in rows {
        csv += &r.line();
        csv.push('\n');
    }
    staging.write("runs.csv", csv)?;
    staging.write("sweep.json", serde_json::to_string_pretty(info)? + "\n")?;
    let per_controller = summary::summarise(rows);
    let md = summary::markdown(&per_controller);
    staging.write("summary.md", &md)?;
    let json = serde_json::json!({ "runs": rows.len(), "controllers": per_controller });
    staging.write("summary.json", serde_json::to_string_pretty(&json)? + "\n")?;
    if plots {
        plots::plot_sweep(staging.dir(), &info.keys, rows)?;
    }
    Ok(md)
}

/// Reads a sweep folder's sweep.json and runs.csv.
pub fn read(dir: &Path) -> Result<(SweepInfo, Vec<RunRow>), String> {
    let path = dir.join("sweep.json");
    let text = read_text(&path, "the shard's", MAX_SWEEP_JSON_BYTES)?;
    let info: SweepInfo =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    if !(info.runs_here <= info.runs_total && info.runs_total <= MAX_RUNS) {
        return Err(format!(
            "{}: {} runs here of {} in all; a sweep has at most {MAX_RUNS}",
            path.display(),
            info.runs_here,
            info.runs_total
        ));
    }
    let path = dir.join("runs.csv");
    let csv = read_text(&path, "the shard's", MAX_RUNS_CSV_BYTES)?;
    let mut lines = csv.lines();
    let want = header(&info.keys);
    if lines.next() != Some(want.as_str()) {
        return Err(format!(
            "{}: its header is not `{want}` (sweep.json's keys)",
            path.display()
        ));
    }
    let rows = lines
        .enumerate()
        .map(|(k, l)| {
            RunRow::parse(l, info.keys.len())
                .map_err(|e| format!("{} line {}: {e}", path.display(), k + 2))
        })
        .collect::<Result<Vec<_>, _>>()?;
    if rows.len() as u64 != info.runs_here {
        return Err(format!(
            "{}: {} runs, sweep.json says {}",
            path.display(),
            rows.len(),
            info.runs_here
        ));
    }
    Ok((info, rows))
}

/// The shards' folders as one sweep: the same spec and options in each, every run exactly
/// once, into an `out` that is none of them.
pub fn merge(dirs: &[&Path], out: &Path) -> Result<(SweepInfo, Vec<RunRow>), String> {
    if let Ok(o) = out.canonicalize() {
        if let Some(d) = dirs.iter().find(|d| d.canonicalize().is_ok_and(|d| d == o)) {
            return Err(format!(
                "--out {}: it is the input {}; the merge writes a new folder",
                out.display(),
                d.display()
            ));
        }
    }
    let mut all: Vec<RunRow> = vec![];
    let mut first: Option<SweepInfo> = None;
    for dir in dirs {
        let (info, rows) = read(dir)?;
        if let Some(f) = &first {
            if info.spec != f.spec || info.runs_total != f.runs_total || info.keys != f.keys {
                return Err(format!(
                    "{}: another sweep's shard (its spec differs from {}'s)",
                    dir.display(),
                    dirs[0].display()
                ));
            }
            if info.options != f.options {
                return Err(format!(
                    "{}: run with {:?}, {} with {:?}; one sweep has one value of each",
                    dir.display(),
                    info.options,
                    dirs[0].display(),
                    f.options
                ));
            }
        }
        let total = first.get_or_insert(info).runs_total;
        if (all.len() + rows.len()) as u64 > total {
            return Err(format!(
                "{}: with it the folders hold more than the sweep's {total} runs, so a run is in two of the folders (a shard given twice?)",
                dir.display()
            ));
        }
        all.extend(rows);
    }
    let Some(mut info) = first else {
        return Err("sweep merge: no folder given".into());
    };
    all.sort_by_key(|r| r.index);
    if let Some(w) = all.windows(2).find(|w| w[0].index == w[1].index) {
        return Err(format!(
            "run {} is in two of the folders (a shard given twice?)",
            w[0].index
        ));
    }
    let missing: Vec<u64> = (0..info.runs_total)
        .filter(|i| all.binary_search_by_key(i, |r| r.index).is_err())
        .take(5)
        .collect();
    if !missing.is_empty() || all.len() as u64 != info.runs_total {
        return Err(format!(
            "the folders hold {} of the sweep's {} runs (missing {:?}...): a shard is missing",
            all.len(),
            info.runs_total,
            missing
        ));
    }
    info.shard = None;
    info.runs_here = all.len() as u64;
    Ok((info, all))
}
