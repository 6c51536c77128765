//! The nearest-candidate kernel for tiles of more than a few cells, in blocks of
//! [`LANES`] columns by up to [`BLOCK_ROWS`] rows, the block's running bests held in registers.
//!
//! Inputs: the tile's column centres and row centres (m), and spans of candidates (positions
//! in sorted order, the span's first sorted index). Output, per cell row-major over the tile:
//! the smallest squared distance and the sorted index of the first candidate (in span order)
//! at that distance, and whether any candidate's distance *equalled* a cell's running best.
//!
//! Invariant: every distance is `ex * ex + ey * ey` with `ex = qx - x`, `ey = qy - y`, the
//! same operations (no fused multiply-add) as [`Frame::cell_centre`]-based brute force, so the
//! same bits. The kernel keeps no input indices: a strict `<` keeps the first of equally near
//! candidates, which is the tie rule's answer only by chance. So it reports every equality it
//! meets; where none was met, each cell's minimum is unique and the answer exact, and where
//! one was (lattice-aligned swarms, duplicates: rare in a spread swarm), the caller redoes the
//! tile with the keyed kernel ([`super::keyed::nearest_kernel`]).
//!
//! Why separable: a cell's distance to a candidate splits into a column term and a row term,
//! so one vector of column terms (one subtraction and product per candidate) serves every row
//! of the block, each row adding its own row term, where the per-cell kernel subtracts and
//! squares both coordinates for every cell; with no keys to compare and blend, a row of four
//! cells takes six vector operations per candidate instead of about fifteen.
//!
//! [`Frame::cell_centre`]: crate::world::Frame::cell_centre

use super::LANES;

/// Most tile rows one block holds: its bests (two vectors a row) and temporaries fit the 16
/// AVX2 registers.
pub(super) const BLOCK_ROWS: usize = 4;

/// One span of candidates: positions in sorted order from sorted index `first`.
#[derive(Clone, Copy)]
pub(super) struct Span<'c> {
    pub x: &'c [f64],
    pub y: &'c [f64],
    pub first: usize,
}

/// One block's running bests, `R` rows of [`LANES`] cells: squared distance and sorted index
/// (as f64, exact below 2^53), and whether some candidate tied a best.
struct Block<const R: usize> {
    d: [[f64; LANES]; R],
    slot: [[f64; LANES]; R],
    tie: bool,
}

/// Each cell's nearest candidate of `spans` over the tile with column centres `cols` and row
/// centres `rows`: into `d` and `slot` (row-major, `cols.len() * rows.len()` each). Returns
/// true when some candidate was exactly as near as a cell's running best (the answers may
/// then break a tie the wrong way: see the module docs).
pub(super) fn nearest_blocks(
    cols: &[f64],
    rows: &[f64],
    spans: &[Span<'_>],
    d: &mut [f64],
    slot: &mut [f64],
) -> bool {
    dispatch(
        #[inline(always)]
        |kernel| each_block(cols, rows, spans, d, slot, kernel),
    )
}

/// [`nearest_blocks`] for a tile of few cells, given cell by cell: `qx`, `qy` are the
/// centres (row-major, padded to a multiple of [`LANES`]), each group of [`LANES`] a block of
/// one "row" whose lanes carry their own row centres. Writes `d` and `slot` for every padded
/// cell; returns whether some candidate tied a best.
pub(super) fn nearest_groups(
    qx: &[f64],
    qy: &[f64],
    spans: &[Span<'_>],
    d: &mut [f64],
    slot: &mut [f64],
) -> bool {
    dispatch(
        #[inline(always)]
        |kernel| each_group(qx, qy, spans, d, slot, kernel),
    )
}

/// Runs `f` with the AVX2 kernel, compiled for AVX2, where the CPU has it, else with the
/// portable one. `f` must be `#[inline(always)]` for the AVX2 code to inline into it.
#[inline(always)]
fn dispatch(f: impl FnOnce(Kernel) -> bool) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { with_avx2(f) };
    }
    f(Kernel::Portable)
}

/// `f(Kernel::Avx2)` compiled for AVX2, with [`block_avx2`] inlined.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn with_avx2(f: impl FnOnce(Kernel) -> bool) -> bool {
    f(Kernel::Avx2)
}

/// Which block update [`run`] calls.
#[derive(Clone, Copy)]
enum Kernel {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
}

/// Splits the tile into blocks (a last group of three columns padded with a copy of its last
/// column, whose answers are dropped) and runs each block over every span. One or two
/// columns left over go in flat groups of [`LANES`] of their cells instead ([`leftover`]).
#[inline(always)]
fn each_block(
    cols: &[f64],
    rows: &[f64],
    spans: &[Span<'_>],
    d: &mut [f64],
    slot: &mut [f64],
    kernel: Kernel,
) -> bool {
    let (w, h) = (cols.len(), rows.len());
    debug_assert!(d.len() == w * h && slot.len() == w * h);
    let blocked = if w % LANES <= 2 { w - w % LANES } else { w };
    let mut tie = leftover(cols, rows, blocked, spans, d, slot, kernel);
    for c0 in (0..blocked).step_by(LANES) {
        let qx: [f64; LANES] = std::array::from_fn(|t| cols[(c0 + t).min(w - 1)]);
        for r0 in (0..h).step_by(BLOCK_ROWS) {
            let qy: [f64; LANES] = std::array::from_fn(|t| rows[(r0 + t).min(h - 1)]);
            let at = Place { w, c0, r0 };
            tie |= match h - r0 {
                1 => store(run::<1, false>(&qx, &qy, spans, kernel), at, d, slot),
                2 => store(run::<2, false>(&qx, &qy, spans, kernel), at, d, slot),
                3 => store(run::<3, false>(&qx, &qy, spans, kernel), at, d, slot),
                _ => store(
                    run::<BLOCK_ROWS, false>(&qx, &qy, spans, kernel),
                    at,
                    d,
                    slot,
                ),
            };
        }
    }
    tie
}

/// The columns from `from` on (one or two), in flat groups of [`LANES`] cells taken
/// row-major over those columns (the last group padded with copies of its last cell): a
/// padded block of four columns would give them a quarter or half of its lanes (at 10^6
/// agents on 4096^2 cells, tiles of 6 x 6: 12 cells in 24 lanes, against 12 in 12 here).
/// Returns whether some candidate tied a best.
#[inline(always)]
fn leftover(
    cols: &[f64],
    rows: &[f64],
    from: usize,
    spans: &[Span<'_>],
    d: &mut [f64],
    slot: &mut [f64],
    kernel: Kernel,
) -> bool {
    let (w, strip) = (cols.len(), cols.len() - from);
    let cells = strip * rows.len();
    let mut tie = false;
    for g in (0..cells).step_by(LANES) {
        let at = |t: usize| {
            let q = (g + t).min(cells - 1);
            (from + q % strip, q / strip)
        };
        let qx: [f64; LANES] = std::array::from_fn(|t| cols[at(t).0]);
        let qy: [f64; LANES] = std::array::from_fn(|t| rows[at(t).1]);
        let b = run::<1, true>(&qx, &qy, spans, kernel);
        for t in 0..LANES.min(cells - g) {
            let (i, j) = at(t);
            d[j * w + i] = b.d[0][t];
            slot[j * w + i] = b.slot[0][t];
        }
        tie |= b.tie;
    }
    tie
}

/// [`nearest_groups`]' loop: each group of [`LANES`] cells a flat block.
#[inline(always)]
fn each_group(
    qx: &[f64],
    qy: &[f64],
    spans: &[Span<'_>],
    d: &mut [f64],
    slot: &mut [f64],
    kernel: Kernel,
) -> bool {
    debug_assert!(qx.len().is_multiple_of(LANES));
    let mut tie = false;
    for g in (0..qx.len()).step_by(LANES) {
        let lanes = |v: &[f64]| -> [f64; LANES] { v[g..g + LANES].try_into().unwrap() };
        let b = run::<1, true>(&lanes(qx), &lanes(qy), spans, kernel);
        d[g..g + LANES].copy_from_slice(&b.d[0]);
        slot[g..g + LANES].copy_from_slice(&b.slot[0]);
        tie |= b.tie;
    }
    tie
}

/// Where a block lies in its tile: tile width, first column and first row.
#[derive(Clone, Copy)]
struct Place {
    w: usize,
    c0: usize,
    r0: usize,
}

/// One block of `R` rows over every span (`FLAT`: one row whose lanes have their own row
/// centres `qy`).
#[inline(always)]
fn run<const R: usize, const FLAT: bool>(
    qx: &[f64; LANES],
    qy: &[f64; LANES],
    spans: &[Span<'_>],
    kernel: Kernel,
) -> Block<R> {
    let mut b = Block::<R> {
        d: [[f64::INFINITY; LANES]; R],
        slot: [[0.0; LANES]; R],
        tie: false,
    };
    for span in spans {
        match kernel {
            Kernel::Portable => block_portable::<R, FLAT>(qx, qy, span, &mut b),
            // SAFETY: `Kernel::Avx2` is only passed from `with_avx2`, whose callers checked
            // the CPU for AVX2.
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => unsafe { block_avx2::<R, FLAT>(qx, qy, span, &mut b) },
        }
    }
    b
}

/// Stores block `b`'s answers at `at` in the tile's `d` and `slot`; returns its tie flag.
#[inline(always)]
fn store<const R: usize>(b: Block<R>, at: Place, d: &mut [f64], slot: &mut [f64]) -> bool {
    let cols = (at.w - at.c0).min(LANES);
    for r in 0..R {
        let from = (at.r0 + r) * at.w + at.c0;
        // A whole block row as a copy of fixed length, which compiles to vector moves (one of
        // variable length was a `memcpy` call: four a tile at 1024^2 x 10^5).
        if cols == LANES {
            d[from..from + LANES].copy_from_slice(&b.d[r]);
            slot[from..from + LANES].copy_from_slice(&b.slot[r]);
        } else {
            d[from..from + cols].copy_from_slice(&b.d[r][..cols]);
            slot[from..from + cols].copy_from_slice(&b.slot[r][..cols]);
        }
    }
    b.tie
}

/// One block's update from one span, lane by lane: row `r` of the block has row centre
/// `qy[r]` (with `FLAT`, lane `t` has its own, `qy[t]`), lane `t` column centre `qx[t]`.
#[inline(always)]
fn block_portable<const R: usize, const FLAT: bool>(
    qx: &[f64; LANES],
    qy: &[f64; LANES],
    c: &Span<'_>,
    b: &mut Block<R>,
) {
    for (at, (&x, &y)) in c.x.iter().zip(c.y).enumerate() {
        let id = (c.first + at) as f64;
        let ex2: [f64; LANES] = std::array::from_fn(|t| (qx[t] - x) * (qx[t] - x));
        for r in 0..R {
            for t in 0..LANES {
                let ey = qy[if FLAT { t } else { r }] - y;
                let e = ex2[t] + ey * ey;
                b.tie |= e == b.d[r][t];
                if e < b.d[r][t] {
                    b.d[r][t] = e;
                    b.slot[r][t] = id;
                }
            }
        }
    }
}

/// [`block_portable`] in AVX2 vectors: the same subtractions, products and sums, so the
/// same bits; each row's term is one lane of a vector of four rows' terms, broadcast (with
/// `FLAT`, the vector itself).
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn block_avx2<const R: usize, const FLAT: bool>(
    qx: &[f64; LANES],
    qy: &[f64; LANES],
    c: &Span<'_>,
    b: &mut Block<R>,
) {
    use std::arch::x86_64::*;
    // SAFETY (every intrinsic below): AVX2 is enabled, and the loads and stores go through
    // arrays of exactly four f64.
    let (gx, gy) = (_mm256_loadu_pd(qx.as_ptr()), _mm256_loadu_pd(qy.as_ptr()));
    let mut d: [__m256d; R] = std::array::from_fn(|r| _mm256_loadu_pd(b.d[r].as_ptr()));
    let mut s: [__m256d; R] = std::array::from_fn(|r| _mm256_loadu_pd(b.slot[r].as_ptr()));
    let mut tie = _mm256_setzero_pd();
    let mut id = _mm256_set1_pd(c.first as f64);
    let one = _mm256_set1_pd(1.0);
    for (&x, &y) in c.x.iter().zip(c.y) {
        let ex = _mm256_sub_pd(gx, _mm256_set1_pd(x));
        let ex2 = _mm256_mul_pd(ex, ex);
        let ey = _mm256_sub_pd(gy, _mm256_set1_pd(y));
        let ey2 = _mm256_mul_pd(ey, ey);
        for r in 0..R {
            let row = match r {
                _ if FLAT => ey2,
                0 => _mm256_permute4x64_pd::<0x00>(ey2),
                1 => _mm256_permute4x64_pd::<0x55>(ey2),
                2 => _mm256_permute4x64_pd::<0xAA>(ey2),
                _ => _mm256_permute4x64_pd::<0xFF>(ey2),
            };
            let e = _mm256_add_pd(ex2, row);
            let nearer = _mm256_cmp_pd::<_CMP_LT_OQ>(e, d[r]);
            tie = _mm256_or_pd(tie, _mm256_cmp_pd::<_CMP_EQ_OQ>(e, d[r]));
            d[r] = _mm256_blendv_pd(d[r], e, nearer);
            s[r] = _mm256_blendv_pd(s[r], id, nearer);
        }
        id = _mm256_add_pd(id, one);
    }
    for r in 0..R {
        _mm256_storeu_pd(b.d[r].as_mut_ptr(), d[r]);
        _mm256_storeu_pd(b.slot[r].as_mut_ptr(), s[r]);
    }
    b.tie |= _mm256_movemask_pd(tie) != 0;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2 block gives the portable one's bits and tie flag, on lattice candidates that
    /// tie and on scattered ones, for every block height and the flat groups.
    #[test]
    fn the_avx2_block_equals_the_portable_one() {
        #[cfg(target_arch = "x86_64")]
        {
            if !std::arch::is_x86_feature_detected!("avx2") {
                return;
            }
            let mut r = super::super::tests::lcg(99);
            let mut ties = 0;
            for round in 0..300 {
                let lattice = round % 2 == 0;
                let mut coord = || super::super::tests::kernel_coordinate(lattice, &mut r);
                let n = 1 + round % 30;
                let x: Vec<f64> = (0..n).map(|_| coord()).collect();
                let y: Vec<f64> = (0..n).map(|_| coord()).collect();
                let qx: [f64; LANES] = std::array::from_fn(|_| coord());
                let qy: [f64; LANES] = std::array::from_fn(|_| coord());
                let span = Span {
                    x: &x,
                    y: &y,
                    first: 7 * round,
                };
                fn check<const R: usize, const FLAT: bool>(
                    qx: &[f64; LANES],
                    qy: &[f64; LANES],
                    span: &Span<'_>,
                ) -> bool {
                    let fresh = || Block::<R> {
                        d: [[f64::INFINITY; LANES]; R],
                        slot: [[0.0; LANES]; R],
                        tie: false,
                    };
                    let (mut want, mut got) = (fresh(), fresh());
                    block_portable::<R, FLAT>(qx, qy, span, &mut want);
                    // SAFETY: AVX2 checked by the caller.
                    unsafe { block_avx2::<R, FLAT>(qx, qy, span, &mut got) };
                    for r in 0..R {
                        for t in 0..LANES {
                            assert_eq!(got.d[r][t].to_bits(), want.d[r][t].to_bits());
                            assert_eq!(got.slot[r][t], want.slot[r][t]);
                        }
                    }
                    assert_eq!(got.tie, want.tie);
                    want.tie
                }
                ties += check::<1, false>(&qx, &qy, &span) as usize;
                ties += check::<2, false>(&qx, &qy, &span) as usize;
                ties += check::<3, false>(&qx, &qy, &span) as usize;
                ties += check::<4, false>(&qx, &qy, &span) as usize;
                ties += check::<1, true>(&qx, &qy, &span) as usize;
            }
            assert!(ties > 0, "the lattice rounds should meet ties");
        }
    }

    /// A tile of scattered candidates (no ties) gets each cell's exact nearest, for every
    /// width (one or two columns left over go to flat groups, three to a padded block) and
    /// height (partial last blocks of rows, a padded last flat group).
    #[test]
    fn blocks_find_each_cells_nearest() {
        for (w, h) in (1..=11).flat_map(|w| (1..=7).map(move |h| (w, h))) {
            let cols: Vec<f64> = (0..w).map(|i| i as f64 + 0.5).collect();
            let rows: Vec<f64> = (0..h).map(|j| j as f64 + 0.5).collect();
            let x: Vec<f64> = (0..9)
                .map(|c| (c as f64 * 0.77).fract() * w as f64)
                .collect();
            let y: Vec<f64> = (0..9)
                .map(|c| (c as f64 * 0.61).fract() * h as f64)
                .collect();
            let spans = [
                Span {
                    x: &x[..4],
                    y: &y[..4],
                    first: 100,
                },
                Span {
                    x: &x[4..],
                    y: &y[4..],
                    first: 200,
                },
            ];
            let (mut d, mut slot) = (vec![f64::NAN; w * h], vec![f64::NAN; w * h]);
            let tie = nearest_blocks(&cols, &rows, &spans, &mut d, &mut slot);
            assert!(!tie, "{w} x {h}");
            for (j, &qy) in rows.iter().enumerate() {
                for (i, &qx) in cols.iter().enumerate() {
                    let (best, c) = (0..9)
                        .map(|c| ((qx - x[c]) * (qx - x[c]) + (qy - y[c]) * (qy - y[c]), c))
                        .min_by(|a, b| a.0.total_cmp(&b.0))
                        .unwrap();
                    let id = if c < 4 { 100 + c } else { 196 + c };
                    let at = j * w + i;
                    assert_eq!(
                        d[at].to_bits(),
                        best.to_bits(),
                        "{w} x {h}: cell ({i}, {j})"
                    );
                    assert_eq!(slot[at], id as f64, "{w} x {h}: cell ({i}, {j})");
                }
            }
        }
    }
}
