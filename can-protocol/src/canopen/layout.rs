//! The bus layout of the CiA 402 profile: which drive is on which FDCAN, their node IDs, what
//! each PDO carries and how often, and the worst-case load of each bus, counted as
//! [`crate::bus_load`] counts the native schedule.
//!
//! Four drives on one 1 Mbit/s bus at 1 kHz do not fit: SYNC, four 4-byte RPDOs and four
//! 8-byte TPDOs take 975 bits a cycle, 97.5 % before any heartbeat. So the drives are on two
//! buses, two each: FL and RL on FDCAN1 with the pose sensor and the host, FR and RR on FDCAN2
//! with the host's emergency stop line. Each carries SYNC, two RPDOs and two TPDOs a cycle
//! (515 bits) and stays under [`crate::bus_load::MAX_LOAD`] with the heartbeats, EMCY, the
//! 10 Hz position TPDO and a 10 Hz SDO allowance for the host.

use super::pdo::{PdoMap, RPDO1, TPDO1, TPDO2};
use super::NodeId;
use crate::bus_load::{worst_case_bits, write_share_table, Mode, Share};
use crate::Drive;
use core::fmt;

/// What a drive does by itself when it loses the controller: its RPDO deadline passes, the
/// controller's heartbeat stops, or an NMT stop takes it out of Operational (0x6007, the abort
/// connection option code, which the master writes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum LostController {
    /// Quick stop (0x6007 = 3): the drive brakes its wheel down its own quick-stop ramp
    /// (0x605A = 2) to standstill, then disables. The robot stops within a bounded distance
    /// without any help.
    #[default]
    QuickStop,
    /// Disable voltage (0x6007 = 2): torque off at once and Switch On Disabled. The wheels
    /// coast: for a robot whose holding brakes close when its drives disable.
    TorqueOff,
}

impl LostController {
    /// Its 0x6007 value.
    pub const fn abort_connection(self) -> i16 {
        match self {
            Self::QuickStop => super::objects::ABORT_QUICK_STOP,
            Self::TorqueOff => super::objects::ABORT_DISABLE_VOLTAGE,
        }
    }
}

/// One of the board's CAN buses that the drives are on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum Bus {
    /// FDCAN1: FL and RL, the pose sensor, the host.
    Fdcan1,
    /// FDCAN2: FR and RR, the host's emergency stop.
    Fdcan2,
}

impl Bus {
    /// Both buses.
    pub const ALL: [Self; 2] = [Self::Fdcan1, Self::Fdcan2];

    /// The drives on it.
    pub const fn drives(self) -> [Drive; 2] {
        match self {
            Self::Fdcan1 => [Drive::Fl, Drive::Rl],
            Self::Fdcan2 => [Drive::Fr, Drive::Rr],
        }
    }

    /// The bus of a drive.
    pub const fn of(drive: Drive) -> Self {
        match drive {
            Drive::Fl | Drive::Rl => Self::Fdcan1,
            Drive::Fr | Drive::Rr => Self::Fdcan2,
        }
    }

    /// Its name on the board.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Fdcan1 => "FDCAN1",
            Self::Fdcan2 => "FDCAN2",
        }
    }
}

/// The drives' CANopen node IDs: FL 1, RL 2, FR 3, RR 4 (the paper's wheel order), set on the
/// drives by their DIP switches or their vendor tool.
pub const fn drive_node(drive: Drive) -> NodeId {
    NodeId(match drive {
        Drive::Fl => 1,
        Drive::Rl => 2,
        Drive::Fr => 3,
        Drive::Rr => 4,
    })
}

/// The drive at node `node`, if one of ours is (the inverse of [`drive_node`]).
pub fn drive_at(node: NodeId) -> Option<Drive> {
    Drive::ALL.iter().copied().find(|d| drive_node(*d) == node)
}

impl NodeId {
    /// The controller's own node ID on both buses: its heartbeat is 0x705.
    pub const MASTER: NodeId = NodeId(5);
}

/// The controller node's own SDO server (requests 0x600 + its node ID, answers 0x580 + it, on
/// FDCAN1): it answers at most this many requests a second, one a period at most, whatever
/// the client sends. Its share of each bus-load table is one request and one answer at this
/// rate: 30 pairs of 8-byte frames.
pub const NODE_SDO_ANSWERS_PER_S: f32 = 30.0;
/// In velocity mode the server answers at most this many a second: with the host's 50
/// set-points a second, the two keep within the path missions' share of the bus and its
/// headroom (route streaming is refused there; parameters can still be read and written).
pub const NODE_SDO_ANSWERS_PER_S_VELOCITY_MODE: f32 = 10.0;

/// The controller node's SDO server's shares of FDCAN1: on a path
/// ([`NODE_SDO_ANSWERS_PER_S`]) and in velocity mode
/// ([`NODE_SDO_ANSWERS_PER_S_VELOCITY_MODE`]).
pub fn node_sdo_shares() -> [Share; 2] {
    let master = u16::from(NodeId::MASTER.get());
    let ids = (0x580 + master, 0x600 + master);
    let name = "SDO of the controller node's server, request/answer pairs";
    [
        (NODE_SDO_ANSWERS_PER_S, Mode::Path),
        (NODE_SDO_ANSWERS_PER_S_VELOCITY_MODE, Mode::Velocity),
    ]
    .map(|(per_s, mode)| Share {
        mode,
        ..share(name, ids, 8, 2.0 * per_s, false)
    })
}

/// The controller's heartbeat period, ms (its producer time, 0x1017 on the board).
pub const MASTER_HEARTBEAT_MS: u16 = 20;
/// The drives' heartbeat consumer time for the controller, ms (0x1016 sub 1): three missed
/// heartbeats. A drive whose controller is silent that long takes its communication error
/// reaction (0x1029: Stopped, then 0x6007: quick stop).
pub const MASTER_HEARTBEAT_TIMEOUT_MS: u16 = 3 * MASTER_HEARTBEAT_MS;
/// The drives' heartbeat period, ms (0x1017 on each drive).
pub const DRIVE_HEARTBEAT_MS: u16 = 100;
/// How long the controller waits for a drive's heartbeat before it counts the drive lost, ms:
/// three periods.
pub const DRIVE_HEARTBEAT_TIMEOUT_MS: u16 = 3 * DRIVE_HEARTBEAT_MS;
/// RPDO deadline, ms (0x1400 sub 5, the event timer): a drive that has had no torque command
/// for this long quick-stops by itself and sends EMCY 0x8250.
pub const RPDO_DEADLINE_MS: u16 = 5;
/// TPDO2 (position) every this many SYNCs: 10 Hz at 1 kHz.
pub const TPDO2_EVERY_SYNCS: u8 = 100;

/// The control rate the layout is counted at, Hz.
pub const CONTROL_HZ: f32 = 1000.0;

fn share(name: &'static str, ids: (u16, u16), len: usize, per_s: f32, per_cycle: bool) -> Share {
    Share {
        name,
        ids,
        len,
        bits: worst_case_bits(len, false),
        frames_per_s: per_s,
        per_cycle,
        mode: Mode::Always,
    }
}

fn map_len(entries: &[super::pdo::MapEntry]) -> usize {
    PdoMap::new(entries).map_or(8, |m| m.len())
}

/// Every flow on `bus` at `control_hz`, sporadic ones at the rate their senders are held to.
pub fn schedule(bus: Bus, control_hz: f32) -> impl Iterator<Item = Share> {
    let [a, b] = bus.drives().map(|d| u16::from(drive_node(d).get()));
    let ids = |base: u16| (base + a, base + b);
    let master = u16::from(NodeId::MASTER.get());
    let drive_hb = 1000.0 / f32::from(DRIVE_HEARTBEAT_MS);
    let master_hb = 1000.0 / f32::from(MASTER_HEARTBEAT_MS);
    let position_hz = control_hz / f32::from(TPDO2_EVERY_SYNCS);
    let common = [
        share("SYNC", (0x080, 0x080), 0, control_hz, true),
        share(
            "RPDO1 controlword, target torque",
            ids(0x200),
            map_len(&RPDO1),
            2.0 * control_hz,
            true,
        ),
        share(
            "TPDO1 statusword, torque, velocity",
            ids(0x180),
            map_len(&TPDO1),
            2.0 * control_hz,
            true,
        ),
        share(
            "TPDO2 position",
            ids(0x280),
            map_len(&TPDO2),
            2.0 * position_hz,
            false,
        ),
        share("EMCY, <= 10 Hz", ids(0x080), 8, 20.0, false),
        share("drive heartbeat", ids(0x700), 1, 2.0 * drive_hb, false),
        share(
            "controller heartbeat",
            (0x700 + master, 0x700 + master),
            1,
            master_hb,
            false,
        ),
        share(
            "NMT (host stop, master), <= 10 Hz",
            (0x000, 0x000),
            2,
            10.0,
            false,
        ),
        share(
            "SDO request + response, host, <= 10 Hz",
            ids(0x580),
            8,
            20.0,
            false,
        ),
    ];
    // the pose sensor and the host's native frames (can_protocol's IDs under 0x080) on FDCAN1
    let native: &[(&'static str, u16, usize, f32)] = match bus {
        Bus::Fdcan1 => &[
            ("Pose", 0x030, 8, 100.0),
            ("YawRate", 0x031, 4, 100.0),
            ("MissionCommand, <= 10 Hz", 0x050, 3, 10.0),
            ("VelocityCommand", 0x051, 6, crate::bus_load::VELOCITY_HZ),
            ("ControllerStatus", 0x060, 8, 10.0),
            ("ControllerHealth", 0x061, 8, 1.0),
            ("SensorStatus", 0x074, 2, 10.0),
        ],
        Bus::Fdcan2 => &[],
    };
    let node_sdo = match bus {
        Bus::Fdcan1 => Some(node_sdo_shares()),
        Bus::Fdcan2 => None,
    };
    common
        .into_iter()
        .chain(native.iter().map(|&(name, id, len, hz)| Share {
            mode: Mode::of(id),
            ..share(name, (id, id), len, hz, false)
        }))
        .chain(node_sdo.into_iter().flatten())
}

/// Worst-case load of `bus` at `control_hz` on `bitrate`, as a fraction (the busier of path
/// missions and velocity mode, [`Mode`]).
pub fn load(bus: Bus, control_hz: f32, bitrate: f32) -> f32 {
    let (cycle, fixed) = crate::bus_load::worst_bits(schedule(bus, control_hz));
    (cycle + fixed) / bitrate
}

/// The README's CiA 402 load section: each bus's flows at 1 kHz on 1 Mbit/s, its load, and the
/// one-bus layout it replaces.
pub fn write_report(w: &mut impl fmt::Write) -> fmt::Result {
    for bus in Bus::ALL {
        let [a, b] = bus.drives();
        writeln!(
            w,
            "{} ({} node {}, {} node {}), 1 Mbit/s, 1 kHz:",
            bus.name(),
            a.name(),
            drive_node(a).get(),
            b.name(),
            drive_node(b).get()
        )?;
        writeln!(w)?;
        let header = ["COB-IDs", "flow"];
        write_share_table(w, header, schedule(bus, CONTROL_HZ), |_, _, _| Ok(()))?;
        writeln!(w)?;
        writeln!(
            w,
            "- worst-case load {:.1} % (budget {:.0} %)",
            100.0 * load(bus, CONTROL_HZ, 1e6),
            100.0 * crate::bus_load::MAX_LOAD
        )?;
        writeln!(w)?;
    }
    let one_bus =
        worst_case_bits(0, false) + 4 * (worst_case_bits(4, false) + worst_case_bits(8, false));
    writeln!(
        w,
        "All four drives on one bus would take {one_bus} bits a cycle for SYNC and PDOs alone: {:.1} % at 1 kHz on 1 Mbit/s.",
        one_bus as f32 * CONTROL_HZ / 1e4
    )
}

/// What the master checks in a value it reads while configuring a drive.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Expect {
    /// 0x1000: device profile 402 in bits 0-15.
    Profile402,
    /// 0x6076: the rated torque, mN m, > 0 (the per-mille conversion needs it).
    RatedTorque,
    /// Logged, not checked (vendor ID, product code).
    Any,
}

/// One step of configuring a drive by SDO.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ConfigStep {
    /// Read an entry and check it.
    Read {
        /// The entry.
        index: u16,
        /// Its sub-index.
        sub: u8,
        /// What it must be.
        expect: Expect,
    },
    /// Write an entry.
    Write(super::SdoRequest),
}

/// The PDOs of `drive`, as the master sets them up: RPDO1 synchronous with the RPDO deadline,
/// TPDO1 on every SYNC, TPDO2 every [`TPDO2_EVERY_SYNCS`].
pub fn pdo_configs(drive: Drive) -> [super::pdo::PdoConfig; 3] {
    use super::pdo::PdoConfig;
    use super::{Function, PdoNumber};
    let node = drive_node(drive);
    let map = |e: &[super::pdo::MapEntry]| PdoMap::new(e).unwrap_or_default();
    [
        PdoConfig {
            pdo: Function::Rpdo(PdoNumber::P1, node),
            map: map(&RPDO1),
            transmission: super::objects::EVERY_SYNC,
            event_timer_ms: RPDO_DEADLINE_MS,
        },
        PdoConfig {
            pdo: Function::Tpdo(PdoNumber::P1, node),
            map: map(&TPDO1),
            transmission: super::objects::EVERY_SYNC,
            event_timer_ms: 0,
        },
        PdoConfig {
            pdo: Function::Tpdo(PdoNumber::P2, node),
            map: map(&TPDO2),
            transmission: TPDO2_EVERY_SYNCS,
            event_timer_ms: 0,
        },
    ]
}

/// Steps [`config_step`] has at most.
pub const MAX_CONFIG_STEPS: usize = 4 + 3 * super::pdo::PdoConfig::MAX_WRITES + 7;

/// The `k`-th step of configuring `drive` (`None` past the last), `max_torque_per_mille` the
/// 0x6072 limit (the firmware's torque limit over the rated torque it read in step 3), `lost`
/// what it does without the controller: identify it (0x1000, 0x1018, 0x6076), map its PDOs,
/// cyclic synchronous torque, the torque limit, the quick stop by ramp, `lost` on a lost
/// connection, Stopped on a communication error, the controller's heartbeat consumed, its own
/// heartbeat produced.
pub fn config_step(
    drive: Drive,
    k: usize,
    max_torque_per_mille: u16,
    lost: LostController,
) -> Option<ConfigStep> {
    use super::objects as o;
    use super::sdo::SdoValue;
    use super::SdoRequest;
    let read = |index, sub, expect| Some(ConfigStep::Read { index, sub, expect });
    let write = |index, sub, value| {
        Some(ConfigStep::Write(SdoRequest::Download {
            index,
            sub,
            value,
        }))
    };
    let pdos = pdo_configs(drive);
    let pdo_total: usize = pdos.iter().map(|c| c.writes()).sum();
    match k {
        0 => read(o::DEVICE_TYPE, 0, Expect::Profile402),
        1 => read(o::IDENTITY, 1, Expect::Any),
        2 => read(o::IDENTITY, 2, Expect::Any),
        3 => read(o::RATED_TORQUE, 0, Expect::RatedTorque),
        k if k < 4 + pdo_total => {
            let mut j = k - 4;
            for c in &pdos {
                if j < c.writes() {
                    return c.write(j).map(ConfigStep::Write);
                }
                j -= c.writes();
            }
            None
        }
        k => {
            let consumer =
                u32::from(NodeId::MASTER.get()) << 16 | u32::from(MASTER_HEARTBEAT_TIMEOUT_MS);
            match k - 4 - pdo_total {
                0 => write(o::MODES_OF_OPERATION, 0, SdoValue::u8(o::MODE_CST as u8)),
                1 => write(o::MAX_TORQUE, 0, SdoValue::u16(max_torque_per_mille)),
                2 => write(o::QUICK_STOP_OPTION, 0, SdoValue::u16(2)),
                3 => write(
                    o::ABORT_CONNECTION,
                    0,
                    SdoValue::u16(lost.abort_connection() as u16),
                ),
                4 => write(o::ERROR_BEHAVIOUR, 1, SdoValue::u8(o::ERROR_TO_STOPPED)),
                5 => write(o::HEARTBEAT_CONSUMER, 1, SdoValue::u32(consumer)),
                6 => write(o::HEARTBEAT_PRODUCER, 0, SdoValue::u16(DRIVE_HEARTBEAT_MS)),
                _ => None,
            }
        }
    }
}
