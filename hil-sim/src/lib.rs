#![doc = include_str!("../README.md")]

pub mod bus;
pub mod drive;
pub mod fault_table;
pub mod hil;
pub mod metrics;
pub mod nodes;
pub mod output;
pub mod plant;
pub mod plots;
pub mod rng;
pub mod scenario;
pub mod sim;
#[cfg(target_os = "linux")]
pub mod socket;
pub mod stopping;
pub mod table;
