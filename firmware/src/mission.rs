//! Routes on the node: the segment record a host uploads, the two route buffers the App and
//! the dictionary share, and the upload's state on the dictionary's side.
//!
//! - **The record** (0x2300, one DOMAIN write per segment): postcard of [`Wire`], whose fields
//!   are all fixed-size (a fixint u32 and f32), then a CRC-32C of those bytes, as the
//!   parameter set's record has: 60 bytes, which Python writes with
//!   `struct.pack("<If6f6f", index, duration, *start, *end)` and the CRC after it
//!   (`"<I"`). A knot's six floats are x, y, x', y', x'', y''. A DOMAIN rather than a record
//!   of 13 sub-indexes: one transfer (one initiate and nine segments) is one segment, checked
//!   whole with its CRC, where 13 expedited writes would be 26 frames and a segment half
//!   written between two of them.
//! - **Two buffers** ([`Routes`]): the App drives the active one; an upload fills the other,
//!   and its commit (while the robot does not move) makes it the active one, which the App
//!   does itself at its next Ready period (so that no swap lands under a moving robot).
//!   Segments written after the commit go on filling that buffer while the App drives it: a
//!   route longer than the buffer streams through it.
//! - **The upload** ([`Upload`], the dictionary's): the checker of the buffer being filled and
//!   the last refusal, which 0x2301 reads back with the segment, the quantity, its value and
//!   its bound. Decoding and checking a segment happen outside any lock; holding it is a copy.

use controller_core::route::{
    Checker, Knot, Quantity, Refusal, Route, RouteLimits, Segment, SegmentError,
};

/// Segments a buffer holds: 256 of 40 bytes (`route::BYTES_PER_SEGMENT`), 10 KiB a buffer.
pub const ROUTE_CAPACITY: usize = 256;
/// A route buffer of the node.
pub type NodeRoute = Route<ROUTE_CAPACITY>;
const _: () = assert!(controller_core::route::BYTES_PER_SEGMENT * ROUTE_CAPACITY == 10 * 1024);

/// A segment as the record carries it.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    serde::Serialize,
    serde::Deserialize,
    postcard::experimental::max_size::MaxSize,
)]
pub struct Wire {
    /// The segment's index.
    #[serde(with = "postcard::fixint::le")]
    pub index: u32,
    /// s.
    pub duration_s: f32,
    /// x, y, x', y', x'', y'' at its start and its end.
    pub start: [f32; 6],
    pub end: [f32; 6],
}

/// A segment record's bytes: 56 of fields (postcard's bound counts the fixint as a varint's
/// five, one more) and the CRC-32C.
pub const SEGMENT_BYTES: usize = 4 + 4 + 2 * 6 * 4 + 4;
const _: () = assert!(
    <Wire as postcard::experimental::max_size::MaxSize>::POSTCARD_MAX_SIZE + 4 == SEGMENT_BYTES + 1
);

use crate::params::CRC;

/// `seg`'s record, as a host sends it.
pub fn encode(seg: &Segment) -> [u8; SEGMENT_BYTES] {
    let wire = Wire {
        index: seg.index,
        duration_s: seg.duration_s,
        start: seg.start.fields(),
        end: seg.end.fields(),
    };
    let mut out = [0; SEGMENT_BYTES];
    match postcard::to_slice_crc32(&wire, &mut out, CRC.digest()) {
        Ok(_) => out,
        Err(_) => [0; SEGMENT_BYTES],
    }
}

/// Why a record is not a segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Corrupt {
    /// Not [`SEGMENT_BYTES`] long.
    Length,
    /// Its CRC is wrong.
    Crc,
}

/// The segment of a record.
pub fn decode(bytes: &[u8]) -> Result<Segment, Corrupt> {
    if bytes.len() != SEGMENT_BYTES {
        return Err(Corrupt::Length);
    }
    let w: Wire = postcard::from_bytes_crc32(bytes, CRC.digest()).map_err(|_| Corrupt::Crc)?;
    Ok(Segment {
        index: w.index,
        duration_s: w.duration_s,
        start: Knot::from_fields(w.start),
        end: Knot::from_fields(w.end),
    })
}

/// The node's two route buffers: the one the App drives, and the one an upload fills.
#[derive(Clone, Debug, PartialEq)]
pub struct Routes {
    bufs: [NodeRoute; 2],
    /// The buffer the App drives.
    active: usize,
    /// A committed buffer the App has not yet made the active one.
    commit: Option<usize>,
    /// The goal COG pose [x, y, theta] of a go-to-pose mission (0x2303), m and rad.
    goal: Option<[f32; 3]>,
}

impl Default for Routes {
    fn default() -> Self {
        Self::new()
    }
}

impl Routes {
    /// Both empty.
    pub const fn new() -> Self {
        Self {
            bufs: [NodeRoute::new(), NodeRoute::new()],
            active: 0,
            commit: None,
            goal: None,
        }
    }

    /// The goal pose of a go-to-pose mission, once one was written.
    pub fn goal(&self) -> Option<[f32; 3]> {
        self.goal
    }

    /// A go-to-pose mission's goal pose [x, y, theta] (m, rad), if finite (else refused, the
    /// goal as it was).
    pub fn set_goal(&mut self, goal: [f32; 3]) -> Result<(), NotFinite> {
        if !goal.iter().all(|v| v.is_finite()) {
            return Err(NotFinite);
        }
        self.goal = Some(goal);
        Ok(())
    }

    /// The route the App drives.
    pub fn active(&mut self) -> &mut NodeRoute {
        self.buffer(self.active)
    }

    fn buffer(&mut self, i: usize) -> &mut NodeRoute {
        let [a, b] = &mut self.bufs;
        if i == 0 {
            a
        } else {
            b
        }
    }

    /// The App's: the committed buffer becomes the active one, if there is one.
    pub fn take_commit(&mut self) {
        if let Some(i) = self.commit.take() {
            self.active = i;
        }
    }

    /// Whether a commit waits for the App.
    pub fn commit_waits(&self) -> bool {
        self.commit.is_some()
    }
}

/// Access to the node's [`Routes`] from either task: on a host the node owns them; on the
/// board they are a static behind a critical section, taken for each call (a copy or an index,
/// never a segment's checks).
pub trait RouteAccess {
    /// `f` on the routes.
    fn with<R>(&mut self, f: impl FnOnce(&mut Routes) -> R) -> R;
}

impl RouteAccess for Routes {
    fn with<R>(&mut self, f: impl FnOnce(&mut Routes) -> R) -> R {
        f(self)
    }
}

/// Why an upload step is refused, beyond a segment's own checks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum UploadError {
    /// The record does not decode.
    Corrupt(Corrupt),
    /// The segment is refused.
    Segment(SegmentError),
    /// No upload was begun (0x2302 = [`control::BEGIN`]).
    NotBegun,
    /// A commit with nothing uploaded.
    Empty,
    /// A commit while the robot moves, or a new upload while a commit waits.
    State,
}

/// A goal pose that is not three finite numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NotFinite;

/// A goal's record (0x2303): x, y and theta as three little-endian f32, as Python's
/// `struct.pack("<3f", x, y, theta)` writes them.
pub const GOAL_BYTES: usize = 12;

/// The record of a goal pose.
pub fn encode_goal(goal: [f32; 3]) -> [u8; GOAL_BYTES] {
    let mut bytes = [0; GOAL_BYTES];
    for (to, v) in bytes.chunks_exact_mut(4).zip(goal) {
        to.copy_from_slice(&v.to_le_bytes());
    }
    bytes
}

/// The goal pose of a record, if it is [`GOAL_BYTES`] long.
pub fn decode_goal(bytes: &[u8]) -> Option<[f32; 3]> {
    if bytes.len() != GOAL_BYTES {
        return None;
    }
    let mut goal = [0.0f32; 3];
    for (v, b) in goal.iter_mut().zip(bytes.chunks_exact(4)) {
        *v = f32::from_le_bytes(<[u8; 4]>::try_from(b).ok()?);
    }
    Some(goal)
}

/// What 0x2301 reads of a refusal: its kind's code (sub 5), 0 for none.
impl UploadError {
    /// Its code.
    pub fn code(&self) -> u8 {
        match self {
            UploadError::Corrupt(Corrupt::Length) => 1,
            UploadError::Corrupt(Corrupt::Crc) => 2,
            UploadError::NotBegun => 3,
            UploadError::Empty => 4,
            UploadError::State => 5,
            UploadError::Segment(e) => match e.refusal {
                Refusal::OutOfOrder { .. } => 6,
                Refusal::NotFinite { .. } => 7,
                Refusal::Bound { .. } => 8,
                Refusal::Full { .. } => 9,
                Refusal::AfterGoal => 10,
                Refusal::Reversing { .. } => 11,
            },
        }
    }
}

/// The quantity's code in 0x2301:6 (0 for none), in [`Quantity`]'s order from 1.
pub fn quantity_code(q: Quantity) -> u8 {
    match q {
        Quantity::Duration => 1,
        Quantity::PositionJump => 2,
        Quantity::VelocityJump => 3,
        Quantity::AccelerationJump => 4,
        Quantity::Speed => 5,
        Quantity::YawRate => 6,
        Quantity::LongitudinalAcceleration => 7,
        Quantity::LateralAcceleration => 8,
        Quantity::GoalAcceleration => 9,
    }
}

/// 0x2302's values.
pub mod control {
    /// Start a new upload into the buffer the App does not drive (emptied).
    pub const BEGIN: u8 = 1;
    /// Make the upload the route the App drives next.
    pub const COMMIT: u8 = 2;
}

/// The dictionary's side of an upload.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Upload {
    checker: Checker,
    /// The buffer being filled, once an upload began.
    target: Option<usize>,
    /// The last refusal.
    last: Option<UploadError>,
}

impl Upload {
    /// No upload yet.
    pub const fn new() -> Self {
        Self {
            checker: Checker::new(),
            target: None,
            last: None,
        }
    }

    /// The last refusal.
    pub fn last_refusal(&self) -> Option<UploadError> {
        self.last
    }

    /// The index the next segment must carry.
    pub fn next_index(&self) -> u32 {
        self.checker.next_index()
    }

    /// Segments taken since the upload began: as many as the indexes it took, from 0.
    pub fn taken(&self) -> u32 {
        self.checker.next_index()
    }

    fn refuse<T>(&mut self, e: UploadError) -> Result<T, UploadError> {
        self.last = Some(e);
        Err(e)
    }

    /// A new upload: into the buffer the App does not drive, emptied.
    pub fn begin(&mut self, routes: &mut impl RouteAccess) -> Result<(), UploadError> {
        let target = routes.with(|r| {
            (!r.commit_waits()).then(|| {
                let t = 1 - r.active;
                r.buffer(t).clear();
                t
            })
        });
        let Some(target) = target else {
            return self.refuse(UploadError::State);
        };
        *self = Self {
            target: Some(target),
            ..Self::new()
        };
        Ok(())
    }

    /// A segment record: decoded, checked and held, or refused with nothing changed.
    pub fn segment(
        &mut self,
        routes: &mut impl RouteAccess,
        record: &[u8],
        limits: &RouteLimits,
    ) -> Result<(), UploadError> {
        let Some(target) = self.target else {
            return self.refuse(UploadError::NotBegun);
        };
        let seg = match decode(record) {
            Ok(s) => s,
            Err(e) => return self.refuse(UploadError::Corrupt(e)),
        };
        let full = SegmentError::full(seg.index, ROUTE_CAPACITY);
        // only this side pushes: room now is room after the checks
        if routes.with(|r| r.buffer(target).free()) == 0 {
            return self.refuse(UploadError::Segment(full));
        }
        let mut checker = self.checker;
        let checked = match checker.take(&seg, limits) {
            Ok(c) => c,
            Err(e) => return self.refuse(UploadError::Segment(e)),
        };
        match routes.with(|r| r.buffer(target).push(checked)) {
            Ok(()) => {
                self.checker = checker;
                Ok(())
            }
            Err(_) => self.refuse(UploadError::Segment(full)),
        }
    }

    /// The commit: the buffer filled becomes the App's next route, which the App takes at its
    /// next Ready period. `still`: the robot does not move (not Tracking or Stopping).
    pub fn commit(
        &mut self,
        routes: &mut impl RouteAccess,
        still: bool,
    ) -> Result<(), UploadError> {
        let Some(target) = self.target else {
            return self.refuse(UploadError::NotBegun);
        };
        if self.taken() == 0 {
            return self.refuse(UploadError::Empty);
        }
        let committed = routes.with(|r| {
            let ok = still && r.active != target && !r.commit_waits();
            if ok {
                r.commit = Some(target);
            }
            ok
        });
        if committed {
            Ok(())
        } else {
            self.refuse(UploadError::State)
        }
    }

    /// Free room in the buffer being filled (0 before an upload).
    pub fn free(&self, routes: &mut impl RouteAccess) -> usize {
        match self.target {
            Some(t) => routes.with(|r| r.buffer(t).free()),
            None => 0,
        }
    }
}
