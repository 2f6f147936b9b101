//! The emulated CiA 402 drive's object dictionary: one table of its entries ([`ENTRIES`]), the
//! values a node holds ([`Dictionary`]), its SDO server (every refusal a CiA 301 abort code),
//! and the EDS file (CiA 306) written from the same table.

use can_protocol::canopen::objects as obj;
use can_protocol::canopen::pdo::{MapEntry, PdoMap};
use can_protocol::canopen::sdo::{SdoRequest, SdoResponse, SdoValue};
use can_protocol::canopen::{NodeId, SdoAbort};
use std::fmt::Write as _;

/// A CiA 301 data type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DataType {
    U8,
    U16,
    U32,
    I8,
    I16,
    I32,
}

impl DataType {
    /// Its size, bytes.
    pub const fn size(self) -> u8 {
        match self {
            Self::U8 | Self::I8 => 1,
            Self::U16 | Self::I16 => 2,
            Self::U32 | Self::I32 => 4,
        }
    }

    /// Its CiA 301 data type index (the EDS's `DataType`).
    const fn code(self) -> u16 {
        match self {
            Self::I8 => 0x0002,
            Self::I16 => 0x0003,
            Self::I32 => 0x0004,
            Self::U8 => 0x0005,
            Self::U16 => 0x0006,
            Self::U32 => 0x0007,
        }
    }
}

/// Who may read and write an entry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// Read only, set by the drive.
    Ro,
    /// Read and write.
    Rw,
    /// Read only, never changes.
    Const,
}

/// What a node's default value of an entry is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Default {
    /// This value.
    Value(u32),
    /// This value plus the node ID (the predefined connection set's COB-IDs).
    PlusNode(u32),
}

/// One entry of the dictionary.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Entry {
    pub index: u16,
    pub sub: u8,
    pub name: &'static str,
    pub kind: DataType,
    pub access: Access,
    pub default: Default,
    /// Whether a PDO may map it.
    pub mappable: bool,
}

/// The entry at (index, sub).
const fn e(
    at: (u16, u8),
    name: &'static str,
    kind: DataType,
    access: Access,
    default: u32,
) -> Entry {
    let (index, sub) = at;
    Entry {
        index,
        sub,
        name,
        kind,
        access,
        default: Default::Value(default),
        mappable: false,
    }
}

/// A mappable entry.
const fn m(index: u16, name: &'static str, kind: DataType, access: Access) -> Entry {
    Entry {
        mappable: true,
        ..e((index, 0), name, kind, access, 0)
    }
}

const fn cob(index: u16, base: u32) -> Entry {
    Entry {
        default: Default::PlusNode(base),
        ..e((index, 1), "COB-ID", DataType::U32, Access::Rw, 0)
    }
}

use Access::{Const, Ro, Rw};
use DataType::{I16, I32, I8, U16, U32, U8};

/// The emulated drive's motor: rated torque 1 N m (0x6076 in mN m) at the motor; the gear to the
/// wheel is [`GEAR_RATIO`], so 1 per mille of rated torque is 0.05 N m at the wheel, and the
/// 150 N m wheel limit is 3000 per mille.
pub const RATED_TORQUE_MNM: u32 = 1000;
/// Motor turns per wheel turn.
pub const GEAR_RATIO: f64 = 50.0;
/// 0x1000: CiA 402, servo drive (type 0x02 in bits 16-23).
pub const DEVICE_TYPE: u32 = 0x0002_0192;
/// 0x1018: a vendor ID and product code of our own (0x53534D52 is "SSMR").
pub const VENDOR_ID: u32 = 0x5353_4D52;
pub const PRODUCT_CODE: u32 = 0x0000_0402;
/// The largest 0x6072 the drive takes, per mille of rated torque: 3 x rated at the motor.
pub const MAX_TORQUE_LIMIT: u32 = 3000;

/// Every entry of the emulated drive, in index order. PDO defaults are CiA 402's (TPDO1 the
/// statusword alone, RPDO1 the controlword alone): a master must map what it needs.
#[rustfmt::skip]
pub const ENTRIES: &[Entry] = &[
    e((obj::DEVICE_TYPE, 0), "Device type", U32, Const, DEVICE_TYPE),
    e((obj::ERROR_REGISTER, 0), "Error register", U8, Ro, 0),
    e((obj::HEARTBEAT_CONSUMER, 0), "Consumer heartbeat time: entries", U8, Const, 1),
    e((obj::HEARTBEAT_CONSUMER, 1), "Consumer heartbeat time 1", U32, Rw, 0),
    e((obj::HEARTBEAT_PRODUCER, 0), "Producer heartbeat time", U16, Rw, 0),
    e((obj::IDENTITY, 0), "Identity: entries", U8, Const, 4),
    e((obj::IDENTITY, 1), "Vendor-ID", U32, Const, VENDOR_ID),
    e((obj::IDENTITY, 2), "Product code", U32, Const, PRODUCT_CODE),
    e((obj::IDENTITY, 3), "Revision number", U32, Const, 0x0001_0000),
    e((obj::IDENTITY, 4), "Serial number", U32, Const, 1),
    e((obj::ERROR_BEHAVIOUR, 0), "Error behaviour: entries", U8, Const, 1),
    e((obj::ERROR_BEHAVIOUR, 1), "Communication error", U8, Rw, 0),
    e((obj::RPDO_COMMUNICATION, 0), "RPDO1 communication: entries", U8, Const, 5),
    cob(obj::RPDO_COMMUNICATION, 0x200),
    e((obj::RPDO_COMMUNICATION, 2), "Transmission type", U8, Rw, 255),
    e((obj::RPDO_COMMUNICATION, 5), "Event timer", U16, Rw, 0),
    e((obj::RPDO_MAPPING, 0), "RPDO1 mapping: entries", U8, Rw, 1),
    e((obj::RPDO_MAPPING, 1), "Mapped object 1", U32, Rw, 0x6040_0010),
    e((obj::RPDO_MAPPING, 2), "Mapped object 2", U32, Rw, 0),
    e((obj::RPDO_MAPPING, 3), "Mapped object 3", U32, Rw, 0),
    e((obj::RPDO_MAPPING, 4), "Mapped object 4", U32, Rw, 0),
    e((obj::TPDO_COMMUNICATION, 0), "TPDO1 communication: entries", U8, Const, 5),
    cob(obj::TPDO_COMMUNICATION, 0x180),
    e((obj::TPDO_COMMUNICATION, 2), "Transmission type", U8, Rw, 255),
    e((obj::TPDO_COMMUNICATION, 5), "Event timer", U16, Rw, 0),
    e((obj::TPDO_COMMUNICATION + 1, 0), "TPDO2 communication: entries", U8, Const, 5),
    Entry { default: Default::PlusNode(0x8000_0280), ..cob(obj::TPDO_COMMUNICATION + 1, 0) },
    e((obj::TPDO_COMMUNICATION + 1, 2), "Transmission type", U8, Rw, 255),
    e((obj::TPDO_COMMUNICATION + 1, 5), "Event timer", U16, Rw, 0),
    e((obj::TPDO_MAPPING, 0), "TPDO1 mapping: entries", U8, Rw, 1),
    e((obj::TPDO_MAPPING, 1), "Mapped object 1", U32, Rw, 0x6041_0010),
    e((obj::TPDO_MAPPING, 2), "Mapped object 2", U32, Rw, 0),
    e((obj::TPDO_MAPPING, 3), "Mapped object 3", U32, Rw, 0),
    e((obj::TPDO_MAPPING, 4), "Mapped object 4", U32, Rw, 0),
    e((obj::TPDO_MAPPING + 1, 0), "TPDO2 mapping: entries", U8, Rw, 0),
    e((obj::TPDO_MAPPING + 1, 1), "Mapped object 1", U32, Rw, 0),
    e((obj::TPDO_MAPPING + 1, 2), "Mapped object 2", U32, Rw, 0),
    e((obj::ABORT_CONNECTION, 0), "Abort connection option code", I16, Rw, 1),
    e((obj::ERROR_CODE, 0), "Error code", U16, Ro, 0),
    m(obj::CONTROLWORD, "Controlword", U16, Rw),
    m(obj::STATUSWORD, "Statusword", U16, Ro),
    e((obj::QUICK_STOP_OPTION, 0), "Quick stop option code", I16, Rw, 2),
    e((obj::MODES_OF_OPERATION, 0), "Modes of operation", I8, Rw, 0),
    e((obj::MODES_DISPLAY, 0), "Modes of operation display", I8, Ro, 0),
    m(obj::POSITION_ACTUAL, "Position actual value", I32, Ro),
    m(obj::VELOCITY_ACTUAL, "Velocity actual value", I32, Ro),
    m(obj::TARGET_TORQUE, "Target torque", I16, Rw),
    e((obj::MAX_TORQUE, 0), "Max torque", U16, Rw, 1000),
    e((obj::RATED_TORQUE, 0), "Motor rated torque", U32, Const, RATED_TORQUE_MNM),
    m(obj::TORQUE_ACTUAL, "Torque actual value", I16, Ro),
];

/// The values one node holds, in [`ENTRIES`]' order.
#[derive(Clone, Debug, PartialEq)]
pub struct Dictionary {
    values: Vec<u32>,
}

fn find(index: u16, sub: u8) -> Result<usize, SdoAbort> {
    match ENTRIES
        .iter()
        .position(|e| e.index == index && e.sub == sub)
    {
        Some(k) => Ok(k),
        None if ENTRIES.iter().any(|e| e.index == index) => Err(SdoAbort::NoSubIndex),
        None => Err(SdoAbort::NoObject),
    }
}

impl Dictionary {
    /// Every entry at its default for `node` (what a reset gives).
    pub fn new(node: NodeId) -> Self {
        let n = u32::from(node.get());
        let values = ENTRIES
            .iter()
            .map(|e| match e.default {
                Default::Value(v) => v,
                Default::PlusNode(v) => v + n,
            })
            .collect();
        Self { values }
    }

    /// The value of an entry (0 for one the table does not have: callers ask for their own).
    pub fn get(&self, index: u16, sub: u8) -> u32 {
        find(index, sub)
            .ok()
            .and_then(|k| self.values.get(k).copied())
            .unwrap_or(0)
    }

    /// Sets an entry the drive itself keeps (the statusword, actual values): no access check.
    pub fn set(&mut self, index: u16, sub: u8, value: u32) {
        if let Some(slot) = find(index, sub).ok().and_then(|k| self.values.get_mut(k)) {
            *slot = value;
        }
    }

    /// The mapping at `mapping` (0x1600 + n, 0x1A00 + n), as its sub 0 says.
    pub fn map(&self, mapping: u16) -> PdoMap {
        let n = usize::from(self.get(mapping, 0) as u8);
        if n > 8 {
            // no map has more (the SDO server refuses such a count)
            return PdoMap::default();
        }
        let mut entries = [MapEntry::default(); 8];
        for (s, e) in (1..).zip(entries.iter_mut().take(n)) {
            *e = MapEntry::of_raw(self.get(mapping, s));
        }
        PdoMap::new(entries.get(..n).unwrap_or(&[])).unwrap_or_default()
    }

    /// The SDO server: the response to a request. A write is checked for the entry, its access,
    /// its size and its value; what CiA 301 has a code for is refused with it, and a refused
    /// write changes nothing.
    pub fn serve(&mut self, request: &SdoRequest) -> Option<SdoResponse> {
        match *request {
            SdoRequest::Upload { index, sub } => Some(match self.read(index, sub) {
                Ok(value) => SdoResponse::Uploaded { index, sub, value },
                Err(code) => SdoResponse::Abort { index, sub, code },
            }),
            SdoRequest::Download { index, sub, value } => {
                Some(match self.write(index, sub, value) {
                    Ok(()) => SdoResponse::Downloaded { index, sub },
                    Err(code) => SdoResponse::Abort { index, sub, code },
                })
            }
            // the client gave up: nothing to answer
            SdoRequest::Abort { .. } => None,
        }
    }

    fn read(&self, index: u16, sub: u8) -> Result<SdoValue, SdoAbort> {
        let k = find(index, sub)?;
        let entry = ENTRIES.get(k).ok_or(SdoAbort::NoObject)?;
        let v = self.values.get(k).copied().unwrap_or(0);
        SdoValue::new(v.to_le_bytes(), entry.kind.size()).ok_or(SdoAbort::General)
    }

    fn write(&mut self, index: u16, sub: u8, value: SdoValue) -> Result<(), SdoAbort> {
        let k = find(index, sub)?;
        let entry = *ENTRIES.get(k).ok_or(SdoAbort::NoObject)?;
        if entry.access != Rw {
            return Err(SdoAbort::ReadOnly);
        }
        let size = entry.kind.size();
        if value.size() > size {
            return Err(SdoAbort::TooLong);
        }
        if value.size() < size {
            return Err(SdoAbort::TooShort);
        }
        let v = value.as_u32();
        self.check_value(entry, v)?;
        if let Some(slot) = self.values.get_mut(k) {
            *slot = v;
        }
        Ok(())
    }

    /// CiA 301's rules for PDO parameters, and this drive's limits.
    fn check_value(&self, entry: Entry, v: u32) -> Result<(), SdoAbort> {
        let (index, sub) = (entry.index, entry.sub);
        let is_mapping = matches!(index, 0x1600..=0x17FF | 0x1A00..=0x1BFF);
        if is_mapping {
            let comm = index - 0x200;
            let pdo_valid = self.get(comm, 1) & obj::PDO_INVALID == 0;
            if pdo_valid {
                // the mapping of a valid PDO does not change
                return Err(SdoAbort::DeviceState);
            }
            if sub == 0 {
                let entries: Vec<MapEntry> = (1..=v as u8)
                    .map(|s| MapEntry::of_raw(self.get(index, s)))
                    .collect();
                if v > 0 && find(index, v as u8).is_err() {
                    return Err(SdoAbort::PdoTooLong);
                }
                for m in &entries {
                    let mappable = find(m.index, m.sub)
                        .ok()
                        .and_then(|k| ENTRIES.get(k))
                        .is_some_and(|e| {
                            e.mappable && u32::from(e.kind.size()) * 8 == u32::from(m.bits)
                        });
                    if !mappable {
                        return Err(SdoAbort::NotMappable);
                    }
                }
                return PdoMap::new(&entries)
                    .map(|_| ())
                    .map_err(|_| SdoAbort::PdoTooLong);
            }
            if self.get(index, 0) != 0 {
                // entries change only while sub 0 is 0
                return Err(SdoAbort::DeviceState);
            }
            return Ok(());
        }
        match index {
            obj::MODES_OF_OPERATION if v as u8 as i8 != obj::MODE_CST => {
                Err(SdoAbort::InvalidValue)
            }
            obj::MAX_TORQUE if v > MAX_TORQUE_LIMIT => Err(SdoAbort::ValueTooHigh),
            _ => Ok(()),
        }
    }
}

fn access_text(a: Access) -> &'static str {
    match a {
        Ro => "ro",
        Rw => "rw",
        Const => "const",
    }
}

/// The EDS file (CiA 306) of the emulated drive, from [`ENTRIES`]; `$NODEID` in the defaults
/// the node ID sets.
pub fn eds() -> String {
    let mut s = String::new();
    let _ = writeln!(s, "; Written by `hil-sim eds` from hil-sim/src/nodes/cia402/dictionary.rs: edit that table, not this file.");
    let _ = writeln!(s, "[FileInfo]\nFileName=ssmr-cia402-drive.eds\nFileVersion=1\nFileRevision=0\nEDSVersion=4.0\nDescription=The emulated CiA 402 torque drive of hil-sim\nCreatedBy=hil-sim\n");
    let _ = writeln!(s, "[DeviceInfo]\nVendorName=SSMR project\nVendorNumber=0x{VENDOR_ID:08X}\nProductName=hil-sim CiA 402 drive\nProductNumber=0x{PRODUCT_CODE:08X}\nRevisionNumber=0x00010000\nOrderCode=-\nBaudRate_10=0\nBaudRate_20=0\nBaudRate_50=0\nBaudRate_125=1\nBaudRate_250=1\nBaudRate_500=1\nBaudRate_800=0\nBaudRate_1000=1\nSimpleBootUpMaster=0\nSimpleBootUpSlave=1\nGranularity=8\nDynamicChannelsSupported=0\nGroupMessaging=0\nNrOfRXPDO=1\nNrOfTXPDO=2\nLSS_Supported=0\n");
    let _ = writeln!(s, "[DummyUsage]\nDummy0001=0\nDummy0002=0\nDummy0003=0\nDummy0004=0\nDummy0005=0\nDummy0006=0\nDummy0007=0\n");
    let mut indexes: Vec<u16> = ENTRIES.iter().map(|e| e.index).collect();
    indexes.dedup();
    let (mandatory, optional): (Vec<u16>, Vec<u16>) = indexes
        .iter()
        .partition(|i| matches!(**i, 0x1000 | 0x1001 | 0x1018));
    for (name, list) in [
        ("MandatoryObjects", &mandatory),
        ("OptionalObjects", &optional),
    ] {
        let _ = writeln!(s, "[{name}]\nSupportedObjects={}", list.len());
        for (k, i) in list.iter().enumerate() {
            let _ = writeln!(s, "{}=0x{i:04X}", k + 1);
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "[ManufacturerObjects]\nSupportedObjects=0\n");
    for &index in &indexes {
        let subs: Vec<&Entry> = ENTRIES.iter().filter(|e| e.index == index).collect();
        let single = matches!(subs.as_slice(), [only] if only.sub == 0);
        let default = |e: &Entry| match e.default {
            Default::Value(v) => format!("0x{v:X}"),
            Default::PlusNode(v) => format!("$NODEID+0x{v:X}"),
        };
        let var = |s: &mut String, section: String, e: &Entry| {
            let _ = writeln!(
                s,
                "[{section}]\nParameterName={}\nObjectType=0x7\nDataType=0x{:04X}\nAccessType={}\nDefaultValue={}\nPDOMapping={}\n",
                e.name,
                e.kind.code(),
                access_text(e.access),
                default(e),
                u8::from(e.mappable)
            );
        };
        if let ([only], true) = (subs.as_slice(), single) {
            var(&mut s, format!("{index:04X}"), only);
            continue;
        }
        let title = subs
            .first()
            .map_or("", |e| e.name.split(':').next().unwrap_or(e.name));
        let _ = writeln!(
            s,
            "[{index:04X}]\nParameterName={title}\nObjectType=0x9\nSubNumber={}\n",
            subs.len()
        );
        for e in subs {
            var(&mut s, format!("{index:04X}sub{:X}", e.sub), e);
        }
    }
    s
}
