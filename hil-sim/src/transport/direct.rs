//! The direct transport: controller-core alone, fed the true state plus noise every period,
//! no bus. One period: measure, decide, act, then the world integrates the period.

use crate::error::ScenarioError;
use crate::log::Row;
use crate::metrics::Summary;
use crate::record::{Keep, PlotRows, Recorder};
use crate::rng::Rng;
use crate::scenario::{Expect, Scenario};
use crate::world::drive::{encoder_counts, encoder_speed, Drive};
use crate::world::{divergence, integrate, plant_at, wrap_angle};
use controller_core::kinematic::RobotState;
use controller_core::{Controller, Measurement};

use crate::course::Course;

/// A finished run.
pub struct Run {
    /// Every row, when asked for ([`crate::record::Keep::all_in_memory`]).
    pub rows: Vec<Row>,
    pub summary: Summary,
    pub plots: PlotRows,
}

/// What of `sc` only a bus transport carries out (each key as the scenario names it, with what
/// it needs when that is the node): every fault but the friction patch (a fault table set, a
/// link rate above 0), the bus's keys away from their defaults, the CiA 402 profile and its
/// lost-controller reaction, a goal, velocity mode, a route another client uploads, and an
/// outcome only the node can give. Read off the scenario's TOML form, so that a fault added
/// later is refused too until this transport learns it.
pub fn needs_the_bus(sc: &Scenario) -> Vec<String> {
    /// What this transport does carry out among the faults: the world's, not the bus's.
    const HONOURED_FAULTS: [&str; 1] = ["patch"];
    let mut out = vec![];
    for (key, value) in table(&sc.faults) {
        let set = match value {
            toml::Value::Float(x) => x != 0.0,
            toml::Value::Integer(i) => i != 0,
            _ => true,
        };
        if set && !HONOURED_FAULTS.contains(&key.as_str()) {
            out.push(format!("faults.{key}"));
        }
    }
    let (bus, default) = (table(&sc.bus), table(&crate::scenario::BusSection::DEFAULT));
    for (key, value) in bus {
        if default.get(&key) != Some(&value) {
            out.push(format!("bus.{key}"));
        }
    }
    if sc.drive_profile != crate::nodes::DriveProfileKind::Native {
        out.push("drive_profile = \"cia402\"".into());
    }
    if sc.on_lost_controller != can_protocol::canopen::layout::LostController::default() {
        out.push("on_lost_controller".into());
    }
    let node = [
        (sc.goal.is_some(), "[goal] (the node's posture law)"),
        (sc.teleop.is_some(), "[teleop] (the node's velocity mode)"),
        (
            sc.route.as_ref().is_some_and(|r| r.external),
            "--route-client external (the node's SDO server)",
        ),
        (
            !matches!(sc.expect, Expect::Auto | Expect::Track),
            "expect (an outcome only the node gives)",
        ),
    ];
    out.extend(
        node.iter()
            .filter(|(set, _)| *set)
            .map(|(_, k)| k.to_string()),
    );
    out
}

/// That this transport carries out all of `sc`: the error names what it cannot
/// ([`needs_the_bus`]) and the transport as the user chose it (`named`: a flag or a spec key).
pub fn carried_out(sc: &Scenario, named: &str) -> Result<(), ScenarioError> {
    let bus_only = needs_the_bus(sc);
    if bus_only.is_empty() {
        return Ok(());
    }
    Err(ScenarioError(format!(
        "{named} cannot carry out {}: it runs controller-core alone, fed the true state, without the bus, its nodes or the firmware; run it in-process (the default) or over SocketCAN",
        bus_only.join(", ")
    )))
}

/// A section as its TOML table (what the scenario file has).
fn table<T: serde::Serialize>(v: &T) -> toml::Table {
    toml::Table::try_from(v).unwrap_or_default()
}

/// Runs the scenario with every row in memory; `on_tick` is called every control tick with
/// the tick index (progress).
pub fn simulate(sc: &Scenario, on_tick: impl FnMut(u64)) -> Result<Run, ScenarioError> {
    simulate_with(sc, &Keep::memory(), on_tick)
}

/// Runs the scenario, keeping what `keep` says.
pub fn simulate_with(
    sc: &Scenario,
    keep: &Keep,
    mut on_tick: impl FnMut(u64),
) -> Result<Run, ScenarioError> {
    sc.validate()?;
    carried_out(sc, "--transport direct")?;
    let mut controller =
        Controller::new(sc.controller_config()?).map_err(|e| ScenarioError(e.to_string()))?;
    let physics = sc.physics();
    let mut plant = plant_at(&physics, sc.initial.pose());
    let mut drives = [Drive::default(); 4];
    let mut rng = Rng::new(sc.seed);
    let period = 1.0 / sc.control_rate_hz;
    let ticks = (sc.duration_s * sc.control_rate_hz).round() as u64;
    let d = sc.vehicle.d;
    // the reference and its time, as the node keeps them: a path on whole periods reduced by
    // its period, or a route through the node's cursor (its host streams all it can at once)
    let mut course = Course::of(sc, period as f32, usize::MAX)?;
    let mut counts_before = plant.state.phi.map(|p| encoder_counts(&sc.drive, p));
    let mut record = Recorder::new(sc, ticks, false, keep)?;
    let mut diverged = None;
    for k in 0..ticks {
        let t = k as f64 * period;
        let s = plant.state;
        // measure
        let n = &sc.noise;
        let counts = s.phi.map(|p| encoder_counts(&sc.drive, p));
        let omega_m =
            [0, 1, 2, 3].map(|i| encoder_speed(&sc.drive, counts[i], counts_before[i], period));
        counts_before = counts;
        let (t_ref, r) = course.next(d, usize::MAX);
        let meas = Measurement {
            t: t_ref,
            state: RobotState {
                x: (s.x + rng.normal(n.position_m)) as f32,
                y: (s.y + rng.normal(n.position_m)) as f32,
                theta: wrap_angle(s.theta + rng.normal(n.theta_rad)) as f32,
                v_x: (s.vx + rng.normal(n.v_x_mps)) as f32,
                w: (s.w + rng.normal(n.w_radps)) as f32,
                v_y: (s.vy + rng.normal(n.v_x_mps)) as f32,
            },
            omega: omega_m.map(|w| w as f32),
        };
        // decide
        let step = controller.step_to(&meas, &r);
        // act
        for (drive, tau) in drives.iter_mut().zip(step.torques) {
            drive.command(&sc.drive, tau as f64);
        }
        integrate(&physics, &mut plant, &mut drives, t);
        let st = controller.state();
        let mut row = Row::of(t, &s, &r, step.torques, omega_m);
        row.measured = meas.state;
        row.e_a_int = st.kinematic.e_a_int;
        row.step_ok = step.outcome.is_ok();
        row.step = row.step_ok.then(|| *controller.diagnostics());
        record.row(row);
        on_tick(k);
        if let Some(e) = record.error() {
            return Err(e);
        }
        diverged = divergence(&physics, &plant.state, Some(t + period));
        // at a route's end the node's posture law or stop takes over: there is none here
        if diverged.is_some() || course.ended() {
            break;
        }
    }
    let mut out = record.finish(&[])?;
    out.summary.diverged = diverged;
    Ok(Run {
        rows: out.rows,
        summary: out.summary,
        plots: out.plots,
    })
}
