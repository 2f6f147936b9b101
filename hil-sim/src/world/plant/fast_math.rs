//! The fast math of the `full` plant's derivative: tanh of many elements at once without a
//! branch, and the heading's (sin, cos) advanced by a small turn.

/// tanh of every element, each from e^2x = 2^k P(r) / P(-r): y = 2x = k ln 2 + r with
/// |r| <= ln 2 / 2, and P the [6/6] Padé approximant of e^r (its error there is under 2e-19),
/// split into its even and odd parts P = E + O. With a = 2^k put into the exponent bits,
/// tanh x = ((a - 1) E + (a + 1) O) / ((a + 1) E + (a - 1) O): one division and a chain of
/// five products (the derivative waits on the chain's length; a Taylor series of e^r to the
/// same accuracy is 13 dependent steps), without branches, so that the compiler runs the
/// elements two at a time (SSE2). Within a few ulp of libm's tanh, relative near 0 (there
/// a = 1 and it is O / E) and absolute elsewhere; NaN stays NaN; exactly +-1 past
/// |x| = 19.1, clamped there (a - 1 and a + 1 round to a: the rolling resistance's
/// tanh(r omega / 0.01 m/s) is there whenever the wheel turns).
pub(super) fn tanh_all<const K: usize>(x: [f64; K]) -> [f64; K] {
    // 1.5 * 2^52: adding it rounds to an integer, which then sits in the low mantissa bits
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    // ln 2 in two parts, the first with its low bits zero, so that k ln2_hi is exact
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    let mut out = [0.0; K];
    for (o, &x) in out.iter_mut().zip(&x) {
        // clamp passes NaN through
        let y = 2.0 * x.clamp(-TANH_SATURATED, TANH_SATURATED);
        let t = y * std::f64::consts::LOG2_E + SHIFTER;
        let k = t - SHIFTER;
        let r = (y - k * LN2_HI) - k * LN2_LO;
        let s = r * r;
        // P(r) = 1 + r/2 + 5r^2/44 + r^3/66 + r^4/792 + r^5/15840 + r^6/665280
        let even = 1.0 + s * (5.0 / 44.0 + s * (1.0 / 792.0 + s * (1.0 / 665_280.0)));
        let odd = r * (0.5 + s * (1.0 / 66.0 + s * (1.0 / 15_840.0)));
        let ki = t.to_bits().wrapping_sub(SHIFTER.to_bits()) as i64;
        let a = f64::from_bits(((ki + 1023) as u64) << 52);
        *o = ((a - 1.0) * even + (a + 1.0) * odd) / ((a + 1.0) * even + (a - 1.0) * odd);
    }
    out
}

/// Past this |x|, [`tanh_all`] gives exactly +-1.
pub(super) const TANH_SATURATED: f64 = 19.1;

/// (sin, cos) of theta_0 + delta from those of theta_0: for |delta| under 0.02 rad (a
/// stage's turn within a plant step, under 20 rad/s x 1 ms) by the angle sum with the
/// Taylor series of delta to degree 8 (the remainder delta^9 / 9! is under 2e-21), else
/// from `sin_cos`.
pub(super) fn turned(theta_0: f64, (sn, cs): (f64, f64), delta: f64) -> (f64, f64) {
    if delta.abs() >= 0.02 {
        return (theta_0 + delta).sin_cos();
    }
    let d2 = delta * delta;
    let sin_d =
        delta * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 * (1.0 - d2 / 72.0))));
    let cos_d = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)));
    (sn * cos_d + cs * sin_d, cs * cos_d - sn * sin_d)
}
