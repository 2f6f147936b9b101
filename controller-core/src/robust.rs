//! Continuous robust terms for the velocity level, beyond the paper: each is a term `a` added
//! to u of Eq. 34 per channel (v and w), in place of the paper's shaped sigma = rho sgn(e_eta).
//!
//! - [`sta_step`]: the super-twisting algorithm (Levant) with a linear core, discretised by
//!   implicit Euler (Acary and Brogliato): a = k1 phi(s) + v, v-dot = k2 g(s).
//! - [`eso_step`]: a 2-state extended-state observer (Han; Gao) of the lumped disturbance in
//!   eta-dot = u + d, in current-estimator form; the term ([`eso_term`]) is
//!   a = -d_hat + k_i int(e_eta), the estimate cancelled and the error's integral added.
//!
//! How the gains follow from bounds on the unmodelled accelerations and on their rates is
//! written with the gains themselves, in the presets module (STA, ESO).

use crate::math::sqrt;

/// The super-twisting gains of one channel. With s in m/s (v) or rad/s (w): k1 in
/// (m/s)^(1/2)/s or (rad/s)^(1/2)/s, k2 in m/s^3 or rad/s^3, delta in m/s or rad/s.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct StaChannel {
    /// Gain of phi(s) = |s|^(1/2) sgn(s).
    pub k1: f32,
    /// Gain of the integral of g(s) = sgn(s).
    pub k2: f32,
    /// Half-width of the linear core: for |s| < delta, phi(s) = s / delta^(1/2) and
    /// g(s) = s / delta, continuous with the outside at |s| = delta.
    pub delta: f32,
}

impl StaChannel {
    /// The literature's gains for a disturbance whose rate of change is bounded by `l`
    /// (m/s^3 or rad/s^3): k1 = 1.5 l^(1/2), k2 = 1.1 l (Levant); and the core that makes the
    /// law, inside it, the linear PI s^2 + (k1 / delta^(1/2)) s + k2 / delta with natural
    /// frequency `omega_core` (rad/s): delta = k2 / omega_core^2. Its damping is then
    /// 1.5 / (2 sqrt(1.1)) = 0.72 whatever `l` is, before the computed torque's own K_eta.
    pub fn from_bound(l: f32, omega_core: f32) -> Self {
        let k2 = 1.1 * l;
        Self {
            k1: 1.5 * sqrt(l),
            k2,
            delta: k2 / (omega_core * omega_core),
        }
    }

    /// phi(s) and g(s), linear inside the core: their definition, against which the tests check
    /// the closed forms of [`sta_step`].
    #[cfg(test)]
    fn phi_g(&self, s: f32) -> (f32, f32) {
        let sgn = if s < 0.0 { -1.0 } else { 1.0 };
        if s.abs() < self.delta {
            (s / sqrt(self.delta), s / self.delta)
        } else {
            (sgn * sqrt(s.abs()), sgn)
        }
    }
}

/// Super-twisting on both channels.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct StaParams {
    /// The v channel (s in m/s, a in m/s^2).
    pub v: StaChannel,
    /// The w channel (s in rad/s, a in rad/s^2).
    pub w: StaChannel,
}

/// One step of the super-twisting term on one channel: `s` the sliding variable now, `v` the
/// integral state; returns (a, the next v). While `frozen` (a side force or a torque was at
/// its limit) the integral holds: anti-windup.
///
/// Implicit Euler on the law's own dynamics s-dot = -(k1 phi(s) + v), v-dot = k2 g(s): a is
/// taken at the s it leads to, s+ = s - dt (k1 phi(s+) + v+), with v+ = v + dt k2 g(s+). So
/// s+ + dt k1 phi(s+) + dt^2 k2 g(s+) = s - dt v, whose left side is odd and increasing in s+:
/// one solution, in closed form (linear in the core, a quadratic in |s+|^(1/2) outside). Why
/// not explicit Euler: with a = k1 phi(s) taken at the measured s, any s inside dt^2 k1^2
/// overshoots zero each period, which is the discretisation chattering the implicit form has
/// none of (it lands on s+ = 0 when it can, for any gain and period); the linear core alone
/// bounds that chattering only as long as the gains are slow against dt.
pub fn sta_step(p: &StaChannel, v: f32, s: f32, frozen: bool, dt: f32) -> (f32, f32) {
    let tk1 = dt * p.k1;
    let c2 = if frozen { 0.0 } else { dt * dt * p.k2 };
    let z = s - dt * v;
    let root = sqrt(p.delta);
    let edge = p.delta + tk1 * root + c2;
    // phi(s+) and g(s+) come with s+: linear in the core, |s+|^(1/2) and sgn outside it
    let (phi, g) = if z.abs() <= edge {
        let s_next = z / (1.0 + tk1 / root + c2 / p.delta);
        (s_next / root, s_next / p.delta)
    } else {
        // x = |s+|^(1/2) solves x^2 + dt k1 x + c2 - |z| = 0; the form without cancellation
        let q = z.abs() - c2;
        let x = 2.0 * q / (sqrt(tk1 * tk1 + 4.0 * q) + tk1);
        if z < 0.0 {
            (-x, -1.0)
        } else {
            (x, 1.0)
        }
    };
    let v_next = if frozen { v } else { v + dt * p.k2 * g };
    (p.k1 * phi + v_next, v_next)
}

/// The extended-state observer's bandwidth and the integral gain, per channel.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct EsoParams {
    /// omega_o of the v channel, rad/s: the observer's double pole.
    pub omega_v_radps: f32,
    /// omega_o of the w channel, rad/s.
    pub omega_w_radps: f32,
    /// k_i of the v channel, 1/s^2: the gain on the integral of e_eta (m) in a (m/s^2).
    pub k_i_v_per_s2: f32,
    /// k_i of the w channel, 1/s^2 (the integral in rad, a in rad/s^2).
    pub k_i_w_per_s2: f32,
}

/// The observer of one channel.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct EsoState {
    /// The estimated velocity, m/s or rad/s.
    pub eta_hat: f32,
    /// The estimated lumped disturbance d of eta-dot = u + d, m/s^2 or rad/s^2.
    pub d_hat: f32,
    /// The acceleration applied in the last period, as the nominal model makes it of the
    /// shaped and saturated side forces (u_f of `velocity_step`), m/s^2 or rad/s^2.
    pub u_applied: f32,
    /// The integral of e_eta over the periods with no side force or torque at its limit, m or
    /// rad.
    pub e_int: f32,
}

/// The observer gains (l1, l2) of a double pole at z = beta = 1 / (1 + omega_o dt), the
/// backward-Euler image of s = -omega_o (within 0.05 % of exp(-omega_o dt) at 30 rad/s and
/// 1 kHz, for one division instead of an exponential).
///
/// Derivation, for the form of [`eso_step`]: with x = (eta, d), A = [[1, dt], [0, 1]], C = [1, 0]
/// and the correction x = x- + L (y - C x-), the estimation error obeys e+ = (I - L C) A e with
/// (I - L C) A = [[1 - l1, (1 - l1) dt], [-l2, 1 - l2 dt]]: trace 2 - l1 - l2 dt, determinant
/// 1 - l1. A double pole at beta needs trace 2 beta and determinant beta^2, so
/// l1 = 1 - beta^2 and l2 = (1 - beta)^2 / dt.
pub fn eso_gains(omega_o: f32, dt: f32) -> (f32, f32) {
    let beta = 1.0 / (1.0 + omega_o * dt);
    (1.0 - beta * beta, (1.0 - beta) * (1.0 - beta) / dt)
}

/// One step of the observer with the new measurement `y`: predict with the acceleration
/// applied over the last period (eta- = eta_hat + dt (u_applied + d_hat)), then correct. The
/// caller sets `u_applied` of the result once it knows this period's; a = -d_hat.
pub fn eso_step(omega_o: f32, st: &EsoState, y: f32, dt: f32) -> EsoState {
    let (l1, l2) = eso_gains(omega_o, dt);
    let predicted = st.eta_hat + dt * (st.u_applied + st.d_hat);
    let r = y - predicted;
    EsoState {
        eta_hat: predicted + l1 * r,
        d_hat: st.d_hat + l2 * r,
        ..*st
    }
}

/// The observer law's term a of one channel and its state after this period: the estimate
/// cancelled and the velocity error's integral added, a = -d_hat + k_i e_int, with
/// e_int += e_eta dt unless a side force or a torque was at its limit in the last period
/// (`frozen`: anti-windup, as in [`sta_step`]).
///
/// Why the integral: the observer lags a disturbance ramp of rate L by 2 L / omega_o, which
/// K_eta alone turns into a steady velocity error 2 L / (omega_o K_eta) (0.012 rad/s for the
/// figure-eight's 3 rad/s^3 at its loops); with k_i the error obeys
/// e'' + K_eta e' + k_i e = -(the lag's rate), so a constant lag leaves none.
pub fn eso_term(k_i: f32, st: &EsoState, e_eta: f32, frozen: bool, dt: f32) -> (f32, EsoState) {
    let e_int = if frozen {
        st.e_int
    } else {
        st.e_int + e_eta * dt
    };
    (-st.d_hat + k_i * e_int, EsoState { e_int, ..*st })
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f32 = 1e-3;
    const CH: StaChannel = StaChannel {
        k1: 30.0,
        k2: 400.0,
        delta: 0.25,
    };

    /// The implicit equation sta_step solves: s+ + dt k1 phi(s+) + dt^2 k2 g(s+) = s - dt v.
    fn residual(p: &StaChannel, v: f32, s: f32, a: f32, v_next: f32) -> f32 {
        // a = k1 phi(s+) + v+ and s+ = s - dt a: so s - dt a is s+, and plugging it in
        let s_next = s - DT * a;
        let (phi, g) = p.phi_g(s_next);
        s_next + DT * p.k1 * phi + DT * DT * p.k2 * g - (s - DT * v) + (v_next - v - DT * p.k2 * g)
        // and v+ is v + dt k2 g(s+)
    }

    #[test]
    fn the_core_is_linear_and_continuous_at_its_edge() {
        let (phi, g) = CH.phi_g(0.1);
        assert!((phi - 0.1 / 0.5).abs() < 1e-6 && (g - 0.4).abs() < 1e-6);
        let (phi, g) = CH.phi_g(-1.0);
        assert_eq!((phi, g), (-1.0, -1.0));
        let (inside, outside) = (CH.phi_g(0.25 - 1e-6), CH.phi_g(0.25));
        assert!((inside.0 - outside.0).abs() < 1e-5 && (inside.1 - outside.1).abs() < 1e-5);
    }

    #[test]
    fn a_step_inside_the_core_by_hand() {
        // z = 0.1 - 1e-3 * 2 = 0.098; s+ = z / (1 + 0.03 / 0.5 + 4e-4 / 0.25) = 0.098 / 1.0616
        let (a, v) = sta_step(&CH, 2.0, 0.1, false, DT);
        let s_next = 0.098 / 1.0616;
        let v_want = 2.0 + DT * 400.0 * s_next / 0.25;
        assert!((v - v_want).abs() < 1e-5, "{v} {v_want}");
        assert!((a - (30.0 * s_next / 0.5 + v_want)).abs() < 1e-4, "{a}");
        assert!(residual(&CH, 2.0, 0.1, a, v).abs() < 1e-6);
    }

    #[test]
    fn a_step_outside_the_core_by_hand() {
        // z = -4 - 1e-3 * 1 = -4.001; |s+| + 0.03 |s+|^(1/2) + 4e-4 = 4.001
        let (a, v) = sta_step(&CH, 1.0, -4.0, false, DT);
        let x = (-0.03 + (0.03f32 * 0.03 + 4.0 * (4.001 - 4e-4)).sqrt()) / 2.0;
        assert!((v - (1.0 - DT * 400.0)).abs() < 1e-6, "{v}");
        assert!((a - (-30.0 * x + v)).abs() < 1e-3, "{a} {}", -30.0 * x + v);
        assert!(residual(&CH, 1.0, -4.0, a, v).abs() < 1e-5);
    }

    #[test]
    fn it_pushes_the_way_the_sliding_term_pushes() {
        // s = e_eta > 0: too slow, so a > 0, as rho sgn(e_eta) is; and the reverse
        for s in [0.01, 0.2, 3.0] {
            assert!(sta_step(&CH, 0.0, s, false, DT).0 > 0.0, "{s}");
            assert!(sta_step(&CH, 0.0, -s, false, DT).0 < 0.0, "{s}");
        }
        // and its integral grows the way the error has the sign it has
        let mut v = 0.0;
        for _ in 0..100 {
            v = sta_step(&CH, v, 0.05, false, DT).1;
        }
        assert!(v > 0.0, "{v}");
    }

    #[test]
    fn the_integral_holds_while_frozen() {
        let (a, v) = sta_step(&CH, 3.0, 0.5, true, DT);
        assert_eq!(v, 3.0);
        // frozen, the implicit equation has no g term: s+ + dt k1 s+^(1/2) = 0.5 - 0.003
        let x = (-0.03 + (0.03f32 * 0.03 + 4.0 * 0.497).sqrt()) / 2.0;
        assert!((a - (30.0 * x + 3.0)).abs() < 1e-3, "{a}");
    }

    #[test]
    fn the_implicit_step_lands_on_zero_where_explicit_euler_would_overshoot() {
        // A fast channel: explicit a = k1 phi(s) at s = 1e-4 would carry s to 1e-4 - dt * 3000
        // * 1e-2 = -0.0299, three hundred times past zero; the implicit step stops short of it.
        let fast = StaChannel {
            k1: 3000.0,
            k2: 1e6,
            delta: 1e-6,
        };
        let (a, _) = sta_step(&fast, 0.0, 1e-4, false, DT);
        let s_next = 1e-4 - DT * a;
        assert!((0.0..1e-4).contains(&s_next), "{s_next}");
    }

    #[test]
    fn the_literature_gains_from_a_bound() {
        let c = StaChannel::from_bound(100.0, 20.0);
        assert!((c.k1 - 15.0).abs() < 1e-5 && (c.k2 - 110.0).abs() < 1e-4);
        assert!((c.delta - 110.0 / 400.0).abs() < 1e-6);
    }

    #[test]
    fn the_observer_gains_place_a_double_pole() {
        let (l1, l2) = eso_gains(30.0, DT);
        let beta = 1.0 / 1.03f32;
        // (I - L C) A: trace and determinant
        let trace = (1.0 - l1) + (1.0 - l2 * DT);
        let det = (1.0 - l1) * (1.0 - l2 * DT) + l2 * (1.0 - l1) * DT;
        assert!((trace - 2.0 * beta).abs() < 1e-6 && (det - beta * beta).abs() < 1e-6);
        assert!((beta - (-0.03f32).exp()).abs() < 5e-4);
    }

    #[test]
    fn a_step_of_the_observer_by_hand() {
        let st = EsoState {
            eta_hat: 0.5,
            d_hat: 1.0,
            u_applied: 2.0,
            e_int: 0.25,
        };
        let (l1, l2) = eso_gains(30.0, DT);
        let next = eso_step(30.0, &st, 0.51, DT);
        let r = 0.51 - (0.5 + DT * 3.0);
        assert!((next.eta_hat - (0.503 + l1 * r)).abs() < 1e-6);
        assert!((next.d_hat - (1.0 + l2 * r)).abs() < 1e-5);
        assert_eq!((next.u_applied, next.e_int), (2.0, 0.25));
    }

    #[test]
    fn the_term_cancels_the_estimate_adds_the_integral_and_holds_it_at_a_limit() {
        let st = EsoState {
            d_hat: 3.0,
            e_int: 0.02,
            ..Default::default()
        };
        // e_int = 0.02 + 0.5 * 0.001 = 0.0205; a = -3 + 25 * 0.0205 = -2.4875
        let (a, next) = eso_term(25.0, &st, 0.5, false, DT);
        assert!((next.e_int - 0.0205).abs() < 1e-7, "{next:?}");
        assert!((a + 2.4875).abs() < 1e-5, "{a}");
        assert_eq!((next.d_hat, next.eta_hat), (st.d_hat, st.eta_hat));
        // too slow (e_eta > 0) pushes forward, as sigma = rho sgn(e_eta) does
        let (pushed, _) = eso_term(25.0, &next, 0.5, false, DT);
        assert!(pushed > a);
        // held at a limit: the integral does not move
        let (a_held, held) = eso_term(25.0, &st, 0.5, true, DT);
        assert_eq!(held.e_int, st.e_int);
        assert!((a_held - (-3.0 + 25.0 * 0.02)).abs() < 1e-6);
    }

    /// The steady velocity error of eta-dot = u + d under a disturbance ramp d = rate t, with
    /// u = k (1 - eta) + a from the observer law (k_i = `k_i`), after 4 s.
    fn ramp_error(k_i: f32, rate: f32) -> f32 {
        let (k, omega_o, mut eta) = (10.0f32, 50.0, 1.0f32);
        let mut st = EsoState {
            eta_hat: eta,
            ..Default::default()
        };
        for n in 0..4000 {
            st = eso_step(omega_o, &st, eta, DT);
            let (a, next) = eso_term(k_i, &st, 1.0 - eta, false, DT);
            let u = k * (1.0 - eta) + a;
            st = EsoState {
                u_applied: u,
                ..next
            };
            eta += DT * (u + rate * n as f32 * DT);
        }
        1.0 - eta
    }

    #[test]
    fn the_integral_removes_the_observers_lag_behind_a_ramp() {
        // 3 rad/s^3, the figure-eight's loops: 2 L / (omega_o k) = 0.012 rad/s without it
        let without = ramp_error(0.0, 3.0);
        assert!((without + 0.012).abs() < 0.002, "{without}");
        let with = ramp_error(25.0, 3.0);
        assert!(
            with.abs() < 0.05 * without.abs(),
            "{with} against {without}"
        );
    }

    #[test]
    fn the_observer_finds_a_constant_disturbance_and_cancelling_it_rejects_it() {
        // eta-dot = u + d with d = -7: with u = k (1 - eta) - d_hat the velocity goes to 1
        let (d, k, mut eta) = (-7.0f32, 10.0, 0.0f32);
        let mut st = EsoState {
            eta_hat: eta,
            ..Default::default()
        };
        for _ in 0..2000 {
            st = eso_step(30.0, &st, eta, DT);
            let u = k * (1.0 - eta) - st.d_hat;
            st.u_applied = u;
            eta += DT * (u + d);
        }
        assert!((st.d_hat - d).abs() < 1e-3, "{st:?}");
        assert!((eta - 1.0).abs() < 1e-3, "{eta}");
    }
}
