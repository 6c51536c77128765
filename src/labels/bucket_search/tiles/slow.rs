//! The fallback search of a cell whose block did not settle its answer.
//!
//! Inputs: a cell centre, its bucket, and a hint (the block's answer, or the previous cell's).
//! Output: the cell's nearest agent `(squared distance, input index, sorted index)`, exact as
//! a brute-force scan's (ties to the lower input index). Rings of buckets outward are
//! searched while the answer is not certain within them and the budget lasts; past it (and
//! for the cells of a crowded block) the k-d tree of the whole swarm decides, built when a
//! cell first needs it.

use super::SpatialOrder;
use crate::labels::bucket_search::kdtree::KdTree;
use glam::DVec2;

/// Rings of buckets (beyond the block) and agents the fallback search may examine before it
/// hands a cell to the tree.
const RING_SEARCH_RINGS: usize = 4;
const RING_SEARCH_AGENTS: usize = 256;

impl SpatialOrder<'_> {
    /// Whether every agent outside the buckets within `r` of `(bx, by)` lies farther from `q`
    /// than squared distance `d` (edge buckets reach to infinity outward).
    #[inline(always)]
    fn certain(&self, q: DVec2, bx: usize, by: usize, r: usize, d: f64) -> bool {
        self.certain_in(q, q, &self.ring_window(bx, by, r), d)
    }

    /// The nearest agent to `q` (in bucket `(bx, by)`) as `(d2, input index, sorted index)`,
    /// from `hint`: rings of buckets outward while the budget lasts (unless `skip_rings`, for a
    /// crowded block), else the tree.
    pub(super) fn slow_nearest(
        &self,
        q: DVec2,
        bx: usize,
        by: usize,
        hint: Option<(f64, u32, u32)>,
        skip_rings: bool,
    ) -> (f64, u32, u32) {
        let mut best = hint.map_or((f64::INFINITY, u32::MAX, u32::MAX), |(_, k, s)| {
            ((q - self.positions[k as usize]).length_squared(), k, s)
        });
        if !skip_rings {
            let mut examined = 0;
            for r in 0..=RING_SEARCH_RINGS {
                examined += self.ring(q, bx, by, r, &mut best);
                if best.1 != u32::MAX && self.certain(q, bx, by, r, best.0) {
                    return best;
                }
                if examined > RING_SEARCH_AGENTS {
                    break;
                }
            }
        }
        let (tree, rank) = self.tree.get_or_init(|| {
            let tree = KdTree::new(
                (0..self.positions.len() as u32)
                    .zip(self.positions.iter().copied())
                    .collect(),
            );
            let mut rank = vec![0u32; self.index.len()];
            for (s, &k) in self.index.iter().enumerate() {
                rank[k as usize] = s as u32;
            }
            (tree, rank)
        });
        let (d, k) = tree.nearest(q, (best.0, best.1));
        (d, k, rank[k as usize])
    }

    /// Compares the agents of the buckets at Chebyshev distance exactly `r` from `(bx, by)`
    /// with `best`; returns how many it examined.
    fn ring(&self, q: DVec2, bx: usize, by: usize, r: usize, best: &mut (f64, u32, u32)) -> usize {
        let (bx, by, r) = (bx as i64, by as i64, r as i64);
        let (nbx, nby) = (self.nbx as i64, self.nby as i64);
        let mut examined = 0;
        for y in (by - r).max(0)..=(by + r).min(nby - 1) {
            let edge_row = y == by - r || y == by + r;
            let mut x = (bx - r).max(0);
            while x <= (bx + r).min(nbx - 1) {
                if edge_row || x == bx - r || x == bx + r {
                    let b = (y * nbx + x) as usize;
                    for s in self.start[b] as usize..self.start[b + 1] as usize {
                        let d = (q - DVec2::new(self.xs[s], self.ys[s])).length_squared();
                        let k = self.index[s];
                        if d < best.0 || (d == best.0 && k < best.1) {
                            *best = (d, k, s as u32);
                        }
                        examined += 1;
                    }
                }
                x = if edge_row || x >= bx + r {
                    x + 1
                } else {
                    bx + r
                };
            }
        }
        examined
    }
}
