//! How the robot stopped, from the plant's true motion in the log: from the first fault (or
//! emergency stop seen on the bus) to standstill. Nothing here trusts what the controller
//! reports.

use crate::sim::Row;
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
    v.wheel_positions().map(|[_, y]| r.vx - r.w * y as f64)
}

/// Each wheel's longitudinal slip r omega - v_contact of the true motion [fl, rl, fr, rr], m/s.
pub(crate) fn wheel_slips(v: &VehicleParams, r: &Row) -> [f64; 4] {
    let v_c = contact_speeds(v, r);
    [0, 1, 2, 3].map(|k| v.r as f64 * r.omega[k] - v_c[k])
}

/// The stop from tracking time `from_t_s` on; `decel_mps2` is the braking deceleration the
/// floor is computed with. `None` when the log has no row from then on.
pub fn stop_report(
    v: &VehicleParams,
    rows: &[Row],
    from_t_s: f64,
    decel_mps2: f64,
) -> Option<StopReport> {
    let start = rows.iter().position(|r| r.t >= from_t_s - 1e-9)?;
    let after = rows.get(start..)?;
    let first = after.first()?;
    let moving = |r: &Row| r.vx.hypot(r.vy) >= STANDSTILL_MPS || r.w.abs() >= STANDSTILL_RADPS;
    // Standstill from the row after the last moving one.
    let still_from = match after.iter().rposition(moving) {
        None => Some(0),
        Some(i) if i + 1 < after.len() => Some(i + 1),
        Some(_) => None,
    };
    let stopping = &after[..=still_from.unwrap_or(after.len() - 1)];
    let distance_m = stopping
        .windows(2)
        .map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y))
        .sum();
    let max_heading_change_rad = stopping
        .iter()
        .map(|r| wrap_angle((r.theta - first.theta) as f32).abs() as f64)
        .fold(0.0, f64::max);
    let mut peak_wheel_slip_mps = 0.0f64;
    let (mut locked_s, mut longest_wheel_lock_s) = ([0.0f64; 4], 0.0f64);
    let dt = after.get(1).map_or(0.0, |r| r.t - first.t);
    for r in after {
        let slips = wheel_slips(v, r);
        for (k, (omega, v_c)) in r.omega.iter().zip(contact_speeds(v, r)).enumerate() {
            peak_wheel_slip_mps = peak_wheel_slip_mps.max(slips[k].abs());
            let locked = omega.abs() < LOCKED_RADPS && v_c.abs() > SLIDING_MPS;
            locked_s[k] = if locked { locked_s[k] + dt } else { 0.0 };
            longest_wheel_lock_s = longest_wheel_lock_s.max(locked_s[k]);
        }
    }
    let speed_mps = first.vx.hypot(first.vy);
    Some(StopReport {
        from_t_s: first.t,
        speed_mps,
        time_to_standstill_s: still_from.and_then(|i| after.get(i)).map(|r| r.t - first.t),
        distance_m,
        floor_m: speed_mps * speed_mps / (2.0 * decel_mps2),
        max_heading_change_rad,
        peak_wheel_slip_mps,
        longest_wheel_lock_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t: f64, x: f64, vx: f64, theta: f64, omega: f64) -> Row {
        Row {
            t,
            x,
            vx,
            theta,
            omega: [omega; 4],
            ..Default::default()
        }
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
