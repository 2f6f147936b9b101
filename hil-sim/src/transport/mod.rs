//! How the controller is reached: `direct` (controller-core called in the loop, no bus),
//! `memory` (the firmware application on an in-memory bus, in lockstep), `socketcan` (a
//! controller node on a real or virtual CAN interface). The bus transports share `crate::rig`.

pub mod commission;
pub mod direct;
pub mod link;
pub mod memory;
#[cfg(target_os = "linux")]
pub mod socketcan;
