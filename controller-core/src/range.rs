//! The one range check of configuration values, with one wording: controller-core's own
//! ([`crate::ControllerConfig::validate`]), the firmware application's, and hil-sim's table of
//! scenario keys use it.

use core::fmt;

/// One end of a [`Range`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Edge<T> {
    /// The end itself is allowed.
    In(T),
    /// Values up to the end, not the end itself.
    Ex(T),
}

/// The finite values a number may take: between two ends, either of them absent (no bound on
/// that side). NaN and the infinities are never in a range.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Range<T> {
    /// The lower end.
    pub min: Option<Edge<T>>,
    /// The upper end.
    pub max: Option<Edge<T>>,
}

impl<T: Copy + PartialOrd + Into<f64>> Range<T> {
    /// Between `min` and `max`.
    pub const fn new(min: Edge<T>, max: Edge<T>) -> Self {
        Self {
            min: Some(min),
            max: Some(max),
        }
    }

    /// From `min` up.
    pub const fn from(min: Edge<T>) -> Self {
        Self {
            min: Some(min),
            max: None,
        }
    }

    /// Whether `x` is finite and within both ends.
    pub fn contains(&self, x: T) -> bool {
        let above = match self.min {
            None => true,
            Some(Edge::In(m)) => x >= m,
            Some(Edge::Ex(m)) => x > m,
        };
        let below = match self.max {
            None => true,
            Some(Edge::In(m)) => x <= m,
            Some(Edge::Ex(m)) => x < m,
        };
        x.into().is_finite() && above && below
    }
}

impl Range<f32> {
    /// Finite and > 0.
    pub const POSITIVE: Self = Self::from(Edge::Ex(0.0));
    /// Finite and >= 0.
    pub const NON_NEGATIVE: Self = Self::from(Edge::In(0.0));

    /// `Err` naming `field` unless `value` is in this range.
    pub fn check(&self, field: &'static str, value: f32) -> Result<(), ConfigError> {
        if self.contains(value) {
            Ok(())
        } else {
            Err(ConfigError {
                field,
                value,
                must: *self,
            })
        }
    }
}

/// A bound as people write it: 1e6 rather than 1000000.
struct Number(f64);

impl fmt::Display for Number {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = libm::fabs(self.0);
        let log = libm::log10(a);
        if a >= 1e5 && log == libm::trunc(log) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// `in [a, b]`, `in (a, b]`, `> a`, `>= a`, `<= b`, or `finite`.
impl<T: Copy + Into<f64>> fmt::Display for Range<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = |x: T| Number(x.into());
        match (self.min, self.max) {
            (None, None) => write!(f, "finite"),
            (Some(Edge::In(a)), None) => write!(f, ">= {}", n(a)),
            (Some(Edge::Ex(a)), None) => write!(f, "> {}", n(a)),
            (None, Some(Edge::In(b))) => write!(f, "<= {}", n(b)),
            (None, Some(Edge::Ex(b))) => write!(f, "< {}", n(b)),
            (Some(lo), Some(hi)) => {
                let (open, a) = match lo {
                    Edge::In(a) => ('[', a),
                    Edge::Ex(a) => ('(', a),
                };
                let (close, b) = match hi {
                    Edge::In(b) => (']', b),
                    Edge::Ex(b) => (')', b),
                };
                write!(f, "in {open}{}, {}{close}", n(a), n(b))
            }
        }
    }
}

/// A configuration value out of its range.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ConfigError {
    /// Its path in its configuration (`vehicle.m`, `velocity_law.rho_v`, `dt`).
    pub field: &'static str,
    /// The value.
    pub value: f32,
    /// Where it must be.
    pub must: Range<f32>,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {}: must be {}", self.field, self.value, self.must)
    }
}

impl core::error::Error for ConfigError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_and_closed_ends_are_told_apart_and_nan_is_in_no_range() {
        let r = Range::new(Edge::Ex(-1.0f64), Edge::In(10.0));
        assert!(!r.contains(-1.0) && r.contains(-0.999) && r.contains(10.0) && !r.contains(10.001));
        assert!(
            !r.contains(f64::NAN) && !Range::<f64>::from(Edge::In(0.0)).contains(f64::INFINITY)
        );
        assert_eq!(r.to_string(), "in (-1, 10]");
        assert_eq!(
            Range::new(Edge::In(0.0f64), Edge::In(1e12)).to_string(),
            "in [0, 1e12]"
        );
        assert_eq!(Range::POSITIVE.to_string(), "> 0");
        let e = Range::POSITIVE.check("vehicle.m", -1.0).unwrap_err();
        assert_eq!(e.to_string(), "vehicle.m = -1: must be > 0");
        assert!(Range::NON_NEGATIVE.check("vehicle.d", 0.0).is_ok());
    }
}
