//! An interrupted command leaves nothing behind (issue 36, class 6): every command that
//! stages outputs or temporary files (`run` with and without `--mcap`, `sweep`, `sweep
//! merge`, `table`, `bench`), sent SIGINT or SIGTERM at 0.2 s and at 2 s, exits with 128 + the
//! signal, and the folder it ran in (its `--out`'s parent and its TMPDIR) holds exactly what
//! it held before: no staging folder, no temporary folder, no `--out` it created.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_hil-sim");

/// Rows of the shard that `sweep merge` joins: enough to take it past 2 s here (300k took
/// 1.7 s).
const MERGE_ROWS: u64 = 600_000;

/// Each command, long enough to be running at 2 s (`D` is the case's folder).
const COMMANDS: &[(&str, &[&str])] = &[
    ("run", &["run", "--duration", "3600", "--out", "D/out"]),
    (
        "run --mcap",
        &["run", "--duration", "3600", "--mcap", "--out", "D/out"],
    ),
    (
        "sweep",
        &["sweep", "--spec", "D/spec.toml", "--out", "D/out"],
    ),
    (
        "sweep merge",
        &["sweep", "merge", "D/shard", "--out", "D/out"],
    ),
    ("table", &["table", "--out", "D/out"]),
    ("bench", &["bench", "--repeat", "50"]),
];

/// Every path under `dir`, relative.
fn tree(dir: &Path) -> BTreeSet<String> {
    let mut all = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            all.insert(p.strip_prefix(dir).unwrap().display().to_string());
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    all
}

/// The inputs: a sweep spec of many short runs and a shard of [`MERGE_ROWS`] runs.
fn inputs(dir: &Path) {
    std::fs::write(
        dir.join("spec.toml"),
        "preset = \"line\"\ncontrollers = [\"vfo-eso\", \"vfo-ctm\"]\nsamples = 100000\nseed = 1\n[set]\nduration_s = 5.0\n",
    )
    .unwrap();
    let shard = dir.join("shard");
    std::fs::create_dir(&shard).unwrap();
    let json = format!(
        r#"{{"spec": "samples", "shard": null, "runs_total": {MERGE_ROWS}, "runs_here": {MERGE_ROWS}, "keys": [], "options": {{"max_plant_steps": 1}}}}"#
    );
    std::fs::write(shard.join("sweep.json"), json).unwrap();
    let mut csv = String::from("index,sample,controller,status,final_state,steady_rms_pos_err_m,steady_rms_heading_err_rad,chattering_index_n,steady_yaw_ripple_radps,max_pos_err_m,settling_time_s,frac_time_saturated,max_abs_wheel_torque_nm,cause\n");
    for i in 0..MERGE_ROWS {
        let e = (i % 97) as f64 * 1e-4;
        csv += &format!("{i},{i},vfo-eso,ok,-,{e},0.01,4.2,0.02,0.5,1.5,0.0,88.2,\"\"\n");
    }
    std::fs::write(shard.join("runs.csv"), csv).unwrap();
}

/// Starts `args`, sends `signal` after `after`, and gives the exit status.
fn interrupt(
    args: &[String],
    tmp: &Path,
    signal: i32,
    after: Duration,
) -> std::process::ExitStatus {
    let mut child = Command::new(BIN)
        .args(args)
        .env("TMPDIR", tmp)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(after);
    // SAFETY: kill(2) on our own child's pid, not yet reaped.
    assert_eq!(unsafe { libc::kill(child.id() as i32, signal) }, 0);
    child.wait().unwrap()
}

#[test]
fn sigint_and_sigterm_at_0_2_s_and_2_s_leave_no_staging_temporary_or_created_folder() {
    use std::os::unix::process::ExitStatusExt;
    let input = tempfile::tempdir().unwrap();
    inputs(input.path());
    for (signal, name) in [(libc::SIGINT, "SIGINT"), (libc::SIGTERM, "SIGTERM")] {
        for after in [Duration::from_millis(200), Duration::from_secs(2)] {
            // the commands of one signal and one delay at once: each finds the others
            // sharing the cores, as on a busy machine
            let cases: Vec<_> = COMMANDS
                .iter()
                .map(|(what, args)| {
                    let dir = tempfile::tempdir().unwrap();
                    let tmp = dir.path().join("tmp");
                    std::fs::create_dir(&tmp).unwrap();
                    let d = dir.path().display().to_string();
                    let i = input.path().display().to_string();
                    let args: Vec<String> = args
                        .iter()
                        .map(|a| {
                            let a = a.replace("D/out", &format!("{d}/out"));
                            a.replace("D/", &format!("{i}/"))
                        })
                        .collect();
                    let before = (tree(dir.path()), tree(input.path()));
                    (what, args, dir, tmp, before)
                })
                .collect();
            let statuses: Vec<_> = std::thread::scope(|s| {
                let handles: Vec<_> = cases
                    .iter()
                    .map(|(_, args, _, tmp, _)| {
                        s.spawn(move || interrupt(args, tmp, signal, after))
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().unwrap()).collect()
            });
            for ((what, _, dir, _, before), status) in cases.iter().zip(statuses) {
                let case = format!("{what}, {name} at {after:?}");
                // interrupted, not finished: 128 + the signal from the handler, or the
                // signal itself if it came before the handler was installed
                assert!(
                    status.code() == Some(128 + signal) || status.signal() == Some(signal),
                    "{case}: {status}"
                );
                let after_tree = (tree(dir.path()), tree(input.path()));
                assert_eq!(after_tree, *before, "{case}: left files behind");
            }
        }
    }
}
