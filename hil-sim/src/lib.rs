#![doc = include_str!("../README.md")]

pub mod drive;
pub mod metrics;
pub mod output;
pub mod plant;
pub mod plots;
pub mod rng;
pub mod scenario;
pub mod sim;
pub mod table;
