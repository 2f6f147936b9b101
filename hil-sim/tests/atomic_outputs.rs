//! A run's output folder is all or nothing: a write that fails partway leaves the earlier
//! run's files as they were, and a finished run leaves its own files and none of hil-sim's
//! from an earlier run, while files that other programs put there stay.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_hil-sim");

fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            (name, std::fs::read(e.path()).unwrap_or_default())
        })
        .collect()
}

fn run(args: &[&str], out: &Path) -> std::process::Output {
    Command::new(BIN)
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// `dir/out` after a 2 s in-process run with plots, and a file of another program in it.
fn earlier_run(dir: &Path) -> std::path::PathBuf {
    let out = dir.join("out");
    let o = run(&["run", "--duration", "2"], &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::write(out.join("candump-vcan0.log"), "another program's file\n").unwrap();
    out
}

#[test]
fn a_failed_write_leaves_the_earlier_run_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let out = earlier_run(dir.path());
    let before = snapshot(&out);
    // The same run, under a 64 KiB file-size limit (SIGXFSZ ignored, so a write past it fails
    // with EFBIG): log.csv cannot be written whole.
    let o = Command::new("sh")
        .args(["-c", "ulimit -f 128; trap '' XFSZ; exec \"$0\" \"$@\"", BIN])
        .args(["run", "--duration", "2", "--seed", "7", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("log.csv") && err.contains(out.to_str().unwrap()),
        "{err}"
    );
    assert_eq!(snapshot(&out), before, "the folder changed: {err}");
}

#[test]
fn a_rerun_replaces_the_earlier_runs_files_and_keeps_other_programs_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = earlier_run(dir.path());
    assert!(out.join("xy.png").exists() && out.join("bus.log").exists());
    std::fs::write(out.join("firmware-host.json"), "{}\n").unwrap();
    // direct, without plots: no bus.log and no PNG of its own
    let o = run(
        &[
            "run",
            "--duration",
            "1",
            "--transport",
            "direct",
            "--no-plots",
        ],
        &out,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let files: Vec<String> = snapshot(&out).into_keys().collect();
    assert_eq!(
        files,
        [
            "candump-vcan0.log",
            "firmware-host.json",
            "log.csv",
            "scenario.toml",
            "summary.json"
        ],
        "stale files of the earlier run, or lost ones of other programs"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("candump-vcan0.log")).unwrap(),
        "another program's file\n"
    );
    let log = std::fs::read_to_string(out.join("log.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + 1000, "the new run's 1 s at 1 kHz");
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(
        !summary.contains("\"bus\""),
        "the direct run's summary: {summary}"
    );
}

/// A reused output folder stays consistent (issue 36, class 7): every command refuses a
/// folder that holds another command's outputs, naming it and changing nothing; a sweep rerun
/// with other keys removes its earlier error-vs-KEY plots and keeps other programs' files.
#[test]
fn every_command_refuses_another_commands_folder_and_a_sweep_rerun_drops_its_old_plots() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let spec = |key: &str| {
        let path = d.join(format!("spec-{key}.toml"));
        std::fs::write(
            &path,
            format!("preset = \"line\"\ncontrollers = [\"vfo-eso\"]\nsamples = 2\nseed = 7\ntransport = \"direct\"\n[set]\nduration_s = 1.0\n[[vary]]\nkey = \"{key}\"\nuniform = [0.0, 0.2]\n"),
        )
        .unwrap();
        path.display().to_string()
    };
    let perturbation = spec("perturbation");
    let theta = spec("initial.theta_rad");
    let faults = d.join("faults");
    std::fs::create_dir(&faults).unwrap();
    std::fs::write(
        faults.join("stop.toml"),
        "[faults.emergency_stop]\nat_s = 3\n",
    )
    .unwrap();
    let faults = faults.display().to_string();
    let commands: Vec<(&str, Vec<&str>)> = vec![
        ("run", vec!["run", "--duration", "1", "--no-plots"]),
        ("sweep", vec!["sweep", "--spec", &perturbation]),
        ("table", vec!["table"]),
        ("routes", vec!["routes"]),
        ("faults", vec!["faults", "--scenarios", &faults]),
    ];
    assert_eq!(commands.len(), hil_sim::output::OWNERS.len());
    for (owner, files) in hil_sim::output::OWNERS {
        for (command, args) in commands.iter().filter(|(c, _)| *c != owner) {
            let out = d.join(format!("{owner}-then-{command}"));
            std::fs::create_dir(&out).unwrap();
            for f in files {
                std::fs::write(out.join(f), "an earlier output\n").unwrap();
            }
            let before = snapshot(&out);
            let o = Command::new(BIN)
                .args(args)
                .arg("--out")
                .arg(&out)
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(
                o.status.code(),
                Some(1),
                "{command} into a {owner}'s folder: {err}"
            );
            assert!(
                err.contains(&format!("holds a {owner}'s outputs")),
                "{command}: {err}"
            );
            assert!(
                snapshot(&out) == before,
                "{command} changed a {owner}'s folder"
            );
        }
    }
    let out = d.join("sweep");
    let sweep = |spec: &str| {
        let o = Command::new(BIN)
            .args(["sweep", "--spec", spec, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    sweep(&perturbation);
    assert!(out.join("error-vs-perturbation.png").exists());
    std::fs::write(out.join("notes.txt"), "mine\n").unwrap();
    sweep(&theta);
    assert!(out.join("error-vs-initial-theta_rad.png").exists());
    assert!(
        !out.join("error-vs-perturbation.png").exists(),
        "the old key's plot stayed"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine\n"
    );
}
