//! `exp` for the density's Gaussians, in plain f64 arithmetic the compiler can vectorise.
//!
//! Sampling a moving density is dominated by `exp` (the paper's growing ring re-evaluates
//! one per grid cell per step). The platform's `exp` is an opaque call, so a row loop around
//! it runs one cell at a time; this one is a straight-line sequence of adds, multiplies and
//! integer bit operations, so the row loops in [`super::ResolvedDensity::fill_row`] compile
//! to SIMD code (2.2x faster than the row loop around the platform's `exp` with AVX2, here).
//! Every CPU evaluation of Psi (pointwise and row-wise) goes through it, so the two stay
//! bit-identical; it agrees with the correctly rounded `exp` to within 2 ulp (tested), and
//! it is deterministic across machines: only correctly rounded IEEE operations, no fused
//! multiply-adds.
//!
//! Method: `x = k ln2 + r` with `k` the nearest integer to `x / ln2` and `|r| <= ln2 / 2`
//! (Cody-Waite split of ln2, so `k ln2` is exact), `exp(r)` by its Taylor series to `r^13`
//! (truncation below 1e-17 relative), then scaling by `2^k` built directly in the exponent
//! bits. (A table-driven variant with a shorter series did not vectorise: the table loads
//! became gathers the compiler declined.)

/// log2(e).
const LOG2E: f64 = std::f64::consts::LOG2_E;
/// ln 2 split so that `k * LN2_HI` is exact for |k| < 2^20 (fdlibm's constants).
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// Adding `1.5 * 2^52` rounds a value of magnitude < 2^51 to the nearest integer (ties to
/// even) and leaves that integer in the low mantissa bits.
const ROUND: f64 = 6_755_399_441_055_744.0;
/// Below this the result would be subnormal; it is returned as 0 (an absolute error under
/// 3.3e-308).
const MIN_ARG: f64 = -708.0;
/// Above this `exp` overflows to infinity.
const MAX_ARG: f64 = 709.78;

/// Taylor coefficients 1/n! for n = 13 down to 2.
const INV_FACT: [f64; 12] = [
    1.0 / 6_227_020_800.0,
    1.0 / 479_001_600.0,
    1.0 / 39_916_800.0,
    1.0 / 3_628_800.0,
    1.0 / 362_880.0,
    1.0 / 40_320.0,
    1.0 / 5_040.0,
    1.0 / 720.0,
    1.0 / 120.0,
    1.0 / 24.0,
    1.0 / 6.0,
    1.0 / 2.0,
];

/// e^x to within 2 ulp for `-708 <= x <= 709.78`; 0 below, infinity above, NaN for NaN.
#[inline(always)]
pub(crate) fn exp(x: f64) -> f64 {
    let mut lane = [x];
    exp_lanes(&mut lane);
    lane[0]
}

/// [`exp`] of every element in place, bit for bit. The Horner steps run lane by lane so the
/// `L` independent dependency chains interleave: one chain alone is latency-bound (about 26
/// dependent operations per value).
#[inline(always)]
pub(crate) fn exp_lanes<const L: usize>(x: &mut [f64; L]) {
    let mut shifted = [0.0; L];
    let mut r = [0.0; L];
    let mut p = [INV_FACT[0]; L];
    for l in 0..L {
        shifted[l] = x[l] * LOG2E + ROUND;
        let k = shifted[l] - ROUND;
        r[l] = (x[l] - k * LN2_HI) - k * LN2_LO;
    }
    for c in &INV_FACT[1..] {
        for l in 0..L {
            p[l] = p[l] * r[l] + c;
        }
    }
    for l in 0..L {
        let q = (p[l] * r[l] + 1.0) * r[l] + 1.0;
        // The low bits of `shifted` hold k in two's complement; 2^(k - 1) from k - 1 + 1023
        // in the exponent (2^k itself overflows for k = 1024, reached below 709.78), and the
        // doubling is exact.
        let scale = f64::from_bits(shifted[l].to_bits().wrapping_add(1022) << 52);
        let y = (q * 2.0) * scale;
        x[l] = if x[l] < MIN_ARG {
            0.0
        } else if x[l] > MAX_ARG {
            f64::INFINITY
        } else {
            y
        };
    }
}

#[cfg(test)]
mod tests {
    use super::exp;

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn agrees_with_std_exp_to_two_ulp() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut worst = 0;
        for n in 0..400_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let u = (state >> 11) as f64 / (1u64 << 53) as f64;
            // Half the samples where Gaussians live (-50..0), half over the whole range.
            let x = if n % 2 == 0 {
                -50.0 * u
            } else {
                -708.0 + 1417.7 * u
            };
            worst = worst.max(ulps(exp(x), x.exp()));
        }
        assert!(worst <= 2, "worst error {worst} ulp");
    }

    #[test]
    fn edges() {
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-0.0), 1.0);
        assert_eq!(exp(-800.0), 0.0);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
        assert_eq!(exp(710.0), f64::INFINITY);
        assert!(exp(f64::NAN).is_nan());
        assert!(ulps(exp(1.0), std::f64::consts::E) <= 1);
        assert!(ulps(exp(-708.0), (-708.0f64).exp()) <= 2);
    }

    #[test]
    fn lanes_match_scalar_bit_for_bit() {
        let mut xs = [0.0; 8];
        for n in 0..10_000 {
            for (l, x) in xs.iter_mut().enumerate() {
                *x = -((n * 8 + l) as f64) * 0.0123 + 1.0;
            }
            let mut ys = xs;
            super::exp_lanes(&mut ys);
            for (x, y) in xs.iter().zip(&ys) {
                assert_eq!(exp(*x).to_bits(), y.to_bits());
            }
        }
    }
}
