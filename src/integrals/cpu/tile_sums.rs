//! One labelled tile's sums, run by run: the per-cell half of [`super::integrate_spatial`].
//!
//! Inputs: a tile's answers ([`TileAnswers`]: each cell's squared distance and nearest
//! agent's sorted index, row-major), the density samples `psi` (`w` cells a row) and the sum
//! scale. Output: `flush(sorted index, sums, cells)` once per run of consecutive cells of one
//! agent along a tile row, in row-major order, with the run's [`Moments`] of `Psi * scale`
//! and its cell count: with `COSTS` the sums' last lane is the cost and `cells` the count;
//! without, that lane is the count (exact in f64) and `cells` is 0, so that the caller adds
//! a run to its agent in one vector addition.
//!
//! Invariant: a run's sums are its first cell's terms, then each further cell's added in
//! column order, the terms being `m = psi * scale`, `m * i`, `m * j` and `m * d` (or 1) with
//! `i`, `j` the cell's column and row as f64. The AVX2 build and the portable one do exactly these
//! operations (no fused multiply-add), so they flush the same bits, and the same as the
//! branching loop of session 8 (which started each run from `0 + cell`: the same, since a
//! -0 term adds to any sum as +0 does).
//!
//! Why branch-free (for tiles wider than two cells; narrower ones keep a branch per run,
//! [`sum_tile_branching`]): at 1024^2 cells x 10^5 agents runs are a cell or two long, and a branch
//! at each run's end, mispredicted at most of them, made this a quarter of the step. Here
//! every cell either starts a run or extends the current one by a blend, and writes the run
//! so far to the next place of a short list ([`RunList`]), which moves on only where a run
//! starts; the list is flushed once per tile (every few rows of a wide one). Rows of 4 and 8
//! cells (the common tiles) take [`sum_fours_avx2`], which does the same four cells at a
//! time and extends a run by masking instead of a blend.

use super::Moments;
use crate::labels::bucket_search::TileAnswers;
use std::hint::select_unpredictable;

/// Runs a [`RunList`] holds: two rows of the widest tile ([`SpatialOrder`]'s tiles are at
/// most 32 cells wide), so that a tile of up to 64 cells (every side up to 8) flushes once.
///
/// [`SpatialOrder`]: crate::labels::bucket_search::SpatialOrder
const RUN_LIST: usize = 64;

/// [`sum_tile`]'s list of runs (sorted index, sums, cells), kept by a band between tiles so
/// that a tile does not clear 3 KB of stack.
pub(crate) struct RunList {
    slots: [f64; RUN_LIST],
    sums: [Moments; RUN_LIST],
    counts: [u32; RUN_LIST],
}

impl Default for RunList {
    fn default() -> RunList {
        RunList {
            slots: [0.0; RUN_LIST],
            sums: [Moments::default(); RUN_LIST],
            counts: [0; RUN_LIST],
        }
    }
}

impl RunList {
    /// Flushes the first `len` runs, in order.
    #[inline(always)]
    fn flush(&self, len: usize, flush: &mut impl FnMut(u32, Moments, u32)) {
        let runs = self.slots.iter().zip(&self.sums).zip(&self.counts);
        for ((&s, &sum), &cells) in runs.take(len) {
            flush(s as u32, sum, cells);
        }
    }

    /// [`RunList::flush`] for [`sum_tile_avx2`]: without `COSTS` a run's cell count is its
    /// sums' last lane (the counts are not kept), and `cells` is 0.
    #[inline(always)]
    fn flush_runs<const COSTS: bool>(&self, len: usize, flush: &mut impl FnMut(u32, Moments, u32)) {
        if COSTS {
            return self.flush(len, flush);
        }
        for (&s, &sum) in self.slots.iter().zip(&self.sums).take(len) {
            flush(s as u32, sum, 0);
        }
    }
}

/// Tile `t`'s sums over `psi` (`w` cells a row, scaled by `scale`), flushed run by run (see
/// the module docs), through `runs`.
///
/// Summed inside the visitor of [`SpatialOrder::label_rows`] (one tile row a call, until
/// session 8) the runs' sums lived on the stack, the labelling's state having taken the
/// registers: a separate function per tile keeps them in registers.
///
/// [`SpatialOrder::label_rows`]: crate::labels::bucket_search::SpatialOrder::label_rows
#[inline(never)]
pub(crate) fn sum_tile<const COSTS: bool>(
    t: &TileAnswers<'_>,
    psi: &[f64],
    w: usize,
    scale: f64,
    runs: &mut RunList,
    mut flush: impl FnMut(u32, Moments, u32),
) {
    debug_assert!(t.width <= RUN_LIST && t.d.len() == t.width * t.height);
    if t.width <= BRANCHING_WIDTH {
        sum_tile_branching::<COSTS>(t, psi, w, scale, &mut flush);
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        unsafe {
            match t.width {
                8 => sum_tile_avx2::<COSTS, 8>(t, psi, w, scale, runs, &mut flush),
                4 => sum_tile_avx2::<COSTS, 4>(t, psi, w, scale, runs, &mut flush),
                _ => sum_tile_avx2::<COSTS, 0>(t, psi, w, scale, runs, &mut flush),
            }
        };
        return;
    }
    sum_tile_portable::<COSTS>(t, psi, w, scale, runs, &mut flush);
}

/// Tiles at most this wide are summed by [`sum_tile_branching`]: in rows of one or two cells
/// (1024^2 cells x 10^6 agents: tiles of 2 x 2) a run ends at most once a row, and the
/// list's flush loop, whose length varies tile by tile, cost more than the branch (measured,
/// session 9: the sums took a quarter more instructions, single-threaded steps 3% longer).
const BRANCHING_WIDTH: usize = 2;

/// [`sum_tile`] with a branch at each run's end, which flushes the run: session 8's loop,
/// for narrow tiles.
fn sum_tile_branching<const COSTS: bool>(
    t: &TileAnswers<'_>,
    psi: &[f64],
    w: usize,
    scale: f64,
    flush: &mut impl FnMut(u32, Moments, u32),
) {
    let width = t.width;
    for r in 0..t.height {
        let j = t.j0 + r;
        let (jf, at) = (j as f64, j * w + t.i0);
        let cells = r * width..(r + 1) * width;
        let (psi, d, slot) = (&psi[at..at + width], &t.d[cells.clone()], &t.slot[cells]);
        // The column as f64, counted (exact: below 2^53).
        let mut fi = t.i0 as f64;
        let mut s = slot[0];
        let (mut sum, mut cells) = (Moments::default(), 0);
        for ((&k, &d), &p) in slot.iter().zip(d).zip(psi) {
            if k != s {
                flush(s as u32, sum, if COSTS { cells } else { 0 });
                (s, sum, cells) = (k, Moments::default(), 0);
            }
            let m = p * scale;
            sum.mass += m;
            sum.mi += m * fi;
            sum.mj += m * jf;
            sum.cost += if COSTS { m * d } else { 1.0 };
            fi += 1.0;
            cells += 1;
        }
        flush(s as u32, sum, if COSTS { cells } else { 0 });
    }
}

/// The rows of tile `t` as (row index, its `psi`, `d` and `slot`), each paired with the
/// list's state: `row(j, psi, d, slot, len)` sums one row into `runs` from place `len` and
/// returns the new length; the list is flushed before a row that might not fit, and at the
/// end.
#[inline(always)]
fn each_row(
    t: &TileAnswers<'_>,
    psi: &[f64],
    w: usize,
    runs: &mut RunList,
    flush: &mut impl FnMut(u32, Moments, u32),
    mut row: impl FnMut(usize, &[f64], &[f64], &[f64], &mut RunList, usize) -> usize,
) {
    let width = t.width;
    let mut len = 0;
    for r in 0..t.height {
        if len + width > RUN_LIST {
            runs.flush(len, flush);
            len = 0;
        }
        let j = t.j0 + r;
        let at = j * w + t.i0;
        let cells = r * width..(r + 1) * width;
        let (psi, d, slot) = (&psi[at..at + width], &t.d[cells.clone()], &t.slot[cells]);
        len = row(j, psi, d, slot, runs, len);
    }
    runs.flush(len, flush);
}

/// [`sum_tile`] in scalar f64, the selects marked unpredictable (which the compiler keeps as
/// blends: plain ones it turned into branches).
fn sum_tile_portable<const COSTS: bool>(
    t: &TileAnswers<'_>,
    psi: &[f64],
    w: usize,
    scale: f64,
    runs: &mut RunList,
    flush: &mut impl FnMut(u32, Moments, u32),
) {
    let i0 = t.i0 as f64;
    each_row(t, psi, w, runs, flush, |j, psi, d, slot, runs, mut len| {
        let jf = j as f64;
        // The column as f64, counted (exact: below 2^53).
        let mut fi = i0;
        // No sorted index is NaN: a row's first cell starts a run.
        let mut last = f64::NAN;
        let (mut run, mut cells) = (Moments::default(), 0u32);
        for ((&k, &d), &p) in slot.iter().zip(d).zip(psi) {
            let more = k == last;
            last = k;
            len += !more as usize;
            let m = p * scale;
            let extend = |run: f64, cell: f64| select_unpredictable(more, run + cell, cell);
            run = Moments {
                mass: extend(run.mass, m),
                mi: extend(run.mi, m * fi),
                mj: extend(run.mj, m * jf),
                cost: extend(run.cost, if COSTS { m * d } else { 1.0 }),
            };
            cells = if COSTS {
                select_unpredictable(more, cells + 1, 1)
            } else {
                0
            };
            // `len` is at least 1 here (the row's first cell started a run) and at most
            // `RUN_LIST`: the list was flushed unless this row's cells fit.
            let i = (len - 1) % RUN_LIST;
            (runs.slots[i], runs.sums[i], runs.counts[i]) = (k, run, cells);
            fi += 1.0;
        }
        len
    });
}

/// [`sum_tile_portable`] with a run's four sums in one AVX2 vector: the cell's terms are
/// `m` times the vector `(1, i, j, d)` (`m * 1` is `m`), the run is extended by one addition
/// and one blend, and stored to the list as one vector. Without `COSTS` the last lane counts
/// the run's cells instead (a 1 per cell, exact), sparing a count kept apart.
///
/// Written over raw row pointers (one bounds check a row, not one a cell): the iterator
/// version ran about 35 instructions a cell, this one about 20.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sum_tile_avx2<const COSTS: bool, const WIDTH: usize>(
    t: &TileAnswers<'_>,
    psi: &[f64],
    w: usize,
    scale: f64,
    runs: &mut RunList,
    flush: &mut impl FnMut(u32, Moments, u32),
) {
    use std::arch::x86_64::*;
    // A tile width known at compile time (the common 8 and 4, [`sum_tile`]) unrolls each row.
    debug_assert!(WIDTH == 0 || WIDTH == t.width);
    let width = if WIDTH > 0 { WIDTH } else { t.width };
    assert!(width <= RUN_LIST && t.d.len() >= width * t.height && t.slot.len() >= t.d.len());
    let next = _mm256_setr_pd(0.0, 1.0, 0.0, 0.0);
    let one = _mm256_set1_pd(1.0);
    let mut len = 0usize;
    if WIDTH > 0 && WIDTH.is_multiple_of(4) {
        // The unrolled widths: four cells at a time (see `sum_fours_avx2`), over raw row
        // pointers checked once a tile.
        if t.height == 0 {
            return;
        }
        let last_row = (t.j0 + t.height - 1) * w + t.i0;
        assert!(last_row + WIDTH <= psi.len());
        let i0 = _mm256_add_pd(
            _mm256_set1_pd(t.i0 as f64),
            _mm256_setr_pd(0.0, 1.0, 2.0, 3.0),
        );
        let mut jf = t.j0 as f64;
        for r in 0..t.height {
            if len + width > RUN_LIST {
                runs.flush_runs::<COSTS>(len, flush);
                len = 0;
            }
            let (from, cells) = ((t.j0 + r) * w + t.i0, r * WIDTH);
            // SAFETY: AVX2 (this function's own features); `from + WIDTH <= psi.len()` (the
            // last row's, asserted above), `cells + WIDTH <= t.d.len() <= t.slot.len()`
            // (asserted above), and `len + WIDTH <= RUN_LIST`.
            len = unsafe {
                let row = (
                    psi.as_ptr().add(from),
                    t.d.as_ptr().add(cells),
                    t.slot.as_ptr().add(cells),
                );
                sum_fours_avx2::<COSTS, WIDTH>(row, (i0, jf), scale, runs, len)
            };
            jf += 1.0;
        }
        runs.flush_runs::<COSTS>(len, flush);
        return;
    }
    for r in 0..t.height {
        if len + width > RUN_LIST {
            runs.flush_runs::<COSTS>(len, flush);
            len = 0;
        }
        let j = t.j0 + r;
        let from = j * w + t.i0;
        let cells = r * width..(r + 1) * width;
        let (psi, d, slot) = (
            &psi[from..from + width],
            &t.d[cells.clone()],
            &t.slot[cells],
        );
        let (sums, slots, counts) = (
            runs.sums.as_mut_ptr(),
            runs.slots.as_mut_ptr(),
            runs.counts.as_mut_ptr(),
        );
        // (1, column, row, 0): the column counted (exact below 2^53); the last lane is the
        // cell's distance with `COSTS`, else replaced by the count's 1.
        let mut at = _mm256_setr_pd(1.0, t.i0 as f64, j as f64, 0.0);
        let mut last = _mm256_set1_pd(f64::NAN);
        let (mut run, mut count) = (_mm256_setzero_pd(), 0u32);
        // The place of the current run in the list: the row's first cell starts one (no
        // sorted index equals NaN), so it is `len` there, and at most `len + width - 1 <
        // RUN_LIST` (the list was flushed unless this row fits).
        let mut i = len.wrapping_sub(1);
        for c in 0..width {
            // SAFETY: `c < width`, the length of `psi`, `d` and `slot`; `i < RUN_LIST`
            // (above), within `sums`, `slots` and `counts`; `sums[i]` is a `Moments`, four
            // f64 aligned to 32 bytes.
            unsafe {
                let k = *slot.get_unchecked(c);
                let key = _mm256_set1_pd(k);
                let more = _mm256_cmp_pd::<_CMP_EQ_OQ>(key, last);
                last = key;
                let extends = (_mm256_movemask_pd(more) & 1) as usize;
                i = i.wrapping_add(1 - extends);
                debug_assert!(i < RUN_LIST);
                let m = _mm256_set1_pd(*psi.get_unchecked(c) * scale);
                let cell = if COSTS {
                    let of = _mm256_blend_pd::<0b1000>(at, _mm256_set1_pd(*d.get_unchecked(c)));
                    _mm256_mul_pd(m, of)
                } else {
                    _mm256_blend_pd::<0b1000>(_mm256_mul_pd(m, at), one)
                };
                run = _mm256_blendv_pd(cell, _mm256_add_pd(run, cell), more);
                _mm256_store_pd(sums.add(i).cast::<f64>(), run);
                *slots.add(i) = k;
                if COSTS {
                    count = select_unpredictable(extends != 0, count + 1, 1);
                    *counts.add(i) = count;
                }
                at = _mm256_add_pd(at, next);
            }
        }
        len = i.wrapping_add(1);
    }
    runs.flush_runs::<COSTS>(len, flush);
}

/// One tile row of `WIDTH` cells (a multiple of four) summed into `runs` from place `len`,
/// four cells at a time: the row's `psi`, `d` and `slot` (`WIDTH` each from these
/// pointers), its first four cells' columns and its row, as f64; returns the list's new
/// length. The same runs, bit for bit, as [`sum_tile_avx2`]'s cell loop: the same products
/// `m = psi * scale`, `m * i`, `m * j`, `m * d` (or 1), and each run extended by the same
/// additions in column order (a run's first cell is added to `+0`, as the branching loop
/// started it: `0 + cell`). The products are formed four cells a vector and transposed into
/// one vector a cell, and a run is extended by masking instead of a blend; the row's set-up
/// is paid once a tile. Session 16, callgrind at 4096^2 x 10^6: 147 instructions a row of 8
/// cells (its run flushes apart), the tile sums 538.7 M -> 450.4 M a step.
///
/// # Safety
/// The CPU must support AVX2; `psi`, `d` and `slot` must be valid for `WIDTH` reads;
/// `len + WIDTH <= RUN_LIST`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn sum_fours_avx2<const COSTS: bool, const WIDTH: usize>(
    (psi, d, slot): (*const f64, *const f64, *const f64),
    (i0, j): (std::arch::x86_64::__m256d, f64),
    scale: f64,
    runs: &mut RunList,
    len: usize,
) -> usize {
    use std::arch::x86_64::*;
    debug_assert!(WIDTH.is_multiple_of(4) && len + WIDTH <= RUN_LIST);
    let (sums, slots, counts) = (
        runs.sums.as_mut_ptr(),
        runs.slots.as_mut_ptr(),
        runs.counts.as_mut_ptr(),
    );
    let (scale, jf, one) = (
        _mm256_set1_pd(scale),
        _mm256_set1_pd(j),
        _mm256_set1_pd(1.0),
    );
    let mut cols = i0;
    // The agent of the cell before (none before the row's first: no sorted index is NaN).
    let mut last = _mm256_set1_pd(f64::NAN);
    let mut run = _mm256_setzero_pd();
    let mut count = 0u32;
    // The current run's place: the row's first cell starts one at `len` (see the caller).
    let mut i = len.wrapping_sub(1);
    for c in (0..WIDTH).step_by(4) {
        // SAFETY (the reads): `c + 4 <= WIDTH`.
        let m = _mm256_mul_pd(_mm256_loadu_pd(psi.add(c)), scale);
        let fourth = if COSTS {
            _mm256_mul_pd(m, _mm256_loadu_pd(d.add(c)))
        } else {
            one
        };
        let (mi, mj) = (_mm256_mul_pd(m, cols), _mm256_mul_pd(m, jf));
        cols = _mm256_add_pd(cols, _mm256_set1_pd(4.0));
        // Transposed: cell `k`'s terms (m, m i, m j, fourth) in one vector.
        let (t0, t1) = (_mm256_unpacklo_pd(m, mi), _mm256_unpackhi_pd(m, mi));
        let (t2, t3) = (
            _mm256_unpacklo_pd(mj, fourth),
            _mm256_unpackhi_pd(mj, fourth),
        );
        let cells = [
            _mm256_permute2f128_pd::<0x20>(t0, t2),
            _mm256_permute2f128_pd::<0x20>(t1, t3),
            _mm256_permute2f128_pd::<0x31>(t0, t2),
            _mm256_permute2f128_pd::<0x31>(t1, t3),
        ];
        for (lane, cell) in cells.into_iter().enumerate() {
            // SAFETY: `c + lane < WIDTH`.
            let key = _mm256_broadcast_sd(&*slot.add(c + lane));
            let more = _mm256_cmp_pd::<_CMP_EQ_OQ>(key, last);
            last = key;
            let extends = (_mm256_movemask_pd(more) & 1) as usize;
            i = i.wrapping_add(1 - extends);
            debug_assert!(i < RUN_LIST);
            run = _mm256_add_pd(cell, _mm256_and_pd(run, more));
            // SAFETY: `i < len + WIDTH <= RUN_LIST` (one place a run, the first at `len`),
            // within `sums`, `slots` and `counts`; `sums[i]` is four f64 aligned to 32 bytes.
            _mm256_store_pd(sums.add(i).cast::<f64>(), run);
            _mm_store_sd(slots.add(i), _mm256_castpd256_pd128(key));
            if COSTS {
                count = select_unpredictable(extends != 0, count + 1, 1);
                *counts.add(i) = count;
            }
        }
    }
    i.wrapping_add(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One flushed run: sorted index, the bits of its four sums, cells.
    type Flushed = (u32, [u64; 4], u32);

    /// The branching loop of session 8, the reference: a run flushed at each change of agent
    /// and at each row's end, its sums started from zero.
    fn reference(
        t: &TileAnswers<'_>,
        psi: &[f64],
        w: usize,
        scale: f64,
        costs: bool,
    ) -> Vec<Flushed> {
        let mut out = Vec::new();
        let bits = |m: &Moments| [m.mass, m.mi, m.mj, m.cost].map(f64::to_bits);
        for r in 0..t.height {
            let j = t.j0 + r;
            let (mut s, mut sum, mut cells) = (t.slot[r * t.width], Moments::default(), 0);
            for c in 0..t.width {
                let (k, d, p) = (
                    t.slot[r * t.width + c],
                    t.d[r * t.width + c],
                    psi[j * w + t.i0 + c],
                );
                // Without costs the last lane counts the cells and `cells` is 0.
                let cells_of = |cells: u32| if costs { cells } else { 0 };
                if k != s {
                    out.push((s as u32, bits(&sum), cells_of(cells)));
                    (s, sum, cells) = (k, Moments::default(), 0);
                }
                let m = p * scale;
                sum.mass += m;
                sum.mi += m * (t.i0 + c) as f64;
                sum.mj += m * j as f64;
                sum.cost += if costs { m * d } else { 1.0 };
                cells += 1;
            }
            out.push((s as u32, bits(&sum), if costs { cells } else { 0 }));
        }
        out
    }

    /// Every way's runs (branching, branch-free portable, AVX2, and the dispatch with its
    /// unrolled 8- and 4-wide rows) equal the reference's bit for bit, on tiles of every width up to
    /// the widest (lists flushed mid-tile), with agents in long runs, alternating every
    /// cell, in random runs, one agent for the whole tile, and zero and tiny densities.
    #[test]
    fn runs_equal_the_branching_loop() {
        let mut state = 5u64;
        let mut r = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            state >> 33
        };
        let (w, h) = (80usize, 70usize);
        for round in 0..400 {
            let width = 1 + round % 32;
            let height = 1 + (round / 7) % 33;
            let (i0, j0) = (round % (w - width), (3 * round) % (h - height));
            let psi: Vec<f64> = (0..w * h)
                .map(|_| match r() % 5 {
                    0 => 0.0,
                    1 => 1e-300 * (r() % 100) as f64,
                    _ => (r() % 1000) as f64 / 7.0,
                })
                .collect();
            let cells = width * height;
            let pattern = round % 4;
            let mut agent = 1000.0 + (r() % 50) as f64;
            let slot: Vec<f64> = (0..cells)
                .map(|c| {
                    match pattern {
                        0 => {}
                        1 => agent = 7.0 + (c % 2) as f64,
                        2 if r() % 3 == 0 => agent = (r() % 6) as f64,
                        _ => {}
                    }
                    agent
                })
                .collect();
            let d: Vec<f64> = (0..cells).map(|_| (r() % 997) as f64 / 13.0).collect();
            let t = TileAnswers {
                i0,
                j0,
                width,
                height,
                d: &d,
                slot: &slot,
            };
            let scale = 0.25;
            for costs in [false, true] {
                let want = reference(&t, &psi, w, scale, costs);
                let mut got = Vec::new();
                let mut keep = |s: u32, m: Moments, cells: u32| {
                    got.push((s, [m.mass, m.mi, m.mj, m.cost].map(f64::to_bits), cells));
                };
                if costs {
                    sum_tile_branching::<true>(&t, &psi, w, scale, &mut keep);
                } else {
                    sum_tile_branching::<false>(&t, &psi, w, scale, &mut keep);
                }
                assert_eq!(got, want, "branching, round {round}, costs {costs}");
                got.clear();
                let mut keep = |s: u32, m: Moments, cells: u32| {
                    got.push((s, [m.mass, m.mi, m.mj, m.cost].map(f64::to_bits), cells));
                };
                let mut runs = RunList::default();
                if costs {
                    sum_tile_portable::<true>(&t, &psi, w, scale, &mut runs, &mut keep);
                } else {
                    sum_tile_portable::<false>(&t, &psi, w, scale, &mut runs, &mut keep);
                }
                assert_eq!(got, want, "portable, round {round}, costs {costs}");
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!("avx2") {
                    got.clear();
                    let mut keep = |s: u32, m: Moments, cells: u32| {
                        got.push((s, [m.mass, m.mi, m.mj, m.cost].map(f64::to_bits), cells));
                    };
                    // SAFETY: AVX2 checked just above.
                    unsafe {
                        if costs {
                            sum_tile_avx2::<true, 0>(&t, &psi, w, scale, &mut runs, &mut keep);
                        } else {
                            sum_tile_avx2::<false, 0>(&t, &psi, w, scale, &mut runs, &mut keep);
                        }
                    }
                    assert_eq!(got, want, "avx2, round {round}, costs {costs}");
                    // And through the dispatch, which unrolls 8-wide rows.
                    got.clear();
                    let mut keep = |s: u32, m: Moments, cells: u32| {
                        got.push((s, [m.mass, m.mi, m.mj, m.cost].map(f64::to_bits), cells));
                    };
                    if costs {
                        sum_tile::<true>(&t, &psi, w, scale, &mut runs, &mut keep);
                    } else {
                        sum_tile::<false>(&t, &psi, w, scale, &mut runs, &mut keep);
                    }
                    assert_eq!(got, want, "sum_tile, round {round}, costs {costs}");
                }
            }
        }
    }
}
