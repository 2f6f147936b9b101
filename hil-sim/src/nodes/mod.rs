//! The bus nodes the simulator stands in for: four torque servo drives, the pose sensor, the
//! host, and a babbling node when a scenario injects one. Each speaks can-protocol through its
//! own transmitter and receiver, so a bad frame is rejected and counted by the node that
//! receives it, as on the robot.

pub mod babbler;
pub mod cia402;
pub mod drive;
pub mod host;
pub mod pose;

pub use drive::DriveNode;
pub use host::HostNode;
pub use pose::{PoseSensorNode, PoseSensorParams};
