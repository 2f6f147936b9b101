//! A babbling node: it floods one ID with garbage in a time window.

use can_protocol::CanFrame;
use embedded_can::{Frame, StandardId};

use crate::rng::Rng;
use crate::scenario::FaultSection;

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
    pub fn frames(&self, due: &mut f64, until: f64, rng: &mut Rng) -> Vec<(f64, CanFrame)> {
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

impl Babbler {
    /// The babbler a scenario injects, if any (times in tracking time).
    pub fn of(f: &FaultSection) -> Option<Self> {
        (f.babbler_rate_hz > 0.0).then_some(Self {
            id: f.babbler_id,
            rate_hz: f.babbler_rate_hz,
            start_s: f.babbler_start_s,
            end_s: f.babbler_end_s,
        })
    }
}
