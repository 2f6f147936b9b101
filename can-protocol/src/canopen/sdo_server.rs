//! An SDO server (CiA 301 Sec. 7.2.4.3): expedited and segmented transfers, upload and
//! download, over an object dictionary the node implements ([`Dictionary`]). Each request frame
//! gets at most one response frame, so a node that serves one request a period paces its
//! answers whatever the client does. Block transfers are refused (0x05040001).
//!
//! A transfer in progress ends with an abort, and the server is ready for the next one, on:
//! a toggle bit that does not alternate (0x05030000), more data than the object or the buffer
//! takes (0x06070012), a request that does not continue it, such as a second client's initiate
//! (0x05040001), the client's own abort, or the node's time-out ([`SdoServer::time_out`],
//! 0x05040000: the node keeps the time). A segmented download is written to the dictionary only when its last segment
//! arrives, whole: a transfer that stops halfway changes nothing.

use super::sdo::SdoAbort;

/// The node's objects, as the server reads and writes them.
pub trait Dictionary {
    /// The value of an object into `buf`: its length, or why not (an object larger than
    /// `buf` is [`SdoAbort::OutOfMemory`]). `Ok(Read::Later)` when the node has it later
    /// ([`SdoServer::finish_read`]), as a value it must first encode outside the control step.
    fn read(&mut self, index: u16, sub: u8, buf: &mut [u8]) -> Result<Read, SdoAbort>;
    /// Whether a download of `size` bytes (if the client says) may start: the object exists,
    /// may be written now, and takes that size.
    fn may_write(&mut self, index: u16, sub: u8, size: Option<usize>) -> Result<(), SdoAbort>;
    /// Writes a whole value: `Ok(Written::Later)` when the node answers later
    /// ([`SdoServer::finish`]), as a save to flash does.
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<Written, SdoAbort>;
}

/// What a read did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Read {
    /// This many bytes are in the buffer.
    Now(usize),
    /// The node gives them later, with [`SdoServer::finish_read`].
    Later,
}

/// What a write did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Written {
    /// Done: the server confirms it.
    Now,
    /// Started: the node confirms it (or aborts) with [`SdoServer::finish`].
    Later,
}

/// The transfer in progress.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Transfer {
    Idle,
    /// Segments of a download arriving into the buffer.
    Download {
        index: u16,
        sub: u8,
        toggle: bool,
        size: Option<usize>,
    },
    /// Segments of an upload leaving the buffer.
    Upload {
        index: u16,
        sub: u8,
        toggle: bool,
        sent: usize,
    },
    /// A write the node finishes later, and the confirmation to send then: the initiate's
    /// (an expedited write) or the last segment's (a segmented one).
    Deferred {
        index: u16,
        sub: u8,
        ack: Response,
    },
    /// A read the node finishes later.
    DeferredRead {
        index: u16,
        sub: u8,
    },
}

/// Client command specifiers (byte 0, bits 5-7).
const CCS_SEGMENT_DOWNLOAD: u8 = 0;
const CCS_INITIATE_DOWNLOAD: u8 = 1;
const CCS_INITIATE_UPLOAD: u8 = 2;
const CCS_SEGMENT_UPLOAD: u8 = 3;
const CS_ABORT: u8 = 4;

/// A server of one SDO channel, with a buffer of `N` bytes: the largest object it moves.
#[derive(Clone, Debug)]
pub struct SdoServer<const N: usize> {
    transfer: Transfer,
    buf: [u8; N],
    len: usize,
}

/// The response frame's 8 bytes.
pub type Response = [u8; 8];

fn bytes(command: u8, index: u16, sub: u8, data: [u8; 4]) -> Response {
    let [i0, i1] = index.to_le_bytes();
    let [d0, d1, d2, d3] = data;
    [command, i0, i1, sub, d0, d1, d2, d3]
}

/// The abort frame of `code` for an object.
pub fn abort(index: u16, sub: u8, code: SdoAbort) -> Response {
    bytes(CS_ABORT << 5, index, sub, code.code().to_le_bytes())
}

impl<const N: usize> Default for SdoServer<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> SdoServer<N> {
    /// An idle server.
    pub const fn new() -> Self {
        Self {
            transfer: Transfer::Idle,
            buf: [0; N],
            len: 0,
        }
    }

    /// Whether a transfer is in progress.
    pub const fn busy(&self) -> bool {
        !matches!(self.transfer, Transfer::Idle)
    }

    /// Whether a read or a write waits for the node ([`Read::Later`], [`Written::Later`]).
    pub const fn deferred(&self) -> bool {
        matches!(
            self.transfer,
            Transfer::Deferred { .. } | Transfer::DeferredRead { .. }
        )
    }

    /// Whether segments of a transfer are awaited (not a write or read the node finishes).
    pub const fn in_transfer(&self) -> bool {
        matches!(
            self.transfer,
            Transfer::Download { .. } | Transfer::Upload { .. }
        )
    }

    /// Ends the transfer in progress as timed out (0x05040000): the node keeps the time since
    /// the transfer's last frame and calls this when it is too long.
    pub fn time_out(&mut self) -> Option<Response> {
        if !self.in_transfer() {
            return None;
        }
        self.end(SdoAbort::Timeout)
    }

    /// The node's answer to a write it took as [`Written::Later`].
    pub fn finish(&mut self, result: Result<(), SdoAbort>) -> Option<Response> {
        let Transfer::Deferred { index, sub, ack } = self.transfer else {
            return None;
        };
        self.transfer = Transfer::Idle;
        Some(match result {
            Ok(()) => ack,
            Err(code) => abort(index, sub, code),
        })
    }

    /// The node's answer to a read it took as [`Read::Later`]: the value, or why not.
    pub fn finish_read(&mut self, value: Result<&[u8], SdoAbort>) -> Option<Response> {
        let Transfer::DeferredRead { index, sub } = self.transfer else {
            return None;
        };
        self.transfer = Transfer::Idle;
        let len = match value {
            Ok(data) => match self.buf.get_mut(..data.len()) {
                Some(to) => {
                    to.copy_from_slice(data);
                    data.len()
                }
                None => return Some(abort(index, sub, SdoAbort::OutOfMemory)),
            },
            Err(code) => return Some(abort(index, sub, code)),
        };
        Some(self.upload_initiated(index, sub, len))
    }

    /// A request frame's data: the response, if any (none to an abort, or to a write the node
    /// answers later).
    pub fn on_request(&mut self, data: &[u8], od: &mut impl Dictionary) -> Option<Response> {
        let &[command, i0, i1, sub, d0, d1, d2, d3] = data else {
            // CiA 301 SDO frames are 8 bytes: anything else is no request (nothing to answer
            // to: its multiplexer is not known either)
            let r = self.end(SdoAbort::UnknownCommand);
            return Some(r.unwrap_or_else(|| abort(0, 0, SdoAbort::UnknownCommand)));
        };
        let index = u16::from_le_bytes([i0, i1]);
        let payload = [d0, d1, d2, d3];
        let segment = [i0, i1, sub, d0, d1, d2, d3];
        match (command >> 5, self.transfer) {
            (CS_ABORT, _) => {
                self.transfer = Transfer::Idle;
                None
            }
            (_, Transfer::Deferred { index, sub, .. } | Transfer::DeferredRead { index, sub }) => {
                // one request at a time: the node has not answered the last one
                Some(abort(index, sub, SdoAbort::UnknownCommand))
            }
            (CCS_INITIATE_DOWNLOAD, Transfer::Idle) => {
                self.initiate_download(command, index, sub, payload, od)
            }
            (CCS_INITIATE_UPLOAD, Transfer::Idle) => {
                let r = self.initiate_upload(index, sub, od);
                (!self.deferred()).then_some(r)
            }
            (CCS_SEGMENT_DOWNLOAD, Transfer::Download { .. }) => {
                self.download_segment(command, segment, od)
            }
            (CCS_SEGMENT_UPLOAD, Transfer::Upload { .. }) => Some(self.upload_segment(command)),
            (_, Transfer::Idle) => Some(abort(index, sub, SdoAbort::UnknownCommand)),
            // anything else mid-transfer (a second client's initiate, a segment of the other
            // direction, a block transfer) ends the transfer in progress
            _ => self.end(SdoAbort::UnknownCommand),
        }
    }

    /// Ends the transfer in progress with an abort of its object.
    fn end(&mut self, code: SdoAbort) -> Option<Response> {
        let r = match self.transfer {
            Transfer::Download { index, sub, .. }
            | Transfer::Upload { index, sub, .. }
            | Transfer::Deferred { index, sub, .. }
            | Transfer::DeferredRead { index, sub } => Some(abort(index, sub, code)),
            Transfer::Idle => None,
        };
        self.transfer = Transfer::Idle;
        r
    }

    fn initiate_download(
        &mut self,
        command: u8,
        index: u16,
        sub: u8,
        payload: [u8; 4],
        od: &mut impl Dictionary,
    ) -> Option<Response> {
        let (expedited, sized) = (command & 0b10 != 0, command & 0b01 != 0);
        if expedited {
            // n (bits 2-3) bytes of the four are no data when the size is indicated
            let n = if sized {
                usize::from(command >> 2 & 0b11)
            } else {
                0
            };
            let data = payload.get(..4 - n).unwrap_or(&[]);
            return match od
                .may_write(index, sub, Some(data.len()))
                .and_then(|()| od.write(index, sub, data))
            {
                Ok(Written::Now) => Some(bytes(3 << 5, index, sub, [0; 4])),
                Ok(Written::Later) => {
                    // no response yet: the node's, when it has done it
                    let ack = bytes(3 << 5, index, sub, [0; 4]);
                    self.transfer = Transfer::Deferred { index, sub, ack };
                    None
                }
                Err(code) => Some(abort(index, sub, code)),
            };
        }
        let size = sized.then(|| u32::from_le_bytes(payload) as usize);
        if size.is_some_and(|s| s > N) {
            return Some(abort(index, sub, SdoAbort::TooLong));
        }
        if let Err(code) = od.may_write(index, sub, size) {
            return Some(abort(index, sub, code));
        }
        self.transfer = Transfer::Download {
            index,
            sub,
            toggle: false,
            size,
        };
        self.len = 0;
        Some(bytes(3 << 5, index, sub, [0; 4]))
    }

    fn download_segment(
        &mut self,
        command: u8,
        segment: [u8; 7],
        od: &mut impl Dictionary,
    ) -> Option<Response> {
        let Transfer::Download {
            index,
            sub,
            toggle,
            size,
        } = self.transfer
        else {
            return None;
        };
        let t = command & 0x10 != 0;
        if t != toggle {
            return self.end(SdoAbort::ToggleNotAlternated);
        }
        let unused = usize::from(command >> 1 & 0b111);
        let data = segment.get(..7 - unused).unwrap_or(&[]);
        let end = self.len + data.len();
        let room = size.unwrap_or(N).min(N);
        match self.buf.get_mut(self.len..end) {
            Some(to) if end <= room => to.copy_from_slice(data),
            _ => return self.end(SdoAbort::TooLong),
        }
        self.len = end;
        let ack = bytes(1 << 5 | u8::from(t) << 4, 0, 0, [0; 4]);
        if command & 1 == 0 {
            self.transfer = Transfer::Download {
                index,
                sub,
                toggle: !toggle,
                size,
            };
            return Some(ack);
        }
        // the last segment: the whole value, of the size announced
        if size.is_some_and(|s| s != self.len) {
            return self.end(SdoAbort::TooShort);
        }
        let value = self.buf.get(..self.len).unwrap_or(&[]);
        match od.write(index, sub, value) {
            Ok(Written::Now) => {
                self.transfer = Transfer::Idle;
                Some(ack)
            }
            Ok(Written::Later) => {
                self.transfer = Transfer::Deferred { index, sub, ack };
                None
            }
            Err(code) => self.end(code),
        }
    }

    fn initiate_upload(&mut self, index: u16, sub: u8, od: &mut impl Dictionary) -> Response {
        match od.read(index, sub, &mut self.buf) {
            Ok(Read::Now(len)) => self.upload_initiated(index, sub, len.min(N)),
            Ok(Read::Later) => {
                self.transfer = Transfer::DeferredRead { index, sub };
                // no response yet: the node's, when it has the value
                [0; 8]
            }
            Err(code) => abort(index, sub, code),
        }
    }

    /// The answer to an upload of `len` bytes now in the buffer: expedited up to 4, else the
    /// first of a segmented transfer.
    fn upload_initiated(&mut self, index: u16, sub: u8, len: usize) -> Response {
        if len <= 4 {
            let mut data = [0; 4];
            for (to, from) in data.iter_mut().zip(self.buf.iter().take(len)) {
                *to = *from;
            }
            // expedited, size indicated: n = bytes of the four that are no data
            let command = 2 << 5 | ((4 - len) as u8) << 2 | 0b11;
            return bytes(command, index, sub, data);
        }
        self.len = len;
        self.transfer = Transfer::Upload {
            index,
            sub,
            toggle: false,
            sent: 0,
        };
        bytes(2 << 5 | 0b01, index, sub, (len as u32).to_le_bytes())
    }

    fn upload_segment(&mut self, command: u8) -> Response {
        let Transfer::Upload {
            index,
            sub,
            toggle,
            sent,
        } = self.transfer
        else {
            return abort(0, 0, SdoAbort::UnknownCommand);
        };
        let t = command & 0x10 != 0;
        if t != toggle {
            return self
                .end(SdoAbort::ToggleNotAlternated)
                .unwrap_or_else(|| abort(index, sub, SdoAbort::ToggleNotAlternated));
        }
        let end = (sent + 7).min(self.len);
        let chunk = self.buf.get(sent..end).unwrap_or(&[]);
        let last = end == self.len;
        let unused = (7 - chunk.len()) as u8;
        let mut r = [
            u8::from(t) << 4 | unused << 1 | u8::from(last),
            0,
            0,
            0,
            0,
            0,
            0,
            0,
        ];
        for (to, from) in r.iter_mut().skip(1).zip(chunk) {
            *to = *from;
        }
        self.transfer = if last {
            Transfer::Idle
        } else {
            Transfer::Upload {
                index,
                sub,
                toggle: !toggle,
                sent: end,
            }
        };
        r
    }
}
