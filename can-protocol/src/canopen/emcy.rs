//! Emergency messages (CiA 301 Sec. 7.2.7): 0x080 + node, 8 bytes: the error code (CiA 301
//! Table 21, CiA 402 Sec. 8 for drives), the error register (0x1001) and 5 vendor bytes.

/// One emergency message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Emcy {
    /// The error code; 0x0000 is "error reset or no error" (the node cleared its errors).
    pub code: u16,
    /// The error register, object 0x1001 (bit 0 generic error, 1 current, 2 voltage, 3
    /// temperature, 4 communication, 5 device profile, 7 manufacturer).
    pub register: u8,
    /// Manufacturer-specific bytes.
    pub vendor: [u8; 5],
}

impl Emcy {
    /// Error reset or no error.
    pub const NO_ERROR: u16 = 0x0000;
    /// CiA 301: generic error.
    pub const GENERIC: u16 = 0x1000;
    /// CiA 402: continuous over-current (device internal).
    pub const OVER_CURRENT: u16 = 0x2310;
    /// CiA 402: DC link over-voltage.
    pub const OVER_VOLTAGE: u16 = 0x3210;
    /// CiA 402: excess temperature of the device.
    pub const OVER_TEMPERATURE: u16 = 0x4210;
    /// CiA 301: communication, heartbeat or node guarding event (the consumer timed out).
    pub const HEARTBEAT: u16 = 0x8130;
    /// CiA 301: PDO not processed due to length error.
    pub const PDO_LENGTH: u16 = 0x8210;
    /// CiA 301: RPDO timeout (its event timer, 0x1400 sub 5, ran out).
    pub const RPDO_TIMEOUT: u16 = 0x8250;

    /// Whether it reports an error (a code other than [`Emcy::NO_ERROR`]).
    pub const fn is_error(&self) -> bool {
        self.code != Self::NO_ERROR
    }

    /// Its 8 bytes, code little-endian first.
    pub fn to_bytes(&self) -> [u8; 8] {
        let [c0, c1] = self.code.to_le_bytes();
        let [v0, v1, v2, v3, v4] = self.vendor;
        [c0, c1, self.register, v0, v1, v2, v3, v4]
    }

    /// The message of 8 bytes (a shorter slice reads as zeros past its end: callers check the
    /// length first).
    pub fn from_bytes(data: &[u8]) -> Self {
        let b = |k: usize| data.get(k).copied().unwrap_or(0);
        Self {
            code: u16::from_le_bytes([b(0), b(1)]),
            register: b(2),
            vendor: [b(3), b(4), b(5), b(6), b(7)],
        }
    }
}
