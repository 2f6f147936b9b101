//! What the robot is to follow, period by period: a preset's closed-form path on its clock, or
//! a planned route (`route-planner`) through the node's own cursor (`controller_core::route`),
//! its buffer filled with the segments a host has streamed so far. One source of the
//! reference for the direct transport (whose host streams all at once) and for the logs of
//! the bus transports (the node's segments, as its host counted them taken); or a go-to-pose
//! mission's goal at rest.

use controller_core::route::{Checker, Cursor, Route, RouteLimits, Segment, SegmentError};
use controller_core::trajectory::{reference, Path, PathClock, Reference};
use firmware::mission::ROUTE_CAPACITY;

use crate::error::ScenarioError;
use crate::scenario::Scenario;

/// The reference source of a run.
pub enum Course {
    /// A closed-form path on its clock (whole periods, reduced by the path's period).
    Path { path: Path, clock: PathClock },
    /// A route through the node's cursor, and the measurement's time: periods driven.
    Route {
        feed: Feed,
        cursor: Cursor,
        ticks: u64,
        dt: f32,
    },
    /// A goal pose at rest (a go-to-pose mission: the bus transports only).
    Goal(Reference),
}

/// A route's segments, and the buffer of the node's capacity they stream through.
pub struct Feed {
    segments: Vec<Segment>,
    next: usize,
    checker: Checker,
    limits: RouteLimits,
    held: Box<Route<ROUTE_CAPACITY>>,
}

impl Feed {
    /// The buffer filled with the segments not yet taken, of the first `available`, as far as
    /// it has room.
    fn fill(&mut self, available: usize) -> Result<(), SegmentError> {
        while self.held.free() > 0 && self.next < available {
            let Some(seg) = self.segments.get(self.next) else {
                break;
            };
            self.checker.append(seg, &self.limits, &mut self.held)?;
            self.next += 1;
        }
        Ok(())
    }
}

impl Course {
    /// `sc`'s route if it has one (its first `available` segments held), else its trajectory,
    /// stepped by `dt` (s) each period.
    pub fn of(sc: &Scenario, dt: f32, available: usize) -> Result<Self, ScenarioError> {
        if let Some(g) = sc.goal {
            let [x, y, theta] = g.pose().map(|v| v as f32);
            return Ok(Course::Goal(Reference::at_rest(
                [x, y, theta],
                sc.vehicle.d,
            )));
        }
        let Some(route) = &sc.route else {
            return Ok(Course::Path {
                path: sc.trajectory,
                clock: PathClock::new(&sc.trajectory, dt),
            });
        };
        let mut feed = Feed {
            segments: route.segments.clone(),
            next: 0,
            checker: Checker::new(),
            limits: sc.route_limits()?,
            held: Box::new(Route::new()),
        };
        feed.fill(available)
            .map_err(|e| ScenarioError(format!("{}: {e}", route.file)))?;
        let a_stop = controller_core::route::underrun_decel(&sc.controller_config()?.commands);
        let cursor = Cursor::start(&feed.held, a_stop, dt)
            .ok_or_else(|| ScenarioError(format!("{}: no segment", route.file)))?;
        Ok(Course::Route {
            feed,
            cursor,
            ticks: 0,
            dt,
        })
    }

    /// This period's measurement time (s: along the path's period, or since the route's
    /// start) and reference for a vehicle whose COM is `d` (m) ahead of its COG, with the
    /// route's first `available` segments streamed; then one period on.
    pub fn next(&mut self, d: f32, available: usize) -> (f32, Reference) {
        match self {
            Course::Path { path, clock } => {
                let t = clock.t();
                clock.advance();
                (t, reference(path, d, t))
            }
            Course::Route {
                feed,
                cursor,
                ticks,
                dt,
            } => {
                // the whole route passed these checks when it was planned, so a refusal only
                // ends the feed
                let _ = feed.fill(available);
                let t = *ticks as f32 * *dt;
                *ticks += 1;
                (t, cursor.next(&mut feed.held, d))
            }
            Course::Goal(r) => (0.0, *r),
        }
    }

    /// The goal COG pose [x, y, theta] it ends on: a go-to-pose mission's, or a route's once
    /// its cursor has ended on the goal's approach.
    pub fn goal(&self) -> Option<[f32; 3]> {
        match self {
            Course::Path { .. } => None,
            Course::Route { cursor, .. } => cursor.goal(),
            Course::Goal(r) => Some([r.q_cd[0], r.q_cd[1], r.q_d[2]]),
        }
    }

    /// Whether a route's cursor has ended (where the node's posture law, or its stop, takes
    /// over: the direct transport has neither).
    pub fn ended(&self) -> bool {
        matches!(self, Course::Route { cursor, .. } if cursor.progress() == controller_core::route::Progress::Ended)
    }
}
