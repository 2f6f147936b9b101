//! The controller's measurement from what the bus brings: the pose sensor's pose (100 Hz) and
//! yaw rate, and the drives' wheel speeds (every cycle). Between poses the pose is dead
//! reckoned with the yaw rate and the mean wheel speed.

use can_protocol::{Pose, YawRate};
use controller_core::math::wrap_angle;
use controller_core::RobotState;

/// The estimate of the COM pose and body velocities.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Estimator {
    state: RobotState,
    has_pose: bool,
}

impl Estimator {
    /// A new pose from the sensor. The heading is kept continuous (the sensor's is in
    /// [-pi, pi]) by taking the measured heading nearest the current estimate.
    pub fn on_pose(&mut self, pose: &Pose) {
        let s = &mut self.state;
        s.theta = if self.has_pose {
            s.theta + wrap_angle(pose.theta_rad - s.theta)
        } else {
            pose.theta_rad
        };
        s.x = pose.x_m;
        s.y = pose.y_m;
        self.has_pose = true;
    }

    pub fn on_yaw_rate(&mut self, yaw: &YawRate) {
        self.state.w = yaw.w_radps;
    }

    /// Wheel speeds [fl, rl, fr, rr], rad/s: v_x is the mean wheel rim speed (the two sides
    /// move at v_x -+ c w, so their mean is v_x without slip).
    pub fn on_wheel_speeds(&mut self, omega: [f32; 4], wheel_radius_m: f32) {
        self.state.v_x = wheel_radius_m * omega.iter().sum::<f32>() / 4.0;
    }

    /// Dead reckoning over one control period dt, s (Eq. 3: X-dot = v_x cos(theta) - v_y
    /// sin(theta), with v_y = 0 for the estimate).
    pub fn predict(&mut self, dt: f32) {
        let s = &mut self.state;
        let (sin, cos) = controller_core::math::sin_cos(s.theta);
        s.x += s.v_x * cos * dt;
        s.y += s.v_x * sin * dt;
        s.theta += s.w * dt;
    }

    /// The current estimate, once a pose has arrived.
    pub fn state(&self) -> Option<RobotState> {
        self.has_pose.then_some(self.state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::PI;

    #[test]
    fn heading_stays_continuous_across_the_sensor_wrap() {
        let mut e = Estimator::default();
        e.on_pose(&Pose {
            x_m: 1.0,
            y_m: 2.0,
            theta_rad: 3.1,
        });
        e.on_pose(&Pose {
            x_m: 1.0,
            y_m: 2.0,
            theta_rad: -3.1,
        });
        let theta = e.state().unwrap().theta;
        assert!((theta - (2.0 * PI - 3.1)).abs() < 1e-5, "{theta}");
    }

    #[test]
    fn dead_reckoning_follows_a_straight_run() {
        let mut e = Estimator::default();
        e.on_pose(&Pose {
            x_m: 0.0,
            y_m: 0.0,
            theta_rad: PI / 2.0,
        });
        e.on_wheel_speeds([2.5; 4], 0.2);
        for _ in 0..100 {
            e.predict(1e-3);
        }
        let s = e.state().unwrap();
        assert!(s.x.abs() < 1e-6 && (s.y - 0.05).abs() < 1e-6, "{s:?}");
    }
}
