//! The controller node's object dictionary (CiA 301), served by can-protocol's SDO server on
//! the node's own ID (`NodeId::MASTER`, requests on 0x605, answers on 0x585, FDCAN1):
//! - 0x1000 device type, 0x1001 error register, 0x1008 name, 0x1009 / 0x100A hardware and
//!   software versions, 0x1017 heartbeat time and 0x1018 identity: read-only;
//! - 0x1010 / 0x1011 store and restore, sub 1, with the signatures "save" and "load";
//! - every parameter of [`crate::params::TABLE`] at its object (0x2000 on), sub 0 the highest
//!   sub-index of its section;
//! - 0x2100 the whole set as one DOMAIN: the record of [`crate::params::Record`];
//! - 0x2101 the set's origin and its store, 0x2200 the node's state and counters: read-only;
//! - 0x2300 a route segment (DOMAIN, write-only: `crate::mission`'s record), 0x2301 the
//!   upload's state and its last refusal (read-only), 0x2302 begin an upload or commit it.
//!
//! Writes go to the pending set, each checked with the whole set; the node takes the pending
//! set at its next start of tracking.

use crate::params::{self, Access, NodeParams, RecordError, Why, RECORD_MAX, TABLE};
use can_protocol::canopen::layout::MASTER_HEARTBEAT_MS;
use can_protocol::canopen::sdo::SdoAbort;
use can_protocol::canopen::sdo_server::{Dictionary, Read, Response, SdoServer, Written};
use can_protocol::{CanFrame, ControllerState, ControllerStatus, Message, Transmitter};

use crate::link::LinkCounts;
use crate::mission::{
    control, decode_goal, encode_goal, quantity_code, RouteAccess, Upload, UploadError, GOAL_BYTES,
    SEGMENT_BYTES,
};
use controller_core::route::{Refusal, RouteLimits};

/// The node's SDO channel (CiA 301's default server channel of node `NodeId::MASTER`).
pub const SDO_REQUEST_ID: u16 = 0x600 + can_protocol::canopen::NodeId::MASTER.get() as u16;
pub const SDO_ANSWER_ID: embedded_can::StandardId =
    match embedded_can::StandardId::new(0x580 + can_protocol::canopen::NodeId::MASTER.get() as u16)
    {
        Some(id) => id,
        None => embedded_can::StandardId::ZERO,
    };

/// Device type: no CiA device profile.
const DEVICE_TYPE: u32 = 0;
/// The node's name (0x1008).
pub const DEVICE_NAME: &str = "4WD SSMR controller";
/// Product code (0x1018:2): "SSMR" in ASCII.
pub const PRODUCT_CODE: u32 = u32::from_be_bytes(*b"SSMR");
/// Revision (0x1018:3): the crate's major and minor version.
pub const REVISION: u32 = 0x0001_0000;
/// 0x1010 / 0x1011 sub 1, written: "save" and "load" as UNSIGNED32 (CiA 301 Sec. 7.5.2.13).
pub const SAVE: u32 = 0x6576_6173;
pub const LOAD: u32 = 0x6461_6F6C;
/// The store and restore objects.
pub const STORE: u16 = 0x1010;
pub const RESTORE: u16 = 0x1011;
/// The whole set, one DOMAIN.
pub const SET: u16 = 0x2100;
/// Where the running set came from, and the store's counts.
pub const SET_STATUS: u16 = 0x2101;
/// The node's state and counters.
pub const STATUS: u16 = 0x2200;
/// A route segment's record (DOMAIN, write-only).
pub const ROUTE_SEGMENT: u16 = 0x2300;
/// The route upload's state and its last refusal.
pub const ROUTE_STATUS: u16 = 0x2301;
/// Begin a route upload, or commit it ([`crate::mission::control`]).
pub const ROUTE_CONTROL: u16 = 0x2302;
/// The goal COG pose of a go-to-pose mission: x, y (m) and theta (rad) as three REAL32
/// (`crate::mission::encode_goal`), read-write; NaNs until written.
pub const ROUTE_GOAL: u16 = 0x2303;

/// 0x2301's sub-indexes.
pub mod route_status {
    /// Free segments in the buffer being filled (UNSIGNED16).
    pub const FREE: u8 = 1;
    /// The index the next segment must carry (UNSIGNED32).
    pub const NEXT: u8 = 2;
    /// Segments taken since the upload began (UNSIGNED32).
    pub const TAKEN: u8 = 3;
    /// The last refusal's code, 0 for none (`mission::UploadError::code`, UNSIGNED8).
    pub const REFUSAL: u8 = 4;
    /// The segment it refused, 0xFFFFFFFF for a refusal of no segment (UNSIGNED32).
    pub const SEGMENT: u8 = 5;
    /// The quantity of a bound it broke, 0 for none (`mission::quantity_code`, UNSIGNED8).
    pub const QUANTITY: u8 = 6;
    /// The quantity's value and its bound, and where in the segment, s (REAL32 each).
    pub const VALUE: u8 = 7;
    pub const BOUND: u8 = 8;
    pub const AT_S: u8 = 9;
    /// A commit waits for the App's next Ready period (UNSIGNED8).
    pub const COMMIT_WAITS: u8 = 10;
    /// Why the last start stayed in Ready (or Arrived): 0 it started, 1 no route (or goal),
    /// 2 its first knot (or the goal) too far, 3 no pose yet, 4 the pending set refused by the
    /// node's own checks (UNSIGNED8).
    pub const START_REFUSED: u8 = 11;
    /// The highest.
    pub const LAST: u8 = 11;
}

/// Why the node runs the compiled-in set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum Source {
    /// The compiled-in defaults: nothing was stored (or the store was restored).
    Defaults,
    /// A set from the store.
    Stored,
    /// The compiled-in defaults: the store could not be read.
    Unreadable,
    /// The compiled-in defaults: the stored record is corrupt.
    Corrupt,
    /// The compiled-in defaults: the stored record is of another build's table.
    OtherLayout,
    /// The compiled-in defaults: a stored value is refused.
    Refused,
}

impl Source {
    /// Its number in 0x2101:1.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The source of a record that was not taken.
    pub const fn of(e: &RecordError) -> Self {
        match e {
            RecordError::Corrupt => Source::Corrupt,
            RecordError::OtherLayout { .. } => Source::OtherLayout,
            RecordError::Refused(_) => Source::Refused,
        }
    }
}

/// A record's bytes.
pub type RecordBytes = heapless::Vec<u8, RECORD_MAX>;

/// Work the node leaves to a lower-priority task: each costs thousands of instructions
/// (postcard, a CRC over the record, every row's check) or waits on flash, and the control
/// step does neither. [`Server::take_job`] hands it out, [`Server::job_done`] takes
/// its result.
#[derive(Clone, Debug, PartialEq)]
pub enum Job {
    /// Decode and check a record written to 0x2100: [`Done::Decoded`].
    Decode(RecordBytes),
    /// Encode this set for a read of 0x2100: [`Done::Encoded`].
    Encode(NodeParams),
    /// Store this set's record: [`Done::Stored`].
    Save(NodeParams),
    /// Erase the stored set, so that the next boot runs the compiled-in defaults:
    /// [`Done::Stored`].
    Restore,
}

/// A job's result.
#[derive(Clone, Debug, PartialEq)]
pub enum Done {
    /// The set of a record (over the running set's read-only rows), or why not.
    Decoded(Result<NodeParams, RecordError>),
    /// A set's record.
    Encoded(RecordBytes),
    /// The store did it, or failed.
    Stored(Result<(), StoreFault>),
}

/// The store could not do it (the flash refused, or is full of what it cannot erase).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StoreFault;

impl Job {
    /// Its result where it needs no store (`None` for a save or restore).
    pub fn compute(&self, running: &NodeParams) -> Option<Done> {
        match self {
            Job::Decode(bytes) => Some(Done::Decoded(NodeParams::from_record(bytes, running))),
            Job::Encode(set) => {
                let mut buf = [0; RECORD_MAX];
                let bytes = set.to_record(&mut buf);
                Some(Done::Encoded(
                    RecordBytes::from_slice(bytes).unwrap_or_default(),
                ))
            }
            Job::Save(_) | Job::Restore => None,
        }
    }
}

/// 0x2200's sub-indexes: the node's state and counters (as the last [`View`] has them, and
/// the SDO channel's own counts).
pub mod status {
    pub const STATE: u8 = 1;
    pub const CAUSE: u8 = 2;
    pub const OVERRUNS: u8 = 3;
    pub const TX_REFUSED: u8 = 4;
    pub const TX_PUSHED_OUT: u8 = 5;
    pub const RX_OVERFLOWS: u8 = 6;
    pub const OUTBOX_OVERFLOWS: u8 = 7;
    pub const BUS_OFFS: u8 = 8;
    pub const RESET_CAUSE: u8 = 9;
    pub const SDO_ABORTS: u8 = 10;
    pub const SDO_DROPPED: u8 = 11;
    /// Velocity set-points taken, refused beyond the command limits, refused outside velocity
    /// mode.
    pub const SETPOINTS_TAKEN: u8 = 12;
    pub const SETPOINTS_OUT_OF_RANGE: u8 = 13;
    pub const SETPOINTS_OUTSIDE_MODE: u8 = 14;
    /// The highest.
    pub const LAST: u8 = 14;
    /// Those of one byte.
    pub const fn is_u8(sub: u8) -> bool {
        matches!(sub, STATE | CAUSE | RESET_CAUSE)
    }
}

/// The parameter side of the node: the pending set, where the running one came from, and the
/// job in progress.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamState {
    /// The set writes go to; taken at the next start of tracking.
    pub pending: NodeParams,
    /// Where the set the node booted with came from.
    pub source: Source,
    /// Saves and restores done since boot.
    pub store_writes: u32,
    /// Saves and restores that failed since boot.
    pub store_failures: u32,
    /// The job asked for, not yet handed out.
    pub job: Option<Job>,
    /// A job handed out and not yet done.
    pub working: bool,
}

impl ParamState {
    /// Pending = running, booted from `source`.
    pub const fn new(running: NodeParams, source: Source) -> Self {
        Self {
            pending: running,
            source,
            store_writes: 0,
            store_failures: 0,
            job: None,
            working: false,
        }
    }
}

/// What the dictionary knows of the control task's side: its state and counters, copied
/// from [`crate::App::view_into`] at 10 Hz and at each change of state, so that neither a request
/// nor the link health costs the control task more than that copy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// The node's state, its stop cause's code, its deadline overruns.
    pub state: ControllerState,
    pub cause: u8,
    pub overruns: u16,
    /// What the node lost, and its buses' states.
    pub link: LinkCounts,
    /// The generation of the set the App took at its last start of tracking
    /// ([`Published::generation`]; 0, the boot set, before any).
    pub taken: u32,
    /// Why the last start stayed in Ready or Arrived (0x2301:11, the App's `StartRefused`
    /// code; 0 for none).
    pub start_refused: u8,
    /// Whether the node drives in velocity mode: route uploads are refused, and the SDO
    /// server answers at its slower rate ([`ANSWERS_PER_S_VELOCITY_MODE`]).
    pub velocity_mode: bool,
    /// Velocity set-points taken and refused (0x2200:12-14).
    pub setpoints: SetpointCounts,
}

/// Velocity mode's set-points, as the node took or refused them since boot (0x2200:12-14).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SetpointCounts {
    /// Taken in velocity mode.
    pub taken: u32,
    /// Refused: |v| or |w| beyond the command limits (never clamped).
    pub out_of_range: u32,
    /// Refused: the node was not driving in velocity mode.
    pub outside_mode: u32,
}

impl View {
    /// A node that has not run yet.
    pub const BOOT: Self = Self {
        state: ControllerState::Boot,
        cause: 0,
        overruns: 0,
        link: LinkCounts::NONE,
        taken: 0,
        start_refused: 0,
        velocity_mode: false,
        setpoints: SetpointCounts {
            taken: 0,
            out_of_range: 0,
            outside_mode: 0,
        },
    };
}

/// The pending set as the dictionary publishes it to the control task, numbered: the App
/// tells back which one it took ([`View::taken`]), so that the dictionary knows what runs even
/// when a write lands between the App's copy and its next view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Published {
    pub set: NodeParams,
    /// 0 for the boot set, one more at each change.
    pub generation: u32,
}

/// The node's object dictionary as a task of its own, below the control task: the pending
/// set, the SDO channel, and what it last saw of the App ([`View`]). The control task only
/// forwards requests to it, sends the frames it queues ([`crate::App::relay`]) and
/// copies its pending set at a start of tracking ([`crate::App::offer_set`]);
/// `firmware::node::Node` wires the two on a host, one after the other.
#[derive(Clone, Debug)]
pub struct Server {
    params: ParamState,
    /// The set the App runs, as far as this side knows: the published set it took at its last
    /// start of tracking, with the boot rows it booted with.
    running: NodeParams,
    /// The last two sets published (the newest first): the App took one of them.
    published: [Published; 2],
    sdo: SdoChannel,
    view: View,
    hardware: &'static str,
    /// The route upload, and the bounds its segments are checked against (the running set's
    /// command limits).
    upload: Upload,
    route_limits: RouteLimits,
    /// The counter sequences of its own messages (the status, the link health); the link
    /// health's period and next tick; the status the last view brought, to send.
    tx: Transmitter,
    health_every: u64,
    health_at: u64,
    status: Option<ControllerStatus>,
}

impl Server {
    /// The dictionary of a node that booted with `running` (from `source`), on `hardware`
    /// (0x1009).
    pub fn new(running: NodeParams, source: Source, hardware: &'static str) -> Self {
        let periods = |seconds: f32| (seconds / running.dt + 0.5) as u64;
        // periods between two answers at `per_s` at most, rounded up
        let interval = |per_s: f32| libm::ceilf(1.0 / (per_s * running.dt) - 1e-3) as u64;
        let health_every = periods(1.0 / HEALTH_HZ).max(1);
        Self {
            params: ParamState::new(running, source),
            running,
            published: [Published {
                set: running,
                generation: 0,
            }; 2],
            // (rounded up: 33.3 periods rounded to 33 gave 30.3 answers a second, over the
            // allowance)
            sdo: SdoChannel::new(
                interval(ANSWERS_PER_S),
                interval(ANSWERS_PER_S_VELOCITY_MODE),
                periods(TRANSFER_TIMEOUT_S),
            ),
            view: View::BOOT,
            hardware,
            upload: Upload::new(),
            route_limits: RouteLimits::within(&running.command_limits()),
            tx: Transmitter::default(),
            health_every,
            health_at: health_every,
            status: None,
        }
    }

    /// The pending set, its origin, the store's counts.
    pub fn params(&self) -> &ParamState {
        &self.params
    }

    /// The set writes go to: what the App takes at its next start of tracking.
    pub fn pending(&self) -> &NodeParams {
        &self.params.pending
    }

    /// The pending set, published with a new generation when it changed since the last call
    /// (`None` when it did not): what the platform hands to the control task (on the board, a
    /// cell the control task copies at a start of tracking).
    pub fn publish(&mut self) -> Option<Published> {
        let [newest, _] = self.published;
        if self.params.pending == newest.set {
            return None;
        }
        let next = Published {
            set: self.params.pending,
            generation: newest.generation.wrapping_add(1),
        };
        self.published = [next, newest];
        Some(next)
    }

    /// The set last published.
    pub fn published(&self) -> &Published {
        let [newest, _] = &self.published;
        newest
    }

    /// The set the node runs, as this side knows it.
    pub fn running(&self) -> &NodeParams {
        &self.running
    }

    /// A request frame's data (ID 0x605), at tick `now`.
    pub fn on_request(&mut self, now: u64, data: &[u8]) {
        self.sdo.on_request(now, data);
    }

    /// Requests the platform dropped before they reached [`Server::on_request`] (a full queue
    /// between two tasks), counted with those the inbox dropped (0x2200:11).
    pub fn count_dropped(&mut self, n: u32) {
        self.sdo.dropped = self.sdo.dropped.saturating_add(n);
    }

    /// The App's state and counters, as [`crate::App::view_into`] gives them.
    pub fn observe(&mut self, view: &View) {
        if view.taken != self.view.taken {
            if let Some(p) = self.published.iter().find(|p| p.generation == view.taken) {
                self.running = p.set.with_rows_of(&self.running, Access::Boot);
                self.route_limits = RouteLimits::within(&self.running.command_limits());
            }
        }
        self.view = *view;
    }

    /// The App's 10 Hz status ([`crate::App::status`]), sent as the next frame but the link
    /// health.
    pub fn send_status(&mut self, status: ControllerStatus) {
        self.status = Some(status);
    }

    /// The node's next frame of its own at tick `now`, at most one: the link health when it
    /// is due (ControllerHealth, 1 Hz, its counts as of the last view), else the 10 Hz status
    /// the last view brought (ControllerStatus), else the SDO channel's next answer (paced: a
    /// job's, a time-out's abort, or the next request's), with the node's route buffers for a
    /// route upload.
    pub fn serve(&mut self, now: u64, routes: &mut impl RouteAccess) -> Option<CanFrame> {
        if now >= self.health_at {
            self.health_at = now + self.health_every;
            let health = Message::ControllerHealth(self.view.link.health());
            if let Ok(frame) = self.tx.encode(&health) {
                return Some(frame);
            }
        }
        if let Some(status) = self.status.take() {
            if let Ok(frame) = self.tx.encode(&Message::ControllerStatus(status)) {
                return Some(frame);
            }
        }
        self.answer(now, routes)
            .and_then(|a| <CanFrame as embedded_can::Frame>::new(SDO_ANSWER_ID, &a))
    }

    fn answer(&mut self, now: u64, routes: &mut impl RouteAccess) -> Option<Response> {
        if !self.sdo.due(now) {
            return None;
        }
        let mut od = Od {
            params: &mut self.params,
            running: &self.running,
            view: &self.view,
            sdo: (self.sdo.aborts, self.sdo.dropped),
            hardware: self.hardware,
            upload: &mut self.upload,
            routes,
            route_limits: &self.route_limits,
        };
        self.sdo.serve(now, &mut od)
    }

    /// The job waiting for a lower-priority task, handed out once (see [`Job`]).
    pub fn take_job(&mut self) -> Option<Job> {
        if self.params.working {
            return None;
        }
        let job = self.params.job.take();
        self.params.working = job.is_some();
        job
    }

    /// A job's result: the pending set, the answer to the SDO request that asked for it
    /// (served next).
    pub fn job_done(&mut self, done: Done) {
        self.params.working = false;
        let answer = match &done {
            Done::Decoded(Ok(set)) => {
                self.params.pending = *set;
                Ok(None)
            }
            Done::Decoded(Err(RecordError::Corrupt)) => Err(SdoAbort::InvalidValue),
            Done::Decoded(Err(RecordError::OtherLayout { .. })) => Err(SdoAbort::Incompatible),
            Done::Decoded(Err(RecordError::Refused(e))) => Err(refused(e.why)),
            Done::Encoded(bytes) => Ok(Some(bytes.as_slice())),
            Done::Stored(Ok(())) => {
                self.params.store_writes = self.params.store_writes.saturating_add(1);
                Ok(None)
            }
            Done::Stored(Err(StoreFault)) => {
                self.params.store_failures = self.params.store_failures.saturating_add(1);
                Err(SdoAbort::Hardware)
            }
        };
        self.sdo.finish(answer);
    }
}

/// The abort of a refused route upload step.
pub fn route_abort(e: &UploadError) -> SdoAbort {
    match e {
        UploadError::Corrupt(crate::mission::Corrupt::Length) => SdoAbort::LengthMismatch,
        UploadError::Corrupt(crate::mission::Corrupt::Crc) => SdoAbort::InvalidValue,
        UploadError::NotBegun | UploadError::State => SdoAbort::DeviceState,
        UploadError::Empty => SdoAbort::CannotStore,
        UploadError::Segment(e) => match e.refusal {
            Refusal::Bound { value, bound, .. } if value < bound => SdoAbort::ValueTooLow,
            Refusal::Bound { .. } => SdoAbort::ValueTooHigh,
            Refusal::Full { .. } => SdoAbort::OutOfMemory,
            Refusal::OutOfOrder { .. } | Refusal::AfterGoal => SdoAbort::Incompatible,
            Refusal::NotFinite { .. } | Refusal::Reversing { .. } => SdoAbort::InvalidValue,
        },
    }
}

/// The dictionary as one request sees it.
struct Od<'a, A> {
    params: &'a mut ParamState,
    /// The set the node runs.
    running: &'a NodeParams,
    /// What the dictionary last saw of the App.
    view: &'a View,
    /// The SDO channel's own counts: aborts sent, requests dropped.
    sdo: (u32, u32),
    /// 0x1009.
    hardware: &'static str,
    /// The route upload, the node's route buffers and the bounds of a segment.
    upload: &'a mut Upload,
    routes: &'a mut A,
    route_limits: &'a RouteLimits,
}

/// The highest sub-index of a parameter section, if `index` is one.
fn highest_sub(index: u16) -> Option<u8> {
    TABLE
        .iter()
        .filter(|p| p.index == index)
        .map(|p| p.sub)
        .max()
}

fn put(buf: &mut [u8], data: &[u8]) -> Result<usize, SdoAbort> {
    let to = buf.get_mut(..data.len()).ok_or(SdoAbort::OutOfMemory)?;
    to.copy_from_slice(data);
    Ok(data.len())
}

/// The abort of a refused value.
pub fn refused(why: Why) -> SdoAbort {
    match why {
        Why::TooLow => SdoAbort::ValueTooLow,
        Why::TooHigh => SdoAbort::ValueTooHigh,
        Why::Invalid => SdoAbort::InvalidValue,
    }
}

impl<A: RouteAccess> Od<'_, A> {
    /// The robot may move (Tracking or Stopping): only [`Access::Moving`] rows may be written.
    fn moving(&self) -> bool {
        matches!(
            self.view.state,
            ControllerState::Tracking | ControllerState::Stopping
        )
    }

    /// A save or restore may start: not while the drives are being enabled or the robot moves
    /// (a save on a bench with the drives off, WaitForNodes, is a commissioning tool's usual
    /// case).
    fn may_store(&self) -> bool {
        use ControllerState as S;
        !matches!(self.view.state, S::Enabling | S::Tracking | S::Stopping)
    }

    /// 0x2200's field of a sub-index.
    fn status(&self, sub: u8) -> Option<u32> {
        let (view, link) = (self.view, &self.view.link);
        Some(match sub {
            status::STATE => u32::from(view.state.raw()),
            status::CAUSE => u32::from(view.cause),
            status::OVERRUNS => u32::from(view.overruns),
            status::TX_REFUSED => link.tx.refused_total(),
            status::TX_PUSHED_OUT => link.tx.pushed_out_total(),
            status::RX_OVERFLOWS => link.rx_overflows,
            status::OUTBOX_OVERFLOWS => link.outbox_overflows,
            status::BUS_OFFS => link.bus_offs(),
            status::RESET_CAUSE => u32::from(link.reset_cause.raw()),
            status::SDO_ABORTS => self.sdo.0,
            status::SDO_DROPPED => self.sdo.1,
            status::SETPOINTS_TAKEN => view.setpoints.taken,
            status::SETPOINTS_OUT_OF_RANGE => view.setpoints.out_of_range,
            status::SETPOINTS_OUTSIDE_MODE => view.setpoints.outside_mode,
            _ => return None,
        })
    }

    /// Every object but the whole set: a few bytes each, read in the period.
    fn read_now(&self, index: u16, sub: u8, buf: &mut [u8]) -> Result<usize, SdoAbort> {
        // a parameter first, in constant time: the request a host sends most
        if let Some(p) = params::at(index, sub) {
            let bytes = p.ty.encode((p.get)(&self.params.pending));
            return put(buf, bytes.get(..usize::from(p.ty.size())).unwrap_or(&[]));
        }
        let u32_ = |buf: &mut [u8], v: u32| put(buf, &v.to_le_bytes());
        match (index, sub) {
            (0x1000, 0) => u32_(buf, DEVICE_TYPE),
            // bit 0, generic error: the node is in SafeStop or Fault
            (0x1001, 0) => put(
                buf,
                &[u8::from(matches!(
                    self.view.state,
                    ControllerState::SafeStop | ControllerState::Fault
                ))],
            ),
            (0x1008, 0) => put(buf, DEVICE_NAME.as_bytes()),
            (0x1009, 0) => put(buf, self.hardware.as_bytes()),
            (0x100A, 0) => put(buf, env!("CARGO_PKG_VERSION").as_bytes()),
            (0x1017, 0) => put(buf, &MASTER_HEARTBEAT_MS.to_le_bytes()),
            (0x1018, 0) => put(buf, &[4]),
            (0x1018, 1) => u32_(buf, 0),
            (0x1018, 2) => u32_(buf, PRODUCT_CODE),
            (0x1018, 3) => u32_(buf, REVISION),
            (0x1018, 4) => u32_(buf, 0),
            (STORE | RESTORE, 0) => put(buf, &[1]),
            // bit 0: saves (restores) on command
            (STORE | RESTORE, 1) => u32_(buf, 1),
            (SET_STATUS, 0) => put(buf, &[5]),
            (SET_STATUS, 1) => put(buf, &[self.params.source.code()]),
            (SET_STATUS, 2) => put(buf, &[u8::from(self.params.pending != *self.running)]),
            (SET_STATUS, 3) => u32_(buf, self.params.store_writes),
            (SET_STATUS, 4) => u32_(buf, self.params.store_failures),
            (SET_STATUS, 5) => u32_(buf, params::LAYOUT),
            (STATUS, 0) => put(buf, &[status::LAST]),
            (STATUS, s) => match self.status(s) {
                Some(v) if status::is_u8(s) => put(buf, &[v as u8]),
                Some(v) => u32_(buf, v),
                None => Err(SdoAbort::NoSubIndex),
            },
            (i, s) => match (highest_sub(i), s) {
                (Some(highest), 0) => put(buf, &[highest]),
                (Some(_), _) => Err(SdoAbort::NoSubIndex),
                (None, _) if matches!(i, 0x1000..=0x1018) => Err(SdoAbort::NoSubIndex),
                (None, _) => Err(SdoAbort::NoObject),
            },
        }
    }
}

impl<A: RouteAccess> Od<'_, A> {
    /// 0x2301's field of a sub-index, as its bytes.
    fn route_status(&mut self, sub: u8, buf: &mut [u8]) -> Result<usize, SdoAbort> {
        use route_status as r;
        let last = self.upload.last_refusal();
        let bound = match last {
            Some(UploadError::Segment(e)) => match e.refusal {
                Refusal::Bound {
                    quantity,
                    value,
                    bound,
                    at_s,
                } => Some((quantity_code(quantity), value, bound, at_s)),
                _ => None,
            },
            _ => None,
        };
        let (q, value, limit, at_s) = bound.unwrap_or((0, 0.0, 0.0, 0.0));
        match sub {
            0 => put(buf, &[r::LAST]),
            r::FREE => {
                let free = self.upload.free(self.routes) as u16;
                put(buf, &free.to_le_bytes())
            }
            r::NEXT => put(buf, &self.upload.next_index().to_le_bytes()),
            r::TAKEN => put(buf, &self.upload.taken().to_le_bytes()),
            r::REFUSAL => put(buf, &[last.map_or(0, |e| e.code())]),
            r::SEGMENT => {
                let index = match last {
                    Some(UploadError::Segment(e)) => e.index,
                    _ => u32::MAX,
                };
                put(buf, &index.to_le_bytes())
            }
            r::QUANTITY => put(buf, &[q]),
            r::VALUE => put(buf, &value.to_le_bytes()),
            r::BOUND => put(buf, &limit.to_le_bytes()),
            r::AT_S => put(buf, &at_s.to_le_bytes()),
            r::COMMIT_WAITS => {
                let waits = self.routes.with(|r| r.commit_waits());
                put(buf, &[u8::from(waits)])
            }
            r::START_REFUSED => put(buf, &[self.view.start_refused]),
            _ => Err(SdoAbort::NoSubIndex),
        }
    }
}

impl<A: RouteAccess> Dictionary for Od<'_, A> {
    fn read(&mut self, index: u16, sub: u8, buf: &mut [u8]) -> Result<Read, SdoAbort> {
        if (index, sub) == (SET, 0) {
            self.params.job = Some(Job::Encode(self.params.pending));
            return Ok(Read::Later);
        }
        match index {
            ROUTE_SEGMENT | ROUTE_CONTROL if sub == 0 => return Err(SdoAbort::WriteOnly),
            ROUTE_SEGMENT | ROUTE_CONTROL => return Err(SdoAbort::NoSubIndex),
            ROUTE_STATUS => return self.route_status(sub, buf).map(Read::Now),
            ROUTE_GOAL if sub == 0 => {
                let goal = self.routes.with(|r| r.goal()).unwrap_or([f32::NAN; 3]);
                return put(buf, &encode_goal(goal)).map(Read::Now);
            }
            ROUTE_GOAL => return Err(SdoAbort::NoSubIndex),
            _ => {}
        }
        self.read_now(index, sub, buf).map(Read::Now)
    }

    fn may_write(&mut self, index: u16, sub: u8, size: Option<usize>) -> Result<(), SdoAbort> {
        let exact = |want: usize| match size {
            Some(s) if s != want => Err(SdoAbort::LengthMismatch),
            _ => Ok(()),
        };
        match (index, sub) {
            (STORE | RESTORE, 1) => exact(4),
            // velocity mode and route streaming exclude each other (their traffic never adds up)
            (ROUTE_SEGMENT | ROUTE_CONTROL, 0) if self.view.velocity_mode => {
                Err(SdoAbort::DeviceState)
            }
            (ROUTE_SEGMENT, 0) => exact(SEGMENT_BYTES),
            (ROUTE_CONTROL, 0) => exact(1),
            (ROUTE_GOAL, 0) => exact(GOAL_BYTES),
            (ROUTE_GOAL, _) => Err(SdoAbort::NoSubIndex),
            (ROUTE_SEGMENT | ROUTE_CONTROL, _) => Err(SdoAbort::NoSubIndex),
            (ROUTE_STATUS, s) if s <= route_status::LAST => Err(SdoAbort::ReadOnly),
            (ROUTE_STATUS, _) => Err(SdoAbort::NoSubIndex),
            (SET, 0) if self.moving() => Err(SdoAbort::DeviceState),
            (SET, 0) if size.is_some_and(|s| s > RECORD_MAX) => Err(SdoAbort::TooLong),
            (SET, 0) => Ok(()),
            (i, s) => match params::at(i, s) {
                Some(p) if p.access == Access::ReadOnly => Err(SdoAbort::ReadOnly),
                Some(p) if self.moving() && p.access != Access::Moving => {
                    Err(SdoAbort::DeviceState)
                }
                Some(p) => exact(usize::from(p.ty.size())),
                None => {
                    // an object that exists is read-only; else it is not there
                    let mut probe = [0; 32];
                    self.read_now(i, s, &mut probe).and(Err(SdoAbort::ReadOnly))
                }
            },
        }
    }

    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<Written, SdoAbort> {
        match (index, sub) {
            (STORE | RESTORE, 1) => {
                let word = <[u8; 4]>::try_from(data)
                    .map(u32::from_le_bytes)
                    .map_err(|_| SdoAbort::LengthMismatch)?;
                let save = index == STORE;
                if word != if save { SAVE } else { LOAD } {
                    return Err(SdoAbort::CannotStore);
                }
                if !self.may_store() {
                    return Err(SdoAbort::DeviceState);
                }
                self.params.job = Some(if save {
                    Job::Save(self.params.pending)
                } else {
                    self.params.pending =
                        NodeParams::DEFAULT.with_rows_of(self.running, Access::ReadOnly);
                    Job::Restore
                });
                Ok(Written::Later)
            }
            (SET, 0) => {
                let bytes = RecordBytes::from_slice(data).map_err(|_| SdoAbort::TooLong)?;
                self.params.job = Some(Job::Decode(bytes));
                Ok(Written::Later)
            }
            (ROUTE_SEGMENT, 0) => self
                .upload
                .segment(self.routes, data, self.route_limits)
                .map(|()| Written::Now)
                .map_err(|e| route_abort(&e)),
            (ROUTE_GOAL, 0) => {
                let goal = decode_goal(data).ok_or(SdoAbort::LengthMismatch)?;
                self.routes
                    .with(|r| r.set_goal(goal))
                    .map(|()| Written::Now)
                    .map_err(|crate::mission::NotFinite| SdoAbort::InvalidValue)
            }
            (ROUTE_CONTROL, 0) => {
                let done = match data {
                    [control::BEGIN] => self.upload.begin(self.routes),
                    // not under a moving robot; the App swaps at its next Ready period
                    [control::COMMIT] => self.upload.commit(self.routes, !self.moving()),
                    _ => return Err(SdoAbort::InvalidValue),
                };
                done.map(|()| Written::Now).map_err(|e| route_abort(&e))
            }
            (i, s) => {
                // the pending set is valid: one row changed needs its own check and the
                // checks across values, not all of them
                let p = params::at(i, s).ok_or(SdoAbort::NoObject)?;
                let x = p.ty.decode(data).ok_or(SdoAbort::LengthMismatch)?;
                p.check(x).map_err(|e| refused(e.why))?;
                let pending = &mut self.params.pending;
                let was = (p.get)(pending);
                (p.set)(pending, x);
                if let Err(e) = pending.check_across() {
                    (p.set)(pending, was);
                    return Err(refused(e.why));
                }
                Ok(Written::Now)
            }
        }
    }
}

/// Requests held for the next periods: a client that waits for each answer needs one; the
/// rest absorbs a burst. One more is dropped and counted.
const INBOX: usize = 4;

/// The node's SDO channel: its server, the requests not yet served, and the pacing.
#[derive(Clone, Debug)]
struct SdoChannel {
    server: SdoServer<RECORD_MAX>,
    inbox: heapless::Deque<([u8; 8], u8), INBOX>,
    /// Periods between two answers at least: on a path, and in velocity mode.
    interval: u64,
    interval_velocity_mode: u64,
    /// The first tick of the next answer.
    next_at: u64,
    /// An answer a job finished, for the next period.
    answer: Option<Response>,
    /// The tick of the last request, and how long a transfer may wait for its next one.
    last_at: u64,
    timeout: u64,
    /// Aborts sent.
    pub aborts: u32,
    /// Requests dropped, the inbox full.
    pub dropped: u32,
}

/// The SDO server's answers per second at most (one period apart at least): 30 request and
/// answer pairs of 135 bits are 8.1 kbit/s, 0.81 % of the 1 Mbit/s bus.
pub const ANSWERS_PER_S: f32 = can_protocol::canopen::layout::NODE_SDO_ANSWERS_PER_S;
/// In velocity mode, at most this many: beside the host's set-points (the bus-load table).
pub const ANSWERS_PER_S_VELOCITY_MODE: f32 =
    can_protocol::canopen::layout::NODE_SDO_ANSWERS_PER_S_VELOCITY_MODE;
/// The link health's rate (ControllerHealth, as the bus spec has it), Hz.
pub const HEALTH_HZ: f32 = match can_protocol::spec::CONTROLLER_HEALTH.rate {
    can_protocol::spec::Rate::Periodic(hz) => hz,
    _ => 1.0,
};
/// A transfer with no frame for this long is aborted, s (python canopen's client waits 0.3 s
/// for each answer, and tries once more).
pub const TRANSFER_TIMEOUT_S: f32 = 1.0;

impl SdoChannel {
    /// A channel answering every `interval` periods at most (`interval_velocity_mode` in
    /// velocity mode), whose transfers time out after `timeout` periods.
    pub fn new(interval: u64, interval_velocity_mode: u64, timeout: u64) -> Self {
        Self {
            server: SdoServer::new(),
            last_at: 0,
            timeout,
            inbox: heapless::Deque::new(),
            interval: interval.max(1),
            interval_velocity_mode: interval_velocity_mode.max(1),
            next_at: 0,
            answer: None,
            aborts: 0,
            dropped: 0,
        }
    }

    /// A request frame's data, held for [`SdoChannel::serve`].
    pub fn on_request(&mut self, now: u64, data: &[u8]) {
        self.last_at = now;
        let mut bytes = [0; 8];
        for (to, from) in bytes.iter_mut().zip(data) {
            *to = *from;
        }
        let len = data.len().min(8) as u8;
        if self.inbox.push_back((bytes, len)).is_err() {
            self.dropped = self.dropped.saturating_add(1);
        }
    }

    /// Whether this period has work: an answer to send or a request to serve.
    pub fn due(&self, now: u64) -> bool {
        self.answer.is_some()
            || self.server.in_transfer()
            || (now >= self.next_at && !self.inbox.is_empty())
    }

    /// One period's answer, at most: a job's, a time-out's abort, or the next request's.
    pub fn serve(&mut self, now: u64, od: &mut Od<'_, impl RouteAccess>) -> Option<Response> {
        // a transfer whose next frame is overdue ends (the time-out is in ticks: the channel
        // is not served every period)
        let overdue = now.saturating_sub(self.last_at) >= self.timeout && self.inbox.is_empty();
        let mut r = self.answer.take();
        if r.is_none() && overdue {
            r = self.server.time_out();
        }
        if r.is_none() && now >= self.next_at && !self.server.deferred() {
            if let Some((data, len)) = self.inbox.pop_front() {
                self.next_at = now
                    + match od.view.velocity_mode {
                        true => self.interval_velocity_mode,
                        false => self.interval,
                    };
                r = self
                    .server
                    .on_request(data.get(..usize::from(len)).unwrap_or(&[]), od);
            }
        }
        if r.is_some_and(|r| r.first() == Some(&0x80)) {
            self.aborts = self.aborts.saturating_add(1);
        }
        r
    }

    /// A job's result, answered in the next period: its write confirmed or aborted, its read
    /// sent.
    pub fn finish(&mut self, done: Result<Option<&[u8]>, SdoAbort>) {
        self.answer = match done {
            Ok(Some(value)) => self.server.finish_read(Ok(value)),
            Ok(None) => self.server.finish(Ok(())),
            Err(code) => self
                .server
                .finish(Err(code))
                .or_else(|| self.server.finish_read(Err(code))),
        };
    }
}
