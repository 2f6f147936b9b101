//! End-to-end protection in the manner of AUTOSAR E2E profile 1: a CRC-8 (SAE J1850) over the
//! data ID and the payload, and a 4-bit rolling counter that the receiver checks for repeated,
//! stale and out-of-order frames.

use crc::{Crc, CRC_8_SAE_J1850};

use crate::error::SequenceError;

const J1850: Crc<u8> = Crc::<u8>::new(&CRC_8_SAE_J1850);

/// CRC-8 SAE J1850 over the 11-bit ID (two bytes, little endian) followed by `data`.
pub fn crc8(id: u16, data: &[u8]) -> u8 {
    let mut digest = J1850.digest();
    digest.update(&id.to_le_bytes());
    digest.update(data);
    digest.finalize()
}

/// Counter values per ID: 0..=15.
pub const COUNTER_MODULUS: u8 = 16;

/// The sender's rolling counter of one ID.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TxCounter(u8);

impl TxCounter {
    /// The counter for the next frame, then advances.
    pub fn next_counter(&mut self) -> u8 {
        let c = self.0;
        self.0 = (c + 1) % COUNTER_MODULUS;
        c
    }
}

/// The receiver's view of one ID's counter.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RxCounter {
    last: Option<u8>,
}

impl RxCounter {
    /// Checks a frame's counter against the last one seen. `max_lost` frames may be missing in
    /// between (delta 1..=max_lost+1 is accepted, and the number lost returned); delta 0 is a
    /// repeat and anything else stale or out of order. The first frame is always accepted.
    /// A dropped stale frame becomes the reference, so a sender that restarted is followed
    /// again from its second frame.
    pub fn check(&mut self, id: u16, counter: u8, max_lost: u8) -> Result<u8, SequenceError> {
        let Some(last) = self.last.replace(counter) else {
            return Ok(0);
        };
        let delta = counter.wrapping_sub(last) % COUNTER_MODULUS;
        match delta {
            0 => Err(SequenceError::Repeated { id, counter }),
            d if d <= max_lost + 1 => Ok(d - 1),
            _ => Err(SequenceError::Stale {
                id,
                expected: (last + 1) % COUNTER_MODULUS,
                got: counter,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_is_sae_j1850() {
        // The catalogue's check value: CRC of "123456789" is 0x4B.
        assert_eq!(J1850.checksum(b"123456789"), 0x4B);
        assert_ne!(
            crc8(0x010, &[1, 2, 3]),
            crc8(0x011, &[1, 2, 3]),
            "ID not covered"
        );
    }

    #[test]
    fn counter_detects_repeats_gaps_and_stale_frames() {
        let mut rx = RxCounter::default();
        assert_eq!(rx.check(1, 14, 2), Ok(0));
        assert_eq!(rx.check(1, 15, 2), Ok(0));
        assert_eq!(rx.check(1, 0, 2), Ok(0), "wrap");
        assert_eq!(
            rx.check(1, 0, 2),
            Err(SequenceError::Repeated { id: 1, counter: 0 })
        );
        assert_eq!(rx.check(1, 3, 2), Ok(2), "two lost");
        assert_eq!(
            rx.check(1, 2, 2),
            Err(SequenceError::Stale {
                id: 1,
                expected: 4,
                got: 2
            })
        );
        assert_eq!(
            rx.check(1, 3, 2),
            Ok(0),
            "in sequence with the new reference"
        );
        assert_eq!(
            rx.check(1, 7, 2),
            Err(SequenceError::Stale {
                id: 1,
                expected: 4,
                got: 7
            }),
            "three lost is more than allowed"
        );
    }

    #[test]
    fn tx_counter_wraps_at_16() {
        let mut tx = TxCounter::default();
        let seq: [u8; 18] = core::array::from_fn(|_| tx.next_counter());
        assert_eq!(seq[15], 15);
        assert_eq!(seq[16], 0);
    }
}
