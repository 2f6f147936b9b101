//! Work is bounded before it is spent (issue 36, class 1): every cap on a command's input and
//! work refuses a value over it before the memory or the threads it bounds are taken. Each
//! case runs under a 1 GB address-space limit and must exit 1 naming the flag or key and the
//! cap, with a peak RSS under 100 MB and under 1 s of CPU (wait4's accounting of the child, not
//! the wall clock of a shared machine). Every cap that `hil-sim/src/limits.rs` declares must
//! have a case.

use std::path::Path;
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_hil-sim");

/// The address space a refused input runs in.
const ADDRESS_SPACE: u64 = 1 << 30;
/// Its peak resident memory, bytes, and CPU time, seconds.
const PEAK_RSS: u64 = 100_000_000;
const CPU_S: f64 = 1.0;

/// A case: the cap it crosses (a constant's name), the command line (`D` is the case's
/// folder, holding the files `setup` wrote), and what the message must say.
struct Case {
    cap: &'static str,
    args: &'static [&'static str],
    setup: fn(&Path),
    needle: &'static str,
}

/// A valid sweep spec with `extra` appended.
fn spec(dir: &Path, extra: &str) {
    let text = format!(
        "preset = \"line\"\ncontrollers = [\"vfo-eso\"]\nsamples = 2\nseed = 1\n[set]\nduration_s = 1.0\n{extra}"
    );
    std::fs::write(dir.join("spec.toml"), text).unwrap();
}

/// `n` grid keys of 10 values each, every one a real scenario key.
fn grid(dir: &Path, n: usize) {
    let keys = [
        "perturbation",
        "initial.x_m",
        "initial.y_m",
        "initial.theta_rad",
        "noise.position_m",
        "noise.theta_rad",
        "vehicle.mu_x",
        "vehicle.mu_y",
    ];
    let mut extra = String::new();
    for k in 0..n {
        let values: Vec<String> = (0..10).map(|v| format!("{}", 0.01 * v as f64)).collect();
        extra += &format!(
            "[[vary]]\nkey = \"{}{}\"\ngrid = [{}]\n",
            keys[k % keys.len()],
            if k < keys.len() {
                String::new()
            } else {
                format!("_{k}")
            },
            values.join(", ")
        );
    }
    spec(dir, &extra);
}

/// A file of 2 MiB of TOML comments (valid, only too big), without writing its bytes.
fn sparse(path: &Path, bytes: u64) {
    let f = std::fs::File::create(path).unwrap();
    f.set_len(bytes).unwrap();
}

fn padded(path: &Path) {
    std::fs::write(path, "# padding\n".repeat(210_000)).unwrap();
}

/// A sweep folder whose sweep.json is `json` (runs.csv a header only).
fn shard(dir: &Path, json: &str) {
    let s = dir.join("shard");
    std::fs::create_dir_all(&s).unwrap();
    std::fs::write(s.join("sweep.json"), json).unwrap();
    std::fs::write(s.join("runs.csv"), "index\n").unwrap();
}

#[rustfmt::skip]
const CASES: &[Case] = &[
    Case { cap: "MAX_INPUT_BYTES", args: &["run", "--scenario", "D/big.toml", "--out", "D/out"],
           setup: |d| padded(&d.join("big.toml")), needle: "big.toml: larger than its cap of 1048576 bytes" },
    Case { cap: "MAX_INPUT_BYTES", args: &["sweep", "--spec", "D/big.toml", "--out", "D/out"],
           setup: |d| padded(&d.join("big.toml")), needle: "the spec D/big.toml: larger than its cap of 1048576" },
    Case { cap: "MAX_INPUT_BYTES", args: &["sweep", "--spec", "D/spec.toml", "--out", "D/out"],
           setup: |d| { padded(&d.join("big.toml")); std::fs::write(d.join("spec.toml"),
               "scenario = \"big.toml\"\ncontrollers = [\"vfo-eso\"]\nsamples = 1\nseed = 1\n").unwrap() },
           needle: "scenario = big.toml: the scenario" },
    Case { cap: "MAX_INPUT_BYTES", args: &["faults", "--scenarios", "D/faults", "--out", "D/out"],
           setup: |d| { std::fs::create_dir(d.join("faults")).unwrap(); sparse(&d.join("faults/big.toml"), 1 << 40) },
           needle: "big.toml: larger than its cap" },
    Case { cap: "route_planner::waypoints::MAX_FILE_BYTES", args: &["run", "--route", "D/big.toml", "--out", "D/out"],
           setup: |d| sparse(&d.join("big.toml"), 1 << 40), needle: "larger than its cap of 1048576 bytes" },
    Case { cap: "MAX_RUNS", args: &["sweep", "--spec", "D/spec.toml", "--out", "D/out"],
           setup: |d| grid(d, 8), needle: "gives 200000000 runs (100000000 grid points x 1 controllers): must be 1 to 1000000" },
    Case { cap: "MAX_RUNS", args: &["sweep", "--spec", "D/spec.toml", "--out", "D/out"],
           setup: |d| grid(d, 20), needle: "gives over 2^64 runs (over 2^64 grid points" },
    Case { cap: "MAX_RUNS", args: &["sweep", "--spec", "D/spec.toml", "--out", "D/out"],
           setup: |d| std::fs::write(d.join("spec.toml"),
               "preset = \"line\"\ncontrollers = [\"vfo-eso\", \"vfo-sta\", \"vfo-ctm\"]\nsamples = 9000000000000000000\nseed = 1\n").unwrap(),
           needle: "gives over 2^64 runs (1 grid points x 3 controllers)" },
    Case { cap: "MAX_RUNS", args: &["sweep", "merge", "D/shard", "--out", "D/out"],
           setup: |d| shard(d, r#"{"spec": "", "shard": null, "runs_total": 1000000000000, "runs_here": 0, "keys": [], "options": {"max_plant_steps": 1}}"#),
           needle: "0 runs here of 1000000000000 in all; a sweep has at most 1000000" },
    Case { cap: "MAX_VALUES", args: &["sweep", "--spec", "D/spec.toml", "--out", "D/out"],
           setup: |d| spec(d, &format!("[[vary]]\nkey = \"perturbation\"\nchoice = [{}]\n",
               (0..10_001).map(|v| v.to_string()).collect::<Vec<_>>().join(","))),
           needle: "vary `perturbation`: choice has 10001 values, over the cap of 10000" },
    Case { cap: "MAX_JOBS", args: &["sweep", "--spec", "D/spec.toml", "--jobs", "100000", "--out", "D/out"],
           setup: |d| spec(d, ""), needle: "--jobs 100000: over the cap of 256" },
    Case { cap: "MAX_REPEAT", args: &["bench", "--repeat", "4000000000"],
           setup: |_| {}, needle: "--repeat 4000000000: over the cap of 100" },
    Case { cap: "MAX_RUNS_CSV_BYTES", args: &["sweep", "merge", "D/shard", "--out", "D/out"],
           setup: |d| { shard(d, r#"{"spec": "", "shard": null, "runs_total": 1, "runs_here": 1, "keys": [], "options": {"max_plant_steps": 1}}"#);
               sparse(&d.join("shard/runs.csv"), 1 << 40) },
           needle: "runs.csv: larger than its cap of 512000000 bytes" },
    Case { cap: "MAX_SWEEP_JSON_BYTES", args: &["sweep", "merge", "D/shard", "--out", "D/out"],
           setup: |d| { shard(d, ""); sparse(&d.join("shard/sweep.json"), 1 << 40) },
           needle: "sweep.json: larger than its cap of 3145728 bytes" },
    Case { cap: "MAX_PLANT_STEPS", args: &["run", "--duration", "86400", "--out", "D/out"],
           setup: |_| {}, needle: "over the cap of 4e7; raise it with --max-plant-steps 86405000" },
    Case { cap: "MAX_PLANT_STEPS", args: &["table", "--duration", "86400", "--out", "D/out"],
           setup: |_| {}, needle: "over the cap of 4e7" },
    Case { cap: "MAX_PLANT_STEPS", args: &["faults", "--scenarios", "D/faults", "--out", "D/out"],
           setup: |d| { std::fs::create_dir(d.join("faults")).unwrap();
               std::fs::write(d.join("faults/long.toml"), "duration_s = 86400\n").unwrap() },
           needle: "over the cap of 4e7" },
    Case { cap: "MAX_SCENARIO_FILES", args: &["faults", "--scenarios", "D/faults", "--out", "D/out"],
           setup: |d| { std::fs::create_dir(d.join("faults")).unwrap();
               for k in 0..1001 { std::fs::write(d.join(format!("faults/{k}.toml")), "").unwrap() } },
           needle: "holds more than 1000 scenario files" },
    Case { cap: "MAX_SERVE_S", args: &["drive", "--can", "vcan0", "--node", "5", "--seconds", "1e9"],
           setup: |_| {}, needle: "--seconds 1000000000: must be in (0, 3600]" },
];

/// Runs `args` under the address-space limit; gives (exit code, stderr, peak RSS, CPU s).
fn run_limited(args: &[String], dir: &Path) -> (i32, String, u64, f64) {
    use std::os::unix::process::CommandExt;
    let err_path = dir.join("stderr");
    let err_file = std::fs::File::create(&err_path).unwrap();
    let mut cmd = Command::new(BIN);
    cmd.args(args).stdout(Stdio::null()).stderr(err_file);
    // SAFETY: setrlimit is async-signal-safe; the closure touches no shared state.
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit {
                rlim_cur: ADDRESS_SPACE,
                rlim_max: ADDRESS_SPACE,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    // reaped by wait4 below, which gives the peak RSS and CPU time that Child::wait does not
    #[expect(clippy::zombie_processes)]
    let child = cmd.spawn().unwrap();
    let mut status = 0;
    // SAFETY: an all-zero rusage is valid; wait4 fills it for the child just spawned.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let pid = child.id() as libc::pid_t;
    // SAFETY: `pid` is our child, not yet waited for; the pointers are to live locals.
    assert_eq!(unsafe { libc::wait4(pid, &mut status, 0, &mut usage) }, pid);
    let code = if libc::WIFEXITED(status) {
        libc::WEXITSTATUS(status)
    } else {
        -1
    };
    let cpu = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    let err = std::fs::read_to_string(&err_path).unwrap();
    // ru_maxrss is in KiB on Linux
    let rss = usage.ru_maxrss as u64 * 1024;
    (code, err, rss, cpu(usage.ru_utime) + cpu(usage.ru_stime))
}

#[test]
fn every_cap_refuses_a_value_over_it_within_100_mb_and_1_s_under_a_1_gb_limit() {
    for (k, case) in CASES.iter().enumerate() {
        let dir = tempfile::tempdir().unwrap();
        (case.setup)(dir.path());
        let d = dir.path().to_str().unwrap();
        let args: Vec<String> = case
            .args
            .iter()
            .map(|a| a.replace("D/", &format!("{d}/")))
            .collect();
        let (code, err, rss, cpu) = run_limited(&args, dir.path());
        let needle = case.needle.replace("D/", &format!("{d}/"));
        let what = format!("case {k} ({}): {args:?}", case.cap);
        eprintln!(
            "{what}: exit {code}, peak RSS {:.1} MB, CPU {cpu:.3} s",
            rss as f64 / 1e6
        );
        assert_eq!(code, 1, "{what}: {err}");
        assert!(
            err.contains(&needle),
            "{what}: `{err}` does not say `{needle}`"
        );
        assert!(rss < PEAK_RSS, "{what}: peak RSS {rss} B");
        assert!(cpu < CPU_S, "{what}: {cpu:.3} s of CPU");
        assert!(!dir.path().join("out").exists(), "{what}: created --out");
    }
}

#[test]
fn every_declared_cap_has_a_case() {
    let src =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/src/limits.rs")).unwrap();
    let declared: Vec<&str> = src
        .lines()
        .filter_map(|l| l.strip_prefix("pub const ")?.split(':').next())
        .collect();
    assert!(declared.len() >= 8, "{declared:?}");
    for cap in declared {
        assert!(
            CASES.iter().any(|c| c.cap == cap),
            "limits.rs's {cap} has no case over it"
        );
    }
}
