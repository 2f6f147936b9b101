//! The SDO server against a small dictionary, frame by frame as CiA 301 lays them out: both
//! directions, expedited and segmented; every broken transfer ends in its abort code with the
//! object unchanged and the server ready for the next one.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use can_protocol::canopen::sdo::SdoAbort;
use can_protocol::canopen::sdo_segments as seg;
use can_protocol::canopen::sdo_server::{Dictionary, Read, SdoServer, Written};
use proptest::prelude::*;
use seg::request as req;

/// 0x2000:1 a u32 (rw), 0x2000:2 a u32 (ro), 0x2100:0 a domain of up to 200 bytes, 0x1010:1
/// a write answered later.
#[derive(Default)]
struct Od {
    value: u32,
    domain: Vec<u8>,
    writes: usize,
}

impl Dictionary for Od {
    fn read(&mut self, index: u16, sub: u8, buf: &mut [u8]) -> Result<Read, SdoAbort> {
        let data = match (index, sub) {
            (0x2200, 0) => return Ok(Read::Later),
            (0x2000, 1 | 2) => self.value.to_le_bytes().to_vec(),
            (0x2100, 0) => self.domain.clone(),
            (0x2000 | 0x2100, _) => return Err(SdoAbort::NoSubIndex),
            _ => return Err(SdoAbort::NoObject),
        };
        let to = buf.get_mut(..data.len()).ok_or(SdoAbort::OutOfMemory)?;
        to.copy_from_slice(&data);
        Ok(Read::Now(data.len()))
    }

    fn may_write(&mut self, index: u16, sub: u8, size: Option<usize>) -> Result<(), SdoAbort> {
        match (index, sub, size) {
            (0x2000, 2, _) => Err(SdoAbort::ReadOnly),
            (0x2000 | 0x1010, 1, Some(4) | None) | (0x2100, 0 | 1, _) => Ok(()),
            (0x2000 | 0x1010, 1, Some(_)) => Err(SdoAbort::LengthMismatch),
            _ => Err(SdoAbort::NoObject),
        }
    }

    fn write(&mut self, index: u16, _sub: u8, data: &[u8]) -> Result<Written, SdoAbort> {
        self.writes += 1;
        match index {
            0x2000 => {
                let b: [u8; 4] = data.try_into().map_err(|_| SdoAbort::LengthMismatch)?;
                match u32::from_le_bytes(b) {
                    v if v > 1000 => Err(SdoAbort::ValueTooHigh),
                    v => {
                        self.value = v;
                        Ok(Written::Now)
                    }
                }
            }
            0x1010 => Ok(Written::Later),
            0x2100 if _sub == 1 => {
                self.domain = data.to_vec();
                Ok(Written::Later)
            }
            _ => {
                self.domain = data.to_vec();
                Ok(Written::Now)
            }
        }
    }
}

type Server = SdoServer<200>;

fn abort_code(r: [u8; 8]) -> Option<u32> {
    (r[0] == 0x80).then(|| u32::from_le_bytes([r[4], r[5], r[6], r[7]]))
}

/// A whole segmented download of `data` to 0x2100, toggling as it should.
fn download(s: &mut Server, od: &mut Od, data: &[u8]) -> Result<(), u32> {
    let size = (data.len() as u32).to_le_bytes();
    let r = s.on_request(&req(0x21, 0x2100, 0, size), od).unwrap();
    abort_code(r).map_or(Ok(()), Err)?;
    assert_eq!(r[0], 0x60);
    for (k, f) in seg::download_segments(data).enumerate() {
        let r = s.on_request(&f, od).unwrap();
        abort_code(r).map_or(Ok(()), Err)?;
        assert_eq!(r[0], seg::segment_confirmed(k), "segment {k}");
    }
    Ok(())
}

/// A whole upload of 0x2100: its bytes.
fn upload(s: &mut Server, od: &mut Od) -> Vec<u8> {
    let r = s.on_request(&seg::initiate_upload(0x2100, 0), od).unwrap();
    let size = match seg::upload_answer(&r).unwrap() {
        seg::Upload::Value(v) => return v.to_vec(),
        seg::Upload::Segmented(size) => size,
    };
    let mut got = vec![];
    for k in 0.. {
        let r = s.on_request(&seg::upload_segment(k), od).unwrap();
        let (data, last) =
            seg::upload_segment_data(&r, k).unwrap_or_else(|| panic!("segment {k}: {r:x?}"));
        got.extend_from_slice(data);
        if last {
            break;
        }
    }
    assert_eq!(got.len(), size);
    got
}

#[test]
fn expedited_reads_and_writes_and_their_refusals() {
    let (mut s, mut od) = (Server::new(), Od::default());
    let r = s.on_request(&req(0x23, 0x2000, 1, 42u32.to_le_bytes()), &mut od);
    assert_eq!(r, Some(req(0x60, 0x2000, 1, [0; 4])));
    let r = s.on_request(&req(0x40, 0x2000, 1, [0; 4]), &mut od);
    assert_eq!(r, Some(req(0x43, 0x2000, 1, 42u32.to_le_bytes())));
    for (frame, code) in [
        (req(0x23, 0x2000, 1, 5000u32.to_le_bytes()), 0x0609_0031),
        (req(0x23, 0x2000, 2, 7u32.to_le_bytes()), 0x0601_0002),
        (req(0x2B, 0x2000, 1, [7, 0, 0, 0]), 0x0607_0010),
        (req(0x40, 0x3000, 0, [0; 4]), 0x0602_0000),
        (req(0x40, 0x2000, 9, [0; 4]), 0x0609_0011),
        // block download and upload: not served
        (req(0xC6, 0x2100, 0, [0; 4]), 0x0504_0001),
        (req(0xA4, 0x2100, 0, [0; 4]), 0x0504_0001),
        // a segment with no transfer
        (req(0x00, 0, 0, [0; 4]), 0x0504_0001),
    ] {
        let r = s.on_request(&frame, &mut od).unwrap();
        assert_eq!(abort_code(r), Some(code), "{frame:x?}");
        assert_eq!(od.value, 42);
        assert!(!s.busy());
    }
}

#[test]
fn every_expedited_size_from_0_to_8_bytes_and_every_frame_length() {
    let (mut s, mut od) = (Server::new(), Od::default());
    for n in 0..=3u8 {
        // 4 - n bytes indicated for a 4-byte object
        let r = s
            .on_request(&req(0x23 | n << 2, 0x2000, 1, [9, 0, 0, 0]), &mut od)
            .unwrap();
        assert_eq!(abort_code(r).is_none(), n == 0, "n = {n}");
    }
    for len in 0..8 {
        let frame = [0x40u8, 0, 0x20, 1, 0, 0, 0, 0];
        let r = s.on_request(&frame[..len], &mut od).unwrap();
        assert_eq!(abort_code(r), Some(0x0504_0001), "{len} bytes");
    }
}

#[test]
fn segmented_both_ways_round_trips_every_length() {
    let (mut s, mut od) = (Server::new(), Od::default());
    for len in [5, 7, 8, 13, 14, 15, 199, 200] {
        let data: Vec<u8> = (0..len).map(|k| (k * 7 + len) as u8).collect();
        download(&mut s, &mut od, &data).unwrap();
        assert_eq!(od.domain, data);
        assert_eq!(upload(&mut s, &mut od), data);
    }
}

#[test]
fn a_toggle_error_aborts_and_changes_nothing() {
    let (mut s, mut od) = (Server::new(), Od::default());
    download(&mut s, &mut od, &[1; 20]).unwrap();
    let writes = od.writes;
    s.on_request(&req(0x21, 0x2100, 0, 20u32.to_le_bytes()), &mut od);
    s.on_request(&[0x00, 2, 2, 2, 2, 2, 2, 2], &mut od);
    let r = s.on_request(&[0x00, 2, 2, 2, 2, 2, 2, 2], &mut od).unwrap();
    assert_eq!(abort_code(r), Some(0x0503_0000));
    assert_eq!((od.domain.clone(), od.writes), (vec![1; 20], writes));
    download(&mut s, &mut od, &[3; 9]).unwrap();
    assert_eq!(od.domain, [3; 9]);
}

#[test]
fn a_transfer_that_stops_halfway_times_out_and_changes_nothing() {
    let (mut s, mut od) = (Server::new(), Od::default());
    s.on_request(&req(0x21, 0x2100, 0, 20u32.to_le_bytes()), &mut od);
    s.on_request(&[0x00, 2, 2, 2, 2, 2, 2, 2], &mut od);
    assert_eq!(s.time_out().and_then(abort_code), Some(0x0504_0000));
    assert!(!s.busy() && od.domain.is_empty());
    download(&mut s, &mut od, &[4; 8]).unwrap();
}

#[test]
fn more_than_announced_or_than_the_buffer_is_too_long() {
    let (mut s, mut od) = (Server::new(), Od::default());
    let r = s
        .on_request(&req(0x21, 0x2100, 0, 201u32.to_le_bytes()), &mut od)
        .unwrap();
    assert_eq!(abort_code(r), Some(0x0607_0012));
    // 8 announced, 14 sent
    s.on_request(&req(0x21, 0x2100, 0, 8u32.to_le_bytes()), &mut od);
    s.on_request(&[0x00, 1, 1, 1, 1, 1, 1, 1], &mut od);
    let r = s.on_request(&[0x11, 1, 1, 1, 1, 1, 1, 1], &mut od).unwrap();
    assert_eq!(abort_code(r), Some(0x0607_0012));
    // 20 announced, 7 sent
    s.on_request(&req(0x21, 0x2100, 0, 20u32.to_le_bytes()), &mut od);
    let r = s.on_request(&[0x01, 1, 1, 1, 1, 1, 1, 1], &mut od).unwrap();
    assert_eq!(abort_code(r), Some(0x0607_0013));
    // no size announced: the buffer bounds it
    s.on_request(&req(0x20, 0x2100, 0, [0; 4]), &mut od);
    let mut r = None;
    for k in 0..40u8 {
        r = s.on_request(&[(k & 1) << 4, 1, 1, 1, 1, 1, 1, 1], &mut od);
        if r.and_then(abort_code).is_some() {
            break;
        }
    }
    assert_eq!(r.and_then(abort_code), Some(0x0607_0012));
    assert!(od.domain.is_empty() && !s.busy());
}

#[test]
fn two_clients_interleaving_both_fail_and_nothing_changes() {
    let (mut s, mut od) = (Server::new(), Od::default());
    od.value = 1;
    s.on_request(&req(0x21, 0x2100, 0, 14u32.to_le_bytes()), &mut od);
    s.on_request(&[0x00, 1, 1, 1, 1, 1, 1, 1], &mut od);
    // the second client's initiate ends the first one's transfer
    let r = s.on_request(&req(0x23, 0x2000, 1, 9u32.to_le_bytes()), &mut od);
    assert_eq!(r.and_then(abort_code), Some(0x0504_0001));
    // the first client's next segment finds no transfer
    let r = s.on_request(&[0x11, 1, 1, 1, 1, 1, 1, 1], &mut od);
    assert_eq!(r.and_then(abort_code), Some(0x0504_0001));
    assert_eq!((od.value, od.domain.len()), (1, 0));
    // an upload interrupted by a download initiate
    download(&mut s, &mut od, &[5; 30]).unwrap();
    s.on_request(&req(0x40, 0x2100, 0, [0; 4]), &mut od);
    let r = s.on_request(&req(0x21, 0x2100, 0, 3u32.to_le_bytes()), &mut od);
    assert_eq!(r.and_then(abort_code), Some(0x0504_0001));
    assert_eq!(upload(&mut s, &mut od), vec![5; 30]);
}

#[test]
fn a_client_abort_ends_its_transfer_silently() {
    let (mut s, mut od) = (Server::new(), Od::default());
    s.on_request(&req(0x21, 0x2100, 0, 14u32.to_le_bytes()), &mut od);
    let r = s.on_request(&req(0x80, 0x2100, 0, 0x0504_0000u32.to_le_bytes()), &mut od);
    assert_eq!(r, None);
    assert!(!s.busy());
    download(&mut s, &mut od, &[6; 10]).unwrap();
}

#[test]
fn a_write_the_node_answers_later_holds_the_channel_until_it_does() {
    let (mut s, mut od) = (Server::new(), Od::default());
    let save = req(0x23, 0x1010, 1, *b"save");
    assert_eq!(s.on_request(&save, &mut od), None);
    assert!(s.deferred());
    assert_eq!(s.time_out(), None, "a save is not timed out by the server");
    let r = s.on_request(&req(0x40, 0x2000, 1, [0; 4]), &mut od);
    assert_eq!(r.and_then(abort_code), Some(0x0504_0001));
    assert_eq!(s.finish(Ok(())), Some(req(0x60, 0x1010, 1, [0; 4])));
    assert_eq!(s.finish(Ok(())), None);
    s.on_request(&save, &mut od);
    let r = s.finish(Err(SdoAbort::CannotStore)).unwrap();
    assert_eq!(abort_code(r), Some(0x0800_0020));
    // a segmented download the node finishes later is confirmed as its last segment is
    // (0x20 | toggle), not as the initiate was (0x60): python canopen checks
    for len in [9usize, 14, 20] {
        let data = vec![3u8; len];
        s.on_request(&req(0x21, 0x2100, 1, (len as u32).to_le_bytes()), &mut od);
        let segments = len.div_ceil(7);
        for k in 0..segments {
            let t = (k as u8 & 1) << 4;
            let chunk = &data[k * 7..(k * 7 + 7).min(len)];
            let last = u8::from(k + 1 == segments);
            let mut f = [
                t | ((7 - chunk.len()) as u8) << 1 | last,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
            ];
            f[1..1 + chunk.len()].copy_from_slice(chunk);
            let r = s.on_request(&f, &mut od);
            if last == 0 {
                assert_eq!(r.map(|r| r[0]), Some(0x20 | t));
            } else {
                assert_eq!(r, None);
                assert_eq!(
                    s.finish(Ok(())).map(|r| r[0]),
                    Some(0x20 | t),
                    "{len} bytes"
                );
            }
        }
    }
}

#[test]
fn a_read_the_node_answers_later_holds_the_channel_until_it_does() {
    let (mut s, mut od) = (Server::new(), Od::default());
    let read = req(0x40, 0x2200, 0, [0; 4]);
    assert_eq!(s.on_request(&read, &mut od), None);
    assert!(s.deferred());
    let r = s.on_request(&req(0x40, 0x2000, 1, [0; 4]), &mut od);
    assert_eq!(r.and_then(abort_code), Some(0x0504_0001));
    // a long value: then a segmented upload of it
    let r = s.finish_read(Ok(&[7; 12])).unwrap();
    assert_eq!(r, req(0x41, 0x2200, 0, 12u32.to_le_bytes()));
    let r = s.on_request(&[0x60, 0, 0, 0, 0, 0, 0, 0], &mut od).unwrap();
    assert_eq!(r, [0x00, 7, 7, 7, 7, 7, 7, 7]);
    let r = s.on_request(&[0x70, 0, 0, 0, 0, 0, 0, 0], &mut od).unwrap();
    assert_eq!(r, [0x10 | 2 << 1 | 1, 7, 7, 7, 7, 7, 0, 0]);
    s.on_request(&read, &mut od);
    assert_eq!(
        s.finish_read(Ok(&[1, 2])),
        Some(req(0x4B, 0x2200, 0, [1, 2, 0, 0]))
    );
    s.on_request(&read, &mut od);
    let r = s.finish_read(Err(SdoAbort::DeviceState)).unwrap();
    assert_eq!(abort_code(r), Some(0x0800_0022));
}

proptest! {
    /// Any sequence of frames: the server never panics, answers each with at most one frame,
    /// and ends idle or in a transfer that a time-out ends.
    #[test]
    fn any_frames_leave_a_server_that_serves_the_next_transfer(
        frames in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..9), 0..40)
    ) {
        let (mut s, mut od) = (Server::new(), Od::default());
        for f in &frames {
            s.on_request(f, &mut od);
        }
        // a transfer left open ends at the node's time-out; one the node answers later ends
        // with the node's answer
        s.finish(Ok(()));
        s.finish_read(Ok(&[1]));
        s.time_out();
        prop_assert!(!s.busy());
        download(&mut s, &mut od, &[8; 12]).unwrap();
        prop_assert_eq!(upload(&mut s, &mut od), vec![8; 12]);
    }
}
