//! The simulated vehicle. `full`: a planar rigid body with four spinning wheels and tyre forces
//! (the default). `reduced`: the paper's Eq. 20 with the plant's true parameters.
//! Both integrate at a fixed step, in f64, with RK4; the full plant, where its wheels' spin is
//! too stiff for RK4 at that step, with ROS2, a Rosenbrock-W method that takes it implicitly.

use controller_core::math::Sign;
use controller_core::model;
use controller_core::VehicleParams;

/// Which plant model runs.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum PlantModel {
    Full,
    Reduced,
}

impl PlantModel {
    pub fn name(self) -> &'static str {
        match self {
            PlantModel::Full => "full",
            PlantModel::Reduced => "reduced",
        }
    }
}

/// Tyre model of the `full` plant. Every force is a regularised Coulomb force: it reaches its
/// Coulomb value once the sliding speed is well past the regularisation speed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TyreParams {
    /// Adhesion limit (radius of the friction circle) mu_peak: |F_tyre| <= mu_peak N.
    pub mu_peak: f64,
    /// Longitudinal slip speed (r w_wheel - v_contact) at which traction reaches tanh(1) of
    /// mu_peak N, m/s.
    pub v_slip_x_mps: f64,
    /// Lateral sliding speed at which a tyre with the mean load reaches tanh(1) of mu_y N, m/s.
    /// It scales with the load, so that all four tyres have the same lateral stiffness
    /// mu_y m g / (4 v_slip_y) at small sliding speeds (tyre stiffness grows much less than
    /// linearly with load); the ICR then settles near the geometric centre, as the paper's
    /// constraint assumes, and moves off it as the tyres saturate.
    pub v_slip_y_mps: f64,
    /// Wheel surface speed at which rolling resistance reaches tanh(1) of mu_x N, m/s.
    pub v_roll_mps: f64,
}

impl TyreParams {
    pub const DEFAULT: Self = Self {
        mu_peak: 0.9,
        v_slip_x_mps: 0.05,
        v_slip_y_mps: 0.1,
        v_roll_mps: 0.01,
    };
}

/// True parameters of the simulated vehicle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantParams {
    pub vehicle: VehicleParams,
    pub tyre: TyreParams,
    /// Smoothing of the Coulomb sign in the `reduced` plant, m/s (sgn itself would make the
    /// ODE chatter at every zero crossing of a wheel velocity).
    pub reduced_sign_width_mps: f64,
}

impl PlantParams {
    /// The plant is `(1 + p)` times the controller's nominal model in mass, yaw inertia and
    /// every friction coefficient (mu_x, mu_y, and the adhesion limit mu_peak).
    pub fn perturbed(nominal: &VehicleParams, tyre: &TyreParams, p: f64) -> Self {
        let k = (1.0 + p) as f32;
        Self {
            vehicle: VehicleParams {
                m: nominal.m * k,
                i: nominal.i * k,
                mu_x: nominal.mu_x * k,
                mu_y: nominal.mu_y * k,
                ..*nominal
            },
            tyre: TyreParams {
                mu_peak: tyre.mu_peak * (1.0 + p),
                ..*tyre
            },
            reduced_sign_width_mps: 1e-3,
        }
    }
}

/// The true state: COM pose, body velocities, wheel speeds and wheel angles.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct PlantState {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub vx: f64,
    /// Lateral velocity of the COM, m/s (the ICR constraint would make it d w).
    pub vy: f64,
    pub w: f64,
    /// Wheel angular speeds [fl, rl, fr, rr], rad/s.
    pub omega: [f64; 4],
    /// Wheel angles, rad.
    pub phi: [f64; 4],
}

/// External disturbance in the body frame at the COM: [F_x (N), F_y (N), M_z (N m)].
pub type Disturbance = [f64; 3];

const N: usize = 14;

fn pack(s: &PlantState) -> [f64; N] {
    let o = s.omega;
    let p = s.phi;
    [
        s.x, s.y, s.theta, s.vx, s.vy, s.w, o[0], o[1], o[2], o[3], p[0], p[1], p[2], p[3],
    ]
}

fn unpack(v: &[f64; N]) -> PlantState {
    PlantState {
        x: v[0],
        y: v[1],
        theta: v[2],
        vx: v[3],
        vy: v[4],
        w: v[5],
        omega: [v[6], v[7], v[8], v[9]],
        phi: [v[10], v[11], v[12], v[13]],
    }
}

/// tanh from one `exp`, 1 - 2 / (e^2x + 1): within 2 ulp of 1 of the true value over all of
/// f64 (NaN stays NaN), about half the cost of libm's `tanh`, and none past |x| = 19.1, where
/// the formula rounds to +-1 exactly (the rolling resistance's tanh(r omega / 0.01 m/s) is
/// there whenever the wheel turns). Its relative error near 0 is larger, but every force here
/// is mu N tanh(.), so what counts is the absolute error: under 5e-16 of mu N.
fn tanh(x: f64) -> f64 {
    if x.abs() > 19.1 {
        return x.signum();
    }
    1.0 - 2.0 / ((2.0 * x).exp() + 1.0)
}

/// What the `full` plant's derivative needs of its parameters, computed once per step: per
/// wheel its position, load and the reciprocals that turn its divisions into products.
#[derive(Clone, Copy, Debug)]
pub struct FullConstants {
    inv_m: f64,
    inv_iz: f64,
    r: f64,
    inv_iw: f64,
    mu_x: f64,
    mu_y: f64,
    mu_peak: f64,
    inv_v_slip_x: f64,
    inv_v_roll: f64,
    /// Wheel positions (x, y) from the COM, m.
    pos: [(f64, f64); 4],
    loads: [f64; 4],
    /// 1 / (v_slip_y N_i / N_mean): the lateral slip's scale per wheel, s/m.
    inv_v_slip_y: [f64; 4],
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
        }
    }
}

/// (fx, fy) scaled onto the friction circle of radius `limit`. Out of line and cold, so
/// that the compiler keeps the branch instead of computing the sqrt and the division for
/// every tyre (it did: a fifth of the derivative's time).
#[cold]
#[inline(never)]
fn onto_circle(fx: f64, fy: f64, limit: f64, total_sq: f64) -> (f64, f64) {
    let k = limit / total_sq.sqrt();
    (fx * k, fy * k)
}

/// The state derivative of the `full` plant under wheel torques `tau` (N m), and each wheel's
/// spin stiffness d(omega_dot_i)/d(omega_i), 1/s (negative: the tyre's longitudinal slope and
/// the rolling resistance's, the friction circle left out), which [`Plant::step`] treats
/// implicitly.
pub fn full_derivative(
    c: &FullConstants,
    s: &PlantState,
    tau: &[f64; 4],
    dist: &Disturbance,
) -> (PlantState, [f64; 4]) {
    let r = c.r;
    let (mut fx_sum, mut fy_sum, mut mz) = (dist[0], dist[1], dist[2]);
    let mut omega_dot = [0.0; 4];
    let mut spin = [0.0; 4];
    for i in 0..4 {
        let (xi, yi) = c.pos[i];
        let n = c.loads[i];
        let v_ix = s.vx - s.w * yi;
        let v_iy = s.vy + s.w * xi;
        let slip = r * s.omega[i] - v_ix;
        let tx = tanh(slip * c.inv_v_slip_x);
        let limit = c.mu_peak * n;
        let mut fx = limit * tx;
        let mut fy = -c.mu_y * n * tanh(v_iy * c.inv_v_slip_y[i]);
        // the friction circle, compared squared (|fx|, |fy| <= a few kN: the squares neither
        // overflow nor underflow to matter): the sqrt and the division only where it binds
        let total_sq = fx * fx + fy * fy;
        if total_sq > limit * limit {
            (fx, fy) = onto_circle(fx, fy, limit, total_sq);
        }
        let tr = tanh(r * s.omega[i] * c.inv_v_roll);
        let tau_roll = -c.mu_x * n * r * tr;
        omega_dot[i] = (tau[i] + tau_roll - r * fx) * c.inv_iw;
        // d/d(omega) of -r fx and of tau_roll, over i_w (tanh' = 1 - tanh^2)
        spin[i] = -(r * r * c.inv_iw)
            * n
            * (c.mu_peak * (1.0 - tx * tx) * c.inv_v_slip_x
                + c.mu_x * (1.0 - tr * tr) * c.inv_v_roll);
        fx_sum += fx;
        fy_sum += fy;
        mz += xi * fy - yi * fx;
    }
    let (sn, cs) = s.theta.sin_cos();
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
    (d, spin)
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

/// A plant: its model, true parameters and state.
#[derive(Clone, Debug)]
pub struct Plant {
    pub model: PlantModel,
    pub params: PlantParams,
    pub state: PlantState,
}

impl Plant {
    /// A plant at rest at pose (x, y, theta).
    pub fn new(model: PlantModel, params: PlantParams, x: f64, y: f64, theta: f64) -> Self {
        Self {
            model,
            params,
            state: PlantState {
                x,
                y,
                theta,
                ..Default::default()
            },
        }
    }

    /// One step of `h` seconds with the wheel torques and disturbance held. The `full` plant:
    /// RK4 where it is stable, ROS2 where the wheels' spin is too stiff for it at this step
    /// ([`RK4_STIFFNESS_LIMIT`]); the `reduced` plant: RK4.
    pub fn step(&mut self, tau: &[f64; 4], dist: &Disturbance, h: f64) {
        match self.model {
            PlantModel::Full => self.full_step(tau, dist, h, |hj| hj > RK4_STIFFNESS_LIMIT),
            PlantModel::Reduced => {
                let params = self.params;
                let f = |s: &PlantState| pack(&reduced_derivative(&params, s, tau, dist));
                let k1 = f(&self.state);
                self.rk4(k1, f, h);
                // the constraint holds exactly, and the wheels roll without slip
                let next = &mut self.state;
                next.vy = self.params.vehicle.d as f64 * next.w;
                let eta = nalgebra::Vector2::new(next.vx as f32, next.w as f32);
                next.omega = model::wheel_rates(&self.params.vehicle, &eta).map(|w| w as f64);
            }
        }
    }

    /// One step of the `full` plant: ROS2 where `use_ros2` says so of the step's largest
    /// h |d(omega_dot)/d(omega)|, else RK4.
    fn full_step(
        &mut self,
        tau: &[f64; 4],
        dist: &Disturbance,
        h: f64,
        use_ros2: impl Fn(f64) -> bool,
    ) {
        let c = FullConstants::of(&self.params);
        let (f0, spin) = full_derivative(&c, &self.state, tau, dist);
        let stiffest = spin.iter().fold(0.0, |m: f64, j| m.max(-j));
        let f = |s: &PlantState| pack(&full_derivative(&c, s, tau, dist).0);
        if use_ros2(stiffest * h) {
            self.ros2(pack(&f0), spin, f, h);
        } else {
            self.rk4(pack(&f0), f, h);
        }
    }

    /// ROS2 (Verwer, Spee, Blom and Hundsdorfer, SIAM J. Sci. Comput. 20, 1999), a 2-stage
    /// Rosenbrock-W method, from `f0` = f(y), with W = I - gamma h J and J the wheels' spin
    /// stiffness `spin` alone (diagonal):
    ///   W k1 = f(y),  W k2 = f(y + h k1) - 2 k1,  y+ = y + h (3/2 k1 + 1/2 k2),
    /// gamma = 1 + 1/sqrt(2). A W-method is second order whatever J is; with J on the stiff
    /// part it is L-stable there. What J leaves out (the body's share of the slip mode,
    /// 4 i_w / (m r^2) = 7 % of it, and the friction circle) keeps |R| under 0.06 for any
    /// step (the amplification of y' = (1 + e) J y with e = 0.07). Less accurate than RK4 at
    /// the same step (its error constant is large here), so it takes over only where RK4
    /// would not be stable.
    fn ros2(&mut self, f0: [f64; N], spin: [f64; 4], f: impl Fn(&PlantState) -> [f64; N], h: f64) {
        const GAMMA: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;
        let y0 = pack(&self.state);
        // W^-1 is 1 but on the four wheel speeds (pack's 6..10)
        let mut w_inv = [1.0; N];
        for (w, j) in w_inv[6..10].iter_mut().zip(spin) {
            *w = 1.0 / (1.0 - GAMMA * h * j);
        }
        let k1: [f64; N] = std::array::from_fn(|i| w_inv[i] * f0[i]);
        let mut y1 = y0;
        for (yi, ki) in y1.iter_mut().zip(&k1) {
            *yi += h * ki;
        }
        let f1 = f(&unpack(&y1));
        let mut y = y0;
        for i in 0..N {
            let k2 = w_inv[i] * (f1[i] - 2.0 * k1[i]);
            y[i] += h * (1.5 * k1[i] + 0.5 * k2);
        }
        self.state = unpack(&y);
    }

    /// One RK4 step from `k1` = f(y).
    fn rk4(&mut self, k1: [f64; N], f: impl Fn(&PlantState) -> [f64; N], h: f64) {
        let y0 = pack(&self.state);
        let at = |k: &[f64; N], c: f64| -> PlantState {
            let mut y = y0;
            for (yi, ki) in y.iter_mut().zip(k) {
                *yi += c * ki;
            }
            unpack(&y)
        };
        let k2 = f(&at(&k1, h / 2.0));
        let k3 = f(&at(&k2, h / 2.0));
        let k4 = f(&at(&k3, h));
        let mut y = y0;
        for i in 0..N {
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        self.state = unpack(&y);
    }
}

/// Largest h |d(omega_dot)/d(omega)| of a step that RK4 takes: its stability interval on the
/// negative real axis ends at 2.785, and what the spin stiffness leaves out of the slip mode
/// (the body's share, up to 7 %) must fit under it. The stiff part is the tyre's longitudinal
/// slope against the wheel inertia, r^2 mu_peak N / (v_slip_x i_w): 2,600 1/s on the paper's
/// robot, 20,000 on its front tyres at p = 1.5 (h |J| = 2.0 at the default 100 us: RK4), 33,000
/// there with a 0.03 m/s tyre and 260,000 at p = 10 (ROS2), both of which a sweep reaches.
pub const RK4_STIFFNESS_LIMIT: f64 = 2.5;

#[cfg(test)]
mod tests {
    use super::*;

    fn params(p: f64) -> PlantParams {
        PlantParams::perturbed(&VehicleParams::PAPER, &TyreParams::DEFAULT, p)
    }

    #[test]
    fn the_one_exp_tanh_is_within_a_few_ulp_of_libm_in_absolute_terms() {
        let mut worst: f64 = 0.0;
        for k in -40_000..=40_000 {
            let x = k as f64 * 1e-3;
            worst = worst.max((tanh(x) - x.tanh()).abs());
        }
        assert!(worst < 5e-16, "worst absolute error {worst}");
        assert_eq!([tanh(1e3), tanh(-1e3), tanh(0.0)], [1.0, -1.0, 0.0]);
        // the shortcut past 19.1 gives what the formula gives
        for x in [19.1000001, 19.5, 25.0, 400.0] {
            let formula = |x: f64| 1.0 - 2.0 / ((2.0 * x).exp() + 1.0);
            assert_eq!((tanh(x), tanh(-x)), (formula(x), formula(-x)), "{x}");
        }
        assert!(tanh(f64::NAN).is_nan());
    }

    /// `steps` steps over 0.2 s from rest: full torque (a hard turn) for 0.1 s, then a little.
    fn hard_start(p: PlantParams, ros2: bool, steps: u32) -> PlantState {
        let mut plant = Plant::new(PlantModel::Full, p, 0.0, 0.0, 0.0);
        let h = 0.2 / steps as f64;
        for k in 0..steps {
            let tau = if k < steps / 2 {
                [150.0, 150.0, 60.0, 60.0]
            } else {
                [20.0; 4]
            };
            plant.full_step(&tau, &[0.0; 3], h, |_| ros2);
        }
        plant.state
    }

    fn worst_difference(a: &PlantState, b: &PlantState) -> f64 {
        pack(a)
            .iter()
            .zip(pack(b))
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn ros2_converges_to_rk4s_fine_solution_at_second_order() {
        // p = 1.5 on a stiff tyre: the slip mode is 33,000 1/s
        let mut p = params(1.5);
        p.tyre.v_slip_x_mps = 0.03;
        let truth = hard_start(p, false, 200_000);
        let e = [2_000, 20_000, 200_000].map(|n| worst_difference(&hard_start(p, true, n), &truth));
        // worst state error (rad/s of a wheel): 0.18 at 100 us, 0.009 at 10 us, 1.6e-4 at 1 us
        assert!(e[2] < 1e-3, "{e:?}");
        assert!(e[1] / e[2] > 30.0 && e[0] / e[1] > 10.0, "{e:?}");
    }

    #[test]
    fn at_p_10_ros2_at_the_default_step_stays_near_the_fine_solution_where_rk4_does_not() {
        // the slip mode is 260,000 1/s: RK4 at 100 us is far outside its stability region
        let p = params(10.0);
        let truth = hard_start(p, false, 400_000);
        let ros2 = worst_difference(&hard_start(p, true, 2_000), &truth);
        let rk4 = worst_difference(&hard_start(p, false, 2_000), &truth);
        assert!(ros2 < 0.1 * rk4.min(1e9), "ROS2 {ros2} RK4 {rk4}");
    }

    #[test]
    fn perturbation_scales_mass_inertia_and_friction_only() {
        let q = params(0.875);
        assert!((q.vehicle.m - 281.25).abs() < 1e-3 && (q.vehicle.i - 56.25).abs() < 1e-3);
        assert!((q.vehicle.mu_y - 1.125).abs() < 1e-5 && (q.tyre.mu_peak - 1.6875).abs() < 1e-9);
        assert_eq!(q.vehicle.r, 0.2);
        assert_eq!(q.vehicle.c, 0.45);
    }

    #[test]
    fn at_rest_without_torque_the_full_plant_stays_at_rest() {
        let plant = Plant::new(PlantModel::Full, params(0.0), 1.0, 2.0, 0.3);
        let (d, _) = full_derivative(
            &FullConstants::of(&plant.params),
            &plant.state,
            &[0.0; 4],
            &[0.0; 3],
        );
        let d = pack(&d);
        assert!(d.iter().all(|x| x.abs() < 1e-12), "{d:?}");
    }

    #[test]
    fn equal_torques_drive_the_full_plant_straight_ahead() {
        let mut plant = Plant::new(PlantModel::Full, params(0.0), 0.0, 0.0, 0.0);
        for _ in 0..20_000 {
            plant.step(&[2.0; 4], &[0.0; 3], 1e-4);
        }
        let s = plant.state;
        // 8 N m over r = 0.2 m is 40 N; rolling resistance mu_x m g = 4.4 N: it speeds up
        assert!(s.vx > 0.3, "{s:?}");
        assert!(s.y.abs() < 1e-9 && s.theta.abs() < 1e-9 && s.vy.abs() < 1e-9);
        // the wheels roll: surface speed close to the ground speed
        assert!((0.2 * s.omega[0] - s.vx).abs() < 0.02, "{s:?}");
    }

    #[test]
    fn opposite_torques_turn_the_full_plant_on_the_spot_with_skidding() {
        let mut plant = Plant::new(PlantModel::Full, params(0.0), 0.0, 0.0, 0.0);
        for _ in 0..5_000 {
            plant.step(&[-40.0, -40.0, 40.0, 40.0], &[0.0; 3], 1e-4);
        }
        let s = plant.state;
        assert!(s.w > 0.5 && s.theta > 0.2, "turns left: {s:?}");
        // the COM wanders a little (it is off the geometric centre) but the robot turns in place
        assert!(s.x.hypot(s.y) < 0.1 * s.theta, "on the spot: {s:?}");
        assert!(
            s.vy.abs() > 1e-3,
            "the ICR is not imposed: the COM slides sideways"
        );
    }
}
