//! Scalar helpers shared by the kinematic and velocity levels. None of them can panic, and
//! none of them turns a NaN into a finite value silently except `sat`, whose callers validate
//! their inputs first.

use core::f32::consts::PI;

/// Wraps an angle (rad) into `[-pi, pi)`.
pub fn wrap_angle(a: f32) -> f32 {
    a - 2.0 * PI * libm::floorf((a + PI) / (2.0 * PI))
}

/// (sin x, cos x).
pub fn sin_cos(x: f32) -> (f32, f32) {
    libm::sincosf(x)
}

/// sin x.
pub fn sin(x: f32) -> f32 {
    libm::sinf(x)
}

/// cos x.
pub fn cos(x: f32) -> f32 {
    libm::cosf(x)
}

/// atan2(y, x) in [-pi, pi].
pub fn atan2(y: f32, x: f32) -> f32 {
    libm::atan2f(y, x)
}

/// Square root.
pub fn sqrt(x: f32) -> f32 {
    libm::sqrtf(x)
}

/// Symmetric saturation `clamp(x, -limit, limit)` for `limit >= 0`, written with `max`/`min`
/// so that it can never panic.
pub fn sat(x: f32, limit: f32) -> f32 {
    x.max(-limit).min(limit)
}

/// The sign function used by the Coulomb friction model (Eq. 14) and the sliding-mode law
/// (Eq. 39).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Sign {
    /// `sgn(s)`: -1, 0 or +1, as in the paper.
    Hard,
    /// Boundary layer of half-width `width` (same unit as the argument): `sat(s / width)`,
    /// linear inside the layer, +-1 outside.
    Boundary { width: f32 },
}

impl Sign {
    pub fn of(self, s: f32) -> f32 {
        match self {
            Sign::Hard => {
                if s > 0.0 {
                    1.0
                } else if s < 0.0 {
                    -1.0
                } else {
                    0.0
                }
            }
            Sign::Boundary { width } => sat(s / width, 1.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_lands_in_range_and_keeps_the_direction() {
        for k in -20..=20 {
            let a = 0.3 + 2.0 * PI * k as f32;
            let w = wrap_angle(a);
            assert!((-PI..PI).contains(&w), "{a} -> {w}");
            assert!((w - 0.3).abs() < 1e-4, "{a} -> {w}");
        }
        assert!((wrap_angle(PI + 0.1) - (-PI + 0.1)).abs() < 1e-6);
    }

    #[test]
    fn hard_sign_and_boundary_layer() {
        assert_eq!(Sign::Hard.of(-3.0), -1.0);
        assert_eq!(Sign::Hard.of(0.0), 0.0);
        assert_eq!(Sign::Hard.of(1e-9), 1.0);
        let b = Sign::Boundary { width: 0.1 };
        assert!((b.of(0.05) - 0.5).abs() < 1e-6, "linear inside the layer");
        assert_eq!(b.of(-0.5), -1.0);
        assert_eq!(b.of(7.0), 1.0);
    }
}
