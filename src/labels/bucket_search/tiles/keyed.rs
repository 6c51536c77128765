//! The keyed nearest-candidate kernels of the tiles: every cell's running best carries the
//! candidate's input index, so that of equally near candidates the lower index wins
//! whatever their order. [`super::blocks`]' keyless kernels serve a tile first; these redo
//! the tiles where those met a tie.
//!
//! Inputs: cell centres (one per cell, padded to a multiple of [`LANES`] for the groups),
//! candidates' positions and input indices, and each candidate's sorted index. Output: per
//! cell, the squared distance (`ex * ex + ey * ey`, the brute force's bits), the input index
//! and the sorted index of its nearest candidate.

use super::{GROUPED_CELLS, LANES};

/// Each cell's nearest candidate over the tile's cell centres `qx`, `qy`: its squared
/// distance `d`, input index `key` and `slot(c)` (its sorted index), updated from candidates
/// `cx`, `cy`, `ck`. Nearer, or as near with a lower index, replaces the best, so the result
/// does not depend on the candidates' order (indices below 2^32 are exact in f64).
///
/// A tile of up to
/// [`GROUPED_CELLS`] cells (four at a million agents on 1024^2; padded to a multiple of
/// [`LANES`], [`super::Tile::pad`]) goes in groups of [`LANES`],
/// each group against every candidate with its bests held in registers ([`group_avx2`] where
/// the CPU has AVX2, else [`group_portable`]), where the loop over a run-time count of cells
/// ([`nearest_loop`], kept for larger tiles) ran masked loads and stores of all three bests
/// per candidate.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn nearest_kernel(
    qx: &[f64],
    qy: &[f64],
    cx: &[f64],
    cy: &[f64],
    ck: &[u32],
    slot_of: impl Fn(usize) -> f64,
    d: &mut [f64],
    key: &mut [f64],
    slot: &mut [f64],
) {
    let n = qx.len();
    let (qy, d, key, slot) = (&qy[..n], &mut d[..n], &mut key[..n], &mut slot[..n]);
    if n > GROUPED_CELLS {
        return nearest_loop(qx, qy, cx, cy, ck, slot_of, d, key, slot);
    }
    debug_assert!(n.is_multiple_of(LANES));
    let candidates = Candidate { cx, cy, ck };
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        unsafe { each_group_avx2(qx, qy, d, key, slot, &candidates, &slot_of) };
        return;
    }
    each_group(qx, qy, d, key, slot, |g| {
        group_portable(g, &candidates, &slot_of)
    });
}

/// [`nearest_kernel`] for tiles of many cells: every candidate against the cells in one loop
/// that the compiler vectorises (and unrolls, so that several vectors' compare-and-blend
/// chains overlap), the bests in memory.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn nearest_loop(
    qx: &[f64],
    qy: &[f64],
    cx: &[f64],
    cy: &[f64],
    ck: &[u32],
    slot_of: impl Fn(usize) -> f64,
    d: &mut [f64],
    key: &mut [f64],
    slot: &mut [f64],
) {
    let n = qx.len();
    let (qy, d, key, slot) = (&qy[..n], &mut d[..n], &mut key[..n], &mut slot[..n]);
    for (c, ((&x, &y), &k)) in cx.iter().zip(cy).zip(ck).enumerate() {
        let (k, id) = (k as f64, slot_of(c));
        for t in 0..n {
            let (ex, ey) = (qx[t] - x, qy[t] - y);
            let e = ex * ex + ey * ey;
            let better = e < d[t] || (e == d[t] && k < key[t]);
            d[t] = if better { e } else { d[t] };
            key[t] = if better { k } else { key[t] };
            slot[t] = if better { id } else { slot[t] };
        }
    }
}

/// Runs `update` on each [`Group`] of the cells, storing its bests back.
#[inline(always)]
fn each_group(
    qx: &[f64],
    qy: &[f64],
    d: &mut [f64],
    key: &mut [f64],
    slot: &mut [f64],
    mut update: impl FnMut(&mut Group),
) {
    let lanes = |v: &[f64], g: usize| -> [f64; LANES] { v[g..g + LANES].try_into().unwrap() };
    for g in (0..qx.len()).step_by(LANES) {
        let mut group = Group {
            x: lanes(qx, g),
            y: lanes(qy, g),
            d: lanes(d, g),
            key: lanes(key, g),
            slot: lanes(slot, g),
        };
        update(&mut group);
        d[g..g + LANES].copy_from_slice(&group.d);
        key[g..g + LANES].copy_from_slice(&group.key);
        slot[g..g + LANES].copy_from_slice(&group.slot);
    }
}

/// [`each_group`] with [`group_avx2`], the whole loop compiled for AVX2 (one feature check
/// per tile, not per group).
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn each_group_avx2(
    qx: &[f64],
    qy: &[f64],
    d: &mut [f64],
    key: &mut [f64],
    slot: &mut [f64],
    candidates: &Candidate<'_>,
    slot_of: &impl Fn(usize) -> f64,
) {
    // SAFETY: this function's callers guarantee AVX2.
    each_group(qx, qy, d, key, slot, |g| unsafe {
        group_avx2(g, candidates, slot_of)
    });
}

/// [`LANES`] cells' centres and running bests (see [`nearest_kernel`]).
pub(super) struct Group {
    pub(super) x: [f64; LANES],
    pub(super) y: [f64; LANES],
    pub(super) d: [f64; LANES],
    pub(super) key: [f64; LANES],
    pub(super) slot: [f64; LANES],
}

/// The candidates of [`nearest_kernel`]: positions and input indices.
pub(super) struct Candidate<'c> {
    pub(super) cx: &'c [f64],
    pub(super) cy: &'c [f64],
    pub(super) ck: &'c [u32],
}

/// [`nearest_kernel`]'s update of one group, lane by lane.
#[inline(always)]
pub(super) fn group_portable(g: &mut Group, c: &Candidate<'_>, slot_of: &impl Fn(usize) -> f64) {
    for (at, ((&x, &y), &k)) in c.cx.iter().zip(c.cy).zip(c.ck).enumerate() {
        let (k, id) = (k as f64, slot_of(at));
        for t in 0..LANES {
            let (ex, ey) = (g.x[t] - x, g.y[t] - y);
            let e = ex * ex + ey * ey;
            let better = e < g.d[t] || (e == g.d[t] && k < g.key[t]);
            g.d[t] = if better { e } else { g.d[t] };
            g.key[t] = if better { k } else { g.key[t] };
            g.slot[t] = if better { id } else { g.slot[t] };
        }
    }
}

/// [`group_portable`] in AVX2 vectors: the same subtractions, products and sum (no fused
/// multiply-add) and the same comparisons, so the same bits.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(super) unsafe fn group_avx2(g: &mut Group, c: &Candidate<'_>, slot_of: &impl Fn(usize) -> f64) {
    use std::arch::x86_64::*;
    // SAFETY (every intrinsic below): AVX2 is enabled, and the loads and stores go through
    // arrays of exactly four f64.
    let (gx, gy) = (_mm256_loadu_pd(g.x.as_ptr()), _mm256_loadu_pd(g.y.as_ptr()));
    let mut d = _mm256_loadu_pd(g.d.as_ptr());
    let mut key = _mm256_loadu_pd(g.key.as_ptr());
    let mut slot = _mm256_loadu_pd(g.slot.as_ptr());
    for (at, ((&x, &y), &k)) in c.cx.iter().zip(c.cy).zip(c.ck).enumerate() {
        let k = _mm256_set1_pd(k as f64);
        let ex = _mm256_sub_pd(gx, _mm256_set1_pd(x));
        let ey = _mm256_sub_pd(gy, _mm256_set1_pd(y));
        let e = _mm256_add_pd(_mm256_mul_pd(ex, ex), _mm256_mul_pd(ey, ey));
        let nearer = _mm256_cmp_pd::<_CMP_LT_OQ>(e, d);
        let tie = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_EQ_OQ>(e, d),
            _mm256_cmp_pd::<_CMP_LT_OQ>(k, key),
        );
        let better = _mm256_or_pd(nearer, tie);
        d = _mm256_blendv_pd(d, e, better);
        key = _mm256_blendv_pd(key, k, better);
        slot = _mm256_blendv_pd(slot, _mm256_set1_pd(slot_of(at)), better);
    }
    _mm256_storeu_pd(g.d.as_mut_ptr(), d);
    _mm256_storeu_pd(g.key.as_mut_ptr(), key);
    _mm256_storeu_pd(g.slot.as_mut_ptr(), slot);
}
