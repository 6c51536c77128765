//! The CPU twin of the GPU jump flood (`shaders/jfa.wgsl`), in the same f32 arithmetic.
//!
//! Agents are binned by the grid cell nearest to them (clamped into the grid). A cell's
//! candidates are the labels it and its eight neighbours at the current step hold, and each
//! candidate label brings in every agent of that label's bin. The best candidate by
//! `(distance^2, index)` wins, so the result does not depend on evaluation order.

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
            let d = self.dist2(i, j, k);
            if d < best.0 || (d == best.0 && k < best.1) {
                *best = (d, k);
            }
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

/// Jump-flood labels with `variant`, row-major.
pub fn jfa_labels(frame: &Frame, seeds: &Seeds, variant: JfaVariant) -> Vec<u32> {
    let (w, h) = (frame.grid.width, frame.grid.height);
    let mut cur = vec![NO_LABEL; frame.grid.cells()];
    let reach: i64 = if variant.seeds_neighbourhood() { 1 } else { 0 };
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
                *label = best.1;
            }
        });
    let mut next = vec![NO_LABEL; cur.len()];
    for step in variant.steps(w, h) {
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
                            if l != NO_LABEL {
                                seeds.consider_bin(seeds.bin_of[l as usize], i, j, &mut best);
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
