//! Integrals over label runs, from per-row prefix sums of Psi (the CPU fast path).
//!
//! For a fixed density the prefix sums `sum Psi`, `sum Psi i`, `sum Psi i^2` along every row
//! are built once; each run `[a, b)` of row `j` then adds its mass, moments and cost in O(1),
//! so a step costs O(number of runs) instead of O(cells). The run moments give the same f64
//! integrals as [`super::cpu::integrate`] up to rounding: the prefix differences are good to
//! about 1e-16 of a row's total, i.e. relative 1e-12 for all but the lightest runs of heavy
//! rows (`tests/cpu_paths.rs`). Both paths sum Psi scaled by a power of two
//! (`integrals::sum_scale`), so sums of huge densities do not overflow.

use super::cpu::{banded, banded_with, finish};
use super::AgentCell;
use crate::density::ResolvedDensity;
use crate::labels::sweep::Runs;
use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;

/// Row prefix sums of Psi, Psi i and Psi i^2 (i the column), `width + 1` per row,
/// interleaved so one run's lookups touch two cache lines rather than six; all of
/// `Psi * scale` for a power of two `scale` (`integrals::sum_scale` of the largest Psi).
#[derive(Clone, Debug)]
pub struct RowSums {
    width: usize,
    pub(crate) scale: f64,
    sums: Vec<[f64; 3]>,
}

impl RowSums {
    /// Prefix sums of the row-major samples `psi` of a `width`-wide grid.
    pub fn new(psi: &[f64], width: usize) -> RowSums {
        let mut sums = RowSums::empty();
        let mut copy = psi.to_vec();
        let largest = psi.iter().fold(0.0f64, |m, &v| m.max(v));
        sums.fill(width, super::sum_scale(largest), &mut copy, |j, row| {
            row.copy_from_slice(&psi[j * width..(j + 1) * width])
        });
        sums
    }

    /// Reserves the prefix sums of a `frame`'s grid up front (fallibly, see
    /// [`crate::memory::try_reserve`]), so that sampling never allocates.
    pub fn reserve(&mut self, frame: &Frame) -> crate::error::Result<()> {
        let g = frame.grid;
        let n = g.height as usize * (g.width as usize + 1);
        crate::memory::try_reserve(&mut self.sums, n, "the density's row prefix sums")
    }

    /// No rows yet; [`RowSums::sample`] fills it.
    pub fn empty() -> RowSums {
        RowSums {
            width: 0,
            scale: 1.0,
            sums: Vec::new(),
        }
    }

    /// Samples `density` at every cell centre of `frame` into `psi` (row-major) and builds
    /// the prefix sums in the same pass, reusing both allocations.
    pub fn sample(&mut self, density: &ResolvedDensity<'_>, frame: &Frame, psi: &mut Vec<f64>) {
        psi.resize(frame.grid.cells(), 0.0);
        let d = frame.cell_size();
        let (x0, y0) = (frame.world.x0, frame.world.y0);
        let scale = super::sum_scale(density.bound());
        self.fill(frame.grid.width as usize, scale, psi, |j, row| {
            // The same centres as Frame::cell_centre, without its per-call divisions.
            density.fill_row(x0, d.x, y0 + (j as f64 + 0.5) * d.y, row);
        });
    }

    /// Fills `psi` row by row with `row(j, psi_row)` and builds the prefix sums of
    /// `psi * scale`.
    fn fill(
        &mut self,
        width: usize,
        scale: f64,
        psi: &mut [f64],
        row: impl Fn(usize, &mut [f64]) + Sync,
    ) {
        let n = (width + 1) * (psi.len() / width);
        self.width = width;
        self.scale = scale;
        self.sums.resize(n, [0.0; 3]);
        psi.par_chunks_mut(width)
            .zip(self.sums.par_chunks_mut(width + 1))
            .enumerate()
            .for_each(|(j, (p, sums))| {
                row(j, p);
                let (mut t0, mut t1, mut t2) = (0.0, 0.0, 0.0);
                sums[0] = [0.0; 3];
                for (i, &v) in p.iter().enumerate() {
                    let x = i as f64;
                    let v = v * scale;
                    t0 += v;
                    t1 += v * x;
                    t2 += v * x * x;
                    sums[i + 1] = [t0, t1, t2];
                }
            });
    }

    /// Asks for the cache lines of row `j`'s prefix sum before column `a` (as [`RowSums::span`]
    /// reads it), without waiting for them: the sums are 24 bytes a cell (25 MB at 1024^2),
    /// and a run's two ends are each a cache miss the arithmetic between them does not
    /// hide. Only a hint: nothing is read; out-of-range arguments ask for nothing.
    #[inline]
    pub(crate) fn prefetch(&self, j: usize, a: u32) {
        if let Some(entry) = self.sums.get(j * (self.width + 1) + a as usize) {
            crate::simd::prefetch_read(entry);
        }
    }

    /// Asks for the prefix sums at every run end of row `j` of `runs` (nothing past the last
    /// row): [`integrate`]'s loops call it [`SUMS_AHEAD`] rows ahead of the row they sum, so
    /// that the run ends' cache misses overlap the rows between.
    #[inline]
    pub(crate) fn prefetch_runs(&self, runs: &Runs, j: usize) {
        if j < runs.height() {
            runs.row(j).for_each(|(a, _, _)| self.prefetch(j, a));
            self.prefetch(j, runs.width);
        }
    }

    /// `(sum Psi, sum Psi i, sum Psi i^2)` over columns `a..b` of row `j`.
    pub(crate) fn span(&self, j: usize, a: u32, b: u32) -> (f64, f64, f64) {
        let row = j * (self.width + 1);
        let (a, b) = (row + a as usize, row + b as usize);
        (
            self.sums[b][0] - self.sums[a][0],
            self.sums[b][1] - self.sums[a][1],
            self.sums[b][2] - self.sums[a][2],
        )
    }
}

/// How many rows ahead of the row it sums an integration asks for the prefix sums its runs
/// will read ([`RowSums::prefetch_runs`]): the sums are 24 bytes a cell, many times the
/// cache, and each run end was a cache miss the few operations per run did not hide (most of
/// the geodesic integration's time in session 9's profile).
pub(crate) const SUMS_AHEAD: usize = 2;

/// Per-agent integrals from label runs and row sums; `bound` sets the emptiness threshold
/// exactly as in [`super::cpu::integrate`].
pub fn integrate(
    frame: &Frame,
    sums: &RowSums,
    runs: &Runs,
    positions: &[DVec2],
    bound: f64,
) -> Vec<AgentCell> {
    let grid = grid_positions(frame, positions);
    let d = frame.cell_size();
    let acc = banded(
        runs.height(),
        positions.len(),
        runs.start.len(),
        |j, acc| {
            sums.prefetch_runs(runs, j + SUMS_AHEAD);
            for (a, e, k) in runs.row(j) {
                add_run(acc, j, a, e, k, sums.span(j, a, e), &grid, d);
            }
        },
    );
    finish(frame, acc, positions, bound, sums.scale)
}

/// Per-agent integrals of a density sampled row by row into a scratch row, each run summed
/// straight from the samples: for a density that changes every step, where building (and
/// then using once) the prefix sums of [`RowSums::sample`] would write three grid-sized
/// arrays for nothing. Equal to [`integrate`] up to rounding.
pub fn integrate_sampled(
    frame: &Frame,
    density: &ResolvedDensity<'_>,
    runs: &Runs,
    positions: &[DVec2],
    bound: f64,
) -> Vec<AgentCell> {
    let grid = grid_positions(frame, positions);
    let d = frame.cell_size();
    let (x0, y0) = (frame.world.x0, frame.world.y0);
    let width = frame.grid.width as usize;
    let scale = super::sum_scale(bound);
    let acc = banded_with(
        runs.height(),
        positions.len(),
        frame.grid.cells(),
        || vec![0.0; width],
        |j, acc, row| {
            // A row whose mirror row (about the middle of the grid) holds the same samples
            // bit for bit, as under a density centred in the world, is sampled once for
            // both, by the lower of the two.
            let h = runs.height();
            let y = |j: usize| y0 + (j as f64 + 0.5) * d.y;
            let m = h - 1 - j;
            let paired = m != j && density.same_rows(y(j), y(m));
            if paired && m < j {
                return;
            }
            density.fill_row(x0, d.x, y(j), row);
            for r in std::iter::once(j).chain(paired.then_some(m)) {
                for (a, e, k) in runs.row(r) {
                    let s = crate::simd::vectorised(
                        #[inline(always)]
                        || run_moments(&row[a as usize..e as usize], a, scale),
                    );
                    add_run(acc, r, a, e, k, s, &grid, d);
                }
            }
        },
    );
    finish(frame, acc, positions, bound, scale)
}

/// Agent positions in cell-index units, where cell (i, j) has its centre at (i, j).
pub(crate) fn grid_positions(frame: &Frame, positions: &[DVec2]) -> Vec<DVec2> {
    positions.iter().map(|&p| frame.to_grid(p)).collect()
}

/// `(sum Psi, sum Psi i, sum Psi i^2)` of `Psi * scale` over the samples `psi` of columns
/// `a..`, in four
/// interleaved partial sums (a fixed order, so the result is deterministic) so the loop is
/// not bound by one chain of dependent additions.
#[inline(always)]
fn run_moments(psi: &[f64], a: u32, scale: f64) -> (f64, f64, f64) {
    const L: usize = 4;
    let (mut s0, mut s1, mut s2) = ([0.0; L], [0.0; L], [0.0; L]);
    let mut chunks = psi.chunks_exact(L);
    let mut i = a as f64;
    for chunk in &mut chunks {
        for l in 0..L {
            let x = i + l as f64;
            let v = chunk[l] * scale;
            s0[l] += v;
            s1[l] += v * x;
            s2[l] += v * x * x;
        }
        i += L as f64;
    }
    let total = |s: [f64; L]| (s[0] + s[1]) + (s[2] + s[3]);
    let (mut t0, mut t1, mut t2) = (total(s0), total(s1), total(s2));
    for (l, &v) in chunks.remainder().iter().enumerate() {
        let x = i + l as f64;
        let v = v * scale;
        t0 += v;
        t1 += v * x;
        t2 += v * x * x;
    }
    (t0, t1, t2)
}

/// Adds run `[a, e)` of row `j`, owned by agent `k`, with moments `(s0, s1, s2)` to `acc`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn add_run(
    acc: &mut [super::cpu::Acc],
    j: usize,
    a: u32,
    e: u32,
    k: u32,
    (s0, s1, s2): (f64, f64, f64),
    grid: &[DVec2],
    d: DVec2,
) {
    let g = grid[k as usize];
    let t = &mut acc[k as usize];
    // sum Psi (i - gx)^2 about the agent from the moments; the row offset is constant.
    let along = s2 - 2.0 * g.x * s1 + g.x * g.x * s0;
    let across = j as f64 - g.y;
    t.mass += s0;
    t.mi += s1;
    t.mj += s0 * j as f64;
    t.cost += d.x * d.x * along + d.y * d.y * across * across * s0;
    t.cells += e - a;
}
