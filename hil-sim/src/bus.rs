//! The in-process CAN bus: arbitration by ID within the bus's bit budget per control period
//! (frames that do not fit wait for the next), the injected link faults (loss, corruption,
//! latency, jitter, a babbling node). The frames it puts on the wire go to the run's bus log.

use can_protocol::bus_load::frame_bits;
use can_protocol::CanFrame;
use embedded_can::{Frame, Id, StandardId};

use crate::rng::Rng;

/// Faults of the link itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkFaults {
    /// Share of frames lost, [0, 1].
    pub drop_rate: f64,
    /// Share of frames delivered with one data bit flipped, [0, 1].
    pub corrupt_rate: f64,
    /// Added delivery latency, s.
    pub latency_s: f64,
    /// Extra latency, uniform in [0, jitter_s], s.
    pub jitter_s: f64,
}

/// A node that floods one ID with garbage in a time window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Babbler {
    /// 11-bit ID it floods (low IDs win arbitration).
    pub id: u16,
    /// Frames it tries to send per second.
    pub rate_hz: f64,
    pub start_s: f64,
    pub end_s: f64,
}

impl Babbler {
    /// Its frames due before `until` (times since power-up), random data on its ID; `due` is
    /// the time of its next frame and moves on.
    pub(crate) fn frames(&self, due: &mut f64, until: f64, rng: &mut Rng) -> Vec<(f64, CanFrame)> {
        let mut out = vec![];
        while *due < until.min(self.end_s) {
            if *due >= self.start_s {
                let data: Vec<u8> = (0..8).map(|_| (rng.uniform() * 256.0) as u8).collect();
                out.extend(
                    StandardId::new(self.id)
                        .and_then(|id| CanFrame::new(id, &data))
                        .map(|f| (*due, f)),
                );
            }
            *due += 1.0 / self.rate_hz;
        }
        out
    }
}

/// Who put a frame on the bus; a node does not receive its own frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Origin {
    Controller,
    Simulator,
    /// The babbling node: its frames flood a FIFO, not a mailbox, and what it could not send in
    /// a period is replaced by new garbage in the next.
    Babbler,
}

struct Queued {
    /// Earliest delivery time, s.
    ready_s: f64,
    /// It lost arbitration for a whole period already (the bus was full).
    blocked: bool,
    seq: u64,
    origin: Origin,
    frame: CanFrame,
}

/// Counts of what the bus did to frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct BusCounts {
    pub sent: u64,
    pub dropped: u64,
    pub corrupted: u64,
    pub babbled: u64,
    /// Times a frame had to wait for the next period, the bus being full.
    pub delayed: u64,
    /// Frames replaced in their mailbox by a newer one before they could go out.
    pub overwritten: u64,
}

/// The bus.
pub struct MemoryBus {
    bitrate: f64,
    faults: LinkFaults,
    babbler: Option<Babbler>,
    babble_due: f64,
    queue: Vec<Queued>,
    /// Bits left in the current control period.
    budget_bits: f64,
    seq: u64,
    rng: Rng,
    pub counts: BusCounts,
}

impl MemoryBus {
    pub fn new(bitrate: f64, faults: LinkFaults, seed: u64) -> Self {
        Self {
            bitrate,
            faults,
            babbler: None,
            babble_due: 0.0,
            queue: vec![],
            budget_bits: 0.0,
            seq: 0,
            rng: Rng::new(seed ^ 0xB05),
            counts: BusCounts::default(),
        }
    }

    /// From now on `b` floods the bus in its window (times since power-up).
    pub fn set_babbler(&mut self, b: Babbler) {
        self.babbler = Some(b);
        self.babble_due = b.start_s;
    }

    /// A frame handed to the bus at time `t`, s. Each ID has one transmit mailbox, as in a
    /// CAN controller: a newer frame on an ID whose last one lost arbitration (the bus was
    /// full) replaces it, so a starved bus holds one frame per ID, not a growing backlog.
    pub fn send(&mut self, t: f64, origin: Origin, frame: CanFrame) {
        let f = &self.faults;
        let jitter = if f.jitter_s > 0.0 {
            self.rng.uniform() * f.jitter_s
        } else {
            0.0
        };
        self.seq += 1;
        let q = Queued {
            ready_s: t + f.latency_s + jitter,
            blocked: false,
            seq: self.seq,
            origin,
            frame,
        };
        match self
            .queue
            .iter_mut()
            .find(|p| p.frame.id() == frame.id() && p.blocked)
        {
            Some(pending) => {
                *pending = q;
                self.counts.overwritten += 1;
            }
            None => self.queue.push(q),
        }
    }

    /// Queues the babbler's frames for the period [t, t + period).
    fn babble(&mut self, t: f64, period: f64) {
        let Some(b) = self.babbler else { return };
        for (ready_s, frame) in b.frames(&mut self.babble_due, t + period, &mut self.rng) {
            self.seq += 1;
            let (blocked, seq, origin) = (false, self.seq, Origin::Babbler);
            self.queue.push(Queued {
                ready_s,
                blocked,
                seq,
                origin,
                frame,
            });
            self.counts.babbled += 1;
        }
    }

    /// A new control period [t, t + period): the bus carries `bitrate x period` bits in it;
    /// the babbler queues its frames for the period.
    pub fn start_period(&mut self, t: f64, period: f64) {
        self.budget_bits = self.bitrate * period;
        self.babble(t, period);
    }

    /// The frames that go on the wire up to time `until`, in order: those ready by then, by ID
    /// (lowest first, then first come), while the period's bits last. The rest wait for the
    /// next period. Each frame on the wire may still be lost or corrupted on its way.
    pub fn transmit(&mut self, until: f64) -> Vec<(Origin, CanFrame)> {
        let (mut ready, mut waiting): (Vec<Queued>, Vec<Queued>) = self
            .queue
            .drain(..)
            .partition(|q| q.ready_s <= until + 1e-12);
        ready.sort_by_key(|q| (raw_id(&q.frame), q.seq));
        let mut out = vec![];
        for q in ready {
            let bits = f64::from(frame_bits(&q.frame));
            if bits > self.budget_bits {
                self.counts.delayed += 1;
                // Arbitration is lost for the rest of the period: nothing smaller jumps ahead.
                self.budget_bits = 0.0;
                waiting.push(Queued { blocked: true, ..q });
                continue;
            }
            self.budget_bits -= bits;
            if self.rng.uniform() < self.faults.drop_rate {
                self.counts.dropped += 1;
                continue;
            }
            let mut frame = q.frame;
            if self.rng.uniform() < self.faults.corrupt_rate {
                frame = flip_bit(&frame, &mut self.rng);
                self.counts.corrupted += 1;
            }
            self.counts.sent += 1;
            out.push((q.origin, frame));
        }
        waiting.sort_by_key(|q| q.seq);
        waiting.retain(|q| q.origin != Origin::Babbler || q.ready_s > until);
        self.queue = waiting;
        out
    }
}

fn raw_id(f: &CanFrame) -> u32 {
    match f.id() {
        Id::Standard(id) => u32::from(id.as_raw()),
        // Extended IDs lose arbitration against standard ones with the same base.
        Id::Extended(id) => (id.as_raw() >> 18) << 1 | 1,
    }
}

/// The frame with one random data bit flipped (a frame without data as it is).
pub(crate) fn flip_bit(f: &CanFrame, rng: &mut Rng) -> CanFrame {
    if f.dlc() == 0 {
        return *f;
    }
    let mut data = f.data().to_vec();
    let bit = (rng.uniform() * (8 * data.len()) as f64) as usize % (8 * data.len());
    data[bit / 8] ^= 1 << (bit % 8);
    CanFrame::new(f.id(), &data).unwrap_or(*f)
}
