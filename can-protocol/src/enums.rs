//! The enumerated values on the bus: nodes, drives, states, faults and commands.
//!
//! Each enum's variant order is its raw value and its `NAMES` are the DBC value table, so the
//! two cannot drift apart.

/// A bus enum's values and their DBC names, for deserializing by name.
#[cfg(feature = "serde")]
trait Named: Copy + 'static {
    const ALL: &'static [Self];
    const NAMES: &'static [&'static str];
}

/// Reads a bus enum from its DBC name (borrowed or owned strings alike).
#[cfg(feature = "serde")]
struct ByName<T>(core::marker::PhantomData<T>);

#[cfg(feature = "serde")]
impl<T: Named> serde::de::Visitor<'_> for ByName<T> {
    type Value = T;

    fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
        f.write_str("one of the DBC names")
    }

    fn visit_str<E: serde::de::Error>(self, name: &str) -> Result<T, E> {
        T::NAMES
            .iter()
            .zip(T::ALL)
            .find(|(n, _)| **n == name)
            .map(|(_, v)| *v)
            .ok_or_else(|| E::unknown_variant(name, T::NAMES))
    }
}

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

        /// From its DBC name; another name is an error that lists them.
        #[cfg(feature = "serde")]
        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                d.deserialize_str(crate::enums::ByName::<Self>(core::marker::PhantomData))
            }
        }

        #[cfg(feature = "serde")]
        impl crate::enums::Named for $name {
            const ALL: &'static [Self] = Self::ALL;
            const NAMES: &'static [&'static str] = Self::NAMES;
        }
    };
}

bus_enum! {
    /// A CAN controller's error state (ISO 11898-1 fault confinement).
    #[derive(Default)]
    BusState {
        /// Error counters below 128: the node takes part normally.
        #[default]
        ErrorActive = "ErrorActive",
        /// A counter at 128 or more: it still sends, with passive error flags.
        ErrorPassive = "ErrorPassive",
        /// The transmit counter passed 255: off the bus until it recovers (128 x 11
        /// recessive bits).
        BusOff = "BusOff",
    }
}

bus_enum! {
    /// Why the controller node last started, as the MCU's reset flags tell (RCC_CSR on the
    /// STM32G4); a Linux process starts as from power-on.
    #[derive(Default)]
    ResetCause {
        /// Power-on or brown-out.
        #[default]
        PowerOn = "PowerOn",
        /// The NRST pin (the reset button, a debugger).
        Pin = "Pin",
        /// The independent watchdog: the control loop stalled past its 20 ms.
        Watchdog = "Watchdog",
        /// A software reset: a panic, or a requested restart.
        Software = "Software",
        /// Any other flag (window watchdog, low-power, option-byte load).
        Other = "Other",
    }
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
        /// At its goal, holding it (a route's, or a go-to-pose mission's): no stop.
        Arrived = "Arrived",
    }
}

bus_enum! {
    /// A trajectory the host can choose: a preset, the route it uploaded (the node's object
    /// dictionary, 0x2300-0x2302), a goal pose to go to without a path (0x2303), or velocity
    /// mode (teleop: the host's VelocityCommand set-points, with a deadman).
    Trajectory {
        PaperCircle = "PaperCircle",
        FigureEight = "FigureEight",
        Line = "Line",
        Route = "Route",
        GoToPose = "GoToPose",
        Velocity = "Velocity",
    }
}

bus_enum! {
    /// The action of a mission command.
    MissionAction {
        Stop = "Stop",
        Start = "Start",
        Select = "Select",
        Reset = "Reset",
    }
}

#[cfg(all(test, feature = "serde"))]
mod tests {
    use super::*;

    #[test]
    fn a_bus_enum_reads_and_writes_its_dbc_name_and_refuses_another() {
        for d in Drive::ALL {
            let json = serde_json::to_string(d).unwrap();
            assert_eq!(json, format!("\"{}\"", d.name()));
            assert_eq!(serde_json::from_str::<Drive>(&json).unwrap(), *d);
        }
        let e = serde_json::from_str::<Drive>("\"XX\"")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`XX`") && e.contains("`FL`, `RL`, `FR`, `RR`"),
            "{e}"
        );
    }
}
