//! The host's side of a route upload (`crate::mission`'s objects), without I/O: the SDO
//! requests, one at a time, that begin an upload, write its first segments, commit it, and
//! then keep the node's buffer filled as it reports room, until the route is all sent. The
//! caller moves the frames and keeps the time: `ssmr-param route` on a socket, and hil-sim's
//! host on its buses, drive the same [`Streamer`].
//!
//! Each segment is one segmented download of its 60-byte record (an initiate and nine
//! segments, ten request and answer pairs). The node answers at most
//! `od::ANSWERS_PER_S` (30) a second, so a route streams at up to 3 segments a second: a
//! route of 0.5 s segments needs 2.

use can_protocol::canopen::sdo_segments as seg;
use can_protocol::canopen::SdoAbort;
use controller_core::route::Segment;

use crate::mission::{control, encode, ROUTE_CAPACITY};
use crate::od::{route_status, ROUTE_CONTROL, ROUTE_SEGMENT, ROUTE_STATUS};

/// A request without its answer this long is over: the streamer aborts it and asks the node
/// where it is (0x2301:2), s. The node answers within a period when it is idle and paces its
/// answers 1/30 s apart.
pub const ANSWER_TIMEOUT_S: f64 = 0.5;
/// How long the streamer waits before it asks again when the node had no room, s: a segment
/// of the node's minimum (0.5 s) frees one slot at most once in this time.
pub const FULL_WAIT_S: f64 = 0.25;
/// Segments a host writes before its commit (then the robot may start, and the rest follows
/// as it drives): 8 segments are 80 answers, 2.7 s of upload, and at the node's shortest
/// segments (0.5 s) 4 s of route, which the 3 segments a second of streaming then stay ahead of.
pub const COMMIT_AFTER: usize = 8;

/// Why a stream ended before its route was sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StreamError {
    /// The node refused a request: on `object` (0x2300 a segment, 0x2302 a begin or a
    /// commit, 0x2301 a read), with segment `segment` when it was one.
    Refused {
        object: u16,
        segment: Option<u32>,
        code: SdoAbort,
    },
    /// An answer that is not the one the request asks for.
    Unexpected { object: u16, answer: [u8; 8] },
    /// A begin or a commit went unanswered: whether the node took it is not known.
    Unanswered { object: u16 },
}

impl core::fmt::Display for StreamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Refused {
                object,
                segment: Some(s),
                code,
            } => write!(f, "the node refused segment {s} ({object:#06x}): {code}"),
            Self::Refused { object, code, .. } => {
                write!(f, "the node refused the write to {object:#06x}: {code}")
            }
            Self::Unexpected { object, answer } => {
                write!(f, "{object:#06x}: unexpected answer {answer:02x?}")
            }
            Self::Unanswered { object } => write!(
                f,
                "{object:#06x}: no answer within {ANSWER_TIMEOUT_S} s, and whether the node took it is not known"
            ),
        }
    }
}

impl core::error::Error for StreamError {}

/// One object written, request by request: expedited for 1 to 4 bytes, else a segmented
/// download (an initiate with the size, then 7-byte segments). The goal pose of a go-to-pose
/// mission (0x2303) is one; each step of a route's upload is another.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Write {
    index: u16,
    sub: u8,
    data: [u8; Write::MAX],
    len: u8,
    /// The segment to send next; `None` before the initiate is answered.
    part: Option<u8>,
}

/// Why a write did not complete.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WriteError {
    /// The node's abort.
    Refused(SdoAbort),
    /// An answer that is not the one the request asks for.
    Unexpected([u8; 8]),
}

impl Write {
    /// The most bytes it writes.
    pub const MAX: usize = 64;

    /// `data` (1 to [`Write::MAX`] bytes) to `index`:`sub`.
    pub fn new(index: u16, sub: u8, data: &[u8]) -> Option<Self> {
        if data.is_empty() || data.len() > Self::MAX {
            return None;
        }
        let mut bytes = [0; Self::MAX];
        bytes.get_mut(..data.len())?.copy_from_slice(data);
        Some(Self {
            index,
            sub,
            data: bytes,
            len: data.len() as u8,
            part: None,
        })
    }

    /// Its object.
    pub fn index(&self) -> u16 {
        self.index
    }

    fn bytes(&self) -> &[u8] {
        self.data.get(..usize::from(self.len)).unwrap_or(&[])
    }

    /// The request to send now.
    pub fn request(&self) -> [u8; 8] {
        match self.part {
            None => seg::initiate_download(self.index, self.sub, self.bytes()),
            Some(k) => seg::download_segments(self.bytes())
                .nth(usize::from(k))
                .unwrap_or([0; 8]),
        }
    }

    /// The node's answer to the last request: whether the write is complete.
    pub fn answer(&mut self, a: &[u8; 8]) -> Result<bool, WriteError> {
        if let Some(code) = seg::abort_of(a) {
            return Err(WriteError::Refused(code));
        }
        let parts = usize::from(self.len).div_ceil(7) as u8;
        match self.part {
            // an initiate's answer names its object
            None if a[0] == 0x60 && u16::from_le_bytes([a[1], a[2]]) == self.index => {
                let expedited = self.len <= 4;
                self.part = (!expedited).then_some(0);
                Ok(expedited)
            }
            Some(k) if a[0] == seg::segment_confirmed(usize::from(k)) => {
                self.part = Some(k + 1);
                Ok(k + 1 >= parts)
            }
            _ => Err(WriteError::Unexpected(*a)),
        }
    }
}

/// What the streamer does next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Step {
    /// 0x2302 = begin.
    Begin,
    /// A segment's record, to 0x2300.
    Segment,
    /// 0x2302 = commit.
    Commit,
    /// Reads the node's room (0x2301:1).
    Room,
    /// Reads the index the node expects next (0x2301:2), after a lost answer.
    Resync,
    /// Everything sent.
    Done,
}

/// A milestone an answer reached.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Milestone {
    /// The node took a segment: `taken` of the route so far.
    Segment { taken: u32 },
    /// The upload is committed: the route may be selected and started.
    Committed,
}

/// One route's upload, request by request.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Streamer {
    total: u32,
    /// Segments written before the commit: the start of a route needs only these.
    commit_after: u32,
    /// Segments the node took.
    taken: u32,
    /// Room in the node's buffer as it last said, less what it took since.
    room: u32,
    committed: bool,
    step: Step,
    /// The write of the current step, once begun.
    write: Option<Write>,
    /// When the outstanding request went, s.
    asked_at: Option<f64>,
    /// No request before this time, s (the node had no room).
    not_before: f64,
}

impl Streamer {
    /// The upload of a route of `total` segments, committed once `commit_after` of them (or
    /// all, if fewer, and at most a buffer's worth) are on the node.
    pub fn new(total: usize, commit_after: usize) -> Self {
        let total = u32::try_from(total).unwrap_or(u32::MAX);
        let commit_after = u32::try_from(commit_after.clamp(1, ROUTE_CAPACITY))
            .unwrap_or(1)
            .min(total);
        Self {
            total,
            commit_after,
            taken: 0,
            room: 0,
            committed: false,
            step: Step::Begin,
            write: None,
            asked_at: None,
            not_before: 0.0,
        }
    }

    /// Segments the node took.
    pub fn taken(&self) -> u32 {
        self.taken
    }

    /// Whether the upload is committed.
    pub fn committed(&self) -> bool {
        self.committed
    }

    /// Whether the whole route is on the node (or was, and is driven past).
    pub fn done(&self) -> bool {
        self.step == Step::Done
    }

    /// The request to send at time `now` (s), if one is due: none while one is outstanding
    /// (but the abort of one that waited past [`ANSWER_TIMEOUT_S`], for a segment), while the
    /// node has no room, or once all is sent. `route`: the route's segments, in order.
    pub fn request(&mut self, now: f64, route: &[Segment]) -> Result<Option<[u8; 8]>, StreamError> {
        if let Some(at) = self.asked_at {
            if now - at < ANSWER_TIMEOUT_S {
                return Ok(None);
            }
            self.asked_at = None;
            let object = self.object();
            match self.step {
                // a second commit of a commit that landed is refused: it cannot be retried
                Step::Commit => return Err(StreamError::Unanswered { object }),
                // a begin again empties the same buffer; a read is asked again
                Step::Begin | Step::Room | Step::Resync => {}
                // the server drops the transfer on the abort; where the node is, it says next
                Step::Segment | Step::Done => self.step = Step::Resync,
            }
            self.write = None;
            return Ok(Some(seg::abort(object, 0, SdoAbort::Timeout)));
        }
        if now < self.not_before {
            return Ok(None);
        }
        let r = match self.step {
            Step::Room => seg::initiate_upload(ROUTE_STATUS, route_status::FREE),
            Step::Resync => seg::initiate_upload(ROUTE_STATUS, route_status::NEXT),
            Step::Done => return Ok(None),
            Step::Begin | Step::Commit | Step::Segment => {
                if self.write.is_none() {
                    self.write = match self.step {
                        Step::Begin => Write::new(ROUTE_CONTROL, 0, &[control::BEGIN]),
                        Step::Commit => Write::new(ROUTE_CONTROL, 0, &[control::COMMIT]),
                        _ => match route.get(self.taken as usize) {
                            Some(s) => Write::new(ROUTE_SEGMENT, 0, &encode(s)),
                            None => {
                                self.step = Step::Done;
                                return Ok(None);
                            }
                        },
                    };
                }
                match &self.write {
                    Some(w) => w.request(),
                    None => return Ok(None),
                }
            }
        };
        self.asked_at = Some(now);
        Ok(Some(r))
    }

    /// The object the current step writes or reads.
    fn object(&self) -> u16 {
        match self.step {
            Step::Begin | Step::Commit => ROUTE_CONTROL,
            Step::Room | Step::Resync => ROUTE_STATUS,
            Step::Segment | Step::Done => ROUTE_SEGMENT,
        }
    }

    /// The node's answer `a` (an SDO answer frame's data) at time `now` (s): a milestone it
    /// reached, if any, or why the stream ends. An answer with no request outstanding (a late
    /// one, after a time-out) is ignored.
    pub fn answer(&mut self, now: f64, a: &[u8; 8]) -> Result<Option<Milestone>, StreamError> {
        if self.asked_at.take().is_none() {
            return Ok(None);
        }
        let object = self.object();
        let refused = |code| StreamError::Refused {
            object,
            segment: (object == ROUTE_SEGMENT).then_some(self.taken),
            code,
        };
        let unexpected = StreamError::Unexpected { object, answer: *a };
        if let Some(w) = self.write.as_mut() {
            let done = w.answer(a).map_err(|e| match e {
                WriteError::Refused(code) => refused(code),
                WriteError::Unexpected(_) => unexpected,
            })?;
            if !done {
                return Ok(None);
            }
            self.write = None;
            return Ok(match self.step {
                Step::Begin => {
                    self.room = ROUTE_CAPACITY as u32;
                    self.step = Step::Segment;
                    None
                }
                Step::Commit => {
                    self.committed = true;
                    self.next_segment();
                    Some(Milestone::Committed)
                }
                _ => {
                    self.taken += 1;
                    self.room = self.room.saturating_sub(1);
                    self.advance();
                    Some(Milestone::Segment { taken: self.taken })
                }
            });
        }
        if let Some(code) = seg::abort_of(a) {
            return Err(refused(code));
        }
        // a read of 0x2301: the node's room, or the index it expects next
        let Some(seg::Upload::Value(v)) = seg::upload_answer(a) else {
            return Err(unexpected);
        };
        if u16::from_le_bytes([a[1], a[2]]) != object {
            return Err(unexpected);
        }
        let mut b = [0; 4];
        for (to, from) in b.iter_mut().zip(v) {
            *to = *from;
        }
        let value = u32::from_le_bytes(b);
        if self.step == Step::Room {
            self.room = value;
            if value == 0 {
                self.not_before = now + FULL_WAIT_S;
            }
            self.next_segment();
        } else {
            // where the node is: the index it expects is the count it took; its room it says
            // next
            self.taken = value.min(self.total);
            self.room = 0;
            self.advance();
        }
        Ok(None)
    }

    /// Once segments were taken: the commit when enough are on the node, else as
    /// [`Streamer::next_segment`].
    fn advance(&mut self) {
        if !self.committed && self.taken >= self.commit_after {
            self.step = Step::Commit;
        } else {
            self.next_segment();
        }
    }

    /// After a segment or a room report: the next segment, a room report, or done.
    fn next_segment(&mut self) {
        self.step = if self.taken >= self.total {
            Step::Done
        } else if self.room == 0 {
            Step::Room
        } else {
            Step::Segment
        };
    }
}
