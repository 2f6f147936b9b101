//! A scenario: every parameter of one closed-loop run. Presets give complete scenarios; a
//! TOML file starts from a preset (its `preset` key, default `paper-circle`) and overrides any
//! key. Unknown keys, wrong types and bad values are errors that name the key.
//!
//! By concern: this module holds the types and the presets; `faults` the bus section and the
//! injected faults; `overlay` lays a file and flags over a preset (the optional tables, the
//! renamed keys); `validate` checks a scenario across its keys; `convert` turns it into what
//! the world, the node and the metrics take.

pub use crate::error::ScenarioError;
use crate::nodes::babbler::Babbler;
use crate::world::drive::DriveParams;
use crate::world::plant::{PlantModel, TyreParams};
use crate::world::{DisturbanceSection, Patch};
use controller_core::presets::Tuning;
use controller_core::traction::TractionParams;
use controller_core::{ControllerConfig, ControllerKind, Path, VehicleParams};
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_4;

mod convert;
mod faults;
mod overlay;
mod validate;

pub use faults::{At, BusSection, DriveAt, FaultSection, LateBoot, SdoRefused, Window};

use overlay::merge;
#[cfg(test)]
pub(crate) use overlay::optional_tables;
pub(crate) use overlay::set_dotted;
#[cfg(test)]
pub(crate) use overlay::valid_example;
pub use overlay::Flag;

/// Everything one run needs. Units are in the key names or documented per field.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The preset this scenario started from.
    pub preset: String,
    /// fl-ctm, vfo-ctm, vfo-smc, vfo-pid-smc (the paper's), vfo-sta or vfo-eso (beyond it).
    pub controller: ControllerKind,
    /// The plant's mass, yaw inertia and friction coefficients are (1 + perturbation) times
    /// the controller's nominal values.
    pub perturbation: f64,
    pub duration_s: f64,
    pub control_rate_hz: f64,
    /// Plant integration steps per control period (1 at 1 kHz: a ROS34PW2 step of 1 ms,
    /// halved where its error estimate asks; the reduced plant takes RK4 substeps of 100 us at
    /// most).
    pub plant_steps_per_tick: u32,
    /// Seed of the measurement noise.
    pub seed: u64,
    pub plant: PlantSection,
    /// What the drives speak: `native` (can-protocol) or `cia402` (CANopen, two buses).
    pub drive_profile: crate::nodes::DriveProfileKind,
    /// What CiA 402 drives do by themselves when they lose the controller (0x6007, which the
    /// master writes): `quick-stop` (brake to standstill on their own ramp, then disable) or
    /// `torque-off` (disable at once: the robot coasts).
    pub on_lost_controller: can_protocol::canopen::layout::LostController,
    /// The controller's nominal vehicle model; the plant is this, perturbed.
    pub vehicle: VehicleParams,
    pub drive: DriveParams,
    /// The controller's gains, shaping and torque limit for every kind: controller-core's
    /// [`Tuning`], of which the `controller` kind runs its own.
    pub tuning: Tuning,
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
    /// A goal pose to go to instead of following `trajectory`: a go-to-pose mission, which
    /// the host writes to the node (0x2303) and starts. Runs on the bus transports only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<Goal>,
    /// Velocity mode instead of `trajectory`: the host selects it, starts it and sends its
    /// set-points (until `faults.host_silent`, after which the node's deadman stops the
    /// robot). Runs on the bus transports only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub teleop: Option<Teleop>,
    /// What the run is to end in: exit 0 when it does, 2 when something else happened.
    #[serde(default)]
    pub expect: Expect,
    /// A planned route to follow instead of `trajectory` (`hil-sim run --route FILE`; not a
    /// key of the file).
    #[serde(skip)]
    pub route: Option<crate::route::PlannedRoute>,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    pub model: PlantModel,
    pub tyre: TyreParams,
}

/// A go-to-pose mission's goal: the COG pose, m, m and rad (a route's knots are the COG's).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Goal {
    pub x_m: f64,
    pub y_m: f64,
    pub theta_rad: f64,
}

impl Goal {
    /// [x, y, theta], m, m and rad.
    pub fn pose(&self) -> [f64; 3] {
        [self.x_m, self.y_m, self.theta_rad]
    }
}

/// Velocity mode's script: set-points the host sends at `rate_hz`, each from its time on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Teleop {
    /// The host's set-point rate, Hz (10-50: what the bus-load table budgets).
    pub rate_hz: f64,
    /// The set-points in tracking time, strictly increasing; none is sent before the first.
    /// An empty list: the host sends none (another client does, as `cansend` in the VM).
    pub steps: Vec<Setpoint>,
}

/// One set-point of a velocity-mode script, held from `at_s` (tracking time) to the next.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setpoint {
    pub at_s: f64,
    /// Longitudinal speed, m/s.
    pub v_mps: f64,
    /// Yaw rate, rad/s.
    pub w_radps: f64,
}

impl Teleop {
    /// The set-point the script holds at tracking time `t` (s), `None` before its first.
    pub fn at(&self, t: f64) -> Option<&Setpoint> {
        self.steps.iter().rev().find(|s| s.at_s <= t + 1e-9)
    }
}

/// The outcome a run expects.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Expect {
    /// `underrun-stop` for a route whose host falls silent (`faults.host_silent`),
    /// `deadman-stop` for velocity mode's, `arrive` for a route that ends at a goal and for a
    /// goal pose, `track` otherwise.
    #[default]
    Auto,
    /// Tracking to the end: a stop only after an injected fault or an emergency stop frame.
    Track,
    /// At the goal, holding it (the node in Arrived), at the end.
    Arrive,
    /// Stopped by the route running dry (the stop cause `RouteUnderrun`).
    UnderrunStop,
    /// Stopped by velocity mode's deadman (the stop cause `Deadman`; over SocketCAN, where the
    /// cause is not seen, a braked stop after the host fell silent).
    DeadmanStop,
}

/// Initial COM pose of the robot, at rest.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Initial {
    pub x_m: f64,
    pub y_m: f64,
    pub theta_rad: f64,
}

impl Initial {
    /// [x, y, theta], m, m and rad.
    pub fn pose(&self) -> [f64; 3] {
        [self.x_m, self.y_m, self.theta_rad]
    }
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

impl Noise {
    /// Whether any measurement is noisy.
    pub fn is_set(&self) -> bool {
        [self.position_m, self.theta_rad, self.v_x_mps, self.w_radps]
            .iter()
            .any(|s| *s != 0.0)
    }
}

fn err<T>(msg: impl Into<String>) -> Result<T, ScenarioError> {
    Err(ScenarioError(msg.into()))
}

pub const PRESETS: [&str; 3] = ["paper-circle", "figure-eight", "line"];

/// Shortest run, s (see [`crate::bounds::MIN_DURATION_S`]).
pub const MIN_DURATION_S: f64 = crate::bounds::MIN_DURATION_S;

/// Longest start-up (power-up to tracking) before a bus run is declared failed, s.
pub const STARTUP_LIMIT_S: f64 = 5.0;
/// ... and this long when another client uploads a route and starts it (`--route-client
/// external`), s: its upload comes first, 0.34 s a segment at the node's pacing.
pub const EXTERNAL_STARTUP_LIMIT_S: f64 = 120.0;

/// A route that ends at a goal runs this long past its planned end: the posture law's last
/// millimetres and the hold after arrival (`arrival::HOLD_S`), s.
pub const ARRIVE_AND_HOLD_S: f64 = 10.0;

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
        Ok(Self {
            preset: name.to_string(),
            controller: kind,
            perturbation: 0.0,
            duration_s,
            control_rate_hz: (1.0 / paper.dt as f64).round(),
            plant_steps_per_tick: 1,
            seed: 1,
            plant: PlantSection {
                model: PlantModel::Full,
                tyre: TyreParams::DEFAULT,
            },
            drive_profile: crate::nodes::DriveProfileKind::Native,
            on_lost_controller: Default::default(),
            vehicle: paper.vehicle,
            drive: DriveParams::DEFAULT,
            tuning: Tuning::PAPER,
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
            faults: FaultSection::default(),
            goal: None,
            teleop: None,
            expect: Expect::Auto,
            route: None,
        })
    }

    /// Reads a scenario file's text: the preset it names (`default_preset` if it names none),
    /// overridden by every key it sets.
    pub fn from_toml(text: &str, default_preset: &str) -> Result<Self, ScenarioError> {
        let user: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| ScenarioError(format!("scenario file: {e}")))?;
        Self::from_table(&user, default_preset)
    }

    /// [`Scenario::from_toml`] of a parsed TOML table.
    pub fn from_table(user: &toml::Table, default_preset: &str) -> Result<Self, ScenarioError> {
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
        merge(&mut merged, user, "")?;
        // every key in its range, once: the user's values as written (an integer stays one)
        crate::bounds::check(&merged, user)?;
        // the path of the field that fails, which toml's own error does not give
        let sc: Scenario = serde_path_to_error::deserialize(toml::Value::Table(merged))
            .map_err(|e| ScenarioError(format!("{}: {}", e.path(), e.inner().message())))?;
        sc.validate()?;
        Ok(sc)
    }

    /// The scenario of a file (or of `default_preset` alone) with the command line's `flags`
    /// over it, checked once, as one: a flag's value is checked as the file's keys are, and
    /// a flag may make a file's key valid (`--drive-profile cia402` for its CiA 402 fault).
    /// A refusal names where each value it names came from: a flag, the file or the preset.
    /// A file over [`crate::limits::MAX_INPUT_BYTES`] is refused before it is read.
    pub fn from_file_and_flags(
        file: Option<&std::path::Path>,
        flags: &[Flag],
        default_preset: &str,
    ) -> Result<Self, ScenarioError> {
        let from_file = match file {
            Some(path) => {
                let text =
                    crate::limits::read_text(path, "scenario", crate::limits::MAX_INPUT_BYTES)
                        .map_err(ScenarioError)?;
                text.parse().map_err(|e: toml::de::Error| {
                    ScenarioError(format!("{}: scenario file: {e}", path.display()))
                })?
            }
            None => toml::Table::new(),
        };
        let mut user = from_file.clone();
        for f in flags {
            set_dotted(&mut user, f.key, f.value.clone())?;
        }
        Self::from_table(&user, default_preset).map_err(|e| {
            let e = e.to_string();
            // a key the message names as a value (`key = ...`, `` `key` ``), not in a list
            let names = |k: &str| e.contains(&format!("{k} =")) || e.contains(&format!("`{k}`"));
            let mut from: Vec<String> = flags
                .iter()
                .filter(|f| names(f.key))
                .map(|f| format!("{} from {}", f.key, f.flag))
                .collect();
            if let Some(path) = file {
                let mut keys = vec![];
                crate::bounds::leaf_keys(&from_file, "", &mut keys);
                let named = keys
                    .iter()
                    .filter(|k| names(k) && !flags.iter().any(|f| f.key == k.as_str()));
                from.extend(named.map(|k| format!("{k} from {}", path.display())));
            }
            if from.is_empty() {
                let what = file.map_or(format!("the preset {default_preset}"), |p| {
                    p.display().to_string()
                });
                ScenarioError(format!("{what}: {e}"))
            } else {
                ScenarioError(format!("{e} ({})", from.join("; ")))
            }
        })
    }
}

#[cfg(test)]
mod tests;
