//! The bus section and the faults a scenario injects on it: what each node does wrong, and
//! when.

use crate::nodes::babbler::Babbler;
use crate::world::Patch;
use serde::{Deserialize, Serialize};

/// The bus and the simulated nodes on it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusSection {
    /// Bit rate, bit/s: frames beyond what a period carries wait for the next.
    pub bitrate_bps: f64,
    /// Pose and yaw-rate frames per second from the pose sensor.
    pub pose_rate_hz: f64,
    /// Pose sensor latency from measurement to the bus, s.
    pub pose_latency_s: f64,
    /// A drive without a valid torque command for this long zeroes its torque and faults, s.
    pub drive_watchdog_s: f64,
}

/// Faults to inject. Times are tracking time, s (t = 0 when tracking starts). The link's
/// rates are 0 when unset; every other fault is a table of its own, absent when unset.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSection {
    /// Share of frames lost on the bus, [0, 1].
    pub drop_rate: f64,
    /// Share of frames delivered with one data bit flipped, [0, 1].
    pub corrupt_rate: f64,
    /// Added latency of every frame, s.
    pub latency_s: f64,
    /// Extra latency per frame, uniform in [0, jitter_s], s.
    pub jitter_s: f64,
    /// This drive stops sending at `at_s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive_silent: Option<DriveAt>,
    /// This drive latches an over-current fault at `at_s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive_fault: Option<DriveAt>,
    /// The pose sensor measures nothing in [start_s, end_s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose_dropout: Option<Window>,
    /// The host sends an emergency stop at `at_s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub emergency_stop: Option<At>,
    /// The controller node dies at `at_s`: nothing it sends reaches the bus from then on, and
    /// the drives' command watchdogs must stop the robot. In-process only (on a real bus, stop
    /// the node).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_dead: Option<At>,
    /// The controller's transmitters refuse every frame in [start_s, end_s) (full mailboxes,
    /// as with no node to acknowledge them): the node drops and counts each one and never
    /// waits. In-process only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_tx_refused: Option<Window>,
    /// A node floods `id` with random frames at `rate_hz` in [start_s, end_s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub babbler: Option<Babbler>,
    /// A patch of ground where every friction coefficient is `mu_scale` times the plant's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patch: Option<Patch>,
    /// Not a fault, the recovery from one: the host sends MissionCommand::Reset at `at_s`
    /// (the controller takes it in SafeStop only) and Start again once the controller is Ready.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host_reset: Option<At>,
    /// With a route: its host stops streaming at `at_s` (and sends nothing more), so that the
    /// node's buffer runs dry, on whatever part of the route the robot is then. In velocity
    /// mode: it sends no more set-points, and the node's deadman stops the robot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host_silent: Option<At>,
    /// CiA 402 drives: this drive reboots at `at_s` (boot-up message, configuration lost).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive_reboot: Option<DriveAt>,
    /// CiA 402 drives: this drive sends no heartbeat from `at_s` on (its PDOs go on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive_heartbeat_lost: Option<DriveAt>,
    /// CiA 402 drives: this drive boots (its boot-up message) at `boot_at_s` after power-up.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive_late_boot: Option<LateBoot>,
    /// CiA 402 drives: this drive refuses SDO writes to `index` sub `sub` (abort 0x08000021,
    /// local control).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sdo_refused: Option<SdoRefused>,
}

/// A drive that boots late, s after power-up.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LateBoot {
    /// FL, RL, FR or RR.
    pub drive: can_protocol::Drive,
    pub boot_at_s: f64,
}

/// A drive that refuses writes to one object.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SdoRefused {
    /// FL, RL, FR or RR.
    pub drive: can_protocol::Drive,
    /// The object's index and sub-index.
    pub index: u16,
    pub sub: u8,
}

/// A fault of one drive at a time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveAt {
    /// FL, RL, FR or RR.
    pub drive: can_protocol::Drive,
    pub at_s: f64,
}

/// A fault at a time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct At {
    pub at_s: f64,
}

/// A fault over [start_s, end_s).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    pub start_s: f64,
    pub end_s: f64,
}

impl BusSection {
    pub const DEFAULT: Self = Self {
        bitrate_bps: 1e6,
        pose_rate_hz: 100.0,
        pose_latency_s: 0.002,
        drive_watchdog_s: 0.005,
    };
}
