//! PDO mappings (CiA 301 Sec. 7.4.8): which object dictionary entries a PDO carries, in order,
//! each `index << 16 | sub << 8 | bits`, at most 8 bytes in all; the maps of our drives; and the
//! SDO writes that configure a PDO on a drive.

use super::objects::{
    CONTROLWORD, PDO_INVALID, POSITION_ACTUAL, RPDO_COMMUNICATION, RPDO_MAPPING, STATUSWORD,
    TARGET_TORQUE, TORQUE_ACTUAL, TPDO_COMMUNICATION, TPDO_MAPPING, VELOCITY_ACTUAL,
};
use super::sdo::{SdoRequest, SdoValue};
use super::{Function, PdoData};
use core::fmt;

/// One mapped entry.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MapEntry {
    /// The object's index.
    pub index: u16,
    /// Its sub-index.
    pub sub: u8,
    /// Its length in bits: 8, 16 or 32 here (every object we map is byte-aligned).
    pub bits: u8,
}

impl MapEntry {
    /// Its mapping value, `index << 16 | sub << 8 | bits`.
    pub const fn raw(self) -> u32 {
        (self.index as u32) << 16 | (self.sub as u32) << 8 | self.bits as u32
    }

    /// The entry of a mapping value.
    pub const fn of_raw(raw: u32) -> Self {
        Self {
            index: (raw >> 16) as u16,
            sub: (raw >> 8) as u8,
            bits: raw as u8,
        }
    }

    const fn bytes(self) -> usize {
        self.bits as usize / 8
    }
}

/// Why a mapping or a PDO's data cannot be used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum PdoError {
    /// More than 8 entries.
    TooManyEntries {
        /// How many.
        count: usize,
    },
    /// An entry of a length other than 8, 16 or 32 bits.
    Length {
        /// The entry.
        entry: MapEntry,
    },
    /// The entries take more than 64 bits.
    TooLong {
        /// Their bits.
        bits: u32,
    },
    /// A PDO whose length is not its mapping's.
    DataLength {
        /// Its length.
        len: usize,
        /// The mapping's, in bytes.
        expected: usize,
    },
}

impl fmt::Display for PdoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TooManyEntries { count } => write!(f, "{count} mapped entries, over 8"),
            Self::Length { entry } => write!(
                f,
                "{:#06x} sub {} mapped with {} bits: 8, 16 or 32 here",
                entry.index, entry.sub, entry.bits
            ),
            Self::TooLong { bits } => write!(f, "the mapping takes {bits} bits, over 64"),
            Self::DataLength { len, expected } => {
                write!(f, "a PDO of {len} bytes where its mapping has {expected}")
            }
        }
    }
}

impl core::error::Error for PdoError {}

/// A PDO's mapping: up to 8 entries, at most 8 bytes (the default maps nothing).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PdoMap {
    entries: [MapEntry; 8],
    count: u8,
}

impl PdoMap {
    /// The mapping of `entries`, or why it cannot be one.
    pub fn new(entries: &[MapEntry]) -> Result<Self, PdoError> {
        if entries.len() > 8 {
            return Err(PdoError::TooManyEntries {
                count: entries.len(),
            });
        }
        let mut map = [MapEntry::default(); 8];
        let mut bits = 0u32;
        for (slot, &e) in map.iter_mut().zip(entries) {
            if !matches!(e.bits, 8 | 16 | 32) {
                return Err(PdoError::Length { entry: e });
            }
            bits += u32::from(e.bits);
            *slot = e;
        }
        if bits > 64 {
            return Err(PdoError::TooLong { bits });
        }
        Ok(Self {
            entries: map,
            count: entries.len() as u8,
        })
    }

    /// Its entries.
    pub fn entries(&self) -> &[MapEntry] {
        self.entries.get(..usize::from(self.count)).unwrap_or(&[])
    }

    /// Its length in bytes.
    pub fn len(&self) -> usize {
        self.entries().iter().map(|e| e.bytes()).sum()
    }

    /// Whether it maps nothing.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The PDO of `values`, one per entry in order, each truncated to its entry's length
    /// (little-endian, as CANopen sends them). Missing values are 0.
    pub fn pack(&self, values: &[u32]) -> PdoData {
        let mut bytes = [0u8; 8];
        let mut at = 0;
        for (k, e) in self.entries().iter().enumerate() {
            let v = values.get(k).copied().unwrap_or(0).to_le_bytes();
            for (slot, b) in bytes.iter_mut().skip(at).zip(v).take(e.bytes()) {
                *slot = b;
            }
            at += e.bytes();
        }
        PdoData::new(bytes.get(..at).unwrap_or(&[])).unwrap_or_default()
    }

    /// The values of a PDO, one per entry (zero-extended; a signed entry's caller sign-extends
    /// with [`sign_extend`]), or why its length does not fit.
    pub fn unpack(&self, data: &PdoData) -> Result<[u32; 8], PdoError> {
        let d = data.as_slice();
        if d.len() != self.len() {
            return Err(PdoError::DataLength {
                len: d.len(),
                expected: self.len(),
            });
        }
        let mut out = [0u32; 8];
        let mut at = 0;
        for (slot, e) in out.iter_mut().zip(self.entries()) {
            let mut v = [0u8; 4];
            for (to, from) in v.iter_mut().zip(d.iter().skip(at)).take(e.bytes()) {
                *to = *from;
            }
            *slot = u32::from_le_bytes(v);
            at += e.bytes();
        }
        Ok(out)
    }
}

/// `value`'s low `bits` bits as a signed number.
pub const fn sign_extend(value: u32, bits: u8) -> i32 {
    let shift = 32 - bits as u32;
    ((value << shift) as i32) >> shift
}

/// The entry of an object of `bits` bits at sub-index 0.
const fn obj(index: u16, bits: u8) -> MapEntry {
    MapEntry {
        index,
        sub: 0,
        bits,
    }
}

/// Our drives' receive PDO 1, sent by the master before each SYNC: controlword, target torque
/// (4 bytes).
pub const RPDO1: [MapEntry; 2] = [obj(CONTROLWORD, 16), obj(TARGET_TORQUE, 16)];
/// Their transmit PDO 1, on every SYNC: statusword, torque actual, velocity actual (8 bytes).
pub const TPDO1: [MapEntry; 3] = [
    obj(STATUSWORD, 16),
    obj(TORQUE_ACTUAL, 16),
    obj(VELOCITY_ACTUAL, 32),
];
/// Their transmit PDO 2, on every 100th SYNC (10 Hz at 1 kHz): position actual (4 bytes).
pub const TPDO2: [MapEntry; 1] = [obj(POSITION_ACTUAL, 32)];

/// How one PDO of a drive is set up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PdoConfig {
    /// The PDO ([`Function::Tpdo`] or [`Function::Rpdo`]: its node and number).
    pub pdo: Function,
    /// What it carries.
    pub map: PdoMap,
    /// Transmission type: 1-240 synchronous, every that many SYNCs.
    pub transmission: u8,
    /// Event timer, ms: for an RPDO the deadline after which the drive reacts to a missing
    /// PDO (0 = none).
    pub event_timer_ms: u16,
}

impl PdoConfig {
    /// Writes [`PdoConfig::write`] gives at most: COB-ID off, count 0, 8 entries, count,
    /// transmission type, event timer, COB-ID on.
    pub const MAX_WRITES: usize = 14;

    /// Writes [`PdoConfig::write`] gives for this PDO: the six around its entries, and one per
    /// entry.
    pub fn writes(&self) -> usize {
        6 + self.map.entries().len()
    }

    /// The `k`-th SDO write of CiA 301's procedure to set this PDO up (`None` past the last):
    /// the PDO invalid, its mapping emptied, each entry, the count, the transmission type and
    /// event timer, then the PDO valid on its COB-ID. `None` for a function that is no PDO.
    pub fn write(&self, k: usize) -> Option<SdoRequest> {
        let (comm, mapping) = match self.pdo {
            Function::Tpdo(p, _) => (TPDO_COMMUNICATION + p.offset(), TPDO_MAPPING + p.offset()),
            Function::Rpdo(p, _) => (RPDO_COMMUNICATION + p.offset(), RPDO_MAPPING + p.offset()),
            _ => return None,
        };
        let cob = u32::from(self.pdo.cob_id());
        let n = self.map.entries().len();
        let w = |index, sub, value| SdoRequest::Download { index, sub, value };
        Some(match k {
            0 => w(comm, 1, SdoValue::u32(cob | PDO_INVALID)),
            1 => w(mapping, 0, SdoValue::u8(0)),
            k if k < 2 + n => {
                let e = self.map.entries().get(k - 2)?;
                w(mapping, (k - 1) as u8, SdoValue::u32(e.raw()))
            }
            k if k == 2 + n => w(mapping, 0, SdoValue::u8(n as u8)),
            k if k == 3 + n => w(comm, 2, SdoValue::u8(self.transmission)),
            k if k == 4 + n => w(comm, 5, SdoValue::u16(self.event_timer_ms)),
            k if k == 5 + n => w(comm, 1, SdoValue::u32(cob)),
            _ => return None,
        })
    }
}
