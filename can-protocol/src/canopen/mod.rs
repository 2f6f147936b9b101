//! CANopen (CiA 301) and its CiA 402 drive profile: what a master needs to configure and drive
//! off-the-shelf torque servo drives, and what an emulated drive needs to answer it. `no_std`,
//! no heap, no panics on any frame.
//!
//! - [`Function`]: the predefined connection set (COB-ID = function code + node ID);
//! - [`nmt`]: network management commands and the heartbeat / boot-up states;
//! - [`emcy`]: emergency messages;
//! - [`sdo`]: expedited SDO requests and responses, abort codes, and a client that checks
//!   each answer against its request;
//! - [`sdo_server`]: an SDO server, expedited and segmented, over a node's own dictionary;
//!   [`sdo_segments`]: a client's frames of the same transfers;
//! - [`pdo`]: mapping entries, the PDO maps of our drives, packing and unpacking;
//! - [`cia402`]: controlword commands, the statusword's state, the state machine both ways;
//! - [`objects`]: the object dictionary indexes used here;
//! - [`layout`]: which drive is on which bus, node IDs, heartbeat and deadline times, and the
//!   worst-case load of each bus.
//!
//! [`decode`] turns any classic frame into a typed [`Message`] or a typed [`CanOpenError`];
//! [`encode`] is its inverse, and `decode(encode(m)) == m` for every message (property test).

pub mod cia402;
pub mod emcy;
pub mod layout;
pub mod nmt;
pub mod objects;
pub mod pdo;
pub mod sdo;
pub mod sdo_segments;
pub mod sdo_server;

use core::fmt;
use embedded_can::{Frame, Id, StandardId};

pub use emcy::Emcy;
pub use nmt::{NmtCommand, NmtState};
pub use sdo::{SdoAbort, SdoRequest, SdoResponse};

/// A CANopen node ID, 1 to 127.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct NodeId(u8);

impl NodeId {
    /// The node `id`, or `None` outside 1..=127.
    pub const fn new(id: u8) -> Option<Self> {
        if id >= 1 && id <= 127 {
            Some(Self(id))
        } else {
            None
        }
    }

    /// Its number.
    pub const fn get(self) -> u8 {
        self.0
    }
}

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "node {}", self.0)
    }
}

/// Which PDO of a node, 1 to 4 (the predefined connection set has four each way).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PdoNumber {
    /// PDO 1.
    P1,
    /// PDO 2.
    P2,
    /// PDO 3.
    P3,
    /// PDO 4.
    P4,
}

impl PdoNumber {
    /// 0 to 3: the offset of its communication and mapping objects (0x1400 + offset, ...).
    pub const fn offset(self) -> u16 {
        match self {
            Self::P1 => 0,
            Self::P2 => 1,
            Self::P3 => 2,
            Self::P4 => 3,
        }
    }

    const fn from_offset(k: u16) -> Option<Self> {
        match k {
            0 => Some(Self::P1),
            1 => Some(Self::P2),
            2 => Some(Self::P3),
            3 => Some(Self::P4),
            _ => None,
        }
    }
}

/// A connection of the predefined connection set, and the COB-ID it uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Function {
    /// Network management, 0x000.
    Nmt,
    /// SYNC, 0x080.
    Sync,
    /// A node's emergency message, 0x080 + node.
    Emcy(NodeId),
    /// A transmit PDO (node to master): 0x180, 0x280, 0x380, 0x480 + node.
    Tpdo(PdoNumber, NodeId),
    /// A receive PDO (master to node): 0x200, 0x300, 0x400, 0x500 + node.
    Rpdo(PdoNumber, NodeId),
    /// An SDO response (server to client), 0x580 + node.
    SdoResponse(NodeId),
    /// An SDO request (client to server), 0x600 + node.
    SdoRequest(NodeId),
    /// Heartbeat and boot-up, 0x700 + node.
    Heartbeat(NodeId),
}

impl Function {
    /// Its 11-bit COB-ID.
    pub const fn cob_id(self) -> u16 {
        match self {
            Self::Nmt => 0x000,
            Self::Sync => 0x080,
            Self::Emcy(id) => 0x080 + id.0 as u16,
            Self::Tpdo(p, id) => 0x180 + 0x100 * p.offset() + id.0 as u16,
            Self::Rpdo(p, id) => 0x200 + 0x100 * p.offset() + id.0 as u16,
            Self::SdoResponse(id) => 0x580 + id.0 as u16,
            Self::SdoRequest(id) => 0x600 + id.0 as u16,
            Self::Heartbeat(id) => 0x700 + id.0 as u16,
        }
    }

    /// The connection of an 11-bit COB-ID, or `None` for one outside the predefined set
    /// (TIME 0x100, the LSS range 0x7E4/0x7E5, node 0 of a per-node function).
    pub const fn of_cob_id(cob_id: u16) -> Option<Self> {
        let code = cob_id & 0x780;
        let node = match NodeId::new((cob_id & 0x7F) as u8) {
            Some(node) => node,
            None => {
                return match cob_id {
                    0x000 => Some(Self::Nmt),
                    0x080 => Some(Self::Sync),
                    _ => None,
                }
            }
        };
        match code {
            0x080 => Some(Self::Emcy(node)),
            0x180 | 0x280 | 0x380 | 0x480 => match PdoNumber::from_offset((code - 0x180) / 0x100) {
                Some(p) => Some(Self::Tpdo(p, node)),
                None => None,
            },
            0x200 | 0x300 | 0x400 | 0x500 => match PdoNumber::from_offset((code - 0x200) / 0x100) {
                Some(p) => Some(Self::Rpdo(p, node)),
                None => None,
            },
            0x580 => Some(Self::SdoResponse(node)),
            0x600 => Some(Self::SdoRequest(node)),
            0x700 => Some(Self::Heartbeat(node)),
            _ => None,
        }
    }
}

/// One CANopen message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Message {
    /// An NMT command to one node, or to all (`node: None`).
    Nmt {
        /// The command.
        command: NmtCommand,
        /// The node it is for; `None`: every node.
        node: Option<NodeId>,
    },
    /// SYNC without a counter.
    Sync,
    /// A node's emergency message.
    Emcy(NodeId, Emcy),
    /// A node's heartbeat, or its boot-up message ([`NmtState::BootUp`]).
    Heartbeat(NodeId, NmtState),
    /// An SDO request to a node's server.
    SdoRequest(NodeId, SdoRequest),
    /// An SDO response from a node's server.
    SdoResponse(NodeId, SdoResponse),
    /// A transmit PDO (node to master), its bytes as sent (their meaning is its mapping).
    Tpdo(PdoNumber, NodeId, PdoData),
    /// A receive PDO (master to node), its bytes as sent.
    Rpdo(PdoNumber, NodeId, PdoData),
}

/// Up to 8 bytes of a PDO.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PdoData {
    bytes: [u8; 8],
    len: u8,
}

impl PdoData {
    /// The first `data.len()` bytes, or `None` over 8.
    pub fn new(data: &[u8]) -> Option<Self> {
        let mut bytes = [0; 8];
        bytes.get_mut(..data.len())?.copy_from_slice(data);
        Some(Self {
            bytes,
            len: data.len() as u8,
        })
    }

    /// Its bytes.
    pub fn as_slice(&self) -> &[u8] {
        self.bytes.get(..usize::from(self.len)).unwrap_or(&[])
    }
}

/// Why a frame is no CANopen message of ours, or a message could not be sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CanOpenError {
    /// An extended ID: CANopen's predefined set uses 11-bit IDs only.
    ExtendedId {
        /// The 29-bit ID.
        id: u32,
    },
    /// A remote frame (CiA 301 recommends against them; we use none).
    RemoteFrame {
        /// The ID.
        cob_id: u16,
    },
    /// An ID outside the predefined connection set.
    UnknownCobId {
        /// The ID.
        cob_id: u16,
    },
    /// The frame's length does not fit its function.
    Length {
        /// The ID.
        cob_id: u16,
        /// Its length.
        len: usize,
        /// The length the function has (for an SDO, for a heartbeat, ...).
        expected: usize,
    },
    /// An NMT command byte CiA 301 does not define.
    UnknownNmtCommand {
        /// The byte.
        command: u8,
    },
    /// NMT addressed to node 128-255.
    NmtNode {
        /// The byte.
        node: u8,
    },
    /// A heartbeat state byte CiA 301 does not define.
    UnknownNmtState {
        /// The node.
        node: NodeId,
        /// The byte.
        state: u8,
    },
    /// An SDO command specifier we do not take: segmented and block transfers, expedited
    /// ones without their size, or a reserved one.
    UnsupportedSdo {
        /// The node.
        node: NodeId,
        /// The command byte.
        command: u8,
    },
    /// The frame type refused the ID or the data.
    FrameRejected {
        /// The ID.
        cob_id: u16,
    },
}

impl fmt::Display for CanOpenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ExtendedId { id } => write!(f, "extended ID {id:#010x}: CANopen uses 11-bit IDs"),
            Self::RemoteFrame { cob_id } => write!(f, "remote frame on {cob_id:#05x}"),
            Self::UnknownCobId { cob_id } => {
                write!(
                    f,
                    "COB-ID {cob_id:#05x} is outside the predefined connection set"
                )
            }
            Self::Length {
                cob_id,
                len,
                expected,
            } => write!(
                f,
                "{cob_id:#05x}: {len} bytes where the function has {expected}"
            ),
            Self::UnknownNmtCommand { command } => {
                write!(f, "NMT command {command:#04x} is not defined")
            }
            Self::NmtNode { node } => write!(f, "NMT addressed to node {node}, over 127"),
            Self::UnknownNmtState { node, state } => {
                write!(f, "{node}: heartbeat state {state:#04x} is not defined")
            }
            Self::UnsupportedSdo { node, command } => {
                write!(
                    f,
                    "{node}: SDO command byte {command:#04x} is not one we take"
                )
            }
            Self::FrameRejected { cob_id } => write!(f, "the frame type rejected {cob_id:#05x}"),
        }
    }
}

impl core::error::Error for CanOpenError {}

fn length(cob_id: u16, data: &[u8], expected: usize) -> Result<(), CanOpenError> {
    if data.len() == expected {
        Ok(())
    } else {
        Err(CanOpenError::Length {
            cob_id,
            len: data.len(),
            expected,
        })
    }
}

fn pdo_data(cob_id: u16, data: &[u8]) -> Result<PdoData, CanOpenError> {
    PdoData::new(data).ok_or(CanOpenError::Length {
        cob_id,
        len: data.len(),
        expected: 8,
    })
}

/// The message of a frame. A PDO is any length up to 8 (its mapping says what it must be:
/// [`pdo::PdoMap::unpack`] checks it).
pub fn decode(frame: &impl Frame) -> Result<Message, CanOpenError> {
    let cob_id = match frame.id() {
        Id::Standard(id) => id.as_raw(),
        Id::Extended(id) => return Err(CanOpenError::ExtendedId { id: id.as_raw() }),
    };
    if frame.is_remote_frame() {
        return Err(CanOpenError::RemoteFrame { cob_id });
    }
    let data = frame.data();
    let function = Function::of_cob_id(cob_id).ok_or(CanOpenError::UnknownCobId { cob_id })?;
    match function {
        Function::Nmt => {
            let &[command, node] = data else {
                return Err(CanOpenError::Length {
                    cob_id,
                    len: data.len(),
                    expected: 2,
                });
            };
            let command = NmtCommand::from_byte(command)
                .ok_or(CanOpenError::UnknownNmtCommand { command })?;
            let node = match node {
                0 => None,
                n => Some(NodeId::new(n).ok_or(CanOpenError::NmtNode { node: n })?),
            };
            Ok(Message::Nmt { command, node })
        }
        Function::Sync => length(cob_id, data, 0).map(|()| Message::Sync),
        Function::Emcy(node) => {
            length(cob_id, data, 8)?;
            Ok(Message::Emcy(node, Emcy::from_bytes(data)))
        }
        Function::Heartbeat(node) => {
            length(cob_id, data, 1)?;
            let state = data.first().copied().unwrap_or(0);
            let s =
                NmtState::from_byte(state).ok_or(CanOpenError::UnknownNmtState { node, state })?;
            Ok(Message::Heartbeat(node, s))
        }
        Function::SdoRequest(node) => {
            length(cob_id, data, 8)?;
            SdoRequest::from_bytes(node, data).map(|r| Message::SdoRequest(node, r))
        }
        Function::SdoResponse(node) => {
            length(cob_id, data, 8)?;
            SdoResponse::from_bytes(node, data).map(|r| Message::SdoResponse(node, r))
        }
        Function::Tpdo(p, node) => Ok(Message::Tpdo(p, node, pdo_data(cob_id, data)?)),
        Function::Rpdo(p, node) => Ok(Message::Rpdo(p, node, pdo_data(cob_id, data)?)),
    }
}

/// The frame of a message.
pub fn encode<F: Frame>(message: &Message) -> Result<F, CanOpenError> {
    let (function, buf, len) = match *message {
        Message::Nmt { command, node } => {
            let node = node.map_or(0, NodeId::get);
            (Function::Nmt, [command.byte(), node, 0, 0, 0, 0, 0, 0], 2)
        }
        Message::Sync => (Function::Sync, [0; 8], 0),
        Message::Emcy(node, e) => (Function::Emcy(node), e.to_bytes(), 8),
        Message::Heartbeat(node, s) => (
            Function::Heartbeat(node),
            [s.byte(), 0, 0, 0, 0, 0, 0, 0],
            1,
        ),
        Message::SdoRequest(node, r) => (Function::SdoRequest(node), r.to_bytes(), 8),
        Message::SdoResponse(node, r) => (Function::SdoResponse(node), r.to_bytes(), 8),
        Message::Tpdo(p, node, d) => (Function::Tpdo(p, node), d.bytes, usize::from(d.len)),
        Message::Rpdo(p, node, d) => (Function::Rpdo(p, node), d.bytes, usize::from(d.len)),
    };
    let cob_id = function.cob_id();
    buf.get(..len)
        .zip(StandardId::new(cob_id))
        .and_then(|(data, id)| F::new(id, data))
        .ok_or(CanOpenError::FrameRejected { cob_id })
}
