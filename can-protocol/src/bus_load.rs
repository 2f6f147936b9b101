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
/// space included. The fields before the data go as one number; the CRC takes whole bytes
/// from a table, the stuffing chunks of up to eight bits from another.
pub fn frame_bits(frame: &impl Frame) -> u32 {
    let rtr = u64::from(frame.is_remote_frame());
    let dlc = frame.dlc() as u64 & 0xF;
    // SOF = 0 and the fields up to the data, as (value, bits)
    let (head, head_len) = match frame.id() {
        // SOF, ID, RTR, IDE = 0, r0 = 0, DLC
        Id::Standard(id) => (u64::from(id.as_raw()) << 7 | rtr << 6 | dlc, 19u32),
        Id::Extended(id) => {
            // SOF, base ID, SRR = 1, IDE = 1, ID extension, RTR, r1 = 0, r0 = 0, DLC
            let raw = u64::from(id.as_raw());
            let (base, ext) = (raw >> 18, raw & 0x3FFFF);
            (base << 27 | 0b11 << 25 | ext << 7 | rtr << 6 | dlc, 39)
        }
    };
    let data = frame.data();
    // The CRC register starts at zero, so leading zero bits leave it there: the head goes in
    // as whole bytes, zero-padded in front.
    let head_crc = (0..head_len.div_ceil(8))
        .rev()
        .fold(0, |crc, k| crc15_byte(crc, (head >> (8 * k)) as u8));
    let crc = data.iter().fold(head_crc, |crc, &b| crc15_byte(crc, b));
    let mut run = Run::IDLE;
    run.push(head, head_len);
    for &b in data {
        run.chunk(u64::from(b), 8);
    }
    run.push(u64::from(crc), 15);
    head_len + 8 * data.len() as u32 + 15 + run.stuffed + 13
}

/// CRC-15/CAN after eight more bits, MSB first, from [`CRC15_OF_BYTE`].
fn crc15_byte(crc: u16, byte: u8) -> u16 {
    let hi = usize::from((crc >> 7) as u8 ^ byte);
    ((crc << 8) & 0x7FFF) ^ CRC15_OF_BYTE.get(hi).copied().unwrap_or(0)
}

/// The run of equal bits on the wire and the stuff bits so far.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Run {
    /// Its level (true: recessive) and length, 1 to 4.
    bit: bool,
    len: u32,
    stuffed: u32,
}

impl Run {
    /// Before the SOF: the idle bus is recessive, so the dominant SOF starts a new run, as it
    /// does on the wire.
    const IDLE: Self = Self {
        bit: true,
        len: 1,
        stuffed: 0,
    };

    /// The low `len` bits of `value`, MSB first: the odd bits as one chunk, then whole bytes.
    fn push(&mut self, value: u64, len: u32) {
        let odd = len % 8;
        if odd > 0 {
            self.chunk(value >> (len - odd), odd);
        }
        for k in (0..len / 8).rev() {
            self.chunk(value >> (8 * k), 8);
        }
    }

    /// The low `k` (1 to 8) bits of `value`, from [`STUFF_OF_CHUNK`].
    fn chunk(&mut self, value: u64, k: u32) {
        let bits = (value & ((1 << k) - 1)) as usize;
        let index = chunk_index(k as usize, run_state(self.bit, self.len), bits);
        let packed = STUFF_OF_CHUNK.get(index).copied().unwrap_or(0);
        self.bit = packed & 1 == 1;
        self.len = u32::from(packed >> 1 & 0b111);
        self.stuffed += u32::from(packed >> 4);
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

/// Index of a run (length 1 to 4) in a chunk length's part of [`STUFF_OF_CHUNK`].
const fn run_state(run_bit: bool, run: u32) -> usize {
    run_bit as usize * 4 + (run as usize).saturating_sub(1)
}

/// Where (chunk length `k`, run state, chunk bits) sits in [`STUFF_OF_CHUNK`]: the parts for
/// k = 1, 2, ... follow each other, 8 run states x 2^k entries each.
const fn chunk_index(k: usize, state: usize, bits: usize) -> usize {
    8 * ((1 << k) - 2) + state * (1 << k) + bits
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

/// For each chunk length k (1 to 8), run state ([`run_state`]) and k bits: the run after
/// them and the stuff bits they take, packed as level (bit 0), length (bits 1-3) and stuff
/// bits (bits 4-5; eight bits take at most two).
// Indexing in a const block: out of bounds is a compile error, not a panic.
#[allow(clippy::indexing_slicing)]
const STUFF_OF_CHUNK: [u8; chunk_index(9, 0, 0)] = {
    let mut table = [0; chunk_index(9, 0, 0)];
    let mut k = 1;
    while k <= 8 {
        let mut state = 0;
        while state < 8 {
            let mut bits = 0;
            while bits < 1 << k {
                let (mut run_bit, mut run, mut stuffed) = (state >= 4, (state % 4 + 1) as u32, 0);
                let mut j = k;
                while j > 0 {
                    j -= 1;
                    (run_bit, run, stuffed) = stuff_bit(run_bit, run, bits >> j & 1 == 1, stuffed);
                }
                table[chunk_index(k, state, bits)] =
                    run_bit as u8 | (run as u8) << 1 | (stuffed as u8) << 4;
                bits += 1;
            }
            state += 1;
        }
        k += 1;
    }
    table
};

#[cfg(test)]
mod tests {
    use super::{crc15_bit, frame_bits, stuff_bit, Run};
    use crate::CanFrame;
    use embedded_can::{ExtendedId, Frame, Id, StandardId};

    /// The stuffed part of a frame bit by bit: the reference the tables must match.
    #[derive(Clone, Copy, Default)]
    struct Serial {
        bits: u32,
        stuffed: u32,
        run_bit: bool,
        run: u32,
        crc: u16,
    }

    impl Serial {
        /// The low `len` bits of `value`, MSB first.
        fn push(&mut self, value: u32, len: u32) {
            for k in (0..len).rev() {
                let bit = value >> k & 1 == 1;
                self.crc = crc15_bit(self.crc, bit);
                self.bits += 1;
                (self.run_bit, self.run, self.stuffed) =
                    stuff_bit(self.run_bit, self.run, bit, self.stuffed);
            }
        }
    }

    /// A frame's length field by field and bit by bit, as ISO 11898-1 lists the fields.
    fn serial_frame_bits(f: &CanFrame) -> u32 {
        let mut w = Serial::default();
        let rtr = u32::from(f.is_remote_frame());
        w.push(0, 1); // SOF
        match f.id() {
            Id::Standard(id) => {
                w.push(u32::from(id.as_raw()), 11);
                w.push(rtr, 1);
                w.push(0, 2); // IDE, r0
            }
            Id::Extended(id) => {
                w.push(id.as_raw() >> 18, 11);
                w.push(0b11, 2); // SRR, IDE
                w.push(id.as_raw() & 0x3FFFF, 18);
                w.push(rtr, 1);
                w.push(0, 2); // r1, r0
            }
        }
        w.push(f.dlc() as u32, 4);
        for &b in f.data() {
            w.push(u32::from(b), 8);
        }
        let crc = w.crc;
        w.push(u32::from(crc), 15);
        w.bits + w.stuffed + 13
    }

    #[test]
    fn a_chunk_from_the_table_is_its_bits_one_by_one() {
        // every chunk of 1 to 8 bits after every prefix of up to 11 bits (every run); the
        // bits above the chunk's are ignored
        for k in 1..=8u32 {
            for prefix_len in 1..=11u32 {
                for prefix in 0..(1u32 << prefix_len) {
                    for bits in 0..(1u32 << k) {
                        let mut a = Serial::default();
                        a.push(prefix, prefix_len);
                        let mut b = Run {
                            bit: a.run_bit,
                            len: a.run,
                            stuffed: a.stuffed,
                        };
                        b.chunk(u64::from(bits) | 0xF00, k);
                        a.push(bits, k);
                        assert_eq!(
                            (a.run_bit, a.run, a.stuffed),
                            (b.bit, b.len, b.stuffed),
                            "{k} bits {bits:#x} after {prefix_len} bits {prefix:#x}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn frame_bits_is_the_frame_bit_by_bit() {
        let mut x: u32 = 0x9E37_79B9;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x
        };
        for k in 0..20_000u32 {
            let raw = next();
            let id: Id = if k % 2 == 0 {
                StandardId::new((raw & 0x7FF) as u16).unwrap().into()
            } else {
                ExtendedId::new(raw & 0x1FFF_FFFF).unwrap().into()
            };
            let len = (next() % 9) as usize;
            let data: [u8; 8] = core::array::from_fn(|_| next() as u8);
            let f = if k % 5 == 0 {
                CanFrame::new_remote(id, len).unwrap()
            } else {
                CanFrame::new(id, &data[..len]).unwrap()
            };
            assert_eq!(frame_bits(&f), serial_frame_bits(&f), "{f:?}");
        }
        // long runs: all-zero and all-one payloads, where every fifth bit is stuffed
        for byte in [0x00, 0xFF] {
            for id in [0x000, 0x7FF] {
                let f = CanFrame::new(StandardId::new(id).unwrap(), &[byte; 8]).unwrap();
                assert_eq!(frame_bits(&f), serial_frame_bits(&f), "{f:?}");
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
    /// The missions it is sent in.
    pub mode: Mode,
}

/// The missions a share of the bus is sent in. Velocity mode and the other missions exclude
/// each other (a start picks one), so a load counts the busier of the two, not their sum.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// In every mission.
    Always,
    /// On a path (a preset, a streamed route, a goal): the node's SDO server at its full rate.
    Path,
    /// In velocity mode: the host's set-points, and the node's SDO server at its slower
    /// rate there.
    Velocity,
}

impl Mode {
    /// The missions a message on `id` is sent in (the plan's single velocity-mode message).
    pub fn of(id: u16) -> Self {
        match id {
            crate::spec::id::VELOCITY_COMMAND => Mode::Velocity,
            _ => Mode::Always,
        }
    }

    /// The label the reports add to a share's name (none for every mission).
    pub fn label(self) -> &'static str {
        match self {
            Mode::Always => "",
            Mode::Path => " (path missions)",
            Mode::Velocity => " (velocity mode)",
        }
    }
}

impl Share {
    /// Worst-case bits per second.
    pub fn bits_per_s(&self) -> f32 {
        self.bits as f32 * self.frames_per_s
    }
}

/// The worst-case bits per second of `shares` as (those sent every control cycle, the rest):
/// the rest counts every mission's shares once and the busier of path missions and velocity
/// mode on top.
pub(crate) fn worst_bits(shares: impl Iterator<Item = Share>) -> (f32, f32) {
    let (mut cycle, mut fixed, mut path, mut velocity) = (0.0, 0.0, 0.0, 0.0);
    for s in shares {
        let b = s.bits_per_s();
        match (s.per_cycle, s.mode) {
            (true, _) => cycle += b,
            (false, Mode::Always) => fixed += b,
            (false, Mode::Path) => path += b,
            (false, Mode::Velocity) => velocity += b,
        }
    }
    (cycle, fixed + f32::max(path, velocity))
}

/// Every message's worst-case share at a control rate, sporadic ones at their maximum rate,
/// then the controller node's SDO server at its paced rate.
pub fn schedule(control_hz: f32) -> impl Iterator<Item = Share> {
    let messages = MESSAGES.iter().map(move |spec| {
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
            mode: Mode::of(spec.id),
        }
    });
    messages.chain(crate::canopen::layout::node_sdo_shares())
}

/// Worst-case bus load of the schedule, as a fraction of the bit rate (the busier of path
/// missions and velocity mode: see [`Mode`]).
pub fn load(control_hz: f32, bitrate: f32) -> f32 {
    let (cycle, fixed) = worst_bits(schedule(control_hz));
    (cycle + fixed) / bitrate
}

/// The highest control rate, Hz, at which the worst-case load stays at or under `max_load`.
pub fn max_control_rate(bitrate: f32, max_load: f32) -> f32 {
    // At 1 Hz a per-cycle share's bits per second are its bits per cycle.
    let (per_cycle, fixed) = worst_bits(schedule(1.0));
    (max_load * bitrate - fixed) / per_cycle
}

/// The velocity set-points' budgeted rate, Hz (the host sends 10-50 Hz).
pub const VELOCITY_HZ: f32 = match crate::spec::VELOCITY_COMMAND.rate {
    Rate::Periodic(hz) | Rate::Sporadic(hz) => hz,
    Rate::EveryCycle => 0.0,
};

/// The budget: the worst-case load a schedule may have.
pub const MAX_LOAD: f32 = 0.60;

/// The README's bus-load section: the schedule at 1 kHz and the rates each bit rate allows.
pub fn write_report(w: &mut impl fmt::Write) -> fmt::Result {
    const CONTROL_HZ: f32 = 1000.0;
    let header = ["IDs", "message", "sender", "rate"];
    write_share_table(w, header, schedule(CONTROL_HZ), |w, k, s| {
        let (sender, rate) = match MESSAGES.get(k) {
            Some(spec) => (
                match spec.sender {
                    Sender::Node(node) => node.name(),
                    Sender::EachDrive => "each drive",
                    Sender::Any => "any node",
                },
                RateText(spec.rate),
            ),
            // the controller node's SDO server: requests and answers, each at its rate
            None => (
                "host, controller",
                RateText(Rate::Sporadic(s.frames_per_s / 2.0)),
            ),
        };
        write!(w, " {sender} | {rate} |")
    })?;
    writeln!(w)?;
    writeln!(
        w,
        "- Velocity mode and the path missions exclude each other: a load counts the busier of \
         the two (velocity mode's set-points at {:.0} Hz and the node's SDO server at {:.0} \
         answers/s there, or the server at {:.0} answers/s on a path), not both.",
        VELOCITY_HZ,
        crate::canopen::layout::NODE_SDO_ANSWERS_PER_S_VELOCITY_MODE,
        crate::canopen::layout::NODE_SDO_ANSWERS_PER_S,
    )?;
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

/// The reports' Markdown table of `shares`: the `header`'s columns (the IDs, the flow's name,
/// then those `cells` writes for the k-th share, each as ` text |`), then bytes, worst-case bits
/// per frame, frames per second at the 1 kHz control rate, and kbit/s.
pub(crate) fn write_share_table<W: fmt::Write, const N: usize>(
    w: &mut W,
    header: [&str; N],
    shares: impl Iterator<Item = Share>,
    mut cells: impl FnMut(&mut W, usize, &Share) -> fmt::Result,
) -> fmt::Result {
    for h in header {
        write!(w, "| {h} ")?;
    }
    writeln!(
        w,
        "| bytes | worst-case bits/frame | frames/s at 1 kHz | kbit/s |"
    )?;
    for _ in header {
        write!(w, "| --- ")?;
    }
    writeln!(w, "| ---: | ---: | ---: | ---: |")?;
    for (k, s) in shares.enumerate() {
        write!(w, "| {} | {}{} |", IdRange(s.ids), s.name, s.mode.label())?;
        cells(w, k, &s)?;
        writeln!(
            w,
            " {} | {} | {:.0} | {:.1} |",
            s.len,
            s.bits,
            s.frames_per_s,
            s.bits_per_s() / 1000.0
        )?;
    }
    Ok(())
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
