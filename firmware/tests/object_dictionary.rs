//! The node's object dictionary over its SDO channel, frame by frame as a client sends them
//! (raw frames, not through a client that would refuse them first): identity, parameters read
//! and written, the whole set as one segmented DOMAIN, store and restore, and a red-team list
//! of bad writes and transfers, each with its abort code, the value unchanged, and a node that
//! was tracking still tracking. Jobs (decoding, encoding, the store) run between ticks, as a
//! lower-priority task runs them on the board.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

mod common;

use can_protocol::canopen::sdo_segments as seg;
use can_protocol::{CanFrame, ControllerState as State};
use common::*;
use embedded_can::{Frame, Id, StandardId};
use firmware::od::{self, Done, Job, Source};
use firmware::params::{self, Access, NodeParams, Ty, RECORD_MAX, TABLE};
use seg::request as req;

/// What the store holds (a RAM store for these tests).
#[derive(Default)]
struct Store {
    saved: Option<Vec<u8>>,
    saves: usize,
}

/// A client on the node's SDO channel.
struct Bench {
    rig: Rig,
    store: Store,
    /// Periods from request to answer, the last one.
    waited: u32,
}

fn abort_code(r: [u8; 8]) -> Option<u32> {
    (r[0] == 0x80).then(|| u32::from_le_bytes([r[4], r[5], r[6], r[7]]))
}

impl Bench {
    fn ready() -> Self {
        let mut rig = Rig::new();
        rig.run_until(State::Ready, 400);
        Self {
            rig,
            store: Store::default(),
            waited: 0,
        }
    }

    fn tracking() -> Self {
        Self {
            rig: Rig::tracking(),
            store: Store::default(),
            waited: 0,
        }
    }

    /// One period, then the job the node left, if any.
    fn step(&mut self) -> Option<[u8; 8]> {
        let out = self.rig.step();
        if let Some(job) = self.rig.node.od.take_job() {
            let done = job.compute(self.rig.node.od.running()).unwrap_or_else(|| {
                match job {
                    Job::Save(set) => {
                        let mut buf = [0; RECORD_MAX];
                        self.store.saved = Some(set.to_record(&mut buf).to_vec());
                    }
                    _ => self.store.saved = None,
                }
                self.store.saves += 1;
                Done::Stored(Ok(()))
            });
            self.rig.node.od.job_done(done);
        }
        let answer = out
            .frames()
            .find(|f| f.id() == Id::Standard(StandardId::new(0x585).unwrap()))
            .map(|f| f.data().try_into().unwrap());
        answer
    }

    /// Sends raw request bytes (any length); the answer, waiting up to 100 periods.
    fn send(&mut self, data: &[u8]) -> Option<[u8; 8]> {
        let f = CanFrame::new(StandardId::new(0x605).unwrap(), data).unwrap();
        self.rig.node.on_frame(&f);
        for k in 1..=100 {
            if let Some(r) = self.step() {
                self.waited = k;
                return Some(r);
            }
        }
        None
    }

    fn read_u32(&mut self, index: u16, sub: u8) -> Result<u32, u32> {
        let r = self.send(&req(0x40, index, sub, [0; 4])).unwrap();
        match abort_code(r) {
            Some(code) => Err(code),
            None => Ok(u32::from_le_bytes([r[4], r[5], r[6], r[7]])),
        }
    }

    /// An expedited write of `bytes` (1 to 4), size indicated: the abort code, if any.
    fn write(&mut self, index: u16, sub: u8, bytes: &[u8]) -> Result<(), u32> {
        let n = (4 - bytes.len()) as u8;
        let mut data = [0; 4];
        data[..bytes.len()].copy_from_slice(bytes);
        let r = self.send(&req(0x23 | n << 2, index, sub, data)).unwrap();
        abort_code(r).map_or(Ok(()), Err)
    }

    fn param(&mut self, key: &str) -> f32 {
        let p = params::param(key).unwrap();
        let r = self.send(&req(0x40, p.index, p.sub, [0; 4])).unwrap();
        assert_eq!(abort_code(r), None, "{key}");
        p.ty.decode(&r[4..4 + usize::from(p.ty.size())]).unwrap()
    }

    fn set_param(&mut self, key: &str, x: f32) -> Result<(), u32> {
        let p = params::param(key).unwrap();
        let bytes = p.ty.encode(x);
        self.write(p.index, p.sub, &bytes[..usize::from(p.ty.size())])
    }

    /// A segmented download of `data`, toggling as it should: the abort code, if any.
    fn download(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), u32> {
        let size = (data.len() as u32).to_le_bytes();
        let r = self.send(&req(0x21, index, sub, size)).unwrap();
        abort_code(r).map_or(Ok(()), Err)?;
        assert_eq!(r[0], 0x60, "the initiate's confirmation");
        for (k, f) in seg::download_segments(data).enumerate() {
            let r = self.send(&f).expect("an answer to each segment");
            abort_code(r).map_or(Ok(()), Err)?;
            assert_eq!(
                r[0],
                seg::segment_confirmed(k),
                "segment {k}: its confirmation"
            );
        }
        Ok(())
    }

    /// A whole upload: the bytes, or the abort code.
    fn upload(&mut self, index: u16, sub: u8) -> Result<Vec<u8>, u32> {
        let r = self.send(&seg::initiate_upload(index, sub)).unwrap();
        abort_code(r).map_or(Ok(()), Err)?;
        let size = match seg::upload_answer(&r).expect("an upload's answer") {
            seg::Upload::Value(v) => return Ok(v.to_vec()),
            seg::Upload::Segmented(size) => size,
        };
        let mut got = vec![];
        for k in 0.. {
            let r = self.send(&seg::upload_segment(k)).unwrap();
            abort_code(r).map_or(Ok(()), Err)?;
            let (data, last) = seg::upload_segment_data(&r, k).expect("segment k's answer");
            got.extend_from_slice(data);
            if last {
                break;
            }
        }
        assert_eq!(got.len(), size);
        Ok(got)
    }

    fn assert_tracking(&mut self) {
        for _ in 0..20 {
            self.step();
        }
        assert_eq!(
            self.rig.node.app.state(),
            State::Tracking,
            "{:?}",
            self.rig.node.app.cause()
        );
    }
}

#[test]
fn identity_name_and_versions_read_back() {
    let mut b = Bench::ready();
    assert_eq!(b.read_u32(0x1000, 0), Ok(0));
    assert_eq!(b.read_u32(0x1018, 2), Ok(od::PRODUCT_CODE));
    assert_eq!(b.read_u32(0x1018, 3), Ok(od::REVISION));
    assert_eq!(b.read_u32(0x1017, 0).map(|v| v as u16), Ok(20));
    // longer than 4 bytes: a segmented upload
    assert_eq!(b.upload(0x1008, 0).unwrap(), od::DEVICE_NAME.as_bytes());
    assert_eq!(
        b.upload(0x100A, 0).unwrap(),
        env!("CARGO_PKG_VERSION").as_bytes()
    );
    assert_eq!(
        b.read_u32(0x2101, 1).map(|v| v as u8),
        Ok(Source::Defaults.code())
    );
    assert_eq!(b.read_u32(0x2101, 5), Ok(params::LAYOUT));
    // sub 0 of each section: its highest sub-index
    for p in TABLE {
        let highest = TABLE.iter().filter(|q| q.index == p.index).count();
        assert_eq!(b.read_u32(p.index, 0).map(|v| v as u8), Ok(highest as u8));
    }
}

#[test]
fn every_parameter_reads_its_default_and_takes_a_value_in_its_range() {
    let mut b = Bench::ready();
    for p in TABLE {
        assert_eq!(b.param(p.key), p.default(), "{}", p.key);
    }
    b.set_param("tuning.smc.rho_v", 1.25).unwrap();
    assert_eq!(b.param("tuning.smc.rho_v"), 1.25);
    // pending until the next start of tracking
    assert_ne!(b.rig.node.app.running_params().tuning.smc.rho_v, 1.25);
    assert_eq!(b.read_u32(0x2101, 2), Ok(1));
}

#[test]
fn a_written_set_takes_effect_whole_at_the_next_start_of_tracking_not_before() {
    let mut b = Bench::ready();
    b.set_param("tuning.smc.rho_v", 1.25).unwrap();
    b.set_param("controller", 5.0).unwrap();
    b.rig.mission(can_protocol::MissionCommand::Start);
    b.rig.run_until(State::Tracking, 2);
    let running = b.rig.node.app.running_params();
    assert_eq!(running.tuning.smc.rho_v, 1.25);
    assert_eq!(running.controller, controller_core::ControllerKind::VfoEso);
    assert_eq!(b.read_u32(0x2101, 2), Ok(0));
    // a boot row waits for the next boot
    b.rig.mission(can_protocol::MissionCommand::Stop);
    b.rig.run_until(State::SafeStop, 4000);
    b.set_param("cia402.gear_ratio", 25.0).unwrap();
    b.rig.mission(can_protocol::MissionCommand::Reset);
    b.rig.run_until(State::Ready, 2000);
    b.rig.mission(can_protocol::MissionCommand::Start);
    b.rig.run_until(State::Tracking, 2);
    assert_eq!(b.rig.node.app.running_params().cia402.gear_ratio, 50.0);
    assert_eq!(b.param("cia402.gear_ratio"), 25.0);
}

#[test]
fn the_whole_set_goes_down_and_up_as_one_segmented_domain() {
    let mut b = Bench::ready();
    let mut set = NodeParams::DEFAULT;
    set.tuning.smc.rho_v /= 2.0;
    set.vehicle.m = 180.0;
    let mut buf = [0; RECORD_MAX];
    let record = set.to_record(&mut buf).to_vec();
    assert!(record.len() > 200, "{} bytes: many segments", record.len());
    b.download(od::SET, 0, &record).unwrap();
    assert_eq!(b.param("vehicle.m"), 180.0);
    assert_eq!(b.param("tuning.smc.rho_v"), set.tuning.smc.rho_v);
    assert_eq!(b.upload(od::SET, 0).unwrap(), record);
}

#[test]
fn save_and_restore_take_their_signatures_and_the_store_does_the_work() {
    let mut b = Bench::ready();
    b.set_param("vehicle.m", 170.0).unwrap();
    assert_eq!(b.write(od::STORE, 1, b"nope"), Err(0x0800_0020));
    assert_eq!(b.write(od::STORE, 1, &[1, 2]), Err(0x0607_0010));
    assert_eq!(b.store.saves, 0);
    b.write(od::STORE, 1, &od::SAVE.to_le_bytes()).unwrap();
    let saved = b.store.saved.clone().expect("a record stored");
    let set = NodeParams::from_record(&saved, &NodeParams::DEFAULT).unwrap();
    assert_eq!(set.vehicle.m, 170.0);
    assert_eq!(b.read_u32(0x2101, 3), Ok(1));
    assert_eq!(b.write(od::RESTORE, 1, b"save"), Err(0x0800_0020));
    b.write(od::RESTORE, 1, &od::LOAD.to_le_bytes()).unwrap();
    assert_eq!(b.store.saved, None);
    assert_eq!(b.param("vehicle.m"), 150.0);
}

#[test]
fn answers_are_paced_and_a_burst_past_the_inbox_is_dropped_and_counted() {
    let mut b = Bench::ready();
    let f = CanFrame::new(
        StandardId::new(0x605).unwrap(),
        &req(0x40, 0x1000, 0, [0; 4]),
    )
    .unwrap();
    for _ in 0..6 {
        b.rig.node.on_frame(&f);
    }
    let mut at = vec![];
    for k in 0..400 {
        if b.step().is_some() {
            at.push(k);
        }
    }
    assert_eq!(at.len(), 4, "the inbox holds 4 requests: {at:?}");
    let interval = (1e-3f32.recip() / od::ANSWERS_PER_S) as i32;
    for w in at.windows(2) {
        assert!(
            w[1] - w[0] >= interval,
            "answers {at:?}, {interval} periods apart at least"
        );
    }
    assert_eq!(b.read_u32(od::STATUS, 11), Ok(2));
}

/// The dictionary runs apart from the control task and sees its state and counters through
/// `App::view`: a counter within a tenth of a second (the status's period), a new state in the
/// period after it is entered (a write refused while moving is refused from the first
/// tracking period).
#[test]
fn the_dictionary_sees_the_apps_counters_within_a_tenth_of_a_second_and_its_state_at_once() {
    let mut b = Bench::ready();
    b.rig.node.app.record_overruns(3);
    for _ in 0..100 {
        b.step();
    }
    assert_eq!(b.read_u32(od::STATUS, od::status::OVERRUNS), Ok(3));
    b.rig.mission(can_protocol::MissionCommand::Start);
    b.rig.run_until(State::Tracking, 2);
    let still = TABLE.iter().find(|p| p.access == Access::Still).unwrap();
    let bytes = still.ty.encode(still.default());
    assert_eq!(
        b.write(
            still.index,
            still.sub,
            &bytes[..usize::from(still.ty.size())]
        ),
        Err(0x0800_0022),
        "{} written in the first tracking period",
        still.key
    );
    assert_eq!(
        b.read_u32(od::STATUS, od::status::STATE),
        Ok(u32::from(State::Tracking.raw()))
    );
}

/// On the board the control task copies the published set in its own time: a write the
/// dictionary serves between that copy and the next view is not in the set that runs, and the
/// dictionary, told which generation the App took, says so (0x2101:2, a set pending).
#[test]
fn the_dictionary_knows_which_published_set_the_app_took_with_a_write_between() {
    let mut od = od::Server::new(NodeParams::DEFAULT, Source::Defaults, "test");
    let p = params::param("tuning.smc.rho_v").unwrap();
    // one request at tick `now`, its answer (within the pacing, before the first link health)
    let ask = |od: &mut od::Server, now: u64, data: [u8; 8]| {
        od.on_request(now, &data);
        (now..now + 100)
            .find_map(|t| od.serve(t, &mut firmware::mission::Routes::new()))
            .map(|f| <[u8; 8]>::try_from(f.data()).unwrap())
            .unwrap()
    };
    let write = |v: f32| req(0x23, p.index, p.sub, v.to_le_bytes());
    assert_eq!(abort_code(ask(&mut od, 0, write(1.25))), None);
    let took = od.publish().expect("a new set published");
    assert_eq!(took.generation, 1);
    // the write between the App's copy and its view
    assert_eq!(abort_code(ask(&mut od, 100, write(1.5))), None);
    assert_eq!(od.publish().map(|p| p.generation), Some(2));
    od.observe(&od::View {
        taken: took.generation,
        ..od::View::BOOT
    });
    assert_eq!(od.running().tuning.smc.rho_v, 1.25);
    assert_eq!(od.pending().tuning.smc.rho_v, 1.5);
    let pending = ask(&mut od, 200, req(0x40, od::SET_STATUS, 2, [0; 4]));
    assert_eq!(pending[4], 1, "a set pending: {pending:x?}");
}

/// Just outside one end of a range: the bound itself when excluded, else one f32 step out
/// (one whole number for an integer).
fn outside(p: &params::Param, low: bool) -> Option<f32> {
    use controller_core::range::Edge;
    let edge = if low { p.range32.min } else { p.range32.max }?;
    let dir = if low { -1.0 } else { 1.0 };
    Some(match edge {
        Edge::Ex(b) => b,
        Edge::In(b) if p.ty != Ty::Real32 => b + dir,
        Edge::In(b) => b + dir * b.abs().max(1e-30) * 1e-6,
    })
}

/// The red-team list, while tracking: each write refused with its code, the value unchanged,
/// the robot still tracking.
#[test]
fn bad_writes_and_transfers_while_tracking_each_get_their_abort_and_change_nothing() {
    let mut b = Bench::tracking();
    let mut cases = 0;
    // every parameter just outside its range, NaN and +-inf (written while still, as its
    // access needs: the robot is stopped for the ones that cannot change while moving)
    let mut still = Bench::ready();
    for p in TABLE.iter().filter(|p| p.access != Access::ReadOnly) {
        let bench = if p.access == Access::Moving {
            &mut b
        } else {
            &mut still
        };
        let before = bench.param(p.key);
        for (x, code) in [
            (outside(p, true), 0x0609_0032),
            (outside(p, false), 0x0609_0031),
        ] {
            // an integer's end past its type's range does not fit its bytes: not sent
            let Some(x) = x.filter(|x| p.ty == Ty::Real32 || (*x >= 0.0 && *x <= 255.0)) else {
                continue;
            };
            assert_eq!(bench.set_param(p.key, x), Err(code), "{} = {x}", p.key);
            cases += 1;
        }
        if p.ty == Ty::Real32 {
            for x in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                assert_eq!(
                    bench.set_param(p.key, x),
                    Err(0x0609_0030),
                    "{} = {x}",
                    p.key
                );
                cases += 1;
            }
        }
        assert_eq!(bench.param(p.key).to_bits(), before.to_bits(), "{}", p.key);
    }
    let rho = params::param("tuning.smc.rho_v").unwrap();
    let before = b.param("tuning.smc.rho_v");
    // sizes 0 to 8 for a 4-byte object: 1 to 3 expedited, 0 and 5 to 8 segmented
    for size in [1usize, 2, 3] {
        assert_eq!(
            b.write(rho.index, rho.sub, &vec![0; size]),
            Err(0x0607_0010)
        );
        cases += 1;
    }
    for size in [0usize, 5, 6, 7, 8] {
        assert_eq!(
            b.download(rho.index, rho.sub, &vec![0; size]),
            Err(0x0607_0010),
            "{size}"
        );
        cases += 1;
    }
    // a write while moving to what cannot change while moving
    assert_eq!(b.set_param("vehicle.m", 160.0), Err(0x0800_0022));
    assert_eq!(b.download(od::SET, 0, &[0; 20]), Err(0x0800_0022));
    // a save while moving
    assert_eq!(
        b.write(od::STORE, 1, &od::SAVE.to_le_bytes()),
        Err(0x0800_0022)
    );
    // read-only objects
    assert_eq!(b.write(0x1018, 2, &[1, 2, 3, 4]), Err(0x0601_0002));
    let period = params::param("node.control_period_s").unwrap();
    assert_eq!(
        b.write(period.index, period.sub, &2e-3f32.to_le_bytes()),
        Err(0x0601_0002)
    );
    assert_eq!(b.write(od::STATUS, 3, &[0; 4]), Err(0x0601_0002));
    // an unknown index and an unknown sub-index
    assert_eq!(b.write(0x2400, 1, &[0; 4]), Err(0x0602_0000));
    assert_eq!(b.read_u32(0x2400, 1), Err(0x0602_0000));
    assert_eq!(b.write(rho.index, 99, &[0; 4]), Err(0x0609_0011));
    assert_eq!(b.read_u32(rho.index, 99), Err(0x0609_0011));
    cases += 10;
    // a block transfer, which the server does not do
    let r = b.send(&req(0xC6, od::SET, 0, [0; 4])).unwrap();
    assert_eq!(abort_code(r), Some(0x0504_0001));
    // a frame that is no SDO request (shorter than 8 bytes)
    let r = b.send(&[0x40, 0x00, 0x10]).unwrap();
    assert_eq!(abort_code(r), Some(0x0504_0001));
    cases += 2;
    assert_eq!(b.param("tuning.smc.rho_v"), before);
    b.assert_tracking();
    assert!(cases >= 15 + 100, "{cases} bad writes sent");
    let aborts = b.read_u32(od::STATUS, 10).unwrap();
    assert!(aborts >= 20, "{aborts} aborts counted");
}

/// The DOMAIN's broken transfers, on a still robot (the only state that takes a set).
#[test]
fn a_broken_set_transfer_changes_nothing_and_the_next_one_works() {
    let mut b = Bench::ready();
    let mut buf = [0; RECORD_MAX];
    let mut set = NodeParams::DEFAULT;
    set.vehicle.m = 175.0;
    let record = set.to_record(&mut buf).to_vec();
    // a corrupt record: one bit flipped
    let mut bad = record.clone();
    bad[10] ^= 4;
    assert_eq!(b.download(od::SET, 0, &bad), Err(0x0609_0030));
    // a record with a refused value: vehicle.m = 5
    let mut low = NodeParams::DEFAULT;
    low.vehicle.m = 5.0;
    let low = low.to_record(&mut buf).to_vec();
    assert_eq!(b.download(od::SET, 0, &low), Err(0x0609_0032));
    // longer than any record
    assert_eq!(
        b.download(od::SET, 0, &vec![0; RECORD_MAX + 1]),
        Err(0x0607_0012)
    );
    // a toggle bit that does not alternate
    b.send(&req(0x21, od::SET, 0, (record.len() as u32).to_le_bytes()));
    b.send(&[0x00, 1, 1, 1, 1, 1, 1, 1]);
    let r = b.send(&[0x00, 1, 1, 1, 1, 1, 1, 1]).unwrap();
    assert_eq!(abort_code(r), Some(0x0503_0000));
    // one that stops halfway: the server times it out
    b.send(&req(0x21, od::SET, 0, (record.len() as u32).to_le_bytes()));
    b.send(&[0x00, 1, 1, 1, 1, 1, 1, 1]);
    let timeout = (od::TRANSFER_TIMEOUT_S / 1e-3) as u32;
    let mut aborted = None;
    for _ in 0..timeout + 10 {
        if let Some(r) = b.step() {
            aborted = abort_code(r);
            break;
        }
    }
    assert_eq!(aborted, Some(0x0504_0000));
    // two clients interleaving: a second initiate ends the first transfer, and the first
    // client's next segment finds none
    b.send(&req(0x21, od::SET, 0, (record.len() as u32).to_le_bytes()));
    b.send(&[0x00, 1, 1, 1, 1, 1, 1, 1]);
    let r = b.send(&req(0x23, 0x2001, 1, 160f32.to_le_bytes())).unwrap();
    assert_eq!(abort_code(r), Some(0x0504_0001));
    let r = b.send(&[0x10, 1, 1, 1, 1, 1, 1, 1]).unwrap();
    assert_eq!(abort_code(r), Some(0x0504_0001));
    assert_eq!(b.param("vehicle.m"), 150.0);
    // and the server is ready for the next transfer
    b.download(od::SET, 0, &record).unwrap();
    assert_eq!(b.param("vehicle.m"), 175.0);
}
