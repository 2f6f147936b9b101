//! Expedited SDO transfers (CiA 301 Sec. 7.2.4.3): reads and writes of up to 4 bytes of one
//! object dictionary entry, each request answered by the server, an abort code on refusal; and
//! [`SdoClient`], which sends one request at a time and checks that the answer is for it.
//! Segmented and block transfers are not taken (every object our master uses fits 4 bytes):
//! [`super::decode`] rejects their frames with `UnsupportedSdo`.

use super::{CanOpenError, Message, NodeId};
use core::fmt;

/// Up to 4 bytes of an object, little-endian, and how many there are (1 to 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SdoValue {
    bytes: [u8; 4],
    size: u8,
}

impl SdoValue {
    /// The first `size` bytes of `bytes` (the others read as 0), or `None` for a size outside
    /// 1..=4.
    pub fn new(bytes: [u8; 4], size: u8) -> Option<Self> {
        if !(1..=4).contains(&size) {
            return None;
        }
        let mut b = [0; 4];
        for (k, (to, from)) in b.iter_mut().zip(bytes).enumerate() {
            if k < usize::from(size) {
                *to = from;
            }
        }
        Some(Self { bytes: b, size })
    }

    /// An UNSIGNED8 or INTEGER8 (as its byte).
    pub const fn u8(v: u8) -> Self {
        Self {
            bytes: [v, 0, 0, 0],
            size: 1,
        }
    }

    /// An UNSIGNED16.
    pub const fn u16(v: u16) -> Self {
        let [a, b] = v.to_le_bytes();
        Self {
            bytes: [a, b, 0, 0],
            size: 2,
        }
    }

    /// An UNSIGNED32.
    pub const fn u32(v: u32) -> Self {
        Self {
            bytes: v.to_le_bytes(),
            size: 4,
        }
    }

    /// Its size in bytes, 1 to 4.
    pub const fn size(&self) -> u8 {
        self.size
    }

    /// Its bytes, zero past its size.
    pub const fn bytes(&self) -> [u8; 4] {
        self.bytes
    }

    /// Its value as an unsigned integer (zero-extended).
    pub const fn as_u32(&self) -> u32 {
        u32::from_le_bytes(self.bytes)
    }
}

/// A client's request (0x600 + node).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SdoRequest {
    /// Read an entry.
    Upload {
        /// Its index.
        index: u16,
        /// Its sub-index.
        sub: u8,
    },
    /// Write an entry (expedited, size indicated).
    Download {
        /// Its index.
        index: u16,
        /// Its sub-index.
        sub: u8,
        /// What to write.
        value: SdoValue,
    },
    /// The client gives up the transfer.
    Abort {
        /// The entry's index.
        index: u16,
        /// Its sub-index.
        sub: u8,
        /// Why.
        code: SdoAbort,
    },
}

/// A server's response (0x580 + node).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SdoResponse {
    /// The entry's value (expedited, size indicated).
    Uploaded {
        /// Its index.
        index: u16,
        /// Its sub-index.
        sub: u8,
        /// Its value.
        value: SdoValue,
    },
    /// The write is done.
    Downloaded {
        /// Its index.
        index: u16,
        /// Its sub-index.
        sub: u8,
    },
    /// The server refuses.
    Abort {
        /// The entry's index.
        index: u16,
        /// Its sub-index.
        sub: u8,
        /// Why.
        code: SdoAbort,
    },
}

/// Command bytes (byte 0): client/server command specifier in bits 5-7, then n (bytes not
/// used, bits 2-3), e (expedited, bit 1), s (size indicated, bit 0).
const CCS_DOWNLOAD: u8 = 1 << 5;
const CCS_UPLOAD: u8 = 2 << 5;
const SCS_UPLOAD: u8 = 2 << 5;
const SCS_DOWNLOAD: u8 = 3 << 5;
const ABORT: u8 = 4 << 5;
const EXPEDITED_SIZED: u8 = 0b11;

fn multiplexer(data: &[u8]) -> (u16, u8) {
    let b = |k: usize| data.get(k).copied().unwrap_or(0);
    (u16::from_le_bytes([b(1), b(2)]), b(3))
}

fn payload(data: &[u8]) -> [u8; 4] {
    let b = |k: usize| data.get(k).copied().unwrap_or(0);
    [b(4), b(5), b(6), b(7)]
}

fn frame_bytes(command: u8, index: u16, sub: u8, payload: [u8; 4]) -> [u8; 8] {
    let [i0, i1] = index.to_le_bytes();
    let [p0, p1, p2, p3] = payload;
    [command, i0, i1, sub, p0, p1, p2, p3]
}

/// An expedited, size-indicated command byte for `size` bytes, under `specifier`.
const fn expedited(specifier: u8, size: u8) -> u8 {
    specifier | (4 - size) << 2 | EXPEDITED_SIZED
}

/// The value of an expedited, size-indicated frame under `specifier`, if it is one.
fn expedited_value(specifier: u8, data: &[u8]) -> Option<SdoValue> {
    let command = data.first().copied()?;
    let size = 4 - (command >> 2 & 0b11);
    (command == expedited(specifier, size)).then(|| SdoValue::new(payload(data), size))?
}

impl SdoRequest {
    /// Its 8 bytes.
    pub fn to_bytes(&self) -> [u8; 8] {
        match *self {
            Self::Upload { index, sub } => frame_bytes(CCS_UPLOAD, index, sub, [0; 4]),
            Self::Download { index, sub, value } => {
                frame_bytes(expedited(CCS_DOWNLOAD, value.size), index, sub, value.bytes)
            }
            Self::Abort { index, sub, code } => {
                frame_bytes(ABORT, index, sub, code.code().to_le_bytes())
            }
        }
    }

    /// The request of 8 bytes to `node`.
    pub fn from_bytes(node: NodeId, data: &[u8]) -> Result<Self, CanOpenError> {
        let command = data.first().copied().unwrap_or(0);
        let (index, sub) = multiplexer(data);
        if command == CCS_UPLOAD {
            return Ok(Self::Upload { index, sub });
        }
        if command == ABORT {
            let code = SdoAbort::of_code(u32::from_le_bytes(payload(data)));
            return Ok(Self::Abort { index, sub, code });
        }
        match expedited_value(CCS_DOWNLOAD, data) {
            Some(value) => Ok(Self::Download { index, sub, value }),
            None => Err(CanOpenError::UnsupportedSdo { node, command }),
        }
    }
}

impl SdoResponse {
    /// Its 8 bytes.
    pub fn to_bytes(&self) -> [u8; 8] {
        match *self {
            Self::Uploaded { index, sub, value } => {
                frame_bytes(expedited(SCS_UPLOAD, value.size), index, sub, value.bytes)
            }
            Self::Downloaded { index, sub } => frame_bytes(SCS_DOWNLOAD, index, sub, [0; 4]),
            Self::Abort { index, sub, code } => {
                frame_bytes(ABORT, index, sub, code.code().to_le_bytes())
            }
        }
    }

    /// The response of 8 bytes from `node`.
    pub fn from_bytes(node: NodeId, data: &[u8]) -> Result<Self, CanOpenError> {
        let command = data.first().copied().unwrap_or(0);
        let (index, sub) = multiplexer(data);
        if command == SCS_DOWNLOAD {
            return Ok(Self::Downloaded { index, sub });
        }
        if command == ABORT {
            let code = SdoAbort::of_code(u32::from_le_bytes(payload(data)));
            return Ok(Self::Abort { index, sub, code });
        }
        match expedited_value(SCS_UPLOAD, data) {
            Some(value) => Ok(Self::Uploaded { index, sub, value }),
            None => Err(CanOpenError::UnsupportedSdo { node, command }),
        }
    }

    /// The entry it answers for.
    pub const fn entry(&self) -> (u16, u8) {
        match *self {
            Self::Uploaded { index, sub, .. }
            | Self::Downloaded { index, sub }
            | Self::Abort { index, sub, .. } => (index, sub),
        }
    }
}

macro_rules! abort_codes {
    ($($name:ident = $code:literal, $text:literal;)*) => {
        /// An SDO abort code (CiA 301 Table 22); `Other` keeps a code it does not list.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        #[cfg_attr(feature = "defmt", derive(defmt::Format))]
        pub enum SdoAbort {
            $(#[doc = $text] $name,)*
            /// A code CiA 301 does not list (vendor-specific).
            Other(u32),
        }

        impl SdoAbort {
            /// Its 32-bit code.
            pub const fn code(self) -> u32 {
                match self {
                    $(Self::$name => $code,)*
                    Self::Other(c) => c,
                }
            }

            /// The abort of a code.
            pub const fn of_code(code: u32) -> Self {
                match code {
                    $($code => Self::$name,)*
                    c => Self::Other(c),
                }
            }

            /// What CiA 301 says it means.
            pub const fn text(self) -> &'static str {
                match self {
                    $(Self::$name => $text,)*
                    Self::Other(_) => "not a CiA 301 code (vendor-specific)",
                }
            }
        }
    };
}

abort_codes! {
    ToggleNotAlternated = 0x0503_0000, "toggle bit not alternated";
    Timeout = 0x0504_0000, "SDO protocol timed out";
    UnknownCommand = 0x0504_0001, "client/server command specifier not valid or unknown";
    OutOfMemory = 0x0504_0005, "out of memory";
    UnsupportedAccess = 0x0601_0000, "unsupported access to an object";
    WriteOnly = 0x0601_0001, "attempt to read a write only object";
    ReadOnly = 0x0601_0002, "attempt to write a read only object";
    NoObject = 0x0602_0000, "object does not exist in the object dictionary";
    NotMappable = 0x0604_0041, "object cannot be mapped to the PDO";
    PdoTooLong = 0x0604_0042, "the number and length of the objects to be mapped would exceed the PDO length";
    Incompatible = 0x0604_0043, "general parameter incompatibility reason";
    DeviceIncompatible = 0x0604_0047, "general internal incompatibility in the device";
    Hardware = 0x0606_0000, "access failed due to a hardware error";
    LengthMismatch = 0x0607_0010, "data type does not match, length of service parameter does not match";
    TooLong = 0x0607_0012, "data type does not match, length of service parameter too high";
    TooShort = 0x0607_0013, "data type does not match, length of service parameter too low";
    NoSubIndex = 0x0609_0011, "sub-index does not exist";
    InvalidValue = 0x0609_0030, "invalid value for parameter (download only)";
    ValueTooHigh = 0x0609_0031, "value of parameter written too high (download only)";
    ValueTooLow = 0x0609_0032, "value of parameter written too low (download only)";
    MaxBelowMin = 0x0609_0036, "maximum value is less than minimum value";
    General = 0x0800_0000, "general error";
    CannotStore = 0x0800_0020, "data cannot be transferred or stored to the application";
    LocalControl = 0x0800_0021, "data cannot be transferred or stored because of local control";
    DeviceState = 0x0800_0022, "data cannot be transferred or stored because of the present device state";
    NoDictionary = 0x0800_0023, "object dictionary dynamic generation fails or no object dictionary is present";
}

impl fmt::Display for SdoAbort {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "abort {:#010x}: {}", self.code(), self.text())
    }
}

/// Why a transfer did not complete.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum SdoError {
    /// The server refused the request.
    Abort {
        /// The server.
        node: NodeId,
        /// The entry.
        index: u16,
        /// Its sub-index.
        sub: u8,
        /// Why.
        code: SdoAbort,
    },
    /// No answer within the caller's timeout.
    Timeout {
        /// The server.
        node: NodeId,
        /// The entry asked for.
        index: u16,
        /// Its sub-index.
        sub: u8,
    },
    /// An answer for another entry, or of another kind than the request (an upload answered
    /// by a download acknowledgement).
    Mismatch {
        /// The server.
        node: NodeId,
        /// The entry asked for.
        index: u16,
        /// Its sub-index.
        sub: u8,
        /// What came.
        got: SdoResponse,
    },
    /// An answer with no request outstanding.
    Unsolicited {
        /// The server.
        node: NodeId,
        /// What came.
        got: SdoResponse,
    },
    /// A request while another is outstanding (one at a time per server).
    Busy {
        /// The server.
        node: NodeId,
    },
}

impl fmt::Display for SdoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Abort {
                node,
                index,
                sub,
                code,
            } => write!(f, "{node} refused {index:#06x} sub {sub}: {code}"),
            Self::Timeout { node, index, sub } => {
                write!(f, "{node}: no SDO answer for {index:#06x} sub {sub}")
            }
            Self::Mismatch {
                node,
                index,
                sub,
                got,
            } => write!(f, "{node}: asked {index:#06x} sub {sub}, answered {got:?}"),
            Self::Unsolicited { node, got } => write!(f, "{node}: SDO answer {got:?} unasked"),
            Self::Busy { node } => write!(f, "{node}: an SDO transfer is already outstanding"),
        }
    }
}

impl core::error::Error for SdoError {}

/// A completed transfer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SdoDone {
    /// A read: the entry's value.
    Uploaded(SdoValue),
    /// A write.
    Downloaded,
}

/// An SDO client of one server: one request outstanding at a time, each answer checked
/// against it. Time is the caller's: [`SdoClient::time_out`] ends a request that waited too
/// long (and gives the abort to send).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SdoClient {
    node: NodeId,
    pending: Option<SdoRequest>,
}

impl SdoClient {
    /// A client of `node`'s server, idle.
    pub const fn new(node: NodeId) -> Self {
        Self {
            node,
            pending: None,
        }
    }

    /// Its server.
    pub const fn node(&self) -> NodeId {
        self.node
    }

    /// Whether a request is outstanding.
    pub const fn busy(&self) -> bool {
        self.pending.is_some()
    }

    /// Sends `request` (an upload or a download), to be answered before the next.
    pub fn request(&mut self, request: SdoRequest) -> Result<Message, SdoError> {
        if self.pending.is_some() {
            return Err(SdoError::Busy { node: self.node });
        }
        self.pending = Some(request);
        Ok(Message::SdoRequest(self.node, request))
    }

    /// The answer `got` to the outstanding request: what it gave, or why it failed. Either
    /// way the client is idle again.
    pub fn answer(&mut self, got: SdoResponse) -> Result<SdoDone, SdoError> {
        let node = self.node;
        let Some(asked) = self.pending.take() else {
            return Err(SdoError::Unsolicited { node, got });
        };
        let (index, sub) = match asked {
            SdoRequest::Upload { index, sub }
            | SdoRequest::Download { index, sub, .. }
            | SdoRequest::Abort { index, sub, .. } => (index, sub),
        };
        let mismatch = SdoError::Mismatch {
            node,
            index,
            sub,
            got,
        };
        if got.entry() != (index, sub) {
            return Err(mismatch);
        }
        match (asked, got) {
            (_, SdoResponse::Abort { code, .. }) => Err(SdoError::Abort {
                node,
                index,
                sub,
                code,
            }),
            (SdoRequest::Upload { .. }, SdoResponse::Uploaded { value, .. }) => {
                Ok(SdoDone::Uploaded(value))
            }
            (SdoRequest::Download { .. }, SdoResponse::Downloaded { .. }) => {
                Ok(SdoDone::Downloaded)
            }
            _ => Err(mismatch),
        }
    }

    /// Ends the outstanding request unanswered: the error, and the abort to send the server
    /// (`None` when idle).
    pub fn time_out(&mut self) -> Option<(SdoError, Message)> {
        let (index, sub) = match self.pending.take()? {
            SdoRequest::Upload { index, sub }
            | SdoRequest::Download { index, sub, .. }
            | SdoRequest::Abort { index, sub, .. } => (index, sub),
        };
        let node = self.node;
        let abort = SdoRequest::Abort {
            index,
            sub,
            code: SdoAbort::Timeout,
        };
        Some((
            SdoError::Timeout { node, index, sub },
            Message::SdoRequest(node, abort),
        ))
    }
}
