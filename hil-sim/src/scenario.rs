//! A scenario: every parameter of one closed-loop run. Presets give complete scenarios; a
//! TOML file starts from a preset (its `preset` key, default `paper-circle`) and overrides any
//! key. Unknown keys, wrong types and bad values are errors that name the key.

use crate::drive::DriveParams;
use crate::plant::{PlantModel, TyreParams};
use controller_core::kinematic::{CommandLimits, FlGains, KinematicLaw, VfoGains};
use controller_core::math::Sign;
use controller_core::traction::TractionParams;
use controller_core::velocity::{Shaping, VelocityLaw};
use controller_core::{ControllerConfig, ControllerKind, Path, VehicleParams};
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_4;
use std::fmt;

/// Everything one run needs. Units are in the key names or documented per field.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The preset this scenario started from.
    pub preset: String,
    /// fl-ctm, vfo-ctm, vfo-smc or vfo-pid-smc.
    pub controller: String,
    /// The plant's mass, yaw inertia and friction coefficients are (1 + perturbation) times
    /// the controller's nominal values.
    pub perturbation: f64,
    pub duration_s: f64,
    pub control_rate_hz: f64,
    /// Plant integration steps per control period (10 at 1 kHz: the plant runs at 10 kHz).
    pub plant_steps_per_tick: u32,
    /// Seed of the measurement noise.
    pub seed: u64,
    pub plant: PlantSection,
    /// The controller's nominal vehicle model; the plant is this, perturbed.
    pub vehicle: VehicleParams,
    pub drive: DriveParams,
    pub gains: Gains,
    pub shaping: ShapingSection,
    /// The controller's traction control: slip speed past which a wheel's torque is backed
    /// off, and the band over which it falls to zero, m/s.
    pub traction: TractionParams,
    pub trajectory: Path,
    pub initial: Initial,
    pub noise: Noise,
    pub disturbance: DisturbanceSection,
    /// The simulated bus and its nodes (runs through the firmware application).
    pub bus: BusSection,
    /// Faults injected on the bus, in tracking time (t = 0 when tracking starts).
    pub faults: FaultSection,
}

/// The bus and the simulated nodes on it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusSection {
    /// Bit rate, bit/s: frames beyond what a period carries wait for the next.
    pub bitrate_bps: f64,
    /// Pose and yaw-rate frames per second from the pose sensor.
    pub pose_rate_hz: f64,
    /// Pose sensor latency from measurement to the bus, s.
    pub pose_latency_s: f64,
    /// A drive without a valid torque command for this long zeroes its torque and faults, s.
    pub drive_watchdog_s: f64,
}

/// Faults to inject. Times are tracking time, s; an empty drive name or window means none.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSection {
    /// Share of frames lost on the bus, [0, 1].
    pub drop_rate: f64,
    /// Share of frames delivered with one data bit flipped, [0, 1].
    pub corrupt_rate: f64,
    /// Added latency of every frame, s.
    pub latency_s: f64,
    /// Extra latency per frame, uniform in [0, jitter_s], s.
    pub jitter_s: f64,
    /// FL, RL, FR or RR: this drive stops sending at `drive_silent_at_s`.
    pub drive_silent: String,
    pub drive_silent_at_s: f64,
    /// FL, RL, FR or RR: this drive latches an over-current fault at `drive_fault_at_s`.
    pub drive_fault: String,
    pub drive_fault_at_s: f64,
    /// The pose sensor measures nothing in [start, end).
    pub pose_dropout_start_s: f64,
    pub pose_dropout_end_s: f64,
    /// The host sends an emergency stop at `emergency_stop_at_s`.
    pub emergency_stop: bool,
    pub emergency_stop_at_s: f64,
    /// The controller node dies at `controller_dead_at_s`: nothing it sends reaches the bus
    /// from then on, and the drives' command watchdogs must stop the robot. In-process only
    /// (on a real bus, stop the node).
    pub controller_dead: bool,
    pub controller_dead_at_s: f64,
    /// A node floods `babbler_id` with random frames at `babbler_rate_hz` in [start, end).
    pub babbler_id: u16,
    pub babbler_rate_hz: f64,
    pub babbler_start_s: f64,
    pub babbler_end_s: f64,
    /// A patch of ground, [x_min, x_max] x [y_min, y_max] in m, where every friction
    /// coefficient (mu_x, mu_y, mu_peak) is `patch_mu_scale` times the plant's; it acts while
    /// the COM is on it. An empty rectangle means none.
    pub patch_x_min_m: f64,
    pub patch_x_max_m: f64,
    pub patch_y_min_m: f64,
    pub patch_y_max_m: f64,
    pub patch_mu_scale: f64,
}

impl BusSection {
    pub const DEFAULT: Self = Self {
        bitrate_bps: 1e6,
        pose_rate_hz: 100.0,
        pose_latency_s: 0.002,
        drive_watchdog_s: 0.005,
    };
}

impl FaultSection {
    pub fn none() -> Self {
        Self {
            drop_rate: 0.0,
            corrupt_rate: 0.0,
            latency_s: 0.0,
            jitter_s: 0.0,
            drive_silent: String::new(),
            drive_silent_at_s: 0.0,
            drive_fault: String::new(),
            drive_fault_at_s: 0.0,
            pose_dropout_start_s: 0.0,
            pose_dropout_end_s: 0.0,
            emergency_stop: false,
            emergency_stop_at_s: 0.0,
            controller_dead: false,
            controller_dead_at_s: 0.0,
            babbler_id: 0x001,
            babbler_rate_hz: 0.0,
            babbler_start_s: 0.0,
            babbler_end_s: 0.0,
            patch_x_min_m: 0.0,
            patch_x_max_m: 0.0,
            patch_y_min_m: 0.0,
            patch_y_max_m: 0.0,
            patch_mu_scale: 1.0,
        }
    }

    /// Whether the COM at (x, y) is on the friction patch.
    pub fn on_patch(&self, x: f64, y: f64) -> bool {
        (self.patch_x_min_m..=self.patch_x_max_m).contains(&x)
            && (self.patch_y_min_m..=self.patch_y_max_m).contains(&y)
            && self.patch_x_max_m > self.patch_x_min_m
            && self.patch_y_max_m > self.patch_y_min_m
    }

    /// A drive named by a fault key, or an error naming the key.
    pub fn drive(key: &str, name: &str) -> Result<Option<can_protocol::Drive>, ScenarioError> {
        if name.is_empty() {
            return Ok(None);
        }
        can_protocol::Drive::ALL
            .iter()
            .find(|d| d.name() == name)
            .copied()
            .map(Some)
            .ok_or_else(|| {
                ScenarioError(format!(
                    "faults.{key} = `{name}`: must be FL, RL, FR, RR or empty"
                ))
            })
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    pub model: PlantModel,
    pub tyre: TyreParams,
}

/// Controller gains (Sec. 4 of the paper unless noted in controller-core).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    pub vfo: VfoGains,
    pub fl: FlGains,
    /// K_eta = diag(k_v, k_w), 1/s.
    pub k_v: f32,
    pub k_w: f32,
    /// Sliding-mode gains, m/s^2 and rad/s^2.
    pub rho_v: f32,
    pub rho_w: f32,
}

/// The chattering-reduction blocks and the filters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapingSection {
    /// On each side force F_L, F_R (N).
    pub force: Shaping,
    /// On sigma_v (m/s^2) and sigma_w (rad/s^2).
    pub sigma_v: Shaping,
    pub sigma_w: Shaping,
    /// Time constant of the filtered differentiation of eta_c, s.
    pub eta_c_dot_tau_s: f32,
    /// Boundary layer of the SMC switching function (units of e_v, e_w); 0 = the paper's sgn.
    pub smc_boundary_width: f32,
    /// Half-width of the boundary layer of the friction signs in the controller's model, m/s of
    /// wheel contact speed at the command (default 0.03); 0 = sgn.
    pub friction_boundary_width_mps: f32,
}

/// Initial COM pose of the robot, at rest.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Initial {
    pub x_m: f64,
    pub y_m: f64,
    pub theta_rad: f64,
}

/// Standard deviations of white Gaussian measurement noise.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Noise {
    pub position_m: f64,
    pub theta_rad: f64,
    pub v_x_mps: f64,
    pub w_radps: f64,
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

/// A scenario that cannot run, with the key at fault.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioError(pub String);

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ScenarioError {}

fn err<T>(msg: impl Into<String>) -> Result<T, ScenarioError> {
    Err(ScenarioError(msg.into()))
}

pub const PRESETS: [&str; 3] = ["paper-circle", "figure-eight", "line"];

/// Shortest run, s: the crab floor's moving average needs that much (issue 16: a 0.4 ms run
/// gave a summary of zeros that read as perfect tracking).
pub const MIN_DURATION_S: f64 = crate::metrics::CRAB_AVERAGE_S;

/// The robot at rest with its COG at (x, y) and heading theta: its COM pose.
fn initial_from_cog(d: f64, x: f64, y: f64, theta: f64) -> Initial {
    Initial {
        x_m: x + d * theta.cos(),
        y_m: y + d * theta.sin(),
        theta_rad: theta,
    }
}

impl Scenario {
    /// A complete scenario by name:
    /// - `paper-circle`: the paper's circle (Sec. 4) at 0.5 m/s; the robot starts at rest with
    ///   its COG half a metre inside the circle, at (2.0, 0), heading pi/4: 45 degrees off the
    ///   reference heading pi/2.
    /// - `figure-eight`: a lemniscate 5 m wide, one loop in 40 s (0.39-0.56 m/s); the robot
    ///   starts 0.3 m to the right of its start, heading 0 (45 degrees off).
    /// - `line`: along the x axis at 0.5 m/s; the robot starts 0.5 m to the left, heading -pi/4.
    pub fn preset(name: &str) -> Result<Self, ScenarioError> {
        let kind = ControllerKind::VfoPidSmc;
        let paper = ControllerConfig::paper(kind);
        let d = paper.vehicle.d as f64;
        let (trajectory, initial, duration_s) = match name {
            "paper-circle" => (
                Path::PAPER_CIRCLE,
                initial_from_cog(d, 2.0, 0.0, FRAC_PI_4),
                40.0,
            ),
            "figure-eight" => (
                Path::FIGURE_EIGHT,
                initial_from_cog(d, 0.0, -0.3, 0.0),
                80.0,
            ),
            "line" => (Path::LINE, initial_from_cog(d, 0.0, 0.5, -FRAC_PI_4), 20.0),
            other => {
                return err(format!(
                    "unknown preset `{other}`; presets: {}",
                    PRESETS.join(", ")
                ))
            }
        };
        let KinematicLaw::Vfo { gains: vfo, .. } = paper.kinematic else {
            return err("the vfo-pid-smc preset has no VFO");
        };
        let fl = FlGains::DEFAULT;
        let VelocityLaw::Smc(smc) = paper.velocity.law else {
            return err("the vfo-pid-smc preset has no SMC");
        };
        let v = &paper.velocity;
        Ok(Self {
            preset: name.to_string(),
            controller: kind.name().to_string(),
            perturbation: 0.0,
            duration_s,
            control_rate_hz: (1.0 / paper.dt as f64).round(),
            plant_steps_per_tick: 10,
            seed: 1,
            plant: PlantSection {
                model: PlantModel::Full,
                tyre: TyreParams::DEFAULT,
            },
            vehicle: paper.vehicle,
            drive: DriveParams::DEFAULT,
            gains: Gains {
                vfo,
                fl,
                k_v: v.k_eta[0],
                k_w: v.k_eta[1],
                rho_v: smc.rho_v,
                rho_w: smc.rho_w,
            },
            shaping: ShapingSection {
                force: v.force,
                sigma_v: smc.sigma_v,
                sigma_w: smc.sigma_w,
                eta_c_dot_tau_s: v.eta_c_dot_tau_s,
                smc_boundary_width: smc.sign.width(),
                friction_boundary_width_mps: v.friction_sign.width(),
            },
            traction: paper.traction,
            trajectory,
            initial,
            noise: Noise {
                position_m: 0.0,
                theta_rad: 0.0,
                v_x_mps: 0.0,
                w_radps: 0.0,
            },
            disturbance: DisturbanceSection {
                force_x_n: 0.0,
                force_y_n: 0.0,
                moment_nm: 0.0,
                start_s: 0.0,
                end_s: 0.0,
            },
            bus: BusSection::DEFAULT,
            faults: FaultSection::none(),
        })
    }

    /// Reads a scenario file's text: the preset it names (`default_preset` if it names none),
    /// overridden by every key it sets.
    pub fn from_toml(text: &str, default_preset: &str) -> Result<Self, ScenarioError> {
        let user: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| ScenarioError(format!("scenario file: {e}")))?;
        let preset = match user.get("preset") {
            None => default_preset,
            Some(toml::Value::String(s)) => s.as_str(),
            Some(other) => {
                return err(format!(
                    "preset = {other}: must be a string ({})",
                    PRESETS.join(", ")
                ))
            }
        };
        let base = Self::preset(preset)?;
        let mut merged = toml::Table::try_from(&base).map_err(|e| ScenarioError(e.to_string()))?;
        merge(&mut merged, &user, "")?;
        let sc: Scenario =
            toml::Value::Table(merged)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    ScenarioError(format!("scenario file: {}", e.message()))
                })?;
        sc.validate()?;
        Ok(sc)
    }

    pub fn kind(&self) -> Result<ControllerKind, ScenarioError> {
        ControllerKind::from_name(&self.controller).ok_or_else(|| {
            let names: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
            ScenarioError(format!(
                "controller = `{}`: must be one of {}",
                self.controller,
                names.join(", ")
            ))
        })
    }

    /// The controller this scenario runs (checked by [`Scenario::validate`] and
    /// [`controller_core::Controller::new`]).
    pub fn controller_config(&self) -> Result<ControllerConfig, ScenarioError> {
        let kind = self.kind()?;
        let mut c = ControllerConfig::paper(kind);
        c.vehicle = self.vehicle;
        c.traction = self.traction;
        c.commands =
            CommandLimits::for_vehicle(&self.vehicle, self.drive.no_load_speed_radps as f32);
        c.kinematic = match c.kinematic {
            KinematicLaw::Vfo { law, .. } => KinematicLaw::Vfo {
                gains: self.gains.vfo,
                law,
            },
            KinematicLaw::FierroLewis(_) => KinematicLaw::FierroLewis(self.gains.fl),
        };
        let v = &mut c.velocity;
        v.k_eta = [self.gains.k_v, self.gains.k_w];
        v.force = self.shaping.force;
        v.friction_sign = Sign::from_width(self.shaping.friction_boundary_width_mps);
        v.eta_c_dot_tau_s = self.shaping.eta_c_dot_tau_s;
        v.tau_max = self.drive.tau_max_nm as f32;
        if let VelocityLaw::Smc(s) = &mut v.law {
            s.rho_v = self.gains.rho_v;
            s.rho_w = self.gains.rho_w;
            s.sign = Sign::from_width(self.shaping.smc_boundary_width);
            s.sigma_v = self.shaping.sigma_v;
            s.sigma_w = self.shaping.sigma_w;
        }
        c.path = self.trajectory;
        c.dt = (1.0 / self.control_rate_hz) as f32;
        Ok(c)
    }

    /// Every value the simulator relies on; the controller's own are checked by
    /// [`ControllerConfig::validate`].
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.controller_config()?
            .validate()
            .map_err(|e| ScenarioError(e.to_string()))?;
        let t = &self.plant.tyre;
        let dr = &self.drive;
        let n = &self.noise;
        let di = &self.disturbance;
        let positive = [
            ("duration_s", self.duration_s),
            ("control_rate_hz", self.control_rate_hz),
            ("plant.tyre.mu_peak", t.mu_peak),
            ("plant.tyre.v_slip_x_mps", t.v_slip_x_mps),
            ("plant.tyre.v_slip_y_mps", t.v_slip_y_mps),
            ("plant.tyre.v_roll_mps", t.v_roll_mps),
            ("drive.tau_max_nm", dr.tau_max_nm),
            ("drive.time_constant_s", dr.time_constant_s),
            ("drive.torque_step_nm", dr.torque_step_nm),
            ("drive.no_load_speed_radps", dr.no_load_speed_radps),
            ("drive.quick_stop_decel_radps2", dr.quick_stop_decel_radps2),
            (
                "drive.quick_stop_gain_nm_per_radps",
                dr.quick_stop_gain_nm_per_radps,
            ),
            ("drive.quick_stop_torque_nm", dr.quick_stop_torque_nm),
            ("drive.estop_sto_delay_s", dr.estop_sto_delay_s),
            (
                "drive.encoder_counts_per_rev",
                dr.encoder_counts_per_rev as f64,
            ),
            ("plant_steps_per_tick", self.plant_steps_per_tick as f64),
            ("bus.bitrate_bps", self.bus.bitrate_bps),
            ("bus.pose_rate_hz", self.bus.pose_rate_hz),
            ("bus.drive_watchdog_s", self.bus.drive_watchdog_s),
            ("faults.patch_mu_scale", self.faults.patch_mu_scale),
        ];
        for (key, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return err(format!("{key} = {value}: must be finite and > 0"));
            }
        }
        let non_negative = [
            ("noise.position_m", n.position_m),
            ("noise.theta_rad", n.theta_rad),
            ("noise.v_x_mps", n.v_x_mps),
            ("noise.w_radps", n.w_radps),
            ("bus.pose_latency_s", self.bus.pose_latency_s),
            ("faults.latency_s", self.faults.latency_s),
            ("faults.jitter_s", self.faults.jitter_s),
            ("faults.babbler_rate_hz", self.faults.babbler_rate_hz),
        ];
        for (key, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return err(format!("{key} = {value}: must be finite and >= 0"));
            }
        }
        let finite = [
            ("initial.x_m", self.initial.x_m),
            ("initial.y_m", self.initial.y_m),
            ("initial.theta_rad", self.initial.theta_rad),
            ("disturbance.force_x_n", di.force_x_n),
            ("disturbance.force_y_n", di.force_y_n),
            ("disturbance.moment_nm", di.moment_nm),
            ("disturbance.start_s", di.start_s),
            ("disturbance.end_s", di.end_s),
            ("faults.drive_silent_at_s", self.faults.drive_silent_at_s),
            ("faults.drive_fault_at_s", self.faults.drive_fault_at_s),
            (
                "faults.pose_dropout_start_s",
                self.faults.pose_dropout_start_s,
            ),
            ("faults.pose_dropout_end_s", self.faults.pose_dropout_end_s),
            (
                "faults.emergency_stop_at_s",
                self.faults.emergency_stop_at_s,
            ),
            ("faults.babbler_start_s", self.faults.babbler_start_s),
            ("faults.babbler_end_s", self.faults.babbler_end_s),
            ("faults.patch_x_min_m", self.faults.patch_x_min_m),
            ("faults.patch_x_max_m", self.faults.patch_x_max_m),
            ("faults.patch_y_min_m", self.faults.patch_y_min_m),
            ("faults.patch_y_max_m", self.faults.patch_y_max_m),
        ];
        for (key, value) in finite {
            if !value.is_finite() {
                return err(format!("{key} = {value}: must be finite"));
            }
        }
        if !(self.perturbation > -1.0 && self.perturbation <= 10.0) {
            return err(format!(
                "perturbation = {}: must be in (-1, 10] (the plant is (1 + p) times the model)",
                self.perturbation
            ));
        }
        let f = &self.faults;
        for (key, value) in [
            ("faults.drop_rate", f.drop_rate),
            ("faults.corrupt_rate", f.corrupt_rate),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return err(format!("{key} = {value}: must be in [0, 1]"));
            }
        }
        if f.babbler_id > 0x7FF {
            return err(format!(
                "faults.babbler_id = {}: must be an 11-bit ID",
                f.babbler_id
            ));
        }
        FaultSection::drive("drive_silent", &f.drive_silent)?;
        FaultSection::drive("drive_fault", &f.drive_fault)?;
        if self.duration_s < MIN_DURATION_S {
            return err(format!(
                "duration_s = {}: must be >= {MIN_DURATION_S} s (the crab floor's moving average; the steady window is the last quarter of the run)",
                self.duration_s
            ));
        }
        let period_s = 1.0 / self.control_rate_hz;
        let frame_bits = can_protocol::bus_load::worst_case_bits(8, false) as f64;
        if self.bus.bitrate_bps * period_s < frame_bits {
            return err(format!(
                "bus.bitrate_bps = {} at control_rate_hz = {}: a control period carries {:.1} bits, under one {frame_bits}-bit frame",
                self.bus.bitrate_bps,
                self.control_rate_hz,
                self.bus.bitrate_bps * period_s
            ));
        }
        if self.bus.drive_watchdog_s <= period_s {
            return err(format!(
                "bus.drive_watchdog_s = {}: must be longer than the control period ({period_s} s at control_rate_hz = {}), or every drive times out between two commands",
                self.bus.drive_watchdog_s, self.control_rate_hz
            ));
        }
        if self.bus.pose_rate_hz > self.control_rate_hz {
            return err(format!(
                "bus.pose_rate_hz = {}: must be <= control_rate_hz = {} (one pose a period at most)",
                self.bus.pose_rate_hz, self.control_rate_hz
            ));
        }
        if self.duration_s * self.control_rate_hz > 1e8 {
            return err(format!(
                "duration_s = {} at control_rate_hz = {}: more than 1e8 control ticks",
                self.duration_s, self.control_rate_hz
            ));
        }
        Ok(())
    }
}

/// Overlays `user` onto `base`, naming the first key that `base` does not have or whose type
/// differs. Integers are accepted where a float is expected. A trajectory of another `kind`
/// replaces the preset's trajectory whole.
fn merge(base: &mut toml::Table, user: &toml::Table, path: &str) -> Result<(), ScenarioError> {
    for (key, value) in user {
        let full = if path.is_empty() {
            key.clone()
        } else {
            format!("{path}.{key}")
        };
        let Some(slot) = base.get_mut(key) else {
            let known: Vec<&str> = base.keys().map(|k| k.as_str()).collect();
            return err(format!(
                "unknown key `{full}` (known here: {})",
                known.join(", ")
            ));
        };
        match (slot, value) {
            (toml::Value::Table(b), toml::Value::Table(u)) => {
                let new_kind = u.get("kind").filter(|k| Some(*k) != b.get("kind"));
                if full == "trajectory" && new_kind.is_some() {
                    *b = u.clone();
                } else {
                    merge(b, u, &full)?;
                }
            }
            (slot @ toml::Value::Float(_), toml::Value::Integer(i)) => {
                *slot = toml::Value::Float(*i as f64)
            }
            (slot, value) if slot.same_type(value) => *slot = value.clone(),
            (slot, value) => {
                return err(format!(
                    "`{full}` = {value}: expected a {} like {slot}",
                    slot.type_str()
                ))
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_is_valid_and_round_trips_through_toml() {
        for name in PRESETS {
            let sc = Scenario::preset(name).unwrap();
            sc.validate().unwrap();
            let text = toml::to_string(&sc).unwrap();
            assert_eq!(Scenario::from_toml(&text, "line").unwrap(), sc, "{name}");
        }
    }

    #[test]
    fn a_file_overrides_the_preset() {
        let sc = Scenario::from_toml(
            "controller = \"vfo-smc\"\nperturbation = 0.3\nduration_s = 12\n[vehicle]\nm = 160\n[plant]\nmodel = \"reduced\"\n",
            "paper-circle",
        )
        .unwrap();
        assert_eq!(sc.controller, "vfo-smc");
        assert_eq!(
            (sc.perturbation, sc.duration_s, sc.vehicle.m),
            (0.3, 12.0, 160.0)
        );
        assert_eq!(sc.plant.model, PlantModel::Reduced);
        assert_eq!(
            sc.gains.vfo,
            controller_core::presets::VFO_GAINS,
            "untouched keys keep the preset's values"
        );
        let eight = Scenario::from_toml("[trajectory]\nkind = \"figure-eight\"\ncenter = [0, 0]\nhalf_width = 2.0\nperiod = 30\n", "paper-circle").unwrap();
        assert!(matches!(eight.trajectory, Path::FigureEight { period, .. } if period == 30.0));
    }

    #[test]
    fn errors_name_the_bad_key_or_value() {
        let cases = [
            ("[vehicle]\nmass = 3\n", "vehicle.mass"),
            ("[plant.tyre]\nmu_peak = \"high\"\n", "plant.tyre.mu_peak"),
            ("[vehicle]\nm = -150\n", "vehicle.m"),
            ("controller = \"pid\"\n", "pid"),
            ("perturbation = -2\n", "perturbation"),
            ("[shaping.force]\nlimit = 0\n", "shaping.force.limit"),
            ("[noise]\nposition_m = -0.1\n", "noise.position_m"),
            ("preset = \"square\"\n", "square"),
            ("[plant]\nmodel = \"rigid\"\n", "rigid"),
            ("duration_s = [1]\n", "duration_s"),
        ];
        for (text, needle) in cases {
            let e = Scenario::from_toml(text, "paper-circle")
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(needle),
                "`{text}` gave `{e}`, which does not name `{needle}`"
            );
        }
    }
}
