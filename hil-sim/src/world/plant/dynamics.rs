//! The plants' derivatives: the `full` plant's tyres (regularised Coulomb forces on the
//! friction circle) and rigid body, and the `reduced` plant's Eq. 20.

use super::fast_math::{tanh_all, TANH_SATURATED};
use super::{Disturbance, PlantParams, PlantState};
use controller_core::math::Sign;
use controller_core::model;

/// What the `full` plant's derivative needs of its parameters, computed when they change
/// ([`super::Plant::set_params`]): per wheel its position, load and the reciprocals that turn its
/// divisions into products.
#[derive(Clone, Copy, Debug)]
pub struct FullConstants {
    pub(super) inv_m: f64,
    pub(super) inv_iz: f64,
    pub(super) r: f64,
    pub(super) inv_iw: f64,
    pub(super) mu_x: f64,
    pub(super) mu_y: f64,
    pub(super) mu_peak: f64,
    pub(super) inv_v_slip_x: f64,
    pub(super) inv_v_roll: f64,
    /// Wheel positions (x, y) from the COM, m.
    pub(super) pos: [(f64, f64); 4],
    pub(super) loads: [f64; 4],
    /// 1 / (v_slip_y N_i / N_mean): the lateral slip's scale per wheel, s/m.
    pub(super) inv_v_slip_y: [f64; 4],
    /// The farthest wheel from the COM, m.
    pub(super) reach: f64,
}

impl FullConstants {
    pub fn of(p: &PlantParams) -> Self {
        let v = &p.vehicle;
        let t = &p.tyre;
        let m = v.m as f64;
        let (n_front, n_rear) = v.normal_loads();
        let loads = [n_front, n_rear, n_front, n_rear].map(|n| n as f64);
        let n_mean = m * v.g as f64 / 4.0;
        let pos = v.wheel_positions().map(|q| (q[0] as f64, q[1] as f64));
        Self {
            inv_m: 1.0 / m,
            inv_iz: 1.0 / v.i as f64,
            r: v.r as f64,
            inv_iw: 1.0 / v.i_w as f64,
            mu_x: v.mu_x as f64,
            mu_y: v.mu_y as f64,
            mu_peak: t.mu_peak,
            inv_v_slip_x: 1.0 / t.v_slip_x_mps,
            inv_v_roll: 1.0 / t.v_roll_mps,
            pos,
            loads,
            inv_v_slip_y: loads.map(|n| n_mean / (t.v_slip_y_mps * n)),
            reach: pos
                .iter()
                .fold(0.0, |m: f64, (x, y)| m.max((x * x + y * y).sqrt())),
        }
    }
}

/// (fx, fy) scaled onto the friction circle of radius `limit`. Out of line and cold, so
/// that the compiler keeps the branch instead of computing the sqrt and the division for
/// every tyre (it did: a fifth of the derivative's time).
#[cold]
#[inline(never)]
pub(super) fn onto_circle(fx: f64, fy: f64, limit: f64, total_sq: f64) -> (f64, f64) {
    let k = limit / total_sq.sqrt();
    (fx * k, fy * k)
}

/// The `full` plant's tyres at a state: the tanh of each wheel's traction and side-force
/// arguments ([fl, rl, fr, rr] traction, then side force) and of its rolling resistance, what
/// the integrator builds the velocities' Jacobian from at a step's start.
#[derive(Clone, Copy, Debug)]
pub struct Tyres {
    pub(super) slip: [f64; 8],
    pub(super) roll: [f64; 4],
}

/// The state derivative of the `full` plant under wheel torques `tau` (N m), with `rot` the
/// (sin, cos) of the state's heading, and its tyres, whose slopes [`super::Plant::step`] takes
/// implicitly.
pub fn full_derivative(
    c: &FullConstants,
    s: &PlantState,
    rot: (f64, f64),
    tau: &[f64; 4],
    dist: &Disturbance,
) -> (PlantState, Tyres) {
    let r = c.r;
    // per wheel: the tanh arguments of traction and side force, and of rolling resistance
    let mut args = [0.0; 8];
    let mut roll = [0.0; 4];
    for i in 0..4 {
        let (xi, yi) = c.pos[i];
        let v_ix = s.vx - s.w * yi;
        let v_iy = s.vy + s.w * xi;
        args[i] = (r * s.omega[i] - v_ix) * c.inv_v_slip_x;
        args[4 + i] = v_iy * c.inv_v_slip_y[i];
        roll[i] = r * s.omega[i] * c.inv_v_roll;
    }
    let slip = tanh_all(args);
    // the rolling resistance is saturated whenever the wheel turns (past 0.19 m/s at the
    // rim): there tanh_all gives exactly +-1 (NaN is not past, and goes through tanh_all)
    let roll = if roll.iter().all(|x| x.abs() >= TANH_SATURATED) {
        roll.map(f64::signum)
    } else {
        tanh_all(roll)
    };
    let (mut fx_sum, mut fy_sum, mut mz) = (dist[0], dist[1], dist[2]);
    let mut omega_dot = [0.0; 4];
    for i in 0..4 {
        let (xi, yi) = c.pos[i];
        let n = c.loads[i];
        let (tx, ty, tr) = (slip[i], slip[4 + i], roll[i]);
        let limit = c.mu_peak * n;
        let mut fx = limit * tx;
        let mut fy = -c.mu_y * n * ty;
        // the friction circle, compared squared (|fx|, |fy| <= a few kN: the squares neither
        // overflow nor underflow to matter): the sqrt and the division only where it binds
        let total_sq = fx * fx + fy * fy;
        if total_sq > limit * limit {
            (fx, fy) = onto_circle(fx, fy, limit, total_sq);
        }
        let tau_roll = -c.mu_x * n * r * tr;
        omega_dot[i] = (tau[i] + tau_roll - r * fx) * c.inv_iw;
        fx_sum += fx;
        fy_sum += fy;
        mz += xi * fy - yi * fx;
    }
    let (sn, cs) = rot;
    let d = PlantState {
        x: s.vx * cs - s.vy * sn,
        y: s.vx * sn + s.vy * cs,
        theta: s.w,
        vx: fx_sum * c.inv_m + s.vy * s.w,
        vy: fy_sum * c.inv_m - s.vx * s.w,
        w: mz * c.inv_iz,
        omega: omega_dot,
        phi: s.omega,
    };
    (d, Tyres { slip, roll })
}

/// The state derivative of the `reduced` plant: Eq. 20 with the true parameters, the ICR
/// constraint imposed (v_y = d w) and the wheels rolling without slip.
pub fn reduced_derivative(
    p: &PlantParams,
    s: &PlantState,
    tau: &[f64; 4],
    dist: &Disturbance,
) -> PlantState {
    let v = &p.vehicle;
    let eta = nalgebra::Vector2::new(s.vx as f32, s.w as f32);
    // side forces from the wheel torques (Eq. 10); the wheel inertia is in model::eta_dot
    let r = v.r as f64;
    let f = nalgebra::Vector2::new(
        ((tau[0] + tau[1]) / r) as f32,
        ((tau[2] + tau[3]) / r) as f32,
    );
    let dist32 = dist.map(|x| x as f32);
    let sign = Sign::Boundary {
        width: p.reduced_sign_width_mps as f32,
    };
    let acc = model::eta_dot(v, &eta, &f, &dist32, sign);
    let d = v.d as f64;
    let (sn, cs) = s.theta.sin_cos();
    let (a_v, a_w) = (acc.x as f64, acc.y as f64);
    let omega = model::wheel_rates(v, &eta).map(|w| w as f64);
    let omega_dot = model::wheel_rates(v, &acc).map(|w| w as f64);
    PlantState {
        // Eq. 5
        x: s.vx * cs - d * s.w * sn,
        y: s.vx * sn + d * s.w * cs,
        theta: s.w,
        vx: a_v,
        vy: d * a_w,
        w: a_w,
        omega: omega_dot,
        phi: omega,
    }
}
