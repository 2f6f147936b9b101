//! The candump log format of can-utils (`candump -l`), which `canplayer` replays and
//! python-can reads: one frame per line, `(seconds.micros) iface ID#DATA`, e.g.
//! `(0000000012.001000) vcan0 010#5A03E803E803E803`. IDs are 3 hex digits (standard) or 8
//! (extended); a remote frame is `ID#R` with an optional DLC digit.

use core::fmt;

use embedded_can::Frame;

use crate::frame::{id_from_raw, raw_id, CanFrame};

/// Writes one log line (with its newline): the parts before and after the interface name
/// put together in two small buffers and written as two strings (bus.log has one line per
/// frame; `{:010}` and `{:02X}` through the formatting machinery were a tenth of hil-sim's
/// run time).
pub fn write_line(
    w: &mut impl fmt::Write,
    time_us: u64,
    iface: &str,
    frame: &impl Frame,
) -> fmt::Result {
    LineWriter::default().write(w, time_us, iface, frame)
}

/// [`write_line`] for a whole log: it keeps the text of the last timestamp, which the frames
/// of one bus period share (hil-sim's bus.log: about three lines in four), and of its
/// seconds, which the periods of one second share.
#[derive(Default)]
pub struct LineWriter {
    /// The timestamp `head` shows, microseconds.
    time_us: Option<u64>,
    /// `(seconds.micros) `.
    head: Ascii,
}

/// Bytes at the end of a line's head from its microseconds on: 6 digits, `)` and ` `.
const MICROS_FROM_END: usize = 8;

impl LineWriter {
    /// Writes one log line, with its newline.
    pub fn write(
        &mut self,
        w: &mut impl fmt::Write,
        time_us: u64,
        iface: &str,
        frame: &impl Frame,
    ) -> fmt::Result {
        let mut result = Ok(());
        self.write_bytes(time_us, iface, frame, |part| {
            if result.is_ok() {
                result = core::str::from_utf8(part)
                    .map_err(|_| fmt::Error)
                    .and_then(|text| w.write_str(text));
            }
        });
        result
    }

    /// Hands one log line, with its newline, to `out` in three ASCII parts (before the
    /// interface name, the name, after it): for a byte sink, with no UTF-8 check of text
    /// that is ASCII by construction.
    pub fn write_bytes(
        &mut self,
        time_us: u64,
        iface: &str,
        frame: &impl Frame,
        mut out: impl FnMut(&[u8]),
    ) {
        let (secs, micros) = (time_us / 1_000_000, time_us % 1_000_000);
        match self.time_us {
            Some(t) if t == time_us => {}
            Some(t) if t / 1_000_000 == secs => {
                // the same second: only the microseconds change
                self.head.len = self.head.len.saturating_sub(MICROS_FROM_END);
                self.head.micros_tail(micros);
            }
            _ => {
                let head = &mut self.head;
                head.len = 0;
                head.push(b'(');
                head.decimal(secs, 10);
                head.push(b'.');
                head.micros_tail(micros);
            }
        }
        self.time_us = Some(time_us);
        out(self.head.as_bytes());
        out(iface.as_bytes());
        let mut tail = Ascii::default();
        tail.push(b' ');
        let digits = if frame.is_extended() { 8 } else { 3 };
        let id = raw_id(frame.id());
        for k in (0..digits).rev() {
            tail.push(hex(id >> (4 * k)));
        }
        tail.push(b'#');
        if frame.is_remote_frame() {
            tail.push(b'R');
            if frame.dlc() > 0 {
                tail.push(hex(frame.dlc() as u32));
            }
        } else {
            for &byte in frame.data() {
                tail.push(hex(u32::from(byte >> 4)));
                tail.push(hex(u32::from(byte)));
            }
        }
        tail.push(b'\n');
        out(tail.as_bytes());
    }
}

/// The upper-case hex digit of the low 4 bits of `v`, as ASCII.
fn hex(v: u32) -> u8 {
    b"0123456789ABCDEF"
        .get((v & 0xF) as usize)
        .copied()
        .unwrap_or(b'0')
}

/// A line's part in ASCII, long enough for the longest: `(` + 20 digits of seconds + `.` +
/// 6 + `) ` is 30; ` ` + 8 ID digits + `#` + 16 data digits + newline is 27.
#[derive(Default)]
struct Ascii {
    bytes: [u8; 32],
    len: usize,
}

impl Ascii {
    fn push(&mut self, b: u8) {
        if let Some(slot) = self.bytes.get_mut(self.len) {
            *slot = b;
            self.len += 1;
        }
    }

    /// `v` in decimal, zero-padded to at least `width` digits: its digits written in place,
    /// last first, two at a time.
    fn decimal(&mut self, v: u64, width: usize) {
        let digits = (v.checked_ilog10().unwrap_or(0) as usize + 1).max(width);
        let start = self.len;
        let Some(out) = self.bytes.get_mut(start..start + digits) else {
            return;
        };
        let mut rest = v;
        for pair in out.rchunks_mut(2) {
            let two = (rest % 100) as u8;
            rest /= 100;
            if let [tens, ones] = pair {
                (*tens, *ones) = (b'0' + two / 10, b'0' + two % 10);
            } else if let [ones] = pair {
                *ones = b'0' + two % 10;
            }
        }
        self.len += digits;
    }

    /// The head's last [`MICROS_FROM_END`] bytes: `micros` in 6 digits, `)` and ` `.
    fn micros_tail(&mut self, micros: u64) {
        self.decimal(micros, 6);
        self.push(b')');
        self.push(b' ');
    }

    fn as_bytes(&self) -> &[u8] {
        self.bytes.get(..self.len).unwrap_or(&[])
    }
}

/// One line of a log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LogLine<'a> {
    /// Timestamp, microseconds.
    pub time_us: u64,
    /// Interface name (`can0`, `vcan0`, `sim0`).
    pub iface: &'a str,
    /// The frame.
    pub frame: CanFrame,
}

/// Why a log line could not be read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum CandumpError {
    /// Not `(seconds.fraction)`.
    BadTimestamp,
    /// No interface name after the timestamp.
    MissingInterface,
    /// No `ID#DATA` field, or text after it.
    BadFrameField,
    /// Not 3 or 8 hex digits, or beyond 11 / 29 bits.
    BadId,
    /// Odd number of hex digits, a non-hex digit, or more than 8 bytes.
    BadData,
    /// A CAN FD frame (`ID##FLAGS DATA`): classic CAN only.
    FdFrame,
}

impl fmt::Display for CandumpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::BadTimestamp => "timestamp is not (seconds.fraction)",
            Self::MissingInterface => "no interface name",
            Self::BadFrameField => "frame is not one ID#DATA field",
            Self::BadId => "ID is not 3 or 8 hex digits of an 11/29-bit ID",
            Self::BadData => "data is not up to 8 bytes of hex",
            Self::FdFrame => "CAN FD frame (##): only classic CAN is supported",
        })
    }
}

impl core::error::Error for CandumpError {}

/// Reads one log line (surrounding whitespace allowed).
pub fn parse_line(line: &str) -> Result<LogLine<'_>, CandumpError> {
    let mut fields = line.split_ascii_whitespace();
    let time_us = parse_time(fields.next().ok_or(CandumpError::BadTimestamp)?)?;
    let iface = fields.next().ok_or(CandumpError::MissingInterface)?;
    let frame = fields.next().ok_or(CandumpError::BadFrameField)?;
    if fields.next().is_some() {
        return Err(CandumpError::BadFrameField);
    }
    Ok(LogLine {
        time_us,
        iface,
        frame: parse_frame(frame)?,
    })
}

fn parse_time(field: &str) -> Result<u64, CandumpError> {
    let inner = field
        .strip_prefix('(')
        .and_then(|f| f.strip_suffix(')'))
        .ok_or(CandumpError::BadTimestamp)?;
    let (secs, frac) = inner.split_once('.').ok_or(CandumpError::BadTimestamp)?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !digits(secs) || !digits(frac) || frac.len() > 9 {
        return Err(CandumpError::BadTimestamp);
    }
    let secs: u64 = secs.parse().map_err(|_| CandumpError::BadTimestamp)?;
    // Microseconds from the first six fraction digits, right-padded.
    let micros = frac
        .bytes()
        .chain(core::iter::repeat(b'0'))
        .take(6)
        .fold(0u64, |acc, b| acc * 10 + u64::from(b - b'0'));
    secs.checked_mul(1_000_000)
        .and_then(|us| us.checked_add(micros))
        .ok_or(CandumpError::BadTimestamp)
}

fn parse_frame(field: &str) -> Result<CanFrame, CandumpError> {
    let (id, data) = field.split_once('#').ok_or(CandumpError::BadFrameField)?;
    if data.starts_with('#') {
        return Err(CandumpError::FdFrame);
    }
    let extended = match id.len() {
        3 => false,
        8 => true,
        _ => return Err(CandumpError::BadId),
    };
    let raw = u32::from_str_radix(id, 16).map_err(|_| CandumpError::BadId)?;
    if !id.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(CandumpError::BadId);
    }
    let id = id_from_raw(raw, extended).ok_or(CandumpError::BadId)?;
    if let Some(dlc) = data.strip_prefix('R') {
        let dlc = match dlc {
            "" => 0,
            d => usize::from_str_radix(d, 16).map_err(|_| CandumpError::BadData)?,
        };
        return CanFrame::new_remote(id, dlc).ok_or(CandumpError::BadData);
    }
    if data.len() % 2 != 0 || data.len() > 16 {
        return Err(CandumpError::BadData);
    }
    let mut bytes = [0u8; 8];
    for (k, pair) in data.as_bytes().chunks(2).enumerate() {
        let text = core::str::from_utf8(pair).map_err(|_| CandumpError::BadData)?;
        if !text.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(CandumpError::BadData);
        }
        let byte = u8::from_str_radix(text, 16).map_err(|_| CandumpError::BadData)?;
        *bytes.get_mut(k).ok_or(CandumpError::BadData)? = byte;
    }
    CanFrame::new(id, bytes.get(..data.len() / 2).unwrap_or(&[])).ok_or(CandumpError::BadData)
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::{ExtendedId, StandardId};

    fn line(time_us: u64, frame: &CanFrame) -> String {
        let mut s = String::new();
        write_line(&mut s, time_us, "vcan0", frame).unwrap();
        s
    }

    #[test]
    fn writes_the_candump_l_format() {
        let id = StandardId::new(0x10).unwrap();
        let f = CanFrame::new(id, &[0x5A, 0x03, 0xE8]).unwrap();
        assert_eq!(
            line(12_001_000, &f),
            "(0000000012.001000) vcan0 010#5A03E8\n"
        );
        let x = CanFrame::new(ExtendedId::new(0x1ABCDEF).unwrap(), &[]).unwrap();
        assert_eq!(line(0, &x), "(0000000000.000000) vcan0 01ABCDEF#\n");
        let r = CanFrame::new_remote(id, 3).unwrap();
        assert_eq!(line(1, &r), "(0000000000.000001) vcan0 010#R3\n");
    }

    #[test]
    fn a_line_writer_keeps_its_timestamp_text_only_while_it_holds() {
        let f = CanFrame::new(StandardId::new(0x7FF).unwrap(), &[0xA5; 8]).unwrap();
        let mut w = LineWriter::default();
        // the same tick, the same second, the next second, back in time, past 10^10 s
        for t in [
            12_001_000,
            12_001_000,
            12_999_999,
            13_000_000,
            13_000_001,
            999_999,
            12_345_678_901_234_567,
            12_345_678_901_000_001,
        ] {
            let mut s = String::new();
            w.write(&mut s, t, "vcan0", &f).unwrap();
            assert_eq!(s, line(t, &f), "at {t} us");
        }
    }

    #[test]
    fn reads_what_candump_writes() {
        // Lines as can-utils' candump -l and python-can write them.
        let l = parse_line("(1436509052.249713) vcan0 044#2A366C2BBA").unwrap();
        assert_eq!(l.time_us, 1_436_509_052_249_713);
        assert_eq!(l.iface, "vcan0");
        assert_eq!(l.frame.raw_id(), 0x044);
        assert_eq!(l.frame.data(), &[0x2A, 0x36, 0x6C, 0x2B, 0xBA]);
        let r = parse_line("(1.5) can0 12345678#R").unwrap();
        assert_eq!(
            (r.time_us, r.frame.is_extended(), r.frame.is_remote_frame()),
            (1_500_000, true, true)
        );
        assert_eq!(parse_line("(0.0) can0 7FF#").unwrap().frame.dlc(), 0);
    }

    #[test]
    fn rejects_malformed_lines_with_the_reason() {
        use CandumpError::*;
        for (text, err) in [
            ("vcan0 010#00", BadTimestamp),
            ("(12) vcan0 010#00", BadTimestamp),
            ("(1.x) vcan0 010#00", BadTimestamp),
            ("(1.0)", MissingInterface),
            ("(1.0) vcan0", BadFrameField),
            ("(1.0) vcan0 010#00 extra", BadFrameField),
            ("(1.0) vcan0 10#00", BadId),
            ("(1.0) vcan0 800#00", BadId),
            ("(1.0) vcan0 +10#00", BadId),
            ("(1.0) vcan0 010#0", BadData),
            ("(1.0) vcan0 010#0G", BadData),
            ("(1.0) vcan0 010#000000000000000000", BadData),
            ("(1.0) vcan0 010#R9", BadData),
            ("(1.0) vcan0 010##100", FdFrame),
        ] {
            assert_eq!(parse_line(text), Err(err), "{text}");
        }
    }
}
