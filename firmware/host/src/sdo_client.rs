//! A blocking SDO client for the controller node's channel (requests on 0x605, answers on
//! 0x585) over a SocketCAN socket: expedited and segmented, both directions, one request at a
//! time, each answer awaited up to a time-out.

use can_protocol::canopen::sdo::SdoAbort;
use can_protocol::canopen::sdo_segments as seg;
use socketcan::{CanFrame, CanSocket, EmbeddedFrame, Frame as _, Socket, StandardId};
use std::io::ErrorKind;
use std::time::{Duration, Instant};

/// Why a transfer did not complete.
#[derive(Debug)]
pub enum SdoFail {
    /// The node refused: its abort code.
    Abort(SdoAbort),
    /// No answer within the time-out.
    Timeout,
    /// An answer that does not fit the request.
    Protocol(String),
    /// The socket failed.
    Io(std::io::Error),
}

impl std::fmt::Display for SdoFail {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SdoFail::Abort(a) => write!(f, "{a}"),
            SdoFail::Timeout => write!(
                f,
                "no answer from the node (is firmware-host or the board on this bus?)"
            ),
            SdoFail::Protocol(s) => write!(f, "protocol error: {s}"),
            SdoFail::Io(e) => write!(f, "socket: {e}"),
        }
    }
}

/// A client of node `node`'s SDO server.
pub struct SdoClient {
    socket: CanSocket,
    node: u8,
    timeout: Duration,
}

impl SdoClient {
    /// A client on `socket` (non-blocking) for `node`.
    pub fn new(socket: CanSocket, node: u8, timeout: Duration) -> Self {
        Self {
            socket,
            node,
            timeout,
        }
    }

    /// Sends one request and waits for its answer; an abort is an error.
    fn exchange(&self, request: [u8; 8]) -> Result<[u8; 8], SdoFail> {
        match self.transact(request, self.timeout).map_err(SdoFail::Io)? {
            Some(r) => match seg::abort_of(&r) {
                Some(code) => Err(SdoFail::Abort(code)),
                None => Ok(r),
            },
            None => {
                // the node's server times the transfer out itself; say so too
                let _ = self.abort(request, SdoAbort::Timeout);
                Err(SdoFail::Timeout)
            }
        }
    }

    /// Sends one request frame's data and waits up to `wait` for the node's answer, an abort
    /// included (`None`: none came). An abort request is only sent: it has no answer.
    pub fn transact(&self, request: [u8; 8], wait: Duration) -> std::io::Result<Option<[u8; 8]>> {
        let id = StandardId::new(0x600 + u16::from(self.node))
            .ok_or_else(|| std::io::Error::other(format!("node ID {}", self.node)))?;
        let frame =
            CanFrame::new(id, &request).ok_or_else(|| std::io::Error::other("an SDO frame"))?;
        self.socket.write_frame(&frame)?;
        if request[0] == 0x80 {
            return Ok(None);
        }
        let answer_id = 0x580 + u32::from(self.node);
        let start = Instant::now();
        loop {
            match self.socket.read_frame() {
                Ok(f) if f.raw_id() == answer_id && f.data().len() == 8 => {
                    let mut r = [0; 8];
                    r.copy_from_slice(f.data());
                    return Ok(Some(r));
                }
                Ok(_) => {}
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    if start.elapsed() > wait {
                        return Ok(None);
                    }
                    std::thread::sleep(Duration::from_micros(200));
                }
                Err(e) => return Err(e),
            }
        }
    }

    fn abort(&self, request: [u8; 8], code: SdoAbort) -> std::io::Result<()> {
        let index = u16::from_le_bytes([request[1], request[2]]);
        let r = seg::abort(index, request[3], code);
        let id = StandardId::new(0x600 + u16::from(self.node)).unwrap_or(StandardId::ZERO);
        match CanFrame::new(id, &r) {
            Some(f) => self.socket.write_frame(&f),
            None => Ok(()),
        }
    }

    /// The value of an object.
    pub fn upload(&self, index: u16, sub: u8) -> Result<Vec<u8>, SdoFail> {
        let r = self.exchange(seg::initiate_upload(index, sub))?;
        let size = match seg::upload_answer(&r) {
            Some(seg::Upload::Value(v)) => return Ok(v.to_vec()),
            Some(seg::Upload::Segmented(size)) => size,
            None => {
                return Err(SdoFail::Protocol(format!(
                    "answer {:#04x} to an upload",
                    r[0]
                )))
            }
        };
        let mut got = Vec::with_capacity(size);
        for k in 0.. {
            let r = self.exchange(seg::upload_segment(k))?;
            let (data, last) = seg::upload_segment_data(&r, k)
                .ok_or_else(|| SdoFail::Protocol(format!("segment {k}: answer {:#04x}", r[0])))?;
            got.extend_from_slice(data);
            if last {
                break;
            }
        }
        if got.len() != size {
            return Err(SdoFail::Protocol(format!("{} bytes of {size}", got.len())));
        }
        Ok(got)
    }

    /// Writes an object: expedited up to 4 bytes, else segmented.
    pub fn download(&self, index: u16, sub: u8, data: &[u8]) -> Result<(), SdoFail> {
        self.exchange(seg::initiate_download(index, sub, data))?;
        if (1..=4).contains(&data.len()) {
            return Ok(());
        }
        for (k, f) in seg::download_segments(data).enumerate() {
            let r = self.exchange(f)?;
            if r[0] != seg::segment_confirmed(k) {
                return Err(SdoFail::Protocol(format!(
                    "segment {k}: answer {:#04x}",
                    r[0]
                )));
            }
        }
        Ok(())
    }
}
