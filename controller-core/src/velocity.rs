//! The velocity level (Sec. 3.3): computed torque (Eqs. 31-33), optionally with the sliding
//! mode term (Eqs. 34-40), and the chattering reduction of Sec. 4: each of F, sigma_v and
//! sigma_w passes a first-order low-pass filter, a rate limiter and a saturation.

use crate::math::{sat, Sign};
use crate::model::{b_bar, b_bar_inv, c_bar, d_matrix, m_bar, r_bar, wheel_rates};
use crate::params::VehicleParams;
use crate::robust::{eso_step, eso_term, sta_step, EsoParams, EsoState, StaParams};
use nalgebra::Vector2;

/// Low-pass filter, then rate limiter, then saturation, on one signal.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Shaping {
    /// Time constant of the first-order low-pass filter, s (0 = no filter).
    pub tau_s: f32,
    /// Largest rate of change of the output, signal units per second.
    pub max_rate: f32,
    /// Saturation of the output, signal units.
    pub limit: f32,
}

/// State of one shaped signal: the low-pass filter output and the shaped output.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ShapedState {
    /// The low-pass filter's output.
    pub filtered: f32,
    /// The shaped output: rate-limited and saturated.
    pub out: f32,
}

/// One step of a first-order low-pass filter (backward Euler: stable for any `dt`, `tau`).
pub fn low_pass(prev: f32, x: f32, tau_s: f32, dt: f32) -> f32 {
    prev + dt / (tau_s + dt) * (x - prev)
}

/// One step of [`Shaping`]: the rate limiter acts on the saturated output, so it cannot wind up.
pub fn shape(p: &Shaping, st: &ShapedState, x: f32, dt: f32) -> ShapedState {
    let filtered = low_pass(st.filtered, x, p.tau_s, dt);
    let step = sat(filtered - st.out, p.max_rate * dt);
    ShapedState {
        filtered,
        out: sat(st.out + step, p.limit),
    }
}

/// The sliding mode term sigma_eta = [rho_v sgn(s_v), rho_w sgn(s_w)], s_eta = e_eta
/// (Eqs. 38, 39), each shaped.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct SmcParams {
    /// rho_v, m/s^2, and rho_w, rad/s^2 (Eq. 39; the paper: 100 and 225 = rho_v c m / I).
    pub rho_v: f32,
    /// See `rho_v`.
    pub rho_w: f32,
    /// The switching function: the paper's sgn, or a boundary layer.
    pub sign: Sign,
    /// Shaping of sigma_v (m/s^2) and sigma_w (rad/s^2).
    pub sigma_v: Shaping,
    /// See `sigma_v`.
    pub sigma_w: Shaping,
}

/// CTM alone (sigma = 0), or CTM plus a robust term sigma in u of Eq. 34: the paper's
/// sliding mode, or one of the continuous laws of [`crate::robust`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum VelocityLaw {
    /// The computed torque method alone (sigma = 0).
    Ctm,
    /// CTM plus the shaped sliding-mode term.
    Smc(SmcParams),
    /// CTM plus super-twisting with a linear core, s = the filtered eta_c - eta.
    Sta(StaParams),
    /// CTM plus the cancellation of the disturbance an extended-state observer estimates, and
    /// the integral of e_eta.
    Eso(EsoParams),
}

/// The computed torque part of the velocity level (Eqs. 31-34), which every [`VelocityLaw`]
/// shares: its gains, shaping and limits.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct VelocityParams {
    /// K_eta = diag(k_v, k_w), 1/s (Eq. 34; the paper: diag(10, 10)).
    pub k_eta: [f32; 2],
    /// Shaping of each side force F_L, F_R, N.
    pub force: Shaping,
    /// Sign function of the friction model inside Rbar, evaluated at the command eta_c.
    pub friction_sign: Sign,
    /// Time constant of the filtered differentiation of eta_c, s.
    pub eta_c_dot_tau_s: f32,
    /// Drive torque limit, N m per wheel: the torque command never exceeds it.
    pub tau_max: f32,
}

/// State of the velocity level.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct VelocityState {
    /// Low-pass filtered eta_c of the previous step (filtered differentiation).
    pub eta_c_filtered: [f32; 2],
    /// The shaped sliding-mode terms [sigma_v, sigma_w].
    pub sigma: [ShapedState; 2],
    /// The super-twisting integrals [v_v, v_w].
    pub sta_v: [f32; 2],
    /// The observers of the v and w channels.
    pub eso: [EsoState; 2],
    /// Whether the last step had a side force or a torque at its limit (the super-twisting
    /// and the observer law's integrals then hold).
    pub saturated: bool,
    /// The shaped side forces [F_L, F_R].
    pub force: [ShapedState; 2],
    /// Whether a step has run (the first one starts the filters at their input).
    pub started: bool,
}

/// What the velocity level computed.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct VelocityOutput {
    /// Estimated eta_c-dot, m/s^2 and rad/s^2.
    pub eta_c_dot: [f32; 2],
    /// Velocity error e_eta = eta_c - eta (Eq. 35).
    pub e_eta: [f32; 2],
    /// The robust term added to u: the shaped sliding term sigma_eta (Eq. 39), the
    /// super-twisting a, or the observer's -d_hat.
    pub sigma: [f32; 2],
    /// Commanded acceleration u (Eq. 34).
    pub u: [f32; 2],
    /// Shaped side forces [F_L, F_R], N (Eq. 33 before D).
    pub force: [f32; 2],
    /// Wheel torque commands [fl, rl, fr, rr], N m (Eq. 33).
    pub tau: [f32; 4],
    /// A side force or a wheel torque is at its limit.
    pub saturated: bool,
}

/// One step of the velocity level under `law`: eta_c (command), eta (measured) to wheel
/// torques.
// Inlined into its one caller: called, its 76-byte state went through memcpy three times a
// step, 350 instructions on the Cortex-M4F (tests/timing-budget, profiled under QEMU).
#[inline(always)]
pub fn velocity_step(
    vp: &VelocityParams,
    law: &VelocityLaw,
    p: &VehicleParams,
    eta_c: [f32; 2],
    eta: [f32; 2],
    st: &VelocityState,
    dt: f32,
) -> (VelocityOutput, VelocityState) {
    // filtered differentiation of eta_c: d/dt of its low-pass filtered value
    let prev = if st.started { st.eta_c_filtered } else { eta_c };
    let filt = [
        low_pass(prev[0], eta_c[0], vp.eta_c_dot_tau_s, dt),
        low_pass(prev[1], eta_c[1], vp.eta_c_dot_tau_s, dt),
    ];
    let eta_c_dot = [(filt[0] - prev[0]) / dt, (filt[1] - prev[1]) / dt];
    let e_eta = [eta_c[0] - eta[0], eta_c[1] - eta[1]]; // Eq. 35
                                                        // the robust term, and the law's own state after this step
    let (sigma, sigma_state, sta_v, eso) = match *law {
        VelocityLaw::Ctm => ([0.0; 2], st.sigma, st.sta_v, st.eso),
        VelocityLaw::Smc(s) => {
            let shaped = [
                shape(&s.sigma_v, &st.sigma[0], s.rho_v * s.sign.of(e_eta[0]), dt), // Eq. 39
                shape(&s.sigma_w, &st.sigma[1], s.rho_w * s.sign.of(e_eta[1]), dt),
            ];
            ([shaped[0].out, shaped[1].out], shaped, st.sta_v, st.eso)
        }
        VelocityLaw::Sta(p) => {
            // s against the filtered eta_c, whose derivative is the feed-forward
            let (a_v, v_v) = sta_step(&p.v, st.sta_v[0], filt[0] - eta[0], st.saturated, dt);
            let (a_w, v_w) = sta_step(&p.w, st.sta_v[1], filt[1] - eta[1], st.saturated, dt);
            ([a_v, a_w], st.sigma, [v_v, v_w], st.eso)
        }
        VelocityLaw::Eso(p) => {
            let start = |y: f32| EsoState {
                eta_hat: y,
                ..Default::default()
            };
            let before = if st.started {
                st.eso
            } else {
                [start(eta[0]), start(eta[1])]
            };
            // one channel: observe y, then cancel the estimate and add the integral of e
            let channel = |before: &EsoState, y: f32, e: f32, omega_o: f32, k_i: f32| {
                eso_term(k_i, &eso_step(omega_o, before, y, dt), e, st.saturated, dt)
            };
            let (a_v, eso_v) = channel(
                &before[0],
                eta[0],
                e_eta[0],
                p.omega_v_radps,
                p.k_i_v_per_s2,
            );
            let (a_w, eso_w) = channel(
                &before[1],
                eta[1],
                e_eta[1],
                p.omega_w_radps,
                p.k_i_w_per_s2,
            );
            ([a_v, a_w], st.sigma, st.sta_v, [eso_v, eso_w])
        }
    };
    // Eq. 34
    let u = Vector2::new(
        eta_c_dot[0] + vp.k_eta[0] * e_eta[0] + sigma[0],
        eta_c_dot[1] + vp.k_eta[1] * e_eta[1] + sigma[1],
    );
    let eta_v = Vector2::new(eta[0], eta[1]);
    // Eq. 33: F = Bbar^-1 (Mbar u + Cbar eta + Rbar)
    let m = m_bar(p);
    // Rbar's friction signs come from the command eta_c, not the measured eta: taken from the
    // measurement they closed a relay loop around w = 0 (the friction moment flips with the
    // sign of the measured yaw rate) that held every controller in a yaw limit cycle of
    // 0.24-0.41 rad/s std on the straight line.
    let eta_c_v = Vector2::new(eta_c[0], eta_c[1]);
    let f_raw =
        b_bar_inv(p) * (m * u + c_bar(p, eta[1]) * eta_v + r_bar(p, &eta_c_v, vp.friction_sign));
    let force = [
        shape(&vp.force, &st.force[0], f_raw.x, dt),
        shape(&vp.force, &st.force[1], f_raw.y, dt),
    ];
    let f = Vector2::new(force[0].out, force[1].out);
    // Eq. 33: tau = D F + I_w w_w-dot, with the wheels accelerating as the body does under the
    // shaped F (not the raw u): u_f = u + Mbar^-1 Bbar (F - F_raw), since Bbar F_raw = Mbar u +
    // Cbar eta + Rbar. So the wheel-inertia term passes the shaping too: with sigma at the
    // paper's rho it otherwise carried ~50 N m per wheel past every chattering-reduction block.
    // Mbar is diagonal: its inverse is the reciprocal of each entry.
    let push = b_bar(p) * (f - f_raw);
    let u_f = Vector2::new(u.x + push.x / m.m11, u.y + push.y / m.m22);
    let tau_f = d_matrix(p) * f;
    let acc = wheel_rates(p, &u_f);
    let tau_raw = [
        tau_f.x + p.i_w * acc[0],
        tau_f.y + p.i_w * acc[1],
        tau_f.z + p.i_w * acc[2],
        tau_f.w + p.i_w * acc[3],
    ];
    let tau = tau_raw.map(|t| sat(t, vp.tau_max));
    let at_limit = |x: f32, l: f32| x.abs() >= l;
    let saturated = at_limit(f.x, vp.force.limit)
        || at_limit(f.y, vp.force.limit)
        || tau.iter().any(|t| at_limit(*t, vp.tau_max));
    let out = VelocityOutput {
        eta_c_dot,
        e_eta,
        sigma,
        u: [u.x, u.y],
        force: [f.x, f.y],
        tau,
        saturated,
    };
    let next = VelocityState {
        eta_c_filtered: filt,
        sigma: sigma_state,
        sta_v,
        // the observers predict the next period with what the shaped forces make of u
        eso: [
            EsoState {
                u_applied: u_f.x,
                ..eso[0]
            },
            EsoState {
                u_applied: u_f.y,
                ..eso[1]
            },
        ],
        saturated,
        force,
        started: true,
    };
    (out, next)
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: VehicleParams = VehicleParams::PAPER;

    fn params() -> VelocityParams {
        VelocityParams {
            k_eta: [10.0, 10.0],
            force: Shaping {
                tau_s: 0.0,
                max_rate: 1e9,
                limit: 1e5,
            },
            friction_sign: Sign::Hard,
            eta_c_dot_tau_s: 0.0,
            tau_max: 1e5,
        }
    }

    fn smc(sign: Sign) -> VelocityLaw {
        let open = Shaping {
            tau_s: 0.0,
            max_rate: 1e9,
            limit: 1e9,
        };
        VelocityLaw::Smc(SmcParams {
            rho_v: 100.0,
            rho_w: 225.0,
            sign,
            sigma_v: open,
            sigma_w: open,
        })
    }

    /// A speed error that asks for about 1.6 kN a side, with the side force saturated at
    /// 100 N: the parameters, eta and eta_c.
    fn saturating() -> (VelocityParams, [f32; 2], [f32; 2]) {
        let mut vp = params();
        vp.force.limit = 100.0;
        (vp, [0.3, 0.2], [2.0, 0.2])
    }

    /// What the side forces `f` make the body do in the model (Eq. 20 without the wheels):
    /// u_f = Mbar^-1 (Bbar F - Cbar eta - Rbar), Rbar at the command as the controller takes it.
    fn model_acceleration(f: [f32; 2], eta: [f32; 2], eta_c: [f32; 2]) -> Vector2<f32> {
        let (f, eta, eta_c) = (Vector2::from(f), Vector2::from(eta), Vector2::from(eta_c));
        let m_inv = m_bar(&P).try_inverse().unwrap();
        m_inv
            * (crate::model::b_bar(&P) * f - c_bar(&P, eta.y) * eta - r_bar(&P, &eta_c, Sign::Hard))
    }

    #[test]
    fn shaping_filters_limits_the_rate_and_saturates() {
        let p = Shaping {
            tau_s: 0.01,
            max_rate: 100.0,
            limit: 0.5,
        };
        let s = shape(&p, &ShapedState::default(), 1.0, 1e-3);
        assert!((s.filtered - 1e-3 / 0.011).abs() < 1e-6, "low-pass step");
        assert_eq!(
            s.out, s.filtered,
            "under the rate limit the filter output passes"
        );
        let fast = Shaping {
            tau_s: 0.0,
            max_rate: 100.0,
            limit: 0.5,
        };
        let s = shape(&fast, &ShapedState::default(), 1.0, 1e-3);
        assert!(
            (s.out - 0.1).abs() < 1e-6,
            "rate limited to 100/s: {}",
            s.out
        );
        let mut st = ShapedState::default();
        for _ in 0..100 {
            st = shape(&fast, &st, 1.0, 1e-3);
        }
        assert_eq!(st.out, 0.5, "saturated");
        // coming back starts from the limit at once (no wind-up)
        let back = shape(&fast, &st, -1.0, 1e-3);
        assert!((back.out - 0.4).abs() < 1e-6, "{}", back.out);
    }

    #[test]
    fn ctm_holds_a_steady_turn_with_the_model_forces() {
        let eta = [0.5, 0.2];
        let st = VelocityState {
            eta_c_filtered: eta,
            started: true,
            ..Default::default()
        };
        let (o, _) = velocity_step(&params(), &VelocityLaw::Ctm, &P, eta, eta, &st, 1e-3);
        assert!(
            (o.force[0] + 244.0).abs() < 1.0 && (o.force[1] - 248.1).abs() < 1.0,
            "{:?}",
            o.force
        );
        assert!(
            (o.tau[0] - 0.1 * o.force[0]).abs() < 1e-3
                && (o.tau[3] - 0.1 * o.force[1]).abs() < 1e-3
        );
    }

    #[test]
    fn smc_pushes_against_the_velocity_error_with_its_full_gain() {
        let st = VelocityState {
            eta_c_filtered: [0.5, 0.2],
            started: true,
            ..Default::default()
        };
        // too slow and turning too little: sigma = [+rho_v, +rho_w]
        let (o, _) = velocity_step(
            &params(),
            &smc(Sign::Hard),
            &P,
            [0.5, 0.2],
            [0.45, 0.1],
            &st,
            1e-3,
        );
        assert_eq!(o.sigma, [100.0, 225.0]);
        let (ctm, _) = velocity_step(
            &params(),
            &VelocityLaw::Ctm,
            &P,
            [0.5, 0.2],
            [0.45, 0.1],
            &st,
            1e-3,
        );
        assert!(
            o.force[0] + o.force[1] > ctm.force[0] + ctm.force[1] + 1e4,
            "more push"
        );
        assert!(
            o.force[1] - o.force[0] > ctm.force[1] - ctm.force[0] + 1e4,
            "more turn"
        );
        // too fast: the sign flips
        let (o, _) = velocity_step(
            &params(),
            &smc(Sign::Hard),
            &P,
            [0.5, 0.2],
            [0.55, 0.3],
            &st,
            1e-3,
        );
        assert_eq!(o.sigma, [-100.0, -225.0]);
    }

    #[test]
    fn boundary_layer_makes_sigma_proportional_inside_it() {
        let st = VelocityState {
            eta_c_filtered: [0.5, 0.2],
            started: true,
            ..Default::default()
        };
        let law = smc(Sign::Boundary { width: 0.1 });
        let (o, _) = velocity_step(&params(), &law, &P, [0.5, 0.2], [0.48, 0.15], &st, 1e-3);
        assert!((o.sigma[0] - 100.0 * 0.2).abs() < 1e-3, "{:?}", o.sigma);
        assert!((o.sigma[1] - 225.0 * 0.5).abs() < 1e-3, "{:?}", o.sigma);
        let (o, _) = velocity_step(&params(), &law, &P, [0.5, 0.2], [0.1, 0.9], &st, 1e-3);
        assert_eq!(
            o.sigma,
            [100.0, -225.0],
            "outside the layer it is the full gain"
        );
    }

    #[test]
    fn the_wheel_inertia_term_follows_the_shaped_forces_not_the_raw_demand() {
        let ((vp, eta, eta_c), law) = (saturating(), VelocityLaw::Ctm);
        let st = VelocityState {
            started: true,
            ..Default::default()
        };
        let (o, _) = velocity_step(&vp, &law, &P, eta_c, eta, &st, 1e-3);
        assert_eq!(o.force, [100.0, 100.0]);
        // what the shaped F makes the body do, and the wheels turn with it
        let f = Vector2::new(o.force[0], o.force[1]);
        let u_f = model_acceleration(o.force, eta, eta_c);
        let acc = wheel_rates(&P, &u_f);
        let tau_f = d_matrix(&P) * f;
        for (k, tau) in o.tau.iter().enumerate() {
            let want = tau_f[k] + P.i_w * acc[k];
            assert!((tau - want).abs() < 1e-3, "wheel {k}: {tau} against {want}");
        }
        // The raw u (the step in eta_c differentiated: 2000 m/s^2) would have added 1000 N m
        // per wheel past the saturation; the shaped one adds under 3 N m to the 10 N m of F.
        let raw = wheel_rates(&P, &Vector2::new(o.u[0], o.u[1]));
        assert!(P.i_w * raw[0] > 500.0, "{o:?}");
        assert!(o.tau.iter().all(|t| (*t - 10.0).abs() < 3.0), "{o:?}");
    }

    #[test]
    fn torques_never_exceed_the_drive_limit() {
        let (mut vp, law) = (params(), smc(Sign::Hard));
        vp.tau_max = 150.0;
        let st = VelocityState {
            started: true,
            ..Default::default()
        };
        let (o, _) = velocity_step(&vp, &law, &P, [2.0, 3.0], [0.0, -3.0], &st, 1e-3);
        assert!(o.tau.iter().all(|t| t.abs() <= 150.0), "{:?}", o.tau);
        assert!(o.saturated);
    }

    #[test]
    fn the_observer_is_fed_the_saturated_acceleration_not_the_one_asked_for() {
        let ((vp, eta, eta_c), law) = (saturating(), VelocityLaw::Eso(crate::presets::ESO));
        let (o, next) = velocity_step(&vp, &law, &P, eta_c, eta, &VelocityState::default(), 1e-3);
        assert_eq!(o.force, [100.0, 100.0]);
        let u_f = model_acceleration(o.force, eta, eta_c);
        assert!(
            (next.eso[0].u_applied - u_f.x).abs() < 1e-3,
            "{next:?} {u_f:?}"
        );
        assert!(
            (next.eso[1].u_applied - u_f.y).abs() < 1e-3,
            "{next:?} {u_f:?}"
        );
        assert!(o.u[0] > 10.0 * next.eso[0].u_applied, "asked {:?}", o.u);
        // so the next period predicts the speed that saturated push gives, not the one asked
        let (_, after) = velocity_step(&vp, &law, &P, eta_c, eta, &next, 1e-3);
        assert!((after.eso[0].eta_hat - eta[0]).abs() < 1e-3 * u_f.x.abs() + 1e-4);
    }

    #[test]
    fn the_integrals_of_the_continuous_laws_hold_after_a_saturated_step() {
        let (vp, eta, eta_c) = saturating();
        // each law's integral state of the v channel
        type Integral = fn(&VelocityState) -> f32;
        let laws: [(VelocityLaw, Integral); 2] = [
            (VelocityLaw::Sta(crate::presets::STA), |s| s.sta_v[0]),
            (VelocityLaw::Eso(crate::presets::ESO), |s| s.eso[0].e_int),
        ];
        for (law, integral) in laws {
            let st = VelocityState {
                eta_c_filtered: eta_c,
                started: true,
                ..Default::default()
            };
            let (o, first) = velocity_step(&vp, &law, &P, eta_c, eta, &st, 1e-3);
            assert!(o.saturated && first.saturated, "{law:?}");
            assert!(
                integral(&first) > 0.0,
                "{law:?}: unsaturated before, it integrated"
            );
            let (_, second) = velocity_step(&vp, &law, &P, eta_c, eta, &first, 1e-3);
            assert_eq!(
                integral(&second),
                integral(&first),
                "{law:?}: held while saturated"
            );
            // without the limit it integrates on
            let (_, free) = velocity_step(&params(), &law, &P, eta_c, eta, &st, 1e-3);
            let (_, free2) = velocity_step(&params(), &law, &P, eta_c, eta, &free, 1e-3);
            assert!(integral(&free2) > integral(&free), "{law:?}");
        }
    }
}
