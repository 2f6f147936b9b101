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
pub use host::{GoalWrite, HostNode, RouteStream, SetpointStream};
pub use pose::{PoseSensorNode, PoseSensorParams};

use can_protocol::canopen::layout::{self, Bus};
use can_protocol::canopen::Emcy;
use can_protocol::{CanFrame, DecodedFrame, Drive, DriveFault, DriveState, RxStats};
use cia402::Cia402DriveNode;

use crate::world::drive::{self as phys, DriveParams};

/// One control period as a node's `tick` sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Period {
    /// Its start, s.
    pub t_s: f64,
    /// Its length, s.
    pub len_s: f64,
    /// The node's 10 Hz status frame is due in it (native drives and the pose sensor).
    pub status: bool,
}

/// The drives' protocol in a scenario: can-protocol's own, or CANopen CiA 402.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum DriveProfileKind {
    /// can-protocol's messages, four drives on one bus.
    #[default]
    Native,
    /// CANopen CiA 402 in cyclic synchronous torque, two drives on each of two buses.
    Cia402,
}

/// One emulated drive of either profile.
pub enum SimDrive {
    Native(DriveNode),
    Cia402(Cia402DriveNode),
}

impl SimDrive {
    /// The drive of `drive` in `profile`, with the physics `params` and, natively, a command
    /// watchdog of `watchdog_s` (a CiA 402 drive has the RPDO deadline its master writes).
    pub fn new(
        profile: DriveProfileKind,
        drive: Drive,
        watchdog_s: f64,
        params: DriveParams,
    ) -> Self {
        match profile {
            DriveProfileKind::Native => Self::Native(DriveNode::new(drive, watchdog_s, params)),
            DriveProfileKind::Cia402 => Self::Cia402(Cia402DriveNode::new(
                drive,
                layout::drive_node(drive),
                params,
                0.0,
            )),
        }
    }

    pub fn drive(&self) -> Drive {
        match self {
            Self::Native(n) => n.drive,
            Self::Cia402(n) => n.drive,
        }
    }

    /// The bus it is on.
    pub fn bus(&self) -> Bus {
        match self {
            Self::Native(_) => Bus::Fdcan1,
            Self::Cia402(n) => Bus::of(n.drive),
        }
    }

    /// A frame seen on its bus at time `t`, s. `decoded` is the frame's native decode,
    /// shared by the drives that take it: the first to need it fills it.
    pub fn on_frame(&mut self, frame: &CanFrame, decoded: &mut Option<DecodedFrame>, t: f64) {
        match self {
            Self::Native(n) => n.on_frame(frame, decoded, t),
            Self::Cia402(n) => n.on_frame(frame, t),
        }
    }

    /// Its frames for `period`, appended to `out`, at wheel angle `phi_rad`.
    pub fn tick(&mut self, period: Period, phi_rad: f64, out: &mut Vec<CanFrame>) {
        match self {
            Self::Native(n) => n.tick(period, phi_rad, out),
            Self::Cia402(n) => n.tick(period.t_s, period.len_s, phi_rad, out),
        }
    }

    /// The torque loop.
    pub fn torque(&self) -> phys::Drive {
        match self {
            Self::Native(n) => n.torque,
            Self::Cia402(n) => n.torque,
        }
    }

    pub fn set_torque(&mut self, t: phys::Drive) {
        match self {
            Self::Native(n) => n.torque = t,
            Self::Cia402(n) => n.torque = t,
        }
    }

    /// Its state and fault, as the report names them: a CiA 402 drive is Enabled in
    /// Operation Enabled, Fault in Fault or Fault Reaction Active, else Disabled; its fault is
    /// its last EMCY's (over-current, or a lost command for an RPDO or heartbeat time-out).
    pub fn status(&self) -> (DriveState, DriveFault) {
        match self {
            Self::Native(n) => (n.state, n.fault),
            Self::Cia402(n) => {
                let state = n.state.drive_state();
                let fault = match n.last_emcy.map(|e| e.code) {
                    Some(Emcy::OVER_CURRENT) => DriveFault::OverCurrent,
                    Some(Emcy::RPDO_TIMEOUT | Emcy::HEARTBEAT) => DriveFault::CommandTimeout,
                    _ => DriveFault::None,
                };
                (state, fault)
            }
        }
    }

    /// The encoder speed of its last feedback, rad/s.
    pub fn last_speed_radps(&self) -> f64 {
        match self {
            Self::Native(n) => n.last_speed_radps,
            Self::Cia402(n) => n.last_speed_radps,
        }
    }

    /// From `t` on it sends nothing.
    pub fn silence_from(&mut self, t: f64) {
        match self {
            Self::Native(n) => n.silent_from_s = Some(t),
            Self::Cia402(n) => n.silent_from_s = Some(t),
        }
    }

    /// At `t` its power stage reports an over-current.
    pub fn over_current_at(&mut self, t: f64) {
        match self {
            Self::Native(n) => n.fault_at = Some((t, DriveFault::OverCurrent)),
            Self::Cia402(n) => n.fault_at_s = Some(t),
        }
    }

    /// The CiA 402 faults of a scenario (`None` for a native drive, which has none of them:
    /// the scenario's check refuses them there): the drive itself, to set them on.
    pub fn cia402_mut(&mut self) -> Option<&mut Cia402DriveNode> {
        match self {
            Self::Native(_) => None,
            Self::Cia402(n) => Some(n),
        }
    }

    /// Its receiver's counts.
    pub fn rx_stats(&self) -> RxStats {
        match self {
            Self::Native(n) => n.rx_stats(),
            Self::Cia402(n) => n.rx,
        }
    }

    /// Feedback frames sent with a clamped speed (native only).
    pub fn clamped_speeds(&self) -> u64 {
        match self {
            Self::Native(n) => n.clamped_speeds,
            Self::Cia402(_) => 0,
        }
    }
}
