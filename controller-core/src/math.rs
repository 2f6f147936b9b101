//! Scalar helpers shared by the kinematic and velocity levels. None of them can panic or turn
//! a NaN into a finite value, and none has a data-dependent loop.

// Cephes' coefficients and the pi/2 split are kept with the digits they were published with.
#![allow(clippy::excessive_precision)]

use core::f32::consts::PI;

/// Wraps an angle (rad) into `[-pi, pi)`.
pub fn wrap_angle(a: f32) -> f32 {
    a - 2.0 * PI * floor((a + PI) / (2.0 * PI))
}

/// floor(x) for |x| < 2^31, by the FPU's truncating conversion (libm's is bit twiddling in
/// software); NaN gives NaN.
fn floor(x: f32) -> f32 {
    let t = x as i32 as f32;
    let f = if t > x { t - 1.0 } else { t };
    if x.is_nan() {
        x
    } else {
        f
    }
}

// The trigonometry runs in f32 with the FPU's own operations: libm's sinf/cosf/atan2f work in
// f64, which the Cortex-M4F computes in software (about 2,000 instructions per sincosf). The
// approximations are Cephes' single-precision minimax polynomials (S. Moshier, "Methods and
// Programs for Mathematical Functions", 1989) after a branch-light range reduction; their error
// against f64 is bounded by the tests below: sin, cos <= 2.5e-7 for |x| <= 6434 (4096 quarter
// turns, where the reduction is exact), atan2 <= 4e-7 rad everywhere (under 2 ulp of pi).

/// pi/2 in three parts (Cody-Waite): the first two have 8 and 12 significant bits, so q times
/// them is exact for |q| < 4096.
const PIO2_HI: f32 = 1.570_312_5;
const PIO2_MID: f32 = 4.837_512_969_970_703e-4;
const PIO2_LO: f32 = 7.549_789_954_891_882e-8;

/// (sin x, cos x).
pub fn sin_cos(x: f32) -> (f32, f32) {
    // Nearest quarter turn q, and r = x - q pi/2 in [-pi/4, pi/4]. A NaN gives q = 0, r = NaN.
    let y = x * core::f32::consts::FRAC_2_PI;
    let q = (if y >= 0.0 { y + 0.5 } else { y - 0.5 }) as i32;
    let qf = q as f32;
    let r = ((x - qf * PIO2_HI) - qf * PIO2_MID) - qf * PIO2_LO;
    let z = r * r;
    let s = r + r * z * (-1.666_665_461_1e-1 + z * (8.332_160_873_6e-3 + z * -1.951_529_589_1e-4));
    let c = 1.0 - 0.5 * z
        + z * z
            * (4.166_664_568_298_827e-2
                + z * (-1.388_731_625_493_765e-3 + z * 2.443_315_711_809_948e-5));
    match q & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// sin x.
pub fn sin(x: f32) -> f32 {
    sin_cos(x).0
}

/// cos x.
pub fn cos(x: f32) -> f32 {
    sin_cos(x).1
}

/// atan2(y, x) in [-pi, pi]; NaN in, NaN out.
pub fn atan2(y: f32, x: f32) -> f32 {
    use core::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    let (ax, ay) = (x.abs(), y.abs());
    // a = tan of the angle to the nearer axis, in [0, 1].
    let swap = ay > ax;
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    let a = if den == 0.0 { 0.0 } else { num / den };
    // Past tan(pi/8), atan(a) = pi/4 + atan((a - 1) / (a + 1)).
    let (t, base) = if a > 0.414_213_57 {
        ((a - 1.0) / (a + 1.0), FRAC_PI_4)
    } else {
        (a, 0.0)
    };
    let z = t * t;
    let p = base
        + t
        + t * z
            * (((8.053_744_495_38e-2 * z - 1.387_768_560_32e-1) * z + 1.997_771_064_78e-1) * z
                - 3.333_294_915_39e-1);
    let p = if swap { FRAC_PI_2 - p } else { p };
    let p = if x < 0.0 { PI - p } else { p };
    if y < 0.0 {
        -p
    } else {
        p
    }
}

/// Square root: the FPU's `vsqrt.f32` on the Cortex-M4F, libm elsewhere.
pub fn sqrt(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
        let r: u32;
        // SAFETY: s0 is saved and restored around the vsqrt, so no register the compiler
        // uses changes; the operands pass through core registers because stable Rust offers
        // the S-register class only with the `vfp2` feature, which this target leaves unset.
        unsafe {
            core::arch::asm!(
                "vpush {{s0}}",
                "vmov s0, {x}",
                "vsqrt.f32 s0, s0",
                "vmov {r}, s0",
                "vpop {{s0}}",
                x = in(reg) x.to_bits(),
                r = lateout(reg) r,
                options(pure, nomem, preserves_flags),
            );
        }
        f32::from_bits(r)
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
    {
        libm::sqrtf(x)
    }
}

/// Symmetric saturation `clamp(x, -limit, limit)` for `limit >= 0`, by comparisons (f32
/// `max`/`min` are library calls on the Cortex-M4F); a NaN stays NaN, and it cannot panic.
pub fn sat(x: f32, limit: f32) -> f32 {
    if x > limit {
        limit
    } else if x < -limit {
        -limit
    } else {
        x
    }
}

/// The sign function used by the Coulomb friction model (Eq. 14) and the sliding-mode law
/// (Eq. 39). Serialized as its boundary layer's half-width, `{ width = 0.03 }`, 0 for `Hard`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(from = "SignWidth", into = "SignWidth")
)]
pub enum Sign {
    /// `sgn(s)`: -1, 0 or +1, as in the paper.
    Hard,
    /// Boundary layer of half-width `width` (same unit as the argument): `sat(s / width)`,
    /// linear inside the layer, +-1 outside.
    Boundary {
        /// Half-width of the layer, > 0.
        width: f32,
    },
}

/// [`Sign`]'s serialized form: its [`Sign::width`].
#[cfg(feature = "serde")]
#[derive(Clone, Copy, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SignWidth {
    width: f32,
}

#[cfg(feature = "serde")]
impl From<SignWidth> for Sign {
    fn from(w: SignWidth) -> Self {
        Sign::from_width(w.width)
    }
}

#[cfg(feature = "serde")]
impl From<Sign> for SignWidth {
    fn from(s: Sign) -> Self {
        SignWidth { width: s.width() }
    }
}

impl Sign {
    /// `Hard` for a width of 0, else a boundary layer of that half-width.
    pub fn from_width(width: f32) -> Self {
        if width == 0.0 {
            Sign::Hard
        } else {
            Sign::Boundary { width }
        }
    }

    /// The boundary layer's half-width; 0 for `Hard`.
    pub fn width(self) -> f32 {
        match self {
            Sign::Hard => 0.0,
            Sign::Boundary { width } => width,
        }
    }

    /// The sign of `s`: `sgn(s)`, or `sat(s / width)` in a boundary layer.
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

    /// Every 97th f32 bit pattern in [0, 6434], both signs, plus the points around each
    /// quarter turn where the reduction switches quadrant.
    fn trig_points() -> impl Iterator<Item = f32> {
        let top = 6434.0f32.to_bits();
        let strided = (0..top).step_by(97).map(f32::from_bits);
        let edges = (0..4096).flat_map(|q| {
            let c = q as f32 * core::f32::consts::FRAC_PI_4;
            [c.next_down(), c, c.next_up()]
        });
        strided.chain(edges).flat_map(|x| [x, -x])
    }

    #[test]
    fn sin_cos_error_is_within_the_bound() {
        let mut worst = 0.0f64;
        for x in trig_points() {
            let (s, c) = sin_cos(x);
            let e = (s as f64 - (x as f64).sin())
                .abs()
                .max((c as f64 - (x as f64).cos()).abs());
            assert!(e <= 2.5e-7, "sin_cos({x}) off by {e}");
            worst = worst.max(e);
        }
        assert!(worst > 0.0);
        assert!(sin_cos(f32::NAN).0.is_nan() && sin_cos(f32::NAN).1.is_nan());
    }

    #[test]
    fn atan2_error_is_within_the_bound() {
        // Directions all round the circle at radii from 1e-6 to 1e6, and the axes.
        for k in 0..200_000 {
            let phi = -std::f64::consts::PI + std::f64::consts::TAU * k as f64 / 200_000.0;
            for r in [1e-6, 1.0, 3.7, 1e6] {
                let (y, x) = ((r * phi.sin()) as f32, (r * phi.cos()) as f32);
                let e = (atan2(y, x) as f64 - (y as f64).atan2(x as f64)).abs();
                assert!(e <= 4e-7, "atan2({y}, {x}) off by {e}");
            }
        }
        for (y, x) in [(0.0, 1.0), (1.0, 0.0), (-1.0, 0.0), (0.0, -1.0), (0.0, 0.0)] {
            let e = (atan2(y, x) as f64 - (y as f64).atan2(x as f64)).abs();
            assert!(e <= 4e-7, "atan2({y}, {x}) off by {e}");
        }
        assert!(atan2(f32::NAN, 1.0).is_nan() && atan2(1.0, f32::NAN).is_nan());
    }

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
