//! The reduced model of the paper (Eqs. 4-21; written out in model-notes.md). Pure functions
//! of the parameters and the state; the controller evaluates them with its nominal
//! parameters, the `reduced` plant of hil-sim with the true ones.

use crate::math::{self, Sign};
use crate::params::VehicleParams;
use nalgebra::{Matrix2, Matrix3x2, Matrix4x2, RowVector3, Vector2};

/// S(q): maps eta = [v_x, w] to q-dot = [X-dot, Y-dot, theta-dot] (Eq. 6).
pub fn s_matrix(p: &VehicleParams, theta: f32) -> Matrix3x2<f32> {
    let (s, c) = math::sin_cos(theta);
    Matrix3x2::new(c, -p.d * s, s, p.d * c, 0.0, 1.0)
}

/// A(q): the ICR constraint row, A(q) q-dot = 0 (Eq. 4).
pub fn a_row(p: &VehicleParams, theta: f32) -> RowVector3<f32> {
    let (s, c) = math::sin_cos(theta);
    RowVector3::new(-s, c, -p.d)
}

/// Mbar = S^T M S (Eq. 21).
pub fn m_bar(p: &VehicleParams) -> Matrix2<f32> {
    Matrix2::new(p.m, 0.0, 0.0, p.i + p.m * p.d * p.d)
}

/// Cbar = S^T M S-dot = m d w [[0, -1], [1, 0]] (Eq. 21).
pub fn c_bar(p: &VehicleParams, w: f32) -> Matrix2<f32> {
    let k = p.m * p.d * w;
    Matrix2::new(0.0, -k, k, 0.0)
}

/// Bbar = S^T B = [[1, 1], [-c, c]] (Eq. 21).
pub fn b_bar(p: &VehicleParams) -> Matrix2<f32> {
    Matrix2::new(1.0, 1.0, -p.c, p.c)
}

/// Bbar^-1 = 1/(2c) [[c, -1], [c, 1]], in closed form (no run-time inversion to fail).
pub fn b_bar_inv(p: &VehicleParams) -> Matrix2<f32> {
    Matrix2::new(0.5, -0.5 / p.c, 0.5, 0.5 / p.c)
}

/// D: side forces [F_L, F_R] to wheel torques [fl, rl, fr, rr] (Eq. 10).
pub fn d_matrix(p: &VehicleParams) -> Matrix4x2<f32> {
    let h = p.r / 2.0;
    Matrix4x2::new(h, 0.0, h, 0.0, 0.0, h, 0.0, h)
}

/// Wheel angular speeds [fl, rl, fr, rr] (rad/s) of a robot rolling without longitudinal slip
/// at eta = [v_x, w]; the same matrix maps body accelerations to wheel accelerations (Eq. 33).
pub fn wheel_rates(p: &VehicleParams, eta: &Vector2<f32>) -> [f32; 4] {
    let left = (eta.x - p.c * eta.y) / p.r;
    let right = (eta.x + p.c * eta.y) / p.r;
    [left, left, right, right]
}

/// Summed Coulomb friction of the four wheels (Eqs. 14-16) on a robot obeying the ICR
/// constraint (v_y = d w), N and N m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Friction {
    /// Summed rolling friction f_x, N.
    pub f_x: f32,
    /// Summed lateral sliding friction f_y, N.
    pub f_y: f32,
    /// Resistive moment M_r about the COM, N m (Eq. 16).
    pub m_r: f32,
}

/// Eqs. 14-16 with wheel contact velocities v_ix = v_x - w y_i, v_iy = d w + w x_i.
pub fn friction(p: &VehicleParams, eta: &Vector2<f32>, sign: Sign) -> Friction {
    let (n_front, n_rear) = p.normal_loads();
    let (v, w) = (eta.x, eta.y);
    // Eq. 14, per wheel: fl, rl, fr, rr.
    let fx = |n: f32, y_i: f32| p.mu_x * n * sign.of(v - w * y_i);
    let fy = |n: f32, x_i: f32| p.mu_y * n * sign.of(w * (p.d + x_i));
    let (flx, rlx, frx, rrx) = (
        fx(n_front, p.c),
        fx(n_rear, p.c),
        fx(n_front, -p.c),
        fx(n_rear, -p.c),
    );
    let (fly, rly) = (fy(n_front, p.a), fy(n_rear, -p.b));
    let (fry, rry) = (fly, rly);
    Friction {
        f_x: flx + rlx + frx + rrx,
        f_y: fly + rly + fry + rry,
        // Eq. 16
        m_r: p.a * (fly + fry) - p.b * (rly + rry) + p.c * (frx + rrx - flx - rlx),
    }
}

/// Rbar = S^T R = [f_x, d f_y + M_r] (Eq. 21).
pub fn r_bar(p: &VehicleParams, eta: &Vector2<f32>, sign: Sign) -> Vector2<f32> {
    let f = friction(p, eta, sign);
    Vector2::new(f.f_x, p.d * f.f_y + f.m_r)
}

/// eta-dot of the reduced model (Eq. 20) for side forces `f` and a disturbance `f_d` given
/// in the body frame at the COM ([F_x, F_y, M_z], reduced by S^T to [F_x, d F_y + M_z]).
/// The wheel inertia enters as the reflected mass of wheels rolling without slip.
pub fn eta_dot(
    p: &VehicleParams,
    eta: &Vector2<f32>,
    f: &Vector2<f32>,
    f_d: &[f32; 3],
    friction_sign: Sign,
) -> Vector2<f32> {
    let reflected = 4.0 * p.i_w / (p.r * p.r);
    let m_eff = Vector2::new(
        p.m + reflected,
        p.i + p.m * p.d * p.d + reflected * p.c * p.c,
    );
    let f_d_bar = Vector2::new(f_d[0], p.d * f_d[1] + f_d[2]);
    let rhs = b_bar(p) * f - c_bar(p, eta.y) * eta - r_bar(p, eta, friction_sign) + f_d_bar;
    rhs.component_div(&m_eff)
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: VehicleParams = VehicleParams::PAPER;

    #[test]
    fn columns_of_s_are_in_the_null_space_of_a() {
        // Eq. 7 for a sweep of headings, including large unwrapped ones.
        for k in 0..97 {
            let theta = -20.0 + 0.41 * k as f32;
            let r = a_row(&P, theta) * s_matrix(&P, theta);
            assert!(r.amax() < 1e-6, "theta {theta}: S^T A^T = {r}");
        }
    }

    #[test]
    fn bbar_times_its_inverse_is_identity() {
        let e = b_bar(&P) * b_bar_inv(&P) - Matrix2::identity();
        assert!(e.amax() < 1e-6, "{e}");
    }

    #[test]
    fn reduced_matrices_equal_their_definitions() {
        // Mbar = S^T M S, Cbar = S^T M S-dot, built from the 3x3 definitions (Eq. 18, 21).
        let m = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(P.m, P.m, P.i));
        for k in 0..13 {
            let theta = 0.5 * k as f32 - 3.0;
            let w = 0.37 * k as f32 - 2.0;
            let s = s_matrix(&P, theta);
            let (sn, cs) = libm::sincosf(theta);
            let s_dot = Matrix3x2::new(-sn * w, -P.d * cs * w, cs * w, -P.d * sn * w, 0.0, 0.0);
            let mbar = s.transpose() * m * s;
            let cbar = s.transpose() * m * s_dot;
            assert!((mbar - m_bar(&P)).amax() < 1e-3, "Mbar at {theta}");
            assert!((cbar - c_bar(&P, w)).amax() < 1e-3, "Cbar at {theta}, {w}");
            let bfull = Matrix3x2::new(cs, cs, sn, sn, -P.c, P.c);
            assert!((s.transpose() * bfull - b_bar(&P)).amax() < 1e-5);
        }
    }

    #[test]
    fn friction_of_a_left_turn_matches_the_hand_calculation() {
        // v = 0.5 m/s, w = 0.2 rad/s: all wheels roll forward, front wheels slide to the
        // left (+y), rear wheels to the right. N_front = 441.45 N, N_rear = 294.3 N.
        let f = friction(&P, &Vector2::new(0.5, 0.2), Sign::Hard);
        let mg = P.m * P.g;
        assert!((f.f_x - 0.003 * mg).abs() < 1e-3, "f_x {}", f.f_x);
        assert!(
            (f.f_y - 0.6 * (2.0 * 441.45 - 2.0 * 294.3)).abs() < 1e-2,
            "f_y {}",
            f.f_y
        );
        let m_r = 0.2 * 0.6 * 2.0 * 441.45 + 0.3 * 0.6 * 2.0 * 294.3;
        assert!((f.m_r - m_r).abs() < 1e-2, "M_r {} vs {m_r}", f.m_r);
        // A turn the other way flips both.
        let g = friction(&P, &Vector2::new(0.5, -0.2), Sign::Hard);
        assert!((g.m_r + f.m_r).abs() < 1e-3 && (g.f_y + f.f_y).abs() < 1e-3);
    }

    #[test]
    fn d_matrix_splits_each_side_force_over_its_two_wheels() {
        let t = d_matrix(&P) * Vector2::new(-244.0, 248.0);
        let want = [-24.4, -24.4, 24.8, 24.8];
        assert!(t.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-4), "{t}");
    }

    #[test]
    fn steady_turn_side_forces_match_the_sizing_calculation() {
        // The side forces that hold eta-dot = 0 at v = 0.5, w = 0.2 (the sizing):
        // about -244 / +248 N.
        let eta = Vector2::new(0.5, 0.2);
        let f = b_bar_inv(&P) * (c_bar(&P, eta.y) * eta + r_bar(&P, &eta, Sign::Hard));
        assert!(
            (f.x + 244.0).abs() < 1.0 && (f.y - 248.1).abs() < 1.0,
            "{f}"
        );
        let acc = eta_dot(&P, &eta, &f, &[0.0; 3], Sign::Hard);
        assert!(acc.amax() < 1e-4, "{acc}");
    }
}
