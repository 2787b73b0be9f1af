//! Branch-free arithmetic over the eight wheels, written so that the compiler vectorises it.
//!
//! The step does the same work for every wheel; laid out as loops over `[f64; WHEELS]` whose
//! bodies have no calls, no data-dependent branches and no bounds checks, it runs four wheels per
//! instruction on a CPU with 256-bit vectors. libm's `sin`, `cos` and `atan` are calls the loop
//! cannot vectorise, so this module carries its own, each within a few units in the last place of
//! libm's (tests below check them against libm over their whole range), with every branch
//! written as a selection between two computed values.
//!
//! Nothing here uses fused multiply-add or reorders a sum: the results are the same bits whether
//! a loop runs in vector registers or one value at a time, on any x86-64, so the model's
//! determinism does not depend on the machine.

use crate::WHEELS;

/// One value per wheel.
pub type Lanes = [f64; WHEELS];

/// `π/2` split in two (Cody and Waite): the high part has 33 significant bits, so its product
/// with any multiple below 2^20 is exact and the reduction loses no digits.
const PIO2_HI: f64 = 1.570_796_326_734_125_6;
const PIO2_LO: f64 = 6.077_100_506_506_192e-11;
const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;

/// Sine and cosine, for arguments within a million radians (the wheel angles, the body's roll
/// and pitch, and through [`sin_cos_unbounded`] its yaw).
///
/// The argument is reduced by the nearest multiple `k` of `π/2` to `|r| <= π/4`, where
/// [`sin_cos_reduced`] applies, and the quadrant `k mod 4` picks the sign and which of the two
/// series is which.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if !needs_reduction(x) {
        return sin_cos_reduced(x);
    }
    let k = (x * FRAC_2_PI).round();
    let r = (x - k * PIO2_HI) - k * PIO2_LO;
    let (s, c) = sin_cos_reduced(r);
    // Quadrant 0..=3 as a float: k − 4·floor(k/4).
    let q = k - 4.0 * (k * 0.25).floor();
    let odd = q == 1.0 || q == 3.0;
    let (sin_r, cos_r) = if odd { (c, s) } else { (s, c) };
    let sin_neg = q >= 2.0;
    let cos_neg = q == 1.0 || q == 2.0;
    (
        if sin_neg { -sin_r } else { sin_r },
        if cos_neg { -cos_r } else { cos_r },
    )
}

/// Below this magnitude [`sin_cos_unbounded`] is [`sin_cos`]: the reduction is exact while the
/// multiple of `π/2` is below 2^20 (see [`PIO2_HI`]), which holds up to about 1.6 million rad.
const SIN_COS_LIMIT: f64 = 1.0e6;

/// Sine and cosine of any `x`: [`sin_cos`] within a million radians (the yaw of a vehicle that
/// has turned 160 000 times), libm's beyond it and for non-finite `x`. The step takes the yaw's
/// this way: a libm call cost it about 20 ns (much of it libm saving and restoring the rounding
/// mode), and libm's last bit may differ between its builds for different CPUs, where this
/// series gives the same bits on every x86-64.
#[inline(always)]
pub fn sin_cos_unbounded(x: f64) -> (f64, f64) {
    if x.abs() < SIN_COS_LIMIT {
        sin_cos(x)
    } else {
        x.sin_cos()
    }
}

/// Whether [`sin_cos`] reduces `x` at all: if not, it is [`sin_cos_reduced`] of `x` (and
/// returns early: the branch is for single calls, which the body's roll and pitch take; the
/// vectorised [`sin_cos_lanes`] takes the short path for all eight values without one).
#[inline(always)]
fn needs_reduction(x: f64) -> bool {
    (x * FRAC_2_PI).abs() >= 0.5
}

/// Sine and cosine for `|r| <= π/4`: `r + r·z·S(z)` and `1 + z·C(z)`, `z = r²`, with `S` and
/// `C` the Chebyshev fits of degree 5 and 6 of `(sin(√z)/√z − 1)/z` and `(cos(√z) − 1)/z` on
/// `[0, (π/4)²]` (fitted in 50-digit arithmetic with mpmath's `chebyfit`; their errors there,
/// 1e-17 and 1e-19, are below the rounding of the sums), evaluated by Estrin's scheme (pairs,
/// then pairs of pairs) so that the steps do not all wait on one another.
#[inline(always)]
fn sin_cos_reduced(r: f64) -> (f64, f64) {
    let z = r * r;
    let z2 = z * z;
    let z4 = z2 * z2;
    let s = {
        let a = -0.166_666_666_666_666_66 + z * 0.008_333_333_333_330_948;
        let b = -0.000_198_412_698_367_585_74 + z * 2.755_731_610_255_244e-6;
        let c = -2.505_113_184_500_362_4e-8 + z * 1.591_812_929_486_660_8e-10;
        r + r * z * ((a + z2 * b) + z4 * c)
    };
    let c = {
        let a = -0.5 + z * 0.041_666_666_666_666_64;
        let b = -0.001_388_888_888_888_077_5 + z * 2.480_158_729_369_346e-5;
        let c = -2.755_731_556_634_189_5e-7 + z * 2.087_588_673_804_705_2e-9;
        let d = -1.136_799_865_402_249_4e-11;
        1.0 + z * ((a + z2 * b) + z4 * (c + z2 * d))
    };
    (s, c)
}

/// [`sin_cos`] of eight values. Angles within `±π/4` (the wheel angles of any vehicle whose
/// steering stops are within 45 degrees) take the short path in vectors; any others are then
/// redone one at a time. The same bits as eight calls of [`sin_cos`].
#[inline(always)]
pub fn sin_cos_lanes(x: &Lanes, sin: &mut Lanes, cos: &mut Lanes) {
    let mut far = false;
    for w in 0..WHEELS {
        (sin[w], cos[w]) = sin_cos_reduced(x[w]);
        far |= needs_reduction(x[w]);
    }
    if far {
        for w in 0..WHEELS {
            if needs_reduction(x[w]) {
                (sin[w], cos[w]) = sin_cos(x[w]);
            }
        }
    }
}

/// `tan(π/8)`: the reduced argument of [`atan`] lies within it.
const TAN_PI_8: f64 = 0.414_213_562_373_095_03;
const FRAC_PI_4: f64 = std::f64::consts::FRAC_PI_4;
const FRAC_PI_2: f64 = std::f64::consts::FRAC_PI_2;

/// Arctangent of any `x` (±∞ gives ±π/2, NaN stays NaN).
///
/// `|x| > 1` is folded to `1/|x|` (`atan x = π/2 − atan(1/x)`), then values above `tan(π/8)` to
/// `(t − 1)/(t + 1)` (`atan t = π/4 + atan((t − 1)/(t + 1))`), leaving `|t| <= tan(π/8)` for
/// [`atan_reduced`].
#[inline(always)]
pub fn atan(x: f64) -> f64 {
    let a = x.abs();
    let folded = a > 1.0;
    let t = if folded { 1.0 / a } else { a };
    let shifted = t > TAN_PI_8;
    let t = if shifted { (t - 1.0) / (t + 1.0) } else { t };
    let r = atan_reduced(t);
    let r = if shifted { FRAC_PI_4 + r } else { r };
    let r = if folded { FRAC_PI_2 - r } else { r };
    r.copysign(x)
}

/// `atan t` for `|t| <= tan(π/8)`: `t + t·z·P(z)`, `z = t²`, with `P` the degree-10 Chebyshev
/// fit of `(atan(√z)/√z − 1)/z` on `[0, tan²(π/8)]` (fitted in 50-digit arithmetic with
/// mpmath's `chebyfit`; its error, 3e-17, is below the rounding of the sum), evaluated by
/// Estrin's scheme.
#[inline(always)]
fn atan_reduced(t: f64) -> f64 {
    let z = t * t;
    let z2 = z * z;
    let z4 = z2 * z2;
    let z8 = z4 * z4;
    let c01 = -0.333_333_333_333_333_3 + z * 0.199_999_999_999_955_2;
    let c23 = -0.142_857_142_846_665_42 + z * 0.111_111_110_152_563_61;
    let c45 = -0.090_909_045_781_239_03 + z * 0.076_921_831_908_260_87;
    let c67 = -0.066_645_114_479_819_48 + z * 0.058_581_489_128_022_1;
    let c89 = -0.050_854_497_379_402_6 + z * 0.039_231_658_295_587_19;
    let c10 = -0.019_176_887_119_062_26;
    let p = (c01 + z2 * c23) + z4 * (c45 + z2 * c67) + z8 * (c89 + z2 * c10);
    t + t * z * p
}

/// Whether [`atan`] of `x` is more than [`atan_reduced`] of `|x|` (NaN counts as more).
#[inline(always)]
fn beyond_reduced_atan(x: f64) -> bool {
    x.abs().partial_cmp(&TAN_PI_8) != Some(std::cmp::Ordering::Less) && x.abs() != TAN_PI_8
}

/// [`atan`] of eight values: within `±tan(π/8)` (slip angles up to 22.5 degrees) the short
/// path in vectors, any others then one at a time; the same bits as eight calls of [`atan`].
#[inline(always)]
pub fn atan_lanes(x: &Lanes) -> Lanes {
    let mut out: Lanes = [0.0; WHEELS];
    let mut far = false;
    for w in 0..WHEELS {
        out[w] = atan_reduced(x[w].abs()).copysign(x[w]);
        far |= beyond_reduced_atan(x[w]);
    }
    if far {
        for w in 0..WHEELS {
            if beyond_reduced_atan(x[w]) {
                out[w] = atan(x[w]);
            }
        }
    }
    out
}

/// `1.5·2^52`: added to a whole float of magnitude below 2^51, it leaves the number in the low
/// bits of the sum's mantissa.
const WHOLE_TO_BITS: f64 = 6_755_399_441_055_744.0;

/// A whole float from 0 to `u32::MAX` as an index, by the bits of `x + 1.5·2^52`: an addition
/// and a move that a loop does four at a time in vectors, where `as usize` (saturating, and
/// NaN to zero) takes a dozen scalar instructions per value. Other values give some index,
/// which the caller bounds.
#[inline(always)]
pub fn whole_to_index(x: f64) -> usize {
    (x + WHOLE_TO_BITS).to_bits() as u32 as usize
}

/// The larger of `a` and `b`, and `b` if either is not a number: one instruction (`maxpd`),
/// where `f64::max`'s promise to pass over a NaN costs three in vectors.
#[inline(always)]
pub fn max(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// The smaller of `a` and `b`, and `b` if either is not a number (`minpd`; see [`max`]).
#[inline(always)]
pub fn min(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

/// `x` held within `[lo, hi]` (`lo` if it is not a number), by [`max`] and [`min`].
#[inline(always)]
pub fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    min(max(x, lo), hi)
}

/// The sum of eight values in a fixed order (pairwise, as two vectors of four would add), so
/// that it is the same bits however it is compiled.
///
/// On x86-64 written in its baseline's two-wide vectors (SSE2), the same additions in the same
/// order: left to the compiler, the sums of a step with a ground (whose arrays it keeps in
/// memory) came out as seven scalar additions each, fifty instructions a step more than the
/// flat step's.
#[inline(always)]
pub fn sum(a: &Lanes) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{
            _mm_add_pd, _mm_add_sd, _mm_cvtsd_f64, _mm_set_pd, _mm_unpackhi_pd,
        };
        // (a0 + a4, a1 + a5) and (a2 + a6, a3 + a7), then their sum (b0 + b2, b1 + b3), then
        // its two halves added.
        // SAFETY: SSE2 is part of every x86-64 processor (the target's baseline).
        unsafe {
            let p = _mm_add_pd(_mm_set_pd(a[1], a[0]), _mm_set_pd(a[5], a[4]));
            let q = _mm_add_pd(_mm_set_pd(a[3], a[2]), _mm_set_pd(a[7], a[6]));
            let r = _mm_add_pd(p, q);
            _mm_cvtsd_f64(_mm_add_sd(r, _mm_unpackhi_pd(r, r)))
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let b = [a[0] + a[4], a[1] + a[5], a[2] + a[6], a[3] + a[7]];
        (b[0] + b[2]) + (b[1] + b[3])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Units in the last place between `got` and `want`, measured at `want`'s magnitude.
    fn ulps(got: f64, want: f64) -> f64 {
        if got == want {
            return 0.0;
        }
        let ulp = f64::EPSILON * want.abs().max(f64::MIN_POSITIVE);
        (got - want).abs() / ulp
    }

    #[test]
    fn sin_cos_match_libm() {
        let mut worst: f64 = 0.0;
        let n: i32 = 200_000;
        for i in -n..=n {
            // Wheel angles, roll and pitch: a few radians; beyond, to 100 rad.
            let x = f64::from(i) * 5e-5 * if i32::abs(i) > n / 2 { 20.0 } else { 1.0 };
            let (s, c) = sin_cos(x);
            let (ls, lc) = x.sin_cos();
            // Absolute error in units of 2^-52: what matters beside a value near 1.
            worst = worst.max((s - ls).abs().max((c - lc).abs()) / f64::EPSILON);
        }
        // Yaw-sized arguments, up to where the unbounded version hands over to libm, and past.
        let mut x = 100.0;
        while x < 1e7 {
            for v in [x, -x] {
                let (s, c) = sin_cos_unbounded(v);
                let (ls, lc) = v.sin_cos();
                worst = worst.max((s - ls).abs().max((c - lc).abs()) / f64::EPSILON);
            }
            x *= 1.000_3;
        }
        assert!(sin_cos_unbounded(f64::NAN).0.is_nan());
        assert!(sin_cos_unbounded(f64::INFINITY).1.is_nan());
        eprintln!("sin_cos: worst absolute difference {worst} eps");
        assert!(worst <= 2.0, "sin_cos worst {worst} eps");
        // Exact where the quadrants meet, and odd/even.
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        let (s, c) = sin_cos(-0.3);
        let (s2, c2) = sin_cos(0.3);
        assert_eq!((s, c), (-s2, c2));
    }

    #[test]
    fn atan_matches_libm() {
        let mut worst: f64 = 0.0;
        let mut x = 1e-12;
        while x < 1e12 {
            for v in [x, -x] {
                worst = worst.max(ulps(atan(v), v.atan()));
            }
            x *= 1.000_01;
        }
        eprintln!("atan: worst {worst} ulp");
        assert!(worst <= 2.0, "atan worst {worst} ulp");
        assert_eq!(atan(0.0), 0.0);
        assert_eq!(atan(f64::INFINITY), FRAC_PI_2);
        assert_eq!(atan(f64::NEG_INFINITY), -FRAC_PI_2);
        assert!(atan(f64::NAN).is_nan());
    }

    /// The eight-lane versions give the same bits as the single ones, on both of their paths.
    #[test]
    fn lanes_equal_single_calls() {
        let xs: Lanes = [0.0, -0.1, 0.3, 0.78, -0.785, FRAC_PI_4, 1.2, -40.0];
        let (mut s, mut c) = ([0.0; WHEELS], [0.0; WHEELS]);
        for input in [xs, xs.map(|x| x * 0.5)] {
            sin_cos_lanes(&input, &mut s, &mut c);
            let a = atan_lanes(&input);
            for w in 0..WHEELS {
                assert_eq!((s[w], c[w]), sin_cos(input[w]), "sin_cos({})", input[w]);
                assert_eq!(
                    a[w].to_bits(),
                    atan(input[w]).to_bits(),
                    "atan({})",
                    input[w]
                );
            }
        }
        assert!(atan_lanes(&[f64::NAN; WHEELS])[0].is_nan());
    }

    #[test]
    fn whole_floats_become_their_index() {
        for i in [0_u32, 1, 2, 4095, 4096, 6143, 1 << 20, u32::MAX] {
            assert_eq!(whole_to_index(f64::from(i)), i as usize);
        }
    }

    #[test]
    fn sum_is_the_pairwise_sum() {
        let a = [1.0, 1e16, -1e16, 2.0, 3.0, 4.0, 5.0, 6.0];
        assert_eq!(
            sum(&a),
            ((1.0 + 3.0) + (-1e16 + 5.0)) + ((1e16 + 4.0) + (2.0 + 6.0))
        );
    }
}
