//! The arrival at a goal and the hold after it, from the plant's true motion (the encoders are
//! too coarse to judge a hold by): summary.json's `bus.arrival`. The node declares Arrived
//! (its posture law, `controller_core::posture`); this says how near the goal the robot truly
//! was then, and how still it stayed for [`HOLD_S`] after.

use serde::Serialize;

use crate::log::Row;
use crate::world::wrap_angle;

/// The hold is judged over this long after arrival, s.
pub const HOLD_S: f64 = 5.0;
/// A torque reversal counts at this magnitude or more, N m.
pub const REVERSAL_NM: f32 = 1.0;

/// summary.json's `bus.arrival`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ArrivalReport {
    /// Tracking time at which the node declared Arrived, s.
    pub at_s: f64,
    /// The true COG's distance from the goal then, m, and the heading error, rad.
    pub goal_error_m: f64,
    pub heading_error_rad: f64,
    /// How long the hold was watched: [`HOLD_S`], or less when the run ended first, s.
    pub hold_s: f64,
    /// Over the hold: the largest COG distance from the goal, m, and heading error, rad.
    pub hold_max_error_m: f64,
    pub hold_max_heading_error_rad: f64,
    /// The largest wheel's RMS true speed, rad/s.
    pub hold_wheel_rms_radps: f64,
    /// The most sign changes of one wheel's torque command at [`REVERSAL_NM`] or more.
    pub hold_torque_reversals: u32,
}

/// An [`ArrivalReport`] fed one row at a time from the arrival on.
pub struct ArrivalTally {
    /// The goal COG pose [x, y, theta], m and rad.
    goal: [f64; 3],
    /// COM ahead of the COG, m.
    d: f64,
    at_s: f64,
    first: Option<(f64, f64)>,
    max: (f64, f64),
    /// Each wheel's sum of squared speeds, and the rows summed.
    omega_sq: [f64; 4],
    n: u64,
    /// Each wheel's last torque sign at REVERSAL_NM or more, and its reversals.
    sign: [Option<bool>; 4],
    reversals: [u32; 4],
    last_t: f64,
}

impl ArrivalTally {
    /// From tracking time `at_s` on, against `goal` ([x, y, theta] of the COG), for a vehicle
    /// whose COM is `d` m ahead of its COG.
    pub fn new(goal: [f64; 3], d: f64, at_s: f64) -> Self {
        Self {
            goal,
            d,
            at_s,
            first: None,
            max: (0.0, 0.0),
            omega_sq: [0.0; 4],
            n: 0,
            sign: [None; 4],
            reversals: [0; 4],
            last_t: at_s,
        }
    }

    /// A logged row: counted if within the hold.
    pub fn push(&mut self, r: &Row) {
        if r.t < self.at_s || r.t > self.at_s + HOLD_S {
            return;
        }
        let s = &r.truth;
        let [cx, cy] = s.cog(self.d);
        let error = (cx - self.goal[0]).hypot(cy - self.goal[1]);
        let heading = wrap_angle(self.goal[2] - s.theta).abs();
        self.first.get_or_insert((error, heading));
        self.max = (self.max.0.max(error), self.max.1.max(heading));
        for k in 0..4 {
            self.omega_sq[k] += s.omega[k] * s.omega[k];
            let tau = r.tau[k];
            if tau.abs() >= REVERSAL_NM {
                let positive = tau > 0.0;
                if self.sign[k].is_some_and(|was| was != positive) {
                    self.reversals[k] += 1;
                }
                self.sign[k] = Some(positive);
            }
        }
        self.n += 1;
        self.last_t = r.t;
    }

    /// The report, once a row was pushed.
    pub fn finish(&self) -> Option<ArrivalReport> {
        let (goal_error_m, heading_error_rad) = self.first?;
        let n = self.n.max(1) as f64;
        Some(ArrivalReport {
            at_s: self.at_s,
            goal_error_m,
            heading_error_rad,
            hold_s: self.last_t - self.at_s,
            hold_max_error_m: self.max.0,
            hold_max_heading_error_rad: self.max.1,
            hold_wheel_rms_radps: self
                .omega_sq
                .iter()
                .map(|s| (s / n).sqrt())
                .fold(0.0, f64::max),
            hold_torque_reversals: self.reversals.into_iter().max().unwrap_or(0),
        })
    }
}
