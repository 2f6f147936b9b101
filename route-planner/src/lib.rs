//! Waypoints to a route the controller node drives (`controller_core::route`).
//!
//! 1. **Geometry.** Straight legs between the waypoints; each corner is blended by a quintic
//!    that leaves the incoming leg and joins the outgoing one where a circular arc of the
//!    corner radius would (its tangent points, `r tan(phi / 2)` from the corner), with zero
//!    curvature at both ends: the path's curvature is continuous (an arc's would jump from 0
//!    to 1/r), and its peak is above 1/r (about 1.5/r for a right angle; the summary gives it).
//! 2. **Speed.** Along the path: the cruise speed, capped where it curves so that the lateral
//!    acceleration stays within [`PLAN_MARGIN`] of the node's limit and the yaw rate within
//!    [`Options::yaw_rate_radps`] (0.3 rad/s unless asked: a skid-steered robot tracks a slow
//!    turn far better, and the paper's presets turn at 0.2-0.3 rad/s); forward
//!    and backward passes at the acceleration asked for, from [`START_SPEED_MPS`] to rest at
//!    the last waypoint (a trapezoidal profile); then a moving average over [`SMOOTHING_S`],
//!    which makes it an S-curve (continuous acceleration, whose size the average cannot raise).
//! 3. **Segments.** The time-parameterised path sampled at knots [`Options::segment_s`] apart:
//!    position, velocity `v T` and acceleration `v' T + v^2 kappa N`. The last segment is the
//!    approach to the goal: it starts where the speed is still above the node's minimum and
//!    ends at rest. Every segment then goes through the node's own checks
//!    (`controller_core::route::Checker`), so a plan that passes here passes on the node.

#![doc = include_str!("../README.md")]

pub mod waypoints;

use std::fmt;

use controller_core::route::{
    Checker, Knot, Quintic, RouteLimits, Segment, SegmentError, MIN_SEGMENT_S, MIN_SPEED_MPS,
};
pub use waypoints::{Options, RouteFile, Waypoint};

/// The share of each of the node's limits the plan uses: the quintics between knots and the
/// tracker's corrections need the rest.
pub const PLAN_MARGIN: f64 = 0.8;
/// The route starts at this speed (m/s), twice the node's minimum.
pub const START_SPEED_MPS: f64 = 0.1;
const _: () = assert!(START_SPEED_MPS >= 2.0 * MIN_SPEED_MPS as f64 - 1e-6);
/// The moving average that makes the trapezoidal profile an S-curve, s.
pub const SMOOTHING_S: f64 = 0.5;
/// A waypoint's heading may differ from the route's direction there by this much, rad (1 deg).
pub const HEADING_TOLERANCE_RAD: f64 = 0.0175;
/// The profile's time step, s.
const DT: f64 = 1e-3;
/// The speed profile's step along the path, m.
const DS: f64 = 0.01;

/// A planned route.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Its segments, in order, each checked as the node checks it.
    pub segments: Vec<Segment>,
    /// What it asks of the robot.
    pub summary: Summary,
}

/// Peaks over a route, at the points the node checks (each segment's 17).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Summary {
    /// s.
    pub duration_s: f64,
    /// m.
    pub length_m: f64,
    /// 1/m.
    pub curvature_per_m: f64,
    /// m/s.
    pub speed_mps: f64,
    /// |w|, rad/s.
    pub yaw_rate_radps: f64,
    /// |v'|, m/s^2.
    pub a_long_mps2: f64,
    /// |v w|, m/s^2.
    pub a_lat_mps2: f64,
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:.1} s, {:.2} m; peaks: curvature {:.2} 1/m, speed {:.3} m/s, yaw rate {:.3} rad/s, \
             longitudinal {:.3} m/s^2, lateral {:.3} m/s^2",
            self.duration_s,
            self.length_m,
            self.curvature_per_m,
            self.speed_mps,
            self.yaw_rate_radps,
            self.a_long_mps2,
            self.a_lat_mps2
        )
    }
}

/// Why waypoints make no route.
#[derive(Clone, Debug, PartialEq)]
pub enum PlanError {
    /// Fewer than two waypoints.
    TooFewWaypoints,
    /// A waypoint on top of the one before it.
    SameAsBefore {
        /// Its index.
        index: usize,
    },
    /// A corner whose blend does not fit its legs.
    CornerTooTight {
        /// The corner's waypoint.
        index: usize,
        /// What the blends at both ends of the shorter leg need, m.
        needs_m: f64,
        /// That leg's length, m.
        leg_m: f64,
    },
    /// A turn of nearly 180 degrees, which no blend of a finite radius rounds.
    TurnsBack {
        /// The corner's waypoint.
        index: usize,
    },
    /// `stop` before the last waypoint.
    StopBeforeEnd {
        /// Its index.
        index: usize,
    },
    /// A waypoint's heading that is not the route's direction there.
    Heading {
        /// Its index.
        index: usize,
        /// Asked, rad.
        heading: f64,
        /// The route's, rad.
        route: f64,
    },
    /// A number out of its range (a speed above the planning limit, a negative radius).
    Value {
        /// Which.
        what: &'static str,
        /// Its value.
        value: f64,
        /// Its range, in words.
        must: String,
    },
    /// A segment the node would refuse.
    Segment(SegmentError),
}

impl fmt::Display for PlanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlanError::TooFewWaypoints => write!(f, "a route needs at least two waypoints"),
            PlanError::SameAsBefore { index } => {
                write!(f, "waypoint {index} is where waypoint {} is", index - 1)
            }
            PlanError::CornerTooTight {
                index,
                needs_m,
                leg_m,
            } => write!(
                f,
                "the corner at waypoint {index} needs {needs_m:.3} m of a {leg_m:.3} m leg: \
                 lower corner_radius_m or space the waypoints out"
            ),
            PlanError::TurnsBack { index } => write!(
                f,
                "the route turns back at waypoint {index}: add a waypoint to turn around"
            ),
            PlanError::StopBeforeEnd { index } => write!(
                f,
                "waypoint {index} stops, but only the last one may (split the route there)"
            ),
            PlanError::Heading {
                index,
                heading,
                route,
            } => write!(
                f,
                "waypoint {index}'s heading {heading:.4} rad is not the route's direction \
                 there, {route:.4} rad (the route runs straight between waypoints)"
            ),
            PlanError::Value { what, value, must } => write!(f, "{what} {value} must be {must}"),
            PlanError::Segment(e) => write!(f, "the node would refuse it: {e}"),
        }
    }
}

impl std::error::Error for PlanError {}

/// A piece of the path: a straight leg, or a corner's blend (a quintic in u from 0 to 1).
#[derive(Clone, Copy, Debug)]
enum Piece {
    Line {
        a: [f64; 2],
        dir: [f64; 2],
        len: f64,
    },
    Blend(Quintic),
}

/// A point of the path: position, unit tangent, curvature (1/m, > 0 turning left).
struct Point {
    p: [f64; 2],
    t: [f64; 2],
    kappa: f64,
}

impl Piece {
    /// The point at u (m along a line, 0..1 along a blend) and dp/du's size.
    fn at(&self, u: f64) -> (Point, f64) {
        match *self {
            Piece::Line { a, dir, .. } => (
                Point {
                    p: [a[0] + u * dir[0], a[1] + u * dir[1]],
                    t: dir,
                    kappa: 0.0,
                },
                1.0,
            ),
            Piece::Blend(q) => {
                let [p, d1, d2, _] = q.at(u as f32).map(|v| v.map(f64::from));
                let n = d1[0].hypot(d1[1]);
                (
                    Point {
                        p,
                        t: [d1[0] / n, d1[1] / n],
                        kappa: (d1[0] * d2[1] - d1[1] * d2[0]) / (n * n * n),
                    },
                    n,
                )
            }
        }
    }

    fn span(&self) -> f64 {
        match *self {
            Piece::Line { len, .. } => len,
            Piece::Blend(_) => 1.0,
        }
    }
}

/// The path by arc length: pieces, and a table of (s, piece, u) to find a point by its s.
struct Geometry {
    pieces: Vec<(Piece, f64)>,
    table: Vec<(f64, usize, f64)>,
}

impl Geometry {
    /// Legs between `w`, corners blended with radius `r`; each piece with its cruise speed.
    fn new(w: &[Waypoint], r: f64, speeds: &[f64]) -> Result<Self, PlanError> {
        let legs: Vec<([f64; 2], f64)> = w
            .windows(2)
            .map(|p| {
                let d = [p[1].x - p[0].x, p[1].y - p[0].y];
                let len = d[0].hypot(d[1]);
                ([d[0] / len, d[1] / len], len)
            })
            .collect();
        if let Some(i) = legs.iter().position(|(_, len)| *len < 1e-6) {
            return Err(PlanError::SameAsBefore { index: i + 1 });
        }
        // each corner's turn and tangent length
        let mut tangent = vec![0.0; w.len()];
        let mut turn = vec![0.0; w.len()];
        for i in 1..w.len() - 1 {
            let (a, b) = (legs[i - 1].0, legs[i].0);
            let phi = (a[0] * b[1] - a[1] * b[0]).atan2(a[0] * b[0] + a[1] * b[1]);
            if phi.abs() > 0.95 * std::f64::consts::PI {
                return Err(PlanError::TurnsBack { index: i });
            }
            turn[i] = phi;
            tangent[i] = r * (phi.abs() / 2.0).tan();
        }
        for (i, (_, len)) in legs.iter().enumerate() {
            let needs = tangent[i] + tangent[i + 1];
            if needs > *len {
                let index = if tangent[i] >= tangent[i + 1] {
                    i
                } else {
                    i + 1
                };
                return Err(PlanError::CornerTooTight {
                    index,
                    needs_m: needs,
                    leg_m: *len,
                });
            }
        }
        let mut pieces = Vec::new();
        for (i, (dir, len)) in legs.iter().enumerate() {
            let a = [w[i].x + tangent[i] * dir[0], w[i].y + tangent[i] * dir[1]];
            let straight = len - tangent[i] - tangent[i + 1];
            if straight > 1e-9 {
                pieces.push((
                    Piece::Line {
                        a,
                        dir: *dir,
                        len: straight,
                    },
                    speeds[i],
                ));
            }
            if i + 2 < w.len() && turn[i + 1] != 0.0 {
                // the corner at waypoint i + 1: from its incoming tangent point to its outgoing
                // one, at a parameter speed of the arc's length
                let c = [w[i + 1].x, w[i + 1].y];
                let (out, l) = (legs[i + 1].0, tangent[i + 1]);
                let k = r * turn[i + 1].abs();
                let knot = |p: [f64; 2], d: [f64; 2]| Knot {
                    p: p.map(|v| v as f32),
                    v: d.map(|v| (v * k) as f32),
                    a: [0.0; 2],
                };
                let from = knot([c[0] - l * dir[0], c[1] - l * dir[1]], *dir);
                let to = knot([c[0] + l * out[0], c[1] + l * out[1]], out);
                pieces.push((
                    Piece::Blend(Quintic::new(&from, &to, 1.0)),
                    speeds[i].min(speeds[i + 1]),
                ));
            }
        }
        let mut table = Vec::new();
        let mut s = 0.0;
        for (n, (piece, _)) in pieces.iter().enumerate() {
            let steps = match piece {
                Piece::Line { len, .. } => (len / DS).ceil().max(1.0) as usize,
                Piece::Blend(_) => 2000,
            };
            let du = piece.span() / steps as f64;
            let mut last = piece.at(0.0).1;
            table.push((s, n, 0.0));
            for k in 1..=steps {
                let u = k as f64 * du;
                let speed = piece.at(u).1;
                s += 0.5 * (last + speed) * du;
                last = speed;
                table.push((s, n, u));
            }
        }
        Ok(Self { pieces, table })
    }

    fn length(&self) -> f64 {
        self.table.last().map_or(0.0, |e| e.0)
    }

    /// The point at arc length `s` (clamped to the path), and its piece's cruise speed.
    fn at(&self, s: f64) -> (Point, f64) {
        let i = self
            .table
            .partition_point(|e| e.0 < s)
            .clamp(1, self.table.len() - 1);
        let ((s0, n0, u0), (s1, n1, u1)) = (self.table[i - 1], self.table[i]);
        let (n, u) = if n0 != n1 {
            (n1, u1)
        } else {
            let f = if s1 > s0 {
                ((s - s0) / (s1 - s0)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (n0, u0 + f * (u1 - u0))
        };
        let (piece, cruise) = self.pieces[n];
        (piece.at(u).0, cruise)
    }
}

/// Plans `file`'s route within `limits` (the node's), and checks it as the node will.
pub fn plan(file: &RouteFile, limits: &RouteLimits) -> Result<Plan, PlanError> {
    let (w, o) = (&file.waypoints, &file.options);
    if w.len() < 2 {
        return Err(PlanError::TooFewWaypoints);
    }
    let v_top = PLAN_MARGIN * f64::from(limits.v_mps);
    let a_top = PLAN_MARGIN * f64::from(limits.a_long_mps2);
    let value = |what, value: f64, ok: bool, must: String| {
        if ok {
            Ok(())
        } else {
            Err(PlanError::Value { what, value, must })
        }
    };
    value(
        "corner_radius_m",
        o.corner_radius_m,
        o.corner_radius_m >= 0.0 && o.corner_radius_m.is_finite(),
        "finite and >= 0".into(),
    )?;
    value(
        "accel_mps2",
        o.accel_mps2,
        o.accel_mps2 > 0.0 && o.accel_mps2 <= a_top,
        format!(
            "> 0 and <= {a_top:.3} ({PLAN_MARGIN} of the node's {})",
            limits.a_long_mps2
        ),
    )?;
    value(
        "segment_s",
        o.segment_s,
        o.segment_s >= f64::from(MIN_SEGMENT_S) && o.segment_s <= 10.0,
        format!("within [{MIN_SEGMENT_S}, 10]"),
    )?;
    let mut speeds = Vec::with_capacity(w.len());
    let mut speed = o.speed_mps;
    for (i, p) in w.iter().enumerate() {
        speed = p.speed.unwrap_or(speed);
        let must = format!(
            "within [{START_SPEED_MPS}, {v_top:.3}] ({PLAN_MARGIN} of the node's {})",
            limits.v_mps
        );
        value(
            if p.speed.is_some() {
                "a waypoint's speed"
            } else {
                "speed_mps"
            },
            speed,
            (START_SPEED_MPS..=v_top).contains(&speed),
            must,
        )?;
        if p.stop && i + 1 < w.len() {
            return Err(PlanError::StopBeforeEnd { index: i });
        }
        speeds.push(speed);
    }
    let geometry = Geometry::new(w, o.corner_radius_m, &speeds)?;
    check_headings(w)?;
    let w_top = PLAN_MARGIN * f64::from(limits.w_radps);
    value(
        "yaw_rate_radps",
        o.yaw_rate_radps,
        o.yaw_rate_radps > 0.0 && o.yaw_rate_radps <= w_top,
        format!(
            "> 0 and <= {w_top:.3} ({PLAN_MARGIN} of the node's {})",
            limits.w_radps
        ),
    )?;
    let (t_end, profile) = speed_profile(&geometry, limits, o.accel_mps2, o.yaw_rate_radps);
    let segments = sample(&geometry, &profile, t_end, o.segment_s);
    let mut checker = Checker::new();
    for s in &segments {
        checker.take(s, limits).map_err(PlanError::Segment)?;
    }
    let summary = summarise(&segments, geometry.length());
    Ok(Plan { segments, summary })
}

/// Each waypoint's heading against the route's direction there: the leg leaving the first, the
/// leg reaching the last, the mean of both legs at a corner (the blend's middle).
fn check_headings(w: &[Waypoint]) -> Result<(), PlanError> {
    let dir = |i: usize| (w[i + 1].y - w[i].y).atan2(w[i + 1].x - w[i].x);
    for (i, p) in w.iter().enumerate() {
        let Some(heading) = p.heading else { continue };
        let route = if i == 0 {
            dir(0)
        } else if i + 1 == w.len() {
            dir(i - 1)
        } else {
            let (a, b) = (dir(i - 1), dir(i));
            a + wrap(b - a) / 2.0
        };
        if wrap(heading - route).abs() > HEADING_TOLERANCE_RAD {
            return Err(PlanError::Heading {
                index: i,
                heading,
                route,
            });
        }
    }
    Ok(())
}

fn wrap(a: f64) -> f64 {
    use std::f64::consts::PI;
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// The speed (m/s) and its derivative at every [`DT`], and the arc length reached, scaled to
/// end at the path's end at rest; and the duration.
struct Profile {
    v: Vec<f64>,
    a: Vec<f64>,
    s: Vec<f64>,
}

fn speed_profile(g: &Geometry, limits: &RouteLimits, accel: f64, w_top: f64) -> (f64, Profile) {
    let len = g.length();
    let n = (len / DS).ceil() as usize;
    let ds = len / n as f64;
    let a_lat = PLAN_MARGIN * f64::from(limits.a_lat_mps2);
    // the cap at each step: the cruise speed, and the turns' at the curvature there
    let mut v: Vec<f64> = (0..=n)
        .map(|k| {
            let (point, cruise) = g.at(k as f64 * ds);
            let kappa = point.kappa.abs().max(1e-9);
            cruise.min((a_lat / kappa).sqrt()).min(w_top / kappa)
        })
        .collect();
    v[0] = v[0].min(START_SPEED_MPS);
    for k in 1..=n {
        v[k] = v[k].min((v[k - 1] * v[k - 1] + 2.0 * accel * ds).sqrt());
    }
    v[n] = 0.0;
    for k in (0..n).rev() {
        v[k] = v[k].min((v[k + 1] * v[k + 1] + 2.0 * accel * ds).sqrt());
    }
    // in time: v(t) = v(s(t)), to the end
    let speed_at = |s: f64| {
        let x = (s / ds).clamp(0.0, n as f64);
        let k = (x as usize).min(n - 1);
        v[k] + (x - k as f64) * (v[k + 1] - v[k])
    };
    let mut in_time = Vec::new();
    let mut s = 0.0;
    loop {
        let speed = speed_at(s);
        // the last centimetre: the square-root approach to rest, in one step to the end
        if len - s < 1e-4 || speed < 1e-6 {
            in_time.push(0.0);
            break;
        }
        in_time.push(speed);
        s += speed * DT;
    }
    // the moving average, its exact derivative, and its integral; before the start the speed
    // is the start's, after the end zero
    let half = (SMOOTHING_S / DT / 2.0).round() as isize;
    let at = |k: isize| {
        if k < 0 {
            in_time[0]
        } else {
            in_time.get(k as usize).copied().unwrap_or(0.0)
        }
    };
    let steps = in_time.len() as isize + half;
    let width = (2 * half) as f64;
    let mut sum: f64 = (-half..half).map(at).sum();
    let (mut vs, mut acc) = (Vec::new(), Vec::new());
    for k in 0..steps {
        vs.push(sum / width);
        acc.push((at(k + half) - at(k - half)) / (width * DT));
        sum += at(k + half) - at(k - half);
    }
    let mut arc = vec![0.0; vs.len()];
    for k in 1..vs.len() {
        arc[k] = arc[k - 1] + 0.5 * (vs[k - 1] + vs[k]) * DT;
    }
    // scaled to end exactly at the path's end (the padding before the start moves it by
    // millimetres)
    let scale = len / arc.last().copied().unwrap_or(len);
    for k in 0..vs.len() {
        vs[k] *= scale;
        acc[k] *= scale;
        arc[k] *= scale;
    }
    let last = vs.len() - 1;
    (vs[last], acc[last]) = (0.0, 0.0);
    (
        last as f64 * DT,
        Profile {
            v: vs,
            a: acc,
            s: arc,
        },
    )
}

/// The knots, [`Options::segment_s`] apart, but for the last segment: from the last time the
/// speed is 1.5 times the node's minimum to rest.
fn sample(g: &Geometry, p: &Profile, t_end: f64, segment_s: f64) -> Vec<Segment> {
    let k_of = |t: f64| ((t / DT).round() as usize).min(p.v.len() - 1);
    let v_min = 1.5 * f64::from(MIN_SPEED_MPS);
    let slow = p.v.iter().rposition(|v| *v >= v_min).unwrap_or(0);
    let t_goal = (slow as f64 * DT)
        .min(t_end - f64::from(MIN_SEGMENT_S))
        .max(0.0);
    // whole segments of at least segment_s (the node takes none shorter than its minimum)
    let n = ((t_goal / segment_s).floor() as usize).max(1);
    let mut times: Vec<f64> = (0..=n).map(|i| t_goal * i as f64 / n as f64).collect();
    times.push(t_end);
    if t_goal < f64::from(MIN_SEGMENT_S) {
        times = vec![0.0, t_end];
    }
    let knot = |t: f64| {
        let k = k_of(t);
        let (pt, _) = g.at(p.s[k]);
        let (v, a) = (p.v[k], p.a[k]);
        let normal = [-pt.t[1], pt.t[0]];
        let lateral = v * v * pt.kappa;
        Knot {
            p: pt.p.map(|x| x as f32),
            v: [v * pt.t[0], v * pt.t[1]].map(|x| x as f32),
            a: [
                a * pt.t[0] + lateral * normal[0],
                a * pt.t[1] + lateral * normal[1],
            ]
            .map(|x| x as f32),
        }
    };
    let knots: Vec<Knot> = times.iter().map(|t| knot(*t)).collect();
    times
        .windows(2)
        .zip(knots.windows(2))
        .enumerate()
        .map(|(i, (t, k))| Segment {
            index: i as u32,
            duration_s: (t[1] - t[0]) as f32,
            start: k[0],
            end: k[1],
        })
        .collect()
}

fn summarise(segments: &[Segment], length_m: f64) -> Summary {
    let mut s = Summary {
        length_m,
        ..Summary::default()
    };
    for seg in segments {
        s.duration_s += f64::from(seg.duration_s);
        let q = Quintic::new(&seg.start, &seg.end, seg.duration_s);
        for (_, _, m) in q.checked_points() {
            let peak = |x: &mut f64, y: f32| *x = x.max(f64::from(y.abs()));
            peak(&mut s.speed_mps, m.v);
            peak(&mut s.a_long_mps2, m.a_long);
            peak(&mut s.yaw_rate_radps, m.w);
            peak(&mut s.a_lat_mps2, m.a_lat);
            if m.v > 0.0 {
                peak(&mut s.curvature_per_m, m.w / m.v);
            }
        }
    }
    s
}
