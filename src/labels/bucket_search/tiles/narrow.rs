//! The tiles' first kernel: each cell's nearest candidate in f32, eight lanes an AVX2 vector,
//! kept only where a proven margin shows the f64 answer is the same candidate; that one
//! distance is then recomputed in f64. Cells within the margin (exact or near ties,
//! duplicates, lattice-aligned swarms) send the tile back to the f64 kernels.
//!
//! Inputs: a tile's column and row centres (f64 m, [`Frame::cell_centre`]'s bits), ranges
//! of sorted indices of candidates (the block's, or its quarters within the window:
//! [`super::quarters`]). Output, per cell row-major: the squared
//! distance `ex * ex + ey * ey` in f64 (no fused multiply-add: brute force's bits) and the
//! candidate's sorted index, or `false` when some cell's f32 answer is not proven.
//!
//! # Why f32, and where
//! Twice the lanes per instruction. It pays only on tiles of more than [`FEWEST_CELLS`]
//! cells: per tile it adds a fixed cost (the candidates' conversion, the lanes, the test and
//! the f64 recomputation, a few hundred instructions) that the cheaper scan recovers only
//! over many cells. Callgrind, the kernel's instructions over the same steps, f64 against
//! f32: 4096^2 x 10^6 (6 x 6 tiles, ~22 candidates) 1664M against 1124M; 1024^2 x 10^5
//! (4 x 4, ~14) 119M against 149M; 1024^2 x 10^6 (2 x 2, ~34; a tried variant taking two
//! candidates a vector, each cell in two lanes) 183M against 302M. So the smaller tiles
//! keep the f64 kernels, except where the narrowed window ([`super::window`]) drops most
//! of a large block: at about one agent a cell (1024^2 x 10^6) 4 x 4 tiles keep ~45 of
//! ~140 candidates, and the whole step took 606M instructions against the 2 x 2 f64
//! tiles' 700M (session 13).
//!
//! Coordinates Coordinates are taken relative to the tile's centre
//! `o`: offsets `p = c - o` (cells, at most `h` per axis) and `q = x - o` (candidates) are
//! computed in f64 and rounded to f32, so the f32 values are small and their rounding is
//! relative to the tile's extent and the distances, not to the world's coordinates (a world
//! at 1e5 m loses nothing).
//!
//! # The bound
//! With `u = 2^-24` (f32 unit roundoff), `D` the exact squared distance of a cell to a
//! candidate, `ex = p - q` exact and `d32` the kernel's value `fl(fl(ex'^2) + fl(ey'^2))`
//! with `ex' = fl(fl32(p) - fl32(q))`:
//! - each offset's two roundings (f64 difference, then f32) err by at most `u1 |p|`,
//!   `u1 = u + 2^-53 + u 2^-53`; with `|q| <= |p| + |ex|`, the f32 difference errs by at most
//!   `a (h + |ex|)`, `a = 2.001 u`;
//! - squaring: `|fl(ex'^2) - ex^2| <= 2 a (h |ex| + ex^2) + u ex^2` (second order dropped,
//!   within the slack below); the same for `y`; the sum adds `u D`;
//! - the kernel forms `ey'^2 + fl(ex'^2)` with one fused multiply-add, one rounding fewer
//!   than this bound allows for;
//! - so `|d32 - D| <= 4 u (hx |ex| + hy |ey|) + 6.01 u D <= 2 u H^2 + 8.01 u D` (Cauchy-Schwarz
//!   and `2 sqrt(H^2 D) <= H^2 + D`, `H^2 = hx^2 + hy^2`), with `d32` in place of `D` on the
//!   right at a relative cost of `8 u`.
//!
//! f64 distances `d64` err from `D` by at most `4.01 v D` (`v = 2^-53`). Let `b` and `s` be a
//! cell's smallest and second smallest f32 distances (over all candidates, one occurrence of
//! `b` excluded), `c*` the first candidate at `b`. Every other candidate `c` has
//! `d32(c) >= s`, and `x - g(x)` grows with `x` for `g(x) = u (8.02 x + 2.01 H^2)`, so
//! `D(c) >= s - g(s)` while `D(c*) <= b + g(b)`. Hence when
//! `s - b > 16 u (s + b + H^2)` (twice `g(s) + g(b)`, covering the `4.01 v` of both f64
//! values and the f32 rounding of this test's own three operations, `4 u` relative),
//! `d64(c*) < d64(c)` for every other `c`: `c*` is the f64 nearest, unique, so the f64
//! kernels (strict `<`, or keyed) pick it too, and `d` is its recomputed f64 distance.
//!
//! Edges of the f32 range: an underflowing operation errs by at most `2^-150` absolute, so
//! the test adds `2^-100`; an overflowing one gives `+inf` only for `D >= 2^127`, and the test
//! also requires `s < 2^100`, so an infinite `d32` never belongs to a near candidate. No NaN
//! arises (finite inputs; `inf - inf` never occurs since cell offsets are finite).
//!
//! [`Frame::cell_centre`]: crate::world::Frame::cell_centre

use super::window::Window;
use std::ops::Range;

/// Tiles of more cells than this take the f32 kernel (see the module docs), and tiles of
/// exactly this many where their blocks are large ([`super::SpatialOrder`]'s `f32_tiles`).
pub(super) const FEWEST_CELLS: usize = 16;

/// f32 lanes of one AVX2 vector.
const WIDE: usize = 8;

/// Most candidates a tile may keep from its block here (more send the tile to the f64
/// kernels).
const CAP: usize = 128;

/// Most cells a tile may have here (8 x 8: larger tiles, in swarms of a few thousand
/// agents, keep the f64 kernels), plus a row's excess lanes.
const MAX_CELLS: usize = WIDE * WIDE + WIDE;

/// Most vectors of cells one pass over the candidates holds (three registers each: best,
/// second best, slot).
const PASS_GROUPS: usize = 3;

/// The f32 unit roundoff, `u = 2^-24`.
const U: f64 = 1.0 / (1u32 << 24) as f64;
/// The margin factor of the near-tie test (see the module docs).
const MARGIN: f32 = 16.0 / (1u32 << 24) as f32;
/// The number of lanes each mask of four keeps (a table: `count_ones` is no `popcnt` here, the
/// baseline target lacking it, but a dozen instructions).
const KEPT: [u8; 16] = [0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4];
/// For each mask of four lanes, the kept lanes' indices first: `_mm_permutevar_ps` packs them.
const PACK: [[i32; 4]; 16] = {
    let mut pack = [[0; 4]; 16];
    let mut mask = 0;
    while mask < 16 {
        let (mut lane, mut at) = (0, 0);
        while lane < 4 {
            if mask & (1 << lane) != 0 {
                pack[mask][at] = lane;
                at += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    pack
};
/// The test's absolute term, for underflow.
const TINY: f32 = 7.888609e-31; // 2^-100
/// Largest second-best distance the test accepts (far from f32 overflow).
const LARGE: f32 = 1.2676506e30; // 2^100

/// One tile's f32 scratch: candidates (relative to the tile centre, f32, and their sorted
/// indices), cell lanes (f32 relative, f64 absolute) and per-lane bests.
pub(super) struct Narrow {
    px: [f32; CAP],
    py: [f32; CAP],
    id: [u32; CAP],
    qx: [f32; MAX_CELLS],
    qy: [f32; MAX_CELLS],
    cx: [f64; MAX_CELLS],
    cy: [f64; MAX_CELLS],
    best: [f32; MAX_CELLS],
    second: [f32; MAX_CELLS],
    slot: [u32; MAX_CELLS],
    /// The tile shape the lane pattern is for, and each lane's column and row in the tile
    /// (the last cell's for the lanes past the cells).
    shape: (usize, usize),
    col_of: [i32; MAX_CELLS],
    row_of: [i32; MAX_CELLS],
    /// Tiles whose f32 answers were not all proven (for the tests).
    #[cfg(test)]
    pub(super) redone: usize,
}

impl Default for Narrow {
    fn default() -> Self {
        Narrow {
            px: [0.0; CAP],
            py: [0.0; CAP],
            id: [0; CAP],
            qx: [0.0; MAX_CELLS],
            qy: [0.0; MAX_CELLS],
            cx: [0.0; MAX_CELLS],
            cy: [0.0; MAX_CELLS],
            best: [0.0; MAX_CELLS],
            second: [0.0; MAX_CELLS],
            slot: [0; MAX_CELLS],
            shape: (0, 0),
            col_of: [0; MAX_CELLS],
            row_of: [0; MAX_CELLS],
            #[cfg(test)]
            redone: 0,
        }
    }
}

impl Narrow {
    /// The lane pattern of a `w x h` tile (kept while the shape repeats, as it does for
    /// every tile but the grid's last column and row): lane `t` holds cell `min(t, w h - 1)`.
    fn lay_out(&mut self, w: usize, h: usize) {
        if self.shape == (w, h) {
            return;
        }
        let last = w * h - 1;
        for t in 0..MAX_CELLS {
            let c = t.min(last);
            (self.col_of[t], self.row_of[t]) = ((c % w) as i32, (c / w) as i32);
        }
        self.shape = (w, h);
    }
}

/// Whether [`nearest`] can run here (AVX2 and FMA) for `agents` agents (sorted indices
/// must fit the gathers' i32).
#[inline]
pub(super) fn available(agents: usize) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        agents <= i32::MAX as usize
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = agents;
        false
    }
}

/// Each cell's nearest candidate of `spans` (ranges of sorted indices into `xs`, `ys`, the
/// positions in sorted order; any order of ranges) inside `filter` (the others are not compared) over the tile with column
/// centres `cols` and row centres `rows`, into `d` and `slot` (row-major, at least
/// `cols.len() * rows.len()` rounded up to a multiple of four, the entries past the cells
/// written with copies), when every cell's f32 answer is proven (returns true); else returns
/// false, `d` and `slot` partly written. `d` is the f64 squared distance when `exact`, else
/// an upper bound of it, `b + u (8.1 b + 2.1 H^2)` from the f32 best `b` (module docs: it
/// bounds `D(c*)`), which spares the recomputation's gathers. Only where
/// [`available`]`(xs.len())`.
pub(super) fn nearest(
    (cols, rows): (&[f64], &[f64]),
    spans: &[Range<usize>],
    (xs, ys): (&[f64], &[f64]),
    (filter, exact): (&Window, bool),
    n: &mut Narrow,
    (d, slot): (&mut [f64], &mut [f64]),
) -> bool {
    debug_assert!(available(xs.len()));
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: the caller checked `available`: AVX2, FMA, and indices within i32.
        let ask = (filter, exact);
        let proven = unsafe { nearest_avx2((cols, rows), spans, (xs, ys), ask, n, (d, slot)) };
        #[cfg(test)]
        {
            n.redone += !proven as usize;
        }
        proven
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (cols, rows, spans, xs, ys, filter, exact, n, d, slot);
        false
    }
}

/// [`nearest`] compiled for AVX2 and FMA.
///
/// # Safety
/// The CPU must support AVX2 and FMA; `xs.len()` must not exceed `i32::MAX`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn nearest_avx2(
    (cols, rows): (&[f64], &[f64]),
    spans: &[Range<usize>],
    (xs, ys): (&[f64], &[f64]),
    (filter, exact): (&Window, bool),
    n: &mut Narrow,
    (d, slot): (&mut [f64], &mut [f64]),
) -> bool {
    use std::arch::x86_64::*;
    let (w, h) = (cols.len(), rows.len());
    let cells = w * h;
    let padded = cells.next_multiple_of(4);
    assert!(d.len() >= padded && slot.len() >= padded && cells > 0);
    let total: usize = spans.iter().map(|s| s.len()).sum();
    if w > WIDE || h > WIDE || total == 0 {
        return false;
    }
    let o = (0.5 * (cols[0] + cols[w - 1]), 0.5 * (rows[0] + rows[h - 1]));
    // The centres ascend and `fl(c - o)` is monotonic in `c`, so the farthest from `o` is an
    // end (a fold over all of them, with `f64::max`'s NaN handling, cost ~60 instructions a
    // tile).
    let reach = |v: &[f64], o: f64| {
        let (a, b) = ((v[0] - o).abs(), (v[v.len() - 1] - o).abs());
        if a > b {
            a
        } else {
            b
        }
    };
    let (hx, hy) = (reach(cols, o.0), reach(rows, o.1));
    let h2 = (hx * hx + hy * hy) as f32;
    // Candidates four at a time from the sorted positions (spans lie in `xs`, `ys`; a
    // last group reaching past their end goes one by one), those inside `filter` (bounds
    // compared exactly, in f64) packed to the front of the group's four lanes, which are
    // stored whole: the lanes past the kept ones are overwritten by the next group or never
    // read.
    let (wx0, wx1) = (_mm256_set1_pd(filter.x0), _mm256_set1_pd(filter.x1));
    let (wy0, wy1) = (_mm256_set1_pd(filter.y0), _mm256_set1_pd(filter.y1));
    let inside =
        |x: f64, y: f64| x >= filter.x0 && x <= filter.x1 && y >= filter.y0 && y <= filter.y1;
    let (avail, o4) = (
        xs.len().min(ys.len()),
        (_mm256_set1_pd(o.0), _mm256_set1_pd(o.1)),
    );
    // One group of four candidates from sorted index `from`, the lanes of `lanes` (a mask)
    // considered, stored from `m`; returns the new count. (A closure, which keeps this
    // function's target features.) Unchecked here, its loads and stores need `from + 4 <=
    // avail` (within `xs` and `ys`) and `m + 4 <= CAP`: every call below is preceded by
    // that check, for its group or its whole span.
    let group = |n: &mut Narrow, from: usize, lanes: i32, m: usize| {
        debug_assert!(from + 4 <= avail && m + 4 <= CAP);
        let x = _mm256_loadu_pd(xs.as_ptr().add(from));
        let y = _mm256_loadu_pd(ys.as_ptr().add(from));
        let in_x = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GE_OQ>(x, wx0),
            _mm256_cmp_pd::<_CMP_LE_OQ>(x, wx1),
        );
        let in_y = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GE_OQ>(y, wy0),
            _mm256_cmp_pd::<_CMP_LE_OQ>(y, wy1),
        );
        let keep = _mm256_movemask_pd(_mm256_and_pd(in_x, in_y)) & lanes;
        let pack = _mm_loadu_si128(PACK[keep as usize].as_ptr() as *const __m128i);
        let x = _mm256_cvtpd_ps(_mm256_sub_pd(x, o4.0));
        let y = _mm256_cvtpd_ps(_mm256_sub_pd(y, o4.1));
        _mm_storeu_ps(n.px.as_mut_ptr().add(m), _mm_permutevar_ps(x, pack));
        _mm_storeu_ps(n.py.as_mut_ptr().add(m), _mm_permutevar_ps(y, pack));
        // The kept lanes' sorted indices: `from` plus the lane numbers `pack` lists (the
        // permutation of `from + (0, 1, 2, 3)` by `pack`, one instruction fewer).
        let id = _mm_add_epi32(_mm_set1_epi32(from as i32), pack);
        _mm_storeu_si128(n.id.as_mut_ptr().add(m) as *mut __m128i, id);
        m + KEPT[keep as usize] as usize
    };
    let mut m = 0;
    for s in spans {
        let len = s.len();
        // Within `xs` and `ys` (the one-by-one tail indexes them, checked).
        debug_assert!(s.end <= avail);
        let groups = len.div_ceil(4);
        let last = (1 << (len - 4 * (groups.max(1) - 1)).min(4)) - 1;
        if m + 4 * groups <= CAP && s.start + 4 * groups <= avail {
            // The common span: every group's loads and stores fit, checked once. Whole
            // groups first, then the last one with its lanes (no per-group choice of mask).
            // `s.start + 4 g + 4 <= avail`, and `m + 4 <= CAP` (`m` grows by at most four a
            // group, from at most `CAP - 4 groups`).
            if groups > 0 {
                for g in 0..groups - 1 {
                    m = group(n, s.start + 4 * g, 0b1111, m);
                }
                m = group(n, s.start + 4 * (groups - 1), last, m);
            }
            continue;
        }
        for k in (0..len).step_by(4) {
            // A group stores four lanes from `m`: more kept candidates than the scratch
            // holds send the tile to the f64 kernels.
            if m + 4 > CAP {
                return false;
            }
            let from = s.start + k;
            let lanes = (len - k).min(4);
            if from + 4 <= avail {
                // `from + 4` is within `xs` and `ys`; `m + 4 <= CAP` (checked above; `m`
                // counts kept candidates of those before this group).
                m = group(n, from, (1 << lanes) - 1, m);
            } else {
                for c in from..from + lanes {
                    if inside(xs[c], ys[c]) {
                        n.px[m] = (xs[c] - o.0) as f32;
                        n.py[m] = (ys[c] - o.1) as f32;
                        n.id[m] = c as u32;
                        m += 1;
                    }
                }
            }
        }
    }
    if m == 0 {
        return false;
    }
    // The cells' f32 offsets row-major, padded with copies of the last cell: each vector of
    // lanes permuted from the tile's column and row offsets by the shape's lane pattern, and
    // stored whole. (Rows written as overlapping eight-lane stores, until session 12, made
    // the scan's loads of whole vectors wait for stores they could not forward from.)
    let lanes = cells.next_multiple_of(WIDE);
    n.lay_out(w, h);
    let (mut col64, mut colq) = ([0.0f64; WIDE], [0.0f32; WIDE]);
    for (i, &x) in cols.iter().enumerate() {
        (col64[i], colq[i]) = (x, (x - o.0) as f32);
    }
    let (mut row64, mut rowq) = ([0.0f64; WIDE], [0.0f32; WIDE]);
    for (j, &y) in rows.iter().enumerate() {
        (row64[j], rowq[j]) = (y, (y - o.1) as f32);
    }
    let (colq, rowq) = (
        _mm256_loadu_ps(colq.as_ptr()),
        _mm256_loadu_ps(rowq.as_ptr()),
    );
    for g in (0..lanes).step_by(WIDE) {
        // SAFETY: `g + WIDE <= lanes <= MAX_CELLS`, within the lane arrays.
        let ci = _mm256_loadu_si256(n.col_of[g..g + WIDE].as_ptr() as *const __m256i);
        let ri = _mm256_loadu_si256(n.row_of[g..g + WIDE].as_ptr() as *const __m256i);
        _mm256_storeu_ps(
            n.qx[g..g + WIDE].as_mut_ptr(),
            _mm256_permutevar8x32_ps(colq, ci),
        );
        _mm256_storeu_ps(
            n.qy[g..g + WIDE].as_mut_ptr(),
            _mm256_permutevar8x32_ps(rowq, ri),
        );
    }
    // Lanes of every vector hold the same columns when a whole number of rows fills one.
    let shared = WIDE.is_multiple_of(w);
    let mut g0 = 0;
    while g0 < lanes / WIDE {
        let take = (lanes / WIDE - g0).min(PASS_GROUPS);
        let at = g0 * WIDE;
        match (shared, take) {
            (false, 1) => pass::<1, false>(n, at, m),
            (false, 2) => pass::<2, false>(n, at, m),
            (false, _) => pass::<PASS_GROUPS, false>(n, at, m),
            (true, 1) => pass::<1, true>(n, at, m),
            (true, 2) => pass::<2, true>(n, at, m),
            (true, _) => pass::<PASS_GROUPS, true>(n, at, m),
        }
        g0 += take;
    }
    if !all_proven(&n.best[..lanes], &n.second[..lanes], h2) {
        return false;
    }
    if !exact {
        // Upper bounds `b + g(b)` (module docs), with `g`'s factors rounded up (the f64
        // operations' own rounding lies far inside that), and the slots.
        let (grow, add) = (
            _mm256_set1_pd(1.0 + 8.1 * U),
            _mm256_set1_pd(2.1 * U * (hx * hx + hy * hy) + TINY as f64),
        );
        // Raw pointers: `padded <= lanes <= MAX_CELLS` (the lanes cover the padded cells)
        // and `d`, `slot` hold `padded` entries (asserted at the top), checked once here
        // rather than by four slices a group.
        assert!(padded <= lanes && lanes <= MAX_CELLS);
        let (best, kept) = (n.best.as_ptr(), n.slot.as_ptr());
        let (d, slot) = (d.as_mut_ptr(), slot.as_mut_ptr());
        for g in (0..padded).step_by(4) {
            // SAFETY: `g + 4 <= padded`, within all four arrays (above).
            let b = _mm256_cvtps_pd(_mm_loadu_ps(best.add(g)));
            let k = _mm_loadu_si128(kept.add(g) as *const __m128i);
            _mm256_storeu_pd(d.add(g), _mm256_add_pd(_mm256_mul_pd(b, grow), add));
            _mm256_storeu_pd(slot.add(g), _mm256_cvtepi32_pd(k));
        }
        return true;
    }
    // The f64 distance of each cell's proven nearest, four cells a vector: the same
    // subtractions, products and sum as the f64 kernels (no fused multiply-add), from the
    // cells' centres laid out as their offsets were.
    for t in 0..padded {
        n.cx[t] = col64[n.col_of[t] as usize];
        n.cy[t] = row64[n.row_of[t] as usize];
    }
    let (xs, ys) = (xs.as_ptr(), ys.as_ptr());
    for g in (0..padded).step_by(4) {
        // SAFETY: `g + 4 <= padded <= lanes` (the lanes are a multiple of 8 and cover the
        // padded cells), every slot is a sorted index of a candidate, below `xs.len()` (which
        // fits i32) and `ys.len()`, and `d`, `slot` hold `padded` entries.
        let k = _mm_loadu_si128(n.slot[g..g + 4].as_ptr() as *const __m128i);
        let x = _mm256_i32gather_pd::<8>(xs, k);
        let y = _mm256_i32gather_pd::<8>(ys, k);
        let ex = _mm256_sub_pd(_mm256_loadu_pd(n.cx[g..g + 4].as_ptr()), x);
        let ey = _mm256_sub_pd(_mm256_loadu_pd(n.cy[g..g + 4].as_ptr()), y);
        let e = _mm256_add_pd(_mm256_mul_pd(ex, ex), _mm256_mul_pd(ey, ey));
        _mm256_storeu_pd(d[g..g + 4].as_mut_ptr(), e);
        _mm256_storeu_pd(slot[g..g + 4].as_mut_ptr(), _mm256_cvtepi32_pd(k));
    }
    true
}

/// The near-tie test of the module docs for every lane, eight at a time: whether best `b`
/// and second best `s` (f32) prove the cell's f64 nearest.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn all_proven(best: &[f32], second: &[f32], h2: f32) -> bool {
    use std::arch::x86_64::*;
    assert!(best.len() == second.len() && best.len().is_multiple_of(WIDE));
    let (h2, margin, tiny) = (
        _mm256_set1_ps(h2),
        _mm256_set1_ps(MARGIN),
        _mm256_set1_ps(TINY),
    );
    let large = _mm256_set1_ps(LARGE);
    let mut ok = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
    for g in (0..best.len()).step_by(WIDE) {
        // SAFETY: within the lengths asserted above.
        let b = _mm256_loadu_ps(best[g..].as_ptr());
        let s = _mm256_loadu_ps(second[g..].as_ptr());
        // s - b > (s + b + h2) * MARGIN + TINY, and s < LARGE.
        let bound = _mm256_add_ps(
            _mm256_mul_ps(_mm256_add_ps(_mm256_add_ps(s, b), h2), margin),
            tiny,
        );
        let gap = _mm256_cmp_ps::<_CMP_GT_OQ>(_mm256_sub_ps(s, b), bound);
        let small = _mm256_cmp_ps::<_CMP_LT_OQ>(s, large);
        ok = _mm256_and_ps(ok, _mm256_and_ps(gap, small));
    }
    _mm256_movemask_ps(ok) == 0xff
}

/// One pass of `G` vectors of cell lanes from lane `at` over the `m` candidates, into
/// `n.best`, `n.second` and `n.slot` (the nearest's sorted index, first of equals in
/// candidate order). `SHARED`: every vector's lanes have the first one's columns, so one
/// column term serves all.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn pass<const G: usize, const SHARED: bool>(n: &mut Narrow, at: usize, m: usize) {
    use std::arch::x86_64::*;
    assert!(at + G * WIDE <= MAX_CELLS && m <= CAP);
    // SAFETY (every intrinsic below): AVX2 and FMA are enabled; the loads and stores stay
    // within the arrays' lengths (asserted above).
    let gx: [__m256; G] = std::array::from_fn(|g| _mm256_loadu_ps(n.qx[at + g * WIDE..].as_ptr()));
    let gy: [__m256; G] = std::array::from_fn(|g| _mm256_loadu_ps(n.qy[at + g * WIDE..].as_ptr()));
    let inf = _mm256_set1_ps(f32::INFINITY);
    let (mut b, mut s) = ([inf; G], [inf; G]);
    let mut k = [_mm256_setzero_si256(); G];
    for c in 0..m {
        let (x, y) = (_mm256_set1_ps(n.px[c]), _mm256_set1_ps(n.py[c]));
        let id = _mm256_set1_epi32(n.id[c] as i32);
        let ex0 = _mm256_sub_ps(x, gx[0]);
        let ex2 = _mm256_mul_ps(ex0, ex0);
        for g in 0..G {
            let ex2 = if SHARED {
                ex2
            } else {
                let ex = _mm256_sub_ps(x, gx[g]);
                _mm256_mul_ps(ex, ex)
            };
            let ey = _mm256_sub_ps(y, gy[g]);
            // One rounding fewer than a product and a sum: within the bound.
            let e = _mm256_fmadd_ps(ey, ey, ex2);
            let nearer = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LT_OQ>(e, b[g]));
            s[g] = _mm256_min_ps(s[g], _mm256_max_ps(b[g], e));
            b[g] = _mm256_min_ps(b[g], e);
            k[g] = _mm256_blendv_epi8(k[g], id, nearer);
        }
    }
    for g in 0..G {
        let o = at + g * WIDE;
        _mm256_storeu_ps(n.best[o..].as_mut_ptr(), b[g]);
        _mm256_storeu_ps(n.second[o..].as_mut_ptr(), s[g]);
        _mm256_storeu_si256(n.slot[o..].as_mut_ptr() as *mut __m256i, k[g]);
    }
}

#[cfg(test)]
mod tests;
