//! The command line: bad interfaces and bad values are clear errors, not panics.

use std::process::Command;

fn run(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_firmware-host"))
        .args(args)
        .output()
        .expect("firmware-host runs");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_can_interface_that_does_not_exist_is_a_clear_error() {
    let (code, stderr) = run(&["--can", "nosuchcan7", "--duration", "1"]);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        stderr.starts_with("firmware-host: cannot open CAN interface `nosuchcan7`: "),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn the_hint_tells_a_missing_interface_from_a_kernel_without_can() {
    let (_, stderr) = run(&["--can", "nosuchcan7", "--duration", "1"]);
    // the kernel's own word, after the attempt (which loads the can module if there is one)
    let kernel_has_can = std::path::Path::new("/proc/net/can").exists();
    if kernel_has_can {
        assert!(
            stderr.contains("ip link add dev nosuchcan7 type vcan"),
            "{stderr}"
        );
    } else {
        assert!(
            stderr.contains("this kernel has no SocketCAN") && !stderr.contains("ip link add"),
            "{stderr}"
        );
    }
}

#[test]
fn a_fifo_priority_out_of_1_to_99_is_refused_by_the_parser() {
    for p in ["0", "100"] {
        let (code, stderr) = run(&["--can", "vcan0", "--fifo", p]);
        assert_eq!(code, Some(2), "{stderr}");
        assert!(stderr.contains("--fifo"), "{stderr}");
    }
}

#[test]
fn bad_rates_and_durations_are_named() {
    for (args, needle) in [
        (["--can", "vcan0", "--rate", "0"], "--rate 0 Hz"),
        (["--can", "vcan0", "--rate", "NaN"], "--rate NaN Hz"),
        (
            ["--can", "vcan0", "--duration=-1", "--rate=1000"],
            "--duration -1 s",
        ),
        (
            ["--can", "vcan0", "--report-every", "0"],
            "--report-every 0 s",
        ),
        (
            ["--can", "vcan0", "--report-every", "NaN"],
            "--report-every NaN s",
        ),
        (
            ["--can", "", "--rate", "1000"],
            "--can ``: a Linux interface name has 1 to 15 characters",
        ),
        (
            ["--can", "a-name-of-16-chr", "--rate", "1000"],
            "1 to 15 characters",
        ),
        (["--can", "a b", "--rate", "1000"], "1 to 15 characters"),
        (["--can", "vcan0", "--rate", "-5"], "--rate -5 Hz"),
        (["--can", "vcan0", "--duration", "-1"], "--duration -1 s"),
        (
            ["--can", "vcan0", "--report-every", "-1"],
            "--report-every -1 s",
        ),
        (
            ["--can", "vcan0", "--summary", "/nonexistent/s.json"],
            "--summary",
        ),
        (["--can", "vcan0", "--summary", "/tmp"], "--summary"),
    ] {
        let (code, stderr) = run(&args);
        assert_eq!(code, Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}

#[test]
fn the_bus_count_must_match_the_drive_profile() {
    for (args, needle) in [
        (
            &["--drive-profile", "cia402", "--can", "vcan0"][..],
            "give FDCAN2's (FR and RR) with --can2",
        ),
        (
            &["--can", "vcan0", "--can2", "vcan1"][..],
            "--can2 vcan1: native drives are all on --can",
        ),
        (
            &[
                "--drive-profile",
                "cia402",
                "--can",
                "vcan0",
                "--can2",
                "a b",
            ][..],
            "--can2 `a b`",
        ),
        (&["--drive-profile", "ssmr", "--can", "vcan0"][..], "ssmr"),
        (
            &["--can", "vcan0", "--on-lost-controller", "torque-off"][..],
            "for --drive-profile cia402 only",
        ),
        (
            &[
                "--drive-profile",
                "cia402",
                "--can",
                "vcan0",
                "--can2",
                "vcan1",
                "--on-lost-controller",
                "coast",
            ][..],
            "coast",
        ),
    ] {
        let (code, stderr) = run(args);
        assert!(matches!(code, Some(1) | Some(2)), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}

/// `ssmr-param route FILE --dry-run`: the plan checked as the node checks it, no bus; a route
/// the node would refuse is named with its waypoint, exit 1.
#[test]
fn a_route_is_planned_and_checked_without_a_bus_and_a_bad_one_is_named() {
    let bin = env!("CARGO_BIN_EXE_ssmr-param");
    let warehouse = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../hil-sim/routes/warehouse-loop.toml"
    );
    let out = Command::new(bin)
        .args(["route", warehouse, "--dry-run"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    // 27 m round a 10 x 4 m rectangle, in half-second segments or longer
    let segments: usize = stdout
        .split(" segments")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert!((100..=200).contains(&segments), "{stdout}");
    assert!(
        stdout.contains("every segment passes the node's checks"),
        "{stdout}"
    );
    let dir = std::env::temp_dir().join(format!("ssmr-route-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("tight.csv");
    std::fs::write(&bad, "x,y\n0,0\n0.3,0\n0.3,3\n").unwrap();
    let out = Command::new(bin)
        .args(["route", bad.to_str().unwrap(), "--dry-run"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("the corner at waypoint 1 needs 0.500 m of a 0.300 m leg"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn drive_prints_its_frames_without_a_bus_and_names_what_it_refuses() {
    let bin = env!("CARGO_BIN_EXE_ssmr-param");
    let drive = |args: &[&str]| {
        let out = Command::new(bin).arg("drive").args(args).output().unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    // half a second at 20 Hz, after the start: Select(Velocity) and Start, then 10 set-points
    let (code, stdout, stderr) =
        drive(&["0.5", "-0.3", "--seconds", "0.5", "--start", "--dry-run"]);
    assert_eq!(code, Some(0), "{stderr}");
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 12, "{stdout}");
    assert!(lines[..2].iter().all(|l| l.starts_with("050#")), "{stdout}");
    // each decodes as the set-point, its counter rolling
    let mut rx = can_protocol::Receiver::new(1);
    for line in &lines[2..] {
        let (id, hex) = line.split_once('#').unwrap();
        assert_eq!(id, "051");
        let data: Vec<u8> = (0..hex.len())
            .step_by(2)
            .map(|k| u8::from_str_radix(&hex[k..k + 2], 16).unwrap())
            .collect();
        let id = embedded_can::StandardId::new(0x051).unwrap();
        let f = <can_protocol::CanFrame as embedded_can::Frame>::new(id, &data).unwrap();
        match rx.receive(&f).unwrap().message {
            can_protocol::Message::VelocityCommand(v) => {
                assert!((v.v_mps - 0.5).abs() < 1e-3 && (v.w_radps + 0.3).abs() < 1e-3)
            }
            m => panic!("{m:?}"),
        }
    }
    for (args, want) in [
        (
            &["3.5", "0", "--dry-run"][..],
            "v = 3.5 m/s: must be within +-3 m/s",
        ),
        (&["0", "9", "--dry-run"][..], "w = 9 rad/s"),
        (
            &["0.2", "0", "--rate", "100", "--dry-run"][..],
            "--rate 100: must be in [10, 50]",
        ),
        (&["0.2", "--dry-run"][..], "both V and W"),
    ] {
        let (code, _, stderr) = drive(args);
        assert_eq!(code, Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains(want), "{args:?}: {stderr}");
    }
}
