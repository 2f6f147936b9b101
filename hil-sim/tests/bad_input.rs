//! Bad input never passes as a result: every case of the table below (scenario keys as
//! written, checks across keys, the work and size caps, command-line flags) exits 1 with a
//! message that names the key or flag, and leaves the output folder as it was: not created
//! when it did not exist, untouched when an earlier run's files are in it.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_hil-sim");

/// (scenario file text, or "" for none; arguments, `OUT` standing for the output folder,
/// `FILE` for a regular file, `NOSCEN` for a folder with no scenario in it (a text file only),
/// `BLANKWAYS` for a waypoint file of a header only, `BLANKSPC` for an empty file,
/// `SPEC` for a sweep spec of 2 runs, `DSWEEP` for a direct one that varies a link rate,
/// `COMMITTED` for the committed routes' folder and `WAYPOINTS` for a waypoint file with a corner too tight for
/// its legs; what the message must contain).
type Case = (&'static str, &'static [&'static str], &'static str);

const RUN: &[&str] = &["run", "--no-plots", "--out", "OUT"];

#[rustfmt::skip]
const CASES: &[Case] = &[
    // the file itself
    ("[vehicle\nm = 1\n", RUN, "line 1"),
    ("duration_s = \"long\"\n", RUN, "duration_s"),
    ("[vehicle]\nmass = 3\n", RUN, "vehicle.mass"),
    ("duration_s = 1\nduration_s = 2\n", RUN, "duration_s"),
    // a value out of its range is shown as written, from a file and from a flag (issue 36,
    // class 4: every key at its ends is bounds.rs's unit test)
    ("[vehicle]\nr = 0.019\n", RUN, "vehicle.r = 0.019: must be in [0.02, 1] m"),
    ("perturbation = 12\n", RUN, "perturbation = 12: must be"),
    ("", &["run", "--perturbation", "12", "--out", "OUT"], "perturbation = 12: must be"),
    ("", &["run", "--duration", "0.5", "--out", "OUT"], "duration_s = 0.5: must be"),
    ("preset = \"square\"\n", RUN, "square"),
    ("preset = 3\n", RUN, "preset"),
    ("controller = \"pid\"\n", RUN, "controller: unknown variant `pid`"),
    ("[plant]\nmodel = \"rigid\"\n", RUN, "plant.model: unknown variant `rigid`"),
    ("[trajectory]\nkind = \"spiral\"\n", RUN, "trajectory.kind: unknown variant `spiral`"),
    // each key within its range, as written
    ("perturbation = -1\n", RUN, "perturbation = -1"),
    ("duration_s = 0.0004\n", RUN, "duration_s = 0.0004"),
    ("duration_s = 1e9\n", RUN, "duration_s"),
    ("control_rate_hz = 0\n", RUN, "control_rate_hz = 0"),
    ("control_rate_hz = 1e7\n", RUN, "control_rate_hz"),
    ("plant_steps_per_tick = -1\n", RUN, "plant_steps_per_tick = -1"),
    ("plant_steps_per_tick = 0\n", RUN, "plant_steps_per_tick"),
    ("seed = -1\n", RUN, "seed = -1"),
    ("[vehicle]\nm = 1e-30\n", RUN, "vehicle.m"),
    ("[vehicle]\nd = 100\n", RUN, "vehicle.d = 100"),
    ("[vehicle]\ng = 1.62\n", RUN, "vehicle.g"),
    ("[vehicle]\nmu_y = -0.1\n", RUN, "vehicle.mu_y"),
    ("[vehicle]\ni = nan\n", RUN, "vehicle.i = nan"),
    ("[vehicle]\nr = inf\n", RUN, "vehicle.r = inf"),
    ("[plant.tyre]\nmu_peak = 5\n", RUN, "plant.tyre.mu_peak"),
    ("[plant.tyre]\nv_slip_x_mps = 0\n", RUN, "plant.tyre.v_slip_x_mps"),
    ("[drive]\ntau_max_nm = 0\n", RUN, "drive.tau_max_nm"),
    ("[drive]\nencoder_counts_per_rev = 0\n", RUN, "drive.encoder_counts_per_rev"),
    ("[drive]\ntime_constant_s = 1\n", RUN, "drive.time_constant_s"),
    ("[tuning.vfo]\nk_1 = -5\n", RUN, "tuning.vfo.k_1"),
    ("[tuning.smc]\nrho_v = -1\n", RUN, "tuning.smc.rho_v"),
    ("[tuning.fl]\nk_2 = 1e9\n", RUN, "tuning.fl.k_2"),
    ("[tuning.velocity.force]\nlimit = 0\n", RUN, "tuning.velocity.force.limit"),
    ("[tuning.smc.sigma_w]\ntau_s = -0.1\n", RUN, "tuning.smc.sigma_w.tau_s"),
    ("[traction]\nband_mps = 0\n", RUN, "traction.band_mps"),
    ("[trajectory]\nradius = 0\n", RUN, "trajectory.radius = 0"),
    ("[trajectory]\nradius = -2.5\n", RUN, "trajectory.radius"),
    ("[trajectory]\nspeed = 0\n", RUN, "trajectory.speed = 0"),
    ("[trajectory]\nspeed = -0.5\n", RUN, "trajectory.speed"),
    ("[trajectory]\nspeed = 100\n", RUN, "trajectory.speed"),
    ("[trajectory]\ncenter = [0, 1e6]\n", RUN, "trajectory.center[1]"),
    ("[initial]\nx_m = 1e6\n", RUN, "initial.x_m"),
    ("[initial]\ntheta_rad = nan\n", RUN, "initial.theta_rad"),
    ("[noise]\nposition_m = -0.1\n", RUN, "noise.position_m"),
    ("[noise]\nw_radps = 10\n", RUN, "noise.w_radps"),
    ("[bus]\npose_latency_s = 1e6\n", RUN, "bus.pose_latency_s"),
    ("[bus]\nbitrate_bps = 0\n", RUN, "bus.bitrate_bps"),
    ("[faults]\ndrop_rate = 1.5\n", RUN, "faults.drop_rate"),
    ("[faults.babbler]\nid = 4096\nrate_hz = 100\nstart_s = 1\nend_s = 2\n", RUN, "faults.babbler.id"),
    ("[faults.emergency_stop]\nat_s = -1\n", RUN, "faults.emergency_stop.at_s"),
    ("[disturbance]\nmoment_nm = 1e9\n", RUN, "disturbance.moment_nm"),
    // checks across keys
    ("[vehicle]\nd = 0.3\n", RUN, "vehicle.d = 0.3"),
    ("[bus]\ndrive_watchdog_s = 1e-9\n", RUN, "bus.drive_watchdog_s"),
    ("control_rate_hz = 100\n", RUN, "bus.drive_watchdog_s"),
    ("[bus]\nbitrate_bps = 100000\n", RUN, "bus.bitrate_bps"),
    ("[bus]\nbitrate_bps = 500000\n", RUN, "bus.bitrate_bps = 500000: the native schedule"),
    ("drive_profile = \"cia402\"\n[bus]\nbitrate_bps = 500000\n", RUN, "the CiA 402 schedule on FDCAN1"),
    // fits on average, not in the periods where the 10 and 100 Hz frames join: never starts
    ("[bus]\nbitrate_bps = 600000\n", RUN, "the bus was full at bus.bitrate_bps = 600000"),
    ("[bus]\npose_rate_hz = 2000\n", RUN, "bus.pose_rate_hz"),
    ("[faults.babbler]\nid = 1\nrate_hz = 1e6\nstart_s = 1\nend_s = 2\n", RUN, "faults.babbler.rate_hz"),
    ("[faults.babbler]\nid = 1\nrate_hz = 100\nstart_s = 5\nend_s = 2\n", RUN, "faults.babbler.start_s"),
    ("[faults.pose_dropout]\nstart_s = 50\nend_s = 60\n", RUN, "faults.pose_dropout.start_s"),
    ("[faults.drive_silent]\ndrive = \"FL\"\nat_s = 100\n", RUN, "faults.drive_silent.at_s"),
    ("[faults.drive_fault]\ndrive = \"XX\"\nat_s = 1\n", RUN, "faults.drive_fault.drive"),
    // typed fault tables: every key set, no other; the old flat keys name their new place
    ("[faults.drive_fault]\ndrive = \"FL\"\n", RUN, "faults.drive_fault.at_s` is missing"),
    ("[faults.drive_fault]\ndrive = \"FL\"\nat_s = 1\nwhen = 2\n", RUN, "faults.drive_fault.when"),
    ("[faults.emergency_stop]\nat_s = \"soon\"\n", RUN, "faults.emergency_stop.at_s"),
    ("[faults]\nemergency_stop = true\nemergency_stop_at_s = 5\n", RUN, "this key is `faults.emergency_stop.at_s` now"),
    ("[faults]\nbabbler_rate_hz = 100\n", RUN, "this key is `faults.babbler.rate_hz` now"),
    ("[gains]\nk_v = 5\n", RUN, "this key is `tuning.velocity.k_eta[0]` now"),
    ("[faults.drive_reboot]\ndrive = \"FR\"\nat_s = 1\n", RUN, "faults.drive_reboot: for CiA 402 drives only"),
    ("on_lost_controller = \"torque-off\"\n", RUN, "on_lost_controller = \"torque-off\": for CiA 402 drives only"),
    ("on_lost_controller = \"coast\"\n", RUN, "on_lost_controller"),
    ("drive_profile = \"cia402\"\n[faults.drive_late_boot]\ndrive = \"FR\"\nboot_at_s = 6\n", RUN, "faults.drive_late_boot.boot_at_s = 6"),
    ("drive_profile = \"canopen\"\n", RUN, "drive_profile"),
    ("[shaping.force]\nlimit = 900\n", RUN, "this key is `tuning.velocity.force.limit` now"),
    ("[tuning.velocity]\ntau_max = 151\n", RUN, "drive.tau_max_nm = 150"),
    ("[faults]\nbabbling = 1\n", RUN, "unknown key `faults.babbling`"),
    ("[faults.patch]\nx_min_m = 5\nx_max_m = 1\ny_min_m = 0\ny_max_m = 1\nmu_scale = 0.5\n", RUN, "faults.patch"),
    ("[disturbance]\nforce_x_n = 50\nstart_s = 10\nend_s = 5\n", RUN, "disturbance.start_s"),
    ("[trajectory]\nspeed = 4\n", RUN, "trajectory"),
    ("[trajectory]\nkind = \"figure-eight\"\ncenter = [0, 0]\nhalf_width = 2.5\nperiod = 2\n", RUN, "trajectory"),
    ("[trajectory]\nkind = \"line\"\nstart = [0, 0]\nheading = 0\nspeed = 5\n", RUN, "v_d reaches 5"),
    // a robot no physics has (issue 36, class 11), each key in its range: rolling resistance
    // at or above the grip, from either side; a yaw inertia that the mass cannot have inside
    // the tyres' footprint (150 kg x (0.5^2 + 0.45^2) m^2 = 67.875 kg m^2), from each key
    ("[vehicle]\nmu_x = 3\n", RUN, "vehicle.mu_x = 3: must be under plant.tyre.mu_peak = 0.9; a rolling resistance at or above the tyres' grip"),
    ("[vehicle]\nmu_x = 0.9\n", RUN, "vehicle.mu_x = 0.9: must be under plant.tyre.mu_peak = 0.9"),
    ("[plant.tyre]\nmu_peak = 0.002\n", RUN, "vehicle.mu_x = 0.003"),
    ("[vehicle]\ni = 68\n", RUN, "vehicle.i = 68: must be <= vehicle.m x ((max(vehicle.a, vehicle.b) + vehicle.r)^2 + vehicle.c^2) = 67.875 (no robot of that mass"),
    ("[vehicle]\nm = 40\n", RUN, "vehicle.i = 30: must be <= vehicle.m x"),
    ("[vehicle]\nc = 0.05\nr = 0.02\nm = 100\n", RUN, "vehicle.i = 30: must be <= vehicle.m x"),
    // bounded work
    ("duration_s = 86400\n", RUN, "--max-plant-steps"),
    ("", &["run", "--duration", "40000", "--out", "OUT"], "--max-plant-steps"),
    ("", &["run", "--max-plant-steps", "1000", "--out", "OUT"], "--max-plant-steps"),
    ("", &["table", "--max-plant-steps", "10", "--out", "OUT"], "--max-plant-steps"),
    // command-line flags
    ("", &["run", "--perturbation", "-1", "--out", "OUT"], "perturbation = -1"),
    ("", &["run", "--perturbation", "11", "--out", "OUT"], "perturbation = 11"),
    ("", &["run", "--duration", "0", "--out", "OUT"], "duration_s = 0"),
    ("", &["run", "--duration", "-1", "--out", "OUT"], "duration_s = -1"),
    ("", &["run", "--max-plant-steps", "-1", "--out", "OUT"], "--max-plant-steps"),
    ("", &["table", "--duration", "-5", "--out", "OUT"], "duration_s = -5"),
    ("", &["run", "--duration", "nan", "--out", "OUT"], "duration_s = nan"),
    ("", &["run", "--duration", "1e5", "--out", "OUT"], "duration_s"),
    ("", &["run", "--seed", "9223372036854775808", "--out", "OUT"], "--seed"),
    ("", &["run", "--seed", "-1", "--out", "OUT"], "--seed"),
    ("", &["run", "--controller", "lqr", "--out", "OUT"], "lqr"),
    ("", &["run", "--plant", "rigid", "--out", "OUT"], "--plant"),
    ("", &["run", "--transport", "can", "--out", "OUT"], "--transport"),
    ("", &["run", "--clock", "fast", "--out", "OUT"], "--clock"),
    ("", &["run", "--preset", "square", "--out", "OUT"], "square"),
    ("", &["run", "--scenario", "/nonexistent/s.toml", "--out", "OUT"], "/nonexistent/s.toml"),
    ("", &["run", "--can", "", "--out", "OUT"], "--can"),
    ("", &["run", "--can", "0123456789abcdef", "--out", "OUT"], "--can"),
    ("", &["run", "--can", "vcan0", "--transport", "direct", "--out", "OUT",], "--can"),
    ("", &["run", "--drive-profile", "cia402", "--can", "vcan0", "--out", "OUT"], "--can2"),
    ("drive_profile = \"cia402\"\n", &["run", "--can", "vcan0", "--out", "OUT"], "--can2"),
    ("", &["run", "--can", "vcan0", "--can2", "vcan1", "--out", "OUT"], "drop --can2"),
    ("", &["run", "--can2", "vcan1", "--out", "OUT"], "--can"),
    ("", &["run", "--drive-profile", "cia402", "--can", "vcan0", "--can2", "a b", "--out", "OUT"], "--can2"),
    ("", &["run", "--no-such-flag", "--out", "OUT"], "--no-such-flag"),
    ("", &["run", "--duration", "1", "--out", "FILE"], "--out"),
    ("", &["run", "--duration", "1", "--out", "FILE/sub"], "--out"),
    ("", &["table", "--duration", "0.5", "--out", "OUT"], "duration_s = 0.5"),
    ("", &["faults", "--scenarios", "/nonexistent", "--out", "OUT"], "/nonexistent"),
    // an empty selection, of each kind the program has, is an error (issue 36, class 9; a
    // sweep spec's empty lists are refused by the spec's own checks, and `sweep merge` takes
    // only shards, each with a run at least): no scenario in the folder, a shard past the
    // runs, velocity mode without a set-point, a route without waypoints, an empty spec
    ("", &["faults", "--scenarios", "NOSCEN", "--out", "OUT"], "holds no scenario file"),
    ("", &["sweep", "--spec", "SPEC", "--shard", "2/3", "--out", "OUT"], "selects none of the spec's 2 runs"),
    ("", &["sweep", "--spec", "SPEC", "--shard", "7/8", "--out", "OUT"], "use at most 2 shards"),
    ("[teleop]\nrate_hz = 20\nsteps = []\n", RUN, "teleop.steps is empty"),
    ("", &["run", "--route", "BLANKWAYS", "--out", "OUT"], "a route needs at least two waypoints"),
    ("", &["sweep", "--spec", "BLANKSPC", "--out", "OUT"], "missing field `controllers`"),
    // a route: one that leaves the pose sensor's range, a file that is no waypoint file, a
    // corner that does not fit
    ("", &["run", "--route", "FARWAY", "--out", "OUT"], "the pose sensor's message carries -32.77 to 32.77 m"),
    ("", &["run", "--route", "FILE", "--transport", "direct", "--out", "OUT"], "a-file: TOML parse error"),
    ("", &["run", "--route", "WAYPOINTS", "--transport", "direct", "--out", "OUT"], "the corner at waypoint 1 needs 0.500 m of a 0.300 m leg"),
    // what a transport cannot carry out, through the command (every member on every
    // transport: transport/mod.rs's unit test): a clock, a route client, a link fault over
    // SocketCAN, a direct sweep's sampled key at a listed value
    ("", &["run", "--transport", "direct", "--clock", "realtime", "--out", "OUT"], "--transport direct cannot carry out --clock realtime"),
    ("", &["run", "--route", "COMMITTED/lane-change.toml", "--route-client", "external", "--out", "OUT"], "in-process, --route-client external cannot be carried out"),
    ("[faults]\nlatency_s = 0.01\n", &["run", "--can", "vcan0", "--out", "OUT"], "over SocketCAN (vcan0) this run cannot carry out faults.latency_s"),
    ("", &["sweep", "--spec", "DSWEEP", "--out", "OUT"], "vary `faults.drop_rate` at 0.1: transport = \"direct\" cannot carry out faults.drop_rate"),
];

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut files = BTreeMap::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            files.insert(name, std::fs::read(e.path()).unwrap_or_default());
        }
    }
    files
}

fn run_case(dir: &Path, (text, args, needle): &Case, out_exists: bool) {
    let out = dir.join("out");
    let file = dir.join("a-file");
    std::fs::write(&file, "an earlier file\n").unwrap();
    let no_scenario = dir.join("no-scenario");
    std::fs::create_dir_all(&no_scenario).unwrap();
    std::fs::write(no_scenario.join("notes.txt"), "not a scenario\n").unwrap();
    let route = dir.join("route.toml");
    std::fs::write(
        &route,
        "[[waypoint]]\nx = 0\ny = 0\n[[waypoint]]\nx = 0.3\ny = 0\n[[waypoint]]\nx = 0.3\ny = 3\n",
    )
    .unwrap();
    let far = dir.join("far.toml");
    std::fs::write(
        &far,
        "[[waypoint]]\nx = 0\ny = 0\n[[waypoint]]\nx = 40\ny = 0\n",
    )
    .unwrap();
    let no_route = dir.join("no-route.csv");
    std::fs::write(&no_route, "x,y\n").unwrap();
    let no_spec = dir.join("no-spec.toml");
    std::fs::write(&no_spec, "").unwrap();
    let spec = dir.join("spec.toml");
    std::fs::write(
        &spec,
        "preset = \"paper-circle\"\ncontrollers = [\"vfo-eso\"]\nsamples = 2\nseed = 7\n[set]\nduration_s = 1.0\n",
    )
    .unwrap();
    let direct_spec = dir.join("direct-spec.toml");
    std::fs::write(
        &direct_spec,
        "controllers = [\"vfo-eso\"]\nsamples = 2\nseed = 7\ntransport = \"direct\"\n[[vary]]\nkey = \"faults.drop_rate\"\nchoice = [0.0, 0.1]\n",
    )
    .unwrap();
    if out_exists {
        std::fs::create_dir_all(&out).unwrap();
        // an earlier output of the command under test (another's is refused: atomic_outputs.rs)
        if args[0] == "run" {
            std::fs::write(out.join("log.csv"), "t,x\n0,1\n").unwrap();
        }
        std::fs::write(out.join("summary.json"), "{}\n").unwrap();
        std::fs::write(out.join("candump-vcan0.log"), "another program's\n").unwrap();
    }
    let before = (snapshot(&out), std::fs::read(&file).unwrap());
    let mut cmd: Vec<String> = args
        .iter()
        .map(|a| {
            a.replace("OUT", out.to_str().unwrap())
                .replace("FILE", file.to_str().unwrap())
                .replace("NOSCEN", no_scenario.to_str().unwrap())
                .replace("SPEC", spec.to_str().unwrap())
                .replace("WAYPOINTS", route.to_str().unwrap())
                .replace("FARWAY", far.to_str().unwrap())
                .replace("BLANKWAYS", no_route.to_str().unwrap())
                .replace("BLANKSPC", no_spec.to_str().unwrap())
                .replace("DSWEEP", direct_spec.to_str().unwrap())
                .replace("COMMITTED", concat!(env!("CARGO_MANIFEST_DIR"), "/routes"))
        })
        .collect();
    if !text.is_empty() {
        let scenario = dir.join("s.toml");
        std::fs::write(&scenario, text).unwrap();
        cmd.splice(
            1..1,
            ["--scenario".to_string(), scenario.display().to_string()],
        );
    }
    let o = Command::new(BIN).args(&cmd).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let what = format!("{text:?} {cmd:?} (output folder existed: {out_exists})");
    assert_eq!(o.status.code(), Some(1), "{what}: {err}");
    assert!(
        err.contains(needle),
        "{what}: `{err}` does not name `{needle}`"
    );
    assert!(!err.contains("panicked"), "{what}: {err}");
    assert_eq!(out.exists(), out_exists, "{what}: the output folder");
    assert!(
        (snapshot(&out), std::fs::read(&file).unwrap()) == before,
        "{what}: changed the output folder or the file"
    );
}

#[test]
fn every_bad_input_exits_1_names_the_key_or_flag_and_leaves_the_output_folder_as_it_was() {
    assert!(CASES.len() >= 60, "{} cases", CASES.len());
    for case in CASES {
        for out_exists in [false, true] {
            let dir = tempfile::tempdir().unwrap();
            run_case(dir.path(), case, out_exists);
        }
    }
}

/// `hil-sim sweep`'s options that change a run's row; every other option must be in
/// [`NEUTRAL_SWEEP_FLAGS`], so that a new option is classed before it can merge unnoticed.
const RESULT_SWEEP_FLAGS: &[(&str, &str, &str)] = &[("--max-plant-steps", "40000000", "10000000")];
const NEUTRAL_SWEEP_FLAGS: &[&str] = &[
    "--spec",
    "--out",
    "--jobs",
    "--shard",
    "--no-plots",
    "--help",
];

/// A merge refuses what one run could not give (issue 36, class 8): shards run with another
/// value of an option that changes results, and an `--out` that is one of its inputs.
#[test]
fn a_merge_refuses_shards_of_other_options_and_an_out_that_is_an_input() {
    let help = Command::new(BIN)
        .args(["sweep", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    for flag in help.split_whitespace().filter(|w| w.starts_with("--")) {
        let flag = flag.trim_end_matches([',', '.']);
        assert!(
            RESULT_SWEEP_FLAGS.iter().any(|(f, ..)| *f == flag)
                || NEUTRAL_SWEEP_FLAGS.contains(&flag),
            "sweep {flag}: does it change a run's row? Class it in this test"
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let spec = d.join("spec.toml");
    std::fs::write(
        &spec,
        "preset = \"line\"\ncontrollers = [\"vfo-eso\"]\nsamples = 2\nseed = 7\ntransport = \"direct\"\n[set]\nduration_s = 1.0\n",
    )
    .unwrap();
    let sweep = |shard: &str, extra: &[&str], out: &str| {
        let o = Command::new(BIN)
            .args([
                "sweep",
                "--no-plots",
                "--spec",
                spec.to_str().unwrap(),
                "--shard",
                shard,
            ])
            .args(extra)
            .arg("--out")
            .arg(d.join(out))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let merge = |inputs: &[&str], out: &str| {
        let mut cmd = Command::new(BIN);
        cmd.args(["sweep", "merge", "--no-plots"]);
        cmd.args(inputs.iter().map(|i| d.join(i)));
        let o = cmd.arg("--out").arg(d.join(out)).output().unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    for (flag, a, b) in RESULT_SWEEP_FLAGS {
        sweep("0/2", &[flag, a], "a0");
        sweep("1/2", &[flag, a], "a1");
        sweep("1/2", &[flag, b], "b1");
        // the same value merges; another one is refused, naming the option
        assert_eq!(merge(&["a0", "a1"], "same").0, Some(0), "{flag}");
        let (code, err) = merge(&["a0", "b1"], "mixed");
        assert_eq!(code, Some(1), "{flag}: {err}");
        let key = flag.trim_start_matches("--").replace('-', "_");
        assert!(
            err.contains(&format!("{key}: {b}")) && err.contains(&format!("{key}: {a}")),
            "{flag}: {err}"
        );
        assert!(!d.join("mixed").exists());
    }
    for input in ["a0", "a1"] {
        let before = snapshot(&d.join(input));
        let (code, err) = merge(&["a0", "a1"], input);
        assert_eq!(code, Some(1), "--out {input}: {err}");
        assert!(err.contains("it is the input"), "{err}");
        assert!(snapshot(&d.join(input)) == before, "--out {input} changed");
    }
}

/// The physical checks refuse only what no robot has: at their bounds the robot runs
/// (issue 36, class 11), and a run that never settles says so on stderr beside its null.
#[test]
fn a_robot_at_the_physical_bounds_runs_and_a_run_that_never_settles_says_so() {
    let dir = tempfile::tempdir().unwrap();
    for (text, settles) in [
        ("[vehicle]\ni = 67.875\n", true),
        ("[vehicle]\nmu_x = 0.5\n", true),
        ("[initial]\ny_m = 3\n", false),
    ] {
        let scenario = dir.path().join("s.toml");
        std::fs::write(&scenario, text).unwrap();
        let out = dir.path().join("out");
        let o = Command::new(BIN)
            .args(["run", "--no-plots", "--duration", "3", "--scenario"])
            .arg(&scenario)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{text}: {err}");
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        let note = "settling_time_s is null: the position error was";
        assert_eq!(summary["settling_time_s"].is_null(), !settles, "{text}");
        assert_eq!(err.contains(note), !settles, "{text}: {err}");
        assert_eq!(
            summary["null_reasons"]["settling_time_s"].is_string(),
            !settles,
            "{text}"
        );
    }
}

/// Every message helps (issue 36, class 10): a failed write to stdout names stdout, for every
/// command that prints its result there; and a parser's echo of a 100 kB line is cut to a
/// readable message.
#[test]
fn a_full_stdout_is_named_and_a_long_line_is_not_echoed_whole() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let spec = d.join("spec.toml");
    std::fs::write(
        &spec,
        "preset = \"line\"\ncontrollers = [\"vfo-eso\"]\nsamples = 1\nseed = 7\ntransport = \"direct\"\n[set]\nduration_s = 1.0\n",
    )
    .unwrap();
    let out = d.join("out").display().to_string();
    let sweep_out = d.join("sweep").display().to_string();
    let spec = spec.display().to_string();
    let printing: &[&[&str]] = &[
        &["keys"],
        &["eds"],
        &["run", "--duration", "1", "--no-plots", "--out", &out],
        &["sweep", "--no-plots", "--spec", &spec, "--out", &sweep_out],
        &["bench", "--repeat", "1"],
    ];
    for args in printing {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let o = Command::new(BIN).args(*args).stdout(full).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains("cannot write to stdout"), "{args:?}: {err}");
    }
    for (name, text) in [
        ("deep.toml", format!("x = {}\n", "[".repeat(100_000))),
        ("long.toml", format!("x = {}\n", "1".repeat(100_000))),
    ] {
        let file = d.join(name);
        std::fs::write(&file, text).unwrap();
        let o = Command::new(BIN)
            .args(["run", "--scenario"])
            .arg(&file)
            .args(["--out", &out])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(
            err.len() < 2000 && err.contains("more characters"),
            "{name}: {} bytes",
            err.len()
        );
    }
}

/// The file and the flags are checked as one (issue 36, class 2): for every flag that sets a
/// scenario key, a file whose value there is wrong runs when the flag gives a right one (the
/// flag is applied before anything is checked), a wrong flag is refused naming the flag, and
/// a file's key that needs the flag (a CiA 402 fault) runs with it.
#[test]
fn every_flag_is_checked_with_the_file_as_one_scenario() {
    // (flag, the key it sets, a wrong value in the file, a right value on the command line,
    // a wrong value on the command line that clap lets through)
    #[rustfmt::skip]
    let flags: &[(&str, &str, &str, &str, Option<&str>)] = &[
        ("--controller", "controller", "\"pid\"", "vfo-eso", None),
        ("--perturbation", "perturbation", "20", "0.5", Some("-3")),
        ("--duration", "duration_s", "-5", "1", Some("1e9")),
        ("--plant", "plant.model", "\"rigid\"", "reduced", None),
        ("--drive-profile", "drive_profile", "\"canopen\"", "cia402", None),
        ("--seed", "seed", "-1", "3", None),
    ];
    let help = Command::new(BIN).args(["run", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    let dir = tempfile::tempdir().unwrap();
    let run = |text: &str, args: &[&str]| {
        let file = dir.path().join("s.toml");
        std::fs::write(&file, text).unwrap();
        let o = Command::new(BIN)
            .args(["run", "--no-plots", "--scenario"])
            .arg(&file)
            .args(args)
            .arg("--out")
            .arg(dir.path().join("out"))
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    for (flag, key, wrong_in_file, right, wrong_flag) in flags {
        assert!(help.contains(flag), "{flag} is not a flag of run");
        let (table, leaf) = key.rsplit_once('.').unwrap_or(("", key));
        let short = if *key == "duration_s" {
            ""
        } else {
            "duration_s = 1\n"
        };
        let text = if table.is_empty() {
            format!("{short}{leaf} = {wrong_in_file}\n")
        } else {
            format!("{short}[{table}]\n{leaf} = {wrong_in_file}\n")
        };
        let (code, err) = run(&text, &[flag, right]);
        assert_eq!(
            code,
            Some(0),
            "{flag} {right} over {key} = {wrong_in_file}: {err}"
        );
        if let Some(bad) = wrong_flag {
            let (code, err) = run("duration_s = 1\n", &[flag, bad]);
            assert_eq!(code, Some(1), "{flag} {bad}: {err}");
            assert!(
                err.contains(&format!("({key} from {flag})")),
                "{flag} {bad}: {err}"
            );
        }
    }
    let reboot = "duration_s = 3\n[faults.drive_reboot]\ndrive = \"FR\"\nat_s = 2\n";
    assert_eq!(run(reboot, &["--drive-profile", "cia402"]).0, Some(0));
    let (code, err) = run(reboot, &[]);
    assert!(
        code == Some(1) && err.contains("s.toml: faults.drive_reboot: for CiA 402 drives only"),
        "{err}"
    );
    // a value refused for a flag's sake names both sources
    let (code, err) = run("[faults.emergency_stop]\nat_s = 4\n", &["--duration", "3"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("duration_s from --duration")
            && err.contains("faults.emergency_stop.at_s from"),
        "{err}"
    );
}
