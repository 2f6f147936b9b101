//! The numbers that say how well a run tracked (summary.json, the results table).

use crate::log::Row;
use crate::stopping::wheel_slips;
use crate::world::plant::PlantModel;
use crate::world::Divergence;
use controller_core::velocity::low_pass;
use controller_core::{ControllerKind, VehicleParams};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};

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
    /// Runs with a disturbance step: the time from the step until the position error stays
    /// under [`RECOVERED_M`], s; null (with the reason) if it never does, or was not under it
    /// before the step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recovery_s: Option<f64>,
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

/// The metrics over the steady window: NaN (null in summary.json) when the run did not reach
/// the end of it, with the reason in `null_reasons`.
pub const STEADY_METRICS: [&str; 10] = [
    "steady_rms_pos_err_m",
    "steady_rms_heading_err_rad",
    "chattering_index",
    "chattering_centred_n",
    "steady_mean_cog_lateral_speed_mps",
    "steady_yaw_ripple_radps",
    "steady_yaw_ripple_fast_radps",
    "steady_v_ripple_mps",
    "steady_crab_floor_rad",
    "steady_stick_slip_cycles",
];

/// The stick-slip count of [`Summary::steady_stick_slip_cycles`], a tick at a time.
#[derive(Clone, Copy, Debug)]
struct StickSlip {
    /// Ticks in a row the yaw rate has been under [`STUCK_RADPS`], and the ticks that make
    /// [`STICK_S`].
    stuck_ticks: u64,
    stick_ticks: u64,
    /// A stick came since the last slip.
    stuck: bool,
    cycles: u64,
}

impl StickSlip {
    fn new(control_rate_hz: f64) -> Self {
        Self {
            stuck_ticks: 0,
            stick_ticks: ((STICK_S * control_rate_hz).round() as u64).max(1),
            stuck: false,
            cycles: 0,
        }
    }

    /// One tick at yaw rate `w`, rad/s.
    fn push(&mut self, w: f64) {
        let w = w.abs();
        if w < STUCK_RADPS {
            self.stuck_ticks += 1;
            self.stuck |= self.stuck_ticks >= self.stick_ticks;
        } else {
            self.stuck_ticks = 0;
            if self.stuck && w > SLIP_RADPS {
                self.cycles += 1;
                self.stuck = false;
            }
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

/// Mean and variance in one pass (Welford).
#[derive(Default)]
struct Welford {
    n: u64,
    mean: f64,
    m2: f64,
}

impl Welford {
    fn push(&mut self, x: f64) {
        self.n += 1;
        let delta = x - self.mean;
        self.mean += delta / self.n as f64;
        self.m2 += delta * (x - self.mean);
    }

    fn std_dev(&self) -> f64 {
        (self.m2 / self.n as f64).sqrt()
    }
}

/// A signal minus its centred mean over an odd number of samples, a sample at a time: each
/// sample's residual once the window around it is full (the window's first and last halves
/// have none), summed for their mean and spread. A ring of the window is all it keeps.
struct Centred {
    ring: VecDeque<f64>,
    len: usize,
    sum: f64,
    residual: Welford,
}

impl Centred {
    /// For a window of `window_s` s at `rate_hz` (rounded to an odd count of samples).
    fn new(window_s: f64, rate_hz: f64) -> Self {
        let len = 2 * ((window_s * rate_hz / 2.0).round() as usize) + 1;
        Self {
            ring: VecDeque::with_capacity(len + 1),
            len,
            sum: 0.0,
            residual: Welford::default(),
        }
    }

    fn push(&mut self, x: f64) {
        self.ring.push_back(x);
        self.sum += x;
        if self.ring.len() == self.len {
            let centre = self.ring.get(self.len / 2).copied().unwrap_or(f64::NAN);
            let r = centre - self.sum / self.len as f64;
            self.residual.push(r);
            self.sum -= self.ring.pop_front().unwrap_or(0.0);
        }
    }

    /// The residuals' standard deviation (NaN when none).
    fn std_dev(&self) -> f64 {
        self.residual.std_dev()
    }

    /// The residuals' mean square: their variance and their mean squared (NaN when none).
    fn mean_square(&self) -> f64 {
        self.std_dev().powi(2) + self.residual.mean.powi(2)
    }
}

/// Running sums of a [`Summary`], fed one row at a time: memory stays the same whatever the
/// run's length (a ring over the crab floor's 1 s window is all it keeps). "Steady" is the last
/// 25 % of the `expected` rows.
pub struct Tally {
    setup: RunSetup,
    dt: f32,
    expected: u64,
    steady_from: u64,
    n: u64,
    pos_sq: f64,
    heading_sq: f64,
    max_pos: f64,
    last_pos: f64,
    ever_unsettled: bool,
    settled_since: Option<f64>,
    max_tau: f64,
    lp: [f32; 2],
    hp_sum: f64,
    saturated: u64,
    lateral_sum: f64,
    ripple: Welford,
    ripple_fast: Centred,
    v_ripple: Welford,
    /// The side forces against their centred mean, left and right.
    chatter_centred: [Centred; 2],
    /// The position error just before the disturbance step, and the last time after it that
    /// the error was at or over [`RECOVERED_M`].
    before_step: f64,
    over_after_step: Option<f64>,
    crab_window: VecDeque<f64>,
    crab_len: usize,
    crab_sum: f64,
    crab_sq: f64,
    crab_n: u64,
    max_slip: f64,
    stick_slip: StickSlip,
    step_errors: u64,
    last_t: f64,
}

impl Tally {
    /// For a run of `expected` rows (ticks).
    pub fn new(setup: RunSetup, expected: u64) -> Self {
        let crab_len = ((CRAB_AVERAGE_S * setup.info.control_rate_hz).round() as usize).max(1);
        let stick_slip = StickSlip::new(setup.info.control_rate_hz);
        let rate = setup.info.control_rate_hz;
        Self {
            dt: (1.0 / setup.info.control_rate_hz) as f32,
            setup,
            expected,
            steady_from: expected * 3 / 4,
            n: 0,
            pos_sq: 0.0,
            heading_sq: 0.0,
            max_pos: 0.0,
            last_pos: f64::NAN,
            ever_unsettled: false,
            settled_since: None,
            max_tau: 0.0,
            lp: [0.0; 2],
            hp_sum: 0.0,
            saturated: 0,
            lateral_sum: 0.0,
            ripple: Welford::default(),
            ripple_fast: Centred::new(FAST_RIPPLE_WINDOW_S, rate),
            v_ripple: Welford::default(),
            chatter_centred: [0; 2].map(|_| Centred::new(CHATTER_CENTRED_S, rate)),
            before_step: f64::NAN,
            over_after_step: None,
            crab_window: VecDeque::with_capacity(crab_len + 1),
            crab_len,
            crab_sum: 0.0,
            crab_sq: 0.0,
            crab_n: 0,
            max_slip: 0.0,
            stick_slip,
            step_errors: 0,
            last_t: f64::NAN,
        }
    }

    /// The run it sums.
    pub fn setup(&self) -> &RunSetup {
        &self.setup
    }

    pub fn push(&mut self, r: &Row) {
        let steady = self.n >= self.steady_from;
        let (v, d) = (&self.setup.vehicle, self.setup.vehicle.d as f64);
        let pos = r.pos_err(d);
        if pos >= SETTLED_M {
            self.ever_unsettled = true;
            self.settled_since = None;
        } else if self.settled_since.is_none() {
            self.settled_since = Some(r.t);
        }
        self.max_pos = self.max_pos.max(pos);
        self.last_pos = pos;
        if let Some(start) = self.setup.disturbance_start_s {
            if r.t < start {
                self.before_step = pos;
            } else if pos >= RECOVERED_M {
                self.over_after_step = Some(r.t);
            }
        }
        self.max_tau = r
            .tau
            .iter()
            .fold(self.max_tau, |m, t| m.max(t.abs() as f64));
        // the applied side forces, and their content above the 50 ms low-pass
        let f = [r.tau[0] + r.tau[1], r.tau[2] + r.tau[3]].map(|t| t / v.r);
        self.lp = [
            low_pass(self.lp[0], f[0], CHATTER_TAU_S, self.dt),
            low_pass(self.lp[1], f[1], CHATTER_TAU_S, self.dt),
        ];
        let hp = (((f[0] - self.lp[0]).powi(2) + (f[1] - self.lp[1]).powi(2)) / 2.0) as f64;
        if f.iter().any(|f| f.abs() >= self.setup.force_limit_n)
            || r.tau.iter().any(|t| t.abs() >= self.setup.tau_max_nm)
        {
            self.saturated += 1;
        }
        let lateral = r.truth.vy - d * r.truth.w;
        // the crab angle's trailing moving average over the moving rows (fewer at the start)
        let moving = r.truth.vx.abs() >= CRAB_MIN_SPEED_MPS;
        if moving {
            let crab = lateral.atan2(r.truth.vx);
            self.crab_sum += crab;
            self.crab_window.push_back(crab);
            if self.crab_window.len() > self.crab_len {
                self.crab_sum -= self.crab_window.pop_front().unwrap_or(0.0);
            }
        }
        if steady {
            self.pos_sq += pos * pos;
            let heading = r.heading_err();
            self.heading_sq += heading * heading;
            self.hp_sum += hp;
            for (c, f) in self.chatter_centred.iter_mut().zip(f) {
                c.push(f as f64);
            }
            self.lateral_sum += lateral;
            let w_err = r.truth.w - r.reference.w_d as f64;
            self.ripple.push(w_err);
            self.ripple_fast.push(w_err);
            self.stick_slip.push(r.truth.w);
            self.v_ripple.push(r.truth.vx - r.reference.v_d as f64);
            if moving {
                let avg = self.crab_sum / self.crab_window.len() as f64;
                self.crab_sq += avg * avg;
                self.crab_n += 1;
            }
        }
        self.max_slip = wheel_slips(v, r)
            .iter()
            .fold(self.max_slip, |m, s| m.max(s.abs()));
        self.step_errors += u64::from(!r.step_ok);
        self.last_t = r.t;
        self.n += 1;
    }

    /// The time from the disturbance step until the error stays under [`RECOVERED_M`], or
    /// None with the reason in `why`.
    fn recovery(&self, why: &mut BTreeMap<String, String>) -> Option<f64> {
        let start = self.setup.disturbance_start_s?;
        let mm = RECOVERED_M * 1e3;
        let reason = if self.last_t < start || self.before_step.is_nan() {
            format!("the run ended before the disturbance step at {start} s")
        } else if self.before_step >= RECOVERED_M {
            format!(
                "the position error was {:.1} mm when the step came, not under {mm} mm",
                self.before_step * 1e3
            )
        } else if self.last_pos >= RECOVERED_M {
            format!("the position error was not back under {mm} mm at the end")
        } else {
            return Some(
                self.over_after_step
                    .map_or(0.0, |t| t - start + self.dt as f64),
            );
        };
        why.insert("recovery_s".to_string(), reason);
        None
    }

    /// The summary of the rows pushed.
    pub fn finish(self) -> Summary {
        let complete = self.n == self.expected && self.n > self.steady_from;
        let n_steady = self.n.saturating_sub(self.steady_from) as f64;
        let steady = |x: f64| if complete { x } else { f64::NAN };
        let any = |x: f64| if self.n > 0 { x } else { f64::NAN };
        let mut null_reasons = BTreeMap::new();
        let why = if self.n == 0 {
            "the run logged no tracking tick".to_string()
        } else {
            format!(
                "the run ended after {} of its {} ticks (t = {:.3} s), before the end of its steady window (the last 25 %)",
                self.n, self.expected, self.last_t
            )
        };
        if !complete {
            for key in STEADY_METRICS {
                null_reasons.insert(key.to_string(), why.clone());
            }
        } else if self.crab_n == 0 {
            null_reasons.insert(
                "steady_crab_floor_rad".to_string(),
                format!("the COM moved slower than {CRAB_MIN_SPEED_MPS} m/s over the whole steady window: no drift angle"),
            );
        }
        let recovery_s = self.recovery(&mut null_reasons);
        if self.n > 0 && self.ever_unsettled && self.settled_since.is_none() {
            null_reasons.insert(
                "settling_time_s".to_string(),
                format!(
                    "the position error was {:.3} m at the end, not under the {SETTLED_M} m that settling counts from: the run never settled",
                    self.last_pos
                ),
            );
        }
        if self.n == 0 {
            for key in [
                "max_pos_err_m",
                "final_pos_err_m",
                "max_abs_wheel_torque_nm",
                "frac_time_saturated",
                "max_wheel_slip_mps",
            ] {
                null_reasons.insert(key.to_string(), why.clone());
            }
        }
        Summary {
            run: self.setup.info,
            steady_rms_pos_err_m: steady((self.pos_sq / n_steady).sqrt()),
            steady_rms_heading_err_rad: steady((self.heading_sq / n_steady).sqrt()),
            max_pos_err_m: any(self.max_pos),
            final_pos_err_m: self.last_pos,
            settling_time_s: match (self.n, self.ever_unsettled) {
                (0, _) => None,
                (_, false) => Some(0.0),
                (_, true) => self.settled_since,
            },
            max_abs_wheel_torque_nm: any(self.max_tau),
            chattering_index: steady((self.hp_sum / n_steady).sqrt()),
            chattering_centred_n: steady(
                ((self.chatter_centred[0].mean_square() + self.chatter_centred[1].mean_square())
                    / 2.0)
                    .sqrt(),
            ),
            frac_time_saturated: any(self.saturated as f64 / self.n as f64),
            steady_mean_cog_lateral_speed_mps: steady(self.lateral_sum / n_steady),
            steady_yaw_ripple_radps: steady(self.ripple.std_dev()),
            steady_v_ripple_mps: steady(self.v_ripple.std_dev()),
            steady_yaw_ripple_fast_radps: steady(self.ripple_fast.std_dev()),
            steady_stick_slip_cycles: complete.then_some(self.stick_slip.cycles),
            recovery_s,
            steady_crab_floor_rad: if self.crab_n > 0 {
                steady((self.crab_sq / self.crab_n as f64).sqrt())
            } else {
                f64::NAN
            },
            max_wheel_slip_mps: any(self.max_slip),
            step_errors: self.step_errors,
            null_reasons,
            diverged: None,
        }
    }
}

#[cfg(test)]
mod tests;
