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
    pub x: f32,
    pub y: f32,
    pub theta: f32,
    pub v_x: f32,
    pub w: f32,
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
}

impl VfoGains {
    pub const PAPER: Self = Self {
        k_c: 1.0,
        k_1: 5.0,
        k_2: 1.0,
        k_3: 1.0,
    };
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
    pub k_1: f32,
    pub k_2: f32,
    pub k_3: f32,
}

impl FlGains {
    pub const DEFAULT: Self = Self {
        k_1: 2.0,
        k_2: 16.0,
        k_3: 8.0,
    };
}

/// The orienting control of VFO.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OrientingLaw {
    /// w_c = k_1 e_a + theta_a-dot (Eq. 26, as corrected in model-notes.md).
    Original,
    /// w_c = k_1 e_a + k_2 e_a-dot + k_3 int(e_a) + theta-dot (Eq. 30).
    MultiParameter,
}

/// Which kinematic law produces eta_c.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KinematicLaw {
    FierroLewis(FlGains),
    Vfo { gains: VfoGains, law: OrientingLaw },
}

/// State carried by the kinematic level between steps.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct KinematicState {
    /// Continuous (unwrapped) auxiliary angle theta_a of the last step, rad.
    pub theta_a: f32,
    /// Integral of e_a, rad s (Eq. 30).
    pub e_a_int: f32,
    /// Whether `theta_a` holds a value yet.
    pub started: bool,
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
    pub theta_a_dot: f32,
    /// COG position error e_c (Eq. 25), m.
    pub e_c: [f32; 2],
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
    let h = [g.k_c * e_c[0] + r.v_d * cd, g.k_c * e_c[1] + r.v_d * sd]; // h*, Eq. 26
    let h2 = h[0] * h[0] + h[1] * h[1];
    let defined = h2 > H_STAR_MIN * H_STAR_MIN;
    let previous = if st.started { st.theta_a } else { q.theta };
    let theta_a = if defined {
        previous + wrap_angle(math::atan2(h[1], h[0]) - previous) // Eq. 28, unwrapped
    } else {
        previous
    };
    let e_a = wrap_angle(theta_a - q.theta); // Eq. 27
                                             // h*-dot = k_c (q_cd-dot - q_c-dot) + v_d-dot S1(theta_d) + v_d w_d S1perp(theta_d),
                                             // with q_cd-dot = v_d S1(theta_d) and q_c-dot = v_x S1(theta) (Eq. 25)
    let h_dot = [
        g.k_c * (r.v_d * cd - q.v_x * c) + r.v_d_dot * cd - r.v_d * r.w_d * sd,
        g.k_c * (r.v_d * sd - q.v_x * s) + r.v_d_dot * sd + r.v_d * r.w_d * cd,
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
    };
    let next = KinematicState {
        theta_a,
        e_a_int,
        started: true,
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
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn theta_a_is_continuous_across_the_branch_cut_and_held_at_the_singularity() {
        let q = RobotState {
            theta: 3.1,
            ..Default::default()
        };
        // h* pointing just past pi: atan2 jumps to -pi, theta_a must not
        let r = reference_at(-1.0, -0.01, 3.13, 0.0, 0.0);
        let st = KinematicState {
            theta_a: 3.1,
            e_a_int: 0.0,
            started: true,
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
        assert!(o.theta_a > 3.1 && o.theta_a < 3.2, "theta_a {}", o.theta_a);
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
