//! Memory stays flat whatever the duration: a `--no-plots` run streams log.csv and bus.log to
//! disk and keeps running sums for the summary, so its peak RSS does not grow with simulated
//! time. Measured on two durations (wait4's peak RSS of the child), extrapolated to an hour.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_hil-sim");

/// Peak RSS of `hil-sim run --no-plots` for `duration_s` in-process, bytes.
fn peak_rss(duration_s: f64, out: &std::path::Path) -> u64 {
    // reaped by wait4 below, which gives the peak RSS that Child::wait does not
    #[expect(clippy::zombie_processes)]
    let child = Command::new(BIN)
        .args([
            "run",
            "--no-plots",
            "--duration",
            &duration_s.to_string(),
            "--out",
        ])
        .arg(out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut status = 0;
    // SAFETY: an all-zero rusage is valid; wait4 fills it for the child just spawned.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let pid = child.id() as libc::pid_t;
    // SAFETY: `pid` is our child, not yet waited for; the pointers are to live locals.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(r, pid);
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "{status}"
    );
    // ru_maxrss is in KiB on Linux
    usage.ru_maxrss as u64 * 1024
}

#[test]
fn an_hour_simulated_stays_under_100_mb() {
    let dir = tempfile::tempdir().unwrap();
    let (short_s, long_s) = (10.0, 70.0);
    let short = peak_rss(short_s, &dir.path().join("short"));
    let long = peak_rss(long_s, &dir.path().join("long"));
    let per_s = long.saturating_sub(short) as f64 / (long_s - short_s);
    let hour = short as f64 + per_s * 3600.0;
    eprintln!("peak RSS {short} B at {short_s} s, {long} B at {long_s} s: {per_s:.0} B per simulated second, {hour:.0} B for an hour");
    assert!(
        hour < 100e6,
        "{hour:.0} B projected for an hour ({per_s:.0} B/s)"
    );
    // the log itself is large: streamed, not held
    let log = std::fs::metadata(dir.path().join("long/log.csv"))
        .unwrap()
        .len();
    assert!(log as f64 > 10.0 * per_s * long_s, "log.csv {log} B");
}
