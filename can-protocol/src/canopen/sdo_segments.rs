//! The client's side of a segmented SDO transfer (CiA 301 Sec. 7.2.4.3.3-7.2.4.3.6): the
//! frames a client sends, and what it reads from a server's answers. The server side is
//! [`super::sdo_server`]; a client that moves more than 4 bytes (firmware-host's `ssmr-param`,
//! the tests of the node's dictionary) builds its frames here.

/// The toggle bit of segment `k` (0 for the first), in the command byte.
pub const fn toggle(k: usize) -> u8 {
    ((k & 1) as u8) << 4
}

/// An 8-byte SDO frame: its command byte, the object and 4 bytes of data.
pub const fn request(command: u8, index: u16, sub: u8, data: [u8; 4]) -> [u8; 8] {
    let [a, b] = index.to_le_bytes();
    let [d0, d1, d2, d3] = data;
    [command, a, b, sub, d0, d1, d2, d3]
}

/// The request that starts writing `data` to an object: expedited with its size for 1 to 4
/// bytes, else a segmented download announcing its size.
pub fn initiate_download(index: u16, sub: u8, data: &[u8]) -> [u8; 8] {
    if (1..=4).contains(&data.len()) {
        let mut d = [0; 4];
        for (to, from) in d.iter_mut().zip(data) {
            *to = *from;
        }
        let n = (4 - data.len()) as u8;
        return request(0x23 | n << 2, index, sub, d);
    }
    request(0x21, index, sub, (data.len() as u32).to_le_bytes())
}

/// The request that starts reading an object.
pub const fn initiate_upload(index: u16, sub: u8) -> [u8; 8] {
    let [a, b] = index.to_le_bytes();
    [0x40, a, b, sub, 0, 0, 0, 0]
}

/// The segments of a segmented download of `data`, after its initiate: 7 bytes each, the
/// last one marked, the toggle alternating from 0.
pub fn download_segments(data: &[u8]) -> impl Iterator<Item = [u8; 8]> + '_ {
    let segments = data.len().div_ceil(7);
    data.chunks(7).enumerate().map(move |(k, chunk)| {
        let last = u8::from(k + 1 == segments);
        let mut f = [
            toggle(k) | ((7 - chunk.len()) as u8) << 1 | last,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
        ];
        for (to, from) in f.iter_mut().skip(1).zip(chunk) {
            *to = *from;
        }
        f
    })
}

/// The server's confirmation of download segment `k`.
pub const fn segment_confirmed(k: usize) -> u8 {
    0x20 | toggle(k)
}

/// The request for upload segment `k`.
pub const fn upload_segment(k: usize) -> [u8; 8] {
    [0x60 | toggle(k), 0, 0, 0, 0, 0, 0, 0]
}

/// What an answer to an initiated upload holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Upload<'a> {
    /// The whole value, expedited.
    Value(&'a [u8]),
    /// A segmented upload of this many bytes follows.
    Segmented(usize),
}

/// The abort a client sends to end its transfer of `index`:`sub` (CiA 301's abort transfer,
/// command 0x80, with `code`).
pub const fn abort(index: u16, sub: u8, code: super::SdoAbort) -> [u8; 8] {
    request(0x80, index, sub, code.code().to_le_bytes())
}

/// The abort code of an answer that is an abort, `None` for any other answer.
pub const fn abort_of(answer: &[u8; 8]) -> Option<super::SdoAbort> {
    let [command, _, _, _, a, b, c, d] = *answer;
    if command == 0x80 {
        Some(super::SdoAbort::of_code(u32::from_le_bytes([a, b, c, d])))
    } else {
        None
    }
}

/// The answer to an upload's initiate, or `None` for another answer (an abort, say).
pub fn upload_answer(answer: &[u8; 8]) -> Option<Upload<'_>> {
    let [command, _, _, _, a, b, c, d] = *answer;
    if command & 0xE0 != 0x40 {
        return None;
    }
    if command & 0x02 != 0 {
        // expedited: n bytes of the four are no data when the size is indicated
        let n = if command & 0x01 != 0 {
            usize::from(command >> 2 & 3)
        } else {
            0
        };
        return answer.get(4..8 - n).map(Upload::Value);
    }
    Some(Upload::Segmented(u32::from_le_bytes([a, b, c, d]) as usize))
}

/// An upload segment's data and whether it is the last, if `answer` is segment `k`'s.
pub fn upload_segment_data(answer: &[u8; 8], k: usize) -> Option<(&[u8], bool)> {
    let [command, ..] = *answer;
    if command & 0xF0 != toggle(k) {
        return None;
    }
    let n = usize::from(command >> 1 & 7);
    Some((answer.get(1..8 - n)?, command & 1 == 1))
}
