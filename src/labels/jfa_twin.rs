//! The CPU twin of the GPU jump flood (`shaders/jfa.wgsl`), in the same f32 arithmetic.
//!
//! Agents are binned by the grid cell nearest to them (clamped into the grid). The first pass
//! gives each cell the best agent of the bins within `reach` cells; each flood pass then takes
//! the best of the labels the cell and its eight neighbours at the current step hold (and,
//! for variants whose first pass seeds only own cells, of every agent in those labels' bins,
//! so agents sharing a grid cell are not lost). The best candidate by `(distance^2, index)`
//! wins, so the result does not depend on evaluation order.

use super::{JfaVariant, NO_LABEL};
use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;

/// Agent positions in the form both JFA implementations use.
#[derive(Clone, Debug)]
pub struct Seeds {
    /// Continuous grid coordinates (cell (i, j)'s centre is (i, j)), as f32.
    pub grid_pos: Vec<[f32; 2]>,
    /// Row-major index of the bin (grid cell) each agent falls in.
    pub bin_of: Vec<u32>,
    /// Agents of each bin, by bin index.
    bins: Vec<Vec<u32>>,
    /// Cell size (m) as f32, to weigh anisotropic cells.
    cell: [f32; 2],
}

impl Seeds {
    /// Bins `positions` on `frame`'s grid.
    pub fn new(frame: &Frame, positions: &[DVec2]) -> Seeds {
        let (grid_pos, bin_of) = seed_cells(frame, positions);
        let mut bins = vec![Vec::new(); frame.grid.cells()];
        for (k, &b) in bin_of.iter().enumerate() {
            bins[b as usize].push(k as u32);
        }
        let s = frame.cell_size();
        Seeds {
            grid_pos,
            bin_of,
            bins,
            cell: [s.x as f32, s.y as f32],
        }
    }

    /// Squared distance (m^2, f32) from the centre of cell (i, j) to agent k, computed the
    /// way the shader computes it.
    pub fn dist2(&self, i: u32, j: u32, k: u32) -> f32 {
        let g = self.grid_pos[k as usize];
        let dx = (i as f32 - g[0]) * self.cell[0];
        let dy = (j as f32 - g[1]) * self.cell[1];
        dx * dx + dy * dy
    }

    fn consider_bin(&self, bin: u32, i: u32, j: u32, best: &mut (f32, u32)) {
        for &k in &self.bins[bin as usize] {
            self.consider(k, i, j, best);
        }
    }

    /// Takes agent `k` for cell (i, j) when it beats `best` by `(distance^2, index)`.
    fn consider(&self, k: u32, i: u32, j: u32, best: &mut (f32, u32)) {
        let d = self.dist2(i, j, k);
        if d < best.0 || (d == best.0 && k < best.1) {
            *best = (d, k);
        }
    }
}

/// Each agent's position in grid units (f32) and the row-major index of the cell it is binned
/// in (the nearest cell, clamped into the grid): what both JFA implementations start from.
pub fn seed_cells(frame: &Frame, positions: &[DVec2]) -> (Vec<[f32; 2]>, Vec<u32>) {
    positions
        .iter()
        .map(|&p| {
            let g = frame.to_grid(p);
            let (i, j) = frame.clamped_cell(p);
            ([g.x as f32, g.y as f32], j * frame.grid.width + i)
        })
        .unzip()
}

/// Jump-flood labels with `variant`, row-major: the twin of the shader's `init` pass (reach 1
/// for `OnePlusJfa`, own bins otherwise) and its `flood` passes of [`JfaVariant::steps`].
pub fn jfa_labels(frame: &Frame, seeds: &Seeds, variant: JfaVariant) -> Vec<u32> {
    let reach = if variant.seeds_neighbourhood() { 1 } else { 0 };
    let init = init_labels(frame, seeds, reach, None);
    let steps = variant.steps(frame.grid.width, frame.grid.height);
    flood(frame, seeds, init, &steps, variant.expands_bins())
}

/// The warm-started flood, the twin of the shader's `init_warm` pass and the short flood
/// after it: each cell starts from the best of its `previous` label (the last step's output,
/// for agents that moved at most a cell) and the agents binned within one cell of it, then
/// floods with `steps` (the GPU uses [`super::gpu::WARM_STEPS`]).
pub fn jfa_labels_warm(frame: &Frame, seeds: &Seeds, previous: &[u32], steps: &[u32]) -> Vec<u32> {
    let init = init_labels(frame, seeds, 1, Some(previous));
    flood(frame, seeds, init, steps, false)
}

/// The best agent binned within `reach` cells of each cell, or its `previous` label when that
/// is nearer (ties to the lower index).
fn init_labels(frame: &Frame, seeds: &Seeds, reach: i64, previous: Option<&[u32]>) -> Vec<u32> {
    let (w, h) = (frame.grid.width, frame.grid.height);
    let n = seeds.grid_pos.len() as u32;
    let mut cur = vec![NO_LABEL; frame.grid.cells()];
    cur.par_chunks_mut(w as usize)
        .enumerate()
        .for_each(|(j, row)| {
            let j = j as u32;
            for (i, label) in row.iter_mut().enumerate() {
                let i = i as u32;
                let mut best = (f32::INFINITY, NO_LABEL);
                for dj in -reach..=reach {
                    for di in -reach..=reach {
                        let (x, y) = (i as i64 + di, j as i64 + dj);
                        if x >= 0 && y >= 0 && x < w as i64 && y < h as i64 {
                            seeds.consider_bin((y * w as i64 + x) as u32, i, j, &mut best);
                        }
                    }
                }
                if let Some(prev) = previous {
                    let l = prev[(j * w + i) as usize];
                    if l < n {
                        seeds.consider(l, i, j, &mut best);
                    }
                }
                *label = best.1;
            }
        });
    cur
}

/// Flood passes of the given steps over `cur`: each cell takes the best of the labels held by
/// itself and its eight neighbours `step` away (with `expand_bins`, of every agent in those
/// labels' bins).
fn flood(
    frame: &Frame,
    seeds: &Seeds,
    mut cur: Vec<u32>,
    steps: &[u32],
    expand_bins: bool,
) -> Vec<u32> {
    let (w, h) = (frame.grid.width, frame.grid.height);
    let mut next = vec![NO_LABEL; cur.len()];
    for &step in steps {
        let s = step as i64;
        next.par_chunks_mut(w as usize)
            .enumerate()
            .for_each(|(j, row)| {
                let j = j as u32;
                for (i, label) in row.iter_mut().enumerate() {
                    let i = i as u32;
                    let mut best = (f32::INFINITY, NO_LABEL);
                    for dj in [-s, 0, s] {
                        for di in [-s, 0, s] {
                            let (x, y) = (i as i64 + di, j as i64 + dj);
                            if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                                continue;
                            }
                            let l = cur[(y * w as i64 + x) as usize];
                            if l == NO_LABEL {
                                continue;
                            }
                            if expand_bins {
                                seeds.consider_bin(seeds.bin_of[l as usize], i, j, &mut best);
                            } else {
                                seeds.consider(l, i, j, &mut best);
                            }
                        }
                    }
                    *label = best.1;
                }
            });
        std::mem::swap(&mut cur, &mut next);
    }
    cur
}
