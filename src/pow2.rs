//! Exact scaling of f64 values by powers of two, for quantities whose magnitude is only known
//! at run time (fixed-point units, density prescaling).

/// `v * 2^k`, exact wherever the result is a normal f64 (two factors keep each finite).
pub(crate) fn scale_pow2(v: f64, k: i32) -> f64 {
    let half = k / 2;
    v * 2f64.powi(half) * 2f64.powi(k - half)
}

/// The exponent `e` with `2^(e-1) <= x < 2^e`, for finite `x > 0`.
pub(crate) fn exponent_above(x: f64) -> i32 {
    let mut e = x.log2().floor() as i32 + 1;
    // log2 can round across a power of two: correct by one either way.
    while scale_pow2(1.0, e) <= x {
        e += 1;
    }
    while e > -1100 && scale_pow2(1.0, e - 1) > x {
        e -= 1;
    }
    e
}
