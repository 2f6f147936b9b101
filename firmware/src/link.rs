//! The node's side of its buses, hardware independent: a period's frames go to each bus's
//! transmitter without waiting, and everything that does not reach the bus is counted, by
//! message: frames the transmitter refused, frames pushed out of a mailbox by a
//! higher-priority one, the outbox's own overflow, the receive queue's overflow, each bus's
//! error state (error-passive and bus-off, with how long), and why the MCU last reset.
//!
//! The board's FDCAN (`src/main.rs`), the Linux twin's SocketCAN socket and the simulator's
//! in-memory bus each implement [`TrySend`]; [`crate::App::transmit`] is the one policy.

use can_protocol::canopen::layout::Bus;
use can_protocol::signal::Signal;
use can_protocol::spec;
use can_protocol::{BusState, CanFrame, ControllerHealth, ResetCause};
use embedded_can::{Frame, Id};

/// What a transmitter did with a frame, at once (it never waits).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sent {
    /// Queued for the bus.
    Queued,
    /// Queued in the place of a lower-priority frame, which it pushed out of the mailboxes:
    /// that frame (its ID) is dropped.
    PushedOut(Id),
    /// Not queued (every mailbox holds a frame of higher priority, the socket's queue is
    /// full, the controller is off the bus): the frame is dropped.
    Refused,
}

/// A bus's transmit side that answers at once.
pub trait TrySend {
    /// Queues `frame` or refuses it, without waiting.
    fn try_send(&mut self, frame: &CanFrame) -> Sent;
}

/// The messages the node sends, for the per-message drop counts. On the native profile the
/// node's own messages (IDs below 0x080), on CiA 402 the CANopen master's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum Outgoing {
    TorqueCommand,
    DriveControl,
    ControllerStatus,
    ControllerHealth,
    /// CiA 402: NMT (ID 0x000).
    Nmt,
    /// CiA 402: SYNC (0x080).
    Sync,
    /// CiA 402: the RPDOs (0x200-0x57F).
    Rpdo,
    /// The node's own SDO server's answers (0x580-0x5FF).
    SdoResponse,
    /// CiA 402: SDO requests (0x600-0x67F).
    SdoRequest,
    /// CiA 402: the master's heartbeat (0x700-0x77F).
    Heartbeat,
    /// Any other ID.
    Other,
}

impl Outgoing {
    /// Every one, in the order of [`TxDrops`]'s arrays.
    pub const ALL: [Outgoing; 11] = [
        Outgoing::TorqueCommand,
        Outgoing::DriveControl,
        Outgoing::ControllerStatus,
        Outgoing::ControllerHealth,
        Outgoing::Nmt,
        Outgoing::Sync,
        Outgoing::Rpdo,
        Outgoing::SdoResponse,
        Outgoing::SdoRequest,
        Outgoing::Heartbeat,
        Outgoing::Other,
    ];

    /// The message a frame the node sends on `id` is.
    pub fn of(id: Id) -> Self {
        use can_protocol::spec::id;
        let Id::Standard(s) = id else {
            return Outgoing::Other;
        };
        match s.as_raw() {
            0x000 => Outgoing::Nmt,
            id::TORQUE_COMMAND => Outgoing::TorqueCommand,
            r if (id::DRIVE_CONTROL..id::DRIVE_CONTROL + 4).contains(&r) => Outgoing::DriveControl,
            id::CONTROLLER_STATUS => Outgoing::ControllerStatus,
            id::CONTROLLER_HEALTH => Outgoing::ControllerHealth,
            0x080 => Outgoing::Sync,
            0x200..=0x57F => Outgoing::Rpdo,
            0x580..=0x5FF => Outgoing::SdoResponse,
            0x600..=0x67F => Outgoing::SdoRequest,
            0x700..=0x77F => Outgoing::Heartbeat,
            _ => Outgoing::Other,
        }
    }

    /// Its name in reports (`torque_command`).
    pub fn name(self) -> &'static str {
        match self {
            Outgoing::TorqueCommand => "torque_command",
            Outgoing::DriveControl => "drive_control",
            Outgoing::ControllerStatus => "controller_status",
            Outgoing::ControllerHealth => "controller_health",
            Outgoing::Nmt => "nmt",
            Outgoing::Sync => "sync",
            Outgoing::Rpdo => "rpdo",
            Outgoing::SdoResponse => "sdo_response",
            Outgoing::SdoRequest => "sdo_request",
            Outgoing::Heartbeat => "heartbeat",
            Outgoing::Other => "other",
        }
    }
}

/// A count per message, in [`Outgoing::ALL`]'s order.
pub type PerMessage = [u32; Outgoing::ALL.len()];

/// Frames that did not reach the bus, per message ([`Outgoing::ALL`]'s order); each count
/// saturates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TxDrops {
    /// Refused by the transmitter.
    pub refused: PerMessage,
    /// Queued, then pushed out of a mailbox by a higher-priority frame.
    pub pushed_out: PerMessage,
}

impl TxDrops {
    fn add(counts: &mut PerMessage, id: Id) {
        let k = Outgoing::of(id) as usize;
        if let Some(c) = counts.get_mut(k) {
            *c = c.saturating_add(1);
        }
    }

    /// All refused frames.
    pub fn refused_total(&self) -> u32 {
        self.refused.iter().fold(0, |a, b| a.saturating_add(*b))
    }

    /// All pushed-out frames.
    pub fn pushed_out_total(&self) -> u32 {
        self.pushed_out.iter().fold(0, |a, b| a.saturating_add(*b))
    }
}

/// One bus's error history, from the platform's reports ([`crate::App::on_bus_state`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct BusHealth {
    /// The state last reported.
    pub state: BusState,
    /// Times it entered error-passive, and bus-off.
    pub error_passive_events: u32,
    pub bus_off_events: u32,
    /// Control periods spent off the bus, in all.
    pub bus_off_periods: u64,
}

impl BusHealth {
    /// Error-active, never off.
    pub const NONE: Self = Self {
        state: BusState::ErrorActive,
        error_passive_events: 0,
        bus_off_events: 0,
        bus_off_periods: 0,
    };

    /// The state reported this period; whether that changed a count or the state.
    pub(crate) fn report(&mut self, state: BusState) -> bool {
        let changed = state != self.state || state == BusState::BusOff;
        if state != self.state {
            match state {
                BusState::ErrorPassive => {
                    self.error_passive_events = self.error_passive_events.saturating_add(1)
                }
                BusState::BusOff => self.bus_off_events = self.bus_off_events.saturating_add(1),
                BusState::ErrorActive => {}
            }
            self.state = state;
        }
        if state == BusState::BusOff {
            self.bus_off_periods = self.bus_off_periods.saturating_add(1);
        }
        changed
    }
}

/// Every count of what the node lost, and its buses' states: what ControllerHealth carries.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkCounts {
    pub tx: TxDrops,
    /// Frames an outbox had no room for (none should: it holds the busiest period's).
    pub outbox_overflows: u32,
    /// Frames the platform's receive queue had no room for.
    pub rx_overflows: u32,
    /// FDCAN1's and FDCAN2's error states.
    pub buses: [BusHealth; 2],
    pub reset_cause: ResetCause,
}

impl LinkCounts {
    /// The frames of `frames` (each with its bus) for `bus`, to `tx` in order, counting what
    /// did not reach the bus; whether any did not.
    pub(crate) fn transmit<'a>(
        &mut self,
        frames: impl Iterator<Item = &'a CanFrame>,
        tx: &mut impl TrySend,
    ) -> bool {
        let mut lost = false;
        for f in frames {
            match tx.try_send(f) {
                Sent::Queued => continue,
                Sent::PushedOut(id) => TxDrops::add(&mut self.tx.pushed_out, id),
                Sent::Refused => TxDrops::add(&mut self.tx.refused, f.id()),
            }
            lost = true;
        }
        lost
    }

    /// The health of `bus`.
    pub fn bus(&self, bus: Bus) -> &BusHealth {
        let [a, b] = &self.buses;
        match bus {
            Bus::Fdcan1 => a,
            Bus::Fdcan2 => b,
        }
    }

    pub(crate) fn bus_mut(&mut self, bus: Bus) -> &mut BusHealth {
        let [a, b] = &mut self.buses;
        match bus {
            Bus::Fdcan1 => a,
            Bus::Fdcan2 => b,
        }
    }

    /// Nothing lost yet.
    pub const NONE: Self = Self {
        tx: TxDrops {
            refused: [0; Outgoing::ALL.len()],
            pushed_out: [0; Outgoing::ALL.len()],
        },
        outbox_overflows: 0,
        rx_overflows: 0,
        buses: [BusHealth::NONE; 2],
        reset_cause: ResetCause::PowerOn,
    };

    /// Times a bus went off, both buses.
    pub fn bus_offs(&self) -> u32 {
        let [a, b] = &self.buses;
        a.bus_off_events.saturating_add(b.bus_off_events)
    }

    /// The counts as ControllerHealth carries them, each held at its field's top (a count past
    /// it reads as the top: "this many or more").
    pub fn health(&self) -> ControllerHealth {
        // (every health count's field is unsigned and at most 11 bits: its top fits a u16)
        let top = |s: &Signal, n: u32| n.min(s.max_raw as u32) as u16;
        let [b1, b2] = &self.buses;
        ControllerHealth {
            reset_cause: self.reset_cause,
            buses: [b1.state, b2.state],
            bus_off_events: top(&spec::HEALTH_BUS_OFF, self.bus_offs()) as u8,
            tx_refused: top(&spec::HEALTH_TX_REFUSED, self.tx.refused_total()),
            tx_pushed_out: top(&spec::HEALTH_TX_PUSHED_OUT, self.tx.pushed_out_total()),
            outbox_overflows: top(&spec::HEALTH_OUTBOX, self.outbox_overflows) as u8,
            rx_overflows: top(&spec::HEALTH_RX_OVERFLOWS, self.rx_overflows),
        }
    }

    /// The first bus that is off, if any.
    pub fn off_bus(&self) -> Option<Bus> {
        Bus::ALL
            .into_iter()
            .find(|b| self.bus(*b).state == BusState::BusOff)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_message_the_node_sends_has_its_own_count() {
        use can_protocol::spec::id;
        let cases = [
            (id::TORQUE_COMMAND, Outgoing::TorqueCommand),
            (id::DRIVE_CONTROL + 3, Outgoing::DriveControl),
            (id::CONTROLLER_STATUS, Outgoing::ControllerStatus),
            (id::CONTROLLER_HEALTH, Outgoing::ControllerHealth),
            (0x000, Outgoing::Nmt),
            (0x080, Outgoing::Sync),
            (0x201, Outgoing::Rpdo),
            (0x585, Outgoing::SdoResponse),
            (0x604, Outgoing::SdoRequest),
            (0x701, Outgoing::Heartbeat),
            (0x7FF, Outgoing::Other),
        ];
        for (raw, kind) in cases {
            let standard = Id::Standard(embedded_can::StandardId::new(raw).unwrap());
            assert_eq!(Outgoing::of(standard), kind, "{raw:#x}");
            assert_eq!(Outgoing::ALL[kind as usize], kind);
        }
        let extended = Id::Extended(embedded_can::ExtendedId::new(0x10).unwrap());
        assert_eq!(Outgoing::of(extended), Outgoing::Other);
    }

    #[test]
    fn the_health_message_holds_each_count_at_its_fields_top() {
        let mut c = LinkCounts::default();
        c.tx.refused[0] = 5000;
        c.tx.pushed_out[1] = 7;
        c.outbox_overflows = 300;
        c.rx_overflows = 1023;
        c.buses[0].bus_off_events = 40;
        c.buses[1].bus_off_events = 40;
        c.buses[1].state = BusState::BusOff;
        let h = c.health();
        assert_eq!(
            (
                h.tx_refused,
                h.tx_pushed_out,
                h.outbox_overflows,
                h.rx_overflows,
                h.bus_off_events
            ),
            (2047, 7, 255, 1023, 63)
        );
        assert_eq!(h.buses, [BusState::ErrorActive, BusState::BusOff]);
        // and each fits its field: the message encodes
        assert!(can_protocol::encode::<_, CanFrame>(&h, 0).is_ok());
    }

    #[test]
    fn bus_states_count_each_entry_and_the_periods_off() {
        let mut h = BusHealth::default();
        use BusState::*;
        for s in [
            ErrorActive,
            ErrorPassive,
            ErrorPassive,
            BusOff,
            BusOff,
            BusOff,
            ErrorActive,
            BusOff,
        ] {
            h.report(s);
        }
        assert_eq!(
            (h.error_passive_events, h.bus_off_events, h.bus_off_periods),
            (1, 2, 4)
        );
        assert_eq!(h.state, BusOff);
    }
}
