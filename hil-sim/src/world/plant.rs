//! The simulated vehicle. `full`: a planar rigid body with four spinning wheels and tyre forces
//! (the default). `reduced`: the paper's Eq. 20 with the plant's true parameters.
//! Both integrate with RK4 at a fixed step, in f64.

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

/// The state derivative of the `full` plant under wheel torques `tau` (N m).
pub fn full_derivative(
    p: &PlantParams,
    s: &PlantState,
    tau: &[f64; 4],
    dist: &Disturbance,
) -> PlantState {
    let v = &p.vehicle;
    let t = &p.tyre;
    let (m, iz, r, i_w) = (v.m as f64, v.i as f64, v.r as f64, v.i_w as f64);
    let (mu_x, mu_y) = (v.mu_x as f64, v.mu_y as f64);
    let (n_front, n_rear) = v.normal_loads();
    let loads = [n_front, n_rear, n_front, n_rear].map(|n| n as f64);
    let n_mean = m * v.g as f64 / 4.0;
    let pos = v.wheel_positions();
    let (mut fx_sum, mut fy_sum, mut mz) = (dist[0], dist[1], dist[2]);
    let mut omega_dot = [0.0; 4];
    for i in 0..4 {
        let (xi, yi) = (pos[i][0] as f64, pos[i][1] as f64);
        let n = loads[i];
        let v_ix = s.vx - s.w * yi;
        let v_iy = s.vy + s.w * xi;
        let slip = r * s.omega[i] - v_ix;
        let mut fx = t.mu_peak * n * (slip / t.v_slip_x_mps).tanh();
        let mut fy = -mu_y * n * (v_iy / (t.v_slip_y_mps * n / n_mean)).tanh();
        let total = fx.hypot(fy);
        let limit = t.mu_peak * n;
        if total > limit {
            fx *= limit / total;
            fy *= limit / total;
        }
        let tau_roll = -mu_x * n * r * (r * s.omega[i] / t.v_roll_mps).tanh();
        omega_dot[i] = (tau[i] + tau_roll - r * fx) / i_w;
        fx_sum += fx;
        fy_sum += fy;
        mz += xi * fy - yi * fx;
    }
    let (sn, cs) = s.theta.sin_cos();
    PlantState {
        x: s.vx * cs - s.vy * sn,
        y: s.vx * sn + s.vy * cs,
        theta: s.w,
        vx: fx_sum / m + s.vy * s.w,
        vy: fy_sum / m - s.vx * s.w,
        w: mz / iz,
        omega: omega_dot,
        phi: s.omega,
    }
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

    fn derivative(&self, s: &PlantState, tau: &[f64; 4], dist: &Disturbance) -> [f64; N] {
        pack(&match self.model {
            PlantModel::Full => full_derivative(&self.params, s, tau, dist),
            PlantModel::Reduced => reduced_derivative(&self.params, s, tau, dist),
        })
    }

    /// One RK4 step of `h` seconds with the wheel torques and disturbance held.
    pub fn step(&mut self, tau: &[f64; 4], dist: &Disturbance, h: f64) {
        let y0 = pack(&self.state);
        let at = |k: &[f64; N], c: f64| -> PlantState {
            let mut y = y0;
            for (yi, ki) in y.iter_mut().zip(k) {
                *yi += c * ki;
            }
            unpack(&y)
        };
        let k1 = self.derivative(&self.state, tau, dist);
        let k2 = self.derivative(&at(&k1, h / 2.0), tau, dist);
        let k3 = self.derivative(&at(&k2, h / 2.0), tau, dist);
        let k4 = self.derivative(&at(&k3, h), tau, dist);
        let mut y = y0;
        for i in 0..N {
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        let mut next = unpack(&y);
        if self.model == PlantModel::Reduced {
            // the constraint holds exactly, and the wheels roll without slip
            next.vy = self.params.vehicle.d as f64 * next.w;
            let eta = nalgebra::Vector2::new(next.vx as f32, next.w as f32);
            next.omega = model::wheel_rates(&self.params.vehicle, &eta).map(|w| w as f64);
        }
        self.state = next;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(p: f64) -> PlantParams {
        PlantParams::perturbed(&VehicleParams::PAPER, &TyreParams::DEFAULT, p)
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
        let d = plant.derivative(&plant.state, &[0.0; 4], &[0.0; 3]);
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
