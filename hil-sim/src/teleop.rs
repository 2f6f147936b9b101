//! Velocity mode's response, from the plant's true motion: summary.json's `bus.teleop`. For
//! each set-point of the script ([`crate::scenario::Teleop`]), how long the robot's speed and
//! yaw rate took to come within [`BAND`] of it for good, and how far past it they went; and
//! when the node stopped after its host fell silent (the deadman), whose stop `bus.stop`
//! measures.

use serde::Serialize;

use crate::log::Row;
use crate::scenario::{Setpoint, Teleop};

/// A channel is at its set-point within this share of the set-point or of the step to it,
/// whichever is larger...
pub const BAND: f64 = 0.05;
/// ...and never within less than this, m/s or rad/s (a channel held at 0: the table's noise
/// level, 5 mm/s and 5 mrad/s).
pub const BAND_FLOOR: [f64; 2] = [0.005, 0.005];

/// summary.json's `bus.teleop`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TeleopReport {
    /// Set-points the host sent.
    pub setpoints_sent: u64,
    /// Each step of the script, as far as the run got.
    pub steps: Vec<StepResponse>,
    /// Tracking time at which the host fell silent (`faults.host_silent`), s.
    pub silent_at_s: Option<f64>,
    /// Tracking time at which the node left Tracking (its deadman, after a silence), s.
    pub stopped_at_s: Option<f64>,
    /// From the silence to that stop, s: the deadman's time as the robot saw it.
    pub deadman_after_silence_s: Option<f64>,
}

/// One set-point's response: [v, w] pairs are m/s and rad/s.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct StepResponse {
    pub at_s: f64,
    pub v_mps: f64,
    pub w_radps: f64,
    /// How long the step was watched (to the next step, the silence or the end), s.
    pub watched_s: f64,
    /// Each channel's time from the step to the last time it was outside its band, s; null
    /// when it was outside at the end of the watch.
    pub within_band_s: [Option<f64>; 2],
    /// Each channel's largest excursion past its set-point in the step's direction, as a
    /// share of the step; null for a channel that did not step.
    pub overshoot: [Option<f64>; 2],
}

struct StepTally {
    sp: Setpoint,
    /// The set-point before it (rest before the first).
    from: [f64; 2],
    end_s: f64,
    last_outside: [Option<f64>; 2],
    outside_at_end: [bool; 2],
    over: [f64; 2],
    last_t: f64,
}

impl StepTally {
    fn target(&self) -> [f64; 2] {
        [self.sp.v_mps, self.sp.w_radps]
    }

    fn push(&mut self, t: f64, x: [f64; 2]) {
        let target = self.target();
        for k in 0..2 {
            let step = target[k] - self.from[k];
            let band = (BAND * target[k].abs().max(step.abs())).max(BAND_FLOOR[k]);
            let outside = (x[k] - target[k]).abs() > band;
            if outside {
                self.last_outside[k] = Some(t);
            }
            self.outside_at_end[k] = outside;
            if step != 0.0 {
                let past = (x[k] - target[k]) * step.signum() / step.abs();
                self.over[k] = self.over[k].max(past);
            }
        }
        self.last_t = t;
    }

    fn finish(&self) -> StepResponse {
        let target = self.target();
        let stepped = |k: usize| target[k] != self.from[k];
        StepResponse {
            at_s: self.sp.at_s,
            v_mps: self.sp.v_mps,
            w_radps: self.sp.w_radps,
            watched_s: self.last_t - self.sp.at_s,
            within_band_s: [0, 1].map(|k| {
                (!self.outside_at_end[k])
                    .then(|| self.last_outside[k].map_or(0.0, |t| t - self.sp.at_s))
            }),
            overshoot: [0, 1].map(|k| stepped(k).then_some(self.over[k])),
        }
    }
}

/// A [`TeleopReport`] fed one row at a time.
pub struct TeleopTally {
    steps: Vec<StepTally>,
    /// The step the rows are in.
    current: usize,
    silent_at_s: Option<f64>,
    stopped_at_s: Option<f64>,
}

impl TeleopTally {
    /// The script's steps, watched until the host falls silent at `silent_at_s` or the run
    /// ends at `duration_s`.
    pub fn new(script: &Teleop, silent_at_s: Option<f64>, duration_s: f64) -> Self {
        let end = silent_at_s.unwrap_or(duration_s).min(duration_s);
        let mut from = [0.0; 2];
        let steps = script
            .steps
            .iter()
            .enumerate()
            .map(|(k, sp)| {
                let next = script.steps.get(k + 1).map_or(end, |n| n.at_s.min(end));
                let tally = StepTally {
                    sp: *sp,
                    from,
                    end_s: next,
                    last_outside: [None; 2],
                    outside_at_end: [true; 2],
                    over: [0.0; 2],
                    last_t: sp.at_s,
                };
                from = [sp.v_mps, sp.w_radps];
                tally
            })
            .collect();
        Self {
            steps,
            current: 0,
            silent_at_s,
            stopped_at_s: None,
        }
    }

    /// Whether the node left Tracking after the host fell silent.
    pub fn stopped_after_silence(&self) -> bool {
        matches!((self.silent_at_s, self.stopped_at_s), (Some(a), Some(b)) if b >= a)
    }

    /// The node left Tracking at tracking time `t`.
    pub fn stopped(&mut self, t: f64) {
        self.stopped_at_s = self.stopped_at_s.or(Some(t));
    }

    pub fn push(&mut self, r: &Row) {
        while self
            .steps
            .get(self.current)
            .is_some_and(|s| r.t >= s.end_s - 1e-9)
        {
            self.current += 1;
        }
        if let Some(s) = self.steps.get_mut(self.current) {
            if r.t >= s.sp.at_s - 1e-9 {
                s.push(r.t, [r.truth.vx, r.truth.w]);
            }
        }
    }

    /// The report, with the host's count of set-points sent.
    pub fn finish(&self, setpoints_sent: u64) -> TeleopReport {
        TeleopReport {
            setpoints_sent,
            steps: self
                .steps
                .iter()
                .filter(|s| s.last_t > s.sp.at_s)
                .map(StepTally::finish)
                .collect(),
            silent_at_s: self.silent_at_s,
            stopped_at_s: self.stopped_at_s,
            deadman_after_silence_s: self.silent_at_s.zip(self.stopped_at_s).map(|(a, b)| b - a),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::plant::PlantState;

    fn row(t: f64, vx: f64, w: f64) -> Row {
        let truth = PlantState {
            vx,
            w,
            ..Default::default()
        };
        Row::of(t, &truth, &Default::default(), [0.0; 4], [0.0; 4])
    }

    #[test]
    fn a_first_order_step_settles_in_three_time_constants_without_overshoot() {
        // v = 0.5 (1 - e^(-t / 0.2)): within 5 % after 0.2 ln 20 = 0.599 s; w overshoots 20 %
        // at 0.5 s and is back within 5 % from 1.0 s on
        let script = Teleop {
            rate_hz: 20.0,
            steps: vec![Setpoint {
                at_s: 0.0,
                v_mps: 0.5,
                w_radps: 0.3,
            }],
        };
        let mut tally = TeleopTally::new(&script, Some(3.0), 10.0);
        for k in 0..4000 {
            let t = k as f64 * 1e-3;
            let v = 0.5 * (1.0 - (-t / 0.2).exp());
            let w = if t < 0.5 {
                0.3 * 1.2 * t / 0.5
            } else if t < 1.0 {
                0.3 * (1.2 - 0.2 * (t - 0.5) / 0.5)
            } else {
                0.3
            };
            tally.push(&row(t, v, w));
        }
        tally.stopped(3.5);
        let r = tally.finish(60);
        let s = r.steps[0];
        // v within 5 % from 0.2 ln 20 s; w back in its band at 0.3 (1 + 0.05) = 0.3 (1.2 - 0.2
        // (t - 0.5) / 0.5): t = 0.875 s
        let [v, w] = s.within_band_s.map(Option::unwrap);
        assert!((v - 0.2 * 20f64.ln()).abs() < 2e-3, "{v}");
        assert!((w - 0.875).abs() < 2e-3, "{w}");
        let [ov, ow] = s.overshoot;
        assert_eq!(ov, Some(0.0));
        assert!((ow.unwrap() - 0.2).abs() < 1e-3, "{ow:?}");
        assert!(
            (s.watched_s - 2.999).abs() < 1e-6,
            "watched to the silence: {}",
            s.watched_s
        );
        assert_eq!(r.deadman_after_silence_s, Some(0.5));
    }

    #[test]
    fn a_step_still_outside_its_band_at_the_end_has_not_settled() {
        let script = Teleop {
            rate_hz: 20.0,
            steps: vec![
                Setpoint {
                    at_s: 0.0,
                    v_mps: 0.5,
                    w_radps: 0.0,
                },
                Setpoint {
                    at_s: 1.0,
                    v_mps: 1.0,
                    w_radps: 0.0,
                },
            ],
        };
        let mut tally = TeleopTally::new(&script, None, 2.0);
        for k in 0..2000 {
            let t = k as f64 * 1e-3;
            tally.push(&row(t, 0.5, 0.0));
        }
        let r = tally.finish(40);
        assert_eq!(r.steps[0].within_band_s, [Some(0.0); 2]);
        // w held at 0 is no step: no overshoot of it
        assert_eq!(r.steps[0].overshoot[1], None);
        assert_eq!(r.steps[1].within_band_s, [None, Some(0.0)]);
        assert_eq!(r.steps[1].overshoot[0], Some(0.0), "never past it");
    }
}
