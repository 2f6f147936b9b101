//! The command line and what a run writes: the files, the columns, and a log whose kinematic
//! commands are exactly what Eqs. 25-30 give for the logged controller inputs.

use std::collections::HashMap;
use std::f64::consts::PI;
use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_hil-sim");

fn hil_sim(args: &[&str]) -> std::process::Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn read_log(dir: &Path) -> (Vec<String>, Vec<HashMap<String, f64>>) {
    let text = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(|v| v.parse::<f64>().unwrap()))
                .collect()
        })
        .collect();
    (header, rows)
}

fn wrap(a: f64) -> f64 {
    a - 2.0 * PI * ((a + PI) / (2.0 * PI)).floor()
}

/// Eqs. 25-30 in f64, written again from the paper, on one logged row. The integral of e_a
/// comes from the previous row's `e_a_int` (checked separately).
fn vfo_reference(
    r: &HashMap<String, f64>,
    int_before: f64,
    multi: bool,
    dt: f64,
) -> (f64, f64, f64) {
    let (k_c, k_1, k_2, k_3, d) = (1.0, 5.0, 1.0, 1.0, 0.05);
    let g = |k: &str| r[k];
    let (th, th_d) = (g("meas_theta_rad"), g("theta_d"));
    let qc = (g("meas_x_m") - d * th.cos(), g("meas_y_m") - d * th.sin()); // Eq. 25
    let qcd = (g("x_d") - d * th_d.cos(), g("y_d") - d * th_d.sin());
    let e_c = (qcd.0 - qc.0, qcd.1 - qc.1);
    let (v_d, w_d, v_d_dot) = (g("v_d"), g("w_d"), g("v_d_dot"));
    // Eq. 26, minus the crab feedforward's drift u along the path's left normal
    let u = g("u_crab");
    let h = (
        k_c * e_c.0 + v_d * th_d.cos() + u * th_d.sin(),
        k_c * e_c.1 + v_d * th_d.sin() - u * th_d.cos(),
    );
    // on the circle w_d is constant, so the feedforward's own rate is zero
    assert_eq!(g("w_d_dot"), 0.0);
    let e_a = wrap(h.1.atan2(h.0) - th); // Eqs. 27-28
    let h_dot = (
        k_c * (v_d * th_d.cos() - g("meas_vx_mps") * th.cos()) + v_d_dot * th_d.cos()
            - v_d * w_d * th_d.sin()
            + u * w_d * th_d.cos(),
        k_c * (v_d * th_d.sin() - g("meas_vx_mps") * th.sin())
            + v_d_dot * th_d.sin()
            + v_d * w_d * th_d.cos()
            + u * w_d * th_d.sin(),
    );
    let n2 = h.0 * h.0 + h.1 * h.1;
    let theta_a_dot = (h.0 * h_dot.1 - h.1 * h_dot.0) / n2;
    let v_c = n2.sqrt() * e_a.cos(); // Eq. 29
    let int = int_before + e_a * dt;
    let w_c = if multi {
        let w = g("meas_w_radps");
        k_1 * e_a + k_2 * (theta_a_dot - w) + k_3 * int + w // Eq. 30
    } else {
        k_1 * e_a + theta_a_dot // Eq. 26
    };
    (v_c, w_c, e_a)
}

#[test]
fn logged_commands_are_what_eqs_25_to_30_give_for_the_logged_inputs() {
    for (controller, multi) in [("vfo-pid-smc", true), ("vfo-smc", false)] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().to_str().unwrap();
        let o = hil_sim(&[
            "run",
            "--controller",
            controller,
            "--perturbation",
            "0.875",
            "--duration",
            "8",
            "--out",
            out,
            "--no-plots",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (_, rows) = read_log(dir.path());
        assert_eq!(rows.len(), 8000);
        let mut int_before = 0.0;
        let (mut worst_v, mut worst_w) = (0.0f64, 0.0f64);
        for r in &rows {
            let (v_c, w_c, e_a) = vfo_reference(r, int_before, multi, 1e-3);
            // f32 arithmetic in the controller against f64 here (seen: 4e-7 and 5e-6)
            worst_v = worst_v.max((v_c - r["v_c"]).abs());
            worst_w = worst_w.max((w_c - r["w_c"]).abs());
            assert!((e_a - r["e_a"]).abs() < 1e-4, "e_a at t={}", r["t"]);
            // The integral holds while the command is limited (no wind-up).
            let held = r["cmd_limited"] == 1.0;
            let expected = int_before + if held { 0.0 } else { r["e_a"] * 1e-3 };
            assert!(
                (r["e_a_int"] - expected).abs() < 1e-6,
                "integral at t={}",
                r["t"]
            );
            int_before = r["e_a_int"];
        }
        assert!(
            worst_v < 1e-5 && worst_w < 1e-4,
            "{controller}: |dv_c| {worst_v}, |dw_c| {worst_w}"
        );
    }
}

#[test]
fn a_run_writes_the_log_the_summary_and_the_plots() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let o = hil_sim(&[
        "run",
        "--preset",
        "paper-circle",
        "--controller",
        "fl-ctm",
        "--duration",
        "3",
        "--out",
        out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header, rows) = read_log(dir.path());
    let required = "t x_m y_m theta_rad vx_mps vy_mps w_radps meas_x_m meas_y_m meas_theta_rad meas_vx_mps meas_w_radps x_d y_d theta_d v_d w_d v_c w_c f_l f_r tau_fl tau_rl tau_fr tau_rr";
    for c in required.split(' ') {
        assert!(header.iter().any(|h| h == c), "log.csv has no column {c}");
    }
    assert_eq!(rows.len(), 3000);
    assert!(
        (rows[1]["t"] - 0.001).abs() < 1e-12,
        "one row per 1 ms control tick"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    for k in [
        "controller",
        "perturbation",
        "plant",
        "duration_s",
        "steady_rms_pos_err_m",
        "steady_rms_heading_err_rad",
        "max_pos_err_m",
        "final_pos_err_m",
        "settling_time_s",
        "max_abs_wheel_torque_nm",
        "chattering_index",
        "frac_time_saturated",
    ] {
        assert!(summary.get(k).is_some(), "summary.json has no {k}");
    }
    assert_eq!(summary["controller"], "fl-ctm");
    assert_eq!(summary["plant"], "full");
    // The default run is the bus run: the report, and a bus log a candump reader takes.
    assert_eq!(summary["bus"]["final_state"], "Tracking");
    assert!(summary["bus"]["events"].as_array().unwrap().len() >= 3);
    let bus_log = std::fs::read_to_string(dir.path().join("bus.log")).unwrap();
    let lines: Vec<_> = bus_log.lines().collect();
    assert!(lines.len() > 15_000, "{} frames in bus.log", lines.len());
    for l in lines.iter().step_by(997) {
        can_protocol::candump::parse_line(l).unwrap_or_else(|e| panic!("{l}: {e}"));
    }
    for png in ["xy.png", "velocities.png", "forces.png", "errors.png"] {
        let bytes = std::fs::read(dir.path().join(png)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
        assert!(
            bytes.len() > 20_000,
            "{png} is only {} bytes: an empty plot?",
            bytes.len()
        );
    }
}

#[test]
fn bad_input_on_the_command_line_is_an_error_that_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("bad.toml");
    std::fs::write(&scenario, "[plant.tyre]\nmu_peek = 0.8\n").unwrap();
    let out = dir.path().join("o");
    let o = hil_sim(&[
        "run",
        "--scenario",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("plant.tyre.mu_peek") && err.contains("mu_peak"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written for a bad scenario");
    let o = hil_sim(&["run", "--controller", "lqr", "--out", out.to_str().unwrap()]);
    assert!(o.status.code() == Some(1) && String::from_utf8_lossy(&o.stderr).contains("lqr"));
    // A flag clap does not know is an input error too (clap alone would exit with 2).
    let o = hil_sim(&["run", "--no-such-flag"]);
    assert_eq!(o.status.code(), Some(1));
    let o = hil_sim(&["run", "--perturbation=-3", "--out", out.to_str().unwrap()]);
    assert!(
        !o.status.success() && String::from_utf8_lossy(&o.stderr).contains("perturbation = -3")
    );
    // A CAN interface this machine does not have.
    let o = hil_sim(&["run", "--can", "nosuchcan7", "--out", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("cannot open CAN interface `nosuchcan7`"),
        "{err}"
    );
    assert!(!err.contains("panicked") && !out.exists(), "{err}");
}

#[test]
fn a_run_that_stops_unasked_exits_2_and_says_why_and_an_asked_for_stop_exits_0() {
    let dir = tempfile::tempdir().unwrap();
    // 15 % of the frames lost: four lost feedbacks of one drive in a row (0.15^4 a period and
    // drive, about two a second over four drives) stop the controller, or lost torque
    // commands trip a drive's command watchdog (a DriveFault), though no fault asked for a
    // stop. The seed is the preset's: the run is the same every time, but which of the two
    // comes first moves with any change to the frames on the bus.
    let lossy = dir.path().join("lossy.toml");
    std::fs::write(&lossy, "duration_s = 2.0\n[faults]\ndrop_rate = 0.15\n").unwrap();
    let out = dir.path().join("lossy");
    let args = ["run", "--no-plots", "--scenario", lossy.to_str().unwrap()];
    let o = hil_sim(&[&args[..], &["--out", out.to_str().unwrap()]].concat());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let line: Vec<&str> = err
        .lines()
        .filter(|l| l.contains("stopped unasked"))
        .collect();
    assert!(
        line.len() == 1 && (line[0].contains("FeedbackTimeout") || line[0].contains("DriveFault")),
        "{err}"
    );
    // The outputs are kept, and summary.json names the cause.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    // typed: the state, and the cause with its drive (which one depends on the seed)
    let unasked = &summary["bus"]["unasked_stop"];
    assert_eq!(unasked["state"], "SafeStop", "{summary}");
    let cause = &unasked["cause"];
    let drive = cause["FeedbackTimeout"]
        .as_str()
        .or(cause["DriveFault"].as_str())
        .unwrap_or_default();
    assert!(["FL", "RL", "FR", "RR"].contains(&drive), "{summary}");
    let named = if cause["FeedbackTimeout"].is_null() {
        "DriveFault"
    } else {
        "FeedbackTimeout"
    };
    assert!(
        line[0].contains(named),
        "the line and summary.json agree: {err} / {summary}"
    );
    assert!(out.join("log.csv").exists() && out.join("bus.log").exists());
    // An emergency stop the scenario sends is asked for: exit 0, with the stop in the summary.
    let estop = dir.path().join("estop.toml");
    std::fs::write(
        &estop,
        "duration_s = 2.0\n[faults.emergency_stop]\nat_s = 1.0\n",
    )
    .unwrap();
    let out = dir.path().join("estop");
    let args = ["run", "--no-plots", "--scenario", estop.to_str().unwrap()];
    let o = hil_sim(&[&args[..], &["--out", out.to_str().unwrap()]].concat());
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["bus"]["unasked_stop"].is_null(), "{summary}");
    assert_eq!(summary["bus"]["stop_cause"], "EmergencyStop");
}

#[test]
fn out_is_checked_before_the_run_negative_flags_parse_and_a_closed_stdout_is_quiet() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "not a folder").unwrap();
    let o = hil_sim(&["run", "--duration", "1", "--out", file.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(1) && err.contains("--out") && err.contains("not a folder"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "not a folder");
    // a documented negative perturbation parses without the = form
    let out = dir.path().join("neg");
    let o = hil_sim(&[
        "run",
        "--perturbation",
        "-0.5",
        "--duration",
        "1",
        "--no-plots",
        "--transport",
        "direct",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["perturbation"], -0.5);
    // `hil-sim run ... | head -1`: the reader goes away; no panic, exit 0
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_hil-sim"))
        .args([
            "run",
            "--duration",
            "1",
            "--no-plots",
            "--transport",
            "direct",
            "--out",
        ])
        .arg(dir.path().join("pipe"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && !err.contains("panicked"),
        "{:?} {err}",
        o.status
    );
}

#[test]
fn a_plant_that_diverges_ends_the_run_keeps_its_log_and_names_the_divergence() {
    // 10 kN forward from 1 s on against the tyres' at most mu_peak m g = 1.3 kN: 58 to 76 m/s^2,
    // so the COM passes the 20 m/s bound 0.25 to 0.35 s later (in-process the robot is a
    // little faster at 1 s).
    let dir = tempfile::tempdir().unwrap();
    let shove = dir.path().join("shove.toml");
    std::fs::write(
        &shove,
        "[disturbance]\nforce_x_n = 10000\nstart_s = 1\nend_s = 3\n",
    )
    .unwrap();
    for transport in ["direct", "in-process"] {
        let out = dir.path().join(transport);
        let args = [
            "run",
            "--no-plots",
            "--duration",
            "5",
            "--transport",
            transport,
        ];
        let o = hil_sim(
            &[
                &args[..],
                &[
                    "--scenario",
                    shove.to_str().unwrap(),
                    "--out",
                    out.to_str().unwrap(),
                ],
            ]
            .concat(),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{transport}: {err}");
        assert!(err.contains("diverged") && err.contains("vx_mps"), "{err}");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let t = summary["diverged"]["t_s"].as_f64().unwrap();
        assert!((1.2..1.4).contains(&t), "{transport}: diverged at {t}");
        // the log up to the divergence, one row per tick
        let (_, rows) = read_log(&out);
        assert!(
            (rows.len() as f64 - t * 1000.0).abs() <= 1.0,
            "{} rows",
            rows.len()
        );
        // a run that ended before its steady window has no steady metrics: null, with the reason
        assert!(summary["steady_rms_pos_err_m"].is_null(), "{summary}");
        let why = summary["null_reasons"]["steady_rms_pos_err_m"]
            .as_str()
            .unwrap();
        assert!(why.contains("of its 5000 ticks"), "{why}");
        assert!(summary["max_pos_err_m"].as_f64().unwrap() > 0.1);
    }
}

#[test]
fn the_benchmark_prints_each_mode_against_its_target_and_leaves_no_logs_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let o = Command::new(BIN)
        .args(["bench", "--repeat", "2"])
        .env("TMPDIR", tmp.path())
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // the machine it ran on, by the name /proc/cpuinfo gives it
    let cpu = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = cpu
        .lines()
        .find_map(|l| l.strip_prefix("model name")?.split_once(':'))
        .map_or("an unnamed CPU", |(_, name)| name.trim());
    let header = out.lines().next().unwrap_or_default();
    assert!(
        header.contains(&format!("one thread, on {model}, ")) && header.ends_with(" cores"),
        "{out}"
    );
    // "<mode>: 0.051 s wall, 791x real time, 760-805x over the 2 runs (target 500x: met)", one
    // line a mode
    let modes: Vec<(f64, f64, f64, f64, bool)> = out
        .lines()
        .filter_map(|l| {
            let (_, rest) = l.split_once(" s wall, ")?;
            let (ratio, rest) = rest.split_once("x real time, ")?;
            let (slowest, rest) = rest.split_once('-')?;
            let (fastest, rest) = rest.split_once("x over the 2 runs (target ")?;
            let (target, verdict) = rest.split_once("x: ")?;
            let num = |x: &str| x.parse::<f64>().ok();
            Some((
                num(ratio)?,
                num(slowest)?,
                num(fastest)?,
                num(target)?,
                verdict == "met)",
            ))
        })
        .collect();
    let targets: Vec<f64> = modes.iter().map(|m| m.3).collect();
    assert_eq!(targets, [200.0, 500.0, 500.0], "{out}");
    for (ratio, slowest, fastest, target, met) in modes {
        assert!(ratio > 0.0 && met == (ratio >= target), "{out}");
        // the median lies within the runs' spread (each printed to the nearest 1x)
        assert!(slowest - 0.5 <= ratio && ratio <= fastest + 0.5, "{out}");
    }
    // each full-log run's folder is removed after its timing
    let left: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");
    let o = hil_sim(&["bench", "--repeat", "0"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(1) && err.contains("--repeat 0"),
        "{err}"
    );
}
