//! The kinematic level: the velocity command eta_c = [v_c, w_c] that makes the robot track the
//! reference (Sec. 3.2). VFO (Eqs. 25-29) with the original orienting law (Eq. 26) or the
//! multi-parameter PID law (Eq. 30), and the Fierro-Lewis law (Eq. 24) as a baseline.

use crate::math::{self, wrap_angle};
use crate::trajectory::Reference;

/// Below this |h*| (m/s) the direction of the convergence field is undefined: theta_a is held
/// and theta_a-dot taken as zero.
pub const H_STAR_MIN: f32 = 1e-4;

/// Robot pose q = [X, Y, theta] (COM, m and rad) and body velocities eta = [v_x, w] (m/s, rad/s).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RobotState {
    /// COM position X, m.
    pub x: f32,
    /// COM position Y, m.
    pub y: f32,
    /// Heading theta, rad.
    pub theta: f32,
    /// Forward speed v_x, m/s.
    pub v_x: f32,
    /// Yaw rate w, rad/s.
    pub w: f32,
    /// Lateral speed of the COM in the body frame, m/s: d w where the paper's ICR constraint
    /// holds (Eq. 4); the crab feedforward learns from how far it is off.
    pub v_y: f32,
}

/// VFO gains (Sec. 4: k_c = 1, k_1 = 5, k_2 = 1, k_3 = 1).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct VfoGains {
    /// Position gain of the convergence field, 1/s (Eq. 26).
    pub k_c: f32,
    /// Proportional orienting gain, 1/s (Eqs. 26, 30).
    pub k_1: f32,
    /// Derivative orienting gain, dimensionless (Eq. 30).
    pub k_2: f32,
    /// Integral orienting gain, 1/s^2 (Eq. 30).
    pub k_3: f32,
    /// Adaptation rate of the crab feedforward, 1/s (not in the paper; 0 = none).
    pub gamma_crab: f32,
}

impl VfoGains {
    /// The paper's gains, without the crab feedforward.
    pub const PAPER: Self = Self {
        k_c: 1.0,
        k_1: 5.0,
        k_2: 1.0,
        k_3: 1.0,
        gamma_crab: 0.0,
    };
}

/// The crab feedforward learns only while the robot drives forward faster than this, m/s: the
/// drift model is one of a rolling robot, not of one turning on the spot.
pub const CRAB_LEARN_MIN_MPS: f32 = 0.2;

/// Largest crab feedforward, as a share of v_d: a drift angle of 0.3 rad.
pub const CRAB_MAX: f32 = 0.3;

/// The COG's sideways drift u_P = v_y - d w: zero under the paper's ICR constraint (Eq. 4). In
/// turns the real tyres slide, and the VFO, whose field corrects a position error at k_c,
/// turns a drift u_P into a lateral error of u_P / k_c (5 cm at the figure-eight's tips, 9 cm
/// on a 1.5 m circle at 1 m/s, at the paper's k_c = 1/s). Fed back as measured (orienting the
/// COG's velocity instead of the heading) it is unstable: more yaw gives more drift, and at
/// the figure-eight's tips k_1 d(drift angle)/dw is about 4. So the drift is modelled as
/// u_P = th_1 w + th_3 w^3, the two parameters adapted by a normalised gradient from the
/// measured (w, u_P) at rate `gamma_crab`, and applied as a feedforward at the reference's
/// w_d, through which it cannot feed back. Returns (the new parameters, u_P at w_d).
pub fn crab_feedforward(
    gamma: f32,
    th: [f32; 2],
    q: &RobotState,
    d: f32,
    r: &Reference,
    dt: f32,
) -> ([f32; 2], f32) {
    let phi = [q.w, q.w * q.w * q.w];
    let th = if q.v_x > CRAB_LEARN_MIN_MPS {
        let err = q.v_y - d * q.w - (th[0] * phi[0] + th[1] * phi[1]);
        let k = gamma * dt * err / (1.0 + phi[0] * phi[0] + phi[1] * phi[1]);
        [th[0] + k * phi[0], th[1] + k * phi[1]]
    } else {
        th
    };
    let u = th[0] * r.w_d + th[1] * r.w_d * r.w_d * r.w_d;
    (th, math::sat(u, CRAB_MAX * r.v_d.abs()))
}

/// Fierro-Lewis gains (Eq. 24). The paper gives none: k_2 = 16 1/m^2 and k_3 = 8 1/m give the
/// linearised lateral/heading error a double pole at 2 rad/s at v_d = 0.5 m/s; k_1 = 2 1/s.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct FlGains {
    /// k_1 of Eq. 24, 1/s.
    pub k_1: f32,
    /// k_2 of Eq. 24, 1/m^2.
    pub k_2: f32,
    /// k_3 of Eq. 24, 1/s.
    pub k_3: f32,
}

impl FlGains {
    /// The gains of the Fierro-Lewis baseline here.
    pub const DEFAULT: Self = Self {
        k_1: 2.0,
        k_2: 16.0,
        k_3: 8.0,
    };
}

/// The orienting control of VFO.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum OrientingLaw {
    /// w_c = k_1 e_a + theta_a-dot (Eq. 26, as corrected in model-notes.md).
    Original,
    /// w_c = k_1 e_a + k_2 e_a-dot + k_3 int(e_a) + theta-dot (Eq. 30).
    MultiParameter,
}

/// Which kinematic law produces eta_c.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum KinematicLaw {
    /// Fierro-Lewis (Eq. 24), the baseline.
    FierroLewis(FlGains),
    /// Vector field orientation (Eqs. 25-30).
    Vfo {
        /// k_c, k_1, k_2, k_3 and the crab feedforward's rate.
        gains: VfoGains,
        /// The orienting law: the original (Eq. 26) or the multi-parameter one (Eq. 30).
        law: OrientingLaw,
    },
}

/// State carried by the kinematic level between steps.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct KinematicState {
    /// Auxiliary angle theta_a of the last step, rad, in [-pi, pi).
    pub theta_a: f32,
    /// Integral of e_a, rad s (Eq. 30).
    pub e_a_int: f32,
    /// The crab model's [th_1, th_3], m and m s^2 ([`crab_feedforward`]).
    pub crab: [f32; 2],
    /// Whether `theta_a` holds a value yet.
    pub started: bool,
    /// The last command [v_c, w_c] after `limit_command`, m/s and rad/s; `None` before the
    /// first (the rate limit then starts from the measured velocity).
    pub eta_c: Option<[f32; 2]>,
}

/// What the vehicle can follow: bounds on the kinematic command eta_c and on its rates.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct CommandLimits {
    /// |v_c|, m/s.
    pub v_mps: f32,
    /// |w_c|, rad/s.
    pub w_radps: f32,
    /// |v_c-dot|, m/s^2.
    pub a_mps2: f32,
    /// |w_c-dot|, rad/s^2.
    pub alpha_radps2: f32,
}

impl CommandLimits {
    /// From the vehicle and the drives' top wheel speed `wheel_radps` (their no-load speed):
    /// - speeds: half the wheel-speed budget for v, half for turning: v <= wheel r / 2,
    ///   w <= wheel r / (2 c) (3 m/s and 6.7 rad/s for the paper's robot at 30 rad/s), so that
    ///   v and w at their limits together stay within the wheels' speed;
    /// - accelerations: half the grip, a <= mu_y g / 2 (2.9 m/s^2), leaving the other half to
    ///   the side forces of a turn, and the yaw acceleration of that force difference at the
    ///   half track, alpha <= a / c (6.5 rad/s^2).
    pub fn for_vehicle(v: &crate::VehicleParams, wheel_radps: f32) -> Self {
        let a = v.mu_y * v.g / 2.0;
        Self {
            v_mps: wheel_radps * v.r / 2.0,
            w_radps: wheel_radps * v.r / (2.0 * v.c),
            a_mps2: a,
            alpha_radps2: a / v.c,
        }
    }
}

/// The limits a velocity set-point is ramped through (velocity mode): the command limits'
/// speeds, and half their accelerations, which leaves the velocity law the other half to
/// follow the ramp with (as a route that runs dry decelerates at half the limit,
/// `route::underrun_decel`).
pub fn setpoint_ramp(c: &CommandLimits) -> CommandLimits {
    CommandLimits {
        a_mps2: 0.5 * c.a_mps2,
        alpha_radps2: 0.5 * c.alpha_radps2,
        ..*c
    }
}

/// One period of a ramp from `from` towards `target` ([v, w]) within `l`'s accelerations, on
/// the straight line between them: both channels arrive together, so that the curvature of
/// the way there is the set-point's (a channel ramped alone would turn on the spot first).
/// No loop: bounded time.
pub fn ramp_toward(l: &CommandLimits, target: [f32; 2], from: [f32; 2], dt: f32) -> [f32; 2] {
    let (dv, dw) = (target[0] - from[0], target[1] - from[1]);
    // the ramp's time left, in periods: the slower channel's
    let periods = (dv.abs() / (l.a_mps2 * dt)).max(dw.abs() / (l.alpha_radps2 * dt));
    if periods <= 1.0 {
        return target;
    }
    [from[0] + dv / periods, from[1] + dw / periods]
}

/// eta_c within `l`, and whether it had to be changed. The pair is scaled by one factor until
/// |v_c| and |w_c| are within their bounds, so the curvature w_c / v_c that the VFO field asks
/// for is kept; then each channel moves at most `a dt` and `alpha dt` from the last command
/// (a rate-limited command reaches the asked one within a few periods where the field turns
/// smoothly). No loop: bounded time whatever the input.
pub fn limit_command(
    l: &CommandLimits,
    eta_c: [f32; 2],
    last: [f32; 2],
    dt: f32,
) -> ([f32; 2], bool) {
    let [v, w] = eta_c;
    // The largest k <= 1 with |k v| <= v_max and |k w| <= w_max (comparisons, no division
    // by a zero command).
    let kv = if v.abs() > l.v_mps {
        l.v_mps / v.abs()
    } else {
        1.0
    };
    let kw = if w.abs() > l.w_radps {
        l.w_radps / w.abs()
    } else {
        1.0
    };
    let k = if kv < kw { kv } else { kw };
    let step = |x: f32, from: f32, rate: f32| from + math::sat(x - from, rate * dt);
    let out = [
        step(k * v, last[0], l.a_mps2),
        step(k * w, last[1], l.alpha_radps2),
    ];
    (out, out != eta_c)
}

/// What the kinematic level computed, for the velocity level and the log.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct KinematicOutput {
    /// Pushing command v_c, m/s (Eq. 29; Eq. 24 for Fierro-Lewis).
    pub v_c: f32,
    /// Orienting command w_c, rad/s (Eqs. 26, 29, 30; Eq. 24).
    pub w_c: f32,
    /// Auxiliary angle error e_a, rad (Eq. 27); heading error e_theta for Fierro-Lewis.
    pub e_a: f32,
    /// Auxiliary angle theta_a, rad (Eq. 28), and its time derivative, rad/s.
    pub theta_a: f32,
    /// d theta_a / dt, rad/s.
    pub theta_a_dot: f32,
    /// COG position error e_c (Eq. 25), m.
    pub e_c: [f32; 2],
    /// The crab feedforward: the COG's sideways drift expected at w_d, m/s.
    pub u_crab: f32,
    /// The command the velocity level follows: [v_c, w_c] after `limit_command`, m/s, rad/s
    /// (set by `Controller::step`; the laws leave it zero).
    pub eta_c: [f32; 2],
    /// Whether the limits changed it (the integral of e_a then holds: no wind-up).
    pub limited: bool,
}

/// COG of a robot whose COM is at (x, y) with heading theta (Eq. 25).
pub fn cog(d: f32, x: f32, y: f32, theta: f32) -> [f32; 2] {
    let (s, c) = math::sin_cos(theta);
    [x - d * c, y - d * s]
}

/// One step of VFO (Eqs. 25-30). `dt` (s) integrates e_a for Eq. 30. Pure: the new state is
/// returned, not written.
pub fn vfo(
    g: &VfoGains,
    law: OrientingLaw,
    d: f32,
    q: &RobotState,
    r: &Reference,
    st: &KinematicState,
    dt: f32,
) -> (KinematicOutput, KinematicState) {
    let (s, c) = math::sin_cos(q.theta);
    let (sd, cd) = math::sin_cos(r.q_d[2]);
    let q_c = cog(d, q.x, q.y, q.theta);
    let e_c = [r.q_cd[0] - q_c[0], r.q_cd[1] - q_c[1]]; // Eq. 25
    let (crab, u_crab) = crab_feedforward(g.gamma_crab, st.crab, q, d, r, dt);
    // h*, Eq. 26, minus the drift the robot will have: -u_crab S1perp(theta_d)
    let h = [
        g.k_c * e_c[0] + r.v_d * cd + u_crab * sd,
        g.k_c * e_c[1] + r.v_d * sd - u_crab * cd,
    ];
    let h2 = h[0] * h[0] + h[1] * h[1];
    let defined = h2 > H_STAR_MIN * H_STAR_MIN;
    // Eq. 28, kept in [-pi, pi): only the wrapped e_a and the analytic theta_a-dot use it, and
    // an unwrapped f32 angle coarsens as the turns add up (0.5 mrad steps after 900 laps)
    let theta_a = match (defined, st.started) {
        (true, _) => math::atan2(h[1], h[0]),
        (false, true) => st.theta_a,
        (false, false) => wrap_angle(q.theta),
    };
    let e_a = wrap_angle(theta_a - q.theta); // Eq. 27

    // h*-dot = k_c (q_cd-dot - q_c-dot) + v_d-dot S1(theta_d) + v_d w_d S1perp(theta_d)
    // - d/dt(u_crab S1perp(theta_d)), with q_cd-dot = v_d S1(theta_d), q_c-dot = v_x S1(theta)
    // (Eq. 25) and the crab parameters held over the step
    let u_crab_dot = (crab[0] + 3.0 * crab[1] * r.w_d * r.w_d) * r.w_d_dot;
    let h_dot = [
        g.k_c * (r.v_d * cd - q.v_x * c) + r.v_d_dot * cd - r.v_d * r.w_d * sd
            + u_crab_dot * sd
            + u_crab * r.w_d * cd,
        g.k_c * (r.v_d * sd - q.v_x * s) + r.v_d_dot * sd + r.v_d * r.w_d * cd - u_crab_dot * cd
            + u_crab * r.w_d * sd,
    ];
    let theta_a_dot = if defined {
        (h[0] * h_dot[1] - h[1] * h_dot[0]) / h2
    } else {
        0.0
    };
    let e_a_int = st.e_a_int + e_a * dt;
    let v_c = math::sqrt(h2) * math::cos(e_a); // Eq. 29
    let w_c = match law {
        OrientingLaw::Original => g.k_1 * e_a + theta_a_dot, // Eq. 26
        OrientingLaw::MultiParameter => {
            let e_a_dot = theta_a_dot - q.w;
            g.k_1 * e_a + g.k_2 * e_a_dot + g.k_3 * e_a_int + q.w // Eq. 30
        }
    };
    let out = KinematicOutput {
        v_c,
        w_c,
        e_a,
        theta_a,
        theta_a_dot,
        e_c,
        u_crab,
        ..Default::default()
    };
    let next = KinematicState {
        theta_a,
        e_a_int,
        crab,
        started: true,
        eta_c: st.eta_c,
    };
    (out, next)
}

/// The Fierro-Lewis law (Eq. 24), on the COG errors in the robot frame.
pub fn fierro_lewis(g: &FlGains, d: f32, q: &RobotState, r: &Reference) -> KinematicOutput {
    let (s, c) = math::sin_cos(q.theta);
    let q_c = cog(d, q.x, q.y, q.theta);
    let e_c = [r.q_cd[0] - q_c[0], r.q_cd[1] - q_c[1]];
    let e_x = c * e_c[0] + s * e_c[1];
    let e_y = -s * e_c[0] + c * e_c[1];
    let e_theta = wrap_angle(r.q_d[2] - q.theta);
    KinematicOutput {
        v_c: r.v_d * math::cos(e_theta) + g.k_1 * e_x,
        w_c: r.w_d + g.k_2 * r.v_d * e_y + g.k_3 * r.v_d * math::sin(e_theta),
        e_a: e_theta,
        theta_a: r.q_d[2],
        theta_a_dot: r.w_d,
        e_c,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_brings_both_channels_together_within_each_acceleration() {
        let l = setpoint_ramp(&CommandLimits::for_vehicle(
            &crate::VehicleParams::PAPER,
            30.0,
        ));
        let (dt, target) = (1e-3, [0.5, 0.3]);
        let mut eta = [0.0, 0.0];
        let mut periods = 0;
        while eta != target {
            let next = ramp_toward(&l, target, eta, dt);
            assert!(
                (next[0] - eta[0]).abs() <= l.a_mps2 * dt * 1.0001,
                "{next:?}"
            );
            assert!(
                (next[1] - eta[1]).abs() <= l.alpha_radps2 * dt * 1.0001,
                "{next:?}"
            );
            // on the straight line from rest: the set-point's curvature all the way
            assert!(
                (next[1] * target[0] - next[0] * target[1]).abs() < 1e-6,
                "{next:?}"
            );
            eta = next;
            periods += 1;
            assert!(periods < 10_000, "the ramp never arrives");
        }
        // the slower channel's time: v at 1.45 m/s^2 takes 0.345 s, w at 3.27 rad/s^2 0.092 s
        let want = (0.5 / (l.a_mps2 * dt)).ceil() as u32;
        assert!(
            (periods as i64 - i64::from(want)).abs() <= 1,
            "{periods} vs {want}"
        );
    }

    const L: CommandLimits = CommandLimits {
        v_mps: 3.0,
        w_radps: 6.0,
        a_mps2: 2.0,
        alpha_radps2: 5.0,
    };

    #[test]
    fn the_paper_robots_limits_come_from_its_wheels_and_grip() {
        let l = CommandLimits::for_vehicle(&crate::VehicleParams::PAPER, 30.0);
        // 30 rad/s x 0.2 m / 2; / 0.45 m; 0.6 x 9.81 / 2; / 0.45 m.
        assert!((l.v_mps - 3.0).abs() < 1e-6 && (l.w_radps - 6.6667).abs() < 1e-3);
        assert!((l.a_mps2 - 2.943).abs() < 1e-3 && (l.alpha_radps2 - 6.54).abs() < 1e-2);
    }

    #[test]
    fn a_command_within_the_limits_passes_unchanged() {
        let (out, limited) = limit_command(&L, [0.5, 0.2], [0.5005, 0.2], 1e-3);
        assert_eq!((out, limited), ([0.5, 0.2], false));
    }

    #[test]
    fn too_large_a_command_is_scaled_as_a_pair_keeping_its_curvature() {
        // w 12 rad/s is twice its limit: both halve, w / v stays 3 rad/m.
        let (out, limited) = limit_command(&L, [4.0, 12.0], [2.0, 6.0], 1e-3);
        assert!(limited);
        assert!(
            (out[0] - 2.0).abs() < 1e-6 && (out[1] - 6.0).abs() < 1e-6,
            "{out:?}"
        );
        let (out, _) = limit_command(&L, [-9.0, 1.5], [-3.0, 0.5], 1e-3);
        assert!(
            (out[0] + 3.0).abs() < 1e-6 && (out[1] - 0.5).abs() < 1e-6,
            "{out:?}"
        );
    }

    #[test]
    fn each_channel_moves_at_most_its_rate_per_period() {
        let (out, limited) = limit_command(&L, [1.0, -2.0], [0.0, 0.0], 1e-3);
        assert!(limited);
        assert!(
            (out[0] - 0.002).abs() < 1e-7 && (out[1] + 0.005).abs() < 1e-7,
            "{out:?}"
        );
    }

    fn reference_at(x_cd: f32, y_cd: f32, theta_d: f32, v_d: f32, w_d: f32) -> Reference {
        let d = 0.05;
        Reference {
            q_d: [
                x_cd + d * math::cos(theta_d),
                y_cd + d * math::sin(theta_d),
                theta_d,
            ],
            q_cd: [x_cd, y_cd],
            v_d,
            w_d,
            v_d_dot: 0.0,
            w_d_dot: 0.0,
        }
    }

    #[test]
    fn the_crab_model_learns_a_steady_drift_and_feeds_it_forward_at_the_reference() {
        // A steady turn at w = 0.667 rad/s whose COG drifts outwards at 0.1 m/s (the 1.5 m
        // circle at 1 m/s in hil-sim's full plant): v_y = d w - 0.1.
        let d = 0.05;
        let q = RobotState {
            v_x: 1.0,
            w: 0.667,
            v_y: d * 0.667 - 0.1,
            ..Default::default()
        };
        let r = reference_at(0.0, 0.0, 0.0, 1.0, 0.667);
        let mut th = [0.0; 2];
        let mut u = 0.0;
        // the normalised gradient's rate here: 0.5 (w^2 + w^6) / (1 + w^2 + w^6) = 0.17 1/s
        for _ in 0..40_000 {
            (th, u) = crab_feedforward(0.5, th, &q, d, &r, 1e-3);
        }
        assert!((u + 0.1).abs() < 1e-3, "after 40 s: {u} m/s, th {th:?}");
        // fed forward at the reference's rate, not the measured one: a wobble in w moves nothing
        let wobbling = RobotState { w: 0.9, ..q };
        let (_, u_wobble) = crab_feedforward(0.0, th, &wobbling, d, &r, 1e-3);
        assert_eq!(u_wobble, u);
        // a turn the other way drifts the other way (the model is odd in w)
        let (_, u_left) = crab_feedforward(
            0.0,
            th,
            &q,
            d,
            &reference_at(0.0, 0.0, 0.0, 1.0, -0.667),
            1e-3,
        );
        assert!((u_left + u).abs() < 1e-6);
    }

    #[test]
    fn the_crab_model_learns_nothing_turning_on_the_spot_and_stays_bounded() {
        let d = 0.05;
        let spinning = RobotState {
            v_x: 0.1,
            w: 2.0,
            v_y: 0.5,
            ..Default::default()
        };
        let r = reference_at(0.0, 0.0, 0.0, 0.5, 0.2);
        let (th, u) = crab_feedforward(0.5, [0.0; 2], &spinning, d, &r, 1e-3);
        assert_eq!((th, u), ([0.0; 2], 0.0));
        // however wrong the parameters, the drift fed forward stays within 0.3 v_d
        let (_, u) = crab_feedforward(0.0, [-50.0, 80.0], &spinning, d, &r, 1e-3);
        assert!((u.abs() - CRAB_MAX * 0.5).abs() < 1e-6, "{u}");
    }

    #[test]
    fn without_the_crab_feedforward_the_field_is_the_papers() {
        // gamma 0 and no learned drift: the same command as the paper's VFO with u_P ignored
        let q = RobotState {
            x: 1.0,
            y: -0.3,
            theta: 0.4,
            v_x: 0.5,
            w: 0.3,
            v_y: -0.2,
        };
        let r = reference_at(1.2, 0.0, 0.5, 0.5, 0.2);
        let straight = RobotState {
            v_y: 0.05 * 0.3,
            ..q
        };
        let (a, _) = vfo_paper(OrientingLaw::MultiParameter, &q, &r);
        let (b, _) = vfo_paper(OrientingLaw::MultiParameter, &straight, &r);
        assert_eq!((a.v_c, a.w_c, a.u_crab), (b.v_c, b.w_c, 0.0));
    }

    /// VFO with the paper's gains and d = 0.05 m from a fresh state.
    fn vfo_paper(
        law: OrientingLaw,
        q: &RobotState,
        r: &Reference,
    ) -> (KinematicOutput, KinematicState) {
        vfo(
            &VfoGains::PAPER,
            law,
            0.05,
            q,
            r,
            &KinematicState::default(),
            1e-3,
        )
    }

    fn close(a: f32, b: f32, what: &str) {
        assert!((a - b).abs() < 1e-5, "{what}: {a} vs hand value {b}");
    }

    #[test]
    fn on_the_reference_vfo_commands_the_reference_velocities() {
        // Robot exactly on the reference (COG at (2.5, 0), heading pi/2, v_x = 0.5).
        let r = reference_at(2.5, 0.0, core::f32::consts::FRAC_PI_2, 0.5, 0.2);
        let q = RobotState {
            x: 2.5,
            y: 0.05,
            theta: core::f32::consts::FRAC_PI_2,
            v_x: 0.5,
            w: 0.2,
            v_y: 0.0,
        };
        let (o, _) = vfo_paper(OrientingLaw::Original, &q, &r);
        close(o.e_a, 0.0, "e_a");
        close(o.v_c, 0.5, "v_c");
        // h* = v_d S1, h*-dot = v_d w_d S1perp, so theta_a-dot = w_d
        close(o.theta_a_dot, 0.2, "theta_a-dot");
        close(o.w_c, 0.2, "w_c");
    }

    #[test]
    fn vfo_matches_hand_computed_values_off_the_reference() {
        // Reference COG at (1, 0) heading 0 at v_d = 0.5, w_d = 0; robot COM at (0.05, 0)
        // heading 0 (so its COG is at the origin), v_x = 0.2, w = 0.1, k_c = 1, k_1 = 5.
        // e_c = (1, 0); h* = (1.5, 0); theta_a = 0; e_a = 0; v_c = 1.5.
        // h*-dot = k_c (0.5 - 0.2) S1 = (0.3, 0): theta_a-dot = 0, w_c = 0.
        let r = reference_at(1.0, 0.0, 0.0, 0.5, 0.0);
        let q = RobotState {
            x: 0.05,
            y: 0.0,
            theta: 0.0,
            v_x: 0.2,
            w: 0.1,
            v_y: 0.0,
        };
        let (o, _) = vfo_paper(OrientingLaw::Original, &q, &r);
        close(o.v_c, 1.5, "v_c");
        close(o.w_c, 0.0, "w_c");

        // Now the reference COG at (0, 1), heading 0, v_d = 1, w_d = 0.5, robot as above.
        // e_c = (0, 1), h* = (1, 1): theta_a = pi/4, e_a = pi/4, v_c = sqrt2 cos(pi/4) = 1.
        // h*-dot = k_c((1, 0) - (0.2, 0)) + v_d w_d (0, 1) = (0.8, 0.5);
        // theta_a-dot = (1*0.5 - 1*0.8)/2 = -0.15; w_c = 5 pi/4 - 0.15.
        let r = reference_at(0.0, 1.0, 0.0, 1.0, 0.5);
        let (o, st) = vfo_paper(OrientingLaw::Original, &q, &r);
        let pi4 = core::f32::consts::FRAC_PI_4;
        close(o.e_a, pi4, "e_a");
        close(o.v_c, 1.0, "v_c");
        close(o.theta_a_dot, -0.15, "theta_a-dot");
        close(o.w_c, 5.0 * pi4 - 0.15, "w_c original");
        // Eq. 30 with k_2 = 1, k_3 = 1 at the same state, integral from the previous step
        // (e_a_int 0.002 + pi/4 * 0.001): k_1 e_a + (theta_a-dot - w) + int + w.
        let prev = KinematicState {
            e_a_int: 0.002,
            ..st
        };
        let (p, _) = vfo(
            &VfoGains::PAPER,
            OrientingLaw::MultiParameter,
            0.05,
            &q,
            &r,
            &prev,
            1e-3,
        );
        close(
            p.w_c,
            5.0 * pi4 - 0.15 + 0.002 + pi4 * 1e-3,
            "w_c multi-parameter",
        );
        // with k_3 = 0 the two laws coincide (model-notes.md)
        let g = VfoGains {
            k_3: 0.0,
            ..VfoGains::PAPER
        };
        let (m, _) = vfo(&g, OrientingLaw::MultiParameter, 0.05, &q, &r, &prev, 1e-3);
        close(m.w_c, o.w_c, "k_3 = 0");
    }

    #[test]
    fn e_a_is_continuous_across_the_branch_cut_and_theta_a_held_at_the_singularity() {
        let q = RobotState {
            theta: 3.1,
            ..Default::default()
        };
        // h* pointing just past pi: atan2 jumps to -pi, theta_a must not
        let r = reference_at(-1.0, -0.01, 3.13, 0.0, 0.0);
        let st = KinematicState {
            theta_a: 3.1,
            started: true,
            ..Default::default()
        };
        let (o, _) = vfo(
            &VfoGains::PAPER,
            OrientingLaw::Original,
            0.0,
            &q,
            &r,
            &st,
            1e-3,
        );
        // theta_a wraps to just past -pi, and e_a (Eq. 27) does not jump with it
        assert!(
            o.theta_a < -3.1 && o.theta_a >= -core::f32::consts::PI,
            "{}",
            o.theta_a
        );
        assert!(o.e_a > 0.0 && o.e_a < 0.1, "e_a {}", o.e_a);
        // h* = 0 (robot COG on the reference, v_d = 0): theta_a held, no NaN
        let r0 = reference_at(0.0, 0.0, 0.0, 0.0, 0.0);
        let (z, _) = vfo(
            &VfoGains::PAPER,
            OrientingLaw::MultiParameter,
            0.0,
            &RobotState::default(),
            &r0,
            &st,
            1e-3,
        );
        assert_eq!(z.theta_a, 3.1);
        assert!(z.w_c.is_finite() && z.v_c == 0.0 && z.theta_a_dot == 0.0);
    }

    #[test]
    fn fierro_lewis_matches_hand_computed_values() {
        // Robot COG at origin heading 0; reference COG at (0.1, 0.2) heading 0.3, v_d = 0.5,
        // w_d = 0.2: e_x = 0.1, e_y = 0.2, e_theta = 0.3.
        let r = reference_at(0.1, 0.2, 0.3, 0.5, 0.2);
        let q = RobotState {
            x: 0.05,
            ..Default::default()
        };
        let o = fierro_lewis(&FlGains::DEFAULT, 0.05, &q, &r);
        close(o.v_c, 0.5 * libm::cosf(0.3) + 2.0 * 0.1, "v_c");
        close(
            o.w_c,
            0.2 + 16.0 * 0.5 * 0.2 + 8.0 * 0.5 * libm::sinf(0.3),
            "w_c",
        );
    }
}
