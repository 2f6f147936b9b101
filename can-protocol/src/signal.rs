//! Signals: named bit fields of a payload, with DBC semantics (Intel byte order, `@1`).
//!
//! Bit `k` of a payload is bit `k % 8` of byte `k / 8`; a signal of `len` bits starting at
//! `start` holds its least significant bit at `start`. Physical value = raw count * `lsb`.
//! The valid range is given in raw counts, so that the encoder and the decoder agree exactly on
//! what is in range; a value outside it is an error on both sides, never clamped or wrapped.

use crate::error::{DecodeError, EncodeError};

/// One signal of a message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Signal {
    /// Name, as in the DBC file.
    pub name: &'static str,
    /// Bit position of the least significant bit (Intel numbering).
    pub start: u32,
    /// Width in bits, 1..=32.
    pub len: u32,
    /// Two's complement signed raw value.
    pub signed: bool,
    /// Physical units per raw count (the DBC factor).
    pub lsb: f32,
    /// Smallest valid raw count.
    pub min_raw: i32,
    /// Largest valid raw count.
    pub max_raw: i32,
    /// Unit of the physical value, as in the DBC file.
    pub unit: &'static str,
    /// Names of the raw values of an enumerated signal (index = raw value), empty otherwise.
    pub values: &'static [&'static str],
    /// One-line description for the DBC file.
    pub comment: &'static str,
}

impl Signal {
    /// A signed fixed-point quantity using the full raw range of `len` bits.
    pub const fn signed(
        name: &'static str,
        start: u32,
        len: u32,
        lsb: f32,
        unit: &'static str,
        comment: &'static str,
    ) -> Self {
        let half = 1i32 << (len - 1);
        Self::ranged(name, start, len, true, lsb, -half, half - 1, unit, comment)
    }

    /// An unsigned fixed-point quantity using the full raw range of `len` bits.
    pub const fn unsigned(
        name: &'static str,
        start: u32,
        len: u32,
        lsb: f32,
        unit: &'static str,
        comment: &'static str,
    ) -> Self {
        let max = ((1u64 << len) - 1) as i32;
        Self::ranged(name, start, len, false, lsb, 0, max, unit, comment)
    }

    /// A fixed-point quantity whose valid range is narrower than its raw range.
    #[allow(clippy::too_many_arguments)]
    pub const fn ranged(
        name: &'static str,
        start: u32,
        len: u32,
        signed: bool,
        lsb: f32,
        min_raw: i32,
        max_raw: i32,
        unit: &'static str,
        comment: &'static str,
    ) -> Self {
        Self {
            name,
            start,
            len,
            signed,
            lsb,
            min_raw,
            max_raw,
            unit,
            values: &[],
            comment,
        }
    }

    /// An enumerated signal: raw values `0..values.len()` name the states.
    pub const fn enumerated(
        name: &'static str,
        start: u32,
        len: u32,
        values: &'static [&'static str],
        comment: &'static str,
    ) -> Self {
        Self {
            name,
            start,
            len,
            signed: false,
            lsb: 1.0,
            min_raw: 0,
            max_raw: values.len() as i32 - 1,
            unit: "",
            values,
            comment,
        }
    }

    /// The payload bits this signal occupies.
    pub const fn mask(&self) -> u64 {
        (u64::MAX >> (64 - self.len)) << self.start
    }

    /// Smallest valid physical value.
    pub fn min(&self) -> f32 {
        self.min_raw as f32 * self.lsb
    }

    /// Largest valid physical value.
    pub fn max(&self) -> f32 {
        self.max_raw as f32 * self.lsb
    }

    /// The raw count for a physical value: rounded to the nearest count, and an error naming
    /// the signal when the value is not finite or outside the valid range.
    pub fn quantize(&self, value: f32) -> Result<i32, EncodeError> {
        let counts = value / self.lsb;
        // NaN fails both comparisons; the open bounds make the rounded count land in range.
        let in_range = counts > self.min_raw as f32 - 0.5 && counts < self.max_raw as f32 + 0.5;
        if !in_range {
            return Err(EncodeError::OutOfRange {
                signal: self.name,
                value,
                min: self.min(),
                max: self.max(),
            });
        }
        // Round half away from zero; the cast truncates.
        Ok((if counts >= 0.0 {
            counts + 0.5
        } else {
            counts - 0.5
        }) as i32)
    }

    /// Checks a raw count against the valid range.
    pub fn check_raw(&self, raw: i32) -> Result<i32, DecodeError> {
        if raw < self.min_raw || raw > self.max_raw {
            return Err(DecodeError::OutOfRange {
                signal: self.name,
                raw,
            });
        }
        Ok(raw)
    }

    /// Writes a raw count into a payload word (the field's bits must still be zero).
    pub fn write(&self, word: &mut u64, raw: i32) {
        *word |= ((raw as u32 as u64) << self.start) & self.mask();
    }

    /// Reads the raw count from a payload word, sign-extended for signed signals.
    pub fn read(&self, word: u64) -> i32 {
        let bits = (word & self.mask()) >> self.start;
        if self.signed {
            let shift = 64 - self.len;
            (((bits << shift) as i64) >> shift) as i32
        } else {
            bits as u32 as i32
        }
    }
}

/// The bits that a set of signals occupies, or `None` when two of them overlap: evaluated at
/// compile time for every message (see `message::assert_layout`).
pub const fn union_mask(signals: &[Signal]) -> Option<u64> {
    let mut mask = 0u64;
    let mut rest = signals;
    while let [s, tail @ ..] = rest {
        if s.len == 0 || s.len > 32 || s.start + s.len > 64 || mask & s.mask() != 0 {
            return None;
        }
        mask |= s.mask();
        rest = tail;
    }
    Some(mask)
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: Signal = Signal::signed("T", 12, 12, 0.1, "N.m", "");
    const A: Signal = Signal::ranged("A", 3, 16, false, 1e-4, 0, 62832, "rad", "");

    #[test]
    fn signed_fields_sign_extend_and_stay_in_their_bits() {
        for raw in [-2048, -1, 0, 1, 2047] {
            let mut word = !T.mask();
            T.write(&mut word, raw);
            assert_eq!(T.read(word), raw);
            assert_eq!(
                word | T.mask(),
                u64::MAX,
                "bits outside the field were touched"
            );
        }
    }

    #[test]
    fn quantize_rounds_and_rejects_out_of_range_and_nan() {
        assert_eq!(T.quantize(12.34), Ok(123));
        assert_eq!(T.quantize(-204.8), Ok(-2048));
        assert_eq!(T.quantize(204.7), Ok(2047));
        for bad in [204.8, -204.9, f32::NAN, f32::INFINITY] {
            match T.quantize(bad) {
                Err(EncodeError::OutOfRange { signal: "T", .. }) => {}
                other => panic!("{bad} gave {other:?}"),
            }
        }
        assert_eq!(A.quantize(core::f32::consts::TAU), Ok(62832));
        assert!(A.quantize(-1e-3).is_err());
        assert_eq!(
            A.check_raw(62833),
            Err(DecodeError::OutOfRange {
                signal: "A",
                raw: 62833
            })
        );
    }

    #[test]
    fn overlapping_signals_are_detected() {
        assert_eq!(union_mask(&[T, A]), None);
        let b = Signal::unsigned("B", 24, 8, 1.0, "", "");
        assert_eq!(union_mask(&[T, b]), Some(T.mask() | b.mask()));
    }
}
