//! The numbers that say how well a run tracked (summary.json, the results table).
//!
//! By concern: this module holds the summary, its metrics' constants and the run it
//! describes; `tally` sums a run into it a row at a time, one accumulator per metric; `running`
//! holds the statistics those are made of (mean, maximum, Welford, centred mean).

use crate::log::Row;
use crate::world::plant::PlantModel;
use crate::world::Divergence;
use controller_core::{ControllerKind, VehicleParams};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

mod running;
mod tally;

pub use tally::Tally;

/// Position error under which a run counts as settled, m.
pub const SETTLED_M: f64 = 0.05;

/// Position error under which a run has recovered from a disturbance step, m (issue 14).
pub const RECOVERED_M: f64 = 0.005;

/// Time constant of the low-pass whose residual defines the chattering index, s.
pub const CHATTER_TAU_S: f32 = 0.05;

/// Summary of one run. "Steady" means the last 25 % of the run. A metric whose window the run
/// did not reach is NaN, written as null in summary.json, and `null_reasons` says why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Which run (flattened: `preset`, `controller`, ... at the top of summary.json).
    #[serde(flatten)]
    pub run: RunInfo,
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
    /// RMS over the steady window, averaged over both sides, of the applied side force minus
    /// its centred mean over [`CHATTER_CENTRED_S`], N: like the chattering index, the content
    /// above about 3 Hz, but a force that ramps passes a centred mean exactly, where the 50 ms
    /// low-pass lags it by 0.05 s x dF/dt (the figure-eight's forces ramp with its curvature).
    pub chattering_centred_n: f64,
    /// Share of control ticks with an applied side force at the force saturation or a wheel
    /// torque at the drive limit.
    pub frac_time_saturated: f64,
    /// Mean lateral speed of the true COG (v_y - d w) over the steady window, m/s: zero when
    /// the plant obeys the paper's ICR constraint.
    pub steady_mean_cog_lateral_speed_mps: f64,
    /// Standard deviation of w - w_d over the steady window, rad/s: the yaw ripple.
    pub steady_yaw_ripple_radps: f64,
    /// Standard deviation of v_x - v_d over the steady window, m/s: the speed ripple, which
    /// the chattering index misses when it is slower than its 50 ms low-pass.
    pub steady_v_ripple_mps: f64,
    /// Standard deviation over the steady window of w - w_d minus its centred mean over
    /// [`FAST_RIPPLE_WINDOW_S`], rad/s: the yaw ripple faster than about 1 Hz (a third of it
    /// at 1 Hz, half at 1.3 Hz, all at 2 Hz, 0.8-1.2 of it above), without what varies with
    /// the path. On the figure-eight w - w_d is mostly the crab angle's rate as the curvature
    /// changes (its std about 0.05 rad/s for every controller), which this leaves out.
    pub steady_yaw_ripple_fast_radps: f64,
    /// Stick-slip cycles in the steady window: the yaw rate held under [`STUCK_RADPS`] for
    /// [`STICK_S`] or longer (friction holds the body), then past [`SLIP_RADPS`] (it lets go).
    /// A law that reads the friction holding the robot as a disturbance builds its command up
    /// against it until it breaks loose; the yaw ripple shows the bursts only as a larger
    /// std. Null when the run ended before its steady window did.
    pub steady_stick_slip_cycles: Option<u64>,
    /// Runs with a disturbance step (`Some`; left out of summary.json without one): the time
    /// from the step until the position error stays under [`RECOVERED_M`], s; null (`None`,
    /// with the reason) if it never does, or was not under it before the step.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "present"
    )]
    pub recovery_s: Option<Option<f64>>,
    /// The crab-angle floor, rad: RMS over the steady window of the 1 s moving average of the
    /// true COG's drift angle atan2(v_y - d w, v_x). Where the COG slides sideways the heading
    /// must differ from the path's tangent by that angle, whatever the controller does; the
    /// average keeps the curvature-driven part and drops the wobble. Only rows with
    /// |v_x| >= 0.05 m/s count (below, the angle is the noise of a standing robot); null when
    /// none of the steady window does.
    pub steady_crab_floor_rad: f64,
    /// Largest longitudinal wheel slip |r omega - (v_x - w y)| of the true motion over the
    /// run, any wheel, m/s.
    pub max_wheel_slip_mps: f64,
    /// Control ticks whose step returned an error (zero torque).
    pub step_errors: u64,
    /// Why a metric is null (NaN here): its window is empty or the run ended before it.
    pub null_reasons: BTreeMap<String, String>,
    /// Set when the plant's state left its physical bounds and the run ended there.
    pub diverged: Option<Divergence>,
}

/// A field that summary.json holds, as `Some` (its null as `Some(None)`); a field it leaves out
/// is `None` by `#[serde(default)]`.
fn present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Option<f64>>, D::Error> {
    Option::<f64>::deserialize(d).map(Some)
}

/// Window of the moving average in the crab-angle floor, s.
pub const CRAB_AVERAGE_S: f64 = 1.0;

/// Window of the centred mean that [`Summary::steady_yaw_ripple_fast_radps`] takes off, s: its
/// high-pass 1 - sinc(pi f W) passes a third at 1 Hz, all at 2 Hz and 0.8-1.2 above: the
/// limit cycles seen (1.3-2.5 Hz), and 0.1 % of the figure-eight's 0.05 Hz.
pub const FAST_RIPPLE_WINDOW_S: f64 = 0.5;

/// Window of the centred mean that [`Summary::chattering_centred_n`] takes off, s: its
/// high-pass passes half the power at 3.2 Hz, where the chattering index's 50 ms low-pass
/// does (1 - sinc(pi f W) = 1 / sqrt 2 at f W = 0.74).
pub const CHATTER_CENTRED_S: f64 = 0.233;

/// A yaw rate under this is stuck, rad/s: the reduced plant's Coulomb sign is smoothed over
/// 1 mm/s, and at the wheels' 0.45 m from the centre line 1 mrad/s is half of that.
pub const STUCK_RADPS: f64 = 0.001;

/// How long the yaw rate stays under [`STUCK_RADPS`] before it counts as a stick, s: a
/// hundred ticks, longer than a zero crossing (a ripple of 5 mrad/s at 2 Hz is under it for
/// 32 ms at each crossing).
pub const STICK_S: f64 = 0.1;

/// A yaw rate past this after a stick is a slip, rad/s: twice issue 14's 5 mrad/s bound on
/// the yaw ripple.
pub const SLIP_RADPS: f64 = 0.01;

/// Slowest forward speed at which a row's drift angle atan2(v_y - d w, v_x) counts, m/s: a
/// standing robot's angle is the angle of its noise (3 rad seen after an emergency stop).
pub const CRAB_MIN_SPEED_MPS: f64 = 0.05;

/// Which run a summary is of.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    pub preset: String,
    pub controller: ControllerKind,
    pub perturbation: f64,
    pub plant: PlantModel,
    pub duration_s: f64,
    pub control_rate_hz: f64,
    /// What besides the perturbation the run has: measurement noise, a disturbance step.
    #[serde(default, skip_serializing_if = "Case::is_nominal")]
    pub case: Case,
}

/// What a run has besides its perturbation, named in the results table.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Case {
    /// Neither noise nor a disturbance.
    #[default]
    Nominal,
    /// Measurement noise.
    Noise,
    /// A disturbance force or moment from some time on.
    Step,
    /// Both.
    NoiseAndStep,
}

impl Case {
    /// The case of a run with or without noise and a disturbance.
    pub fn of(noisy: bool, disturbed: bool) -> Self {
        match (noisy, disturbed) {
            (false, false) => Case::Nominal,
            (true, false) => Case::Noise,
            (false, true) => Case::Step,
            (true, true) => Case::NoiseAndStep,
        }
    }

    pub fn is_nominal(&self) -> bool {
        *self == Case::Nominal
    }

    /// Its name in the table.
    pub fn name(self) -> &'static str {
        match self {
            Case::Nominal => "nominal",
            Case::Noise => "noise",
            Case::Step => "step",
            Case::NoiseAndStep => "noise+step",
        }
    }
}

/// What the summary needs to know of a run (`Scenario::setup`).
#[derive(Clone, Debug, PartialEq)]
pub struct RunSetup {
    /// Which run.
    pub info: RunInfo,
    /// The controller's nominal vehicle.
    pub vehicle: VehicleParams,
    /// The side forces' saturation, N.
    pub force_limit_n: f32,
    /// The drives' torque limit, N m.
    pub tau_max_nm: f32,
    /// When a disturbance step starts, s of tracking time.
    pub disturbance_start_s: Option<f64>,
}

/// A metric of [`Summary`] that can be null: the key its reason has in `null_reasons`, which
/// is the field's name (a test holds every key to a field).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    SteadyRmsPosErr,
    SteadyRmsHeadingErr,
    Chattering,
    ChatteringCentred,
    SteadyMeanCogLateralSpeed,
    SteadyYawRipple,
    SteadyYawRippleFast,
    SteadyVRipple,
    SteadyCrabFloor,
    SteadyStickSlipCycles,
    MaxPosErr,
    FinalPosErr,
    MaxAbsWheelTorque,
    FracTimeSaturated,
    MaxWheelSlip,
    SettlingTime,
    Recovery,
}

impl Metric {
    /// The metrics over the steady window: NaN (null in summary.json) when the run did not
    /// reach the end of it.
    pub const STEADY: [Metric; 10] = [
        Metric::SteadyRmsPosErr,
        Metric::SteadyRmsHeadingErr,
        Metric::Chattering,
        Metric::ChatteringCentred,
        Metric::SteadyMeanCogLateralSpeed,
        Metric::SteadyYawRipple,
        Metric::SteadyYawRippleFast,
        Metric::SteadyVRipple,
        Metric::SteadyCrabFloor,
        Metric::SteadyStickSlipCycles,
    ];

    /// The metrics over the whole run that a run of no tracking tick leaves null.
    pub const WHOLE_RUN: [Metric; 5] = [
        Metric::MaxPosErr,
        Metric::FinalPosErr,
        Metric::MaxAbsWheelTorque,
        Metric::FracTimeSaturated,
        Metric::MaxWheelSlip,
    ];

    /// Its key in `null_reasons`: its field's name in [`Summary`].
    pub fn key(self) -> &'static str {
        match self {
            Metric::SteadyRmsPosErr => "steady_rms_pos_err_m",
            Metric::SteadyRmsHeadingErr => "steady_rms_heading_err_rad",
            Metric::Chattering => "chattering_index",
            Metric::ChatteringCentred => "chattering_centred_n",
            Metric::SteadyMeanCogLateralSpeed => "steady_mean_cog_lateral_speed_mps",
            Metric::SteadyYawRipple => "steady_yaw_ripple_radps",
            Metric::SteadyYawRippleFast => "steady_yaw_ripple_fast_radps",
            Metric::SteadyVRipple => "steady_v_ripple_mps",
            Metric::SteadyCrabFloor => "steady_crab_floor_rad",
            Metric::SteadyStickSlipCycles => "steady_stick_slip_cycles",
            Metric::MaxPosErr => "max_pos_err_m",
            Metric::FinalPosErr => "final_pos_err_m",
            Metric::MaxAbsWheelTorque => "max_abs_wheel_torque_nm",
            Metric::FracTimeSaturated => "frac_time_saturated",
            Metric::MaxWheelSlip => "max_wheel_slip_mps",
            Metric::SettlingTime => "settling_time_s",
            Metric::Recovery => "recovery_s",
        }
    }
}

/// The summary of logged rows, all in memory (see [`Tally`] for a run's rows as they come).
pub fn summarize(setup: &RunSetup, rows: &[Row]) -> Summary {
    let mut tally = Tally::new(setup.clone(), rows.len() as u64);
    for r in rows {
        tally.push(r);
    }
    tally.finish()
}

#[cfg(test)]
mod tests;
