//! One torque servo drive per wheel: torque limit, quantisation, first-order torque response,
//! and a quantised encoder for its feedback.

use std::f64::consts::PI;

/// Drive and encoder parameters.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveParams {
    /// Largest torque the drive delivers, N m (a larger command is delivered at this value).
    pub tau_max_nm: f64,
    /// Time constant of the torque response, s.
    pub time_constant_s: f64,
    /// Torque command resolution, N m.
    pub torque_step_nm: f64,
    /// Encoder counts per wheel revolution.
    pub encoder_counts_per_rev: u32,
    /// The motor's no-load speed at the wheel, rad/s: driving torque falls linearly from
    /// `tau_max_nm` at standstill to zero here (the back-EMF reaches the supply voltage);
    /// braking torque is not limited by speed.
    pub no_load_speed_radps: f64,
    /// Quick-stop ramp of the drive's own fault reaction (its command watchdog fired): the
    /// wheel speed set-point falls at this rate to zero, rad/s^2.
    pub quick_stop_decel_radps2: f64,
    /// Speed-loop gain of the quick stop, N m per rad/s.
    pub quick_stop_gain_nm_per_radps: f64,
    /// Largest quick-stop torque, N m.
    pub quick_stop_torque_nm: f64,
    /// After an emergency-stop frame the drive follows the controller's (braking) commands for
    /// at most this long, then cuts its torque (SS1-t), s.
    pub estop_sto_delay_s: f64,
}

impl DriveParams {
    /// A 150 N m wheel drive with a 1 ms current loop, 0.01 N m resolution and a 14-bit
    /// encoder at the wheel.
    /// The motor: a 48 V brushless gear motor with 150 N m at the wheel at stall and a no-load
    /// speed of 30 rad/s (286 rpm, 6 m/s at the 0.2 m wheel; 1.1 kW at half speed), so that the
    /// 1 m/s paths keep over 75 % of the torque. The quick stop at 10 rad/s^2 (2 m/s^2 at the
    /// 0.2 m wheel, as the controller brakes)
    /// with 20 N m per rad/s up to 50 N m; the emergency stop's torque-off 4 s after the
    /// frame (the controller brakes for at most 3 s).
    pub const DEFAULT: Self = Self {
        tau_max_nm: controller_core::presets::TAU_MAX_NM as f64,
        time_constant_s: 1e-3,
        torque_step_nm: 0.01,
        encoder_counts_per_rev: 16384,
        no_load_speed_radps: 30.0,
        quick_stop_decel_radps2: 10.0,
        quick_stop_gain_nm_per_radps: 20.0,
        quick_stop_torque_nm: 50.0,
        estop_sto_delay_s: 4.0,
    };
}

/// A wheel slower than this is still, rad/s.
pub const STILL_RADPS: f64 = 0.05;

/// The quick stop's speed loop and standstill work on the encoder speed low-passed over this
/// time, s: one period's encoder speed is quantised to one count (0.38 rad/s at 1 kHz with
/// 14 bits), and a wheel at rest on a count's edge reads a count now and then.
pub const SPEED_FILTER_S: f64 = 0.02;

/// A quick stop still counts this long as standstill before the drive holds zero torque, s.
pub const STILL_S: f64 = 0.05;

/// The fault reaction of a drive whose commands stopped (what a real servo drive calls its
/// quick-stop ramp): its own speed loop brings the wheel down a ramp to standstill, then the
/// drive holds zero torque.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuickStop {
    /// Speed set-point, rad/s.
    pub omega_ref_radps: f64,
    /// The encoder speed low-passed over `SPEED_FILTER_S`, rad/s.
    filtered_radps: f64,
    /// Time the wheel has been still with the set-point at zero, s.
    still_s: f64,
}

impl QuickStop {
    pub fn start(speed_radps: f64) -> Self {
        Self {
            omega_ref_radps: speed_radps,
            filtered_radps: speed_radps,
            still_s: 0.0,
        }
    }

    /// The torque for the next `dt` seconds at wheel speed `speed`; `None` once at standstill.
    pub fn torque(&mut self, p: &DriveParams, speed: f64, dt: f64) -> Option<f64> {
        let step = p.quick_stop_decel_radps2 * dt;
        let w = self.omega_ref_radps;
        self.omega_ref_radps = if w.abs() <= step {
            0.0
        } else {
            w - step * w.signum()
        };
        self.filtered_radps += (dt / SPEED_FILTER_S).min(1.0) * (speed - self.filtered_radps);
        let speed = self.filtered_radps;
        if self.omega_ref_radps == 0.0 && speed.abs() < STILL_RADPS {
            self.still_s += dt;
        } else {
            self.still_s = 0.0;
        }
        let tau = p.quick_stop_gain_nm_per_radps * (self.omega_ref_radps - speed);
        (self.still_s < STILL_S).then(|| tau.clamp(-p.quick_stop_torque_nm, p.quick_stop_torque_nm))
    }
}

/// State of one drive: the torque it applies now.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Drive {
    /// The torque set point after limit and quantisation, N m.
    pub setpoint_nm: f64,
    /// The torque acting on the wheel, N m.
    pub applied_nm: f64,
}

impl Drive {
    /// Takes a new command (N m).
    pub fn command(&mut self, p: &DriveParams, tau_nm: f64) {
        let limited = tau_nm.clamp(-p.tau_max_nm, p.tau_max_nm);
        self.setpoint_nm = (limited / p.torque_step_nm).round() * p.torque_step_nm;
    }

    /// The torque `t` seconds on from `applied_nm` (exact for the held set point), given as
    /// `decay` = e^(-t / time_constant_s), at wheel speed `omega` (rad/s): the torque-speed
    /// curve caps a driving torque at tau_max (1 - |omega| / omega_0). What the plant's
    /// integrator takes at each of its stages.
    pub fn applied_after(&self, p: &DriveParams, decay: f64, omega: f64) -> f64 {
        let tau = self.setpoint_nm + decay * (self.applied_nm - self.setpoint_nm);
        if tau * omega > 0.0 {
            let cap = p.tau_max_nm * (1.0 - omega.abs() / p.no_load_speed_radps).max(0.0);
            tau.clamp(-cap, cap)
        } else {
            tau
        }
    }

    /// Advances the torque response by a step whose `decay` is e^(-h / time_constant_s), to
    /// wheel speed `omega` (rad/s).
    pub fn advance(&mut self, p: &DriveParams, decay: f64, omega: f64) {
        self.applied_nm = self.applied_after(p, decay, omega);
    }
}

/// The encoder reading of a wheel angle `phi` (rad): whole counts.
pub fn encoder_counts(p: &DriveParams, phi: f64) -> i64 {
    (phi / (2.0 * PI) * p.encoder_counts_per_rev as f64).floor() as i64
}

/// Wheel speed from two encoder readings `period_s` apart, rad/s.
pub fn encoder_speed(p: &DriveParams, counts_now: i64, counts_before: i64, period_s: f64) -> f64 {
    (counts_now - counts_before) as f64 * 2.0 * PI / p.encoder_counts_per_rev as f64 / period_s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn driving_torque_falls_to_zero_at_the_no_load_speed_and_braking_does_not() {
        let p = DriveParams::DEFAULT;
        let w0 = p.no_load_speed_radps;
        let settled = |tau: f64, omega: f64| {
            let mut d = Drive::default();
            d.command(&p, tau);
            // 20 time constants: the set point is reached to 2e-9.
            for _ in 0..200 {
                d.advance(&p, (-0.1f64).exp(), omega);
            }
            d.applied_nm
        };
        assert!((settled(150.0, w0 / 2.0) - 75.0).abs() < 1e-6);
        assert!((settled(-150.0, -w0 / 2.0) + 75.0).abs() < 1e-6);
        assert_eq!(settled(100.0, w0 * 1.2), 0.0);
        assert!(
            (settled(-150.0, w0 * 0.9) + 150.0).abs() < 1e-3,
            "braking at speed"
        );
        assert!(
            (settled(40.0, 5.0) - 40.0).abs() < 1e-3,
            "under the curve: as commanded"
        );
    }

    #[test]
    fn command_is_limited_and_quantised_and_the_response_lags() {
        let p = DriveParams::DEFAULT;
        let mut d = Drive::default();
        d.command(&p, 1000.0);
        assert_eq!(d.setpoint_nm, 150.0);
        d.command(&p, 12.3456);
        assert!((d.setpoint_nm - 12.35).abs() < 1e-9);
        d.advance(&p, (-1.0f64).exp(), 0.0);
        assert!(
            (d.applied_nm - 12.35 * (1.0 - (-1.0f64).exp())).abs() < 1e-9,
            "one time constant"
        );
    }

    #[test]
    fn encoder_resolves_one_count() {
        let p = DriveParams::DEFAULT;
        let count = 2.0 * PI / 16384.0;
        assert_eq!(encoder_counts(&p, 10.5 * count), 10);
        assert!((encoder_speed(&p, 12, 10, 1e-3) - 2.0 * count / 1e-3).abs() < 1e-9);
    }
}
