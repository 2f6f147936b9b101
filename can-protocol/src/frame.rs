//! A classic CAN frame that owns its bytes, for code that has no driver frame type at hand
//! (the simulator, logs, tests). The codec takes and builds any `embedded_can::Frame`.

use embedded_can::{ExtendedId, Frame, Id, StandardId};

/// A classic CAN 2.0 frame: standard or extended ID, 0..=8 data bytes or a remote request.
/// 16 bytes: the ID and its two flags in one word, as SocketCAN's `can_id` has them, so that
/// a frame moves in four words, inline (as an `Id`, a flag and the length it took 20, and
/// each move was a call to memcpy on the Cortex-M4F).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    /// The raw ID, [`EXTENDED`] and [`REMOTE`] set as the frame is.
    word: u32,
    dlc: u8,
    data: [u8; 8],
}

/// The flag of an extended (29-bit) ID in a frame's ID word.
const EXTENDED: u32 = 1 << 31;
/// The flag of a remote request.
const REMOTE: u32 = 1 << 30;
/// The raw ID's bits.
const ID_BITS: u32 = 0x1FFF_FFFF;

impl CanFrame {
    /// A data frame on ID 0 with no data: a placeholder for fixed-size frame buffers.
    pub const EMPTY: Self = Self {
        word: 0,
        dlc: 0,
        data: [0; 8],
    };

    /// The raw ID value (11 or 29 bits).
    pub fn raw_id(&self) -> u32 {
        self.word & ID_BITS
    }

    fn word_of(id: Id) -> u32 {
        match id {
            Id::Standard(id) => u32::from(id.as_raw()),
            Id::Extended(id) => id.as_raw() | EXTENDED,
        }
    }
}

impl core::fmt::Debug for CanFrame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("CanFrame")
            .field("id", &self.id())
            .field("remote", &self.is_remote_frame())
            .field("dlc", &self.dlc)
            .field("data", &self.data())
            .finish()
    }
}

/// The raw value of an ID.
pub fn raw_id(id: Id) -> u32 {
    match id {
        Id::Standard(id) => u32::from(id.as_raw()),
        Id::Extended(id) => id.as_raw(),
    }
}

/// The ID with this raw value: standard when `extended` is false.
pub fn id_from_raw(raw: u32, extended: bool) -> Option<Id> {
    if extended {
        ExtendedId::new(raw).map(Id::Extended)
    } else {
        u16::try_from(raw)
            .ok()
            .and_then(StandardId::new)
            .map(Id::Standard)
    }
}

impl Frame for CanFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        let mut bytes = [0u8; 8];
        bytes.get_mut(..data.len())?.copy_from_slice(data);
        Some(Self {
            word: Self::word_of(id.into()),
            dlc: data.len() as u8,
            data: bytes,
        })
    }

    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        (dlc <= 8).then(|| Self {
            word: Self::word_of(id.into()) | REMOTE,
            dlc: dlc as u8,
            data: [0; 8],
        })
    }

    fn is_extended(&self) -> bool {
        self.word & EXTENDED != 0
    }

    fn is_remote_frame(&self) -> bool {
        self.word & REMOTE != 0
    }

    fn id(&self) -> Id {
        // (the word was made from a valid ID: the fallbacks are never taken)
        let raw = self.word & ID_BITS;
        if self.is_extended() {
            Id::Extended(ExtendedId::new(raw).unwrap_or(ExtendedId::ZERO))
        } else {
            Id::Standard(StandardId::new(raw as u16).unwrap_or(StandardId::ZERO))
        }
    }

    fn dlc(&self) -> usize {
        usize::from(self.dlc)
    }

    fn data(&self) -> &[u8] {
        if self.is_remote_frame() {
            &[]
        } else {
            self.data.get(..usize::from(self.dlc)).unwrap_or(&[])
        }
    }
}
