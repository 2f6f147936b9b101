//! A route planned from a waypoint file (`route-planner`) within the node's limits, as a run
//! follows it (`hil-sim run --route FILE`).

use std::path::Path;

use controller_core::route::{RouteLimits, Segment};

use crate::error::ScenarioError;

/// A route's segments, planned within the node's limits, with what the planner reports of it.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedRoute {
    /// The waypoint file.
    pub file: String,
    pub segments: Vec<Segment>,
    pub summary: route_planner::Summary,
}

impl PlannedRoute {
    /// Plans the waypoint file at `path` within `limits` (a scenario's: `Scenario::route_limits`).
    pub fn read(path: &Path, limits: &RouteLimits) -> Result<Self, ScenarioError> {
        let file = route_planner::RouteFile::read(path, route_planner::Options::default())
            .map_err(|e| ScenarioError(e.to_string()))?;
        let plan = route_planner::plan(&file, limits)
            .map_err(|e| ScenarioError(format!("{}: {e}", path.display())))?;
        Ok(Self {
            file: path.display().to_string(),
            segments: plan.segments,
            summary: plan.summary,
        })
    }

    /// The pose [x, y, theta] (m, m, rad) of a robot on its first knot: the COM `d` (m) ahead
    /// of the COG along the route's direction there.
    pub fn start_pose(&self, d: f32) -> [f64; 3] {
        let (p, v) = self
            .segments
            .first()
            .map_or(([0.0; 2], [1.0, 0.0]), |s| (s.start.p, s.start.v));
        let theta = f64::from(v[1]).atan2(f64::from(v[0]));
        [
            f64::from(p[0]) + f64::from(d) * theta.cos(),
            f64::from(p[1]) + f64::from(d) * theta.sin(),
            theta,
        ]
    }
}
