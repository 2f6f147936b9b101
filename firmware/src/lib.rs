#![cfg_attr(not(test), no_std)]
#![doc = include_str!("../README.md")]
// No panicking paths in the node (the tests may unwrap).
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::indexing_slicing,
        clippy::panic
    )
)]

#[cfg(feature = "std")]
extern crate std;

pub mod app;
pub mod brake;
/// Fixed-rate loops on Linux (the Linux twin and the simulator's real-time clock).
#[cfg(feature = "std")]
pub mod clock;
pub mod estimator;
/// Opening a SocketCAN interface (the Linux twin and the simulator).
#[cfg(feature = "socketcan")]
pub mod socket;

pub use app::{path_of, App, AppConfig, Outbox, StopCause};
pub use brake::{BrakeConfig, StopCategories, StopCategory};
