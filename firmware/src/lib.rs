#![cfg_attr(not(test), no_std)]
#![doc = include_str!("../README.md")]

pub mod app;
pub mod brake;
pub mod cia402;
pub mod estimator;
pub mod link;
pub mod mission;
pub mod node;
pub mod od;
pub mod params;
pub mod store;
pub mod stream;

pub use app::{path_of, App, AppConfig, DriveProfile, Outbox, StopCause};
pub use brake::{BrakeConfig, StopCategories, StopCategory};
pub use cia402::{Cia402Config, ConfigFailure};
pub use link::{LinkCounts, Outgoing, Sent, TrySend};
