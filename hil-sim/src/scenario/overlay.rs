//! A scenario file and the command line's flags laid over a preset's TOML form: the optional
//! tables a file may add, the keys of older forms and where they are now, and each refusal's
//! example as a file would write it.

use super::*;

/// Keys of older scenario forms and where they are now: the flat `[faults]` section before each
/// fault had its table, and `[gains]`/`[shaping]` before the controller's sections were
/// controller-core's [`Tuning`]. An entry ending in `.` or `_` moves every key it begins.
pub(super) const MOVED_KEYS: [(&str, &str); 31] = [
    ("faults.drive_silent_at_s", "faults.drive_silent.at_s"),
    ("faults.drive_fault_at_s", "faults.drive_fault.at_s"),
    ("faults.pose_dropout_start_s", "faults.pose_dropout.start_s"),
    ("faults.pose_dropout_end_s", "faults.pose_dropout.end_s"),
    ("faults.emergency_stop_at_s", "faults.emergency_stop.at_s"),
    ("faults.controller_dead_at_s", "faults.controller_dead.at_s"),
    ("faults.babbler_id", "faults.babbler.id"),
    ("faults.babbler_rate_hz", "faults.babbler.rate_hz"),
    ("faults.babbler_start_s", "faults.babbler.start_s"),
    ("faults.babbler_end_s", "faults.babbler.end_s"),
    ("faults.patch_x_min_m", "faults.patch.x_min_m"),
    ("faults.patch_x_max_m", "faults.patch.x_max_m"),
    ("faults.patch_y_min_m", "faults.patch.y_min_m"),
    ("faults.patch_y_max_m", "faults.patch.y_max_m"),
    ("faults.patch_mu_scale", "faults.patch.mu_scale"),
    ("faults.drive_silent", "faults.drive_silent.drive"),
    ("faults.drive_fault", "faults.drive_fault.drive"),
    ("faults.emergency_stop", "faults.emergency_stop.at_s"),
    ("faults.controller_dead", "faults.controller_dead.at_s"),
    ("gains.vfo.", "tuning.vfo."),
    ("gains.fl.", "tuning.fl."),
    ("gains.k_v", "tuning.velocity.k_eta[0]"),
    ("gains.k_w", "tuning.velocity.k_eta[1]"),
    ("gains.rho_", "tuning.smc.rho_"),
    ("shaping.force.", "tuning.velocity.force."),
    ("shaping.sigma_", "tuning.smc.sigma_"),
    ("shaping.eta_c_dot_tau_s", "tuning.velocity.eta_c_dot_tau_s"),
    ("shaping.smc_boundary_width", "tuning.smc.sign.width"),
    (
        "shaping.friction_boundary_width_mps",
        "tuning.velocity.friction_sign.width",
    ),
    ("gains.", "tuning."),
    ("shaping.", "tuning."),
];

/// The error for the first key of an older form at `full` (the whole table's, when `value`
/// is one), naming its place now.
pub(super) fn moved(full: &str, value: &toml::Value) -> Option<ScenarioError> {
    if let toml::Value::Table(t) = value {
        return t
            .iter()
            .find_map(|(k, v)| moved(&crate::bounds::join_key(full, k), v));
    }
    let now = renamed(&MOVED_KEYS, full)?;
    if !accepted(&now) {
        // a prefix's move gives a key there is no such key for: no hint to a key refused
        let section = now.split('.').next().unwrap_or_default();
        return Some(ScenarioError(format!(
            "`{full}` = {value}: a key of an older form with no place now (that form's keys are under [{section}] now; `hil-sim keys` lists them)"
        )));
    }
    Some(ScenarioError(format!(
        "`{full}` = {value}: this key is `{now}` now (see hil-sim/scenarios/README.md)"
    )))
}

/// Every key a scenario file may set, as one table: the preset's keys and the optional
/// tables' examples.
pub(super) fn all_keys() -> toml::Table {
    let mut all = Scenario::preset("paper-circle")
        .ok()
        .and_then(|sc| toml::Table::try_from(sc).ok())
        .unwrap_or_default();
    for (path, example) in optional_tables() {
        let mut at = &mut all;
        let mut parts = path.split('.').peekable();
        while let Some(part) = parts.next() {
            if parts.peek().is_none() {
                at.insert(part.to_string(), toml::Value::Table(example.clone()));
                break;
            }
            let next = at
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            let toml::Value::Table(t) = next else { break };
            at = t;
        }
    }
    all
}

/// Whether a scenario file may set the dotted `key` (`name[i]` an array's item).
pub(super) fn accepted(key: &str) -> bool {
    let all = toml::Value::Table(all_keys());
    let mut at = &all;
    for part in key.split('.') {
        let (name, index) = match part.strip_suffix(']').and_then(|p| p.split_once('[')) {
            Some((name, i)) => (name, i.parse::<usize>().ok()),
            None => (part, None),
        };
        let Some(next) = at.get(name) else {
            return false;
        };
        at = match index {
            Some(i) => match next.get(i) {
                Some(item) => item,
                None => return false,
            },
            None => next,
        };
    }
    true
}

/// `key` under the first pair of `table` that names it (`(from, to)`): an entry ending in `.`
/// or `_` renames every key it begins, any other the key itself.
pub(super) fn renamed(table: &[(&str, &str)], key: &str) -> Option<String> {
    table.iter().find_map(|(from, to)| {
        if from.ends_with(['.', '_']) {
            key.strip_prefix(from).map(|rest| format!("{to}{rest}"))
        } else {
            (key == *from).then(|| to.to_string())
        }
    })
}

/// `v` as a TOML table.
fn example<T: Serialize>(v: T) -> toml::Table {
    toml::Table::try_from(v).unwrap_or_default()
}

/// The optional tables a file may add where its preset has none, each as an example (which
/// gives its keys and their types; every key must be set).
pub(crate) fn optional_tables() -> Vec<(&'static str, toml::Table)> {
    let drive_at = DriveAt {
        drive: can_protocol::Drive::Fl,
        at_s: 0.0,
    };
    let at = At { at_s: 0.0 };
    let window = Window {
        start_s: 0.0,
        end_s: 0.0,
    };
    let babbler = Babbler {
        id: 1,
        rate_hz: 0.0,
        start_s: 0.0,
        end_s: 0.0,
    };
    let patch = Patch {
        x_min_m: 0.0,
        x_max_m: 0.0,
        y_min_m: 0.0,
        y_max_m: 0.0,
        mu_scale: 1.0,
    };
    vec![
        ("faults.drive_silent", example(drive_at)),
        ("faults.drive_fault", example(drive_at)),
        ("faults.pose_dropout", example(window)),
        ("faults.emergency_stop", example(at)),
        ("faults.controller_dead", example(at)),
        ("faults.controller_tx_refused", example(window)),
        ("faults.babbler", example(babbler)),
        ("faults.patch", example(patch)),
        ("faults.host_reset", example(at)),
        ("faults.host_silent", example(at)),
        (
            "goal",
            example(Goal {
                x_m: 0.0,
                y_m: 0.0,
                theta_rad: 0.0,
            }),
        ),
        (
            "teleop",
            example(Teleop {
                rate_hz: 20.0,
                steps: vec![],
            }),
        ),
        ("faults.drive_reboot", example(drive_at)),
        ("faults.drive_heartbeat_lost", example(drive_at)),
        (
            "faults.drive_late_boot",
            example(LateBoot {
                drive: can_protocol::Drive::Fl,
                boot_at_s: 0.0,
            }),
        ),
        (
            "faults.sdo_refused",
            example(SdoRefused {
                drive: can_protocol::Drive::Fl,
                index: 0,
                sub: 0,
            }),
        ),
    ]
}

/// Sets the dotted `key` of `table` to `value`, creating the tables on the way.
pub(crate) fn set_dotted(
    table: &mut toml::Table,
    key: &str,
    value: toml::Value,
) -> Result<(), ScenarioError> {
    let mut parts = key.split('.').peekable();
    let mut at = table;
    while let Some(part) = parts.next() {
        if parts.peek().is_none() {
            at.insert(part.to_string(), value);
            return Ok(());
        }
        let next = at
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let toml::Value::Table(t) = next else {
            return err(format!("`{key}`: `{part}` is a value, not a table"));
        };
        at = t;
    }
    Ok(())
}

/// A command-line flag that sets a scenario key.
pub struct Flag {
    /// The dotted key it sets.
    pub key: &'static str,
    /// The flag, as typed.
    pub flag: &'static str,
    pub value: toml::Value,
}

/// A value as a file would write it: a float that an f32 holds in its shortest f32 form
/// (0.2, not the 0.20000000298023224 its f64 widening prints).
fn as_written(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) if (*x as f32) as f64 == *x => {
            let short = (*x as f32).to_string();
            if short.contains(['.', 'e', 'i', 'N']) {
                short
            } else {
                format!("{short}.0")
            }
        }
        other => other.to_string(),
    }
}

/// An optional table's example with values a scenario of 3 s takes: its windows inside the
/// run, its rates above 0, velocity mode with a set-point (the tests of every optional table).
#[cfg(test)]
pub(crate) fn valid_example(mut t: toml::Table) -> toml::Table {
    for (k, v) in t.iter_mut() {
        let x = match k.as_str() {
            "start_s" => 0.5,
            "end_s" | "at_s" | "boot_at_s" | "x_max_m" | "y_max_m" => 1.0,
            "mu_scale" => 0.5,
            "rate_hz" => 20.0,
            "steps" => {
                *v = toml::Value::Array(vec![toml::Value::Table(
                    "at_s = 0.5\nv_mps = 0.1\nw_radps = 0.0\n".parse().unwrap(),
                )]);
                continue;
            }
            _ => continue,
        };
        *v = toml::Value::Float(x);
    }
    t
}

/// Overlays `user` onto `base`, naming the first key that `base` does not have or whose type
/// differs. Integers are accepted where a float is expected. A trajectory of another `kind`
/// replaces the preset's trajectory whole.
pub(super) fn merge(
    base: &mut toml::Table,
    user: &toml::Table,
    path: &str,
) -> Result<(), ScenarioError> {
    for (key, value) in user {
        let full = crate::bounds::join_key(path, key);
        if !base.contains_key(key) {
            let optional = optional_tables().into_iter().find(|(p, _)| *p == full);
            if let Some(e) = moved(&full, value).filter(|_| optional.is_none() || !value.is_table())
            {
                return Err(e);
            }
            if let Some((_, example)) = optional {
                let toml::Value::Table(user) = value else {
                    return err(format!("`{full}` = {value}: must be a table"));
                };
                let mut filled = example.clone();
                merge(&mut filled, user, &full)?;
                if let Some(missing) = example.keys().find(|k| !user.contains_key(*k)) {
                    let keys: Vec<&str> = example.keys().map(|k| k.as_str()).collect();
                    return err(format!(
                        "`{full}.{missing}` is missing: a [{full}] table sets {}",
                        keys.join(", ")
                    ));
                }
                base.insert(key.clone(), toml::Value::Table(filled));
                continue;
            }
        }
        let Some(slot) = base.get_mut(key) else {
            let mut known: Vec<&str> = base.keys().map(|k| k.as_str()).collect();
            let optional = optional_tables();
            let under = format!("{path}.");
            known.extend(
                optional
                    .iter()
                    .filter_map(|(p, _)| p.strip_prefix(under.as_str()))
                    .filter(|k| !base.contains_key(*k)),
            );
            return err(format!(
                "unknown key `{full}` (known here: {})",
                known.join(", ")
            ));
        };
        match (slot, value) {
            (toml::Value::Table(b), toml::Value::Table(u)) => {
                let new_kind = u.get("kind").filter(|k| Some(*k) != b.get("kind"));
                if full == "trajectory" && new_kind.is_some() {
                    *b = u.clone();
                } else {
                    merge(b, u, &full)?;
                }
            }
            (slot @ toml::Value::Float(_), toml::Value::Integer(i)) => {
                *slot = toml::Value::Float(*i as f64)
            }
            (slot, value) if slot.same_type(value) => *slot = value.clone(),
            (slot, value) => {
                let ty = slot.type_str();
                let article = if ty.starts_with(['a', 'e', 'i', 'o', 'u']) {
                    "an"
                } else {
                    "a"
                };
                return err(format!(
                    "`{full}` = {value}: expected {article} {ty} like {}",
                    as_written(slot)
                ));
            }
        }
    }
    Ok(())
}
