//! A classic CAN frame that owns its bytes, for code that has no driver frame type at hand
//! (the simulator, logs, tests). The codec takes and builds any `embedded_can::Frame`.

use embedded_can::{ExtendedId, Frame, Id, StandardId};

/// A classic CAN 2.0 frame: standard or extended ID, 0..=8 data bytes or a remote request.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: Id,
    remote: bool,
    dlc: u8,
    data: [u8; 8],
}

impl CanFrame {
    /// A data frame on ID 0 with no data: a placeholder for fixed-size frame buffers.
    pub const EMPTY: Self = Self {
        id: Id::Standard(StandardId::ZERO),
        remote: false,
        dlc: 0,
        data: [0; 8],
    };

    /// The raw ID value (11 or 29 bits).
    pub fn raw_id(&self) -> u32 {
        raw_id(self.id)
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
            id: id.into(),
            remote: false,
            dlc: data.len() as u8,
            data: bytes,
        })
    }

    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        (dlc <= 8).then(|| Self {
            id: id.into(),
            remote: true,
            dlc: dlc as u8,
            data: [0; 8],
        })
    }

    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }

    fn is_remote_frame(&self) -> bool {
        self.remote
    }

    fn id(&self) -> Id {
        self.id
    }

    fn dlc(&self) -> usize {
        usize::from(self.dlc)
    }

    fn data(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            self.data.get(..usize::from(self.dlc)).unwrap_or(&[])
        }
    }
}
