//! The caps on a command's input and work, each checked before the memory or the threads it
//! bounds are taken: a file's size before it is read, a sweep's run count before a run or a
//! grid point exists, a thread count before a thread starts. `hil-sim`'s bad-input test
//! gives each one a value over it under a 1 GB address-space limit.

use std::io::Read;
use std::path::Path;

/// A file a user writes by hand (a scenario, a sweep spec, a route): a few kB in practice.
/// A larger one is refused before it is parsed (issue 16: a 48 MB scenario took 2.4 GB to
/// report an unknown key).
pub const MAX_INPUT_BYTES: u64 = 1 << 20;

/// Most plant steps one command runs unless told otherwise (`--max-plant-steps`): 11 hours
/// simulated at 1 kHz and the default one step per tick (an hour is 3.6e6).
pub const MAX_PLANT_STEPS: u64 = 40_000_000;

/// A sweep: samples x grid points x controllers. Every run's row is held until runs.csv is
/// written (about 300 bytes each): a million runs is 300 MB.
pub const MAX_RUNS: u64 = 1_000_000;

/// A shard's runs.csv that `sweep merge` reads: [`MAX_RUNS`] rows of at most 512 bytes.
pub const MAX_RUNS_CSV_BYTES: u64 = MAX_RUNS * 512;

/// A shard's sweep.json: the spec's text (at most [`MAX_INPUT_BYTES`]) escaped as a JSON
/// string, which can double it, and a few fields.
pub const MAX_SWEEP_JSON_BYTES: u64 = 3 * MAX_INPUT_BYTES;

/// A sweep's worker threads (`--jobs`): past the cores, more threads only share them.
pub const MAX_JOBS: usize = 256;

/// `bench --repeat`: each repeat is three runs of the 40 s main job.
pub const MAX_REPEAT: u32 = 100;

/// Reads `path` as text if it holds at most `cap` bytes; `what` names it in the error. The
/// size is checked before a byte is read, and again while reading (a file that grows).
pub fn read_text(path: &Path, what: &str, cap: u64) -> Result<String, String> {
    let shown = path.display();
    let cannot = |e: std::io::Error| format!("cannot read {what} {shown}: {e}");
    let too_big = || format!("{what} {shown}: larger than its cap of {cap} bytes");
    let file = std::fs::File::open(path).map_err(cannot)?;
    if file.metadata().map_err(cannot)?.len() > cap {
        return Err(too_big());
    }
    let mut text = String::new();
    file.take(cap + 1)
        .read_to_string(&mut text)
        .map_err(cannot)?;
    if text.len() as u64 > cap {
        return Err(too_big());
    }
    Ok(text)
}

/// Values a sweep's `choice` or `grid` may list.
pub const MAX_VALUES: usize = 10_000;

/// Scenario files of one fault table (`hil-sim faults --scenarios`).
pub const MAX_SCENARIO_FILES: usize = 1000;

/// Wall-clock seconds `hil-sim drive` serves (an hour).
pub const MAX_SERVE_S: f64 = 3600.0;

/// Refuses `value` of the count `what` over `cap`, naming the flag or key.
pub fn check_count(what: &str, value: u64, cap: u64) -> Result<(), String> {
    if value > cap {
        return Err(format!("{what} {value}: over the cap of {cap}"));
    }
    Ok(())
}
