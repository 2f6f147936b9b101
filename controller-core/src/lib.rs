#![cfg_attr(not(test), no_std)]
#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod controller;
pub mod kinematic;
pub mod math;
pub mod model;
pub mod params;
pub mod posture;
pub mod presets;
pub mod range;
pub mod robust;
pub mod route;
pub mod traction;
pub mod trajectory;
pub mod velocity;

pub use controller::{
    Controller, ControllerConfig, ControllerState, Diagnostics, Field, InputLimits, Measurement,
    Step, StepError,
};
pub use kinematic::{KinematicLaw, OrientingLaw, RobotState};
pub use params::VehicleParams;
pub use presets::ControllerKind;
pub use range::{ConfigError, Range};
pub use trajectory::{Path, Reference};
