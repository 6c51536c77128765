//! The exact f64 reference for the integral stage.
//!
//! Rows are split into a fixed number of bands that depends only on the grid and the agent
//! count, each band is summed in row-major order on its own thread and the bands are added
//! in order, so the result does not depend on the thread count or scheduling.

use super::{empty_threshold, AgentCell};
use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;

#[derive(Clone, Copy, Default)]
struct Acc {
    mass: f64,
    mx: f64,
    my: f64,
    cost: f64,
    cells: u32,
}

/// Integrals of every agent from f64 Psi samples and labels. `bound` is the density's upper
/// bound, which sets the emptiness threshold shared with the GPU.
pub fn integrate(
    frame: &Frame,
    psi: &[f64],
    labels: &[u32],
    positions: &[DVec2],
    bound: f64,
) -> Vec<AgentCell> {
    let n = positions.len();
    let w = frame.grid.width as usize;
    let h = frame.grid.height as usize;
    let area = frame.cell_area();
    // Enough bands to keep both cores busy, few enough that per-band accumulators stay
    // within a few times the grid's own memory.
    let bands = (frame.grid.cells() / n.max(1)).clamp(1, 16).min(h);
    let rows_per_band = h.div_ceil(bands);
    let partial: Vec<Vec<Acc>> = (0..bands)
        .into_par_iter()
        .map(|b| {
            let mut acc = vec![Acc::default(); n];
            for j in b * rows_per_band..((b + 1) * rows_per_band).min(h) {
                for i in 0..w {
                    let idx = j * w + i;
                    let k = labels[idx] as usize;
                    let Some(a) = acc.get_mut(k) else { continue };
                    let c = frame.cell_centre(i as u32, j as u32);
                    let m = psi[idx] * area;
                    a.mass += m;
                    a.mx += m * c.x;
                    a.my += m * c.y;
                    a.cost += m * (c - positions[k]).length_squared();
                    a.cells += 1;
                }
            }
            acc
        })
        .collect();
    let mut total = vec![Acc::default(); n];
    for band in partial {
        for (t, a) in total.iter_mut().zip(band) {
            t.mass += a.mass;
            t.mx += a.mx;
            t.my += a.my;
            t.cost += a.cost;
            t.cells += a.cells;
        }
    }
    let threshold = empty_threshold(bound, area);
    total
        .into_iter()
        .zip(positions)
        .map(|(a, &p)| {
            if a.cells == 0 || a.mass < threshold {
                AgentCell {
                    mass: 0.0,
                    centroid: p,
                    cost: 0.0,
                    cells: a.cells,
                    empty: true,
                }
            } else {
                AgentCell {
                    mass: a.mass,
                    centroid: DVec2::new(a.mx / a.mass, a.my / a.mass),
                    cost: a.cost,
                    cells: a.cells,
                    empty: false,
                }
            }
        })
        .collect()
}
