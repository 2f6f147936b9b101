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
}

impl DriveParams {
    /// A 150 N m wheel drive with a 1 ms current loop, 0.01 N m resolution and a 14-bit
    /// encoder at the wheel.
    pub const DEFAULT: Self = Self {
        tau_max_nm: controller_core::presets::TAU_MAX_NM as f64,
        time_constant_s: 1e-3,
        torque_step_nm: 0.01,
        encoder_counts_per_rev: 16384,
    };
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

    /// Advances the torque response by `h` seconds (exact for a held set point).
    pub fn advance(&mut self, p: &DriveParams, h: f64) {
        let k = 1.0 - (-h / p.time_constant_s).exp();
        self.applied_nm += k * (self.setpoint_nm - self.applied_nm);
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
    fn command_is_limited_and_quantised_and_the_response_lags() {
        let p = DriveParams::DEFAULT;
        let mut d = Drive::default();
        d.command(&p, 1000.0);
        assert_eq!(d.setpoint_nm, 150.0);
        d.command(&p, 12.3456);
        assert!((d.setpoint_nm - 12.35).abs() < 1e-9);
        d.advance(&p, 1e-3);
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
