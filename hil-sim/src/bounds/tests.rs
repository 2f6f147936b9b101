use super::*;
use crate::scenario::{Scenario, PRESETS};
use controller_core::Path;

fn numeric_keys(table: &toml::Table, path: &str, out: &mut Vec<String>) {
    for (key, value) in table {
        let full = join_key(path, key);
        match value {
            toml::Value::Table(t) => numeric_keys(t, &full, out),
            toml::Value::Array(items) => {
                for item in items {
                    if let toml::Value::Table(t) = item {
                        numeric_keys(t, &full, out);
                    }
                }
                out.extend((0..items.len()).map(|i| format!("{full}[{i}]")));
                out.push(full)
            }
            toml::Value::Float(_) | toml::Value::Integer(_) => out.push(full),
            _ => {}
        }
    }
}

/// Every optional fault table set, at values inside their ranges.
fn with_every_fault(sc: &mut Scenario) {
    use crate::scenario::{At, DriveAt, Window};
    let f = &mut sc.faults;
    let at = At { at_s: 1.0 };
    let drive_at = DriveAt {
        drive: can_protocol::Drive::Fl,
        at_s: 1.0,
    };
    (f.drive_silent, f.drive_fault) = (Some(drive_at), Some(drive_at));
    (f.drive_reboot, f.drive_heartbeat_lost) = (Some(drive_at), Some(drive_at));
    (f.host_reset, f.host_silent) = (Some(at), Some(at));
    f.drive_late_boot = Some(crate::scenario::LateBoot {
        drive: can_protocol::Drive::Fl,
        boot_at_s: 1.0,
    });
    f.sdo_refused = Some(crate::scenario::SdoRefused {
        drive: can_protocol::Drive::Fl,
        index: 0x6060,
        sub: 0,
    });
    (f.emergency_stop, f.controller_dead) = (Some(at), Some(at));
    f.pose_dropout = Some(Window {
        start_s: 1.0,
        end_s: 2.0,
    });
    f.controller_tx_refused = f.pose_dropout;
    f.babbler = Some(crate::nodes::babbler::Babbler {
        id: 1,
        rate_hz: 100.0,
        start_s: 1.0,
        end_s: 2.0,
    });
    f.patch = Some(crate::world::Patch {
        x_min_m: 0.0,
        x_max_m: 1.0,
        y_min_m: 0.0,
        y_max_m: 1.0,
        mu_scale: 0.5,
    });
    sc.goal = Some(crate::scenario::Goal {
        x_m: 1.0,
        y_m: 0.0,
        theta_rad: 0.0,
    });
    sc.teleop = Some(crate::scenario::Teleop {
        rate_hz: 20.0,
        steps: vec![crate::scenario::Setpoint {
            at_s: 0.0,
            v_mps: 0.5,
            w_radps: 0.3,
        }],
    });
}

#[test]
fn every_key_of_every_preset_and_path_has_a_range_that_its_preset_value_is_in() {
    let mut seen = vec![];
    for name in PRESETS {
        let mut sc = Scenario::preset(name).unwrap();
        with_every_fault(&mut sc);
        for path in [Path::PAPER_CIRCLE, Path::FIGURE_EIGHT, Path::LINE] {
            sc.trajectory = path;
            let t = toml::Table::try_from(&sc).unwrap();
            check(&t, &t).unwrap_or_else(|e| panic!("{name}: {e}"));
            numeric_keys(&t, "", &mut seen);
        }
    }
    for r in keys() {
        assert!(
            seen.iter().any(|k| k == r.key),
            "{} is no scenario key",
            r.key
        );
    }
}

#[test]
fn a_key_out_of_its_range_is_named_with_its_range_and_unit() {
    let t: toml::Table = "perturbation = -1\n[trajectory]\nradius = 1e6\n"
        .parse()
        .unwrap();
    let e = check(&t, &t).unwrap_err().to_string();
    assert_eq!(e, "perturbation = -1: must be in (-1, 10] (plant = (1 + p) x the model; -1 would be a massless plant)");
    assert_eq!(range_of("seed").unwrap().range.to_string(), ">= 0");
}

/// `v` at the dotted `key` of `t`, in the type the key has there: `a.b[1]` is element 1
/// of the array `b`, an array of numbers named whole takes `v` in every element, and an
/// array of tables is entered at its first (`teleop.steps.at_s`). False when `t` has no
/// such key.
fn set(t: &mut toml::Table, key: &str, v: f64) -> bool {
    let (path, last) = key.rsplit_once('.').unwrap_or(("", key));
    let mut at = t;
    for part in path.split('.').filter(|p| !p.is_empty()) {
        let next = match at.get_mut(part) {
            Some(toml::Value::Table(t)) => t,
            Some(toml::Value::Array(items)) => match items.first_mut() {
                Some(toml::Value::Table(t)) => t,
                _ => return false,
            },
            _ => return false,
        };
        at = next;
    }
    let (name, index) = match last.split_once('[') {
        Some((name, i)) => (
            name,
            Some(i.trim_end_matches(']').parse::<usize>().unwrap()),
        ),
        None => (last, None),
    };
    let typed = |old: &toml::Value| match old {
        toml::Value::Integer(_) => toml::Value::Integer(v as i64),
        _ => toml::Value::Float(v),
    };
    match (at.get_mut(name), index) {
        (Some(toml::Value::Array(items)), Some(i)) if i < items.len() => {
            items[i] = typed(&items[i]);
        }
        (Some(toml::Value::Array(items)), None) => {
            items.iter_mut().for_each(|x| *x = typed(x));
        }
        (Some(old), None) if old.is_integer() || old.is_float() => *old = typed(old),
        _ => return false,
    }
    true
}

/// Scenario files that the simulator takes, which between them hold every key: every
/// preset on every path, and the circle with each optional table (with CiA 402 drives,
/// which every fault table may have).
fn bases() -> Vec<toml::Table> {
    let mut out = vec![];
    for name in PRESETS {
        for path in [Path::PAPER_CIRCLE, Path::FIGURE_EIGHT, Path::LINE] {
            let mut sc = Scenario::preset(name).unwrap();
            sc.trajectory = path;
            out.push(toml::Table::try_from(&sc).unwrap());
        }
    }
    for (key, example) in crate::scenario::optional_tables() {
        let mut t = toml::Table::try_from(Scenario::preset("paper-circle").unwrap()).unwrap();
        t.insert("drive_profile".into(), "cia402".into());
        let table = toml::Value::Table(crate::scenario::valid_example(example));
        crate::scenario::set_dotted(&mut t, key, table).unwrap();
        out.push(t);
    }
    for t in &out {
        let text = toml::to_string(t).unwrap();
        Scenario::from_toml(&text, "paper-circle").unwrap_or_else(|e| panic!("{e}\n{text}"));
    }
    out
}

/// Every key, the simulator's and the node's, at each of its inclusive ends, as a file
/// writes it: the scenario takes it at its range (what else refuses it, a check across
/// keys, is not this class). The node's keys are stored as f32 and checked again from the
/// scenario's own fields, where 0.02 came back as 0.019999999552965164 and was refused
/// under the f64 bound; an integer key is written as an integer.
#[test]
fn every_key_is_taken_at_each_inclusive_end_of_its_range() {
    let bases = bases();
    let mut ends = 0;
    for r in keys() {
        let mut held = false;
        for base in &bases {
            for edge in [r.range.min, r.range.max] {
                let Some(Edge::In(v)) = edge else { continue };
                let mut t = base.clone();
                if !set(&mut t, r.key, v) {
                    continue;
                }
                held = true;
                let text = toml::to_string(&t).unwrap();
                if let Err(e) = Scenario::from_toml(&text, "paper-circle") {
                    let e = e.to_string();
                    // the range's own refusal names the key and the range
                    let refused = format!(": must be {}", r.range);
                    assert!(
                        !(e.contains(r.key) && e.contains(&refused)),
                        "{} = {v}: {e}",
                        r.key
                    );
                }
                ends += 1;
            }
        }
        assert!(held, "{}: no scenario file of the tests holds it", r.key);
    }
    assert!(ends >= 300, "{ends} ends");
}

#[test]
fn the_readme_lists_the_table() {
    let readme = include_str!("../../scenarios/README.md");
    assert!(
            readme.contains(&markdown()),
            "hil-sim/scenarios/README.md does not have the current key table: paste the output of `hil-sim keys`"
        );
}

/// The user's value is held to its range as written, the preset's as the scenario stores it,
/// in one pass over the merged file: 0.019999999 for `vehicle.r` is under its 0.02 though its
/// f32 is the very f32 of 0.02 (which the preset's own 0.02 reads back as, and is taken).
#[test]
fn the_users_value_is_checked_as_written_and_the_presets_as_stored() {
    let e = Scenario::from_toml("[vehicle]\nr = 0.019999999\n", "line")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("vehicle.r = 0.019999999: must be in [0.02, 1]"),
        "{e}"
    );
    assert_eq!("0.019999999".parse::<f32>(), Ok(0.02_f32));
    let mut sc = Scenario::preset("line").unwrap();
    sc.vehicle.r = 0.02;
    let t = toml::Table::try_from(&sc).unwrap();
    check(&t, &toml::Table::new()).unwrap();
    assert!(
        check(&t, &t).is_err(),
        "0.02's f32 read back is under 0.02 as written"
    );
}
