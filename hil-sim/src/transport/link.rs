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
    /// Share of frames delivered with one data bit flipped, [0, 1].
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
