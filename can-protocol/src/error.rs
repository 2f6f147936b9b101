//! Typed errors of encoding, decoding and the end-to-end checks; each names the offending value.

use core::fmt;

/// Why a message could not be encoded. Nothing is sent.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum EncodeError {
    /// A physical value is not finite or outside the signal's range.
    OutOfRange {
        /// The signal's DBC name.
        signal: &'static str,
        /// The value asked for, in the signal's unit.
        value: f32,
        /// The signal's range, in its unit.
        min: f32,
        /// See `min`.
        max: f32,
    },
    /// The frame type refused the ID or the data (a driver frame type with tighter limits).
    FrameRejected {
        /// The 11-bit ID.
        id: u16,
    },
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::OutOfRange {
                signal,
                value,
                min,
                max,
            } => write!(f, "{signal} = {value} is outside [{min}, {max}]"),
            Self::FrameRejected { id } => write!(f, "the frame type rejected ID {id:#05x}"),
        }
    }
}

impl core::error::Error for EncodeError {}

/// Why a frame was rejected. A rejected frame is never used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum DecodeError {
    /// An ID outside the plan (extended IDs are all outside it).
    UnknownId {
        /// The ID, 11 or 29 bits.
        id: u32,
        /// Whether it is a 29-bit ID.
        extended: bool,
    },
    /// A remote frame: the plan has none.
    RemoteFrame {
        /// The ID, 11 or 29 bits.
        id: u32,
    },
    /// The data length differs from the message's fixed length.
    BadLength {
        /// The 11-bit ID.
        id: u16,
        /// The message's length, bytes.
        expected: usize,
        /// The frame's length, bytes.
        got: usize,
    },
    /// The CRC-8 over ID and payload does not match the frame's CRC byte.
    BadCrc {
        /// The 11-bit ID.
        id: u16,
        /// The CRC of the ID and payload.
        expected: u8,
        /// The frame's CRC byte.
        got: u8,
    },
    /// Bits that no signal uses are not zero.
    ReservedBits {
        /// The 11-bit ID.
        id: u16,
        /// The reserved bits that are set (a mask over the 64-bit payload).
        bits: u64,
    },
    /// A raw value outside the signal's valid range (or an unnamed enumeration value).
    OutOfRange {
        /// The signal's DBC name.
        signal: &'static str,
        /// The raw value on the bus.
        raw: i32,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UnknownId { id, extended: true } => write!(f, "unknown extended ID {id:#010x}"),
            Self::UnknownId { id, .. } => write!(f, "unknown ID {id:#05x}"),
            Self::RemoteFrame { id } => write!(f, "remote frame on ID {id:#05x}"),
            Self::BadLength { id, expected, got } => {
                write!(f, "ID {id:#05x}: {got} data bytes, expected {expected}")
            }
            Self::BadCrc { id, expected, got } => {
                write!(f, "ID {id:#05x}: CRC {got:#04x}, expected {expected:#04x}")
            }
            Self::ReservedBits { id, bits } => {
                write!(f, "ID {id:#05x}: reserved bits set ({bits:#018x})")
            }
            Self::OutOfRange { signal, raw } => write!(f, "{signal}: raw value {raw} out of range"),
        }
    }
}

impl core::error::Error for DecodeError {}

/// Why a frame that decoded correctly was still dropped by the receiver's counter check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum SequenceError {
    /// The same counter as the last accepted frame: a repeated (stuck or replayed) frame.
    Repeated {
        /// The 11-bit ID.
        id: u16,
        /// The repeated counter.
        counter: u8,
    },
    /// A counter behind the last accepted one, or further ahead than the allowed loss: a stale,
    /// out-of-order or replayed frame. The next frame in sequence with it is accepted again.
    Stale {
        /// The 11-bit ID.
        id: u16,
        /// The counter after the last accepted one.
        expected: u8,
        /// The frame's counter.
        got: u8,
    },
}

impl fmt::Display for SequenceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Repeated { id, counter } => {
                write!(f, "ID {id:#05x}: counter {counter} repeated")
            }
            Self::Stale { id, expected, got } => {
                write!(
                    f,
                    "ID {id:#05x}: counter {got}, expected {expected} (stale or out of order)"
                )
            }
        }
    }
}

impl core::error::Error for SequenceError {}

/// Why the receiver dropped a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum RxError {
    /// The frame itself is bad.
    Decode(DecodeError),
    /// The frame is good but out of sequence.
    Sequence(SequenceError),
}

impl From<DecodeError> for RxError {
    fn from(e: DecodeError) -> Self {
        Self::Decode(e)
    }
}

impl From<SequenceError> for RxError {
    fn from(e: SequenceError) -> Self {
        Self::Sequence(e)
    }
}

impl fmt::Display for RxError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Decode(e) => e.fmt(f),
            Self::Sequence(e) => e.fmt(f),
        }
    }
}

impl core::error::Error for RxError {}
