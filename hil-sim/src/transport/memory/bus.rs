//! The in-memory CAN bus of one FDCAN: arbitration by ID within the bus's bit budget per
//! control period (frames that do not fit wait for the next), and the injected link faults
//! (loss, corruption, latency, jitter, a babbling node's FIFO).

use can_protocol::bus_load::{frame_bits, worst_case_bits};
use can_protocol::CanFrame;
use embedded_can::{Frame, Id};

use crate::nodes::babbler::Babbler;
use crate::report::BusCounts;
use crate::rng::Rng;
use crate::transport::link::{caught_by_can, flip_bit, LinkFaults};

/// An error frame after a bit error: the flag (6 to 12 bits), its delimiter (8) and the
/// intermission (3), at most.
const ERROR_FRAME_BITS: f64 = 23.0;

/// Who put a frame on the bus; a node does not receive its own frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Origin {
    Controller,
    Simulator,
    /// The babbling node: its frames flood a FIFO, not a mailbox, and what it could not send in
    /// a period is replaced by new garbage in the next.
    Babbler,
}

#[derive(Clone, Copy)]
struct Queued {
    /// Earliest delivery time, s.
    ready_s: f64,
    /// It lost arbitration for a whole period already (the bus was full).
    blocked: bool,
    /// It went on the wire in the last `transmit` (and was not lost there).
    sent: bool,
    seq: u64,
    origin: Origin,
    frame: CanFrame,
}

/// The bus.
pub struct MemoryBus {
    bitrate: f64,
    faults: LinkFaults,
    babbler: Option<Babbler>,
    babble_due: f64,
    queue: Vec<Queued>,
    /// The frames ready in the last `transmit`: those marked sent went on the wire.
    ready: Vec<Queued>,
    /// Bits left in the current control period, before the frames of `unsettled`.
    budget_bits: f64,
    /// Frames on the wire this period whose exact length is not known yet: while their worst
    /// case fits, nothing asks it (and `frame_bits`, a tenth of an in-process run, is not
    /// called); when a frame might not fit, they are settled first.
    unsettled: Vec<CanFrame>,
    /// The worst-case bits of `unsettled`.
    unsettled_worst_bits: f64,
    seq: u64,
    rng: Rng,
    pub counts: BusCounts,
    /// It carries CANopen frames (CiA 402 drives).
    pub canopen: bool,
}

impl MemoryBus {
    pub fn new(bitrate: f64, faults: LinkFaults, seed: u64) -> Self {
        Self {
            bitrate,
            faults,
            babbler: None,
            babble_due: 0.0,
            queue: vec![],
            ready: vec![],
            budget_bits: 0.0,
            unsettled: vec![],
            unsettled_worst_bits: 0.0,
            seq: 0,
            rng: Rng::new(seed ^ 0xB05),
            counts: BusCounts::default(),
            canopen: false,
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
            sent: false,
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
                sent: false,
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
        self.unsettled.clear();
        self.unsettled_worst_bits = 0.0;
        self.babble(t, period);
    }

    /// The frames that go on the wire up to time `until`, in order: those ready by then, by ID
    /// (lowest first, then first come), while the period's bits last. The rest wait for the
    /// next period. Each frame on the wire may still be lost or corrupted on its way. (The
    /// queues are the bus's own, reused from call to call: two calls a control period. The
    /// frames are read where they lie in `ready`: copied once more into a list of their own,
    /// the copies stalled on the stores that had just written them.)
    pub fn transmit(&mut self, until: f64) -> impl Iterator<Item = (Origin, &CanFrame)> {
        let mut ready = std::mem::take(&mut self.ready);
        ready.clear();
        // (copied element by element: moved out through `extract_if`'s Option, they stalled
        // the same way, a fifth of `deliver`'s time)
        self.queue.retain(|q| {
            let due = q.ready_s <= until + 1e-12;
            if due {
                ready.push(*q);
            }
            !due
        });
        // (an ID with its sequence number is unique: an unstable sort gives the one order)
        ready.sort_unstable_by_key(|q| (raw_id(&q.frame), q.seq));
        for q in &mut ready {
            let worst = f64::from(worst_case_bits(q.frame.data().len(), q.frame.is_extended()));
            if worst <= self.budget_bits - self.unsettled_worst_bits {
                self.unsettled.push(q.frame);
                self.unsettled_worst_bits += worst;
            } else {
                self.settle();
                let bits = f64::from(frame_bits(&q.frame));
                if bits > self.budget_bits {
                    self.counts.delayed += 1;
                    // Arbitration is lost for the rest of the period: nothing smaller jumps
                    // ahead.
                    self.budget_bits = 0.0;
                    self.queue.push(Queued {
                        blocked: true,
                        ..*q
                    });
                    continue;
                }
                self.budget_bits -= bits;
            }
            if self.rng.uniform() < self.faults.drop_rate {
                self.counts.dropped += 1;
                continue;
            }
            if self.rng.uniform() < self.faults.corrupt_rate {
                if caught_by_can(self.canopen, &q.frame) {
                    // the broken copy (counted whole: an upper bound), the error frame, and
                    // the copy that gets through
                    self.settle();
                    self.budget_bits -= f64::from(frame_bits(&q.frame)) + ERROR_FRAME_BITS;
                    self.counts.retransmitted += 1;
                } else {
                    q.frame = flip_bit(&q.frame, &mut self.rng);
                    self.counts.corrupted += 1;
                }
            }
            q.sent = true;
            self.counts.sent += 1;
        }
        self.ready = ready;
        self.queue.sort_by_key(|q| q.seq);
        if self.babbler.is_some() {
            self.queue
                .retain(|q| q.origin != Origin::Babbler || q.ready_s > until);
        }
        self.ready
            .iter()
            .filter(|q| q.sent)
            .map(|q| (q.origin, &q.frame))
    }

    /// Takes the exact bits of the unsettled frames off the period's budget.
    fn settle(&mut self) {
        for f in self.unsettled.drain(..) {
            self.budget_bits -= f64::from(frame_bits(&f));
        }
        self.unsettled_worst_bits = 0.0;
    }
}

fn raw_id(f: &CanFrame) -> u32 {
    match f.id() {
        Id::Standard(id) => u32::from(id.as_raw()),
        // Extended IDs lose arbitration against standard ones with the same base.
        Id::Extended(id) => (id.as_raw() >> 18) << 1 | 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::StandardId;

    /// Frames of random IDs (each once a period) and payloads, `count` of them.
    fn frames(rng: &mut Rng, count: usize) -> Vec<CanFrame> {
        let mut ids: Vec<u16> = (0x10..0x7F).collect();
        (0..count)
            .map(|_| {
                let id = ids.swap_remove((rng.uniform() * ids.len() as f64) as usize);
                let len = (rng.uniform() * 9.0) as usize;
                let data: Vec<u8> = (0..len).map(|_| (rng.uniform() * 256.0) as u8).collect();
                CanFrame::new(StandardId::new(id).unwrap(), &data).unwrap()
            })
            .collect()
    }

    #[test]
    fn a_period_carries_by_exact_length_what_fits_and_delays_the_first_that_does_not() {
        // 1,000 bits a 1 ms period, twelve frames of 47-135 bits offered
        let (period, bitrate) = (1e-3, 1e6);
        let no_faults = LinkFaults {
            drop_rate: 0.0,
            corrupt_rate: 0.0,
            latency_s: 0.0,
            jitter_s: 0.0,
        };
        let mut bus = MemoryBus::new(bitrate, no_faults, 7);
        let mut rng = Rng::new(11);
        let (mut full, mut settled_and_fitted) = (0, 0);
        for k in 0..2000 {
            let t = k as f64 * period;
            bus.start_period(t, period);
            let (early, late) = (frames(&mut rng, 6), frames(&mut rng, 6));
            for f in &early {
                bus.send(t, Origin::Simulator, *f);
            }
            let mut sent: Vec<CanFrame> = bus.transmit(t).map(|(_, f)| *f).collect();
            for f in &late {
                bus.send(t, Origin::Controller, *f);
            }
            sent.extend(bus.transmit(t + period / 2.0).map(|(_, f)| *f));
            let used: u32 = sent.iter().map(frame_bits).sum();
            assert!(
                f64::from(used) <= bitrate * period,
                "period {k}: {used} bits"
            );
            // the frame that lost arbitration first (the lowest ID of the first call's losers,
            // else of the second's) would not have fitted by its exact length
            let lost = |batch: &[CanFrame]| -> Option<CanFrame> {
                let mut l: Vec<&CanFrame> = batch.iter().filter(|f| !sent.contains(f)).collect();
                l.sort_by_key(|f| raw_id(f));
                l.first().map(|f| **f)
            };
            if let Some(first) = lost(&early).or_else(|| lost(&late)) {
                full += 1;
                assert!(
                    f64::from(used + frame_bits(&first)) > bitrate * period,
                    "period {k}: {first:?} was delayed with {used} bits used"
                );
            } else if bus.budget_bits < bitrate * period {
                // a frame's worst case did not fit, its exact length did
                settled_and_fitted += 1;
            }
            // the next period starts empty
            bus.queue.clear();
        }
        // full periods, and periods that only their exact lengths fitted, both happened
        assert!(full > 100 && full < 1900, "{full} full periods of 2000");
        assert!(
            settled_and_fitted > 50,
            "{settled_and_fitted} settled periods"
        );
    }
}
