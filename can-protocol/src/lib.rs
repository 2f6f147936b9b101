#![cfg_attr(not(test), no_std)]
#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod bus_load;
pub mod candump;
pub mod canopen;
pub mod dbc;
pub mod e2e;
pub mod enums;
pub mod error;
pub mod frame;
pub mod link;
pub mod message;
pub mod signal;
pub mod spec;

pub use enums::{
    BusState, ControllerState, Drive, DriveCommand, DriveFault, DriveState, MissionAction, Node,
    ResetCause, SensorState, Trajectory,
};
pub use error::{DecodeError, EncodeError, RxError, SequenceError};
pub use frame::CanFrame;
pub use link::{DecodedFrame, Received, Receiver, RxStats, Transmitter};
pub use message::{
    decode, encode, ControllerHealth, ControllerStatus, Decoded, DriveControl, DriveFeedback,
    DriveStatus, EmergencyStop, Message, MissionCommand, Pose, SensorStatus, TorqueCommand,
    VelocityCommand, YawRate,
};
pub use spec::MessageSpec;
