//! The closed loop at a fixed control rate: measure, decide, act, then integrate the plant
//! over the control period at the plant rate.

use crate::drive::{encoder_counts, encoder_speed, Drive};
use crate::metrics::{Divergence, Summary};
use crate::plant::{Plant, PlantParams, PlantState};
use crate::record::{Keep, PlotRows, Recorder};
use crate::rng::Rng;
use crate::scenario::{Scenario, ScenarioError};
use controller_core::kinematic::RobotState;
use controller_core::trajectory::{reference, Reference};
use controller_core::{Controller, Diagnostics, Measurement};

/// One control tick: the true state at the measurement instant, what the controller received,
/// the reference, and what the controller commanded. Controller outputs are NaN on a tick whose
/// step returned an error (the torques are then zero).
#[derive(Clone, Copy, Debug, Default)]
pub struct Row {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub vx: f64,
    pub vy: f64,
    pub w: f64,
    pub x_m: f32,
    pub y_m: f32,
    pub theta_m: f32,
    pub vx_m: f32,
    pub w_m: f32,
    pub x_d: f32,
    pub y_d: f32,
    pub theta_d: f32,
    pub v_d: f32,
    pub w_d: f32,
    pub v_d_dot: f32,
    pub w_d_dot: f32,
    pub v_c: f32,
    pub w_c: f32,
    /// The command after the limits (what the velocity level follows), and whether the limits
    /// changed it (the e_a integral then held).
    pub v_cl: f32,
    pub w_cl: f32,
    pub cmd_limited: bool,
    pub e_a: f32,
    pub theta_a: f32,
    pub e_a_int: f32,
    /// The crab feedforward: the COG drift the VFO expects at w_d, m/s.
    pub u_crab: f32,
    pub sigma_v: f32,
    pub sigma_w: f32,
    pub f_l: f32,
    pub f_r: f32,
    /// Wheel torque commands [fl, rl, fr, rr], N m.
    pub tau: [f32; 4],
    /// Wheel speeds from the drives' encoders, rad/s.
    pub omega_m: [f64; 4],
    /// True wheel speeds, rad/s.
    pub omega: [f64; 4],
    pub step_ok: bool,
}

/// Column names of [`Row`] in log.csv, in order.
pub const COLUMNS: [&str; 47] = [
    "t",
    "x",
    "y",
    "theta",
    "vx",
    "vy",
    "w",
    "x_m",
    "y_m",
    "theta_m",
    "vx_m",
    "w_m",
    "x_d",
    "y_d",
    "theta_d",
    "v_d",
    "w_d",
    "v_d_dot",
    "w_d_dot",
    "v_c",
    "w_c",
    "v_cl",
    "w_cl",
    "cmd_limited",
    "e_a",
    "theta_a",
    "e_a_int",
    "u_crab",
    "sigma_v",
    "sigma_w",
    "f_l",
    "f_r",
    "tau_fl",
    "tau_rl",
    "tau_fr",
    "tau_rr",
    "omega_fl_m",
    "omega_rl_m",
    "omega_fr_m",
    "omega_rr_m",
    "omega_fl",
    "omega_rl",
    "omega_fr",
    "omega_rr",
    "step_ok",
    "plant_vy_minus_dw",
    "e_pos",
];

/// A finished run.
pub struct Run {
    /// Every row, when asked for ([`Keep::all_in_memory`]).
    pub rows: Vec<Row>,
    pub summary: Summary,
    pub plots: PlotRows,
}

/// Runs the scenario with every row in memory; `on_tick` is called every control tick with
/// the tick index (progress).
pub fn simulate(sc: &Scenario, on_tick: impl FnMut(u64)) -> Result<Run, ScenarioError> {
    simulate_with(sc, &Keep::memory(), on_tick)
}

/// Runs the scenario, keeping what `keep` says.
pub fn simulate_with(
    sc: &Scenario,
    keep: &Keep,
    mut on_tick: impl FnMut(u64),
) -> Result<Run, ScenarioError> {
    sc.validate()?;
    let mut controller =
        Controller::new(sc.controller_config()?).map_err(|e| ScenarioError(e.to_string()))?;
    let mut plant = plant_of(sc);
    let mut drives = [Drive::default(); 4];
    let mut rng = Rng::new(sc.seed);
    let period = 1.0 / sc.control_rate_hz;
    let h = period / sc.plant_steps_per_tick as f64;
    let ticks = (sc.duration_s * sc.control_rate_hz).round() as u64;
    let d = sc.vehicle.d;
    let mut counts_before = plant.state.phi.map(|p| encoder_counts(&sc.drive, p));
    let mut record = Recorder::new(sc, ticks, false, keep)?;
    let mut diverged = None;
    for k in 0..ticks {
        let t = k as f64 * period;
        let s = plant.state;
        // measure
        let n = &sc.noise;
        let counts = s.phi.map(|p| encoder_counts(&sc.drive, p));
        let omega_m =
            [0, 1, 2, 3].map(|i| encoder_speed(&sc.drive, counts[i], counts_before[i], period));
        counts_before = counts;
        let meas = Measurement {
            t: t as f32,
            state: RobotState {
                x: (s.x + rng.normal(n.position_m)) as f32,
                y: (s.y + rng.normal(n.position_m)) as f32,
                theta: (s.theta + rng.normal(n.theta_rad)) as f32,
                v_x: (s.vx + rng.normal(n.v_x_mps)) as f32,
                w: (s.w + rng.normal(n.w_radps)) as f32,
                v_y: (s.vy + rng.normal(n.v_x_mps)) as f32,
            },
            omega: omega_m.map(|w| w as f32),
        };
        // decide
        let step = controller.step(&meas);
        // act
        for (drive, tau) in drives.iter_mut().zip(step.torques) {
            drive.command(&sc.drive, tau as f64);
        }
        integrate(sc, &mut plant, &mut drives, t, h);
        let r = reference(&sc.trajectory, d, t as f32);
        let st = controller.state();
        let mut row = Row {
            x_m: meas.state.x,
            y_m: meas.state.y,
            theta_m: meas.state.theta,
            vx_m: meas.state.v_x,
            w_m: meas.state.w,
            e_a_int: st.kinematic.e_a_int,
            ..Row::of(t, &s, &r, step.torques, omega_m)
        };
        match step.outcome {
            Ok(()) => row.set_step(controller.diagnostics()),
            Err(_) => row.clear_step(),
        }
        record.row(row);
        on_tick(k);
        if let Some(e) = record.error() {
            return Err(e);
        }
        diverged = divergence(sc, &plant.state, Some(t + period));
        if diverged.is_some() {
            break;
        }
    }
    let mut out = record.finish(sc)?;
    out.summary.diverged = diverged;
    Ok(Run {
        rows: out.rows,
        summary: out.summary,
        plots: out.plots,
    })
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
pub fn divergence(sc: &Scenario, s: &PlantState, t: Option<f64>) -> Option<Divergence> {
    let wheel = DIVERGED_WHEEL_X_NO_LOAD * sc.drive.no_load_speed_radps;
    let checks = [
        ("x_m", s.x, f64::INFINITY),
        ("y_m", s.y, f64::INFINITY),
        ("theta_rad", s.theta, f64::INFINITY),
        ("vx_mps", s.vx, DIVERGED_MPS),
        ("vy_mps", s.vy, DIVERGED_MPS),
        ("w_radps", s.w, DIVERGED_RADPS),
    ];
    let wheels = ["omega_fl", "omega_rl", "omega_fr", "omega_rr"]
        .into_iter()
        .zip(s.omega)
        .map(|(k, w)| (k, w, wheel));
    checks
        .into_iter()
        .chain(wheels)
        .find(|(_, value, bound)| !(value.is_finite() && value.abs() <= *bound))
        .map(|(key, value, bound)| Divergence {
            t_s: t,
            what: if value.is_finite() {
                format!("the plant's {key} = {value} passed {bound}")
            } else {
                format!("the plant's {key} = {value}")
            },
        })
}

/// The external disturbance [F_x, F_y, M] acting at time `t`, N and N m.
fn disturbance_at(sc: &Scenario, t: f64) -> [f64; 3] {
    let di = &sc.disturbance;
    if t >= di.start_s && t < di.end_s {
        [di.force_x_n, di.force_y_n, di.moment_nm]
    } else {
        [0.0; 3]
    }
}

/// Integrates the plant and the drives' torque response over one control period starting at
/// `t`, in steps of `h`; on the scenario's friction patch the friction coefficients are scaled.
pub(crate) fn integrate(sc: &Scenario, plant: &mut Plant, drives: &mut [Drive; 4], t: f64, h: f64) {
    let dist = disturbance_at(sc, t);
    let mut params = PlantParams::perturbed(&sc.vehicle, &sc.plant.tyre, sc.perturbation);
    if sc.faults.on_patch(plant.state.x, plant.state.y) {
        let k = sc.faults.patch_mu_scale;
        params.vehicle.mu_x *= k as f32;
        params.vehicle.mu_y *= k as f32;
        params.tyre.mu_peak *= k;
    }
    plant.params = params;
    for _ in 0..sc.plant_steps_per_tick {
        let applied = drives.map(|dr| dr.applied_nm);
        plant.step(&applied, &dist, h);
        for (drive, omega) in drives.iter_mut().zip(plant.state.omega) {
            drive.advance(&sc.drive, h, omega);
        }
    }
}

/// The plant of a scenario at its initial pose.
pub(crate) fn plant_of(sc: &Scenario) -> Plant {
    let params = PlantParams::perturbed(&sc.vehicle, &sc.plant.tyre, sc.perturbation);
    Plant::new(
        sc.plant.model,
        params,
        sc.initial.x_m,
        sc.initial.y_m,
        sc.initial.theta_rad,
    )
}

impl Row {
    /// The row of tracking time `t`: the true state, the reference, the commanded torques and
    /// the encoder speeds; everything the controller computed is left at its default.
    pub fn of(t: f64, s: &PlantState, r: &Reference, tau: [f32; 4], omega_m: [f64; 4]) -> Self {
        Row {
            t,
            x: s.x,
            y: s.y,
            theta: s.theta,
            vx: s.vx,
            vy: s.vy,
            w: s.w,
            x_d: r.q_d[0],
            y_d: r.q_d[1],
            theta_d: r.q_d[2],
            v_d: r.v_d,
            w_d: r.w_d,
            v_d_dot: r.v_d_dot,
            w_d_dot: r.w_d_dot,
            tau,
            omega_m,
            omega: s.omega,
            ..Default::default()
        }
    }

    /// COG position error |q_cd - q_c| of the true state, m.
    /// The controller's side of the row from what its step computed.
    pub fn set_step(&mut self, diag: &Diagnostics) {
        let (kin, vel) = (diag.kinematic, diag.velocity);
        (self.v_c, self.w_c, self.e_a, self.theta_a) = (kin.v_c, kin.w_c, kin.e_a, kin.theta_a);
        [self.v_cl, self.w_cl] = kin.eta_c;
        self.cmd_limited = kin.limited;
        self.u_crab = kin.u_crab;
        (self.sigma_v, self.sigma_w) = (vel.sigma[0], vel.sigma[1]);
        (self.f_l, self.f_r) = (vel.force[0], vel.force[1]);
        self.step_ok = true;
    }

    /// No step this tick: the controller's side of the row is NaN.
    pub fn clear_step(&mut self) {
        let nan = f32::NAN;
        (self.v_c, self.w_c, self.e_a, self.theta_a, self.u_crab) = (nan, nan, nan, nan, nan);
        (self.v_cl, self.w_cl) = (nan, nan);
        (self.sigma_v, self.sigma_w, self.f_l, self.f_r) = (nan, nan, nan, nan);
    }

    pub fn pos_err(&self, d: f64) -> f64 {
        let (xc, yc) = (self.x - d * self.theta.cos(), self.y - d * self.theta.sin());
        let td = self.theta_d as f64;
        let (xcd, ycd) = (
            self.x_d as f64 - d * td.cos(),
            self.y_d as f64 - d * td.sin(),
        );
        (xcd - xc).hypot(ycd - yc)
    }

    /// The CSV line of this row (floats in shortest round-trip form).
    pub fn csv(&self, d: f64) -> String {
        let mut f: Vec<String> = Vec::with_capacity(COLUMNS.len());
        f.extend(
            [self.t, self.x, self.y, self.theta, self.vx, self.vy, self.w].map(|v| v.to_string()),
        );
        f.extend(
            [
                self.x_m,
                self.y_m,
                self.theta_m,
                self.vx_m,
                self.w_m,
                self.x_d,
                self.y_d,
                self.theta_d,
                self.v_d,
                self.w_d,
                self.v_d_dot,
                self.w_d_dot,
                self.v_c,
                self.w_c,
                self.v_cl,
                self.w_cl,
                f32::from(u8::from(self.cmd_limited)),
                self.e_a,
                self.theta_a,
                self.e_a_int,
                self.u_crab,
                self.sigma_v,
                self.sigma_w,
                self.f_l,
                self.f_r,
            ]
            .map(|v| v.to_string()),
        );
        f.extend(self.tau.map(|v| v.to_string()));
        f.extend(self.omega_m.map(|v| v.to_string()));
        f.extend(self.omega.map(|v| v.to_string()));
        f.push(u8::from(self.step_ok).to_string());
        f.push((self.vy - d * self.w).to_string());
        f.push(self.pos_err(d).to_string());
        f.join(",")
    }
}
