//! Fast approximations of elementary functions in plain arithmetic (no
//! call, no branch), so that loops over lanes vectorize: [`exp_polynomial`]
//! (within 2 ulp of the C library's `exp`) for the lanes of `lanes`,
//! `opensim4::lanes` and the vectorized Newton iteration of
//! `equilibrium::newton`, [`ln_1p_guess`] (about 1e-12) for the
//! equilibrium's first guess, and [`ln_polynomial`] (within 1 ulp) for the
//! step-size controller of `dopri5`, which runs for every lane at once.
#![allow(clippy::manual_clamp)] // exp_polynomial: NaN-propagating selects, as in lanes

/// `exp(x)` in plain arithmetic (no call, no branch), so that loops over lanes
/// vectorizes: `x = k ln2 + r` (Cody and Waite's two-part ln2, fdlibm's
/// constants), the Taylor polynomial of degree 13 for `|r| <= ln2/2`
/// (truncation below 5e-18, evaluated by Estrin's scheme), times `2^k` built in the exponent bits. Within 2
/// ulp of the C library's `exp` on [-708, 709] (tested); arguments outside
/// are clamped (the residual only needs `exp` of values in [-708, 3]).
#[inline(always)]
pub fn exp_polynomial(x: f64) -> f64 {
    const LOG2_E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000); // 6.93147180369123816490e-01
    const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76); // 1.90821492927058770002e-10
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52: adding it rounds to an integer
    let x = if x < -708.0 {
        -708.0
    } else if x > 709.0 {
        709.0
    } else {
        x
    };
    let t = x * LOG2_E + ROUND;
    let k = t - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // Estrin's scheme (depth 4 instead of Horner's 13) for sum r^i / i!, i = 0..13
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let p01 = 1.0 + r;
    let p23 = 0.5 + r * (1.0 / 6.0);
    let p45 = 1.0 / 24.0 + r * (1.0 / 120.0);
    let p67 = 1.0 / 720.0 + r * (1.0 / 5_040.0);
    let p89 = 1.0 / 40_320.0 + r * (1.0 / 362_880.0);
    let p1011 = 1.0 / 3_628_800.0 + r * (1.0 / 39_916_800.0);
    let p1213 = 1.0 / 479_001_600.0 + r * (1.0 / 6_227_020_800.0);
    let p = (p01 + r2 * p23 + r4 * (p45 + r2 * p67)) + r8 * (p89 + r2 * p1011 + r4 * p1213);
    // the low bits of t hold k (ROUND's low 12 bits are zero): 2^k from (k + 1023) << 52
    let scale = f64::from_bits(t.to_bits().wrapping_add(1023) << 52);
    p * scale
}

/// `ln(1 + u)` for `u >= 0` to about 1e-12, in plain arithmetic (no call,
/// no branch) so that it vectorizes; for the first guess only. `1 + u =
/// m 2^k` with `m` in `[sqrt(1/2), sqrt(2))` (from the exponent bits), then
/// `ln m = 2 atanh(s)`, `s = (m - 1)/(m + 1)`, by its series to `s^13`.
#[inline(always)]
pub fn ln_1p_guess(u: f64) -> f64 {
    let v = 1.0 + u;
    let b = v.to_bits();
    let m = f64::from_bits((b & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    // the biased exponent as a float: its bits under 2^52's, minus 2^52
    let k = f64::from_bits(((b >> 52) & 0x7ff) | 0x4330_0000_0000_0000)
        - 4_503_599_627_370_496.0
        - 1023.0;
    let big = m > std::f64::consts::SQRT_2;
    let m = if big { 0.5 * m } else { m };
    let k = if big { k + 1.0 } else { k };
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let s4 = s2 * s2;
    let p = (1.0 + s2 * (1.0 / 3.0))
        + s4 * ((1.0 / 5.0 + s2 * (1.0 / 7.0))
            + s4 * ((1.0 / 9.0 + s2 * (1.0 / 11.0)) + s4 * (1.0 / 13.0)));
    k * std::f64::consts::LN_2 + 2.0 * s * p
}

/// `ln(x)` in plain arithmetic (no call, no branch), so that loops over
/// lanes vectorize: the error test's logarithm in `dopri5` (the step-size
/// controller of every lane at once, and of one muscle alone, with the same
/// bits). Within 1 ulp of the C library's `ln` for positive finite `x`
/// (subnormals included; tested), `-inf` at 0, `+inf` at `+inf`, NaN for NaN
/// and negative `x`. `x = m 2^k` with `m` in `[sqrt(1/2), sqrt(2))`, then
/// `ln m = 2 atanh(s)`, `s = (m - 1)/(m + 1)` (`|s| <= 0.1716`), by its
/// series to `s^23` (truncation below 1e-19) in fdlibm's arrangement,
/// `k ln2` in Cody and Waite's two parts.
#[inline(always)]
pub fn ln_polynomial(x: f64) -> f64 {
    const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
    const TWO54: f64 = 18_014_398_509_481_984.0; // 2^54: subnormals made normal
    let sub = x < f64::MIN_POSITIVE;
    let v = if sub { x * TWO54 } else { x };
    let b = v.to_bits();
    let m = f64::from_bits((b & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    // the biased exponent as a float: its bits under 2^52's, minus 2^52
    let e = f64::from_bits(((b >> 52) & 0x7ff) | 0x4330_0000_0000_0000) - 4_503_599_627_370_496.0;
    let k = e - if sub { 1023.0 + 54.0 } else { 1023.0 };
    let big = m > std::f64::consts::SQRT_2;
    let m = if big { 0.5 * m } else { m };
    let k = if big { k + 1.0 } else { k };
    let f = m - 1.0;
    let s = f / (m + 1.0);
    let s2 = s * s;
    let s4 = s2 * s2;
    let s8 = s4 * s4;
    // R = 2 (s^2/3 + s^4/5 + ... + s^22/23), by Estrin's scheme
    let q01 = 2.0 / 3.0 + s2 * (2.0 / 5.0);
    let q23 = 2.0 / 7.0 + s2 * (2.0 / 9.0);
    let q45 = 2.0 / 11.0 + s2 * (2.0 / 13.0);
    let q67 = 2.0 / 15.0 + s2 * (2.0 / 17.0);
    let q89 = 2.0 / 19.0 + s2 * (2.0 / 21.0);
    let q10 = 2.0 / 23.0;
    let big_r = s2 * ((q01 + s4 * q23) + s8 * ((q45 + s4 * q67) + s8 * (q89 + s4 * q10)));
    // ln m = 2s + s R with 2s = f - hfsq + s hfsq (fdlibm's arrangement: the
    // small corrections added last, to f)
    let hfsq = 0.5 * f * f;
    let r = k * LN2_HI + (f - (hfsq - (s * (hfsq + big_r) + k * LN2_LO)));
    let r = if x == 0.0 { f64::NEG_INFINITY } else { r };
    let r = if x == f64::INFINITY { f64::INFINITY } else { r };
    if x >= 0.0 {
        r
    } else {
        f64::NAN
    }
}
