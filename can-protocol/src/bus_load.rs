//! Frame lengths on the wire and the bus load of the schedule in [`crate::spec`].
//!
//! A classic data frame is SOF, arbitration, control, data and a 15-bit CRC (the part that is
//! bit-stuffed: 34 + 8n bits with an 11-bit ID, 54 + 8n with a 29-bit one), then CRC
//! delimiter, ACK, EOF and the 3-bit interframe space (13 bits, never stuffed). A stuff bit is
//! inserted after five equal bits, so at most one per four bits after the first.

use core::fmt;

use embedded_can::{Frame, Id};

use crate::spec::{Rate, Sender, MESSAGES};

/// Bits of a classic data frame on the wire, worst case of bit stuffing, interframe space
/// included: 47 + 8n + floor((34 + 8n - 1) / 4) for an 11-bit ID (Davis et al., "Controller
/// Area Network (CAN) schedulability analysis: refuted, revisited and revised", 2007, Eq. 3).
pub const fn worst_case_bits(data_len: usize, extended: bool) -> u32 {
    let n = 8 * data_len as u32;
    let (stuffable, tail) = if extended { (54, 13) } else { (34, 13) };
    stuffable + n + tail + (stuffable + n - 1) / 4
}

/// Bits of this frame on the wire, with its actual stuff bits (CRC-15 computed), interframe
/// space included.
pub fn frame_bits(frame: &impl Frame) -> u32 {
    let mut wire = Wire::default();
    wire.push(false, 1); // SOF
    match frame.id() {
        Id::Standard(id) => {
            wire.push_bits(u32::from(id.as_raw()), 11);
            wire.push(frame.is_remote_frame(), 1); // RTR
            wire.push(false, 2); // IDE, r0
        }
        Id::Extended(id) => {
            wire.push_bits(id.as_raw() >> 18, 11);
            wire.push(true, 2); // SRR, IDE
            wire.push_bits(id.as_raw() & 0x3FFFF, 18);
            wire.push(frame.is_remote_frame(), 1); // RTR
            wire.push(false, 2); // r1, r0
        }
    }
    wire.push_bits(frame.dlc() as u32, 4);
    for &byte in frame.data() {
        wire.push_byte(byte);
    }
    let crc = wire.crc;
    wire.push_bits(u32::from(crc), 15);
    wire.bits + wire.stuffed + 13
}

/// The stuffed part of a frame, bit by bit.
#[derive(Clone, Copy, Default)]
struct Wire {
    bits: u32,
    stuffed: u32,
    run_bit: bool,
    run: u32,
    crc: u16,
}

impl Wire {
    fn push(&mut self, bit: bool, count: u32) {
        for _ in 0..count {
            self.bit(bit);
        }
    }

    /// The low `len` bits of `value`, MSB first: the odd bits one by one, then whole bytes
    /// from the tables (a run is always started: the SOF starts it).
    fn push_bits(&mut self, value: u32, len: u32) {
        let bytes = if self.run > 0 { len / 8 } else { 0 };
        for k in (8 * bytes..len).rev() {
            self.bit(value >> k & 1 == 1);
        }
        for k in (0..bytes).rev() {
            self.push_byte((value >> (8 * k)) as u8);
        }
    }

    /// The bits one by one: what the tables must match.
    #[cfg(test)]
    fn serial_bits(&mut self, value: u32, len: u32) {
        for k in (0..len).rev() {
            self.bit(value >> k & 1 == 1);
        }
    }

    /// Eight bits at once, MSB first, from the two tables: what eight `bit` calls do, for a
    /// run already started (the SOF starts it). The CRC register goes on after the CRC field
    /// too, unread.
    fn push_byte(&mut self, byte: u8) {
        let hi = usize::from((self.crc >> 7) as u8 ^ byte);
        let crc = CRC15_OF_BYTE.get(hi).copied().unwrap_or(0);
        self.crc = ((self.crc << 8) & 0x7FFF) ^ crc;
        let (run_bit, run, stuffed) = STUFF_OF_BYTE
            .get(run_state(self.run_bit, self.run))
            .and_then(|row| row.get(usize::from(byte)))
            .copied()
            .unwrap_or((false, 1, 0));
        self.bits += 8;
        self.stuffed += u32::from(stuffed);
        self.run_bit = run_bit;
        self.run = u32::from(run);
    }

    fn bit(&mut self, bit: bool) {
        self.crc = crc15_bit(self.crc, bit);
        self.bits += 1;
        (self.run_bit, self.run, self.stuffed) =
            stuff_bit(self.run_bit, self.run, bit, self.stuffed);
    }
}

/// CRC-15/CAN (polynomial 0x4599) after one more bit.
const fn crc15_bit(crc: u16, bit: bool) -> u16 {
    let feedback = bit ^ (crc >> 14 & 1 == 1);
    let shifted = (crc << 1) & 0x7FFF;
    if feedback {
        shifted ^ 0x4599
    } else {
        shifted
    }
}

/// The run (its level and length) and the stuff-bit count after one more bit.
const fn stuff_bit(run_bit: bool, run: u32, bit: bool, stuffed: u32) -> (bool, u32, u32) {
    let run = if run > 0 && bit == run_bit {
        run + 1
    } else {
        1
    };
    if run == 5 {
        // The stuff bit is the opposite level and starts the next run.
        (!bit, 1, stuffed + 1)
    } else {
        (bit, run, stuffed)
    }
}

/// Index of a started run (length 1 to 4) in [`STUFF_OF_BYTE`].
const fn run_state(run_bit: bool, run: u32) -> usize {
    run_bit as usize * 4 + (run as usize - 1)
}

/// The CRC contribution of a byte fed to a register whose top eight bits xor to its index.
// Indexing in a const block: out of bounds is a compile error, not a panic.
#[allow(clippy::indexing_slicing)]
const CRC15_OF_BYTE: [u16; 256] = {
    let mut table = [0; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 7;
        let mut k = 0;
        while k < 8 {
            crc = crc15_bit(crc, false);
            k += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// For each started run ([`run_state`]) and byte: the run after the byte's eight bits and the
/// stuff bits they take.
// Indexing in a const block: out of bounds is a compile error, not a panic.
#[allow(clippy::indexing_slicing)]
const STUFF_OF_BYTE: [[(bool, u8, u8); 256]; 8] = {
    let mut table = [[(false, 0, 0); 256]; 8];
    let mut state = 0;
    while state < 8 {
        let mut byte = 0;
        while byte < 256 {
            let (mut run_bit, mut run, mut stuffed) = (state >= 4, (state % 4 + 1) as u32, 0);
            let mut k = 8;
            while k > 0 {
                k -= 1;
                (run_bit, run, stuffed) = stuff_bit(run_bit, run, byte >> k & 1 == 1, stuffed);
            }
            table[state][byte] = (run_bit, run as u8, stuffed as u8);
            byte += 1;
        }
        state += 1;
    }
    table
};

#[cfg(test)]
mod tests {
    use super::Wire;

    #[test]
    fn a_byte_from_the_tables_is_eight_bits_one_by_one() {
        // every byte after every prefix of up to 11 bits (every run and many CRC states)
        for prefix_len in 1..=11u32 {
            for prefix in 0..(1u32 << prefix_len) {
                for byte in 0..=255u8 {
                    let mut a = Wire::default();
                    a.serial_bits(prefix, prefix_len);
                    let mut b = a;
                    a.serial_bits(u32::from(byte), 8);
                    b.push_byte(byte);
                    assert_eq!(
                        (a.bits, a.stuffed, a.run_bit, a.run, a.crc),
                        (b.bits, b.stuffed, b.run_bit, b.run, b.crc),
                        "byte {byte:#04x} after {prefix_len} bits {prefix:#x}"
                    );
                }
            }
        }
    }

    #[test]
    fn any_field_pushed_with_the_tables_is_its_bits_one_by_one() {
        let mut x: u32 = 0x1234_5678;
        for len in 1..=29u32 {
            for _ in 0..2000 {
                // xorshift32: many fields of every length after the SOF
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                let value = x & ((1u64 << len) - 1) as u32;
                let mut a = Wire::default();
                a.bit(x >> 31 == 1);
                let mut b = a;
                a.serial_bits(value, len);
                b.push_bits(value, len);
                assert_eq!(
                    (a.bits, a.stuffed, a.run_bit, a.run, a.crc),
                    (b.bits, b.stuffed, b.run_bit, b.run, b.crc),
                    "{len} bits {value:#x}"
                );
            }
        }
    }
}

/// One message's share of the schedule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Share {
    /// The message's name, as in the DBC.
    pub name: &'static str,
    /// First and last ID.
    pub ids: (u16, u16),
    /// Data bytes.
    pub len: usize,
    /// Worst-case bits per frame.
    pub bits: u32,
    /// Frames per second over all instances.
    pub frames_per_s: f32,
    /// Whether it is sent every control cycle (so scales with the control rate).
    pub per_cycle: bool,
}

impl Share {
    /// Worst-case bits per second.
    pub fn bits_per_s(&self) -> f32 {
        self.bits as f32 * self.frames_per_s
    }
}

/// Every message's worst-case share at a control rate, sporadic ones at their maximum rate.
pub fn schedule(control_hz: f32) -> impl Iterator<Item = Share> {
    MESSAGES.iter().map(move |spec| {
        let (rate, per_cycle) = match spec.rate {
            Rate::EveryCycle => (control_hz, true),
            Rate::Periodic(hz) | Rate::Sporadic(hz) => (hz, false),
        };
        Share {
            name: spec.name,
            ids: (spec.id, spec.id + spec.instances() - 1),
            len: spec.len,
            bits: worst_case_bits(spec.len, false),
            frames_per_s: rate * f32::from(spec.instances()),
            per_cycle,
        }
    })
}

/// Worst-case bus load of the schedule, as a fraction of the bit rate.
pub fn load(control_hz: f32, bitrate: f32) -> f32 {
    schedule(control_hz).map(|s| s.bits_per_s()).sum::<f32>() / bitrate
}

/// The highest control rate, Hz, at which the worst-case load stays at or under `max_load`.
pub fn max_control_rate(bitrate: f32, max_load: f32) -> f32 {
    // At 1 Hz a per-cycle share's bits per second are its bits per cycle.
    let (per_cycle, fixed) = schedule(1.0).fold((0.0, 0.0), |(c, f), s| match s.per_cycle {
        true => (c + s.bits_per_s(), f),
        false => (c, f + s.bits_per_s()),
    });
    (max_load * bitrate - fixed) / per_cycle
}

/// The budget: the worst-case load a schedule may have.
pub const MAX_LOAD: f32 = 0.60;

/// The README's bus-load section: the schedule at 1 kHz and the rates each bit rate allows.
pub fn write_report(w: &mut impl fmt::Write) -> fmt::Result {
    const CONTROL_HZ: f32 = 1000.0;
    writeln!(
        w,
        "| IDs | message | sender | rate | bytes | worst-case bits/frame | frames/s at 1 kHz | kbit/s |"
    )?;
    writeln!(w, "| --- | --- | --- | --- | ---: | ---: | ---: | ---: |")?;
    for (s, spec) in schedule(CONTROL_HZ).zip(MESSAGES) {
        let sender = match spec.sender {
            Sender::Node(node) => node.name(),
            Sender::EachDrive => "each drive",
            Sender::Any => "any node",
        };
        writeln!(
            w,
            "| {} | {} | {sender} | {} | {} | {} | {:.0} | {:.1} |",
            IdRange(s.ids),
            s.name,
            RateText(spec.rate),
            s.len,
            s.bits,
            s.frames_per_s,
            s.bits_per_s() / 1000.0
        )?;
    }
    writeln!(w)?;
    for bitrate in [1_000_000.0, 500_000.0] {
        writeln!(
            w,
            "- {} kbit/s: worst-case load at 1 kHz control {:.1} %; highest control rate at \
             {:.0} % load {:.0} Hz, at 100 % {:.0} Hz.",
            bitrate / 1000.0,
            100.0 * load(CONTROL_HZ, bitrate),
            100.0 * MAX_LOAD,
            max_control_rate(bitrate, MAX_LOAD),
            max_control_rate(bitrate, 1.0)
        )?;
    }
    let with_angle = load(CONTROL_HZ, 1e6)
        + 4.0 * (worst_case_bits(7, false) - worst_case_bits(5, false)) as f32 * CONTROL_HZ / 1e6;
    writeln!(
        w,
        "- Drive feedback carries state, speed and torque in 5 bytes; adding the 16-bit wheel \
         angle to every cycle (7 bytes) would take the load at 1 kHz on 1 Mbit/s to {:.1} %, \
         so the angle rides on the 10 Hz DriveStatus.",
        100.0 * with_angle
    )?;
    let one = worst_case_bits(8, false);
    let four = 4 * worst_case_bits(4, false);
    writeln!(
        w,
        "- One torque frame for all four drives costs {one} bits per cycle; four 4-byte frames \
         (one per drive) would cost {four}, {:.1} % more load at 1 kHz on 1 Mbit/s.",
        (four - one) as f32 * CONTROL_HZ / 1e4
    )
}

/// A rate, as the report prints it.
struct RateText(Rate);

impl fmt::Display for RateText {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Rate::EveryCycle => f.write_str("every cycle"),
            Rate::Periodic(hz) => write!(f, "{hz} Hz"),
            Rate::Sporadic(hz) => write!(f, "events, <= {hz} Hz"),
        }
    }
}

/// An ID or a range of IDs, as the reports print them.
pub(crate) struct IdRange(pub(crate) (u16, u16));

impl fmt::Display for IdRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (a, b) = self.0;
        if a == b {
            write!(f, "0x{a:03X}")
        } else {
            write!(f, "0x{a:03X}-0x{b:03X}")
        }
    }
}
