//! The allowed range of every numeric scenario key: [`check`] validates a scenario against it
//! before anything is allocated or simulated, and the scenario README lists it (`hil-sim keys`
//! prints the same Markdown). A key without a row is refused, so a new key cannot arrive
//! without its range.
//!
//! The controller node's keys (the vehicle model, the tuning, traction, the drives' limits)
//! come from the node's own table, `firmware::params::TABLE`, which the node checks a set
//! against; [`KEYS`] adds only the simulator's own (the plant, the run, noise, faults).
//!
//! Ranges apply to the value as written. The keys marked `x (1 + p)` are the controller's
//! nominal values; the plant gets them times (1 + perturbation), p in (-1, 10].

use crate::error::ScenarioError;

/// Shortest run, s: the crab floor's moving average needs that much (issue 16: a 0.4 ms run
/// gave a summary of zeros that read as perfect tracking).
pub const MIN_DURATION_S: f64 = crate::metrics::CRAB_AVERAGE_S;
use std::fmt::Write as _;

use controller_core::range::{Edge, Range};
use Edge::{Ex, In};

/// A numeric key's allowed values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeyRange {
    /// Dotted TOML key; an array's elements are each checked against it.
    pub key: &'static str,
    pub range: Range<f64>,
    /// Unit, or `-` for a dimensionless number.
    pub unit: &'static str,
    /// Where the bounds come from.
    pub why: &'static str,
    /// The plant's value is this times (1 + perturbation).
    pub perturbed: bool,
    /// The node's keys: the range as the node checks a stored f32 (`Param::range32`), what a
    /// value read back from a scenario's own fields is held to.
    pub range32: Option<Range<f32>>,
}

const fn k(
    key: &'static str,
    min: Edge<f64>,
    max: Edge<f64>,
    unit: &'static str,
    why: &'static str,
) -> KeyRange {
    KeyRange {
        key,
        range: Range::new(min, max),
        unit,
        why,
        perturbed: false,
        range32: None,
    }
}

/// A key bounded below only.
const fn k_from(
    key: &'static str,
    min: Edge<f64>,
    unit: &'static str,
    why: &'static str,
) -> KeyRange {
    KeyRange {
        key,
        range: Range::from(min),
        unit,
        why,
        perturbed: false,
        range32: None,
    }
}

/// A key whose plant value is (1 + p) times the value written.
const fn kp(
    key: &'static str,
    min: Edge<f64>,
    max: Edge<f64>,
    unit: &'static str,
    why: &'static str,
) -> KeyRange {
    KeyRange {
        perturbed: true,
        ..k(key, min, max, unit, why)
    }
}

/// The simulator's own numeric keys with their ranges; [`keys`] adds the node's.
#[rustfmt::skip]
pub const KEYS: &[KeyRange] = &[
    k("perturbation", Ex(-1.0), In(10.0), "-", "plant = (1 + p) x the model; -1 would be a massless plant"),
    k("duration_s", In(MIN_DURATION_S), In(86_400.0), "s", "at least the crab floor's 1 s average; at most a day"),
    k("control_rate_hz", In(50.0), In(20_000.0), "Hz", "the paper's 1 kHz within a factor 20 up, 20 down"),
    k("plant_steps_per_tick", In(1.0), In(1000.0), "-", "1 by default: a ROS34PW2 step of 1 ms at 1 kHz, halved where its error estimate asks"),
    k_from("seed", In(0.0), "-", "a TOML integer (at most 2^63 - 1): the range a written scenario.toml reloads"),
    kp("plant.tyre.mu_peak", Ex(0.0), In(3.0), "-", "peak tyre friction: ice 0.1, dry asphalt 0.9, racing rubber 2"),
    k("plant.tyre.v_slip_x_mps", Ex(0.0), In(1.0), "m/s", "slip speed at the longitudinal peak"),
    k("plant.tyre.v_slip_y_mps", Ex(0.0), In(1.0), "m/s", "slip speed at the lateral peak"),
    k("plant.tyre.v_roll_mps", Ex(0.0), In(1.0), "m/s", "width of the rolling resistance's sign"),
    k("drive.time_constant_s", Ex(0.0), In(0.1), "s", "current loop; slower than 0.1 s is no torque drive"),
    k("drive.torque_step_nm", Ex(0.0), In(10.0), "N m", "command resolution"),
    k("drive.encoder_counts_per_rev", In(16.0), In(16_777_216.0), "-", "4 to 24 bits"),
    k("drive.quick_stop_decel_radps2", Ex(0.0), In(1000.0), "rad/s^2", "the drive's own fault ramp"),
    k("drive.quick_stop_gain_nm_per_radps", Ex(0.0), In(1000.0), "N m s/rad", "its speed loop"),
    k("drive.quick_stop_torque_nm", Ex(0.0), In(1000.0), "N m", "its torque"),
    k("drive.estop_sto_delay_s", Ex(0.0), In(60.0), "s", "SS1-t: braking before the torque is cut"),
    k("tuning.velocity.k_eta", In(0.0), In(1000.0), "1/s", "K_eta = diag(k_v, k_w) (Eq. 34)"),
    k("trajectory.center", In(-1000.0), In(1000.0), "m", "the controller's 1 km site"),
    k("trajectory.start", In(-1000.0), In(1000.0), "m", "the controller's 1 km site"),
    k("trajectory.radius", In(0.05), In(500.0), "m", "circle"),
    k("trajectory.phase", In(-100.0), In(100.0), "rad", "circle: start angle"),
    k("trajectory.speed", Ex(0.0), In(5.0), "m/s", "forwards, at most the controller's 5 m/s"),
    k("trajectory.half_width", In(0.1), In(500.0), "m", "figure-eight"),
    k("trajectory.period", In(1.0), In(1e5), "s", "figure-eight: one loop"),
    k("trajectory.heading", In(-100.0), In(100.0), "rad", "line"),
    k("initial.x_m", In(-1000.0), In(1000.0), "m", "the controller's 1 km site"),
    k("initial.y_m", In(-1000.0), In(1000.0), "m", "the controller's 1 km site"),
    k("initial.theta_rad", In(-100.0), In(100.0), "rad", "heading, unwrapped"),
    k("goal.x_m", In(-32.0), In(32.0), "m", "COG, inside the pose sensor's +-32.77 m"),
    k("goal.y_m", In(-32.0), In(32.0), "m", "COG, inside the pose sensor's +-32.77 m"),
    k("goal.theta_rad", In(-100.0), In(100.0), "rad", "heading, unwrapped"),
    k("teleop.rate_hz", In(10.0), In(50.0), "Hz", "the host's set-points: 10-50 Hz, what the bus-load table budgets"),
    k("teleop.steps.at_s", In(0.0), In(86_400.0), "s", "inside the run, strictly increasing"),
    k("teleop.steps.v_mps", In(-32.768), In(32.767), "m/s", "the VelocityCommand signal's range; the node refuses (and counts) one beyond its command limits"),
    k("teleop.steps.w_radps", In(-32.768), In(32.767), "rad/s", "the VelocityCommand signal's range; the node refuses (and counts) one beyond its command limits"),
    k("noise.position_m", In(0.0), In(1.0), "m", "standard deviation"),
    k("noise.theta_rad", In(0.0), In(1.0), "rad", "standard deviation"),
    k("noise.v_x_mps", In(0.0), In(1.0), "m/s", "standard deviation"),
    k("noise.w_radps", In(0.0), In(1.0), "rad/s", "standard deviation"),
    k("disturbance.force_x_n", In(-10_000.0), In(10_000.0), "N", "at the COM, body frame"),
    k("disturbance.force_y_n", In(-10_000.0), In(10_000.0), "N", "at the COM, body frame"),
    k("disturbance.moment_nm", In(-10_000.0), In(10_000.0), "N m", "about the COM"),
    k("disturbance.start_s", In(0.0), In(86_400.0), "s", "inside the run, before end_s"),
    k("disturbance.end_s", In(0.0), In(86_400.0), "s", "inside the run"),
    k("bus.bitrate_bps", In(10_000.0), In(1_000_000.0), "bit/s", "classic CAN"),
    k("bus.pose_rate_hz", Ex(0.0), In(20_000.0), "Hz", "also at most control_rate_hz"),
    k("bus.pose_latency_s", In(0.0), Ex(0.05), "s", "under the controller's 50 ms pose timeout"),
    k("bus.drive_watchdog_s", Ex(0.0), In(10.0), "s", "also over one control period"),
    k("faults.drop_rate", In(0.0), In(1.0), "-", "share of frames"),
    k("faults.corrupt_rate", In(0.0), In(1.0), "-", "share of frames"),
    k("faults.latency_s", In(0.0), In(1.0), "s", "added to every frame"),
    k("faults.jitter_s", In(0.0), In(1.0), "s", "uniform extra latency"),
    k("faults.drive_silent.at_s", In(0.0), In(86_400.0), "s", "inside the run"),
    k("faults.drive_fault.at_s", In(0.0), In(86_400.0), "s", "inside the run"),
    k("faults.pose_dropout.start_s", In(0.0), In(86_400.0), "s", "inside the run, before the end"),
    k("faults.pose_dropout.end_s", In(0.0), In(86_400.0), "s", "inside the run"),
    k("faults.controller_tx_refused.start_s", In(0.0), In(86_400.0), "s", "inside the run, before the end"),
    k("faults.controller_tx_refused.end_s", In(0.0), In(86_400.0), "s", "inside the run"),
    k("faults.emergency_stop.at_s", In(0.0), In(86_400.0), "s", "inside the run"),
    k("faults.controller_dead.at_s", In(0.0), In(86_400.0), "s", "inside the run"),
    k("faults.babbler.id", In(0.0), In(2047.0), "-", "an 11-bit ID"),
    k("faults.babbler.rate_hz", In(0.0), In(1e6), "Hz", "also at most 10 x what the bus carries"),
    k("faults.babbler.start_s", In(0.0), In(86_400.0), "s", "inside the run, before the end"),
    k("faults.babbler.end_s", In(0.0), In(86_400.0), "s", "inside the run"),
    k("faults.patch.x_min_m", In(-1000.0), In(1000.0), "m", "the friction patch"),
    k("faults.patch.x_max_m", In(-1000.0), In(1000.0), "m", "over x_min_m"),
    k("faults.patch.y_min_m", In(-1000.0), In(1000.0), "m", "the friction patch"),
    k("faults.patch.y_max_m", In(-1000.0), In(1000.0), "m", "over y_min_m"),
    k("faults.patch.mu_scale", In(0.01), In(10.0), "-", "every friction coefficient on the patch"),
    k("faults.host_reset.at_s", In(0.0), In(86_400.0), "s", "inside the run"),
    k("faults.host_silent.at_s", In(0.0), In(86_400.0), "s", "inside the run"),
    k("faults.drive_reboot.at_s", In(0.0), In(86_400.0), "s", "inside the run"),
    k("faults.drive_heartbeat_lost.at_s", In(0.0), In(86_400.0), "s", "inside the run"),
    k("faults.drive_late_boot.boot_at_s", In(0.0), Ex(5.0), "s", "after power-up, before the 5 s start-up limit"),
    k("faults.sdo_refused.index", In(0.0), In(65_535.0), "-", "a 16-bit object index"),
    k("faults.sdo_refused.sub", In(0.0), In(255.0), "-", "an 8-bit sub-index"),
];

/// The node's keys that are scenario keys: every number of `firmware::params::TABLE` but the
/// node's own (`node.`, `brake.`, `cia402.`) and the law (a name in a scenario).
fn node_keys() -> impl Iterator<Item = KeyRange> {
    firmware::params::TABLE
        .iter()
        .filter(|p| !p.node_only() && p.choices.is_empty())
        .map(|p| KeyRange {
            key: p.key,
            range: p.range,
            unit: p.unit,
            why: p.why,
            perturbed: PERTURBED.contains(&p.key),
            range32: Some(p.range32),
        })
}

/// The node's keys of which the plant takes (1 + p) times the value.
const PERTURBED: [&str; 4] = ["vehicle.m", "vehicle.i", "vehicle.mu_x", "vehicle.mu_y"];

static ALL: std::sync::LazyLock<Vec<KeyRange>> =
    std::sync::LazyLock::new(|| KEYS.iter().copied().chain(node_keys()).collect());

/// Every numeric key of a scenario with its range: the simulator's, then the node's.
pub fn keys() -> &'static [KeyRange] {
    &ALL
}

pub fn range_of(key: &str) -> Option<&'static KeyRange> {
    keys().iter().find(|r| r.key == key)
}

/// Checks every number of a scenario's merged TOML form (the file's and the flags' values,
/// `user`, laid over its preset's) against [`KEYS`], once; the error names the key, the value
/// and the range. A value the user wrote is held to its range as written (an integer stays
/// one, compared in f64); a preset's value is held as the scenario stores it: the node's keys,
/// stored as f32, in f32 as the node holds them (0.02 for `vehicle.r` reads back as
/// 0.019999999552965164, under the f64 bound 0.02 but the very f32 the node's own bound is).
pub fn check(merged: &toml::Table, user: &toml::Table) -> Result<(), ScenarioError> {
    check_under(merged, "", Some(user))
}

/// `key`'s value `x`, set by code after the file (a route's duration), held to its range.
pub fn check_value(key: &str, x: f64) -> Result<(), ScenarioError> {
    check_number(key, key, &toml::Value::Float(x), false)
}

/// The dotted key of `key` in the table at `path` ("" at the top).
pub fn join_key(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

/// Every dotted key of `table`'s values (tables walked, an array one key), into `out`.
pub fn leaf_keys(table: &toml::Table, path: &str, out: &mut Vec<String>) {
    for (key, value) in table {
        let full = join_key(path, key);
        match value {
            toml::Value::Table(t) => leaf_keys(t, &full, out),
            _ => out.push(full),
        }
    }
}

/// [`check`] of the merged table at `path`, with the user's table there (None where the user
/// wrote nothing: every value is the preset's). Where the user wrote a value, it is the one
/// checked: the merge has made it the preset's type (`perturbation = 12` a float).
fn check_under(
    table: &toml::Table,
    path: &str,
    user: Option<&toml::Table>,
) -> Result<(), ScenarioError> {
    for (key, value) in table {
        let full = join_key(path, key);
        let written = user.and_then(|u| u.get(key));
        let stored = written.is_none();
        match value {
            toml::Value::Table(t) => check_under(t, &full, written.and_then(|w| w.as_table()))?,
            toml::Value::Array(items) => {
                let items = match written {
                    Some(toml::Value::Array(w)) => w,
                    _ => items,
                };
                for (i, item) in items.iter().enumerate() {
                    // an array of tables: each table's keys under the array's (`teleop.steps`),
                    // all the user's when the user wrote the array
                    if let toml::Value::Table(t) = item {
                        check_under(t, &full, (!stored).then_some(t))?;
                        continue;
                    }
                    // an element's own row (`tuning.velocity.k_eta[0]`), else the array's
                    let element = format!("{full}[{i}]");
                    let key = if range_of(&element).is_some() {
                        &element
                    } else {
                        &full
                    };
                    check_number(key, &element, item, stored)?;
                }
            }
            // the value as the user wrote it: the merge gives it the preset's type
            other => check_number(&full, &full, written.unwrap_or(other), stored)?,
        }
    }
    Ok(())
}

fn check_number(
    key: &str,
    shown: &str,
    value: &toml::Value,
    stored: bool,
) -> Result<(), ScenarioError> {
    let x = match value {
        toml::Value::Float(x) => *x,
        toml::Value::Integer(i) => *i as f64,
        _ => return Ok(()),
    };
    let Some(range) = range_of(key) else {
        return Err(ScenarioError(format!(
            "{shown} = {value}: hil-sim has no range for this key (a bug: add it to bounds::KEYS or firmware::params::TABLE)"
        )));
    };
    if range.range.contains(x) || (stored && range.range32.is_some_and(|r| r.contains(x as f32))) {
        return Ok(());
    }
    let unit = if range.unit == "-" {
        String::new()
    } else {
        format!(" {}", range.unit)
    };
    Err(ScenarioError(format!(
        "{shown} = {value}: must be {}{unit} ({})",
        range.range, range.why
    )))
}

/// The table of [`keys`] in Markdown, as the scenario README has it.
pub fn markdown() -> String {
    let mut s =
        String::from("| key | range | unit | plant value | bounds |\n|---|---|---|---|---|\n");
    for r in keys() {
        let plant = if r.perturbed {
            "x (1 + p)"
        } else {
            "as written"
        };
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {plant} | {} |",
            r.key, r.range, r.unit, r.why
        );
    }
    s
}

#[cfg(test)]
mod tests;
