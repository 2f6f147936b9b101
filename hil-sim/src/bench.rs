//! The simulator's benchmark (`hil-sim bench`): the main job's simulated seconds per wall
//! second, three ways, on one thread.

use crate::record::Keep;
use crate::report::Pacing;
use crate::scenario::Scenario;
use crate::transport::direct::simulate_with;
use crate::transport::memory::simulate_bus_with;

/// The benchmark's three modes of the main job, median simulated seconds per wall second,
/// each against its target (issue 15: 200x with full logs, 500x in sweep mode).
pub fn bench(repeat: u32) -> Result<String, Box<dyn std::error::Error>> {
    let mut sc = Scenario::preset("paper-circle")?;
    sc.perturbation = 0.875;
    let simulated = sc.duration_s;
    type Run<'a> = &'a dyn Fn(&Keep) -> Result<(), crate::scenario::ScenarioError>;
    let bus = |k: &Keep| simulate_bus_with(&sc, Pacing::Lockstep, k, |_| {}).map(|_| ());
    let direct = |k: &Keep| simulate_with(&sc, k, |_| {}).map(|_| ());
    let modes: [(&str, bool, Run, f64); 3] = [
        (
            "in-process, full logs (log.csv, bus.log)",
            true,
            &bus,
            200.0,
        ),
        ("in-process, summary only (sweep mode)", false, &bus, 500.0),
        ("direct, summary only (sweep mode)", false, &direct, 500.0),
    ];
    let mut text = format!(
        "main job: paper-circle, vfo-pid-smc, p = 0.875, {simulated} s simulated; median of {repeat}, one thread, on {}\n",
        machine()
    );
    for (name, logs, run, target) in modes {
        let mut walls = vec![];
        for k in 0..repeat {
            // each run logs into a new empty folder, removed after its timing: what is timed
            // is the run, not the removal of an earlier run's 31 MB
            let dir = logs.then(|| bench_dir(k)).transpose()?;
            let keep = Keep {
                dir: dir.as_ref().map(|d| d.path().to_path_buf()),
                ..Keep::default()
            };
            let t0 = std::time::Instant::now();
            run(&keep)?;
            walls.push(t0.elapsed().as_secs_f64());
            drop(dir);
        }
        walls.sort_by(f64::total_cmp);
        let wall = walls[walls.len() / 2];
        let ratio = simulated / wall;
        // the spread says how much of the margin this machine's hour takes
        let (slowest, fastest) = (simulated / walls[walls.len() - 1], simulated / walls[0]);
        let met = if ratio >= target { "met" } else { "NOT met" };
        text += &format!(
            "{name}: {wall:.3} s wall, {ratio:.0}x real time, {slowest:.0}-{fastest:.0}x over the {repeat} runs (target {target}x: {met})\n"
        );
    }
    Ok(text.trim_end().to_string())
}

/// The CPU the benchmark ran on and the cores it saw, as /proc/cpuinfo names it: ratios
/// from two machines (or two hours of one shared machine) differ by up to half.
fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find_map(|l| l.strip_prefix("model name")?.split_once(':'))
                .map(|(_, name)| name.trim().to_string())
        })
        .unwrap_or_else(|| "an unnamed CPU".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{cpu}, {cores} cores")
}

/// A new empty folder for the log files of the benchmark's `k`-th run, removed when dropped.
fn bench_dir(k: u32) -> Result<crate::interrupt::TempFolder, String> {
    let dir = std::env::temp_dir().join(format!("hil-sim-bench-{}-{k}", std::process::id()));
    crate::interrupt::TempFolder::new(dir)
}
