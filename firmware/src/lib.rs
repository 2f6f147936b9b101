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

pub mod app;
pub mod brake;
pub mod estimator;

pub use app::{path_of, App, AppConfig, Outbox, StopCause};
pub use brake::{BrakeConfig, StopCategories, StopCategory};
