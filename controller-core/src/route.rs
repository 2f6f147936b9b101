//! Routes: any path a host uploads, as quintic Hermite segments between knots that give the
//! COG's position, velocity and acceleration, so that a route is curvature continuous (C2) and
//! the reference's heading, v_d, w_d and their derivatives (Eq. 22) come from its first three
//! derivatives. A route is checked one segment at a time as each arrives ([`Checker`]), held in
//! a fixed-capacity ring ([`Route`]) and driven by a [`Cursor`] that advances with time: each
//! step is bounded, whatever the route's length.
//!
//! A segment carries its duration, not a time stamp: a knot's time in f32 seconds would lose
//! whole milliseconds an hour into a streamed route, a duration keeps its resolution.

use crate::kinematic::CommandLimits;
use crate::math;
use crate::trajectory::{seconds, unicycle_from_derivatives, Reference};

/// Shortest segment, s: a route streamed to the node needs at most two segments a second,
/// which its SDO server's 30 answers a second carry with a third to spare (a segment is ten
/// request and answer pairs: its initiate and nine segments of 7 bytes); the cursor changes
/// segment at most once a period (the control period is far shorter).
pub const MIN_SEGMENT_S: f32 = 0.5;
/// Longest segment, s: a quintic in f32 seconds keeps its conditioning up to here.
pub const MAX_SEGMENT_S: f32 = 60.0;
/// Slowest speed a route may ask for, m/s, except on the approach to a goal (the segment that
/// ends at rest): the VFO's reference must be persistently exciting (Eq. 22, v_d > 0).
pub const MIN_SPEED_MPS: f32 = 0.05;
/// How far a segment's start may be from the end of the one before it, in m, m/s and m/s^2:
/// a host that computes both from the same numbers sends the same f32 twice.
pub const KNOT_TOLERANCE: f32 = 1e-3;
/// Each segment's bounds are checked at this many intervals (17 points, ends included).
pub const CHECK_INTERVALS: u16 = 16;
/// Below this speed (m/s) the heading is not taken from the velocity's direction: the cursor
/// keeps the last one (a goal is approached in a straight line).
const HEADING_SPEED_MPS: f32 = 1e-3;

/// The COG's state at a knot, in the world frame: position (m), velocity (m/s) and
/// acceleration (m/s^2).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Knot {
    /// Position [x, y], m.
    pub p: [f32; 2],
    /// Velocity [x', y'], m/s.
    pub v: [f32; 2],
    /// Acceleration [x'', y''], m/s^2.
    pub a: [f32; 2],
}

impl Knot {
    /// At rest at `p`.
    pub const fn at_rest(p: [f32; 2]) -> Self {
        Self {
            p,
            v: [0.0; 2],
            a: [0.0; 2],
        }
    }

    /// x, y, x', y', x'', y'': the order of a segment's record and of
    /// [`Refusal::NotFinite`]'s field numbers.
    pub fn fields(&self) -> [f32; 6] {
        [
            self.p[0], self.p[1], self.v[0], self.v[1], self.a[0], self.a[1],
        ]
    }

    /// The knot of [`Knot::fields`].
    pub const fn from_fields([x, y, vx, vy, ax, ay]: [f32; 6]) -> Self {
        Self {
            p: [x, y],
            v: [vx, vy],
            a: [ax, ay],
        }
    }

    fn at_rest_exactly(&self) -> bool {
        self.v == [0.0; 2]
    }
}

/// One segment as a host uploads it: its place in the route (0 for the first), its duration,
/// and the knots at its two ends.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Segment {
    /// 0, 1, 2, ... in the order they are driven.
    pub index: u32,
    /// s, within [`MIN_SEGMENT_S`, `MAX_SEGMENT_S`].
    pub duration_s: f32,
    /// Where it starts: the end of the segment before it.
    pub start: Knot,
    /// Where it ends. A velocity of exactly zero makes it the approach to a goal, the route's
    /// last segment, which must end with zero acceleration too.
    pub end: Knot,
}

/// The quintic x(tau), y(tau), tau in [0, duration], that meets both knots' position, velocity
/// and acceleration: the quintic Hermite segment.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Quintic {
    /// s.
    pub duration_s: f32,
    /// x and y: c[k] multiplies tau^k.
    c: [[f32; 6]; 2],
}

/// A point of a curve: position and its first three time derivatives.
type Derivatives = [[f32; 2]; 4];

impl Quintic {
    /// Between `start` and `end`, `duration_s` apart.
    pub fn new(start: &Knot, end: &Knot, duration_s: f32) -> Self {
        let t = duration_s;
        let (t2, t3) = (t * t, t * t * t);
        // one axis: position, velocity and acceleration at both ends
        let axis = |[p0, v0, a0]: [f32; 3], [p1, v1, a1]: [f32; 3]| {
            let dp = p1 - p0;
            [
                p0,
                v0,
                0.5 * a0,
                (20.0 * dp - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t2) / (2.0 * t3),
                (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t2)
                    / (2.0 * t3 * t),
                (12.0 * dp - 6.0 * (v1 + v0) * t + (a1 - a0) * t2) / (2.0 * t3 * t2),
            ]
        };
        let ([px0, py0], [vx0, vy0], [ax0, ay0]) = (start.p, start.v, start.a);
        let ([px1, py1], [vx1, vy1], [ax1, ay1]) = (end.p, end.v, end.a);
        Self {
            duration_s,
            c: [
                axis([px0, vx0, ax0], [px1, vx1, ax1]),
                axis([py0, vy0, ay0], [py1, vy1, ay1]),
            ],
        }
    }

    /// Position and its first three derivatives at `tau` s into the segment.
    pub fn at(&self, tau: f32) -> Derivatives {
        // one axis's position and derivatives, by Horner's rule
        let axis = |[c0, c1, c2, c3, c4, c5]: [f32; 6]| {
            [
                c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5)))),
                c1 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5))),
                2.0 * c2 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5)),
                6.0 * c3 + tau * (24.0 * c4 + tau * 60.0 * c5),
            ]
        };
        let [x, y] = self.c;
        let ([x0, x1, x2, x3], [y0, y1, y2, y3]) = (axis(x), axis(y));
        [[x0, y0], [x1, y1], [x2, y2], [x3, y3]]
    }

    /// The points the checks look at, [`CHECK_INTERVALS`] + 1 with both ends: each one's time
    /// into the segment (s), velocity and what it asks of the robot.
    pub fn checked_points(&self) -> impl Iterator<Item = (f32, [f32; 2], Motion)> + '_ {
        let h = self.duration_s / f32::from(CHECK_INTERVALS);
        (0..=CHECK_INTERVALS).map(move |k| {
            let at_s = f32::from(k) * h;
            let [_, d1, d2, _] = self.at(at_s);
            (at_s, d1, Motion::of(d1, d2))
        })
    }

    /// Its length, m: Simpson's rule over [`CHECK_INTERVALS`] intervals of the speed.
    pub fn length_m(&self) -> f32 {
        let n = CHECK_INTERVALS;
        let h = self.duration_s / f32::from(n);
        let mut sum = 0.0;
        for k in 0..=n {
            let [_, d1, _, _] = self.at(f32::from(k) * h);
            let w = if k == 0 || k == n {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            };
            sum += w * math::sqrt(d1[0] * d1[0] + d1[1] * d1[1]);
        }
        sum * h / 3.0
    }
}

/// What a point of a route asks of the robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion {
    /// Speed, m/s.
    pub v: f32,
    /// v' = (d1 . d2) / v, m/s^2; at rest (a goal's last point) the whole acceleration.
    pub a_long: f32,
    /// w = (d1 x d2) / v^2, rad/s; 0 at rest.
    pub w: f32,
    /// v w = (d1 x d2) / v, m/s^2; 0 at rest.
    pub a_lat: f32,
}

impl Motion {
    /// At a point of velocity `d1` and acceleration `d2`.
    pub fn of(d1: [f32; 2], d2: [f32; 2]) -> Self {
        let v = math::sqrt(sq(d1[0]) + sq(d1[1]));
        if v > HEADING_SPEED_MPS {
            let cross = d1[0] * d2[1] - d1[1] * d2[0];
            Self {
                v,
                a_long: (d1[0] * d2[0] + d1[1] * d2[1]) / v,
                w: cross / (v * v),
                a_lat: cross / v,
            }
        } else {
            Self {
                v,
                a_long: math::sqrt(sq(d2[0]) + sq(d2[1])),
                w: 0.0,
                a_lat: 0.0,
            }
        }
    }
}

/// The bounds a route must keep, from the command limits (those of the tracker's output: a
/// route at them leaves the tracker no margin, and the host's planner is expected to stay
/// below them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RouteLimits {
    /// Speed, m/s.
    pub v_mps: f32,
    /// |w|, rad/s.
    pub w_radps: f32,
    /// |v'|, m/s^2.
    pub a_long_mps2: f32,
    /// |v^2 kappa| = |v w|, m/s^2.
    pub a_lat_mps2: f32,
    /// Minimum speed except on a goal's approach, m/s.
    pub v_min_mps: f32,
}

impl RouteLimits {
    /// The command limits' speeds, their acceleration for both the longitudinal and the
    /// lateral one (each is half the grip, `CommandLimits::for_vehicle`), and
    /// [`MIN_SPEED_MPS`].
    pub fn within(c: &CommandLimits) -> Self {
        Self {
            v_mps: c.v_mps,
            w_radps: c.w_radps,
            a_long_mps2: c.a_mps2,
            a_lat_mps2: c.a_mps2,
            v_min_mps: MIN_SPEED_MPS,
        }
    }
}

/// The deceleration along a route that runs dry, m/s^2: half the command limit's, which leaves
/// the tracker the other half.
pub fn underrun_decel(c: &CommandLimits) -> f32 {
    0.5 * c.a_mps2
}

/// A quantity of a segment that a bound is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Quantity {
    /// Duration, s.
    Duration,
    /// Distance between a segment's start and the end before it, m.
    PositionJump,
    /// The same for the velocity, m/s.
    VelocityJump,
    /// The same for the acceleration, m/s^2.
    AccelerationJump,
    /// Speed, m/s (too high, or below the minimum away from a goal).
    Speed,
    /// |w|, rad/s.
    YawRate,
    /// |v'|, m/s^2.
    LongitudinalAcceleration,
    /// |v w|, m/s^2.
    LateralAcceleration,
    /// |a| at a goal, which must be 0 (m/s^2): the robot would not stay there.
    GoalAcceleration,
}

impl Quantity {
    /// Its name and unit in messages.
    pub fn name(self) -> &'static str {
        match self {
            Quantity::Duration => "duration (s)",
            Quantity::PositionJump => "jump in position at the start knot (m)",
            Quantity::VelocityJump => "jump in velocity at the start knot (m/s)",
            Quantity::AccelerationJump => "jump in acceleration at the start knot (m/s^2)",
            Quantity::Speed => "speed (m/s)",
            Quantity::YawRate => "yaw rate (rad/s)",
            Quantity::LongitudinalAcceleration => "longitudinal acceleration (m/s^2)",
            Quantity::LateralAcceleration => "lateral acceleration (m/s^2)",
            Quantity::GoalAcceleration => "acceleration at the goal (m/s^2)",
        }
    }
}

/// Why a segment was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Refusal {
    /// Its index is not the next one.
    OutOfOrder {
        /// The index the route waits for.
        expected: u32,
    },
    /// A field is NaN or infinite: 0 duration, 1-6 the start knot (x, y, x', y', x'', y''),
    /// 7-12 the end knot.
    NotFinite {
        /// The field's place, as above.
        field: u8,
    },
    /// A quantity beyond its bound.
    Bound {
        /// What.
        quantity: Quantity,
        /// Its value (at the worst point checked).
        value: f32,
        /// The bound it broke: a maximum, or for a too-low speed or duration the minimum.
        bound: f32,
        /// Where in the segment, s.
        at_s: f32,
    },
    /// The route holds as many segments as it can (its holder's refusal: the checks pass).
    Full {
        /// Its capacity, segments.
        capacity: u16,
    },
    /// The route already ends at a goal: nothing may follow it.
    AfterGoal,
    /// The velocity turns by more than 90 degrees between two points checked (a cusp: the
    /// robot would drive backwards, or turn on the spot, which the tracker is not shown to
    /// handle).
    Reversing {
        /// The later of the two points, s into the segment.
        at_s: f32,
    },
}

/// A refused segment: which one, and why.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SegmentError {
    /// The index the segment carried.
    pub index: u32,
    /// Why.
    pub refusal: Refusal,
}

impl SegmentError {
    /// Segment `index` refused by a route of `capacity` segments that holds as many.
    pub fn full(index: u32, capacity: usize) -> Self {
        Self {
            index,
            refusal: Refusal::Full {
                capacity: u16::try_from(capacity).unwrap_or(u16::MAX),
            },
        }
    }
}

impl core::fmt::Display for SegmentError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "segment {}: ", self.index)?;
        match self.refusal {
            Refusal::OutOfOrder { expected } => write!(f, "out of order, expected {expected}"),
            Refusal::NotFinite { field } => write!(f, "field {field} is not finite"),
            Refusal::Bound {
                quantity: q @ (Quantity::Duration | Quantity::Speed),
                value,
                bound,
                at_s,
            } if value < bound => write!(
                f,
                "{} {value} at {at_s} s is below the minimum {bound}",
                q.name()
            ),
            Refusal::Bound {
                quantity,
                value,
                bound,
                at_s,
            } => write!(
                f,
                "{} {value} at {at_s} s is above the limit {bound}",
                quantity.name()
            ),
            Refusal::Full { capacity } => write!(f, "the route is full ({capacity} segments)"),
            Refusal::AfterGoal => write!(f, "the route already ends at a goal"),
            Refusal::Reversing { at_s } => write!(f, "it reverses at {at_s} s"),
        }
    }
}

/// The checks on a stream of segments: the uploader's state (the next index, the last end, and
/// whether it was a goal). The node runs it on each segment as it arrives; a host tool runs the
/// same code on a file without a bus.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Checker {
    next: u32,
    last_end: Option<Knot>,
}

impl Checker {
    /// For a new route.
    pub const fn new() -> Self {
        Self {
            next: 0,
            last_end: None,
        }
    }

    /// The index the next segment must carry (the number checked so far).
    pub fn next_index(&self) -> u32 {
        self.next
    }

    /// `Ok` if `seg` may follow the segments taken so far; nothing changes either way. Bounded:
    /// [`CHECK_INTERVALS`] + 1 points of the quintic.
    pub fn check(&self, seg: &Segment, limits: &RouteLimits) -> Result<(), SegmentError> {
        let refuse = |refusal| SegmentError {
            index: seg.index,
            refusal,
        };
        if seg.index != self.next {
            return Err(refuse(Refusal::OutOfOrder {
                expected: self.next,
            }));
        }
        if self.last_end.is_some_and(|k| k.at_rest_exactly()) {
            return Err(refuse(Refusal::AfterGoal));
        }
        let fields = [seg.duration_s]
            .into_iter()
            .chain(seg.start.fields())
            .chain(seg.end.fields());
        for (i, x) in (0u8..).zip(fields) {
            if !x.is_finite() {
                return Err(refuse(Refusal::NotFinite { field: i }));
            }
        }
        let bound = |quantity, value, bound, at_s| {
            refuse(Refusal::Bound {
                quantity,
                value,
                bound,
                at_s,
            })
        };
        let d = seg.duration_s;
        if d < MIN_SEGMENT_S {
            return Err(bound(Quantity::Duration, d, MIN_SEGMENT_S, 0.0));
        }
        if d > MAX_SEGMENT_S {
            return Err(bound(Quantity::Duration, d, MAX_SEGMENT_S, 0.0));
        }
        if let Some(last) = &self.last_end {
            let dist = |a: [f32; 2], b: [f32; 2]| math::sqrt(sq(a[0] - b[0]) + sq(a[1] - b[1]));
            let jumps = [
                (Quantity::PositionJump, dist(seg.start.p, last.p)),
                (Quantity::VelocityJump, dist(seg.start.v, last.v)),
                (Quantity::AccelerationJump, dist(seg.start.a, last.a)),
            ];
            for (q, by) in jumps {
                if by > KNOT_TOLERANCE {
                    return Err(bound(q, by, KNOT_TOLERANCE, 0.0));
                }
            }
        }
        let goal = seg.end.at_rest_exactly();
        if goal {
            let a = math::sqrt(sq(seg.end.a[0]) + sq(seg.end.a[1]));
            if a > 0.0 {
                return Err(bound(Quantity::GoalAcceleration, a, 0.0, d));
            }
        }
        let q = Quintic::new(&seg.start, &seg.end, d);
        let mut before = [0.0; 2];
        for (k, (at_s, d1, m)) in q.checked_points().enumerate() {
            // forward only: no velocity at more than 90 degrees to the last one checked that
            // had a direction (below 1 mm/s it has none: the creep of a goal's last
            // millimetre, whichever way, is the posture law's to correct)
            if m.v > HEADING_SPEED_MPS {
                if d1[0] * before[0] + d1[1] * before[1] < 0.0 {
                    return Err(refuse(Refusal::Reversing { at_s }));
                }
                before = d1;
            }
            if m.v > limits.v_mps {
                return Err(bound(Quantity::Speed, m.v, limits.v_mps, at_s));
            }
            // a goal's approach may slow below the minimum, but starts at it at least: the
            // cursor hands over to the stop where it falls below (see `Cursor::next`)
            if (!goal || k == 0) && m.v < limits.v_min_mps {
                return Err(bound(Quantity::Speed, m.v, limits.v_min_mps, at_s));
            }
            let checks = [
                (
                    Quantity::LongitudinalAcceleration,
                    m.a_long,
                    limits.a_long_mps2,
                ),
                (Quantity::YawRate, m.w, limits.w_radps),
                (Quantity::LateralAcceleration, m.a_lat, limits.a_lat_mps2),
            ];
            for (quantity, value, limit) in checks {
                if value.abs() > limit {
                    return Err(bound(quantity, value.abs(), limit, at_s));
                }
            }
        }
        Ok(())
    }

    /// Checks `seg` and, if it passes, counts it as taken: the checked segment, for a
    /// [`Route`] to hold (its length computed here, so that holding it is a copy).
    pub fn take(&mut self, seg: &Segment, limits: &RouteLimits) -> Result<Checked, SegmentError> {
        self.check(seg, limits)?;
        self.next += 1;
        self.last_end = Some(seg.end);
        Ok(Checked {
            start: seg.start,
            held: Held {
                duration_s: seg.duration_s,
                end: seg.end,
                length_m: Quintic::new(&seg.start, &seg.end, seg.duration_s).length_m(),
                duration_ns: ns(seg.duration_s),
            },
        })
    }
}

impl Checker {
    /// Checks `seg` and holds it in `route`, where the checker and the route are one owner's
    /// (a host's, a test's): a full route refuses it first, so that a refusal changes
    /// neither.
    pub fn append<const N: usize>(
        &mut self,
        seg: &Segment,
        limits: &RouteLimits,
        route: &mut Route<N>,
    ) -> Result<(), SegmentError> {
        if route.free() == 0 {
            return Err(SegmentError::full(seg.index, N));
        }
        let c = self.take(seg, limits)?;
        route
            .push(c)
            .map_err(|Full| SegmentError::full(seg.index, N))
    }
}

/// A segment a [`Checker`] took: the only thing a [`Route`] holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Checked {
    start: Knot,
    held: Held,
}

fn sq(x: f32) -> f32 {
    x * x
}

/// `s` seconds in whole nanoseconds (`as` saturates: NaN and negatives give 0).
fn ns(s: f32) -> u64 {
    (f64::from(s) * 1e9 + 0.5) as u64
}

/// A held segment: what the cursor needs of it (its start is the end of the one before).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
struct Held {
    duration_s: f32,
    end: Knot,
    length_m: f32,
    /// The duration in whole nanoseconds, for the cursor's clock (computed when checked: in
    /// f64, which the Cortex-M4F computes in software).
    duration_ns: u64,
}

/// Bytes a [`Route`] holds per segment.
pub const BYTES_PER_SEGMENT: usize = core::mem::size_of::<Held>();

/// Up to `N` segments of a route, oldest first: the first one held is the one being driven.
/// Holds only what a [`Checker`] took, in its order; pushing while it is driven streams a route
/// longer than `N`.
#[derive(Clone, Debug, PartialEq)]
pub struct Route<const N: usize> {
    /// The start of the oldest segment held.
    start: Knot,
    ring: [Held; N],
    head: usize,
    len: usize,
    /// The last segment pushed ends at a goal (kept, not looked up: the cursor asks each
    /// period).
    goal: bool,
    /// The length of the segments held, m.
    held_m: f32,
}

impl<const N: usize> Default for Route<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// A route holds as many segments as it can.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Full;

impl<const N: usize> Route<N> {
    /// Empty.
    pub const fn new() -> Self {
        Self {
            start: Knot::at_rest([0.0; 2]),
            ring: [Held {
                duration_s: 0.0,
                end: Knot::at_rest([0.0; 2]),
                length_m: 0.0,
                duration_ns: 0,
            }; N],
            head: 0,
            len: 0,
            goal: false,
            held_m: 0.0,
        }
    }

    /// Empty again (in constant time: nothing is erased).
    pub fn clear(&mut self) {
        (self.head, self.len, self.goal, self.held_m) = (0, 0, false, 0.0);
    }

    /// Segments held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Segments it can still take.
    pub fn free(&self) -> usize {
        N - self.len
    }

    /// Whether the last segment pushed ends at a goal.
    pub fn ends_at_goal(&self) -> bool {
        self.goal
    }

    /// Length of the segments held, m.
    pub fn held_m(&self) -> f32 {
        self.held_m
    }

    /// Holds `c` after the segments held, if there is room; else it changes nothing. A copy.
    pub fn push(&mut self, c: Checked) -> Result<(), Full> {
        if self.len == N {
            return Err(Full);
        }
        if self.len == 0 {
            self.start = c.start;
        }
        if let Some(slot) = self.ring.get_mut((self.head + self.len) % N) {
            *slot = c.held;
        }
        self.len += 1;
        self.held_m += c.held.length_m;
        self.goal = c.held.end.at_rest_exactly();
        Ok(())
    }

    fn front(&self) -> Option<(Quintic, u64, f32)> {
        let h = self.ring.get(self.head).filter(|_| self.len > 0)?;
        Some((
            Quintic::new(&self.start, &h.end, h.duration_s),
            h.duration_ns,
            h.length_m,
        ))
    }

    fn pop(&mut self) {
        if let Some(h) = self.ring.get(self.head).filter(|_| self.len > 0) {
            self.start = h.end;
            self.held_m -= h.length_m;
            self.head = (self.head + 1) % N;
            self.len -= 1;
            if self.len == 0 {
                self.held_m = 0.0;
            }
        }
    }
}

/// Where a [`Cursor`] is on its route.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Progress {
    /// On time along the route.
    Driving,
    /// The route held too little to go on at speed: slowing along it at the path's
    /// deceleration, to stop before its last knot.
    Underrun,
    /// At the route's end, at rest: its goal, or where an underrun stopped it.
    Ended,
}

/// The segment being driven, how far into it (in the route's own time) and the speed scale: 1
/// on time, below 1 while an underrun slows the robot along the route.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cursor {
    seg: Quintic,
    /// Its duration, ns.
    seg_ns: u64,
    /// The route's time into `seg`, ns: whole nanoseconds, so that hours of periods add up
    /// to the route's time exactly (as `trajectory::PathClock` counts them).
    tau_ns: u64,
    /// Distance driven into `seg`, m.
    done_m: f32,
    /// Length of `seg`, m.
    seg_m: f32,
    /// The speed along the route, m/s, while slowing (the route's own speed scaled).
    slowing: Option<f32>,
    ended: bool,
    /// It ended on its goal's approach, not slowed by an underrun.
    arrived: bool,
    /// The heading kept where the speed is too low to give one.
    theta: f32,
    /// Path deceleration of an underrun, m/s^2.
    a_stop: f32,
    /// The control period, s and ns.
    dt: f32,
    step_ns: u64,
}

impl Cursor {
    /// At the start of `route`'s first held segment, stepped by `dt` (s) each period and
    /// slowing at `a_stop_mps2` (m/s^2, > 0) if it runs dry; `None` if it holds none.
    pub fn start<const N: usize>(route: &Route<N>, a_stop_mps2: f32, dt: f32) -> Option<Self> {
        let (seg, seg_ns, seg_m) = route.front()?;
        let [_, d1, d2, _] = seg.at(0.0);
        let theta = if sq(d1[0]) + sq(d1[1]) > sq(HEADING_SPEED_MPS) {
            math::atan2(d1[1], d1[0])
        } else {
            math::atan2(d2[1], d2[0])
        };
        Some(Self {
            seg,
            seg_ns,
            tau_ns: 0,
            done_m: 0.0,
            seg_m,
            slowing: None,
            ended: false,
            arrived: false,
            theta,
            a_stop: a_stop_mps2,
            dt,
            step_ns: ns(dt),
        })
    }

    /// The route's time into the segment, s.
    fn tau(&self) -> f32 {
        seconds(self.tau_ns)
    }

    /// The goal it ended on, once it ended on its goal's approach (not slowed by an underrun,
    /// nor at a last knot that is no goal): the COG pose [x, y, theta]
    /// of the route's last knot (m, rad), with the heading it kept on the approach.
    pub fn goal(&self) -> Option<[f32; 3]> {
        let [p, ..] = self.seg.at(seconds(self.seg_ns));
        self.arrived.then_some([p[0], p[1], self.theta])
    }

    /// Where it is.
    pub fn progress(&self) -> Progress {
        match (self.ended, self.slowing) {
            (true, _) => Progress::Ended,
            (false, Some(_)) => Progress::Underrun,
            (false, None) => Progress::Driving,
        }
    }

    /// The reference now, for a vehicle whose COM is `d` (m) ahead of its COG, and the route's
    /// speed there (m/s).
    fn evaluate(&self, d: f32) -> (Reference, f32) {
        let [p, d1, d2, d3] = self.seg.at(self.tau());
        let v2 = sq(d1[0]) + sq(d1[1]);
        // heading, its cosine and sine (the velocity's direction), and the unicycle's speeds
        let (theta, c, s, v, w, v_dot, w_dot) = if v2 > sq(HEADING_SPEED_MPS) {
            let (theta, v, w, v_dot, w_dot) = unicycle_from_derivatives(d1, d2, d3);
            (theta, d1[0] / v, d1[1] / v, v, w, v_dot, w_dot)
        } else {
            let (s, c) = math::sin_cos(self.theta);
            (self.theta, c, s, 0.0, 0.0, 0.0, 0.0)
        };
        // Slowing: the speed u along the route replaces v (the path, hence kappa = w / v, is
        // the same), and it falls at a_stop: w_d = u kappa, w_d' = u' kappa + u^2 kappa' / v,
        // with kappa' = dkappa/dtau = (w' v - w v') / v^2.
        let (v_d, w_d, v_d_dot, w_d_dot) = match self.slowing {
            _ if self.ended => (0.0, 0.0, 0.0, 0.0),
            None => (v, w, v_dot, w_dot),
            Some(u) if v > HEADING_SPEED_MPS => {
                let kappa = w / v;
                let kappa_dot = (w_dot * v - w * v_dot) / (v * v);
                let u_dot = if u > 0.0 { -self.a_stop } else { 0.0 };
                (u, u * kappa, u_dot, u_dot * kappa + u * u * kappa_dot / v)
            }
            Some(_) => (0.0, 0.0, 0.0, 0.0),
        };
        let r = Reference {
            q_d: [p[0] + d * c, p[1] + d * s, theta],
            q_cd: p,
            v_d,
            w_d,
            v_d_dot,
            w_d_dot,
        };
        (r, v)
    }

    /// The reference now, for a vehicle whose COM is `d` (m) ahead of its COG.
    pub fn reference(&self, d: f32) -> Reference {
        self.evaluate(d).0
    }

    /// The reference now (as [`Cursor::reference`]), then one period on: the control
    /// period's one evaluation of the segment. Starts slowing when what `route` still holds
    /// ahead is no more than the distance to stop from the speed now plus one period's travel,
    /// and ends at the route's last knot or where the slowing stops it. Changes segment at
    /// most once (segments are at least [`MIN_SEGMENT_S`] long, far more than a period).
    pub fn next<const N: usize>(&mut self, route: &mut Route<N>, d: f32) -> Reference {
        let (r, v) = self.evaluate(d);
        self.theta = r.q_d[2];
        if self.ended {
            return r;
        }
        // on a goal's approach, where the speed falls below the route's minimum, the tracking
        // ends: the VFO needs v_d > 0 (Eq. 22), and below it its heading drifts (in the
        // committed routes the robot is then 5-7 mm from the goal and within 0.013 rad of its
        // heading, where it then turns by 0.05-0.13 rad in the last 0.3 s); the node brakes
        // from there
        if route.ends_at_goal() && route.len() == 1 && v < MIN_SPEED_MPS {
            self.ended = true;
            self.arrived = self.slowing.is_none();
            return r;
        }
        let dt = self.dt;
        let ahead = route.held_m() - self.done_m;
        if self.slowing.is_none() && !route.ends_at_goal() {
            let stopping = v * v / (2.0 * self.a_stop) + v * dt;
            if ahead <= stopping {
                self.slowing = Some(v);
            }
        }
        // the route's time runs at u / v of the clock while slowing, u the speed at the end
        // of the period (so that the stop, u^2 / (2 a) less half a period's travel, fits)
        let (step_m, step_ns) = match self.slowing {
            None => (v * dt, self.step_ns),
            Some(u) => {
                let next = (u - self.a_stop * dt).max(0.0);
                self.slowing = Some(next);
                self.ended = next == 0.0;
                let scale = if v > HEADING_SPEED_MPS { next / v } else { 0.0 };
                // (as saturates: a scale of 0 gives 0)
                (next * dt, (scale * self.step_ns as f32) as u64)
            }
        };
        self.tau_ns += step_ns;
        self.done_m += step_m;
        if self.tau_ns >= self.seg_ns {
            let over = self.tau_ns - self.seg_ns;
            let seg_m = self.seg_m;
            route.pop();
            match route.front() {
                Some((seg, seg_ns, len)) => {
                    *self = Self {
                        seg,
                        seg_ns,
                        tau_ns: over,
                        done_m: self.done_m - seg_m,
                        seg_m: len,
                        ..*self
                    };
                }
                None => {
                    // the last knot: stay on it
                    self.tau_ns = self.seg_ns;
                    self.done_m = seg_m;
                    self.ended = true;
                }
            }
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::wrap_angle;
    use crate::trajectory::{reference, Path};
    use crate::VehicleParams;

    /// A route and its checker, one owner's.
    #[derive(Clone, Debug, PartialEq)]
    struct Holder<const N: usize>(Checker, Route<N>);

    impl<const N: usize> Holder<N> {
        fn new() -> Self {
            Self(Checker::new(), Route::new())
        }

        fn append(&mut self, seg: &Segment, l: &RouteLimits) -> Result<(), SegmentError> {
            self.0.append(seg, l, &mut self.1)
        }
    }

    fn limits() -> RouteLimits {
        RouteLimits::within(&CommandLimits::for_vehicle(&VehicleParams::PAPER, 30.0))
    }

    /// The paper circle's COG state at `t` s: radius 2.5 m at 0.5 m/s about the origin.
    fn circle_knot(t: f32) -> Knot {
        let (r, v) = (2.5f32, 0.5f32);
        let phi = v * t / r;
        let (s, c) = (phi.sin(), phi.cos());
        Knot {
            p: [r * c, r * s],
            v: [-v * s, v * c],
            a: [-v * v / r * c, -v * v / r * s],
        }
    }

    fn circle_segment(index: u32, duration_s: f32) -> Segment {
        let t0 = index as f32 * duration_s;
        Segment {
            index,
            duration_s,
            start: circle_knot(t0),
            end: circle_knot(t0 + duration_s),
        }
    }

    /// A straight segment along x from `x0` with speed and acceleration at each end.
    fn line(index: u32, x0: f32, d: f32, (v0, a0): (f32, f32), (v1, a1): (f32, f32)) -> Segment {
        // the position a quintic would reach is free: take the one of constant jerk between
        // the two accelerations, which keeps the speed monotone for the cases below
        let x1 = x0 + v0 * d + (2.0 * a0 + a1) * d * d / 6.0;
        Segment {
            index,
            duration_s: d,
            start: Knot {
                p: [x0, 0.0],
                v: [v0, 0.0],
                a: [a0, 0.0],
            },
            end: Knot {
                p: [x1, 0.0],
                v: [v1, 0.0],
                a: [a1, 0.0],
            },
        }
    }

    #[test]
    fn a_quintic_meets_both_knots_and_its_derivatives_are_its_slopes() {
        let (a, b) = (circle_knot(0.0), circle_knot(1.7));
        let q = Quintic::new(&a, &b, 1.7);
        let close = |x: [f32; 2], y: [f32; 2], tol: f32| {
            (x[0] - y[0]).abs() < tol && (x[1] - y[1]).abs() < tol
        };
        let [p0, v0, a0, _] = q.at(0.0);
        let [p1, v1, a1, _] = q.at(1.7);
        assert!(close(p0, a.p, 1e-6) && close(v0, a.v, 1e-6) && close(a0, a.a, 1e-6));
        assert!(close(p1, b.p, 1e-5) && close(v1, b.v, 1e-5) && close(a1, b.a, 1e-4));
        let h = 1e-3;
        for k in 1..10 {
            let t = 0.17 * k as f32;
            let (lo, mid, hi) = (q.at(t - h), q.at(t), q.at(t + h));
            for n in 0..3 {
                let slope = [
                    (hi[n][0] - lo[n][0]) / (2.0 * h),
                    (hi[n][1] - lo[n][1]) / (2.0 * h),
                ];
                assert!(close(slope, mid[n + 1], 2e-3), "derivative {n} at {t}");
            }
        }
        // an arc of 0.34 rad: its length is r phi
        assert!((q.length_m() - 2.5 * 0.34).abs() < 1e-5);
    }

    /// The closed-form circle and the same circle as a streamed route of 1 s segments, driven
    /// for 3 laps through a buffer of 8: the same reference, whatever segment it is in.
    #[test]
    fn a_route_through_a_small_buffer_gives_the_closed_forms_reference() {
        let (dt, d) = (1e-3, 0.05);
        let mut route = Holder::<8>::new();
        let mut next = 0;
        while route.1.free() > 0 {
            route.append(&circle_segment(next, 1.0), &limits()).unwrap();
            next += 1;
        }
        let mut cursor = Cursor::start(&route.1, 0.5, 1e-3).unwrap();
        for tick in 0..94_000u32 {
            let t = tick as f32 * dt;
            let (r, exact) = (
                cursor.next(&mut route.1, d),
                reference(&Path::PAPER_CIRCLE, d, t),
            );
            let e = (r.q_d[0] - exact.q_d[0]).hypot(r.q_d[1] - exact.q_d[1]);
            assert!(e < 2e-4, "{e} m off at {t} s");
            assert!(
                wrap_angle(r.q_d[2] - exact.q_d[2]).abs() < 1e-4,
                "heading at {t}"
            );
            assert!((r.v_d - exact.v_d).abs() < 1e-4 && (r.w_d - exact.w_d).abs() < 1e-4);
            assert!(r.v_d_dot.abs() < 1e-3 && r.w_d_dot.abs() < 1e-3);
            assert_eq!(cursor.progress(), Progress::Driving, "at {t} s");
            // the host keeps the buffer full
            if route.1.free() > 0 {
                route.append(&circle_segment(next, 1.0), &limits()).unwrap();
                next += 1;
            }
        }
    }

    /// A host that stops appending on a curve: the robot slows along the route at the stated
    /// deceleration, from the period the route holds no more than the distance to stop, and
    /// stops on the circle before its last knot.
    #[test]
    fn a_route_that_runs_dry_on_a_curve_stops_on_it_before_its_last_knot() {
        let (dt, a_stop) = (1e-3, 0.5);
        let mut route = Holder::<4>::new();
        for i in 0..4 {
            route.append(&circle_segment(i, 1.0), &limits()).unwrap();
        }
        let last = circle_knot(4.0);
        let mut cursor = Cursor::start(&route.1, a_stop, dt).unwrap();
        let (mut speed, mut slowing_at, mut travel) = (0.5f32, None, 0.0f32);
        for tick in 0..10_000 {
            let r = cursor.next(&mut route.1, 0.0);
            let off_circle = (r.q_cd[0].hypot(r.q_cd[1]) - 2.5).abs();
            assert!(off_circle < 1e-4, "{off_circle} m off the circle");
            // the speed never rises and falls at no more than a_stop
            assert!(
                r.v_d <= speed + 1e-5 && speed - r.v_d <= a_stop * dt + 1e-5,
                "{} after {speed} at {tick}",
                r.v_d
            );
            if let Some(w) = (r.v_d > 0.0).then(|| r.w_d / r.v_d) {
                assert!((w - 0.4).abs() < 1e-3, "curvature {w}");
            }
            speed = r.v_d;
            if cursor.progress() == Progress::Underrun && slowing_at.is_none() {
                slowing_at = Some(tick);
            }
            if slowing_at.is_some() {
                travel += r.v_d * dt;
            }
            if cursor.progress() == Progress::Ended {
                break;
            }
        }
        assert_eq!(cursor.progress(), Progress::Ended);
        let stop = cursor.reference(0.0);
        assert_eq!((stop.v_d, stop.w_d), (0.0, 0.0));
        // stopped within v^2 / (2 a) of where it began to slow, and short of the last knot by
        // at most one period's travel more than that margin
        assert!(travel <= 0.25 + 0.5 * dt + 1e-3, "{travel} m");
        let short = (stop.q_cd[0] - last.p[0]).hypot(stop.q_cd[1] - last.p[1]);
        assert!(
            short > 0.0 && short < 0.5 * dt + 2e-3,
            "{short} m short of the last knot"
        );
        // it started slowing 0.25 m / 0.5 m/s = 0.5 s before the route's end would be reached
        let begun = slowing_at.unwrap() as f32 * dt;
        assert!((begun - 3.5).abs() < 0.01, "slowing from {begun} s");
    }

    /// A straight approach that ends at rest: the route decelerates itself, the cursor ends
    /// on the goal with the approach's heading, and no underrun is declared on the way.
    #[test]
    fn a_route_to_a_goal_ends_there_at_rest_without_an_underrun() {
        let mut route = Holder::<4>::new();
        // a long segment first: 30 s, where the time into it passes 2^32 ns
        route
            .append(&line(0, 0.0, 30.0, (0.5, 0.0), (0.5, 0.0)), &limits())
            .unwrap();
        // from 0.5 m/s to rest in 2 s with zero end acceleration: a quintic brake
        let approach = Segment {
            index: 1,
            duration_s: 2.0,
            start: Knot {
                p: [15.0, 0.0],
                v: [0.5, 0.0],
                a: [0.0, 0.0],
            },
            end: Knot::at_rest([15.5, 0.0]),
        };
        route.append(&approach, &limits()).unwrap();
        assert!(route.1.ends_at_goal());
        let mut cursor = Cursor::start(&route.1, 0.5, 1e-3).unwrap();
        for tick in 0..33_000 {
            let x = cursor.next(&mut route.1, 0.0).q_cd[0];
            if tick == 20_000 {
                assert!((x - 10.0).abs() < 1e-5, "{x} m at 20 s");
            }
            assert_ne!(cursor.progress(), Progress::Underrun);
        }
        assert_eq!(cursor.progress(), Progress::Ended);
        // ended where the approach fell below the minimum speed: on the line, short of the
        // goal by what the smoothstep braking covers below 0.05 m/s (7.2 mm: v0 T times the
        // integral of 1 - 3 s^2 + 2 s^3 from s = 0.8), at rest
        let r = cursor.reference(0.05);
        let short = 15.5 - r.q_cd[0];
        assert!(
            short > 0.005 && short < 0.01 && r.q_cd[1].abs() < 1e-6,
            "{short} m short"
        );
        assert!(r.q_d[2].abs() < 1e-6);
        assert_eq!([r.v_d, r.w_d], [0.0, 0.0]);
    }

    /// Every refusal names the segment and the bound, and leaves the route as it was.
    #[test]
    fn each_refused_segment_is_named_with_its_bound_and_changes_nothing() {
        let l = limits();
        let mut route = Holder::<3>::new();
        route.append(&circle_segment(0, 1.0), &l).unwrap();
        let ok = circle_segment(1, 1.0);
        let with = |f: &dyn Fn(&mut Segment)| {
            let mut s = ok;
            f(&mut s);
            s
        };
        let bound = |q: Quantity| move |r: Refusal| matches!(r, Refusal::Bound { quantity, .. } if quantity == q);
        type Expect<'a> = &'a dyn Fn(Refusal) -> bool;
        let cases: [(&str, Segment, Expect); 10] = [
            ("index", with(&|s| s.index = 2), &|r| {
                r == Refusal::OutOfOrder { expected: 1 }
            }),
            ("NaN", with(&|s| s.end.v[1] = f32::NAN), &|r| {
                r == Refusal::NotFinite { field: 10 }
            }),
            ("inf", with(&|s| s.duration_s = f32::INFINITY), &|r| {
                r == Refusal::NotFinite { field: 0 }
            }),
            (
                "short",
                with(&|s| s.duration_s = 0.2),
                &bound(Quantity::Duration),
            ),
            (
                "back in time",
                with(&|s| s.duration_s = -1.0),
                &bound(Quantity::Duration),
            ),
            (
                "long",
                with(&|s| s.duration_s = 61.0),
                &bound(Quantity::Duration),
            ),
            (
                "position",
                with(&|s| s.start.p[0] += 0.01),
                &bound(Quantity::PositionJump),
            ),
            (
                "velocity",
                with(&|s| s.start.v[1] += 0.01),
                &bound(Quantity::VelocityJump),
            ),
            (
                "acceleration",
                with(&|s| s.start.a[0] += 0.01),
                &bound(Quantity::AccelerationJump),
            ),
            (
                "goal",
                with(&|s| s.end.v = [0.0; 2]),
                &bound(Quantity::GoalAcceleration),
            ),
        ];
        for (name, seg, expected) in cases {
            let before = route.clone();
            let e = route.append(&seg, &l).unwrap_err();
            assert_eq!(e.index, seg.index, "{name}");
            assert!(expected(e.refusal), "{name}: {e}");
            assert_eq!(route, before, "{name} changed the route");
        }
        // the bounds on the motion, each on a first segment of its own
        let motion = [
            (
                "too fast",
                line(0, 0.0, 1.0, (3.5, 0.0), (3.5, 0.0)),
                Quantity::Speed,
            ),
            (
                "too slow",
                line(0, 0.0, 1.0, (0.01, 0.0), (0.01, 0.0)),
                Quantity::Speed,
            ),
            (
                "braking too hard",
                line(0, 0.0, 0.5, (2.5, -4.0), (0.5, -4.0)),
                Quantity::LongitudinalAcceleration,
            ),
        ];
        for (name, seg, quantity) in motion {
            let e = Holder::<2>::new().append(&seg, &l).unwrap_err();
            assert!(bound(quantity)(e.refusal), "{name}: {e}");
        }
        // turning: 8 rad/s at 0.3 m/s (2.4 m/s^2 sideways), then 2 m/s on a 1 m radius
        let arc = |v: f32, r: f32| {
            let k = |t: f32| {
                let phi = v * t / r;
                Knot {
                    p: [r * phi.cos(), r * phi.sin()],
                    v: [-v * phi.sin(), v * phi.cos()],
                    a: [-v * v / r * phi.cos(), -v * v / r * phi.sin()],
                }
            };
            Segment {
                index: 0,
                duration_s: 0.5,
                start: k(0.0),
                end: k(0.5),
            }
        };
        let e = Holder::<2>::new()
            .append(&arc(0.3, 0.0375), &l)
            .unwrap_err();
        assert!(bound(Quantity::YawRate)(e.refusal), "{e}");
        let e = Holder::<2>::new().append(&arc(2.0, 1.0), &l).unwrap_err();
        assert!(bound(Quantity::LateralAcceleration)(e.refusal), "{e}");
        // full, then after a goal
        route.append(&ok, &l).unwrap();
        route.append(&circle_segment(2, 1.0), &l).unwrap();
        let e = route.append(&circle_segment(3, 1.0), &l).unwrap_err();
        assert_eq!(e.refusal, Refusal::Full { capacity: 3 });
        let mut goal = Holder::<4>::new();
        goal.append(&line(0, 0.0, 2.0, (0.5, 0.0), (0.5, 0.0)), &l)
            .unwrap();
        let stop = Segment {
            index: 1,
            duration_s: 2.0,
            start: line(0, 0.0, 2.0, (0.5, 0.0), (0.5, 0.0)).end,
            end: Knot::at_rest([1.5, 0.0]),
        };
        goal.append(&stop, &l).unwrap();
        let more = Segment {
            index: 2,
            start: stop.end,
            ..line(2, 1.5, 1.0, (0.5, 0.0), (0.5, 0.0))
        };
        assert_eq!(
            goal.append(&more, &l).unwrap_err().refusal,
            Refusal::AfterGoal
        );
        // a goal behind the approach's end: it would overshoot and back up to it
        let back = Segment {
            end: Knot::at_rest([0.9, 0.0]),
            ..stop
        };
        let mut fresh = Holder::<4>::new();
        fresh
            .append(&line(0, 0.0, 2.0, (0.5, 0.0), (0.5, 0.0)), &l)
            .unwrap();
        let e = fresh.append(&back, &l).unwrap_err();
        assert!(matches!(e.refusal, Refusal::Reversing { .. }), "{e}");
        // a goal's approach that starts below the minimum speed: the cursor would end it at
        // once, short of its goal
        let crawl = line(0, 0.0, 1.0, (0.03, 0.0), (0.0, 0.0));
        let e = Holder::<2>::new().append(&crawl, &l).unwrap_err();
        assert!(
            matches!(e.refusal, Refusal::Bound { quantity: Quantity::Speed, value, .. } if value < 0.05),
            "{e}"
        );
        // a message a person reads
        let msg = SegmentError {
            index: 7,
            refusal: Refusal::Bound {
                quantity: Quantity::Speed,
                value: 3.5,
                bound: 3.0,
                at_s: 0.25,
            },
        };
        assert_eq!(
            msg.to_string(),
            "segment 7: speed (m/s) 3.5 at 0.25 s is above the limit 3"
        );
    }
}
