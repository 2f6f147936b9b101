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
    /// Another client uploads it and starts it (a commissioning tool on the bus: `hil-sim run
    /// --route-client external`); the simulated host then does neither, and the run judges the
    /// robot against this plan.
    pub external: bool,
}

/// The route stays where the pose sensor's message can say where the robot is (its X and Y
/// signals' range, +-32.77 m): checked at each segment's knots and at eight points between,
/// with the robot's half length of margin.
fn within_pose_range(segments: &[Segment]) -> Result<(), String> {
    use can_protocol::spec::{POSE_X, POSE_Y};
    const MARGIN_M: f32 = 0.5;
    for s in segments {
        let q = controller_core::route::Quintic::new(&s.start, &s.end, s.duration_s);
        for k in 0..=8 {
            let [p, ..] = q.at(s.duration_s * k as f32 / 8.0);
            for (axis, signal, v) in [("x", POSE_X, p[0]), ("y", POSE_Y, p[1])] {
                let (lo, hi) = (signal.min() + MARGIN_M, signal.max() - MARGIN_M);
                if !(lo..=hi).contains(&v) {
                    return Err(format!(
                        "segment {} reaches {axis} = {v:.2} m: the pose sensor's message carries {:.2} to {:.2} m ({MARGIN_M} m kept for the robot's body)",
                        s.index,
                        signal.min(),
                        signal.max()
                    ));
                }
            }
        }
    }
    Ok(())
}

impl PlannedRoute {
    /// Plans the waypoint file at `path` within `limits` (a scenario's: `Scenario::route_limits`).
    pub fn read(path: &Path, limits: &RouteLimits) -> Result<Self, ScenarioError> {
        let file = route_planner::RouteFile::read(path, route_planner::Options::default())
            .map_err(|e| ScenarioError(e.to_string()))?;
        let plan = route_planner::plan(&file, limits)
            .map_err(|e| ScenarioError(format!("{}: {e}", path.display())))?;
        within_pose_range(&plan.segments)
            .map_err(|e| ScenarioError(format!("{}: {e}", path.display())))?;
        Ok(Self {
            file: path.display().to_string(),
            segments: plan.segments,
            summary: plan.summary,
            external: false,
        })
    }

    /// Whether it ends at a goal: its last knot at rest (the planner ends every route so).
    pub fn has_goal(&self) -> bool {
        self.segments.last().is_some_and(|s| s.end.v == [0.0; 2])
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
