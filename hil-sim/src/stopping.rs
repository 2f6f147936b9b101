//! How the robot stopped, from the plant's true motion in the log: from the first fault (or
//! emergency stop seen on the bus) to standstill. Nothing here trusts what the controller
//! reports.

use crate::log::Row;
use controller_core::math::wrap_angle;
use controller_core::VehicleParams;
use serde::Serialize;

/// The COM is at standstill below this speed, m/s...
pub const STANDSTILL_MPS: f64 = 0.01;
/// ...and this yaw rate, rad/s, for the rest of the run.
pub const STANDSTILL_RADPS: f64 = 0.02;
/// A wheel is locked when it turns slower than this, rad/s (1 cm/s at the 0.2 m wheel)...
pub const LOCKED_RADPS: f64 = 0.05;
/// ...while its contact point slides faster than this, m/s.
pub const SLIDING_MPS: f64 = 0.05;

/// summary.json's `bus.stop`: the stop after the first fault.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StopReport {
    /// Tracking time of the first fault, s.
    pub from_t_s: f64,
    /// COM speed then, m/s.
    pub speed_mps: f64,
    /// Fault to standstill for good, s; null when the run ended still moving.
    pub time_to_standstill_s: Option<f64>,
    /// Path length of the COM from the fault to standstill (or the end), m.
    pub distance_m: f64,
    /// The physical floor v^2 / (2 a_max) at the controller's braking deceleration, m.
    pub floor_m: f64,
    /// Largest heading change from the fault on, rad.
    pub max_heading_change_rad: f64,
    /// Largest |r omega - v_contact| of any wheel from the fault on, m/s.
    pub peak_wheel_slip_mps: f64,
    /// Longest time any wheel was locked while its contact point slid, s.
    pub longest_wheel_lock_s: f64,
}

/// The body's speed at each wheel's contact point [fl, rl, fr, rr], m/s: v_x - w y_i.
fn contact_speeds(v: &VehicleParams, r: &Row) -> [f64; 4] {
    v.wheel_positions()
        .map(|[_, y]| r.truth.vx - r.truth.w * y as f64)
}

/// Each wheel's longitudinal slip r omega - v_contact of the true motion [fl, rl, fr, rr], m/s.
pub(crate) fn wheel_slips(v: &VehicleParams, r: &Row) -> [f64; 4] {
    let v_c = contact_speeds(v, r);
    [0, 1, 2, 3].map(|k| v.r as f64 * r.truth.omega[k] - v_c[k])
}

/// The stop from tracking time `from_t_s` on, over logged rows in memory (see [`StopTally`]);
/// `decel_mps2` is the braking deceleration the floor is computed with. `None` when the log
/// has no row from then on.
pub fn stop_report(
    v: &VehicleParams,
    rows: &[Row],
    from_t_s: f64,
    decel_mps2: f64,
) -> Option<StopReport> {
    let dt = rows
        .get(1)
        .zip(rows.first())
        .map_or(0.0, |(b, a)| b.t - a.t);
    let mut tally = StopTally::new(*v, from_t_s, decel_mps2, dt);
    for r in rows {
        tally.push(r);
    }
    tally.finish()
}

/// A [`StopReport`] fed one row at a time, from the first row at or after `from_t_s`: it keeps
/// running sums only. Standstill "for good" is from the row after the last moving one.
pub struct StopTally {
    v: VehicleParams,
    from_t_s: f64,
    decel_mps2: f64,
    dt: f64,
    first: Option<Row>,
    last_xy: (f64, f64),
    distance: f64,
    heading: f64,
    /// Distance, heading change and time at the row after the last moving one (the candidate
    /// standstill); `None` while the last row seen moves.
    still: Option<(f64, f64, f64)>,
    last_moving: bool,
    peak_slip: f64,
    locked_s: [f64; 4],
    longest_lock: f64,
}

impl StopTally {
    /// Rows come every `dt`, s.
    pub fn new(v: VehicleParams, from_t_s: f64, decel_mps2: f64, dt: f64) -> Self {
        Self {
            v,
            from_t_s,
            decel_mps2,
            dt,
            first: None,
            last_xy: (0.0, 0.0),
            distance: 0.0,
            heading: 0.0,
            still: None,
            last_moving: false,
            peak_slip: 0.0,
            locked_s: [0.0; 4],
            longest_lock: 0.0,
        }
    }

    pub fn push(&mut self, r: &Row) {
        if r.t < self.from_t_s - 1e-9 {
            return;
        }
        let first = match self.first {
            None => {
                self.first = Some(*r);
                self.still = Some((0.0, 0.0, r.t));
                *r
            }
            Some(first) => {
                self.distance += (r.truth.x - self.last_xy.0).hypot(r.truth.y - self.last_xy.1);
                first
            }
        };
        self.last_xy = (r.truth.x, r.truth.y);
        self.heading = self
            .heading
            .max(wrap_angle((r.truth.theta - first.truth.theta) as f32).abs() as f64);
        if self.last_moving {
            self.still = Some((self.distance, self.heading, r.t));
        }
        self.last_moving =
            r.truth.vx.hypot(r.truth.vy) >= STANDSTILL_MPS || r.truth.w.abs() >= STANDSTILL_RADPS;
        if self.last_moving {
            self.still = None;
        }
        let slips = wheel_slips(&self.v, r);
        for (k, (omega, v_c)) in r
            .truth
            .omega
            .iter()
            .zip(contact_speeds(&self.v, r))
            .enumerate()
        {
            self.peak_slip = self.peak_slip.max(slips[k].abs());
            let locked = omega.abs() < LOCKED_RADPS && v_c.abs() > SLIDING_MPS;
            self.locked_s[k] = if locked {
                self.locked_s[k] + self.dt
            } else {
                0.0
            };
            self.longest_lock = self.longest_lock.max(self.locked_s[k]);
        }
    }

    /// The report, `None` when no row came from `from_t_s` on.
    pub fn finish(self) -> Option<StopReport> {
        let first = self.first?;
        let (distance_m, max_heading_change_rad, still_t) = match self.still {
            Some((d, h, t)) => (d, h, Some(t)),
            None => (self.distance, self.heading, None),
        };
        let speed_mps = first.truth.vx.hypot(first.truth.vy);
        Some(StopReport {
            from_t_s: first.t,
            speed_mps,
            time_to_standstill_s: still_t.map(|t| t - first.t),
            distance_m,
            floor_m: speed_mps * speed_mps / (2.0 * self.decel_mps2),
            max_heading_change_rad,
            peak_wheel_slip_mps: self.peak_slip,
            longest_wheel_lock_s: self.longest_lock,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::plant::PlantState;

    fn row(t: f64, x: f64, vx: f64, theta: f64, omega: f64) -> Row {
        let truth = PlantState {
            x,
            vx,
            theta,
            omega: [omega; 4],
            ..Default::default()
        };
        Row::of(t, &truth, &Default::default(), [0.0; 4], [0.0; 4])
    }

    #[test]
    fn a_constant_deceleration_gives_its_time_distance_and_floor() {
        // 0.5 m/s braked at 2 m/s^2: 0.25 s and 0.0625 m, wheels rolling (v = r omega).
        let v = VehicleParams::PAPER;
        let dt = 1e-3;
        let rows: Vec<Row> = (0..1000)
            .map(|k| {
                let t = k as f64 * dt;
                let tb = (t - 0.1).clamp(0.0, 0.25);
                let vx = 0.5 - 2.0 * tb;
                let x = 0.5 * t.min(0.1) + 0.5 * tb - tb * tb;
                row(t, x, vx, 0.0, vx / v.r as f64)
            })
            .collect();
        let s = stop_report(&v, &rows, 0.1, 2.0).unwrap();
        assert!((s.speed_mps - 0.5).abs() < 1e-9);
        let t = s.time_to_standstill_s.unwrap();
        // Standstill once under 1 cm/s: 5 ms before the end of the ramp.
        assert!((t - 0.245).abs() < 2e-3, "{t}");
        assert!((s.distance_m - 0.0625).abs() < 1e-3, "{}", s.distance_m);
        assert!((s.floor_m - 0.0625).abs() < 1e-12);
        assert!(s.peak_wheel_slip_mps < 1e-9 && s.longest_wheel_lock_s == 0.0);
        assert_eq!(s.max_heading_change_rad, 0.0);
    }

    #[test]
    fn locked_wheels_a_turn_and_a_robot_still_moving_are_seen() {
        let v = VehicleParams::PAPER;
        // Sliding at 0.3 m/s with the wheels locked for 200 periods (0.2 s) while turning.
        let rows: Vec<Row> = (0..200)
            .map(|k| row(k as f64 * 1e-3, k as f64 * 3e-4, 0.3, k as f64 * 5e-4, 0.0))
            .collect();
        let s = stop_report(&v, &rows, 0.0, 2.0).unwrap();
        assert_eq!(s.time_to_standstill_s, None);
        assert!((s.peak_wheel_slip_mps - 0.3).abs() < 1e-9);
        assert!((s.longest_wheel_lock_s - 0.2).abs() < 1e-6);
        assert!((s.max_heading_change_rad - 0.0995).abs() < 1e-6);
        assert!(stop_report(&v, &rows, 1.0, 2.0).is_none());
    }
}
