//! Arbitrary frames into the receiver: it must never panic, must account for every frame, and
//! whatever it accepts must be exactly the frame the encoder makes of the decoded message.
//! Each frame also goes through the CANopen decoder: whatever it accepts must encode to a frame
//! that decodes to the same message. The same bytes also go through the candump line parser.
#![no_main]

use can_protocol::frame::id_from_raw;
use can_protocol::{candump, canopen, decode, CanFrame, Receiver};
use embedded_can::Frame;
use libfuzzer_sys::fuzz_target;

/// Splits the input into frames: a flags byte (bit 0 extended, bit 1 remote, bits 4-7 length),
/// four ID bytes, then the data bytes.
fn frames(mut input: &[u8]) -> impl Iterator<Item = CanFrame> + '_ {
    core::iter::from_fn(move || {
        let (&flags, rest) = input.split_first()?;
        let id = rest.get(..4)?;
        let raw = u32::from_le_bytes([id[0], id[1], id[2], id[3]]);
        let (extended, remote) = (flags & 1 == 1, flags & 2 == 2);
        let raw = if extended { raw & 0x1FFF_FFFF } else { raw & 0x7FF };
        let len = usize::from(flags >> 4).min(8).min(rest.len() - 4);
        let data = &rest[4..4 + len];
        input = &rest[4 + len..];
        let id = id_from_raw(raw, extended)?;
        if remote {
            CanFrame::new_remote(id, len)
        } else {
            CanFrame::new(id, data)
        }
    })
}

fuzz_target!(|input: &[u8]| {
    let mut rx = Receiver::new(2);
    let mut fed = 0u32;
    for frame in frames(input) {
        fed += 1;
        if let Ok(m) = canopen::decode(&frame) {
            let again: CanFrame = canopen::encode(&m).expect("decoded CANopen messages encode");
            assert_eq!(canopen::decode(&again), Ok(m), "CANopen message not canonical");
        }
        if rx.receive(&frame).is_ok() {
            let decoded = decode(&frame).expect("accepted frames decode");
            let again: CanFrame = decoded
                .message
                .encode(decoded.counter.unwrap_or(0))
                .expect("accepted messages encode");
            assert_eq!(again, frame, "accepted frame is not canonical");
        }
    }
    let stats = rx.stats();
    assert_eq!(stats.accepted + stats.rejected(), fed, "a frame went uncounted");
    if let Ok(text) = core::str::from_utf8(input) {
        for line in text.lines() {
            if let Ok(l) = candump::parse_line(line) {
                let mut out = String::new();
                candump::write_line(&mut out, l.time_us, l.iface, &l.frame).unwrap();
                let back = candump::parse_line(&out).expect("written lines parse");
                assert_eq!((back.time_us, back.frame), (l.time_us, l.frame));
            }
        }
    }
});
