//! The enumerated values on the bus: nodes, drives, states, faults and commands.
//!
//! Each enum's variant order is its raw value and its `NAMES` are the DBC value table, so the
//! two cannot drift apart.

macro_rules! bus_enum {
    ($(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $text:literal),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        #[cfg_attr(feature = "defmt", derive(defmt::Format))]
        #[repr(u8)]
        pub enum $name { $($(#[$vmeta])* #[doc = concat!("`", $text, "` in the DBC.")] $variant),+ }

        impl $name {
            /// Every value, in raw order.
            pub const ALL: &'static [Self] = &[$(Self::$variant),+];
            /// The DBC value names, in raw order.
            pub const NAMES: &'static [&'static str] = &[$($text),+];

            /// The value with this raw number, if it names one.
            pub fn from_raw(raw: i32) -> Option<Self> {
                usize::try_from(raw).ok().and_then(|k| Self::ALL.get(k).copied())
            }

            /// The raw number on the bus.
            pub const fn raw(self) -> u8 {
                self as u8
            }

            /// The DBC name.
            pub fn name(self) -> &'static str {
                Self::NAMES.get(self as usize).copied().unwrap_or("?")
            }
        }

        /// By its DBC name.
        #[cfg(feature = "serde")]
        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }
    };
}

bus_enum! {
    /// A node on the bus. The raw value is the node ID used in the per-node CAN IDs.
    Node {
        DriveFl = "DriveFL",
        DriveRl = "DriveRL",
        DriveFr = "DriveFR",
        DriveRr = "DriveRR",
        PoseSensor = "PoseSensor",
        Controller = "Controller",
        Host = "Host",
    }
}

bus_enum! {
    /// A wheel drive, in the paper's wheel order (front-left, rear-left, front-right,
    /// rear-right); the raw value is also its node ID.
    Drive {
        Fl = "FL",
        Rl = "RL",
        Fr = "FR",
        Rr = "RR",
    }
}

impl Drive {
    /// The drive's node.
    pub fn node(self) -> Node {
        match self {
            Self::Fl => Node::DriveFl,
            Self::Rl => Node::DriveRl,
            Self::Fr => Node::DriveFr,
            Self::Rr => Node::DriveRr,
        }
    }
}

bus_enum! {
    /// State of a torque servo drive.
    DriveState {
        /// Power stage off, zero torque; the state after power-up.
        Disabled = "Disabled",
        /// Following the torque command.
        Enabled = "Enabled",
        /// Latched fault, zero torque until cleared and enabled again.
        Fault = "Fault",
    }
}

bus_enum! {
    /// Fault code of a drive (`None` unless its state is `Fault`).
    DriveFault {
        None = "None",
        /// No valid torque command within the drive's command timeout.
        CommandTimeout = "CommandTimeout",
        OverCurrent = "OverCurrent",
        OverTemperature = "OverTemperature",
        UnderVoltage = "UnderVoltage",
        EncoderError = "EncoderError",
        /// An emergency-stop frame was seen.
        EmergencyStop = "EmergencyStop",
    }
}

bus_enum! {
    /// What the controller asks of one drive.
    DriveCommand {
        Disable = "Disable",
        Enable = "Enable",
        ClearFault = "ClearFault",
    }
}

bus_enum! {
    /// State of the pose sensor.
    SensorState {
        Starting = "Starting",
        /// Publishing valid poses.
        Valid = "Valid",
        /// Running but without a pose fix.
        Lost = "Lost",
        Fault = "Fault",
    }
}

bus_enum! {
    /// State of the controller's state machine.
    ControllerState {
        Boot = "Boot",
        WaitForNodes = "WaitForNodes",
        Enabling = "Enabling",
        Ready = "Ready",
        Tracking = "Tracking",
        Stopping = "Stopping",
        SafeStop = "SafeStop",
        Fault = "Fault",
    }
}

bus_enum! {
    /// A trajectory the host can choose.
    Trajectory {
        PaperCircle = "PaperCircle",
        FigureEight = "FigureEight",
        Line = "Line",
    }
}

bus_enum! {
    /// The action of a mission command.
    MissionAction {
        Stop = "Stop",
        Start = "Start",
        Select = "Select",
    }
}
