//! The numbers that say how well a run tracked (summary.json, the results table).

use crate::scenario::Scenario;
use crate::sim::Row;
use crate::stopping::wheel_slips;
use controller_core::math::wrap_angle;
use controller_core::velocity::low_pass;
use serde::{Deserialize, Serialize};

/// Position error under which a run counts as settled, m.
pub const SETTLED_M: f64 = 0.05;

/// Time constant of the low-pass whose residual defines the chattering index, s.
pub const CHATTER_TAU_S: f32 = 0.05;

/// Summary of one run. "Steady" means the last 25 % of the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub preset: String,
    pub controller: String,
    pub perturbation: f64,
    pub plant: String,
    pub duration_s: f64,
    pub control_rate_hz: f64,
    /// RMS of the true COG position error |q_cd - q_c| over the steady window, m.
    pub steady_rms_pos_err_m: f64,
    /// RMS of the wrapped heading error theta_d - theta over the steady window, rad.
    pub steady_rms_heading_err_rad: f64,
    pub max_pos_err_m: f64,
    pub final_pos_err_m: f64,
    /// Time after which the position error stays under 5 cm, s; null if it never does.
    pub settling_time_s: Option<f64>,
    pub max_abs_wheel_torque_nm: f64,
    /// RMS over the steady window, averaged over both sides, of the applied side force minus
    /// its 50 ms low-pass: the side-force content above about 3 Hz, N. The applied side force
    /// is what the wheel torques exert, (tau_front + tau_rear) / r per side, wheel-inertia
    /// term included.
    pub chattering_index: f64,
    /// Share of control ticks with an applied side force at the force saturation or a wheel
    /// torque at the drive limit.
    pub frac_time_saturated: f64,
    /// Mean lateral speed of the true COG (v_y - d w) over the steady window, m/s: zero when
    /// the plant obeys the paper's ICR constraint.
    pub steady_mean_cog_lateral_speed_mps: f64,
    /// Standard deviation of w - w_d over the steady window, rad/s: the yaw ripple.
    pub steady_yaw_ripple_radps: f64,
    /// The crab-angle floor, rad: RMS over the steady window of the 1 s moving average of the
    /// true COG's drift angle atan2(v_y - d w, v_x). Where the COG slides sideways the heading
    /// must differ from the path's tangent by that angle, whatever the controller does; the
    /// average keeps the curvature-driven part and drops the wobble.
    pub steady_crab_floor_rad: f64,
    /// Largest longitudinal wheel slip |r omega - (v_x - w y)| of the true motion over the
    /// run, any wheel, m/s.
    pub max_wheel_slip_mps: f64,
    /// Control ticks whose step returned an error (zero torque).
    pub step_errors: u64,
}

/// Window of the moving average in the crab-angle floor, s.
pub const CRAB_AVERAGE_S: f64 = 1.0;

fn std_dev(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt()
}

/// RMS over `rows[from..]` of the trailing moving average (over `window` rows) of `x`.
fn rms_of_moving_average(x: &[f64], from: usize, window: usize) -> f64 {
    let window = window.max(1);
    let mut sum = 0.0;
    let mut avg = Vec::with_capacity(x.len().saturating_sub(from));
    for (k, v) in x.iter().enumerate() {
        sum += v;
        if k >= window {
            sum -= x[k - window];
        }
        if k >= from {
            avg.push(sum / (k + 1).min(window) as f64);
        }
    }
    rms(avg.into_iter())
}

fn rms(xs: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    if n == 0 {
        0.0
    } else {
        (sum / n as f64).sqrt()
    }
}

pub fn summarize(sc: &Scenario, rows: &[Row]) -> Summary {
    let force_limit_n = sc.shaping.force.limit;
    let d = sc.vehicle.d as f64;
    let steady = &rows[rows.len() * 3 / 4..];
    let pos: Vec<f64> = rows.iter().map(|r| r.pos_err(d)).collect();
    let last_unsettled = pos.iter().rposition(|e| *e >= SETTLED_M);
    let settling_time_s = match last_unsettled {
        None => Some(0.0),
        Some(i) if i + 1 < rows.len() => Some(rows[i + 1].t),
        Some(_) => None,
    };
    let dt = (1.0 / sc.control_rate_hz) as f32;
    let wheel_r = sc.vehicle.r;
    let applied = |r: &Row| [r.tau[0] + r.tau[1], r.tau[2] + r.tau[3]].map(|t| t / wheel_r);
    let mut lp = [0.0f32; 2];
    let mut hp = Vec::with_capacity(rows.len());
    for r in rows {
        let f = applied(r);
        lp = [
            low_pass(lp[0], f[0], CHATTER_TAU_S, dt),
            low_pass(lp[1], f[1], CHATTER_TAU_S, dt),
        ];
        hp.push((((f[0] - lp[0]).powi(2) + (f[1] - lp[1]).powi(2)) / 2.0) as f64);
    }
    let tau_max = sc.drive.tau_max_nm as f32;
    let saturated = rows
        .iter()
        .filter(|r| {
            applied(r).iter().any(|f| f.abs() >= force_limit_n)
                || r.tau.iter().any(|t| t.abs() >= tau_max)
        })
        .count();
    let n_steady = steady.len().max(1) as f64;
    Summary {
        preset: sc.preset.clone(),
        controller: sc.controller.clone(),
        perturbation: sc.perturbation,
        plant: sc.plant.model.name().to_string(),
        duration_s: sc.duration_s,
        control_rate_hz: sc.control_rate_hz,
        steady_rms_pos_err_m: rms(pos[rows.len() * 3 / 4..].iter().copied()),
        steady_rms_heading_err_rad: rms(steady
            .iter()
            .map(|r| wrap_angle(r.theta_d - r.theta as f32) as f64)),
        max_pos_err_m: pos.iter().copied().fold(0.0, f64::max),
        final_pos_err_m: pos.last().copied().unwrap_or(0.0),
        settling_time_s,
        max_abs_wheel_torque_nm: rows
            .iter()
            .flat_map(|r| r.tau)
            .fold(0.0f64, |m, t| m.max(t.abs() as f64)),
        chattering_index: (hp[rows.len() * 3 / 4..].iter().sum::<f64>() / n_steady).sqrt(),
        frac_time_saturated: saturated as f64 / rows.len().max(1) as f64,
        steady_mean_cog_lateral_speed_mps: steady.iter().map(|r| r.vy - d * r.w).sum::<f64>()
            / n_steady,
        steady_yaw_ripple_radps: std_dev(
            &steady
                .iter()
                .map(|r| r.w - r.w_d as f64)
                .collect::<Vec<_>>(),
        ),
        steady_crab_floor_rad: rms_of_moving_average(
            &rows
                .iter()
                .map(|r| (r.vy - d * r.w).atan2(r.vx))
                .collect::<Vec<_>>(),
            rows.len() * 3 / 4,
            (CRAB_AVERAGE_S * sc.control_rate_hz).round() as usize,
        ),
        max_wheel_slip_mps: rows
            .iter()
            .flat_map(|r| wheel_slips(&sc.vehicle, r))
            .fold(0.0, |m, s| m.max(s.abs())),
        step_errors: rows.iter().filter(|r| !r.step_ok).count() as u64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_crab_floor_keeps_a_steady_drift_and_drops_a_wobble_of_the_window_period() {
        // 1 kHz, 10 s: a constant 0.05 rad drift plus a 0.2 rad wobble at 1 Hz.
        let x: Vec<f64> = (0..10_000)
            .map(|k| 0.05 + 0.2 * (2.0 * std::f64::consts::PI * k as f64 / 1000.0).sin())
            .collect();
        let floor = rms_of_moving_average(&x, 7_500, 1000);
        assert!((floor - 0.05).abs() < 1e-3, "{floor}");
        // without the average the wobble dominates
        assert!(rms(x[7_500..].iter().copied()) > 0.14);
    }

    #[test]
    fn std_dev_ignores_the_mean() {
        assert!((std_dev(&[1.0, 3.0, 1.0, 3.0]) - 1.0).abs() < 1e-12);
        assert_eq!(std_dev(&[]), 0.0);
    }
}
