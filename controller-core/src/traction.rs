//! Traction control: each wheel's rim speed against the body's speed at that wheel, and the
//! torque backed off where the wheel slips in the direction its torque drives it.
//!
//! Not in the paper, whose model has no longitudinal slip. A tyre's traction saturates within a
//! few hundredths of a metre per second of slip speed (hil-sim's tyre: tanh(s / 0.05 m/s) of
//! mu_peak N, 96 % at 0.1 m/s); past that, more torque only spins the wheel, and the spinning
//! wheel's tyre has used its friction circle, so it also stops holding the body sideways. Where
//! a demand exceeds the grip (the figure-eight start at nominal grip asked for 130-150 N m per
//! wheel against about 66 N m), the torque is cut back towards what the tyre carries.

use crate::params::VehicleParams;

/// Thresholds of the traction control, m/s of slip speed r omega - v_contact.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct TractionParams {
    /// Slip speed up to which the torque passes unchanged, m/s.
    pub slip_mps: f32,
    /// Width over which the torque then falls linearly to zero, m/s.
    pub band_mps: f32,
}

impl TractionParams {
    /// 0.2 m/s: twice the slip speed at which the tyre model reaches 96 % of its grip, so that
    /// a wheel at full traction is never cut; the torque is gone at 0.4 m/s of slip.
    pub const DEFAULT: Self = Self {
        slip_mps: 0.2,
        band_mps: 0.2,
    };
}

/// One wheel with slip speed s = r omega - (v_x - w y): where s and the torque have the same
/// sign and |s| is past `slip`, the torque is scaled by 1 - (|s| - slip) / band, down to zero.
/// A torque against the slip (one that brings the wheel back to the body's speed) passes.
fn wheel(tp: &TractionParams, tau: f32, s: f32) -> f32 {
    let excess = s.abs() - tp.slip_mps;
    if tau * s > 0.0 && excess > 0.0 {
        let k = 1.0 - excess / tp.band_mps;
        if k > 0.0 {
            tau * k
        } else {
            0.0
        }
    } else {
        tau
    }
}

/// One step over the four wheels [fl, rl, fr, rr] (torques in N m, speeds in rad/s), pure and
/// loop-free: the torques after the traction control. The wheel at lateral position y (left
/// +c, right -c) meets the ground at body speed v_x - w y.
pub fn traction(
    tp: &TractionParams,
    p: &VehicleParams,
    tau: [f32; 4],
    omega: [f32; 4],
    v_x: f32,
    w: f32,
) -> [f32; 4] {
    let at = |t: f32, o: f32, y: f32| wheel(tp, t, p.r * o - (v_x - w * y));
    let [t_fl, t_rl, t_fr, t_rr] = tau;
    let [o_fl, o_rl, o_fr, o_rr] = omega;
    [
        at(t_fl, o_fl, p.c),
        at(t_rl, o_rl, p.c),
        at(t_fr, o_fr, -p.c),
        at(t_rr, o_rr, -p.c),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: VehicleParams = VehicleParams::PAPER;
    const T: TractionParams = TractionParams::DEFAULT;

    /// Wheel speeds of a robot rolling without slip at (v, w), plus `extra` m/s of rim speed.
    fn rolling(v: f32, w: f32, extra: [f32; 4]) -> [f32; 4] {
        let (l, r) = ((v - P.c * w) / P.r, (v + P.c * w) / P.r);
        let base = [l, l, r, r];
        core::array::from_fn(|k| base[k] + extra[k] / P.r)
    }

    #[test]
    fn rolling_wheels_keep_their_torque() {
        let tau = [30.0, 30.0, -20.0, 45.0];
        let o = traction(
            &T,
            &P,
            tau,
            rolling(0.5, 0.8, [0.1, -0.15, 0.19, 0.0]),
            0.5,
            0.8,
        );
        assert_eq!(o, tau);
    }

    #[test]
    fn a_spinning_wheel_loses_its_torque_over_the_band() {
        // rear right spins ahead of the body: 0.3 m/s of slip is half-way through the band
        let tau = [10.0, 10.0, 80.0, 80.0];
        let o = traction(
            &T,
            &P,
            tau,
            rolling(0.6, 2.0, [0.0, 0.0, 0.1, 0.3]),
            0.6,
            2.0,
        );
        assert!((o[3] - 40.0).abs() < 1e-3, "{o:?}");
        assert_eq!(o[..3], tau[..3]);
        // past slip + band: no torque at all
        let o = traction(
            &T,
            &P,
            tau,
            rolling(0.6, 2.0, [0.0, 0.0, 0.0, 1.5]),
            0.6,
            2.0,
        );
        assert_eq!(o[3], 0.0);
    }

    #[test]
    fn braking_into_a_lock_is_cut_and_a_torque_against_the_slip_passes() {
        // left wheels dragged backwards by a negative torque: slip -0.5 m/s, torque -30 N m
        let omega = rolling(0.5, 0.0, [-0.5, -0.5, 0.0, 0.0]);
        let o = traction(&T, &P, [-30.0, 30.0, 0.0, 0.0], omega, 0.5, 0.0);
        assert_eq!(o[0], 0.0, "{o:?}");
        // the same slip with a torque that speeds the wheel back up is left alone
        assert_eq!(o[1], 30.0, "{o:?}");
    }

    #[test]
    fn non_finite_speeds_never_raise_a_torque() {
        let o = traction(
            &T,
            &P,
            [50.0; 4],
            [f32::NAN, f32::INFINITY, 1.0, 1.0],
            0.2,
            0.0,
        );
        assert!(o.iter().all(|t| t.abs() <= 50.0), "{o:?}");
    }
}
