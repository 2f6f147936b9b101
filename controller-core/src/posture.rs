//! Stopping on a goal pose: approach, then rotate. The posture law of a route's goal (after
//! the tracking hands over, below the route's minimum speed) and of a go-to-pose mission (a
//! goal up to 1 m away, no path).
//!
//! Why this and not the VFO's posture form (Michałek and Kozłowski, IEEE TCST 2010): that
//! field reaches the goal along its heading by driving backwards whenever the goal lies
//! behind the robot along that heading (its sigma = -1), and the project drives forwards only
//! (a route's segments are refused when they reverse). Approach-then-rotate drives forwards
//! to any goal further than [`REVERSE_MAX_M`], turns on the spot, which a skid-steered robot
//! does well, and each phase is a first-order regulator whose end is easy to state:
//!
//! 1. **Face** the goal point, while it is further than [`LEAVE_POSITION_M`]: w = k_theta
//!    alpha (alpha: the goal's bearing from the heading, as it was when facing began), v = 0.
//!    Within [`REVERSE_MAX_M`] the robot may face the point or its opposite, whichever is
//!    nearer: a few centimetres back is no U-turn. Nearer than the tolerance it does not face
//!    the point at all: the true pivot of a skid-steered turn is off the model's COG (below,
//!    the pivot), the COG circles as the robot turns, and the bearing of a point that near
//!    turns with it.
//! 2. **Drive** to it: v = k_rho (e . g(theta)), the goal's distance along the heading;
//!    w = k_theta alpha while the goal is further than [`STEER_MIN_M`] (nearer, the bearing
//!    turns fast and steering would chase it). Back to Face if alpha grows past
//!    [`FACE_AGAIN_RAD`], or if the goal is still out of the tolerance once it is reached
//!    along the heading.
//! 3. **Turn** to the goal's heading: w = k_theta e_theta, v = k_rho (e . g(theta)) holding
//!    the position along the heading.
//! 4. **Hold**: no command at all (the caller gives no torque: the robust terms of the
//!    velocity laws cannot dither on a robot at rest), until the robot is pushed out of
//!    [`LEAVE_POSITION_M`] or turned past [`LEAVE_HEADING_RAD`], when it approaches again.
//!
//! Arrival (Hold) is within [`LEAVE_POSITION_M`] and [`ARRIVE_HEADING_RAD`], inside the
//! issue's 1 cm and 0.02 rad, and at rest ([`STILL_MPS`], [`STILL_RADPS`]: what the robot
//! coasts from there, torque off, is a fraction of a millimetre). At rest is judged on the
//! measured speeds low-pass filtered over [`STILL_TAU_S`]: a wheel encoder's count comes only
//! every few periods at a few centimetres a second, so one period's speed reads 0 while the
//! robot still creeps (and coasts on for a centimetre and more once the torque is off).
//!
//! **The staging point.** A goal whose heading is far from its bearing (a goal beside the
//! robot, or one to be reached turned round) would end in a large turn on the spot at the
//! goal, and the pivot's drift in it. Such a goal is approached through a staging point
//! [`STAGING_M`] behind it along its heading: face it, drive to it, turn to the goal's
//! heading there, and drive the last leg straight in, steering out what that turn moved.
//!
//! **The pivot.** A skid-steered robot turning on the spot does not turn about the model's
//! COG: its tyres slide, and the point that stays put is centimetres off it (8 cm at 0.6 rad/s
//! on the simulator's full plant). The final turn then carries the robot out of the tolerance
//! again, as far as the turn is large. So the law estimates that point while the robot turns
//! on the spot (Face, Turn): over each [`PIVOT_WINDOW_RAD`] of turn, the COG's displacement
//! `dp` and the turn `dtheta` give the body-frame offset `o` of a fixed pivot by least
//! squares (`dp = -J R(theta) o dtheta`, so `o = sum dtheta R^T J dp / sum dtheta^2`). Once it
//! has seen [`PIVOT_TRUSTED_RAD`] of turn, it steers that pivot (COG + R(theta) o) onto the
//! goal's (goal + R(theta_goal) o) instead of the COG onto the goal, and the final turn about
//! it leaves the COG on the goal.
//!
//! Poses here are the COG's ([`crate::kinematic::cog`]): a route's knots are the COG's.

use crate::math::{self, sat, wrap_angle};

/// The goal's position tolerance, m: arrival is within it, and a robot holding its goal
/// approaches it again when pushed out of it. It is the 1 cm less a millimetre, so that
/// what the robot coasts after arrival keeps it inside.
pub const LEAVE_POSITION_M: f32 = 0.009;
/// Arrival: the heading this near the goal's, rad...
pub const ARRIVE_HEADING_RAD: f32 = 0.004;
/// ...at rest: slower than this, m/s...
pub const STILL_MPS: f32 = 0.005;
/// ...and turning slower than this, rad/s...
pub const STILL_RADPS: f32 = 0.01;
/// ...the speeds filtered with this time constant, s, and so for as long on end.
pub const STILL_TAU_S: f32 = 0.2;
/// A robot holding its goal turns back to it when turned this far, rad...
pub const LEAVE_HEADING_RAD: f32 = 0.02;
/// ...or pushed out of [`LEAVE_POSITION_M`], for this long on end, s (a pose's noise is no
/// push).
pub const LEAVE_S: f32 = 0.1;
/// Facing the goal point within this, rad, the robot drives to it.
pub const FACED_RAD: f32 = 0.03;
/// Driving, it faces the goal point again when its bearing is this far off, rad.
pub const FACE_AGAIN_RAD: f32 = 0.3;
/// Nearer than this the robot no longer steers towards the point, m.
pub const STEER_MIN_M: f32 = 0.02;
/// Within this the robot may back onto its goal point rather than turn round, m.
pub const REVERSE_MAX_M: f32 = 0.05;
/// Driving ends with the goal this near along the heading, m.
pub const ALONG_DONE_M: f32 = 0.001;
/// The staging point's distance behind the goal, m...
pub const STAGING_M: f32 = 0.25;
/// ...used when the goal's bearing is further than this from its heading, rad...
pub const STAGING_RAD: f32 = 0.3;
/// ...and left for the goal once the robot is this near it, m, and turned to the goal's
/// heading within [`FACE_AGAIN_RAD`]: the last leg steers out what is left.
pub const STAGED_M: f32 = 0.05;
/// The pivot is estimated over windows of this much turn, rad (long against the pose's
/// quantization and noise)...
pub const PIVOT_WINDOW_RAD: f32 = 0.05;
/// ...and used once this much turn was seen, rad.
pub const PIVOT_TRUSTED_RAD: f32 = 0.3;
/// The final turn's last this much to the goal's heading, rad: the robot is all but at rest on
/// the goal, and the velocity law's switching term would act on the encoders' quantization
/// ([`Posture::settling`]).
pub const SETTLE_RAD: f32 = 0.1;

/// The posture law's gains and speed caps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PostureGains {
    /// Position gain, 1/s.
    pub k_rho: f32,
    /// Heading gain, 1/s.
    pub k_theta: f32,
    /// Speed caps, m/s and rad/s.
    pub v_mps: f32,
    /// See `v_mps`.
    pub w_radps: f32,
}

impl PostureGains {
    /// 1/s and 2/s, at most 0.3 m/s and 0.6 rad/s: a metre in about 5 s, a half turn in 6 s,
    /// each phase's time constant (1 s, 0.5 s) well above the velocity loop's.
    pub const DEFAULT: Self = Self {
        k_rho: 1.0,
        k_theta: 2.0,
        v_mps: 0.3,
        w_radps: 0.6,
    };
}

/// Where the law is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Phase {
    /// Turning on the spot to face the goal point.
    Face,
    /// Driving to it.
    Drive,
    /// Turning on it to the goal's heading.
    Turn,
    /// Holding it: arrived.
    Hold,
}

/// The goal and the phase.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Posture {
    /// The goal COG pose [x, y, theta], m and rad.
    pub goal: [f32; 3],
    phase: Phase,
    /// The approach backs onto the goal point: chosen as it starts facing it, kept to the
    /// end of the drive (chosen each period, it flipped where the goal is REVERSE_MAX_M away).
    reverse: Option<bool>,
    /// The staging point, until reached.
    via: Option<[f32; 3]>,
    /// The world heading Face turns to, fixed as it starts facing: the bearing of the goal
    /// then (recomputed each period, it chased a point that the turn itself moves).
    face_heading: Option<f32>,
    /// How long a holding robot has been out of the tolerance, s, and how long a turning one
    /// has been at rest on the goal's heading.
    out_s: f32,
    still_s: f32,
    /// The measured [v, w] low-pass filtered ([`STILL_TAU_S`]), and the control period, s.
    eta_f: [f32; 2],
    dt: f32,
    /// The pivot's estimate: the COG pose where the current window of turn began, the sums
    /// of dtheta R^T J dp and of dtheta^2, and the turn seen, rad.
    anchor: Option<[f32; 3]>,
    pivot_sum: [f32; 2],
    pivot_weight: f32,
    turned: f32,
    /// The heading error of the last step, rad.
    e_theta: f32,
}

/// The goal's errors seen from a COG pose: distance, its component along the heading, the
/// bearing off the heading, and the heading error.
struct Errors {
    rho: f32,
    along: f32,
    alpha: f32,
    e_theta: f32,
}

fn errors(goal: &[f32; 3], cog: &[f32; 3]) -> Errors {
    errors_at(goal, cog, math::sin_cos(cog[2]))
}

/// [`errors`] with the heading's sine and cosine already known.
fn errors_at(goal: &[f32; 3], cog: &[f32; 3], (s, c): (f32, f32)) -> Errors {
    let e = [goal[0] - cog[0], goal[1] - cog[1]];
    let rho = math::sqrt(e[0] * e[0] + e[1] * e[1]);
    let alpha = if rho > 0.0 {
        wrap_angle(math::atan2(e[1], e[0]) - cog[2])
    } else {
        0.0
    };
    Errors {
        rho,
        along: e[0] * c + e[1] * s,
        alpha,
        e_theta: wrap_angle(goal[2] - cog[2]),
    }
}

impl Posture {
    /// Towards `goal` ([x, y, theta] of the COG), from its first phase, stepped every `dt`
    /// (s), from a robot moving at `eta` = [v, w] (m/s, rad/s).
    pub fn new(goal: [f32; 3], dt: f32, eta: [f32; 2]) -> Self {
        Self {
            goal,
            phase: Phase::Face,
            reverse: None,
            face_heading: None,
            via: None,
            out_s: 0.0,
            still_s: 0.0,
            eta_f: eta,
            dt,
            anchor: None,
            pivot_sum: [0.0; 2],
            pivot_weight: 0.0,
            turned: 0.0,
            e_theta: 0.0,
        }
    }

    /// The pivot's body-frame offset from the COG, m, once enough turn was seen.
    fn pivot(&self) -> Option<[f32; 2]> {
        (self.turned >= PIVOT_TRUSTED_RAD && self.pivot_weight > 0.0).then(|| {
            [
                self.pivot_sum[0] / self.pivot_weight,
                self.pivot_sum[1] / self.pivot_weight,
            ]
        })
    }

    /// One more period of the pivot's estimate at COG pose `cog`: a window closed when it
    /// has turned [`PIVOT_WINDOW_RAD`] on the spot; none while it drives.
    fn observe_pivot(&mut self, cog: &[f32; 3]) {
        if !matches!(self.phase, Phase::Face | Phase::Turn) {
            self.anchor = None;
            return;
        }
        let Some(a) = self.anchor else {
            self.anchor = Some(*cog);
            return;
        };
        let dtheta = wrap_angle(cog[2] - a[2]);
        if dtheta.abs() < PIVOT_WINDOW_RAD {
            return;
        }
        let dp = [cog[0] - a[0], cog[1] - a[1]];
        // R^T J dp at the window's middle heading, J dp = [-dp_y, dp_x]
        let (s, c) = math::sin_cos(a[2] + 0.5 * dtheta);
        let j = [-dp[1], dp[0]];
        let local = [c * j[0] + s * j[1], -s * j[0] + c * j[1]];
        self.pivot_sum[0] += dtheta * local[0];
        self.pivot_sum[1] += dtheta * local[1];
        self.pivot_weight += dtheta * dtheta;
        self.turned += dtheta.abs();
        self.anchor = Some(*cog);
    }

    /// To Face, towards the bearing it will take this period.
    fn face(&mut self) {
        self.phase = Phase::Face;
        self.face_heading = None;
    }

    /// The staging point: chosen as an approach begins (in Face) for a goal whose bearing is
    /// off its heading, left once reached and turned.
    fn stage(&mut self, cog: &[f32; 3]) {
        if let Some(v) = self.via {
            // (the distance and the heading error only: no bearing, no rotation)
            let (dx, dy) = (v[0] - cog[0], v[1] - cog[1]);
            let near = dx * dx + dy * dy <= STAGED_M * STAGED_M;
            if near && wrap_angle(v[2] - cog[2]).abs() <= FACE_AGAIN_RAD {
                self.via = None;
                self.face();
                self.reverse = None;
            }
            return;
        }
        // (only as facing begins: its trigonometry is not every period's)
        if self.phase != Phase::Face || self.face_heading.is_some() {
            return;
        }
        let e = errors(&self.goal, cog);
        let bearing = wrap_angle(e.alpha + cog[2]);
        let off = wrap_angle(bearing - self.goal[2]).abs();
        if e.rho > STAGED_M && off > STAGING_RAD {
            let (s, c) = math::sin_cos(self.goal[2]);
            self.via = Some([
                self.goal[0] - STAGING_M * c,
                self.goal[1] - STAGING_M * s,
                self.goal[2],
            ]);
        }
    }

    /// The point the law steers, for COG pose `pose` whose heading has sine and cosine `s, c`:
    /// its pivot once estimated, else the COG.
    fn steered(&self, pose: &[f32; 3], (s, c): (f32, f32)) -> [f32; 3] {
        match self.pivot() {
            Some(o) => [
                pose[0] + c * o[0] - s * o[1],
                pose[1] + s * o[0] + c * o[1],
                pose[2],
            ],
            None => *pose,
        }
    }

    /// Its phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Whether the robot is in the final turn's last [`SETTLE_RAD`] on the goal itself (not
    /// a staging point): all but at rest, where the velocity law is to run without its robust
    /// term. Before, the robust term turns it: without it, on a plant of 1.875 times the
    /// model's friction, the computed torque turned the robot at a third of the commanded
    /// rate and its pivot carried it out of the tolerance, over and over.
    pub fn settling(&self) -> bool {
        self.phase == Phase::Turn && self.via.is_none() && self.e_theta.abs() <= SETTLE_RAD
    }

    /// Whether it holds the goal (arrived).
    pub fn arrived(&self) -> bool {
        self.phase == Phase::Hold
    }

    /// The distance (m) and heading error (rad) of the COG pose `cog` from the goal.
    pub fn error(&self, cog: &[f32; 3]) -> (f32, f32) {
        let e = errors(&self.goal, cog);
        (e.rho, e.e_theta)
    }

    /// One period at COG pose `cog`, moving at `eta` = [v, w] (m/s, rad/s): the command
    /// [v, w], or `None` while it holds the goal. Bounded: at most three phase changes a
    /// period, no loop.
    pub fn step(&mut self, g: &PostureGains, cog: &[f32; 3], eta: [f32; 2]) -> Option<[f32; 2]> {
        self.observe_pivot(cog);
        self.stage(cog);
        let target = self.via.unwrap_or(self.goal);
        // (the robot's heading's sine and cosine once, for its pivot and its errors)
        let sc = math::sin_cos(cog[2]);
        let steered = self.steered(cog, sc);
        let goal_sc = match self.pivot() {
            Some(_) => math::sin_cos(target[2]),
            None => (0.0, 1.0),
        };
        let e = errors_at(&self.steered(&target, goal_sc), &steered, sc);
        let k = self.dt / (STILL_TAU_S + self.dt);
        for (f, x) in self.eta_f.iter_mut().zip(eta) {
            *f += k * (x - *f);
        }
        if !matches!(self.phase, Phase::Face | Phase::Drive) {
            self.reverse = None;
        }
        // the bearing of the point ahead, or behind within REVERSE_MAX_M
        let reverse = *self
            .reverse
            .get_or_insert(e.rho <= REVERSE_MAX_M && e.alpha.abs() > core::f32::consts::FRAC_PI_2);
        let aim = if reverse {
            wrap_angle(e.alpha + core::f32::consts::PI)
        } else {
            e.alpha
        };
        // facing a point nearer than this chases it: the COG circles the true pivot of a
        // skid-steered turn as the robot turns
        let far = e.rho
            > if self.via.is_some() {
                STAGED_M
            } else {
                LEAVE_POSITION_M
            };
        // on the goal's heading and at rest for STILL_TAU_S on end (not a creep's zero
        // crossing)
        let still = self.phase == Phase::Turn
            && self.via.is_none()
            && e.e_theta.abs() <= ARRIVE_HEADING_RAD
            && self.eta_f[0].abs() <= STILL_MPS
            && self.eta_f[1].abs() <= STILL_RADPS;
        self.still_s = if still { self.still_s + self.dt } else { 0.0 };
        // out of the tolerance for LEAVE_S on end, not one noisy pose
        let out = far || e.e_theta.abs() > LEAVE_HEADING_RAD;
        self.out_s = if self.phase == Phase::Hold && out {
            self.out_s + self.dt
        } else {
            0.0
        };
        if self.out_s >= LEAVE_S {
            self.face();
        }
        let face_aim = self.face_heading.map_or(aim, |h| wrap_angle(h - cog[2]));
        if self.phase == Phase::Face && (!far || face_aim.abs() <= FACED_RAD) {
            self.phase = Phase::Drive;
        }
        if self.phase == Phase::Drive {
            if far && e.rho > STEER_MIN_M && aim.abs() > FACE_AGAIN_RAD {
                self.face();
            } else if e.along.abs() <= ALONG_DONE_M {
                // the point reached along the heading: on it, or beside it (face it again)
                if far {
                    self.face();
                } else {
                    self.phase = Phase::Turn;
                }
            }
        }
        if self.phase == Phase::Turn {
            if far {
                self.face();
            } else if self.still_s >= STILL_TAU_S {
                self.phase = Phase::Hold;
            }
        }
        let face_aim = match (self.phase, self.face_heading) {
            (Phase::Face, Some(h)) => wrap_angle(h - cog[2]),
            (Phase::Face, None) => {
                self.face_heading = Some(wrap_angle(cog[2] + aim));
                aim
            }
            _ => {
                self.face_heading = None;
                aim
            }
        };
        self.e_theta = e.e_theta;
        let v = sat(g.k_rho * e.along, g.v_mps);
        let w = |angle: f32| sat(g.k_theta * angle, g.w_radps);
        match self.phase {
            Phase::Face => Some([0.0, w(face_aim)]),
            Phase::Drive => Some([v, if e.rho > STEER_MIN_M { w(aim) } else { 0.0 }]),
            Phase::Turn => Some([v, w(e.e_theta)]),
            Phase::Hold => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unicycle driven by the law's commands at 1 kHz, turning about a pivot `pivot_m` ahead
    /// of the COG (a skid-steered robot's true pivot is off the model's): (the COG pose after
    /// `seconds`, whether it arrived, the most negative v it was given).
    fn drive(goal: [f32; 3], start: [f32; 3], pivot_m: f32, seconds: f32) -> ([f32; 3], bool, f32) {
        let mut p = Posture::new(goal, 1e-3, [0.0; 2]);
        let mut q = start;
        let dt = 1e-3;
        let mut v_min = 0.0f32;
        let mut eta = [0.0f32; 2];
        for _ in 0..(seconds / dt) as u32 {
            let Some([v, w]) = p.step(&PostureGains::DEFAULT, &q, eta) else {
                eta = [0.0; 2];
                continue;
            };
            eta = [v, w];
            v_min = v_min.min(v);
            let (s, c) = math::sin_cos(q[2]);
            // the COG moves sideways by w times the pivot's offset
            let side = -w * pivot_m;
            q = [
                q[0] + (v * c - side * s) * dt,
                q[1] + (v * s + side * c) * dt,
                wrap_angle(q[2] + w * dt),
            ];
        }
        (q, p.arrived(), v_min)
    }

    #[test]
    fn from_any_side_within_a_metre_and_about_an_offset_pivot_it_arrives_driving_backwards_only_near_the_goal(
    ) {
        let goal = [1.0, -2.0, 0.7];
        for k in 0..24 {
            let bearing = k as f32 * core::f32::consts::TAU / 24.0;
            for (dist, heading, pivot) in [
                (1.0, 0.0, 0.0),
                (1.0, 3.0, 0.004),
                (0.05, 0.1, -0.004),
                (0.3, -2.0, 0.004),
                (0.006, 1.0, 0.004),
            ] {
                let start = [
                    goal[0] + dist * bearing.cos(),
                    goal[1] + dist * bearing.sin(),
                    wrap_angle(bearing + heading),
                ];
                let (q, arrived, v_min) = drive(goal, start, pivot, 30.0);
                let p = Posture::new(goal, 1e-3, [0.0; 2]);
                let (rho, e_theta) = p.error(&q);
                assert!(
                    arrived && rho <= LEAVE_POSITION_M && e_theta.abs() <= ARRIVE_HEADING_RAD,
                    "from {start:?}: at {q:?}, {rho} m, {e_theta} rad"
                );
                // backwards at most what the last REVERSE_MAX_M (and the pivot's circling
                // while the robot faces it, under a centimetre) can ask for
                assert!(
                    v_min >= -PostureGains::DEFAULT.k_rho * (REVERSE_MAX_M + 0.01),
                    "from {start:?}: v {v_min}"
                );
            }
        }
    }

    /// A pivot 8 cm off the COG (the full plant's on the spot at 0.6 rad/s): a final turn of
    /// pi carries the COG 16 cm. With the pivot learnt while facing the goal, the robot
    /// arrives on its first approach, backwards only near the goal.
    #[test]
    fn with_the_pivot_far_off_the_cog_it_learns_it_and_arrives_after_a_half_turn() {
        let goal = [1.0, 0.0, core::f32::consts::PI];
        for (start, pivot) in [
            ([0.0, 0.0, core::f32::consts::PI], 0.08),
            ([0.0, 0.5, 0.0], -0.08),
        ] {
            let (q, arrived, _) = drive(goal, start, pivot, 40.0);
            let (rho, e_theta) = Posture::new(goal, 1e-3, [0.0; 2]).error(&q);
            assert!(
                arrived && rho <= LEAVE_POSITION_M && e_theta.abs() <= ARRIVE_HEADING_RAD,
                "from {start:?}, pivot {pivot}: at {q:?}, {rho} m, {e_theta} rad"
            );
        }
    }

    #[test]
    fn holding_it_gives_no_command_until_pushed_out_of_the_tolerance() {
        let goal = [0.0, 0.0, 0.0];
        let mut p = Posture::new(goal, 1e-3, [0.0; 2]);
        let g = PostureGains::DEFAULT;
        // on the goal at rest: Hold once at rest for STILL_TAU_S, not before
        let settle = |p: &mut Posture, cog: &[f32; 3]| {
            (0..400).position(|_| p.step(&g, cog, [0.0; 2]).is_none())
        };
        let held_after = settle(&mut p, &[0.001, 0.0, 0.001]).unwrap() as f32 * 1e-3;
        assert!(
            (STILL_TAU_S - 0.002..STILL_TAU_S + 0.002).contains(&held_after),
            "held after {held_after} s"
        );
        // moving (the filtered speed), it would not have arrived
        let mut moving = Posture::new(goal, 1e-3, [0.01, 0.0]);
        assert!(moving.step(&g, &[0.001, 0.0, 0.001], [0.0, 0.0]).is_some());
        // inside the tolerance, still no command
        assert!(p.step(&g, &[0.0089, 0.0, 0.0], [0.0; 2]).is_none());
        assert!(p.step(&g, &[0.0, 0.0, 0.019], [0.0; 2]).is_none());
        // out of it for one period (a noisy pose): still holding
        assert!(p.step(&g, &[0.011, 0.0, 0.0], [0.0; 2]).is_none());
        // out of it for LEAVE_S: the approach again (the point 1.1 cm behind: backs onto it)
        for _ in 0..(LEAVE_S / 1e-3) as u32 - 2 {
            assert!(p.step(&g, &[0.011, 0.0, 0.0], [0.0; 2]).is_none());
        }
        let c = p.step(&g, &[0.011, 0.0, 0.0], [0.0; 2]).unwrap();
        assert!(
            c[0] < 0.0 && p.phase() == Phase::Drive,
            "{c:?} {:?}",
            p.phase()
        );
        let mut turned = Posture::new(goal, 1e-3, [0.0; 2]);
        assert!(settle(&mut turned, &[0.0, 0.0, 0.0]).is_some());
        for _ in 0..(LEAVE_S / 1e-3) as u32 - 1 {
            assert!(turned.step(&g, &[0.0, 0.0, 0.021], [0.0; 2]).is_none());
        }
        let c = turned.step(&g, &[0.0, 0.0, 0.021], [0.0; 2]).unwrap();
        assert!(c[1] < 0.0 && turned.phase() == Phase::Turn, "{c:?}");
    }
}
