//! Network management (CiA 301 Sec. 7.2.8): the master's commands on COB-ID 0x000, and the state
//! each node reports in its heartbeat on 0x700 + node.

/// An NMT command: byte 0 of a frame on 0x000 (byte 1 is the node, 0 for all).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum NmtCommand {
    /// 0x01: to Operational (PDOs flow).
    Start,
    /// 0x02: to Stopped (no PDO, no SDO; a CiA 402 drive's `0x6007` reaction runs).
    Stop,
    /// 0x80: to Pre-operational (SDO only).
    EnterPreOperational,
    /// 0x81: reset the application (the object dictionary to its defaults), then boot-up.
    ResetNode,
    /// 0x82: reset the communication objects, then boot-up.
    ResetCommunication,
}

impl NmtCommand {
    /// Every command.
    pub const ALL: [Self; 5] = [
        Self::Start,
        Self::Stop,
        Self::EnterPreOperational,
        Self::ResetNode,
        Self::ResetCommunication,
    ];

    /// Its command byte.
    pub const fn byte(self) -> u8 {
        match self {
            Self::Start => 0x01,
            Self::Stop => 0x02,
            Self::EnterPreOperational => 0x80,
            Self::ResetNode => 0x81,
            Self::ResetCommunication => 0x82,
        }
    }

    /// The command of a byte, or `None` for one CiA 301 does not define.
    pub fn from_byte(b: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.byte() == b)
    }
}

/// A node's NMT state, as its heartbeat carries it; `BootUp` is the one-off boot-up message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum NmtState {
    /// 0x00: the node has just booted (its boot-up message), now Pre-operational.
    BootUp,
    /// 0x04: Stopped.
    Stopped,
    /// 0x05: Operational.
    Operational,
    /// 0x7F: Pre-operational.
    PreOperational,
}

impl NmtState {
    /// Every state.
    pub const ALL: [Self; 4] = [
        Self::BootUp,
        Self::Stopped,
        Self::Operational,
        Self::PreOperational,
    ];

    /// Its heartbeat byte.
    pub const fn byte(self) -> u8 {
        match self {
            Self::BootUp => 0x00,
            Self::Stopped => 0x04,
            Self::Operational => 0x05,
            Self::PreOperational => 0x7F,
        }
    }

    /// The state of a heartbeat byte, or `None` for one CiA 301 does not define (the toggle
    /// bit 7 of node guarding is not used with heartbeats).
    pub fn from_byte(b: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.byte() == b)
    }

    /// The state a node in `self` is in after `command` (CiA 301 Fig. 48); a reset ends in
    /// boot-up, after which the node is Pre-operational.
    pub const fn after(self, command: NmtCommand) -> Self {
        match command {
            NmtCommand::Start => Self::Operational,
            NmtCommand::Stop => Self::Stopped,
            NmtCommand::EnterPreOperational => Self::PreOperational,
            NmtCommand::ResetNode | NmtCommand::ResetCommunication => Self::BootUp,
        }
    }
}
