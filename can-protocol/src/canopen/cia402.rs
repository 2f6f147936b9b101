//! The CiA 402 drive state machine (IEC 61800-7-201 Sec. 6.3): the controlword commands a
//! master sends (0x6040), the states a drive reports in its statusword (0x6041), the command
//! that takes a drive one step toward Operation Enabled, and, for an emulated drive, the state
//! a controlword leads to.

use core::fmt;

/// A controlword command (bits 0-3 and 7; the other bits are 0 here).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Command {
    /// 0x06: to Ready to Switch On (transitions 2, 6, 8).
    Shutdown,
    /// 0x07: to Switched On (3), and Disable Operation from Operation Enabled (5).
    SwitchOn,
    /// 0x0F: to Operation Enabled (4; from Ready to Switch On, 3 then 4).
    EnableOperation,
    /// 0x00: to Switch On Disabled, power stage off (7, 9, 10, 12).
    DisableVoltage,
    /// 0x02: Quick Stop Active from Operation Enabled (11), else Switch On Disabled (7, 10).
    QuickStop,
    /// 0x80: out of Fault on its rising edge (15); send [`Command::DisableVoltage`] first.
    FaultReset,
}

impl Command {
    /// Its controlword.
    pub const fn word(self) -> u16 {
        match self {
            Self::Shutdown => 0x06,
            Self::SwitchOn => 0x07,
            Self::EnableOperation => 0x0F,
            Self::DisableVoltage => 0x00,
            Self::QuickStop => 0x02,
            Self::FaultReset => 0x80,
        }
    }

    /// The command a drive reads in a controlword (CiA 402 Table 43, the bits it decides on:
    /// enable voltage first, then quick stop, switch on, enable operation). Bit 7 is a fault
    /// reset only on its rising edge: [`next_state`] compares with the previous word.
    pub const fn of_word(word: u16) -> Self {
        if word & 0x80 != 0 {
            Self::FaultReset
        } else if word & 0x02 == 0 {
            Self::DisableVoltage
        } else if word & 0x04 == 0 {
            Self::QuickStop
        } else if word & 0x01 == 0 {
            Self::Shutdown
        } else if word & 0x08 == 0 {
            Self::SwitchOn
        } else {
            Self::EnableOperation
        }
    }
}

/// A drive's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum State {
    /// Initialising; no command is taken.
    NotReadyToSwitchOn,
    /// Power stage off, ready for Shutdown.
    SwitchOnDisabled,
    /// Ready to Switch On.
    ReadyToSwitchOn,
    /// Switched On, power stage ready, no torque.
    SwitchedOn,
    /// Operation Enabled: the drive follows its target torque.
    OperationEnabled,
    /// Quick Stop Active: the drive brakes by its quick stop option (0x605A).
    QuickStopActive,
    /// Fault Reaction Active: the drive brakes by its fault reaction, then Fault.
    FaultReactionActive,
    /// Fault: power stage off until a fault reset.
    Fault,
}

/// A statusword that matches no state of the table (bits 0-3, 5, 6 in a combination CiA 402
/// does not define).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct UnknownStatusword(pub u16);

impl fmt::Display for UnknownStatusword {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "statusword {:#06x} is no CiA 402 state", self.0)
    }
}

impl core::error::Error for UnknownStatusword {}

impl State {
    /// Every state.
    pub const ALL: [Self; 8] = [
        Self::NotReadyToSwitchOn,
        Self::SwitchOnDisabled,
        Self::ReadyToSwitchOn,
        Self::SwitchedOn,
        Self::OperationEnabled,
        Self::QuickStopActive,
        Self::FaultReactionActive,
        Self::Fault,
    ];

    /// Its (mask, value) in the statusword (CiA 402 Table 30).
    pub const fn pattern(self) -> (u16, u16) {
        match self {
            Self::NotReadyToSwitchOn => (0x4F, 0x00),
            Self::SwitchOnDisabled => (0x4F, 0x40),
            Self::ReadyToSwitchOn => (0x6F, 0x21),
            Self::SwitchedOn => (0x6F, 0x23),
            Self::OperationEnabled => (0x6F, 0x27),
            Self::QuickStopActive => (0x6F, 0x07),
            Self::FaultReactionActive => (0x4F, 0x0F),
            Self::Fault => (0x4F, 0x08),
        }
    }

    /// The state a statusword reports.
    pub fn of_statusword(word: u16) -> Result<Self, UnknownStatusword> {
        Self::ALL
            .into_iter()
            .find(|s| {
                let (mask, value) = s.pattern();
                word & mask == value
            })
            .ok_or(UnknownStatusword(word))
    }

    /// The statusword bits of this state, as an emulated drive sends them (bit 4, voltage
    /// enabled, set where the power stage is on).
    pub const fn statusword(self) -> u16 {
        let voltage = match self {
            Self::ReadyToSwitchOn | Self::SwitchedOn | Self::OperationEnabled => 0x10,
            Self::QuickStopActive | Self::FaultReactionActive => 0x10,
            _ => 0,
        };
        self.pattern().1 | voltage
    }

    /// The native protocol's drive state this one reports as: Enabled in Operation Enabled,
    /// Fault in Fault and Fault Reaction Active, Disabled otherwise.
    pub const fn drive_state(self) -> crate::DriveState {
        match self {
            Self::OperationEnabled => crate::DriveState::Enabled,
            Self::Fault | Self::FaultReactionActive => crate::DriveState::Fault,
            _ => crate::DriveState::Disabled,
        }
    }

    /// Whether the drive may put torque on its motor in this state (it follows its target in
    /// Operation Enabled, brakes in the two reactions).
    pub const fn power_on(self) -> bool {
        matches!(
            self,
            Self::OperationEnabled | Self::QuickStopActive | Self::FaultReactionActive
        )
    }

    /// The command that takes a drive in this state one step toward Operation Enabled (and
    /// holds it there); `None` where the drive must be left to itself (initialising, reacting
    /// to a fault) or a fault reset is needed (Fault: only the host asks for that).
    pub const fn toward_enabled(self) -> Option<Command> {
        match self {
            Self::SwitchOnDisabled => Some(Command::Shutdown),
            Self::ReadyToSwitchOn => Some(Command::SwitchOn),
            Self::SwitchedOn | Self::OperationEnabled => Some(Command::EnableOperation),
            Self::QuickStopActive => Some(Command::DisableVoltage),
            Self::NotReadyToSwitchOn | Self::FaultReactionActive | Self::Fault => None,
        }
    }
}

/// For an emulated drive: the state after it reads controlword `word` (the one before it was
/// `previous`) in `state`. The automatic transitions (0 and 1 after power-up, 13 and 14 on a
/// fault, Quick Stop Active to Switch On Disabled when the ramp ends) are the drive's own.
pub const fn next_state(state: State, word: u16, previous: u16) -> State {
    let rising_reset = word & 0x80 != 0 && previous & 0x80 == 0;
    use Command as C;
    use State as S;
    match (state, Command::of_word(word)) {
        (S::Fault, C::FaultReset) if rising_reset => S::SwitchOnDisabled, // 15
        (S::NotReadyToSwitchOn | S::FaultReactionActive | S::Fault, _) => state,
        (_, C::FaultReset) => state,
        (S::SwitchOnDisabled, C::Shutdown) => S::ReadyToSwitchOn, // 2
        (S::ReadyToSwitchOn, C::SwitchOn) => S::SwitchedOn,       // 3
        (S::ReadyToSwitchOn, C::EnableOperation) => S::OperationEnabled, // 3 + 4
        (S::SwitchedOn, C::EnableOperation) => S::OperationEnabled, // 4
        (S::OperationEnabled, C::SwitchOn) => S::SwitchedOn,      // 5
        (S::SwitchedOn | S::OperationEnabled, C::Shutdown) => S::ReadyToSwitchOn, // 6, 8
        (S::ReadyToSwitchOn | S::SwitchedOn, C::DisableVoltage | C::QuickStop) => {
            S::SwitchOnDisabled // 7, 10
        }
        (S::OperationEnabled | S::QuickStopActive, C::DisableVoltage) => S::SwitchOnDisabled, // 9, 12
        (S::OperationEnabled, C::QuickStop) => S::QuickStopActive,                            // 11
        _ => state,
    }
}
