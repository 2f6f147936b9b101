//! What the robot is to follow, period by period: a preset's closed-form path on its clock, or
//! a planned route (`route-planner`) through the node's own cursor (`controller_core::route`),
//! its buffer kept full as a host that streams it would. One source of the reference for the
//! direct transport and for the logs.

use controller_core::route::{Checker, Cursor, Progress, Route, RouteLimits, Segment};
use controller_core::trajectory::{reference, Path, PathClock, Reference};
use firmware::mission::ROUTE_CAPACITY;

use crate::error::ScenarioError;
use crate::scenario::Scenario;

/// The reference source of a run.
pub enum Course {
    /// A closed-form path on its clock (whole periods, reduced by the path's period).
    Path { path: Path, clock: PathClock },
    /// A route in a buffer of the node's capacity, refilled from `segments` as the cursor
    /// empties it.
    Route {
        segments: Vec<Segment>,
        next: usize,
        checker: Checker,
        limits: RouteLimits,
        held: Box<Route<ROUTE_CAPACITY>>,
        cursor: Cursor,
        /// Periods driven, for the measurement's time.
        ticks: u64,
        dt: f32,
    },
}

impl Course {
    /// `sc`'s route if it has one, else its trajectory, stepped by `dt` (s) each period.
    pub fn of(sc: &Scenario, dt: f32) -> Result<Self, ScenarioError> {
        let Some(route) = &sc.route else {
            return Ok(Course::Path {
                path: sc.trajectory,
                clock: PathClock::new(&sc.trajectory, dt),
            });
        };
        let limits = sc.route_limits()?;
        let (mut checker, mut held) = (Checker::new(), Box::new(Route::new()));
        let mut next = 0;
        for seg in route.segments.iter().take(ROUTE_CAPACITY) {
            checker
                .append(seg, &limits, &mut held)
                .map_err(|e| ScenarioError(format!("{}: {e}", route.file)))?;
            next += 1;
        }
        let a_stop = controller_core::route::underrun_decel(&sc.controller_config()?.commands);
        let cursor = Cursor::start(&held, a_stop, dt)
            .ok_or_else(|| ScenarioError(format!("{}: no segment", route.file)))?;
        Ok(Course::Route {
            segments: route.segments.clone(),
            next,
            checker,
            limits,
            held,
            cursor,
            ticks: 0,
            dt,
        })
    }

    /// This period's measurement time (s: along the path's period, or since the route's
    /// start) and reference for a vehicle whose COM is `d` (m) ahead of its COG; then one
    /// period on.
    pub fn next(&mut self, d: f32) -> (f32, Reference) {
        match self {
            Course::Path { path, clock } => {
                let t = clock.t();
                clock.advance();
                (t, reference(path, d, t))
            }
            Course::Route {
                segments,
                next,
                checker,
                limits,
                held,
                cursor,
                ticks,
                dt,
            } => {
                // the host keeps the buffer full (the checks passed when it was planned)
                while held.free() > 0 {
                    let Some(seg) = segments.get(*next) else {
                        break;
                    };
                    if checker.append(seg, limits, held).is_err() {
                        break;
                    }
                    *next += 1;
                }
                let t = *ticks as f32 * *dt;
                *ticks += 1;
                (t, cursor.next(held, d))
            }
        }
    }

    /// Where the cursor is on a route (`None` on a path).
    pub fn progress(&self) -> Option<Progress> {
        match self {
            Course::Path { .. } => None,
            Course::Route { cursor, .. } => Some(cursor.progress()),
        }
    }
}
