//! Row kernels of the CPU density sampler: `exp` over a row `LANES` values at a time, a ring's
//! non-flat band along a row, and the mirror shortcut. Every kernel gives the same bits as the
//! pointwise [`super::ResolvedDensity::value`] (tested in `density/tests.rs`).

use super::exp;

/// Lanes of the row loops: four SSE2 register pairs of independent `exp` chains.
pub(super) const LANES: usize = 8;

/// The exponent of the ring's Gaussian at offset `(ex, ey)` (m) from its centre, `s` =
/// `-1 / (2 sigma2)`; its value is `floor + peak * exp(..)`. Written once so that pointwise
/// and row-wise sampling round alike.
#[inline(always)]
pub(super) fn ring_arg(ex: f64, ey: f64, radius: f64, s: f64) -> f64 {
    let d = (ex * ex + ey * ey).sqrt() - radius;
    d * d * s
}

/// The exponent of a Gaussian at offset `(dx, dy)` (m) from its mean, `inv` the inverse
/// covariance; its value is `peak * exp(..)`.
#[inline(always)]
pub(super) fn gaussian_arg(dx: f64, dy: f64, inv: &[f64; 3]) -> f64 {
    -0.5 * (inv[0] * dx * dx + 2.0 * inv[1] * dx * dy + inv[2] * dy * dy)
}

/// Where along one row a ring's value can differ from its floor: offsets `e` from the centre
/// along the row with `inner <= |e| <= outer` (m), an empty band when `outer < 0`. Outside
/// it, `floor + peak * exp(..)` rounds to `floor` exactly, so the row loop adds the floor
/// without evaluating `exp` (bit-identical to [`ResolvedDensity::value`]; the paper's ring
/// has most of the world in its flat floor while it is small).
#[derive(Clone, Copy, Debug)]
pub(super) struct RingBand {
    inner: f64,
    outer: f64,
}

/// The [`RingBand`] of a ring for the row at offset `ey` (m) from its centre.
///
/// `floor + peak * e` rounds to `floor` when `peak * e < floor * 2^-54` (half an ulp of
/// `floor`); with `e = exp(a)` good to 2 ulp, `a < ln(floor / peak) - 56 ln 2` is enough.
/// Below `a = -708`, `exp` returns exactly 0 whatever the floor. With `a = -(d - r)^2 /
/// (2 sigma2)`, the band is `|d - r| <= sqrt(-2 sigma2 a_min)`, widened by a relative
/// 1e-9 and 1e-9 m against rounding (the column bounds add one more cell).
pub(super) fn ring_band(radius: f64, sigma2: f64, peak: f64, floor: f64, ey: f64) -> RingBand {
    let a_min = if peak <= 0.0 {
        0.0
    } else if floor > 0.0 {
        ((floor / peak).ln() - 56.0 * std::f64::consts::LN_2).max(-708.0)
    } else {
        -708.0
    };
    if a_min >= 0.0 {
        return RingBand {
            inner: 0.0,
            outer: -1.0,
        };
    }
    let half = (-2.0 * sigma2 * a_min).sqrt() * (1.0 + 1e-9) + 1e-9;
    let (d_in, d_out) = (radius - half, radius + half);
    let ey2 = ey * ey;
    let outer = if d_out * d_out >= ey2 {
        (d_out * d_out - ey2).sqrt()
    } else {
        -1.0
    };
    let inner = if d_in > 0.0 && d_in * d_in > ey2 {
        (d_in * d_in - ey2).sqrt()
    } else {
        0.0
    };
    RingBand { inner, outer }
}

impl RingBand {
    /// The column ranges `[lo, hi)`, in order, of a row of `n` cells whose centre `i` is at
    /// offset `e0 + (i + 0.5) dx` (m) from the ring's centre, that must be evaluated; every
    /// column outside them is at the floor. Each bound is pushed out by a whole cell;
    /// an unused range is empty.
    fn columns(self, e0: f64, dx: f64, n: usize) -> [(usize, usize); 2] {
        // The column whose centre sits at offset e, as a real number.
        let col = |e: f64| (e - e0) / dx - 0.5;
        let clamp = |c: f64| c.clamp(0.0, n as f64) as usize;
        let (mut first, mut second) = ((0, 0), (0, 0));
        if self.outer >= 0.0 {
            let lo = clamp(col(-self.outer).floor() - 1.0);
            let hi = clamp(col(self.outer).ceil() + 2.0);
            let (hole_lo, hole_hi) = if self.inner > 0.0 {
                (
                    clamp(col(-self.inner).ceil() + 1.0),
                    clamp(col(self.inner).floor() - 1.0),
                )
            } else {
                (0, 0)
            };
            if hole_lo < hole_hi && lo <= hole_lo && hole_hi <= hi {
                first = (lo, hole_lo);
                second = (hole_hi, hi);
            } else {
                first = (lo, hi);
            }
        }
        [first, second]
    }
}

/// `store(&mut out[i], exp(arg(i)))` for every `i`, `LANES` values at a time.
#[inline(always)]
pub(super) fn exp_row(out: &mut [f64], arg: impl Fn(usize) -> f64, store: impl Fn(&mut f64, f64)) {
    let mut chunks = out.chunks_exact_mut(LANES);
    let mut base = 0;
    for chunk in &mut chunks {
        let mut lanes: [f64; LANES] = std::array::from_fn(|l| arg(base + l));
        exp::exp_lanes(&mut lanes);
        for (o, e) in chunk.iter_mut().zip(lanes) {
            store(o, e);
        }
        base += LANES;
    }
    // The tail through the same vector code, padded (one scalar `exp` costs about as
    // much as a whole vector of them).
    let tail = chunks.into_remainder();
    if !tail.is_empty() {
        let mut lanes: [f64; LANES] =
            std::array::from_fn(|l| if l < tail.len() { arg(base + l) } else { 0.0 });
        exp::exp_lanes(&mut lanes);
        for (o, e) in tail.iter_mut().zip(lanes) {
            store(o, e);
        }
    }
}

/// Whether offsets `ex(i)` of a row of `n` columns are symmetric bit for bit:
/// `ex(n - 1 - i) == -ex(i)` for every `i`. Without an early exit, so the check vectorises.
#[inline(always)]
pub(super) fn is_mirrored(n: usize, ex: impl Fn(usize) -> f64) -> bool {
    n > 1 && (0..n / 2).fold(true, |ok, i| ok & (ex(n - 1 - i) == -ex(i)))
}

/// Columns per block of [`add_ring_row`]'s stack buffer.
pub(super) const BLOCK: usize = 128;

/// Adds a ring's values to the row `out`, whose column `i` sits at offset `ex(i)` (m) from
/// the ring's centre along the row and `ey` across. Only the ring's band is evaluated (see
/// [`RingBand`]); and when the row is mirror-symmetric about the centre (`ex(n - 1 - i) ==
/// -ex(i)` bit for bit, as for a ring centred in the world), only its left half, each value
/// added to both mirror columns: the values are bit-identical since only `ex^2` enters.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn add_ring_row(
    out: &mut [f64],
    ex: impl Fn(usize) -> f64,
    e0: f64,
    dx: f64,
    ey: f64,
    radius: f64,
    sigma2: f64,
    peak: f64,
    floor: f64,
) {
    let n = out.len();
    let s = -0.5 / sigma2;
    let bands = ring_band(radius, sigma2, peak, floor, ey).columns(e0, dx, n);
    let mirrored = is_mirrored(n, &ex);
    let half = if mirrored { n.div_ceil(2) } else { n };
    let mut block = [0.0; BLOCK];
    for start in (0..half).step_by(BLOCK) {
        let end = (start + BLOCK).min(half);
        let vals = &mut block[..end - start];
        vals.fill(floor);
        for &(lo, hi) in &bands {
            let (a, b) = (lo.max(start), hi.min(end));
            if a < b {
                exp_row(
                    &mut vals[a - start..b - start],
                    |i| ring_arg(ex(a + i), ey, radius, s),
                    |o, e| *o = floor + peak * e,
                );
            }
        }
        for (o, v) in out[start..end].iter_mut().zip(vals.iter()) {
            *o += v;
        }
        if mirrored {
            // Column `start + k` mirrors to `n - 1 - start - k`; the middle column of an odd
            // row is its own mirror and already added.
            let (lo, hi) = ((n - end).max(half), n - start);
            for (o, v) in out[lo..hi].iter_mut().rev().zip(vals.iter()) {
                *o += v;
            }
        }
    }
}
