//! Exact labels on the CPU: the reference every other labelling is compared against.
//!
//! Small swarms are labelled by brute force. Larger ones use a uniform bucket grid over the
//! agents' bounding box and a ring search that stops once no unsearched bucket can hold a
//! nearer agent; distances are f64 and ties go to the lower index, so the result is exact.

use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;

/// Agents below this count are labelled by brute force.
const BRUTE_FORCE_MAX: usize = 24;

/// The exact label of every cell, row-major, multi-threaded over rows.
pub fn exact_labels(frame: &Frame, positions: &[DVec2]) -> Vec<u32> {
    let w = frame.grid.width as usize;
    let mut out = vec![0u32; frame.grid.cells()];
    let locator = Locator::new(positions);
    out.par_chunks_mut(w).enumerate().for_each(|(j, row)| {
        for (i, label) in row.iter_mut().enumerate() {
            *label = locator.nearest(frame.cell_centre(i as u32, j as u32));
        }
    });
    out
}

/// Exact nearest-agent queries with the lower-index tie rule.
pub struct Locator<'a> {
    positions: &'a [DVec2],
    buckets: Option<Buckets>,
}

struct Buckets {
    origin: DVec2,
    size: f64,
    nx: i64,
    ny: i64,
    start: Vec<u32>,
    items: Vec<u32>,
}

impl<'a> Locator<'a> {
    /// Builds the search structure for `positions` (all finite).
    pub fn new(positions: &'a [DVec2]) -> Locator<'a> {
        if positions.len() <= BRUTE_FORCE_MAX {
            return Locator {
                positions,
                buckets: None,
            };
        }
        let (lo, hi) = positions.iter().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let extent = (hi - lo).max_element().max(1e-9);
        let side = (positions.len() as f64).sqrt().ceil().min(2048.0);
        let size = extent / side;
        let nx = (((hi.x - lo.x) / size).floor() as i64 + 1).clamp(1, 4096);
        let ny = (((hi.y - lo.y) / size).floor() as i64 + 1).clamp(1, 4096);
        let cell = |p: &DVec2| {
            let bx = (((p.x - lo.x) / size).floor() as i64).clamp(0, nx - 1);
            let by = (((p.y - lo.y) / size).floor() as i64).clamp(0, ny - 1);
            (by * nx + bx) as usize
        };
        let mut start = vec![0u32; (nx * ny) as usize + 1];
        for p in positions {
            start[cell(p) + 1] += 1;
        }
        for b in 0..(nx * ny) as usize {
            start[b + 1] += start[b];
        }
        let mut fill = start.clone();
        let mut items = vec![0u32; positions.len()];
        for (k, p) in positions.iter().enumerate() {
            let b = cell(p);
            items[fill[b] as usize] = k as u32;
            fill[b] += 1;
        }
        Locator {
            positions,
            buckets: Some(Buckets {
                origin: lo,
                size,
                nx,
                ny,
                start,
                items,
            }),
        }
    }

    /// Index of the agent nearest to `q`; ties go to the lower index.
    pub fn nearest(&self, q: DVec2) -> u32 {
        let mut best = (f64::INFINITY, u32::MAX);
        let consider = |k: u32, best: &mut (f64, u32)| {
            let d = (q - self.positions[k as usize]).length_squared();
            if d < best.0 || (d == best.0 && k < best.1) {
                *best = (d, k);
            }
        };
        let Some(b) = &self.buckets else {
            for k in 0..self.positions.len() as u32 {
                consider(k, &mut best);
            }
            return best.1;
        };
        let bx = (((q.x - b.origin.x) / b.size).floor() as i64).clamp(0, b.nx - 1);
        let by = (((q.y - b.origin.y) / b.size).floor() as i64).clamp(0, b.ny - 1);
        let max_ring = b.nx.max(b.ny);
        for r in 0..=max_ring {
            // Every agent outside rings 0..r is at least r bucket sides from q's projection
            // onto the box, hence from q: stop once the best is strictly nearer.
            if best.1 != u32::MAX {
                let reach = (r as f64 - 1.0).max(0.0) * b.size;
                if r > 0 && best.0 < reach * reach {
                    break;
                }
            }
            let (x0, x1, y0, y1) = (bx - r, bx + r, by - r, by + r);
            for y in y0.max(0)..=y1.min(b.ny - 1) {
                let on_edge_row = y == y0 || y == y1;
                let mut x = x0.max(0);
                while x <= x1.min(b.nx - 1) {
                    let bucket = (y * b.nx + x) as usize;
                    for &k in &b.items[b.start[bucket] as usize..b.start[bucket + 1] as usize] {
                        consider(k, &mut best);
                    }
                    x = if on_edge_row || x == x1 { x + 1 } else { x1 };
                }
            }
        }
        best.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bucket_search_matches_brute_force() {
        // Clustered, coincident and far-away agents.
        let mut pts = Vec::new();
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..300 {
            pts.push(DVec2::new(rnd() * 10.0, rnd() * 3.0));
        }
        pts.push(pts[5]);
        pts.push(DVec2::new(100.0, -50.0));
        let loc = Locator::new(&pts);
        for _ in 0..3000 {
            let q = DVec2::new(rnd() * 30.0 - 10.0, rnd() * 30.0 - 10.0);
            let brute = (0..pts.len() as u32)
                .min_by(|&a, &b| {
                    let da = (q - pts[a as usize]).length_squared();
                    let db = (q - pts[b as usize]).length_squared();
                    da.partial_cmp(&db).unwrap().then(a.cmp(&b))
                })
                .unwrap();
            assert_eq!(loc.nearest(q), brute, "query {q:?}");
        }
    }
}
