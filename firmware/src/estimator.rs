//! The controller's measurement from what the bus brings: the pose sensor's pose (100 Hz) and
//! yaw rate, and the drives' wheel speeds (every cycle). Between poses the pose is dead
//! reckoned with the yaw rate, v_x and v_y. v_x comes from the wheels, and where they
//! disagree (a slip) is held within [`GROUND_SPEED_TOLERANCE_MPS`] of the speed the poses
//! show; v_y comes from the poses.

use can_protocol::{Pose, YawRate};
use controller_core::math::wrap_angle;
use controller_core::velocity::low_pass;
use controller_core::{RobotState, VehicleParams};

/// How far v_x from the wheels may be from the COM's forward speed between the last two
/// poses, m/s. A quarter of the traction control's 0.2 m/s slip threshold, so that it sees a
/// slip to within 0.05 m/s even when a whole side spins (the wheels' median then sits half-way
/// between the rolling and the spinning side: turning in place, 0.3 m/s too high, and with a
/// 0.1 m/s tolerance the true slip still reached 0.55 m/s); about the pose-derived speed's own
/// error in the simulator (0.25 mm pose resolution over 10 ms: 0.025 m/s, plus 0.03 m/s of
/// speed change within a pose period at the 2.9 m/s^2 command limit). A pose sensor with
/// sqrt(2) x position noise / pose period well over 0.05 m/s needs it raised.
pub const GROUND_SPEED_TOLERANCE_MPS: f32 = 0.05;

/// A speed between two poses past this is a jump of the pose, not the robot's speed, m/s: the
/// controller's own bound on v_x (`InputLimits::DEFAULT`).
pub const GROUND_SPEED_MAX_MPS: f32 = controller_core::InputLimits::DEFAULT.v_x_mps;

/// Spread of the four wheels' implied body speeds past which some wheel is taken to slip,
/// m/s: the traction control's slip threshold. Turning on the circle at p = 0.875 the axles'
/// longitudinal slips already differ by over 0.1 m/s, and a gate there let the poses' noise in
/// (chattering index 60 N against 44 N with 2 mm of pose noise).
pub const SLIP_SPREAD_MPS: f32 = 0.2;

/// Time constant of the low-pass on the lateral speed from the poses, s: the drift it measures
/// changes over seconds (the crab feedforward adapts at 0.5 1/s), the poses' noise at 100 Hz.
pub const LATERAL_TAU_S: f32 = 0.1;

/// The estimate of the COM pose and body velocities.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Estimator {
    state: RobotState,
    has_pose: bool,
    /// The last pose as measured, m.
    pose_xy: [f32; 2],
    /// The COM's forward speed between the last two poses, and its lateral speed low-passed
    /// over [`LATERAL_TAU_S`], m/s.
    ground_speed: Option<[f32; 2]>,
}

impl Estimator {
    /// A new pose from the sensor, `since_last_s` after the previous one. The heading is the
    /// sensor's, in [-pi, pi].
    pub fn on_pose(&mut self, pose: &Pose, since_last_s: Option<f32>) {
        if let (true, Some(dt)) = (self.has_pose, since_last_s.filter(|dt| *dt > 0.0)) {
            let (sin, cos) = controller_core::math::sin_cos(pose.theta_rad);
            let [dx, dy] = [pose.x_m - self.pose_xy[0], pose.y_m - self.pose_xy[1]];
            let g = [(dx * cos + dy * sin) / dt, (dy * cos - dx * sin) / dt];
            // A pose that jumped (a glitch, a relocalisation) gives no speed to go by.
            let plausible =
                g[0].abs() <= GROUND_SPEED_MAX_MPS && g[1].abs() <= GROUND_SPEED_MAX_MPS;
            let lateral = match self.ground_speed {
                Some([_, before]) => low_pass(before, g[1], LATERAL_TAU_S, dt),
                None => g[1],
            };
            self.ground_speed = plausible.then_some([g[0], lateral]);
        }
        self.pose_xy = [pose.x_m, pose.y_m];
        let s = &mut self.state;
        s.theta = pose.theta_rad;
        s.x = pose.x_m;
        s.y = pose.y_m;
        self.has_pose = true;
    }

    pub fn on_yaw_rate(&mut self, yaw: &YawRate) {
        self.state.w = yaw.w_radps;
    }

    /// Wheel speeds [fl, rl, fr, rr], rad/s. Each wheel, with the gyro's yaw rate, implies a
    /// body speed: r omega + w y (a side at y = +-c rolls at v_x -+ c w). v_x is the median of
    /// the four, so one wheel that spins or locks does not drag it along (their mean did).
    /// Where the four disagree by over [`SLIP_SPREAD_MPS`], some wheel slips, and v_x is also
    /// held within the tolerance of the poses' speed, so that a whole side spinning does not
    /// drag it either (turning in place, the median sat half the driven side's slip too high,
    /// and the traction control let that slip grow to 0.7 m/s). Rolling wheels agree, and
    /// then the poses' noise (0.28 m/s between two poses 10 ms apart with 2 mm of position
    /// noise) stays out of v_x.
    pub fn on_wheel_speeds(&mut self, omega: [f32; 4], v: &VehicleParams) {
        let cw = v.c * self.state.w;
        let [fl, rl, fr, rr] = omega.map(|o| v.r * o);
        let (wheels, spread) = median_and_spread([fl + cw, rl + cw, fr - cw, rr - cw]);
        (self.state.v_x, self.state.v_y) = match self.ground_speed {
            Some([g, lateral]) if spread > SLIP_SPREAD_MPS => (
                controller_core::math::sat(wheels - g, GROUND_SPEED_TOLERANCE_MPS) + g,
                lateral,
            ),
            Some([_, lateral]) => (wheels, lateral),
            // no drift known: the paper's ICR constraint (Eq. 4)
            None => (wheels, v.d * self.state.w),
        };
    }

    /// Dead reckoning over one control period dt, s (Eq. 3: X-dot = v_x cos(theta) - v_y
    /// sin(theta), Y-dot = v_x sin(theta) + v_y cos(theta)).
    pub fn predict(&mut self, dt: f32) {
        let s = &mut self.state;
        let (sin, cos) = controller_core::math::sin_cos(s.theta);
        s.x += (s.v_x * cos - s.v_y * sin) * dt;
        s.y += (s.v_x * sin + s.v_y * cos) * dt;
        // wrapped, not continuous: an f32 heading of 5,760 rad (8 h on the circle) steps in
        // 0.5 mrad, more than the 0.2 mrad a period turns
        s.theta = wrap_angle(s.theta + s.w * dt);
    }

    /// The current estimate, once a pose has arrived.
    pub fn state(&self) -> Option<RobotState> {
        self.has_pose.then_some(self.state)
    }
}

/// The median of four values (the mean of the middle two) and their spread (max - min), by
/// comparisons: no data-dependent loop.
fn median_and_spread(x: [f32; 4]) -> (f32, f32) {
    let sort2 = |a: f32, b: f32| if a <= b { (a, b) } else { (b, a) };
    let (a, b) = sort2(x[0], x[1]);
    let (c, d) = sort2(x[2], x[3]);
    // the extremes are min(a, c) and max(b, d); the middle two max(a, c) and min(b, d)
    let (min, lo) = sort2(a, c);
    let (hi, max) = sort2(b, d);
    (0.5 * (lo + hi), max - min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::PI;

    #[test]
    fn heading_stays_wrapped_and_keeps_a_periods_turn_across_the_wrap() {
        let mut e = Estimator::default();
        let pose = |theta_rad| Pose {
            x_m: 1.0,
            y_m: 2.0,
            theta_rad,
        };
        e.on_pose(&pose(3.1), None);
        e.on_yaw_rate(&YawRate { w_radps: 0.2 });
        // 0.2 rad/s for 1 ms: 0.2 mrad a period, each one kept (a heading unwrapped to 5,760
        // rad, 8 h of the circle, moved in 0.49 mrad steps or not at all)
        let dt = 1e-3;
        for _ in 0..300 {
            let before = e.state().unwrap().theta;
            e.predict(dt);
            let theta = e.state().unwrap().theta;
            assert!((-PI..PI).contains(&theta), "{theta}");
            // each period's 0.2 mrad, to within one f32 step at pi (2.4e-7 rad)
            let step = wrap_angle(theta - before);
            assert!((step - 2e-4).abs() < 3e-7, "{step} from {before}");
        }
        e.on_pose(&pose(-3.1), None);
        assert_eq!(e.state().unwrap().theta, -3.1);
    }

    #[test]
    fn one_spinning_or_locked_wheel_does_not_move_the_speed_estimate() {
        let p = VehicleParams::PAPER;
        let mut e = Estimator::default();
        e.on_pose(
            &Pose {
                x_m: 0.0,
                y_m: 0.0,
                theta_rad: 0.0,
            },
            None,
        );
        e.on_yaw_rate(&YawRate { w_radps: 1.0 });
        // v_x 0.6 m/s, w 1 rad/s: left wheels at (0.6 - 0.45) / 0.2, right at (0.6 + 0.45) / 0.2
        let rolling = [0.75, 0.75, 5.25, 5.25];
        e.on_wheel_speeds(rolling, &p);
        assert!((e.state().unwrap().v_x - 0.6).abs() < 1e-6);
        for (k, slip_radps) in [(3, 15.0), (0, -4.0), (1, 20.0), (2, -5.25)] {
            let mut omega = rolling;
            omega[k] += slip_radps;
            e.on_wheel_speeds(omega, &p);
            let v_x = e.state().unwrap().v_x;
            // the other three still agree, and the median is theirs
            assert!((v_x - 0.6).abs() < 1e-6, "wheel {k}: v_x {v_x}");
        }
        // the mean would have moved by a quarter of the slip: 0.75 m/s for the first case
        assert_eq!(median_and_spread([1.0, 2.0, 3.0, 10.0]), (2.5, 9.0));
        assert_eq!(median_and_spread([4.0, -1.0, 3.0, 0.0]), (1.5, 5.0));
    }

    #[test]
    fn a_whole_side_spinning_is_held_to_the_speed_the_poses_show() {
        let p = VehicleParams::PAPER;
        let mut e = Estimator::default();
        let pose = |x_m: f32| Pose {
            x_m,
            y_m: 0.0,
            theta_rad: 0.0,
        };
        e.on_pose(&pose(0.0), None);
        // 5 mm in 10 ms: 0.5 m/s along the heading
        e.on_pose(&pose(0.005), Some(0.01));
        e.on_yaw_rate(&YawRate { w_radps: 0.0 });
        // both right wheels spin 0.6 m/s ahead of the body: the median is 0.3 m/s too high
        e.on_wheel_speeds([2.5, 2.5, 5.5, 5.5], &p);
        let v_x = e.state().unwrap().v_x;
        assert!((v_x - 0.55).abs() < 1e-5, "{v_x}");
        // four wheels that agree are taken as they are, whatever the (noisy) poses say
        e.on_wheel_speeds([2.6, 2.6, 2.6, 2.6], &p);
        assert!((e.state().unwrap().v_x - 0.52).abs() < 1e-5);
        e.on_wheel_speeds([2.0, 2.0, 2.0, 2.0], &p);
        assert!((e.state().unwrap().v_x - 0.4).abs() < 1e-5);
        // a pose that jumps 9 m is no speed: the wheels alone count until the next good pair
        e.on_pose(&pose(9.0), Some(0.01));
        e.on_wheel_speeds([2.5, 2.5, 5.5, 5.5], &p);
        assert!((e.state().unwrap().v_x - 0.8).abs() < 1e-5);
        e.on_pose(&pose(9.006), Some(0.01));
        e.on_wheel_speeds([2.5, 2.5, 5.5, 5.5], &p);
        assert!((e.state().unwrap().v_x - 0.65).abs() < 1e-4);
    }

    #[test]
    fn dead_reckoning_follows_a_straight_run() {
        let mut e = Estimator::default();
        e.on_pose(
            &Pose {
                x_m: 0.0,
                y_m: 0.0,
                theta_rad: PI / 2.0,
            },
            None,
        );
        e.on_wheel_speeds([2.5; 4], &VehicleParams::PAPER);
        for _ in 0..100 {
            e.predict(1e-3);
        }
        let s = e.state().unwrap();
        assert!(s.x.abs() < 1e-6 && (s.y - 0.05).abs() < 1e-6, "{s:?}");
    }
}
