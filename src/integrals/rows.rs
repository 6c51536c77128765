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
        let height = psi.len() / width;
        let n = (width + 1) * height;
        let (mut s0, mut s1, mut s2) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        s0.par_chunks_mut(width + 1)
            .zip(s1.par_chunks_mut(width + 1))
            .zip(s2.par_chunks_mut(width + 1))
            .enumerate()
            .for_each(|(j, ((a, b), c))| {
                for i in 0..width {
                    let v = psi[j * width + i];
                    let x = i as f64;
                    a[i + 1] = a[i] + v;
                    b[i + 1] = b[i] + v * x;
                    c[i + 1] = c[i] + v * x * x;
                }
            });
        RowSums { width, s0, s1, s2 }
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
