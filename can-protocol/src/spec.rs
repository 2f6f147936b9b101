//! The ID plan and every message's layout: the one table the codec, the DBC file and the
//! bus-load budget are all read from.

use crate::enums::{
    BusState, ControllerState, Drive, DriveCommand, DriveFault, DriveState, MissionAction, Node,
    ResetCause, SensorState, Trajectory,
};
use crate::signal::{union_mask, Signal};

/// The ID plan: 11-bit IDs, lower wins arbitration. Per-drive messages use four consecutive IDs
/// from the one given (FL, RL, FR, RR), the heartbeats `0x070 + node`.
pub mod id {
    /// Any node: the emergency stop (wins every arbitration).
    pub const EMERGENCY_STOP: u16 = 0x000;
    /// The controller's torque command.
    pub const TORQUE_COMMAND: u16 = 0x010;
    /// The drives' feedback, FL (+1 RL, +2 FR, +3 RR).
    pub const DRIVE_FEEDBACK: u16 = 0x020;
    /// The pose sensor's pose.
    pub const POSE: u16 = 0x030;
    /// The pose sensor's yaw rate.
    pub const YAW_RATE: u16 = 0x031;
    /// The controller's drive control, FL (+1 RL, +2 FR, +3 RR).
    pub const DRIVE_CONTROL: u16 = 0x040;
    /// The host's mission command.
    pub const MISSION_COMMAND: u16 = 0x050;
    /// The host's velocity set-point (velocity mode).
    pub const VELOCITY_COMMAND: u16 = 0x051;
    /// The controller's status.
    pub const CONTROLLER_STATUS: u16 = 0x060;
    /// The controller's link health: what it could not send or receive.
    pub const CONTROLLER_HEALTH: u16 = 0x061;
    /// The drives' heartbeats, FL (+1 RL, +2 FR, +3 RR).
    pub const DRIVE_STATUS: u16 = 0x070;
    /// The pose sensor's heartbeat.
    pub const SENSOR_STATUS: u16 = 0x074;
}

/// How often a message is sent; the bus-load budget counts each at this rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rate {
    /// Once per control cycle.
    EveryCycle,
    /// Periodically, Hz.
    Periodic(f32),
    /// On events, at most this often, Hz (the sender enforces it).
    Sporadic(f32),
}

/// Who sends a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sender {
    /// A single node.
    Node(Node),
    /// Each drive sends its own instance.
    EachDrive,
    /// Any node may send it.
    Any,
}

/// The layout of one message.
#[derive(Debug, PartialEq)]
pub struct MessageSpec {
    /// Name, as in the DBC file (per-drive messages add `_FL` ... `_RR`).
    pub name: &'static str,
    /// 11-bit CAN ID; for a per-drive message the ID of FL, followed by RL, FR, RR.
    pub id: u16,
    /// One instance per drive, on IDs `id + Drive::raw()`.
    pub per_drive: bool,
    /// Fixed data length, bytes.
    pub len: usize,
    /// Carries the E2E CRC (byte 0) and rolling counter (low nibble of byte 1).
    pub e2e: bool,
    /// Who sends it.
    pub sender: Sender,
    /// Who acts on it.
    pub receivers: &'static [Node],
    /// How often it is sent.
    pub rate: Rate,
    /// The payload's own signals (the E2E signals come on top, see [`E2E_SIGNALS`]).
    pub signals: &'static [Signal],
    /// What it is for (the DBC comment).
    pub comment: &'static str,
}

/// CRC-8 SAE J1850 over the ID (two bytes, little endian) and data bytes 1..len.
pub const CRC: Signal = Signal::unsigned(
    "E2E_CRC",
    0,
    8,
    1.0,
    "",
    "CRC-8 SAE J1850 over the 11-bit ID (2 bytes, little endian) and data bytes 1..DLC-1",
);
/// Rolling counter, +1 (mod 16) per frame sent on this ID.
pub const COUNTER: Signal = Signal::unsigned(
    "E2E_Counter",
    8,
    4,
    1.0,
    "",
    "rolling counter, +1 mod 16 per frame on this ID",
);
/// The E2E signals of every protected message.
pub const E2E_SIGNALS: [Signal; 2] = [CRC, COUNTER];

const ALL_NODES: &[Node] = &[
    Node::DriveFl,
    Node::DriveRl,
    Node::DriveFr,
    Node::DriveRr,
    Node::PoseSensor,
    Node::Controller,
    Node::Host,
];
const DRIVES: &[Node] = &[Node::DriveFl, Node::DriveRl, Node::DriveFr, Node::DriveRr];
const CONTROLLER: &[Node] = &[Node::Controller];
const CONTROLLER_HOST: &[Node] = &[Node::Controller, Node::Host];

// Emergency stop, ID 0x000.
/// The emergency stop's sending node.
pub const ESTOP_SOURCE: Signal =
    Signal::enumerated("Source", 0, 8, Node::NAMES, "node that sent the stop");

// Torque command, one frame for the four drives.
/// The torque command's four torques, FL, RL, FR, RR.
pub const TORQUE: [Signal; 4] = [
    torque_signal("Torque_FL", 16),
    torque_signal("Torque_RL", 28),
    torque_signal("Torque_FR", 40),
    torque_signal("Torque_RR", 52),
];
const fn torque_signal(name: &'static str, start: u32) -> Signal {
    Signal::signed(
        name,
        start,
        12,
        0.1,
        "N.m",
        "wheel torque set-point, + drives forward",
    )
}

// Drive feedback, every cycle.
// The 4 bits the state had are state (2 bits: 3 values), the speed's range flag and one more
// speed bit: the speed's range covers the motor's no-load speed (30 rad/s) with margin, and a
// speed beyond it is sent at the range end, flagged, instead of not at all.
/// The drive feedback's drive state.
pub const FEEDBACK_STATE: Signal =
    Signal::enumerated("State", 12, 2, DriveState::NAMES, "drive state");
/// The drive feedback's flag: the speed was past its range and is sent at the range end.
pub const FEEDBACK_SPEED_CLAMPED: Signal = Signal::enumerated(
    "SpeedClamped",
    14,
    1,
    &["InRange", "Clamped"],
    "the wheel speed was beyond the Speed range and is sent at its end: not to be trusted",
);
/// The drive feedback's wheel speed.
pub const FEEDBACK_SPEED: Signal = Signal::signed(
    "Speed",
    15,
    13,
    0.01,
    "rad/s",
    "wheel speed from the encoder, + forward",
);
/// The drive feedback's applied torque.
pub const FEEDBACK_TORQUE: Signal = Signal::signed(
    "Torque",
    28,
    12,
    0.1,
    "N.m",
    "torque the drive applies, + forward",
);

// Drive status, the drives' heartbeat.
/// The drive heartbeat's state.
pub const STATUS_STATE: Signal =
    Signal::enumerated("State", 12, 4, DriveState::NAMES, "drive state");
/// The drive heartbeat's latched fault.
pub const STATUS_FAULT: Signal = Signal::enumerated(
    "Fault",
    16,
    8,
    DriveFault::NAMES,
    "fault code, None unless Fault",
);
/// The drive heartbeat's wheel angle.
pub const STATUS_ANGLE: Signal = Signal::ranged(
    "Angle",
    24,
    16,
    false,
    1e-4,
    0,
    62832,
    "rad",
    "wheel angle within one revolution, [0, 2 pi], + forward",
);

// Drive control.
/// The drive control's command.
pub const DRIVE_COMMAND: Signal = Signal::enumerated(
    "Command",
    12,
    4,
    DriveCommand::NAMES,
    "requested drive transition",
);

// Pose.
/// The pose's heading.
pub const POSE_THETA: Signal = Signal::ranged(
    "Theta",
    12,
    16,
    true,
    1e-4,
    -31416,
    31416,
    "rad",
    "heading of the body x axis, [-pi, pi]",
);
/// The pose's X.
pub const POSE_X: Signal = Signal::signed("X", 28, 18, 0.00025, "m", "COM position, world X");
/// The pose's Y.
pub const POSE_Y: Signal = Signal::signed("Y", 46, 18, 0.00025, "m", "COM position, world Y");

// Yaw rate.
/// The yaw rate.
pub const YAW_RATE: Signal = Signal::signed("YawRate", 16, 16, 0.001, "rad/s", "yaw rate w");

// Pose sensor heartbeat.
/// The pose sensor heartbeat's state.
pub const SENSOR_STATE: Signal =
    Signal::enumerated("State", 12, 4, SensorState::NAMES, "pose sensor state");

// Mission command.
/// The mission command's action.
pub const MISSION_ACTION: Signal =
    Signal::enumerated("Action", 12, 4, MissionAction::NAMES, "what the host asks");
/// The mission command's trajectory.
pub const MISSION_TRAJECTORY: Signal = Signal::enumerated(
    "Trajectory",
    16,
    8,
    Trajectory::NAMES,
    "trajectory to select (0 unless Action = Select)",
);

// Velocity command (teleop).
/// The velocity command's longitudinal speed.
pub const SETPOINT_V: Signal = Signal::signed(
    "V",
    16,
    16,
    0.001,
    "m/s",
    "longitudinal speed set-point v, + forward (refused beyond the command limit)",
);
/// The velocity command's yaw rate.
pub const SETPOINT_W: Signal = Signal::signed(
    "W",
    32,
    16,
    0.001,
    "rad/s",
    "yaw rate set-point w, + counter-clockwise (refused beyond the command limit)",
);

// Controller status.
/// The controller status's state.
pub const CONTROLLER_STATE: Signal =
    Signal::enumerated("State", 12, 4, ControllerState::NAMES, "controller state");
/// The controller status's position error.
pub const POS_ERROR: Signal = Signal::unsigned(
    "PosError",
    16,
    16,
    0.001,
    "m",
    "tracking position error |e_p|",
);
/// The controller status's heading error.
pub const HEADING_ERROR: Signal = Signal::ranged(
    "HeadingError",
    32,
    16,
    false,
    1e-4,
    0,
    31416,
    "rad",
    "tracking heading error |e_theta|, [0, pi]",
);
/// The controller status's count of deadline overruns.
pub const OVERRUNS: Signal = Signal::unsigned(
    "DeadlineOverruns",
    48,
    16,
    1.0,
    "",
    "control deadlines missed since boot (saturates at 65535)",
);

/// The link health's reset cause.
pub const HEALTH_RESET: Signal = Signal::enumerated(
    "ResetCause",
    12,
    3,
    ResetCause::NAMES,
    "why the node last started",
);
/// The link health's FDCAN1 error state.
pub const HEALTH_BUS1: Signal = Signal::enumerated(
    "Fdcan1State",
    15,
    2,
    BusState::NAMES,
    "FDCAN1's error state",
);
/// The link health's FDCAN2 error state.
pub const HEALTH_BUS2: Signal = Signal::enumerated(
    "Fdcan2State",
    17,
    2,
    BusState::NAMES,
    "FDCAN2's error state (CiA 402 drives; error-active when unused)",
);
/// The link health's bus-off count.
pub const HEALTH_BUS_OFF: Signal = Signal::unsigned(
    "BusOffEvents",
    19,
    6,
    1.0,
    "",
    "times a bus went off since boot, both buses (saturates at 63)",
);
/// The link health's refused frames.
pub const HEALTH_TX_REFUSED: Signal = Signal::unsigned(
    "TxRefused",
    25,
    11,
    1.0,
    "",
    "frames the transmitters refused since boot (saturates at 2047)",
);
/// The link health's pushed-out frames.
pub const HEALTH_TX_PUSHED_OUT: Signal = Signal::unsigned(
    "TxPushedOut",
    36,
    10,
    1.0,
    "",
    "frames pushed out of a mailbox by a higher-priority one since boot (saturates at 1023)",
);
/// The link health's outbox overflows.
pub const HEALTH_OUTBOX: Signal = Signal::unsigned(
    "OutboxOverflows",
    46,
    8,
    1.0,
    "",
    "frames a period's outbox had no room for since boot (saturates at 255)",
);
/// The link health's receive-queue overflows.
pub const HEALTH_RX_OVERFLOWS: Signal = Signal::unsigned(
    "RxOverflows",
    54,
    10,
    1.0,
    "",
    "frames the receive queue had no room for since boot (saturates at 1023)",
);

/// Every message of the plan, in ID (priority) order.
pub const MESSAGES: [&MessageSpec; 12] = [
    &EMERGENCY_STOP,
    &TORQUE_COMMAND,
    &DRIVE_FEEDBACK,
    &POSE,
    &YAW_RATE_MSG,
    &DRIVE_CONTROL,
    &MISSION_COMMAND,
    &VELOCITY_COMMAND,
    &CONTROLLER_STATUS,
    &CONTROLLER_HEALTH,
    &DRIVE_STATUS,
    &SENSOR_STATUS,
];

/// The emergency stop.
pub const EMERGENCY_STOP: MessageSpec = MessageSpec {
    name: "EmergencyStop",
    id: id::EMERGENCY_STOP,
    per_drive: false,
    len: 1,
    e2e: false,
    sender: Sender::Any,
    receivers: ALL_NODES,
    rate: Rate::Sporadic(10.0),
    signals: &[ESTOP_SOURCE],
    comment: "zero torque now; any frame on this ID stops, whatever its payload",
};
/// The torque command.
pub const TORQUE_COMMAND: MessageSpec = MessageSpec {
    name: "TorqueCommand",
    id: id::TORQUE_COMMAND,
    per_drive: false,
    len: 8,
    e2e: true,
    sender: Sender::Node(Node::Controller),
    receivers: DRIVES,
    rate: Rate::EveryCycle,
    signals: &TORQUE,
    comment: "torque set-points of all four drives",
};
/// The drive feedback (per drive).
pub const DRIVE_FEEDBACK: MessageSpec = MessageSpec {
    name: "DriveFeedback",
    id: id::DRIVE_FEEDBACK,
    per_drive: true,
    len: 5,
    e2e: true,
    sender: Sender::EachDrive,
    receivers: CONTROLLER,
    rate: Rate::EveryCycle,
    signals: &[
        FEEDBACK_STATE,
        FEEDBACK_SPEED_CLAMPED,
        FEEDBACK_SPEED,
        FEEDBACK_TORQUE,
    ],
    comment:
        "state, speed (flagged when beyond its range) and torque of one drive, every control cycle",
};
/// The pose.
pub const POSE: MessageSpec = MessageSpec {
    name: "Pose",
    id: id::POSE,
    per_drive: false,
    len: 8,
    e2e: true,
    sender: Sender::Node(Node::PoseSensor),
    receivers: CONTROLLER,
    rate: Rate::Periodic(100.0),
    signals: &[POSE_THETA, POSE_X, POSE_Y],
    comment: "measured pose of the COM",
};
/// The yaw rate.
pub const YAW_RATE_MSG: MessageSpec = MessageSpec {
    name: "YawRate",
    id: id::YAW_RATE,
    per_drive: false,
    len: 4,
    e2e: true,
    sender: Sender::Node(Node::PoseSensor),
    receivers: CONTROLLER,
    rate: Rate::Periodic(100.0),
    signals: &[YAW_RATE],
    comment: "measured yaw rate",
};
/// The drive control (per drive).
pub const DRIVE_CONTROL: MessageSpec = MessageSpec {
    name: "DriveControl",
    id: id::DRIVE_CONTROL,
    per_drive: true,
    len: 2,
    e2e: true,
    sender: Sender::Node(Node::Controller),
    receivers: DRIVES,
    rate: Rate::Sporadic(10.0),
    signals: &[DRIVE_COMMAND],
    comment: "enable, disable or clear the fault of one drive",
};
/// The mission command.
pub const MISSION_COMMAND: MessageSpec = MessageSpec {
    name: "MissionCommand",
    id: id::MISSION_COMMAND,
    per_drive: false,
    len: 3,
    e2e: true,
    sender: Sender::Node(Node::Host),
    receivers: CONTROLLER,
    rate: Rate::Sporadic(10.0),
    signals: &[MISSION_ACTION, MISSION_TRAJECTORY],
    comment: "select a trajectory, start or stop tracking",
};
/// The velocity set-point of velocity mode, 10-50 Hz from the host (budgeted at 50).
pub const VELOCITY_COMMAND: MessageSpec = MessageSpec {
    name: "VelocityCommand",
    id: id::VELOCITY_COMMAND,
    per_drive: false,
    len: 6,
    e2e: true,
    sender: Sender::Node(Node::Host),
    receivers: CONTROLLER,
    rate: Rate::Periodic(50.0),
    signals: &[SETPOINT_V, SETPOINT_W],
    comment: "velocity mode: the (v, w) set-point, ramped by the node through its command limits; none valid for the deadman time (0.5 s) stops the robot",
};
/// The controller status.
pub const CONTROLLER_STATUS: MessageSpec = MessageSpec {
    name: "ControllerStatus",
    id: id::CONTROLLER_STATUS,
    per_drive: false,
    len: 8,
    e2e: true,
    sender: Sender::Node(Node::Controller),
    receivers: &[Node::Host],
    rate: Rate::Periodic(10.0),
    signals: &[CONTROLLER_STATE, POS_ERROR, HEADING_ERROR, OVERRUNS],
    comment: "controller state, tracking error and deadline overruns",
};
/// The controller's link health.
pub const CONTROLLER_HEALTH: MessageSpec = MessageSpec {
    name: "ControllerHealth",
    id: id::CONTROLLER_HEALTH,
    per_drive: false,
    len: 8,
    e2e: true,
    sender: Sender::Node(Node::Controller),
    receivers: &[Node::Host],
    rate: Rate::Periodic(1.0),
    signals: &[
        HEALTH_RESET,
        HEALTH_BUS1,
        HEALTH_BUS2,
        HEALTH_BUS_OFF,
        HEALTH_TX_REFUSED,
        HEALTH_TX_PUSHED_OUT,
        HEALTH_OUTBOX,
        HEALTH_RX_OVERFLOWS,
    ],
    comment: "why the node started, its buses' error states, and every frame it lost",
};
/// The drive heartbeat (per drive).
pub const DRIVE_STATUS: MessageSpec = MessageSpec {
    name: "DriveStatus",
    id: id::DRIVE_STATUS,
    per_drive: true,
    len: 5,
    e2e: true,
    sender: Sender::EachDrive,
    receivers: CONTROLLER_HOST,
    rate: Rate::Periodic(10.0),
    signals: &[STATUS_STATE, STATUS_FAULT, STATUS_ANGLE],
    comment: "heartbeat of one drive: state, fault code and wheel angle",
};
/// The pose sensor heartbeat.
pub const SENSOR_STATUS: MessageSpec = MessageSpec {
    name: "SensorStatus",
    id: id::SENSOR_STATUS,
    per_drive: false,
    len: 2,
    e2e: true,
    sender: Sender::Node(Node::PoseSensor),
    receivers: CONTROLLER_HOST,
    rate: Rate::Periodic(10.0),
    signals: &[SENSOR_STATE],
    comment: "heartbeat of the pose sensor",
};

impl MessageSpec {
    /// How many IDs (instances) the message has.
    pub const fn instances(&self) -> u16 {
        if self.per_drive {
            Drive::ALL.len() as u16
        } else {
            1
        }
    }

    /// The payload bits that signals use, E2E included; `None` if the layout is invalid
    /// (overlapping signals, or bits beyond the data length).
    pub const fn used_bits(&self) -> Option<u64> {
        let Some(payload) = union_mask(self.signals) else {
            return None;
        };
        let e2e = if self.e2e {
            CRC.mask() | COUNTER.mask()
        } else {
            0
        };
        if payload & e2e != 0 || self.len == 0 || self.len > 8 {
            return None;
        }
        let all = payload | e2e;
        if all >> (8 * self.len as u32 - 1) >> 1 != 0 {
            return None;
        }
        Some(all)
    }

    /// Where a standard ID sits in the plan: one lookup in a table built at compile time,
    /// the same time for every ID (a search of the plan in order took longer the later the
    /// ID's message; the cycle's six frames cost 61 instructions more on the Cortex-M4F).
    pub fn locate(id: u16) -> Option<Location> {
        let (index, instance, slot) = (*BY_ID.get(usize::from(id))?)?;
        let index = usize::from(index);
        Some(Location {
            spec: MESSAGES.get(index)?,
            used_bits: USED_BITS.get(index).copied().unwrap_or(u64::MAX),
            instance: u16::from(instance),
            slot: usize::from(slot),
        })
    }
}

/// A standard ID's place in the plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Location {
    /// The message whose ID it is.
    pub spec: &'static MessageSpec,
    /// The payload bits its signals use (see [`MessageSpec::used_bits`]).
    pub used_bits: u64,
    /// Which drive, for per-drive messages; 0 otherwise.
    pub instance: u16,
    /// Its index among all IDs of the plan, 0..[`SLOTS`].
    pub slot: usize,
}

/// How many IDs the plan has.
pub const SLOTS: usize = {
    let mut n = 0;
    let mut rest: &[&MessageSpec] = &MESSAGES;
    while let [spec, tail @ ..] = rest {
        n += spec.instances() as usize;
        rest = tail;
    }
    n
};

/// One past the plan's highest standard ID (the IDs are in priority order, checked below).
const ID_SPAN: usize = match MESSAGES.last() {
    Some(spec) => spec.id as usize + spec.instances() as usize,
    None => 0,
};

/// Per standard ID below [`ID_SPAN`]: its message's index in [`MESSAGES`], its instance and
/// its slot (the index among all IDs of the plan), or `None` for an ID outside the plan.
/// Built at compile time (an index out of bounds here is a compile error, not a panic).
#[allow(clippy::indexing_slicing)]
const BY_ID: [Option<(u8, u8, u8)>; ID_SPAN] = {
    let mut table = [None; ID_SPAN];
    let (mut k, mut slot) = (0, 0);
    while k < MESSAGES.len() {
        let spec = MESSAGES[k];
        let mut instance = 0;
        while instance < spec.instances() {
            let id = spec.id as usize + instance as usize;
            assert!(table[id].is_none(), "two messages on one ID");
            table[id] = Some((k as u8, instance as u8, slot as u8));
            instance += 1;
            slot += 1;
        }
        k += 1;
    }
    assert!(MESSAGES.len() <= 255 && SLOTS <= 255, "indices past u8");
    table
};

/// Each message's used bits, computed once at compile time (an index out of bounds here is a
/// compile error, not a panic).
#[allow(clippy::indexing_slicing)]
const USED_BITS: [u64; MESSAGES.len()] = {
    let mut used = [0; MESSAGES.len()];
    let mut k = 0;
    let mut rest: &[&MessageSpec] = &MESSAGES;
    while let [spec, tail @ ..] = rest {
        if let Some(bits) = spec.used_bits() {
            used[k] = bits;
        }
        k += 1;
        rest = tail;
    }
    used
};

/// Every layout checked at compile time: signals do not overlap, stay within the data length,
/// and every frame fits a classic 8-byte CAN frame; IDs are 11-bit and do not collide.
const _: () = {
    let mut rest: &[&MessageSpec] = &MESSAGES;
    while let [spec, tail @ ..] = rest {
        assert!(spec.used_bits().is_some(), "invalid message layout");
        let last = spec.id + spec.instances() - 1;
        assert!(last <= 0x7FF, "not an 11-bit ID");
        if let [next, ..] = tail {
            assert!(last < next.id, "IDs overlap or are not in priority order");
        }
        rest = tail;
    }
};
