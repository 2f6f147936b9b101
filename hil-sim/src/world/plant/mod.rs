//! The simulated vehicle. `full`: a planar rigid body with four spinning wheels and tyre forces
//! (the default). `reduced`: the paper's Eq. 20 with the plant's true parameters.
//! Both integrate in f64 under the drives' torque response, taken at each stage's time. The
//! full plant: ROS34PW2, a Rosenbrock-W method that takes the tyres' stiff modes implicitly,
//! at the scenario's step unless its embedded error estimate halves it; the reduced plant:
//! RK4 at 100 us.
//!
//! By concern: this module holds the parameters, the state and its packing, and [`Plant`];
//! `dynamics` the tyres and both derivatives, `fast_math` the branch-free tanh and the turned
//! heading, `ros34pw2` the full plant's integrator.

mod dynamics;
mod fast_math;
mod ros34pw2;

pub use dynamics::{full_derivative, reduced_derivative, FullConstants, Tyres};
pub use ros34pw2::{stage_times, HALVING_TOLERANCE_MPS};

use controller_core::model;
use controller_core::VehicleParams;
use ros34pw2::{ros34pw2_halving, Forcing, MAX_HALVINGS};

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

impl PlantState {
    /// The COG of a vehicle whose COM is `d` (m) ahead of it: [x, y], m.
    pub fn cog(&self, d: f64) -> [f64; 2] {
        [self.x - d * self.theta.cos(), self.y - d * self.theta.sin()]
    }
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

/// A plant: its model, true parameters and state.
#[derive(Clone, Debug)]
pub struct Plant {
    pub model: PlantModel,
    params: PlantParams,
    /// What the `full` plant's derivative needs of `params`, computed when they change (its
    /// divisions and square roots, every step, were a sixth of the steps' own work).
    constants: FullConstants,
    pub state: PlantState,
}

impl Plant {
    /// A plant at rest at pose (x, y, theta).
    pub fn new(model: PlantModel, params: PlantParams, x: f64, y: f64, theta: f64) -> Self {
        Self {
            model,
            params,
            constants: FullConstants::of(&params),
            state: PlantState {
                x,
                y,
                theta,
                ..Default::default()
            },
        }
    }

    /// The true parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// New true parameters (the friction patch's, from one period to the next).
    pub fn set_params(&mut self, params: PlantParams) {
        if params != self.params {
            self.params = params;
            self.constants = FullConstants::of(&params);
        }
    }

    /// One step of `h` seconds under the disturbance `dist` and the wheel torques
    /// `tau(t, omega)` (N m) at `t` seconds into the step and wheel speeds `omega` (the drives'
    /// response to their held set points). The `full` plant: one ROS34PW2 step, halved where
    /// its error estimate asks; the `reduced` plant: RK4 in substeps of at most
    /// [`REDUCED_MAX_STEP_S`].
    pub fn step(&mut self, tau: impl Fn(f64, &[f64; 4]) -> [f64; 4], dist: &Disturbance, h: f64) {
        match self.model {
            PlantModel::Full => self.full_step(&tau, dist, h),
            PlantModel::Reduced => {
                let params = self.params;
                let n = (h / REDUCED_MAX_STEP_S).ceil().max(1.0);
                let hs = h / n;
                for i in 0..n as u32 {
                    let t0 = i as f64 * hs;
                    let f = |t: f64, s: &PlantState| {
                        pack(&reduced_derivative(
                            &params,
                            s,
                            &tau(t0 + t, &s.omega),
                            dist,
                        ))
                    };
                    self.rk4(f, hs);
                    // the constraint holds exactly, and the wheels roll without slip
                    let next = &mut self.state;
                    next.vy = params.vehicle.d as f64 * next.w;
                    let eta = nalgebra::Vector2::new(next.vx as f32, next.w as f32);
                    next.omega = model::wheel_rates(&params.vehicle, &eta).map(|w| w as f64);
                }
            }
        }
    }

    /// One step of the `full` plant: ROS34PW2 ([`ros34pw2`]), halved where it asks.
    fn full_step(&mut self, tau: &impl Fn(f64, &[f64; 4]) -> [f64; 4], dist: &Disturbance, h: f64) {
        let forcing = Forcing {
            c: &self.constants,
            tau,
            dist,
        };
        self.state = ros34pw2_halving(&forcing, &self.state, h, MAX_HALVINGS);
    }

    /// One RK4 step of `f(t, y)`, `t` in seconds into the step.
    fn rk4(&mut self, f: impl Fn(f64, &PlantState) -> [f64; N], h: f64) {
        let y0 = pack(&self.state);
        let at = |k: &[f64; N], c: f64| -> PlantState {
            let mut y = y0;
            for (yi, ki) in y.iter_mut().zip(k) {
                *yi += c * ki;
            }
            unpack(&y)
        };
        let k1 = f(0.0, &self.state);
        let k2 = f(h / 2.0, &at(&k1, h / 2.0));
        let k3 = f(h / 2.0, &at(&k2, h / 2.0));
        let k4 = f(h, &at(&k3, h));
        let mut y = y0;
        for i in 0..N {
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        self.state = unpack(&y);
    }
}

/// Longest RK4 substep of the `reduced` plant, s: its Coulomb sign, smoothed over 1 mm/s,
/// is a slope of about 6,000 1/s (mu g / width), which RK4 (stable to h |z| = 2.785) takes
/// with margin at 100 us.
pub const REDUCED_MAX_STEP_S: f64 = 1e-4;

#[cfg(test)]
mod tests {
    use super::*;
    use fast_math::{tanh_all, turned, TANH_SATURATED};

    fn params(p: f64) -> PlantParams {
        PlantParams::perturbed(&VehicleParams::PAPER, &TyreParams::DEFAULT, p)
    }

    #[test]
    fn the_pade_tanh_is_within_a_few_ulp_of_libm() {
        let tanh = |x: f64| tanh_all([x])[0];
        let mut worst: f64 = 0.0;
        for k in -40_000..=40_000 {
            let x = k as f64 * 1e-3;
            worst = worst.max((tanh(x) - x.tanh()).abs());
        }
        assert!(worst < 5e-16, "worst absolute error {worst}");
        assert_eq!([tanh(1e3), tanh(-1e3), tanh(0.0)], [1.0, -1.0, 0.0]);
        // from TANH_SATURATED on exactly what the formula gives there: +-1 (what
        // full_derivative takes for a turning wheel's rolling resistance without tanh_all)
        for x in [TANH_SATURATED, 19.1000001, 19.5, 25.0, 400.0, f64::INFINITY] {
            assert_eq!((tanh(x), tanh(-x)), (1.0, -1.0), "{x}");
        }
        assert!(tanh(f64::NAN).is_nan());
        // relative near 0, where a slip of a few um/s is a force of a few mN: in ulp of libm's
        let mut worst_ulp: f64 = 0.0;
        for k in 1..=17_000 {
            let x = k as f64 * 1e-5 + 1e-9;
            for x in [x, -x, x * 1e-6] {
                let (mine, libm) = (tanh(x), x.tanh());
                worst_ulp = worst_ulp.max((mine - libm).abs() / (libm.abs() * f64::EPSILON));
            }
        }
        assert!(worst_ulp <= 4.0, "{worst_ulp} ulp");
    }

    #[test]
    fn a_turned_heading_is_sin_cos_of_the_sum() {
        for theta_0 in [0.0, 0.7, -2.9, 63.0, 1e4] {
            for delta in [0.0, 1e-9, -3e-4, 0.0125, -0.0199, 0.02, 0.5] {
                let (s, c) = turned(theta_0, f64::sin_cos(theta_0), delta);
                let (s_ref, c_ref) = (theta_0 + delta).sin_cos();
                // a few ulp, and what rounding theta_0 + delta itself loses at 1e4 rad
                let tol = 4.0 * f64::EPSILON * (1.0 + theta_0.abs() / 8.0);
                assert!(
                    (s - s_ref).abs() < tol && (c - c_ref).abs() < tol,
                    "{theta_0} {delta}: {s} {c} against {s_ref} {c_ref}"
                );
            }
        }
    }

    /// The torques of `hard_start` at `t` s: full torque (a hard turn) for 0.1 s, then a
    /// little, through the drives' 1 ms lag from rest.
    fn hard_torque(t: f64) -> [f64; 4] {
        let lag = |t: f64| 1.0 - (-t / 1e-3).exp();
        let a = [150.0, 150.0, 60.0, 60.0];
        if t < 0.1 {
            a.map(|x| x * lag(t))
        } else {
            a.map(|x| 20.0 + (x * lag(0.1) - 20.0) * (1.0 - lag(t - 0.1)))
        }
    }

    /// How [`hard_start`] integrates: RK4, or ROS34PW2 with up to this many halvings.
    #[derive(Clone, Copy)]
    enum Method {
        Rk4,
        Ros34pw2 { halvings: u32 },
    }
    const ROS: Method = Method::Ros34pw2 {
        halvings: MAX_HALVINGS,
    };

    /// `steps` steps over 0.2 s from rest under [`hard_torque`].
    fn hard_start(p: PlantParams, method: Method, steps: u32) -> PlantState {
        let c = FullConstants::of(&p);
        let mut plant = Plant::new(PlantModel::Full, p, 0.0, 0.0, 0.0);
        let h = 0.2 / steps as f64;
        for k in 0..steps {
            let t0 = k as f64 * h;
            let tau = |t: f64, _: &[f64; 4]| hard_torque(t0 + t);
            let s = plant.state;
            match method {
                Method::Ros34pw2 { halvings } => {
                    let forcing = Forcing {
                        c: &c,
                        tau: &tau,
                        dist: &[0.0; 3],
                    };
                    plant.state = ros34pw2_halving(&forcing, &s, h, halvings);
                }
                Method::Rk4 => {
                    let f = |t: f64, s: &PlantState| {
                        let rot = s.theta.sin_cos();
                        pack(&full_derivative(&c, s, rot, &tau(t, &s.omega), &[0.0; 3]).0)
                    };
                    plant.rk4(f, h);
                }
            }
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
    fn ros34pw2_converges_to_rk4s_fine_solution_at_third_order() {
        // p = 1.5 on a stiff tyre: the slip mode is 33,000 1/s
        let mut p = params(1.5);
        p.tyre.v_slip_x_mps = 0.03;
        let truth = hard_start(p, Method::Rk4, 200_000);
        let e = [200, 2_000, 20_000].map(|n| worst_difference(&hard_start(p, ROS, n), &truth));
        // worst state error (rad/s of a wheel): 5.3e-5 at 1 ms, 1.7e-7 at 100 us, 2.4e-10 at
        // 10 us (third order: 1,000 per decade, the coarse step short of it)
        assert!(e[0] < 1e-3 && e[2] < 1e-5, "{e:?}");
        assert!(e[1] / e[2] > 300.0, "{e:?}");
    }

    #[test]
    fn at_p_10_ros34pw2_at_1_ms_stays_near_the_fine_solution() {
        // the slip mode is 260,000 1/s: RK4 at 1 ms is far outside its stability region; the
        // linearly implicit step, whose J holds the body's sliding as well as the wheels' spin,
        // is not (a J of the spin alone set the wheels spinning at +-30 rad/s here, unless the
        // step was halved)
        let p = params(10.0);
        let truth = hard_start(p, Method::Rk4, 400_000);
        let worst = |m| worst_difference(&hard_start(p, m, 200), &truth);
        let (ros, rk4) = (worst(ROS), worst(Method::Rk4));
        // rad/s of a wheel: 2e-6 against 48
        assert!(ros < 1e-4 && rk4 > 10.0, "{ros} {rk4}");
    }

    #[test]
    fn where_the_wheels_spin_past_the_tyres_peak_the_halvings_catch_the_steps_j_misses() {
        // p = 0: 150 N m at the wheel against some 33 N m of grip: the tyres leave their
        // linear range within a step, which the J from the step's start does not see; the
        // embedded estimate flags those steps
        let p = params(0.0);
        let truth = hard_start(p, Method::Rk4, 400_000);
        let worst = |m| worst_difference(&hard_start(p, m, 200), &truth);
        let (ros, single) = (worst(ROS), worst(Method::Ros34pw2 { halvings: 0 }));
        // rad/s of a wheel: 0.0048 (0.5 mm/s at its rim) against 0.033
        assert!(ros < 0.01 && single > 4.0 * ros, "{ros} {single}");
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
            &FullConstants::of(plant.params()),
            &plant.state,
            plant.state.theta.sin_cos(),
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
            plant.step(|_, _| [2.0; 4], &[0.0; 3], 1e-4);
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
            plant.step(|_, _| [-40.0, -40.0, 40.0, 40.0], &[0.0; 3], 1e-4);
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
