//! `hil-sim sweep`: a spec's sampled runs on every core, and `sweep merge` of shards.

use crate::{check_out, progress_bar, say};
use hil_sim::limits::{check_count, MAX_JOBS, MAX_PLANT_STEPS};
use hil_sim::output::Staging;
use std::path::{Path, PathBuf};

/// Many runs of sampled scenarios from a spec.
#[derive(clap::Args)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub merge: Option<SweepCommand>,
    /// The spec (TOML): base scenario, controllers, samples, seed and the sampled keys.
    #[arg(long, required = true)]
    pub spec: Option<PathBuf>,
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
    /// Worker threads, 1 to 256 [default: every core].
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only the runs whose index is I modulo N (`--shard $SLURM_ARRAY_TASK_ID/N`).
    #[arg(long)]
    pub shard: Option<hil_sim::sweep::Shard>,
    /// Refuse a run of more plant steps than this (the run is a row with that cause).
    #[arg(long, allow_negative_numbers = true, default_value_t = MAX_PLANT_STEPS)]
    pub max_plant_steps: u64,
    /// Skip the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
}

#[derive(clap::Subcommand)]
pub enum SweepCommand {
    /// Joins shards' folders into one sweep (the same runs.csv as an unsharded run).
    Merge {
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        /// Skip the PNG plots.
        #[arg(long)]
        no_plots: bool,
    },
}

/// `hil-sim sweep` and `hil-sim sweep merge`.
pub fn sweep(args: SweepArgs) -> Result<(), Box<dyn std::error::Error>> {
    let SweepArgs {
        merge,
        spec,
        out,
        jobs,
        shard,
        max_plant_steps,
        no_plots,
    } = args;
    if let Some(SweepCommand::Merge {
        dirs,
        out,
        no_plots,
    }) = merge
    {
        check_out(&out, "sweep")?;
        let dirs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
        let (info, rows) = hil_sim::sweep::merge(&dirs, &out)?;
        write_sweep(&out, &info, &rows, !no_plots)?;
        return Ok(());
    }
    let spec = spec.ok_or("--spec FILE is required")?;
    let plan = hil_sim::sweep::spec::Plan::read(&spec)?;
    check_out(&out, "sweep")?;
    let indices = hil_sim::sweep::indices(&plan, shard);
    if let (Some(s), true) = (shard, indices.is_empty()) {
        // an empty selection is an error, not an empty runs.csv
        return Err(format!(
            "--shard {}/{} selects none of the spec's {} runs (shard I takes runs I, I + N, ...): use at most {} shards",
            s.index,
            s.count,
            plan.runs(),
            plan.runs()
        )
        .into());
    }
    let jobs = match jobs {
        Some(0) => return Err("--jobs 0: at least one worker thread".into()),
        Some(n) => {
            check_count("--jobs", n as u64, MAX_JOBS as u64)?;
            n
        }
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let what = match shard {
        Some(s) => format!("shard {}/{} of {} runs", s.index, s.count, plan.runs()),
        None => format!("{} runs", plan.runs()),
    };
    let bar = progress_bar(indices.len() as u64, &what);
    let rows = hil_sim::sweep::run_all(&plan, &indices, jobs, max_plant_steps, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let info = hil_sim::sweep::SweepInfo {
        spec: plan.text.clone(),
        shard,
        runs_total: plan.runs(),
        runs_here: rows.len() as u64,
        keys: plan.spec.vary.iter().map(|v| v.key.clone()).collect(),
        options: hil_sim::sweep::RunOptions { max_plant_steps },
    };
    write_sweep(&out, &info, &rows, !no_plots)?;
    Ok(())
}

/// Writes a sweep's folder, all or nothing, and prints its summary.
fn write_sweep(
    out: &Path,
    info: &hil_sim::sweep::SweepInfo,
    rows: &[hil_sim::sweep::runs::RunRow],
    plots: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let staging = Staging::new(out)?;
    let md = hil_sim::sweep::write(&staging, info, rows, plots)?;
    staging.commit(&hil_sim::sweep::SWEEP_FILES)?;
    let failed = rows.iter().filter(|r| !r.status.ran_to_the_end()).count();
    say(&format!(
        "{md}{failed} of {} runs did not run to their end (runs.csv has each cause)\nwrote {}",
        rows.len(),
        out.display()
    ))?;
    Ok(())
}
