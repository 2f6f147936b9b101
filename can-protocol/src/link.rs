//! The stateful ends of the bus: a transmitter that keeps one rolling counter per ID, and a
//! receiver that checks them and counts every frame it drops, by reason.

use embedded_can::Frame;

use crate::e2e::{RxCounter, TxCounter};
use crate::error::{DecodeError, EncodeError, RxError, SequenceError};
use crate::message::{decode_located, Decoded, Message};
use crate::spec::{Location, MessageSpec, SLOTS};

/// Encodes messages with a per-ID rolling counter.
#[derive(Clone, Debug, Default)]
pub struct Transmitter {
    counters: [TxCounter; SLOTS],
}

impl Transmitter {
    /// The frame for a message; the counter of its ID advances only when encoding succeeds.
    pub fn encode<F: Frame>(&mut self, message: &Message) -> Result<F, EncodeError> {
        let slot = MessageSpec::locate(message.id()).map(|l| l.slot);
        let mut counter = slot
            .and_then(|k| self.counters.get(k))
            .copied()
            .unwrap_or_default();
        let frame = message.encode(counter.next_counter())?;
        if let Some(c) = slot.and_then(|k| self.counters.get_mut(k)) {
            *c = counter;
        }
        Ok(frame)
    }
}

/// Frames dropped by the receiver, by reason, and frames accepted. Counts saturate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RxStats {
    /// Frames accepted.
    pub accepted: u32,
    /// Frames missing between accepted ones, from the counter gaps.
    pub lost: u32,
    /// Dropped: an ID outside the plan.
    pub unknown_id: u32,
    /// Dropped: a remote frame.
    pub remote: u32,
    /// Dropped: the wrong data length.
    pub bad_length: u32,
    /// Dropped: a CRC mismatch.
    pub bad_crc: u32,
    /// Dropped: reserved bits set.
    pub reserved_bits: u32,
    /// Dropped: a raw value outside its signal's range.
    pub out_of_range: u32,
    /// Dropped: a repeated counter.
    pub repeated: u32,
    /// Dropped: a stale or out-of-order counter.
    pub stale: u32,
}

impl RxStats {
    /// All frames dropped.
    pub fn rejected(&self) -> u32 {
        [
            self.unknown_id,
            self.remote,
            self.bad_length,
            self.bad_crc,
            self.reserved_bits,
            self.out_of_range,
            self.repeated,
            self.stale,
        ]
        .iter()
        .fold(0u32, |a, &b| a.saturating_add(b))
    }

    fn count(&mut self, error: &RxError) {
        let n = match error {
            RxError::Decode(DecodeError::UnknownId { .. }) => &mut self.unknown_id,
            RxError::Decode(DecodeError::RemoteFrame { .. }) => &mut self.remote,
            RxError::Decode(DecodeError::BadLength { .. }) => &mut self.bad_length,
            RxError::Decode(DecodeError::BadCrc { .. }) => &mut self.bad_crc,
            RxError::Decode(DecodeError::ReservedBits { .. }) => &mut self.reserved_bits,
            RxError::Decode(DecodeError::OutOfRange { .. }) => &mut self.out_of_range,
            RxError::Sequence(SequenceError::Repeated { .. }) => &mut self.repeated,
            RxError::Sequence(SequenceError::Stale { .. }) => &mut self.stale,
        };
        *n = n.saturating_add(1);
    }
}

/// A frame the receiver accepted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Received {
    /// The message it carried.
    pub message: Message,
    /// Frames of this ID missed just before it (counter gap).
    pub lost: u8,
}

/// A frame decoded once for every receiver that takes it (on a bus, several nodes read the
/// same frame; each checks the counter against its own state in
/// [`Receiver::receive_decoded`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DecodedFrame(Result<(Decoded, Location), DecodeError>);

impl DecodedFrame {
    /// Decodes `frame` ([`crate::decode`]).
    pub fn of(frame: &impl Frame) -> Self {
        Self(decode_located(frame))
    }
}

/// Decodes frames, checks each ID's counter and counts what it drops.
#[derive(Clone, Debug)]
pub struct Receiver {
    counters: [RxCounter; SLOTS],
    max_lost: u8,
    stats: RxStats,
}

impl Receiver {
    /// A receiver that accepts up to `max_lost` missing frames between two accepted ones of an
    /// ID (at most 14: a 4-bit counter cannot tell more from a stale frame).
    pub fn new(max_lost: u8) -> Self {
        Self {
            counters: [RxCounter::default(); SLOTS],
            max_lost: max_lost.min(14),
            stats: RxStats::default(),
        }
    }

    /// Takes up to `max_lost` missing frames from now on (at most 14, as [`Receiver::new`]).
    pub fn set_max_lost(&mut self, max_lost: u8) {
        self.max_lost = max_lost.min(14);
    }

    /// Decodes and checks one frame; a dropped frame changes nothing but the counts (and a
    /// stale one becomes its ID's counter reference, see [`RxCounter::check`]).
    pub fn receive(&mut self, frame: &impl Frame) -> Result<Received, RxError> {
        self.receive_decoded(&DecodedFrame::of(frame))
    }

    /// [`Receiver::receive`] of a frame already decoded.
    pub fn receive_decoded(&mut self, frame: &DecodedFrame) -> Result<Received, RxError> {
        let result = self.check(frame);
        match &result {
            Ok(r) => {
                self.stats.accepted = self.stats.accepted.saturating_add(1);
                self.stats.lost = self.stats.lost.saturating_add(u32::from(r.lost));
            }
            Err(e) => self.stats.count(e),
        }
        result
    }

    fn check(&mut self, frame: &DecodedFrame) -> Result<Received, RxError> {
        let (decoded, location) = frame.0?;
        let lost = match (decoded.counter, self.counters.get_mut(location.slot)) {
            (Some(counter), Some(rx)) => {
                rx.check(location.spec.id + location.instance, counter, self.max_lost)?
            }
            _ => 0,
        };
        Ok(Received {
            message: decoded.message,
            lost,
        })
    }

    /// What was accepted and dropped so far.
    pub fn stats(&self) -> RxStats {
        self.stats
    }
}
