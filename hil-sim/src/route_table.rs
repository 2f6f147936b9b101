//! The results table's route rows (`hil-sim routes`): every committed route of
//! `hil-sim/routes/` (the kilometre is a streaming test, not a row) with every controller at
//! each of the table's perturbations, on the full plant, through the firmware on the in-process
//! bus: the host uploads and streams the route over the node's SDO server, the node drives it
//! and, at its goal, its posture law brings the robot onto the goal and holds it. Each row has
//! the tracking's figures, the arrival (its time, the goal error) and the hold, from the plant's
//! true motion.

use std::path::PathBuf;

use controller_core::ControllerKind;
use serde::Serialize;

use crate::arrival::ArrivalReport;
use crate::log::Row;
use crate::record::Keep;
use crate::report::Pacing;
use crate::route::PlannedRoute;
use crate::scenario::{Scenario, ScenarioError};
use crate::table::{in_parallel, PERTURBATIONS};
use crate::transport::memory::simulate_bus_with;

/// The routes of the table, by file stem under `hil-sim/routes/`.
pub const TABLE_ROUTES: [&str; 4] = ["warehouse-loop", "s-curve", "lane-change", "dock-approach"];

/// One route row.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RouteRow {
    pub route: String,
    pub controller: ControllerKind,
    pub perturbation: f64,
    /// The route's planned duration, s.
    pub planned_s: f64,
    /// The true COM's RMS and largest distance from the reference while it moves ([`moving`]),
    /// m.
    pub moving_rms_pos_err_m: f64,
    pub moving_max_pos_err_m: f64,
    /// When the position error settled under 5 cm for good, s.
    pub settling_s: Option<f64>,
    /// The arrival at the goal and the hold after it; null when the node never declared
    /// Arrived.
    pub arrival: Option<ArrivalReport>,
    /// The run ended otherwise than at its goal (a stop nobody asked for).
    pub unasked_stop: bool,
}

/// From this tracking time on the tracking counts as settled, s...
pub const MOVING_FROM_S: f64 = 10.0;
/// ...where the reference moves at this speed or more, m/s (not yet on the goal's approach).
pub const MOVING_SPEED_MPS: f32 = 0.1;

/// RMS and largest true COM's distance from the reference (m), and the rows counted: from
/// [`MOVING_FROM_S`] on, where the reference moves at [`MOVING_SPEED_MPS`] or more.
pub fn moving(rows: &[Row]) -> (f64, f64, usize) {
    let e: Vec<f64> = rows
        .iter()
        .filter(|r| r.t >= MOVING_FROM_S && r.reference.v_d >= MOVING_SPEED_MPS)
        .map(|r| {
            let [x, y, _] = r.reference.q_d.map(f64::from);
            (r.truth.x - x).hypot(r.truth.y - y)
        })
        .collect();
    let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt();
    (rms, e.iter().copied().fold(0.0, f64::max), e.len())
}

/// The table's route scenarios, in row order: route, then controller, then perturbation; each
/// from the route's first knot, for its duration and the arrival and hold after it.
pub fn route_scenarios() -> Result<Vec<Scenario>, ScenarioError> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("routes");
    let mut out = vec![];
    for name in TABLE_ROUTES {
        for kind in ControllerKind::ALL {
            for p in PERTURBATIONS {
                let mut sc = Scenario::preset("paper-circle")?;
                (sc.controller, sc.perturbation) = (kind, p);
                let file = dir.join(format!("{name}.toml"));
                let planned = PlannedRoute::read(&file, &sc.route_limits()?)?;
                sc.follow(planned, true);
                sc.preset = name.to_string();
                out.push(sc);
            }
        }
    }
    Ok(out)
}

/// Runs them on `threads` worker threads; `progress` gets the control ticks done so far.
pub fn run_routes(
    scenarios: &[Scenario],
    threads: usize,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Vec<RouteRow>, ScenarioError> {
    in_parallel(scenarios, threads, progress, |sc, on_tick| {
        let run = simulate_bus_with(sc, Pacing::Lockstep, &Keep::memory(), on_tick)?;
        let (rms, max, _) = moving(&run.rows);
        Ok(RouteRow {
            route: sc.preset.clone(),
            controller: sc.controller,
            perturbation: sc.perturbation,
            planned_s: sc.route.as_ref().map_or(0.0, |r| r.summary.duration_s),
            moving_rms_pos_err_m: rms,
            moving_max_pos_err_m: max,
            settling_s: run.summary.settling_time_s,
            arrival: run.report.arrival,
            unasked_stop: run.report.unasked_stop.is_some(),
        })
    })
}

/// The route rows as Markdown.
pub fn markdown(rows: &[RouteRow]) -> String {
    let mut s = String::from(
        "| route | controller | p | planned, s | moving RMS pos, m | moving max pos, m | settling, s | arrived at, s | goal error, mm | heading error, mrad | hold max, mm | hold wheels RMS, rad/s | torque reversals | outcome |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let settling = r.settling_s.map_or("never".into(), |v| format!("{v:.2}"));
        let arrival = match &r.arrival {
            Some(a) => format!(
                "{:.2} | {:.1} | {:.1} | {:.1} | {:.4} | {}",
                a.at_s,
                1e3 * a.goal_error_m,
                1e3 * a.heading_error_rad,
                1e3 * a.hold_max_error_m,
                a.hold_wheel_rms_radps,
                a.hold_torque_reversals
            ),
            None => "never | - | - | - | - | -".into(),
        };
        let outcome = match (r.unasked_stop, r.arrival.is_some()) {
            (true, _) => "stopped",
            (false, true) => "arrived",
            (false, false) => "did not arrive",
        };
        s += &format!(
            "| {} | {} | {} | {:.1} | {:.4} | {:.3} | {settling} | {arrival} | {outcome} |\n",
            r.route,
            r.controller.name(),
            r.perturbation,
            r.planned_s,
            r.moving_rms_pos_err_m,
            r.moving_max_pos_err_m,
        );
    }
    s
}
