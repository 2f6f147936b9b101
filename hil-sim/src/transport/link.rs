//! The link's own faults, on every transport that has a bus: loss, corruption, latency,
//! jitter.

use can_protocol::CanFrame;
use embedded_can::Frame;

use crate::rng::Rng;
use crate::scenario::FaultSection;

/// Faults of the link itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkFaults {
    /// Share of frames lost, [0, 1].
    pub drop_rate: f64,
    /// Share of frames hit by a bit error, [0, 1]: delivered with one data bit flipped (one
    /// that CAN's CRC-15 missed, for can-protocol's end-to-end CRC to catch), or, for a
    /// CANopen frame, which has no such CRC, what CAN does with the error it catches: an error
    /// frame and the frame sent again ([`caught_by_can`]).
    pub corrupt_rate: f64,
    /// Added delivery latency, s.
    pub latency_s: f64,
    /// Extra latency, uniform in [0, jitter_s], s.
    pub jitter_s: f64,
}

impl LinkFaults {
    /// The link faults a scenario injects.
    pub fn of(f: &FaultSection) -> Self {
        Self {
            drop_rate: f.drop_rate,
            corrupt_rate: f.corrupt_rate,
            latency_s: f.latency_s,
            jitter_s: f.jitter_s,
        }
    }
}

/// Whether a bit error in `f`, on a bus that carries CANopen (`canopen`), is modelled as CAN's
/// own CRC-15 catching it (the frame retransmitted whole), not as a flip delivered: CANopen's
/// frames (NMT on 0x000, 0x080 and up) carry no end-to-end check, and a flip delivered to
/// them would model an error the bus does not let through. can-protocol's own frames keep the
/// flip, which their CRC-8 must catch.
pub fn caught_by_can(canopen: bool, f: &CanFrame) -> bool {
    canopen && (f.raw_id() == 0 || f.raw_id() >= 0x080)
}

/// The frame with one random data bit flipped (a frame without data as it is).
pub fn flip_bit(f: &CanFrame, rng: &mut Rng) -> CanFrame {
    if f.dlc() == 0 {
        return *f;
    }
    let mut data = f.data().to_vec();
    let bit = (rng.uniform() * (8 * data.len()) as f64) as usize % (8 * data.len());
    data[bit / 8] ^= 1 << (bit % 8);
    CanFrame::new(f.id(), &data).unwrap_or(*f)
}
