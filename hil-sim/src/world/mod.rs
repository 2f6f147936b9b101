//! The simulated world: the plant (`plant/`), each wheel's drive physics (`drive.rs`), the
//! external push and the friction patch. [`integrate`] advances it one control period;
//! [`divergence`] tells a state past its physical bounds.

pub mod drive;
pub mod plant;

use controller_core::VehicleParams;
use drive::{Drive, DriveParams};
use plant::{Plant, PlantModel, PlantParams, PlantState, TyreParams, STATE_FIELDS};
use serde::{Deserialize, Serialize};

/// An angle (rad) wrapped into [-pi, pi), in f64: the plant's heading is continuous, and
/// wrapped before it becomes an f32 it keeps its precision after any number of turns.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    (a + PI).rem_euclid(TAU) - PI
}

/// A constant external force and moment on the body (body frame, at the COM) between
/// `start_s` and `end_s`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceSection {
    pub force_x_n: f64,
    pub force_y_n: f64,
    pub moment_nm: f64,
    pub start_s: f64,
    pub end_s: f64,
}

impl DisturbanceSection {
    /// Whether a force or moment acts over a window that is not empty.
    pub fn is_set(&self) -> bool {
        self.end_s > self.start_s
            && [self.force_x_n, self.force_y_n, self.moment_nm]
                .iter()
                .any(|f| *f != 0.0)
    }
}

/// A patch of ground, [x_min, x_max] x [y_min, y_max] in m, where every friction coefficient
/// (mu_x, mu_y, mu_peak) is `mu_scale` times the plant's while the COM is on it. An empty
/// rectangle is no patch.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Patch {
    pub x_min_m: f64,
    pub x_max_m: f64,
    pub y_min_m: f64,
    pub y_max_m: f64,
    pub mu_scale: f64,
}

impl Patch {
    /// Whether the COM at (x, y) is on the patch.
    pub fn on(&self, x: f64, y: f64) -> bool {
        (self.x_min_m..=self.x_max_m).contains(&x)
            && (self.y_min_m..=self.y_max_m).contains(&y)
            && self.x_max_m > self.x_min_m
            && self.y_max_m > self.y_min_m
    }
}

/// What the world is made of in one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Physics {
    /// The controller's nominal vehicle; the plant is this, perturbed.
    pub vehicle: VehicleParams,
    pub tyre: TyreParams,
    /// Mass, yaw inertia and friction are (1 + perturbation) times the nominal.
    pub perturbation: f64,
    pub model: PlantModel,
    pub drive: DriveParams,
    pub disturbance: DisturbanceSection,
    pub patch: Option<Patch>,
    /// Plant integration steps per control period.
    pub steps_per_tick: u32,
    /// One plant step, s: the control period over `steps_per_tick`.
    pub h_s: f64,
    /// The drives' lag over a plant step of `h_s`.
    pub lag: DriveLag,
}

/// The drives' lag e^(-t / T) at the times a whole plant step of `h` asks the torques at
/// (its stages) and at its end: computed once a run (a halved step's other times get their
/// own).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveLag {
    time_constant_s: f64,
    stages: [(f64, f64); 4],
    end: f64,
}

impl DriveLag {
    pub fn new(drive: &DriveParams, h: f64) -> Self {
        let time_constant_s = drive.time_constant_s;
        Self {
            time_constant_s,
            stages: plant::stage_times(h).map(|t| (t, decay(time_constant_s, t))),
            end: decay(time_constant_s, h),
        }
    }

    /// e^(-t / T) at `t` s into a step: from the table at a whole step's times.
    fn at(&self, t: f64) -> f64 {
        self.stages
            .iter()
            .find(|(at, _)| *at == t)
            .map_or_else(|| decay(self.time_constant_s, t), |(_, d)| *d)
    }
}

/// A first-order lag's e^(-t / T).
fn decay(time_constant_s: f64, t: f64) -> f64 {
    (-t / time_constant_s).exp()
}

/// The plant left its physical bounds: the run ends, and its log up to then is kept.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Divergence {
    /// Tracking time of the last logged row, s (null before tracking started).
    pub t_s: Option<f64>,
    /// Which state and its value.
    pub what: String,
}

/// Fastest COM speed a plant state may have, m/s: four times the controller's 5 m/s input
/// bound, which no robot of the keys' ranges reaches on its motors.
pub const DIVERGED_MPS: f64 = 20.0;
/// Fastest yaw rate, rad/s (the controller's bound is 10).
pub const DIVERGED_RADPS: f64 = 50.0;
/// Fastest wheel, as a multiple of the motor's no-load speed (which only the ground can
/// exceed, never by this much).
pub const DIVERGED_WHEEL_X_NO_LOAD: f64 = 10.0;

/// Why the plant state at tracking time `t` (if tracking) is past its physical bounds (non-finite, or
/// faster than anything the robot can do), or `None`.
pub fn divergence(ph: &Physics, s: &PlantState, t: Option<f64>) -> Option<Divergence> {
    let values = STATE_FIELDS.map(|f| (f.get)(s));
    let wheel = DIVERGED_WHEEL_X_NO_LOAD * ph.drive.no_load_speed_radps;
    let inf = f64::INFINITY;
    let bounds = [
        inf,
        inf,
        inf,
        DIVERGED_MPS,
        DIVERGED_MPS,
        DIVERGED_RADPS,
        wheel,
        wheel,
        wheel,
        wheel,
    ];
    // (the names are looked up only for the state that passed its bound: checked every tick,
    // the ten (name, value, bound) triples were a percent of an in-process run)
    let k = values
        .iter()
        .zip(bounds)
        .position(|(value, bound)| !(value.is_finite() && value.abs() <= bound))?;
    let (key, value, bound) = (STATE_FIELDS[k].column, values[k], bounds[k]);
    Some(Divergence {
        t_s: t,
        what: if value.is_finite() {
            format!("the plant's {key} = {value} passed {bound}")
        } else {
            format!("the plant's {key} = {value}")
        },
    })
}

/// The external disturbance [F_x, F_y, M] acting at time `t`, N and N m.
fn disturbance_at(ph: &Physics, t: f64) -> [f64; 3] {
    let di = &ph.disturbance;
    if t >= di.start_s && t < di.end_s {
        [di.force_x_n, di.force_y_n, di.moment_nm]
    } else {
        [0.0; 3]
    }
}

/// Integrates the plant and the drives' torque response over one control period starting at
/// `t`, in steps of `ph.h_s`; on the scenario's friction patch the friction coefficients are
/// scaled.
pub fn integrate(ph: &Physics, plant: &mut Plant, drives: &mut [Drive; 4], t: f64) {
    let dist = disturbance_at(ph, t);
    let mut params = PlantParams::perturbed(&ph.vehicle, &ph.tyre, ph.perturbation);
    if let Some(patch) = ph.patch.filter(|p| p.on(plant.state.x, plant.state.y)) {
        let k = patch.mu_scale;
        params.vehicle.mu_x *= k as f32;
        params.vehicle.mu_y *= k as f32;
        params.tyre.mu_peak *= k;
    }
    plant.set_params(params);
    let (h, lag) = (ph.h_s, &ph.lag);
    for _ in 0..ph.steps_per_tick {
        let start = *drives;
        let tau = |t: f64, omega: &[f64; 4]| {
            let decay = lag.at(t);
            std::array::from_fn(|i| start[i].applied_after(&ph.drive, decay, omega[i]))
        };
        plant.step(tau, &dist, h);
        for (drive, omega) in drives.iter_mut().zip(plant.state.omega) {
            drive.advance(&ph.drive, lag.end, omega);
        }
    }
}

/// The plant at rest at the COM pose [x, y, theta] (m, m, rad).
pub fn plant_at(ph: &Physics, pose: [f64; 3]) -> Plant {
    let params = PlantParams::perturbed(&ph.vehicle, &ph.tyre, ph.perturbation);
    Plant::new(ph.model, params, pose[0], pose[1], pose[2])
}
