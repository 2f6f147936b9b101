//! A babbling node: it floods one ID with garbage in a time window.

use can_protocol::CanFrame;
use embedded_can::{Frame, StandardId};

use crate::rng::Rng;

/// A node that floods one ID with garbage in a time window (`[faults.babbler]`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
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
