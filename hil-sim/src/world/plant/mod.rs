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

/// One field of the plant's state as the outputs spell it: its name in [`PlantState`] (a
/// wheel's with its place), its unit, and its value.
#[derive(Clone, Copy, Debug)]
pub struct StateField {
    /// Its name with its unit: log.csv's column of the true state, and what the divergence
    /// check names (`vx_mps`).
    pub column: &'static str,
    /// log.csv's column of what the controller received of it (`meas_vx_mps`).
    pub measured: &'static str,
    /// Its value in a state.
    pub get: fn(&PlantState) -> f64,
}

/// A field of [`PlantState`] with its unit's suffix, or a wheel's element of one.
macro_rules! field {
    ($f:ident, $unit:literal) => {
        StateField {
            column: concat!(stringify!($f), "_", $unit),
            measured: concat!("meas_", stringify!($f), "_", $unit),
            get: |s| s.$f,
        }
    };
    ($f:ident [$i:literal] $wheel:literal, $unit:literal) => {
        StateField {
            column: concat!(stringify!($f), "_", $wheel, "_", $unit),
            measured: concat!("meas_", stringify!($f), "_", $wheel, "_", $unit),
            get: |s| s.$f[$i],
        }
    };
}

/// The plant state's fields the outputs show, in [`PlantState`]'s order: the one list that
/// log.csv's state columns and the divergence check take their names and units from.
pub const STATE_FIELDS: [StateField; 10] = [
    field!(x, "m"),
    field!(y, "m"),
    field!(theta, "rad"),
    field!(vx, "mps"),
    field!(vy, "mps"),
    field!(w, "radps"),
    field!(omega[0] "fl", "radps"),
    field!(omega[1] "rl", "radps"),
    field!(omega[2] "fr", "radps"),
    field!(omega[3] "rr", "radps"),
];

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
mod tests;
