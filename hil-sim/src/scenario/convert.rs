//! What a scenario gives the rest of the rig: the world's physics, the node's parameters, the
//! controller's configuration, the metrics' set-up, and a planned route to follow.

use super::{Expect, Initial, Scenario, ScenarioError, ARRIVE_AND_HOLD_S, STARTUP_LIMIT_S};
use crate::metrics::{Case, RunInfo, RunSetup};
use crate::world::{DriveLag, Physics};
use controller_core::ControllerConfig;
use firmware::params::{NodeParams, ProfileKind};

impl Scenario {
    /// The simulated world of this scenario.
    pub fn physics(&self) -> Physics {
        let h_s = 1.0 / self.control_rate_hz / self.plant_steps_per_tick as f64;
        Physics {
            h_s,
            lag: DriveLag::new(&self.drive, h_s),
            vehicle: self.vehicle,
            tyre: self.plant.tyre,
            perturbation: self.perturbation,
            model: self.plant.model,
            drive: self.drive,
            disturbance: self.disturbance,
            patch: self.faults.patch,
            steps_per_tick: self.plant_steps_per_tick,
        }
    }

    /// What the summary needs to know of this run.
    pub fn setup(&self) -> RunSetup {
        RunSetup {
            info: RunInfo {
                preset: self.preset.clone(),
                controller: self.controller,
                perturbation: self.perturbation,
                plant: self.plant.model,
                duration_s: self.duration_s,
                control_rate_hz: self.control_rate_hz,
                case: Case::of(self.noise.is_set(), self.disturbance.is_set()),
            },
            vehicle: self.vehicle,
            force_limit_n: self.tuning.velocity.force.limit,
            tau_max_nm: self.tuning.velocity.tau_max,
            disturbance_start_s: self
                .disturbance
                .is_set()
                .then_some(self.disturbance.start_s),
        }
    }

    /// Plant steps the run takes at most: ticks including the start-up limit, times
    /// `plant_steps_per_tick`.
    pub fn plant_steps(&self) -> f64 {
        (self.duration_s + STARTUP_LIMIT_S)
            * self.control_rate_hz
            * self.plant_steps_per_tick as f64
    }

    /// The controller node's parameter set of this scenario: what a commissioning tool writes
    /// to the node (`firmware::params`), checked by [`Scenario::validate`].
    pub fn node_params(&self) -> NodeParams {
        NodeParams {
            controller: self.controller,
            vehicle: self.vehicle,
            tuning: self.tuning,
            traction: self.traction,
            wheel_speed_max_radps: self.drive.no_load_speed_radps as f32,
            dt: (1.0 / self.control_rate_hz) as f32,
            profile: match self.drive_profile {
                crate::nodes::DriveProfileKind::Native => ProfileKind::Native,
                crate::nodes::DriveProfileKind::Cia402 => ProfileKind::Cia402,
            },
            cia402: firmware::Cia402Config {
                tau_max_nm: self.drive.tau_max_nm as f32,
                lost_controller: self.on_lost_controller,
                ..firmware::Cia402Config::DEFAULT
            },
            ..NodeParams::DEFAULT
        }
    }

    /// The controller node this scenario runs, on its path.
    pub fn app_config(&self) -> firmware::AppConfig {
        let mut c = firmware::AppConfig::from_params(&self.node_params());
        c.controller.path = self.trajectory;
        c
    }

    /// The controller this scenario runs (checked by [`Scenario::validate`] and
    /// [`controller_core::Controller::new`]).
    pub fn controller_config(&self) -> Result<ControllerConfig, ScenarioError> {
        Ok(self.app_config().controller)
    }

    /// The bounds the node checks a route against: its command limits.
    pub fn route_limits(&self) -> Result<controller_core::route::RouteLimits, ScenarioError> {
        Ok(controller_core::route::RouteLimits::within(
            &self.controller_config()?.commands,
        ))
    }

    /// The outcome it expects, `Auto` resolved.
    pub fn expected(&self) -> Expect {
        let route = self.route.as_ref();
        match self.expect {
            // a host that falls silent mid-route leaves the node to run dry
            Expect::Auto if route.is_some() && self.faults.host_silent.is_some() => {
                Expect::UnderrunStop
            }
            Expect::Auto if self.teleop.is_some() && self.faults.host_silent.is_some() => {
                Expect::DeadmanStop
            }
            Expect::Auto if self.goal.is_some() || route.is_some_and(|r| r.has_goal()) => {
                Expect::Arrive
            }
            Expect::Auto => Expect::Track,
            e => e,
        }
    }

    /// Follows `route`: for its duration and [`ARRIVE_AND_HOLD_S`] more when it ends at a
    /// goal, from its first knot when `start_on_it`.
    pub fn follow(&mut self, route: crate::route::PlannedRoute, start_on_it: bool) {
        if start_on_it {
            let [x_m, y_m, theta_rad] = route.start_pose(self.vehicle.d);
            self.initial = Initial {
                x_m,
                y_m,
                theta_rad,
            };
        }
        let hold = if route.has_goal() {
            ARRIVE_AND_HOLD_S
        } else {
            0.0
        };
        self.duration_s = route.summary.duration_s + hold;
        self.route = Some(route);
    }
}
