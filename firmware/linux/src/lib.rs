#![doc = include_str!("../README.md")]

pub mod clock;
pub mod flash;
pub mod socket;
