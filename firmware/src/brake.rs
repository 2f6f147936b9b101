//! Controlled braking to standstill (stop category 1, SS1 in IEC 61800-5-2): the wheels follow
//! one common speed ramp down to zero, then torque goes off. It needs only the drives' wheel
//! speeds, no pose, so it also works after a pose dropout.
//!
//! - **Deceleration** is the ramp's slope, `decel_mps2` at the wheel surface, set inside the
//!   tyres' grip (2 m/s^2 by default: 0.2 g, against 0.9 g of nominal grip and 0.45 g on half
//!   friction), so the wheels roll and do not lock: each wheel is held on the ramp by its own
//!   speed loop, and the ramp never asks for more than the tyres carry.
//! - **Straight stop:** the ramp is common to all four wheels, so left and right end up at the
//!   same speed and the yaw rate goes to zero while the robot slows down.
//! - **A lost drive** (no feedback, or a speed flagged as beyond its range) gets the torque of
//!   its side partner (FL with RL, FR with
//!   RR), computed from the partner's speed: a silent drive that still listens brakes with its
//!   side, and one that does not leaves its partner's speed loop to take the whole side's share.
//!   With both drives of one side lost, braking would spin the robot: it is impossible, and the
//!   caller stops with torque off at once (category 0).
//! - **Speeds** are the drives' encoder speeds low-passed over `SPEED_FILTER_S`: at low speed
//!   an encoder speed from one period is mostly 0 or one count (0.38 rad/s with a 14-bit
//!   encoder at 1 kHz), which would leave the last centimetres to a loop that sees nothing,
//!   and a wheel at rest on a count's edge would look as if it moved. The filter's lag
//!   (0.2 rad/s on the ramp) errs on the side of braking harder.
//! - **Standstill** is every known wheel speed under `standstill_radps` for `standstill_s`
//!   with the ramp at zero.

use controller_core::math::sat;
use controller_core::VehicleParams;

/// How the node stops for one cause (IEC 60204-1 stop categories).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopCategory {
    /// Torque off at once (STO): the drives cannot be trusted, or the robot is not moving.
    Cat0,
    /// Controlled braking to standstill while the drives work, then torque off (SS1).
    Cat1,
}

/// The stop category of each cause. A category-1 cause still stops with torque off at once
/// when braking is impossible (no drive answers on one side).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StopCategories {
    /// The host asked to stop.
    pub requested: StopCategory,
    /// A frame on ID 0x000 from any node.
    pub emergency_stop: StopCategory,
    /// A drive's feedback is late (the other drives still answer).
    pub feedback_timeout: StopCategory,
    /// The pose is late: braking needs no pose.
    pub pose_timeout: StopCategory,
    /// A node's 10 Hz heartbeat is late.
    pub heartbeat_timeout: StopCategory,
    /// Enabling took too long: the robot has not moved.
    pub enable_timeout: StopCategory,
    /// A drive reports a fault: it has cut its own torque, the others brake.
    pub drive_fault: StopCategory,
    /// A drive's speed is flagged as beyond its range: it is braked as a lost drive.
    pub measurement_out_of_range: StopCategory,
    /// The controller rejected its measurement or produced no torque.
    pub controller_error: StopCategory,
}

impl StopCategories {
    /// Braking wherever the drives still answer; torque off only where nothing moves.
    pub const DEFAULT: Self = Self {
        requested: StopCategory::Cat1,
        emergency_stop: StopCategory::Cat1,
        feedback_timeout: StopCategory::Cat1,
        pose_timeout: StopCategory::Cat1,
        heartbeat_timeout: StopCategory::Cat1,
        enable_timeout: StopCategory::Cat0,
        drive_fault: StopCategory::Cat1,
        measurement_out_of_range: StopCategory::Cat1,
        controller_error: StopCategory::Cat1,
    };
}

/// Braking settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BrakeConfig {
    /// Deceleration of the common wheel-speed ramp at the wheel surface, m/s^2.
    pub decel_mps2: f32,
    /// Speed-loop gain of each wheel, N m per rad/s.
    pub gain_nm_per_radps: f32,
    /// Largest braking torque per wheel, N m.
    pub torque_nm: f32,
    /// A wheel slower than this is still, rad/s.
    pub standstill_radps: f32,
    /// Every wheel still for this long is standstill, s.
    pub standstill_s: f32,
}

impl BrakeConfig {
    /// 2 m/s^2, 20 N m per rad/s, 50 N m; still below 0.05 rad/s (1 cm/s) for 50 ms.
    pub const DEFAULT: Self = Self {
        decel_mps2: 2.0,
        gain_nm_per_radps: 20.0,
        torque_nm: 50.0,
        standstill_radps: 0.05,
        standstill_s: 0.05,
    };
}

/// Time constant of the low-pass on the wheel speeds, s.
pub const SPEED_FILTER_S: f32 = 0.02;

/// The braking in progress: the ramp's wheel speed and how long the wheels have been still.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Brake {
    /// The common wheel-speed set-point, rad/s.
    omega_ref_radps: f32,
    /// The wheel speeds low-passed over `SPEED_FILTER_S`, rad/s.
    filtered_radps: [f32; 4],
    /// Consecutive periods with every known wheel still.
    still_periods: u32,
}

/// Each wheel's speed for braking: its own when its drive answers, else its side partner's
/// (FL-RL, FR-RR). `None` when a whole side is lost.
pub fn brake_speeds(known: [Option<f32>; 4]) -> Option<[f32; 4]> {
    let [fl, rl, fr, rr] = known;
    let (left_f, left_r) = (fl.or(rl)?, rl.or(fl)?);
    let (right_f, right_r) = (fr.or(rr)?, rr.or(fr)?);
    Some([left_f, left_r, right_f, right_r])
}

impl Brake {
    /// Starts the ramp at the wheels' mean speed.
    pub fn start(speeds: [f32; 4]) -> Self {
        Self {
            omega_ref_radps: speeds.iter().sum::<f32>() / 4.0,
            filtered_radps: speeds,
            still_periods: 0,
        }
    }

    /// This period's torques, from each wheel's speed (see `brake_speeds`); the ramp moves on
    /// by one period `dt`, s.
    pub fn torques(
        &mut self,
        c: &BrakeConfig,
        v: &VehicleParams,
        speeds: [f32; 4],
        dt: f32,
    ) -> [f32; 4] {
        // The ramp's slope at the wheel, rad/s^2, and the torque that gives it to one wheel
        // carrying a quarter of the body: (I_w + m r^2 / 4) alpha.
        let alpha = c.decel_mps2 / v.r;
        let step = alpha * dt;
        let w = self.omega_ref_radps;
        let moving = if w > step {
            1.0
        } else if w < -step {
            -1.0
        } else {
            0.0
        };
        // The last step lands on zero.
        self.omega_ref_radps = if moving == 0.0 {
            0.0
        } else {
            w - moving * step
        };
        let feed_forward = -moving * (v.i_w + v.m * v.r * v.r / 4.0) * alpha;
        let k = sat(dt / SPEED_FILTER_S, 1.0);
        for (f, s) in self.filtered_radps.iter_mut().zip(speeds) {
            *f += k * (s - *f);
        }
        let speeds = self.filtered_radps;
        let still = speeds.iter().all(|s| s.abs() < c.standstill_radps);
        self.still_periods = if still && moving == 0.0 {
            self.still_periods.saturating_add(1)
        } else {
            0
        };
        let w_ref = self.omega_ref_radps;
        speeds.map(|s| {
            sat(
                feed_forward + c.gain_nm_per_radps * (w_ref - s),
                c.torque_nm,
            )
        })
    }

    /// The wheels have been still for `standstill_s`.
    pub fn at_standstill(&self, c: &BrakeConfig, dt: f32) -> bool {
        self.still_periods as f32 * dt >= c.standstill_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const V: VehicleParams = VehicleParams::PAPER;
    const C: BrakeConfig = BrakeConfig::DEFAULT;

    #[test]
    fn a_lost_drive_takes_its_side_partners_speed_and_a_lost_side_cannot_brake() {
        assert_eq!(
            brake_speeds([Some(1.0), Some(2.0), None, Some(4.0)]),
            Some([1.0, 2.0, 4.0, 4.0])
        );
        assert_eq!(
            brake_speeds([None, Some(2.0), Some(3.0), Some(4.0)]),
            Some([2.0, 2.0, 3.0, 4.0])
        );
        assert_eq!(brake_speeds([Some(1.0), Some(2.0), None, None]), None);
        assert_eq!(brake_speeds([None; 4]), None);
    }

    #[test]
    fn the_ramp_falls_at_the_deceleration_and_faster_wheels_brake_harder() {
        // 0.5 m/s is 2.5 rad/s at r = 0.2 m; at 2 m/s^2 the ramp takes 0.25 s to zero.
        let mut b = Brake::start([2.5; 4]);
        let dt = 1e-3;
        let tau = b.torques(&C, &V, [2.4, 2.4, 2.6, 2.6], dt);
        // Feed-forward (0.1 + 150 * 0.04 / 4) * 10 = 16 N m against the motion, plus the loop
        // on the filtered speed: 2.5 + (1 ms / 20 ms) (2.4 - 2.5).
        let filtered = 2.5 + 0.05 * (2.4 - 2.5);
        assert!(
            (tau[0] - (-16.0 + 20.0 * (2.49 - filtered))).abs() < 1e-3,
            "{tau:?}"
        );
        assert!(
            tau[2] < tau[0],
            "the faster (right) wheels brake harder: {tau:?}"
        );
        let mut periods = 1;
        while b.omega_ref_radps > 0.0 {
            b.torques(&C, &V, [0.0; 4], dt);
            periods += 1;
        }
        assert!((249..=251).contains(&periods), "{periods} periods to zero");
    }

    #[test]
    fn standstill_needs_every_wheel_still_for_its_time_and_the_ramp_at_zero() {
        let dt = 1e-3;
        let mut b = Brake::start([0.0; 4]);
        for _ in 0..49 {
            b.torques(&C, &V, [0.0, 0.01, -0.01, 0.0], dt);
            assert!(!b.at_standstill(&C, dt));
        }
        // A single encoder count (0.38 rad/s for one period) is not motion...
        b.torques(&C, &V, [0.0, 0.38, 0.0, 0.0], dt);
        assert!(b.at_standstill(&C, dt));
        // ...a wheel turning at 0.2 rad/s for 10 ms is, and the time starts again.
        let mut b = Brake::start([0.0; 4]);
        for _ in 0..10 {
            b.torques(&C, &V, [0.0, 0.2, 0.0, 0.0], dt);
        }
        assert_eq!(b.still_periods, 0);
        let mut periods = 0;
        while !b.at_standstill(&C, dt) {
            b.torques(&C, &V, [0.0; 4], dt);
            periods += 1;
        }
        // The filtered speed falls from about 0.08 under 0.05 rad/s, then 50 periods.
        assert!((55..=70).contains(&periods), "{periods}");
        // Torque stays within the limit whatever the speeds.
        let tau = Brake::start([100.0; 4]).torques(&C, &V, [100.0, -100.0, 0.0, 50.0], dt);
        assert!(tau.iter().all(|t| t.abs() <= C.torque_nm), "{tau:?}");
    }
}
