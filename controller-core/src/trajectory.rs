//! Reference trajectories. Each is a path of the reference vehicle's COG, the point that moves
//! like a unicycle (Eq. 25); the reference heading is the direction of travel, so the reference
//! obeys the ICR constraint and is admissible and persistently exciting (Eq. 22, v_d > 0).

use core::f32::consts::FRAC_PI_2;

use crate::math;

/// A reference path of the COG, evaluated in closed form (no loops, no state).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)
)]
#[non_exhaustive]
pub enum Path {
    /// Counter-clockwise circle about `center` (m) of radius `radius` (m) at `speed` (m/s),
    /// starting at polar angle `phase` (rad).
    Circle {
        /// Centre, m.
        center: [f32; 2],
        /// Radius, m.
        radius: f32,
        /// Polar angle of the start, rad.
        phase: f32,
        /// Speed, m/s.
        speed: f32,
    },
    /// Lemniscate of Gerono about `center`: x = A sin(W t), y = A/2 sin(2 W t), W = 2 pi / period;
    /// `half_width` A in m, `period` in s. Its speed stays between A W and A W sqrt(2).
    FigureEight {
        /// Centre, m.
        center: [f32; 2],
        /// Half-width A, m.
        half_width: f32,
        /// One loop, s.
        period: f32,
    },
    /// Straight line from `start` (m) along `heading` (rad) at `speed` (m/s).
    Line {
        /// Start, m.
        start: [f32; 2],
        /// Heading, rad.
        heading: f32,
        /// Speed, m/s.
        speed: f32,
    },
}

impl Path {
    /// The paper's circle (Sec. 4): radius 2.5 m about the origin, the reference COG starting
    /// at (2.5, 0) with yaw pi/2 and going counter-clockwise, at 0.5 m/s (the paper gives no
    /// speed; 0.5 m/s is a brisk walk, w_d = 0.2 rad/s, one lap in 31.4 s).
    pub const PAPER_CIRCLE: Path = Path::Circle {
        center: [0.0, 0.0],
        radius: 2.5,
        phase: 0.0,
        speed: 0.5,
    };

    /// A lemniscate 5 m wide about the origin, one loop in 40 s (0.39-0.56 m/s).
    pub const FIGURE_EIGHT: Path = Path::FigureEight {
        center: [0.0, 0.0],
        half_width: 2.5,
        period: 40.0,
    };

    /// Along the world x axis from the origin at 0.5 m/s.
    pub const LINE: Path = Path::Line {
        start: [0.0, 0.0],
        heading: 0.0,
        speed: 0.5,
    };
}

impl Path {
    /// The time after which the path repeats itself, s: one lap of the circle, one loop of the
    /// figure-eight; `None` for the line, which does not repeat. In f64, from the f32 fields,
    /// so that every clock of a run ([`PathClock`]) agrees on it to the nanosecond.
    pub fn period_s(&self) -> Option<f64> {
        match *self {
            Path::Circle { radius, speed, .. } => {
                Some(core::f64::consts::TAU * f64::from(radius) / f64::from(speed))
            }
            Path::FigureEight { period, .. } => Some(f64::from(period)),
            Path::Line { .. } => None,
        }
    }
}

/// Time along a path, counted in whole control periods: exact however long the run, and
/// reduced by the path's period (its value at `t` and at `t + period` are the same), so that
/// the f32 seconds the reference is evaluated at keep sub-microsecond steps after days, where
/// `ticks as f32 * dt` loses whole periods past 2^24 ticks (4.66 h at 1 kHz).
///
/// One step is `dt` rounded to the nanosecond; the path's period too. A path whose period is
/// not longer than one step (or not finite) is counted as not repeating.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathClock {
    /// Nanoseconds since the start of the path's current period.
    in_period_ns: u64,
    step_ns: u64,
    /// `u64::MAX` for a path that does not repeat (584 years).
    period_ns: u64,
}

impl PathClock {
    /// At the start of `path`, stepped by `dt` (s) each period.
    pub fn new(path: &Path, dt: f32) -> Self {
        // `as` saturates: a negative or NaN time gives 0, a huge one u64::MAX.
        let ns = |s: f64| (s * 1e9 + 0.5) as u64;
        let step_ns = ns(f64::from(dt));
        let period_ns = path
            .period_s()
            .map(ns)
            .filter(|p| *p > step_ns)
            .unwrap_or(u64::MAX);
        Self {
            in_period_ns: 0,
            step_ns,
            period_ns,
        }
    }

    /// `ticks` periods after the start of `path`: the same as `ticks` calls of
    /// [`PathClock::advance`] (a division, for a simulator's bookkeeping rather than a control
    /// period).
    pub fn at(path: &Path, dt: f32, ticks: u64) -> Self {
        let mut c = Self::new(path, dt);
        // (ticks * step) mod period, without overflow: each factor reduced first
        let wide = u128::from(ticks) * u128::from(c.step_ns) % u128::from(c.period_ns);
        c.in_period_ns = wide as u64;
        c
    }

    /// One control period on.
    pub fn advance(&mut self) {
        self.in_period_ns += self.step_ns;
        if self.in_period_ns >= self.period_ns {
            self.in_period_ns -= self.period_ns;
        }
    }

    /// Seconds since the start of the path's current period.
    pub fn t(&self) -> f32 {
        seconds(self.in_period_ns)
    }
}

/// `ns` nanoseconds in seconds, converted in two u32 halves: the FPU converts 32-bit integers,
/// a u64 is a libcall.
pub(crate) fn seconds(ns: u64) -> f32 {
    let (hi, lo) = ((ns >> 32) as u32, ns as u32);
    (hi as f32 * 4_294_967_296.0 + lo as f32) * 1e-9
}

/// The reference at one instant.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Reference {
    /// COM pose of the reference vehicle q_d = [X_d, Y_d, theta_d], m and rad.
    pub q_d: [f32; 3],
    /// COG position of the reference vehicle q_cd (Eq. 25), m.
    pub q_cd: [f32; 2],
    /// Reference velocities eta_d = [v_d, w_d] (Eq. 22), m/s and rad/s.
    pub v_d: f32,
    /// See `v_d`.
    pub w_d: f32,
    /// Their derivatives, m/s^2 and rad/s^2.
    pub v_d_dot: f32,
    /// See `v_d_dot`.
    pub w_d_dot: f32,
}

impl Reference {
    /// At rest on the COG pose `cog` = [x, y, theta] (m, rad), for a vehicle whose COM is `d`
    /// (m) ahead of its COG: a goal's.
    pub fn at_rest(cog: [f32; 3], d: f32) -> Self {
        let (s, c) = math::sin_cos(cog[2]);
        Self {
            q_d: [cog[0] + d * c, cog[1] + d * s, cog[2]],
            q_cd: [cog[0], cog[1]],
            v_d: 0.0,
            w_d: 0.0,
            v_d_dot: 0.0,
            w_d_dot: 0.0,
        }
    }
}

/// Evaluates `path` at time `t` (s) for a vehicle whose COM is `d` (m) ahead of its COG.
pub fn reference(path: &Path, d: f32, t: f32) -> Reference {
    let (q_cd, theta_d, v_d, w_d, v_d_dot, w_d_dot) = match *path {
        Path::Circle {
            center,
            radius,
            phase,
            speed,
        } => {
            let w = speed / radius;
            let phi = phase + w * t;
            let (s, c) = math::sin_cos(phi);
            let q = [center[0] + radius * c, center[1] + radius * s];
            (q, phi + FRAC_PI_2, speed, w, 0.0, 0.0)
        }
        Path::FigureEight {
            center,
            half_width: a,
            period,
        } => {
            let w = 2.0 * core::f32::consts::PI / period;
            let (s1, c1) = math::sin_cos(w * t);
            let (s2, c2) = math::sin_cos(2.0 * w * t);
            let q = [center[0] + a * s1, center[1] + 0.5 * a * s2];
            // first, second and third derivatives of the path
            let d1 = [a * w * c1, a * w * c2];
            let d2 = [-a * w * w * s1, -2.0 * a * w * w * s2];
            let d3 = [-a * w * w * w * c1, -4.0 * a * w * w * w * c2];
            let (theta, v, wd, vd_dot, wd_dot) = unicycle_from_derivatives(d1, d2, d3);
            (q, theta, v, wd, vd_dot, wd_dot)
        }
        Path::Line {
            start,
            heading,
            speed,
        } => {
            let (s, c) = math::sin_cos(heading);
            let q = [start[0] + speed * t * c, start[1] + speed * t * s];
            (q, heading, speed, 0.0, 0.0, 0.0)
        }
    };
    let (s, c) = math::sin_cos(theta_d);
    Reference {
        q_d: [q_cd[0] + d * c, q_cd[1] + d * s, theta_d],
        q_cd,
        v_d,
        w_d,
        v_d_dot,
        w_d_dot,
    }
}

/// Heading, speed, yaw rate and their derivatives of a unicycle following a planar curve with
/// derivatives `d1`, `d2`, `d3`. The speed is floored at 1 mm/s only to keep this total; the
/// paths above never come near it.
pub(crate) fn unicycle_from_derivatives(
    d1: [f32; 2],
    d2: [f32; 2],
    d3: [f32; 2],
) -> (f32, f32, f32, f32, f32) {
    let v2 = d1[0] * d1[0] + d1[1] * d1[1];
    let v2 = if v2 > 1e-6 { v2 } else { 1e-6 };
    let v = math::sqrt(v2);
    let cross = d1[0] * d2[1] - d1[1] * d2[0];
    let dot = d1[0] * d2[0] + d1[1] * d2[1];
    let cross_dot = d1[0] * d3[1] - d1[1] * d3[0];
    let w = cross / v2;
    let w_dot = (cross_dot * v2 - 2.0 * cross * dot) / (v2 * v2);
    (math::atan2(d1[1], d1[0]), v, w, dot / v, w_dot)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::wrap_angle;

    /// Central differences of the closed forms: the analytic derivatives must agree.
    fn check_derivatives(path: Path) {
        let h = 1e-2;
        for k in 0..40 {
            let t = 0.731 * k as f32 + 0.1;
            let (r0, r1, r2) = (
                reference(&path, 0.05, t - h),
                reference(&path, 0.05, t),
                reference(&path, 0.05, t + h),
            );
            assert!(r1.v_d > 0.0, "persistently exciting");
            let vx = (r2.q_cd[0] - r0.q_cd[0]) / (2.0 * h);
            let vy = (r2.q_cd[1] - r0.q_cd[1]) / (2.0 * h);
            let (s, c) = libm::sincosf(r1.q_d[2]);
            assert!(
                (vx - r1.v_d * c).abs() < 2e-3 && (vy - r1.v_d * s).abs() < 2e-3,
                "{path:?} t={t}"
            );
            let w = wrap_angle(r2.q_d[2] - r0.q_d[2]) / (2.0 * h);
            assert!((w - r1.w_d).abs() < 2e-3, "w_d at {t}: {w} vs {}", r1.w_d);
            assert!(((r2.v_d - r0.v_d) / (2.0 * h) - r1.v_d_dot).abs() < 3e-3);
            assert!(((r2.w_d - r0.w_d) / (2.0 * h) - r1.w_d_dot).abs() < 3e-3);
        }
    }

    #[test]
    fn analytic_derivatives_agree_with_finite_differences() {
        check_derivatives(Path::PAPER_CIRCLE);
        check_derivatives(Path::FigureEight {
            center: [0.0, 0.0],
            half_width: 2.5,
            period: 40.0,
        });
        check_derivatives(Path::Line {
            start: [0.0, 0.0],
            heading: 0.3,
            speed: 0.4,
        });
    }

    /// Ticks at 1 kHz where f32 seconds fail: 2^24 ticks (the tick count's last bit), 2^13 s
    /// and 2^14 s (steps of 0.98 and 1.95 ms), the old 1e6 s limit (11.6 days), a year.
    const LONG: [u64; 6] = [
        0,
        8_192_000,
        16_384_000,
        1 << 24,
        1_000_000_000,
        31_536_000_000,
    ];

    const PATHS: [Path; 3] = [Path::PAPER_CIRCLE, Path::FIGURE_EIGHT, Path::LINE];

    #[test]
    fn the_clock_advances_by_exactly_one_period_each_tick_for_a_year() {
        let dt = 1e-3;
        for path in PATHS {
            for start in LONG {
                let mut c = PathClock::at(&path, dt, start);
                for k in 1..=3000u64 {
                    let t0 = c.t();
                    c.advance();
                    // the integer count: stepping and jumping agree to the nanosecond
                    assert_eq!(
                        c,
                        PathClock::at(&path, dt, start + k),
                        "{path:?} {start}+{k}"
                    );
                    if path.period_s().is_some() {
                        let step = c.t() - t0;
                        let wrapped = step + path.period_s().unwrap() as f32;
                        // within two f32 steps of a time under 64 s (3.8 us each)
                        let one = |s: f32| (s - dt).abs() < 8e-6;
                        assert!(one(step) || one(wrapped), "{path:?} at {start}+{k}: {step}");
                    }
                }
            }
        }
        // the line does not repeat: its time stays sub-tick up to 2,000 s, where at 0.5 m/s it
        // leaves the 1 km site of `InputLimits::DEFAULT`
        let c = PathClock::at(&Path::LINE, dt, 2_000_000);
        assert!((c.t() - 2000.0).abs() < 1.3e-4);
    }

    #[test]
    fn the_reference_after_days_is_where_the_exact_time_puts_it() {
        let dt = 1e-3;
        let Path::Circle {
            center,
            radius,
            phase,
            speed,
        } = Path::PAPER_CIRCLE
        else {
            unreachable!()
        };
        for start in LONG {
            for k in [0, 1, 2, 777] {
                let n = start + k;
                let r = reference(
                    &Path::PAPER_CIRCLE,
                    0.0,
                    PathClock::at(&Path::PAPER_CIRCLE, dt, n).t(),
                );
                // the closed form in f64 at n ms reduced by the period to the nanosecond in
                // integers: that rounding (0.1 ns a lap) is the clock's only departure from
                // the exact time, 0.1 ms a year, shared by the node and the simulator
                let c = PathClock::at(&Path::PAPER_CIRCLE, dt, n);
                let rounding =
                    (c.period_ns as f64 * 1e-9 - Path::PAPER_CIRCLE.period_s().unwrap()).abs();
                assert!(rounding < 0.5e-9);
                let t = (u128::from(n) * 1_000_000 % u128::from(c.period_ns)) as f64 * 1e-9;
                let phi = f64::from(phase) + f64::from(speed) / f64::from(radius) * t;
                let x = f64::from(center[0]) + f64::from(radius) * phi.cos();
                let y = f64::from(center[1]) + f64::from(radius) * phi.sin();
                let e = ((f64::from(r.q_cd[0]) - x).hypot(f64::from(r.q_cd[1]) - y)) as f32;
                // 10 um: the f32 evaluation's own error; `n as f32 * dt` was off by up to
                // 0.5 mm past 2^24 ticks and by 30 cm at 11.6 days
                assert!(e < 1e-5, "{e} m off at tick {n}");
                let theta = (phi + core::f64::consts::FRAC_PI_2) % core::f64::consts::TAU;
                let heading = wrap_angle(r.q_d[2] - theta as f32);
                assert!(heading.abs() < 1e-5, "{heading} rad off at tick {n}");
            }
        }
    }

    #[test]
    fn paper_circle_starts_where_the_paper_says() {
        let r = reference(&Path::PAPER_CIRCLE, 0.05, 0.0);
        assert!((r.q_cd[0] - 2.5).abs() < 1e-6 && r.q_cd[1].abs() < 1e-6);
        assert!((r.q_d[2] - FRAC_PI_2).abs() < 1e-6);
        // the COM is d ahead of the COG, along the heading
        assert!((r.q_d[1] - 0.05).abs() < 1e-6);
        let quarter = reference(&Path::PAPER_CIRCLE, 0.05, core::f32::consts::PI * 2.5);
        assert!(quarter.q_cd[0].abs() < 1e-4 && (quarter.q_cd[1] - 2.5).abs() < 1e-4);
    }
}
