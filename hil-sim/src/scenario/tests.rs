use super::*;
use overlay::{accepted, all_keys, moved, MOVED_KEYS};

/// The dotted keys of `t` (`name[i]` for an array's items), each with its path.
fn dotted_keys(t: &toml::Table, path: &str, out: &mut Vec<String>) {
    for (k, v) in t {
        let full = crate::bounds::join_key(path, k);
        match v {
            toml::Value::Table(inner) => dotted_keys(inner, &full, out),
            toml::Value::Array(items) => {
                for i in 0..items.len() {
                    out.push(format!("{full}[{i}]"));
                }
                out.push(full);
            }
            _ => out.push(full),
        }
    }
}

/// Every scenario file the repository has is taken, the VM suite's too (its
/// teleop-deadman case has no set-point of its own: cansend types them). Waypoint files
/// are routes, not scenarios.
#[test]
fn every_committed_scenario_file_is_taken() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut taken = 0;
    for dir in [
        "hil-sim/scenarios",
        "hil-sim/scenarios/faults",
        "tests/vcan-hil",
    ] {
        for entry in std::fs::read_dir(root.join(dir)).unwrap().flatten() {
            let path = entry.path();
            let text = std::fs::read_to_string(&path).unwrap_or_default();
            if path.extension().is_none_or(|e| e != "toml") || text.contains("[[waypoint]]") {
                continue;
            }
            let sc = Scenario::from_file_and_flags(Some(&path), &[], "paper-circle");
            assert!(sc.is_ok(), "{}: {:?}", path.display(), sc.err());
            taken += 1;
        }
    }
    assert!(taken >= 15, "{taken} files");
}

/// A value of the wrong type at every key a file may set is refused with an example as a
/// file would write it and the right article (issue 36, class 10: "expected a integer",
/// "like 0.20000000298023224").
#[test]
fn every_key_of_the_wrong_type_is_refused_with_a_clean_example() {
    let mut keys = vec![];
    dotted_keys(&all_keys(), "", &mut keys);
    let mut checked = 0;
    for key in keys
        .iter()
        .filter(|k| !k.contains('[') && !k.starts_with("trajectory"))
    {
        let (table, leaf) = key.rsplit_once('.').unwrap_or(("", key));
        let wrong = if accepted_string(key) {
            "true"
        } else {
            "\"x\""
        };
        let text = if table.is_empty() {
            format!("{leaf} = {wrong}\n")
        } else {
            format!("[{table}]\n{leaf} = {wrong}\n")
        };
        let Err(e) = Scenario::from_toml(&text, "paper-circle") else {
            panic!("{key} = {wrong}: taken");
        };
        let e = e.to_string();
        if !e.contains("expected") {
            continue; // an optional table's missing key, named as such
        }
        assert!(
            !e.contains(" a integer") && !e.contains(" a array"),
            "{key}: {e}"
        );
        // an f32 printed through its f64 widening: longer than its own shortest form
        let noisy = e.split(|c: char| !c.is_ascii_digit() && c != '.').any(|w| {
            let long = w.split_once('.').is_some_and(|(_, frac)| frac.len() > 9);
            long && w.parse::<f64>().is_ok_and(|x| (x as f32) as f64 == x)
        });
        assert!(!noisy, "{key}: {e}");
        checked += 1;
    }
    assert!(checked > 100, "{checked} keys");
}

/// Whether the default (or example) value at `key` is a string.
fn accepted_string(key: &str) -> bool {
    let all = toml::Value::Table(all_keys());
    key.split('.')
        .try_fold(&all, |at, part| at.get(part))
        .is_some_and(toml::Value::is_str)
}

/// Every hint of an older form's key names a key the program accepts (issue 36, class
/// 10): each exact entry's target, and through each prefix entry every key now under its
/// target, while a key with no place now gets no hint (`gains.k_c` had pointed to
/// `tuning.k_c`, refused as unknown).
#[test]
fn every_moved_key_hint_names_a_key_the_program_accepts() {
    let mut keys = vec![];
    dotted_keys(&all_keys(), "", &mut keys);
    assert!(keys.len() > 100, "{} keys", keys.len());
    let value = toml::Value::Float(1.0);
    let hint = |old: &str| moved(old, &value).map(|e| e.to_string());
    let mut hinted = 0;
    for (from, to) in MOVED_KEYS {
        let olds: Vec<String> = if from.ends_with(['.', '_']) {
            let under: Vec<String> = keys
                .iter()
                .filter_map(|k| k.strip_prefix(to).map(|rest| format!("{from}{rest}")))
                .collect();
            assert!(!under.is_empty(), "{from} -> {to}: no key is there now");
            under
        } else {
            vec![from.to_string()]
        };
        for old in olds.iter().chain([&format!("{from}no_such_key")]) {
            let Some(text) = hint(old) else { continue };
            match text.split_once("this key is `") {
                Some((_, rest)) => {
                    let now = rest.split('`').next().unwrap_or_default();
                    assert!(
                        accepted(now),
                        "`{old}`'s hint names `{now}`, which is refused"
                    );
                    hinted += 1;
                }
                None => assert!(text.contains("no place now"), "{old}: {text}"),
            }
        }
    }
    assert!(hinted > 40, "{hinted} hints");
    let e = hint("gains.k_c").unwrap();
    assert!(
        e.contains("no place now") && !e.contains("tuning.k_c"),
        "{e}"
    );
}

#[test]
fn every_preset_is_valid_and_round_trips_through_toml() {
    for name in PRESETS {
        let sc = Scenario::preset(name).unwrap();
        sc.validate().unwrap();
        let text = toml::to_string(&sc).unwrap();
        assert_eq!(Scenario::from_toml(&text, "line").unwrap(), sc, "{name}");
    }
}

#[test]
fn a_file_overrides_the_preset() {
    let sc = Scenario::from_toml(
            "controller = \"vfo-smc\"\nperturbation = 0.3\nduration_s = 12\n[vehicle]\nm = 160\n[plant]\nmodel = \"reduced\"\n",
            "paper-circle",
        )
        .unwrap();
    assert_eq!(sc.controller, ControllerKind::VfoSmc);
    assert_eq!(
        (sc.perturbation, sc.duration_s, sc.vehicle.m),
        (0.3, 12.0, 160.0)
    );
    assert_eq!(sc.plant.model, PlantModel::Reduced);
    assert_eq!(
        sc.tuning.vfo,
        controller_core::presets::VFO_GAINS,
        "untouched keys keep the preset's values"
    );
    let eight = Scenario::from_toml(
        "[trajectory]\nkind = \"figure-eight\"\ncenter = [0, 0]\nhalf_width = 2.0\nperiod = 30\n",
        "paper-circle",
    )
    .unwrap();
    assert!(matches!(eight.trajectory, Path::FigureEight { period, .. } if period == 30.0));
}

#[test]
fn a_key_of_an_older_form_names_its_place_now() {
    for (text, now) in [
        (
            "[gains.vfo]\nk_1 = 4\n",
            "`gains.vfo.k_1` = 4: this key is `tuning.vfo.k_1` now",
        ),
        ("[gains]\nk_w = 8\n", "`tuning.velocity.k_eta[1]`"),
        ("[gains]\nrho_w = 8\n", "`tuning.smc.rho_w`"),
        (
            "[shaping.sigma_v]\nlimit = 3\n",
            "`tuning.smc.sigma_v.limit`",
        ),
        (
            "[shaping]\nsmc_boundary_width = 0.1\n",
            "`tuning.smc.sign.width`",
        ),
        (
            "[faults]\ndrive_silent = \"fl\"\n",
            "`faults.drive_silent.drive`",
        ),
        (
            "[faults]\nbabbler_rate_hz = 10\n",
            "`faults.babbler.rate_hz`",
        ),
    ] {
        let e = Scenario::from_toml(text, "line").unwrap_err().to_string();
        assert!(e.contains(now), "`{text}` gave `{e}`");
    }
}

#[test]
fn errors_name_the_bad_key_or_value() {
    let cases = [
        ("[vehicle]\nmass = 3\n", "vehicle.mass"),
        ("[plant.tyre]\nmu_peak = \"high\"\n", "plant.tyre.mu_peak"),
        ("[vehicle]\nm = -150\n", "vehicle.m"),
        ("controller = \"pid\"\n", "controller"),
        ("perturbation = -2\n", "perturbation"),
        (
            "[tuning.velocity.force]\nlimit = 0\n",
            "tuning.velocity.force.limit",
        ),
        ("[tuning.velocity]\ntau_max = 200\n", "drive.tau_max_nm"),
        ("[tuning.smc.sign]\nwidth = -1\n", "tuning.smc.sign.width"),
        ("[tuning.velocity]\nk_eta = [10]\n", "tuning.velocity.k_eta"),
        ("[noise]\nposition_m = -0.1\n", "noise.position_m"),
        ("preset = \"square\"\n", "square"),
        ("[plant]\nmodel = \"rigid\"\n", "rigid"),
        ("duration_s = [1]\n", "duration_s"),
    ];
    for (text, needle) in cases {
        let e = Scenario::from_toml(text, "paper-circle")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(needle),
            "`{text}` gave `{e}`, which does not name `{needle}`"
        );
    }
}

#[test]
fn a_bus_run_needs_its_schedule_to_fit_the_bus_and_a_direct_run_does_not() {
    let sc = |text: &str| Scenario::from_toml(text, "paper-circle").unwrap();
    // the paper's 1 kHz on 1 Mbit/s fits both profiles (59.7 % and 56.2 % worst case)
    assert!(sc("").check_schedule_fits_the_bus().is_ok());
    assert!(sc("drive_profile = \"cia402\"\n")
        .check_schedule_fits_the_bus()
        .is_ok());
    let refused = |text: &str| {
        let s = sc(text);
        s.check_schedule_fits_the_bus().unwrap_err().to_string()
    };
    let e = refused("[bus]\nbitrate_bps = 500000\n");
    // the figures the message gives are can-protocol's bus-load arithmetic's
    let load = can_protocol::bus_load::load(1000.0, 500_000.0);
    let rate = can_protocol::bus_load::max_control_rate(500_000.0, 1.0);
    assert!(
        e.contains("bus.bitrate_bps = 500000: the native schedule")
            && e.contains(&format!("({:.0} % of it)", 100.0 * load))
            && e.contains(&format!("control_rate_hz to at most {:.0}", rate.floor())),
        "{e}"
    );
    let e = refused("drive_profile = \"cia402\"\n[bus]\nbitrate_bps = 500000\n");
    assert!(e.contains("the CiA 402 schedule on FDCAN1"), "{e}");
    let e = refused("control_rate_hz = 2000\n");
    assert!(e.contains("more than classic CAN's 1 Mbit/s"), "{e}");
    // the direct transport has no bus: 2 kHz runs there
    let fast = sc("control_rate_hz = 2000\nduration_s = 1\n");
    let run = crate::transport::direct::simulate(&fast, |_| {}).unwrap();
    assert_eq!(run.rows.len(), 2000);
}
