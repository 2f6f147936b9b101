//! The pose sensor node: the COM pose and yaw rate with noise, after its latency.

use can_protocol::{CanFrame, Message, Pose, SensorState, SensorStatus, Transmitter, YawRate};

use super::Period;
use crate::rng::Rng;
use crate::world::plant::PlantState;

/// Pose sensor settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseSensorParams {
    /// Pose and yaw-rate frames per second.
    pub rate_hz: f64,
    /// Time from measurement to the frame entering the bus, s.
    pub latency_s: f64,
    /// Standard deviations of its measurement noise.
    pub noise: crate::scenario::Noise,
}

/// The pose sensor node: measures the COM pose with noise, sends it after its latency.
pub struct PoseSensorNode {
    pub params: PoseSensorParams,
    tx: Transmitter,
    /// Measured, not yet sent: (send time, frames).
    pending: Vec<(f64, [Message; 2])>,
    next_sample_s: f64,
    /// No measurements in this window (time since power-up), s.
    pub dropout: Option<(f64, f64)>,
}

impl PoseSensorNode {
    pub fn new(params: PoseSensorParams) -> Self {
        Self {
            params,
            tx: Transmitter::default(),
            pending: vec![],
            next_sample_s: 0.0,
            dropout: None,
        }
    }

    /// Frames for `period`, appended to `out`, of the true state `s`: samples due, sent once
    /// their latency has passed, and the heartbeat at 10 Hz.
    pub fn tick(&mut self, period: Period, s: &PlantState, rng: &mut Rng, out: &mut Vec<CanFrame>) {
        let (t, status) = (period.t_s, period.status);
        let eps = 1e-9;
        if t + eps >= self.next_sample_s {
            self.next_sample_s += 1.0 / self.params.rate_hz;
            let out = self.dropout.is_some_and(|(a, b)| t >= a && t < b);
            if !out {
                let theta = s.theta + rng.normal(self.params.noise.theta_rad);
                let pose = Pose {
                    x_m: (s.x + rng.normal(self.params.noise.position_m)) as f32,
                    y_m: (s.y + rng.normal(self.params.noise.position_m)) as f32,
                    theta_rad: crate::world::wrap_angle(theta) as f32,
                };
                let yaw = YawRate {
                    w_radps: (s.w + rng.normal(self.params.noise.w_radps)) as f32,
                };
                let due = t + self.params.latency_s;
                self.pending
                    .push((due, [Message::Pose(pose), Message::YawRate(yaw)]));
            }
        }
        for (_, messages) in self.pending.extract_if(.., |(at, _)| *at <= t + eps) {
            for m in messages {
                out.extend(self.tx.encode::<CanFrame>(&m).ok());
            }
        }
        if status {
            let s = SensorStatus {
                state: SensorState::Valid,
            };
            out.extend(self.tx.encode::<CanFrame>(&Message::SensorStatus(s)).ok());
        }
    }
}
