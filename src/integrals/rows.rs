//! Integrals over label runs, from per-row prefix sums of Psi (the CPU fast path).
//!
//! For a fixed density the prefix sums `sum Psi`, `sum Psi i`, `sum Psi i^2` along every row
//! are built once; each run `[a, b)` of row `j` then adds its mass, moments and cost in O(1),
//! so a step costs O(number of runs) instead of O(cells). The run moments give the same f64
//! integrals as [`super::cpu::integrate`] up to rounding: the prefix differences are good to
//! about 1e-16 of a row's total, i.e. relative 1e-12 for all but the lightest runs of heavy
//! rows (`tests/cpu_paths.rs`).

use super::cpu::{banded, finish};
use super::AgentCell;
use crate::density::ResolvedDensity;
use crate::labels::sweep::Runs;
use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;

/// Row prefix sums of Psi, Psi i and Psi i^2 (i the column), `width + 1` per row.
#[derive(Clone, Debug)]
pub struct RowSums {
    width: usize,
    s0: Vec<f64>,
    s1: Vec<f64>,
    s2: Vec<f64>,
}

impl RowSums {
    /// Prefix sums of the row-major samples `psi` of a `width`-wide grid.
    pub fn new(psi: &[f64], width: usize) -> RowSums {
        let mut sums = RowSums::empty();
        let mut copy = psi.to_vec();
        sums.fill(width, &mut copy, |j, row| {
            row.copy_from_slice(&psi[j * width..(j + 1) * width])
        });
        sums
    }

    /// No rows yet; [`RowSums::sample`] fills it.
    pub fn empty() -> RowSums {
        RowSums {
            width: 0,
            s0: Vec::new(),
            s1: Vec::new(),
            s2: Vec::new(),
        }
    }

    /// Samples `density` at every cell centre of `frame` into `psi` (row-major) and builds
    /// the prefix sums in the same pass, reusing both allocations.
    pub fn sample(&mut self, density: &ResolvedDensity<'_>, frame: &Frame, psi: &mut Vec<f64>) {
        psi.resize(frame.grid.cells(), 0.0);
        let d = frame.cell_size();
        let (x0, y0) = (frame.world.x0, frame.world.y0);
        self.fill(frame.grid.width as usize, psi, |j, row| {
            // The same centres as Frame::cell_centre, without its per-call divisions.
            density.fill_row(x0, d.x, y0 + (j as f64 + 0.5) * d.y, row);
        });
    }

    /// Fills `psi` row by row with `row(j, psi_row)` and builds the prefix sums.
    fn fill(&mut self, width: usize, psi: &mut [f64], row: impl Fn(usize, &mut [f64]) + Sync) {
        let n = (width + 1) * (psi.len() / width);
        self.width = width;
        for v in [&mut self.s0, &mut self.s1, &mut self.s2] {
            v.resize(n, 0.0);
        }
        psi.par_chunks_mut(width)
            .zip(self.s0.par_chunks_mut(width + 1))
            .zip(self.s1.par_chunks_mut(width + 1))
            .zip(self.s2.par_chunks_mut(width + 1))
            .enumerate()
            .for_each(|(j, (((p, a), b), c))| {
                row(j, p);
                let (mut t0, mut t1, mut t2) = (0.0, 0.0, 0.0);
                a[0] = 0.0;
                b[0] = 0.0;
                c[0] = 0.0;
                for (i, &v) in p.iter().enumerate() {
                    let x = i as f64;
                    t0 += v;
                    t1 += v * x;
                    t2 += v * x * x;
                    a[i + 1] = t0;
                    b[i + 1] = t1;
                    c[i + 1] = t2;
                }
            });
    }

    /// `(sum Psi, sum Psi i, sum Psi i^2)` over columns `a..b` of row `j`.
    fn span(&self, j: usize, a: u32, b: u32) -> (f64, f64, f64) {
        let row = j * (self.width + 1);
        let (a, b) = (row + a as usize, row + b as usize);
        (
            self.s0[b] - self.s0[a],
            self.s1[b] - self.s1[a],
            self.s2[b] - self.s2[a],
        )
    }
}

/// Per-agent integrals from label runs and row sums; `bound` sets the emptiness threshold
/// exactly as in [`super::cpu::integrate`].
pub fn integrate(
    frame: &Frame,
    sums: &RowSums,
    runs: &Runs,
    positions: &[DVec2],
    bound: f64,
) -> Vec<AgentCell> {
    let d = frame.cell_size();
    // Agent positions in cell-index units, where cell (i, j) has its centre at (i, j).
    let grid: Vec<DVec2> = positions.iter().map(|&p| frame.to_grid(p)).collect();
    let acc = banded(
        runs.height(),
        positions.len(),
        runs.start.len(),
        |j, acc| {
            for (a, e, k) in runs.row(j) {
                let (s0, s1, s2) = sums.span(j, a, e);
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
        },
    );
    finish(frame, acc, positions, bound)
}
