//! A run's [`Summary`], a row at a time: one accumulator per metric, fed by [`Tally::push`]
//! and read by [`Tally::finish`].

use super::running::{Centred, Max, Mean, Welford};
use super::{
    Metric, RunSetup, Summary, CHATTER_CENTRED_S, CHATTER_TAU_S, CRAB_AVERAGE_S,
    CRAB_MIN_SPEED_MPS, FAST_RIPPLE_WINDOW_S, RECOVERED_M, SETTLED_M, SLIP_RADPS, STICK_S,
    STUCK_RADPS,
};
use crate::log::Row;
use crate::stopping::wheel_slips;
use controller_core::velocity::low_pass;
use std::collections::{BTreeMap, VecDeque};

/// Running sums of a [`Summary`], fed one row at a time: memory stays the same whatever the
/// run's length (rings over the crab floor's and the centred means' windows are all it
/// keeps). "Steady" is the last 25 % of the `expected` rows.
pub struct Tally {
    setup: RunSetup,
    dt: f32,
    expected: u64,
    steady_from: u64,
    n: u64,
    last_t: f64,
    // over the whole run
    max_pos: Max,
    last_pos: f64,
    settling: Settling,
    recovery: Option<Recovery>,
    max_tau: Max,
    chattering: Chattering,
    saturated: u64,
    max_slip: Max,
    step_errors: u64,
    // over the steady window
    pos_sq: Mean,
    heading_sq: Mean,
    /// The side forces against their centred mean, left and right.
    chatter_centred: [Centred; 2],
    lateral: Mean,
    yaw_ripple: Welford,
    yaw_ripple_fast: Centred,
    v_ripple: Welford,
    crab_floor: CrabFloor,
    stick_slip: StickSlip,
}

impl Tally {
    /// For a run of `expected` rows (ticks).
    pub fn new(setup: RunSetup, expected: u64) -> Self {
        let rate = setup.info.control_rate_hz;
        Self {
            dt: (1.0 / rate) as f32,
            expected,
            steady_from: expected * 3 / 4,
            n: 0,
            last_t: f64::NAN,
            max_pos: Max::default(),
            last_pos: f64::NAN,
            settling: Settling::default(),
            recovery: setup.disturbance_start_s.map(Recovery::new),
            max_tau: Max::default(),
            chattering: Chattering::default(),
            saturated: 0,
            max_slip: Max::default(),
            step_errors: 0,
            pos_sq: Mean::default(),
            heading_sq: Mean::default(),
            chatter_centred: [0; 2].map(|_| Centred::new(CHATTER_CENTRED_S, rate)),
            lateral: Mean::default(),
            yaw_ripple: Welford::default(),
            yaw_ripple_fast: Centred::new(FAST_RIPPLE_WINDOW_S, rate),
            v_ripple: Welford::default(),
            crab_floor: CrabFloor::new(rate),
            stick_slip: StickSlip::new(rate),
            setup,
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
        self.settling.push(r.t, pos);
        self.max_pos.push(pos);
        self.last_pos = pos;
        if let Some(recovery) = &mut self.recovery {
            recovery.push(r.t, pos);
        }
        for t in r.tau {
            self.max_tau.push(t.abs() as f64);
        }
        // the applied side forces
        let f = [r.tau[0] + r.tau[1], r.tau[2] + r.tau[3]].map(|t| t / v.r);
        self.chattering.push(f, self.dt, steady);
        if f.iter().any(|f| f.abs() >= self.setup.force_limit_n)
            || r.tau.iter().any(|t| t.abs() >= self.setup.tau_max_nm)
        {
            self.saturated += 1;
        }
        let lateral = r.truth.vy - d * r.truth.w;
        self.crab_floor.push(lateral, r.truth.vx, steady);
        if steady {
            self.pos_sq.push(pos * pos);
            let heading = r.heading_err();
            self.heading_sq.push(heading * heading);
            for (c, f) in self.chatter_centred.iter_mut().zip(f) {
                c.push(f as f64);
            }
            self.lateral.push(lateral);
            let w_err = r.truth.w - r.reference.w_d as f64;
            self.yaw_ripple.push(w_err);
            self.yaw_ripple_fast.push(w_err);
            self.stick_slip.push(r.truth.w);
            self.v_ripple.push(r.truth.vx - r.reference.v_d as f64);
        }
        for s in wheel_slips(v, r) {
            self.max_slip.push(s.abs());
        }
        self.step_errors += u64::from(!r.step_ok);
        self.last_t = r.t;
        self.n += 1;
    }

    /// The summary of the rows pushed.
    pub fn finish(self) -> Summary {
        let complete = self.n == self.expected && self.n > self.steady_from;
        let steady = |x: f64| if complete { x } else { f64::NAN };
        let any = |x: f64| if self.n > 0 { x } else { f64::NAN };
        let mut nulls = NullReasons::default();
        let why = if self.n == 0 {
            "the run logged no tracking tick".to_string()
        } else {
            format!(
                "the run ended after {} of its {} ticks (t = {:.3} s), before the end of its steady window (the last 25 %)",
                self.n, self.expected, self.last_t
            )
        };
        if !complete {
            for m in Metric::STEADY {
                nulls.set(m, why.clone());
            }
        } else if self.crab_floor.sq.is_empty() {
            nulls.set(
                Metric::SteadyCrabFloor,
                format!("the COM moved slower than {CRAB_MIN_SPEED_MPS} m/s over the whole steady window: no drift angle"),
            );
        }
        let recovery_s = self.recovery.as_ref().map(|r| {
            r.time(self.last_t, self.last_pos, self.dt as f64)
                .map_err(|why| nulls.set(Metric::Recovery, why))
                .ok()
        });
        if self.n > 0 && self.settling.never_settled() {
            nulls.set(
                Metric::SettlingTime,
                format!(
                    "the position error was {:.3} m at the end, not under the {SETTLED_M} m that settling counts from: the run never settled",
                    self.last_pos
                ),
            );
        }
        if self.n == 0 {
            for m in Metric::WHOLE_RUN {
                nulls.set(m, why.clone());
            }
        }
        Summary {
            run: self.setup.info,
            steady_rms_pos_err_m: steady(self.pos_sq.root()),
            steady_rms_heading_err_rad: steady(self.heading_sq.root()),
            max_pos_err_m: any(self.max_pos.0),
            final_pos_err_m: self.last_pos,
            settling_time_s: (self.n > 0).then(|| self.settling.time()).flatten(),
            max_abs_wheel_torque_nm: any(self.max_tau.0),
            chattering_index: steady(self.chattering.hp.root()),
            chattering_centred_n: steady(
                ((self.chatter_centred[0].mean_square() + self.chatter_centred[1].mean_square())
                    / 2.0)
                    .sqrt(),
            ),
            frac_time_saturated: any(self.saturated as f64 / self.n as f64),
            steady_mean_cog_lateral_speed_mps: steady(self.lateral.mean()),
            steady_yaw_ripple_radps: steady(self.yaw_ripple.std_dev()),
            steady_v_ripple_mps: steady(self.v_ripple.std_dev()),
            steady_yaw_ripple_fast_radps: steady(self.yaw_ripple_fast.std_dev()),
            steady_stick_slip_cycles: complete.then_some(self.stick_slip.cycles),
            recovery_s,
            steady_crab_floor_rad: if self.crab_floor.sq.is_empty() {
                f64::NAN
            } else {
                steady(self.crab_floor.sq.root())
            },
            max_wheel_slip_mps: any(self.max_slip.0),
            step_errors: self.step_errors,
            null_reasons: nulls.0,
            diverged: None,
        }
    }
}

/// Why each null metric is null, by the metric.
#[derive(Default)]
struct NullReasons(BTreeMap<String, String>);

impl NullReasons {
    fn set(&mut self, metric: Metric, why: String) {
        self.0.insert(metric.key().to_string(), why);
    }
}

/// [`Summary::settling_time_s`]: when the position error last came under [`SETTLED_M`].
#[derive(Default)]
struct Settling {
    ever_unsettled: bool,
    since: Option<f64>,
}

impl Settling {
    fn push(&mut self, t: f64, pos: f64) {
        if pos >= SETTLED_M {
            self.ever_unsettled = true;
            self.since = None;
        } else if self.since.is_none() {
            self.since = Some(t);
        }
    }

    fn never_settled(&self) -> bool {
        self.ever_unsettled && self.since.is_none()
    }

    /// 0 when the error was always under the bound; None when it never settled.
    fn time(&self) -> Option<f64> {
        if self.ever_unsettled {
            self.since
        } else {
            Some(0.0)
        }
    }
}

/// [`Summary::recovery_s`]: the position error just before the disturbance step at `start`
/// s, and the last time after it that the error was at or over [`RECOVERED_M`].
struct Recovery {
    start: f64,
    before_step: f64,
    over_after_step: Option<f64>,
}

impl Recovery {
    fn new(start: f64) -> Self {
        Self {
            start,
            before_step: f64::NAN,
            over_after_step: None,
        }
    }

    fn push(&mut self, t: f64, pos: f64) {
        if t < self.start {
            self.before_step = pos;
        } else if pos >= RECOVERED_M {
            self.over_after_step = Some(t);
        }
    }

    /// The time from the step until the error stays under [`RECOVERED_M`] in a run that
    /// ended at `last_t` s with the error `last_pos`, m, or why there is none.
    fn time(&self, last_t: f64, last_pos: f64, dt: f64) -> Result<f64, String> {
        let (start, mm) = (self.start, RECOVERED_M * 1e3);
        if last_t < start || self.before_step.is_nan() {
            Err(format!(
                "the run ended before the disturbance step at {start} s"
            ))
        } else if self.before_step >= RECOVERED_M {
            Err(format!(
                "the position error was {:.1} mm when the step came, not under {mm} mm",
                self.before_step * 1e3
            ))
        } else if last_pos >= RECOVERED_M {
            Err(format!(
                "the position error was not back under {mm} mm at the end"
            ))
        } else {
            Ok(self.over_after_step.map_or(0.0, |t| t - start + dt))
        }
    }
}

/// [`Summary::chattering_index`]: the side forces' 50 ms low-pass over the whole run, and
/// the mean square of what it leaves, both sides averaged, over the steady window.
#[derive(Default)]
struct Chattering {
    lp: [f32; 2],
    hp: Mean,
}

impl Chattering {
    fn push(&mut self, f: [f32; 2], dt: f32, steady: bool) {
        self.lp = [
            low_pass(self.lp[0], f[0], CHATTER_TAU_S, dt),
            low_pass(self.lp[1], f[1], CHATTER_TAU_S, dt),
        ];
        if steady {
            let hp = ((f[0] - self.lp[0]).powi(2) + (f[1] - self.lp[1]).powi(2)) / 2.0;
            self.hp.push(hp as f64);
        }
    }
}

/// [`Summary::steady_crab_floor_rad`]: the crab angle's trailing moving average over the
/// moving rows (fewer at the start), and its mean square over the steady window's.
struct CrabFloor {
    window: VecDeque<f64>,
    len: usize,
    sum: f64,
    sq: Mean,
}

impl CrabFloor {
    fn new(rate_hz: f64) -> Self {
        let len = ((CRAB_AVERAGE_S * rate_hz).round() as usize).max(1);
        Self {
            window: VecDeque::with_capacity(len + 1),
            len,
            sum: 0.0,
            sq: Mean::default(),
        }
    }

    /// A row with the COG's lateral speed `lateral` and forward speed `vx`, m/s.
    fn push(&mut self, lateral: f64, vx: f64, steady: bool) {
        if vx.abs() < CRAB_MIN_SPEED_MPS {
            return;
        }
        let crab = lateral.atan2(vx);
        self.sum += crab;
        self.window.push_back(crab);
        if self.window.len() > self.len {
            self.sum -= self.window.pop_front().unwrap_or(0.0);
        }
        if steady {
            let avg = self.sum / self.window.len() as f64;
            self.sq.push(avg * avg);
        }
    }
}

/// [`Summary::steady_stick_slip_cycles`], a tick at a time.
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
