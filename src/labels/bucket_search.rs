//! Exact labels on the CPU: the reference every other labelling is compared against.
//!
//! A swarm spread over the grid is labelled tile by tile in a spatial order of the agents
//! (`bucket_search/tiles.rs`, [`SpatialOrder`]); the rest of this module serves every other.
//!
//! Small swarms are labelled by brute force. Larger ones use a uniform bucket grid over the
//! agents' bounding box: a query whose nearest agent among the 3x3 buckets around it is
//! nearer than that block's border (the common case for agents spread over the world) is
//! answered from those few agents; near the edge of such a swarm a short ring search of the
//! buckets around settles the rest. Every other query (far outside the agents' box, among
//! empty buckets, or where the block holds more than `CROWDED` agents: coincident,
//! clustered, collinear or curved swarms) goes to an exact k-d tree (`bucket_search/kdtree.rs`), started
//! from the best candidate so far. Distances are f64 and ties go to the lower index, so the
//! result is exact, and degenerate swarms cost within a small factor of random ones instead
//! of a thousand times more (`cargo bench --bench integrate -- degenerate`, BENCHMARKS.md).

mod bucket_map;
mod bucket_sort;
mod counting_sort;
mod kdtree;
mod tiles;

pub(crate) use counting_sort::{
    counting_sort, even_ranges, is_permutation, sort_threads, split_by,
};
pub use tiles::{OrderBuffers, SpatialOrder, TileAnswers};

use crate::world::Frame;
use glam::DVec2;
use kdtree::KdTree;
use rayon::prelude::*;
use std::sync::OnceLock;

/// Agents below this count are labelled by brute force.
const BRUTE_FORCE_MAX: usize = 24;

/// A 3x3 block of buckets holding more agents than this is not scanned: its queries go to
/// the tree. Uniform agents average 9 per block (one per bucket).
const CROWDED: usize = 48;

/// A query the block cannot certify first searches rings of buckets around it (near the
/// edge of a spread swarm a ring or two settle it) unless that takes more rings or agents
/// than these; then, and for every later query of the same block, the tree decides. So a
/// spread swarm rarely builds the tree at all (building it costs more than its few queries).
const RING_SEARCH_RINGS: i64 = 4;
const RING_SEARCH_AGENTS: usize = 4 * CROWDED;

/// The exact label of every cell, row-major, multi-threaded: tile by tile in a spatial order
/// for a spread swarm ([`SpatialOrder`]), else cell by cell along rows.
pub fn exact_labels(frame: &Frame, positions: &[DVec2]) -> Vec<u32> {
    match SpatialOrder::new(frame, positions) {
        Some(order) if positions.len() > BRUTE_FORCE_MAX => spatial_labels(frame, &order),
        _ => row_labels(frame, positions),
    }
}

/// The labels of `order`'s agents (input indices), bucket row by bucket row in parallel.
pub(crate) fn spatial_labels(frame: &Frame, order: &SpatialOrder<'_>) -> Vec<u32> {
    let w = frame.grid.width as usize;
    let mut out = vec![0u32; frame.grid.cells()];
    let chunk = order.cell_rows(0..1).len() * w;
    out.par_chunks_mut(chunk).enumerate().for_each(|(r, rows)| {
        order.label_rows(r..r + 1, rows, false, |_| {});
        for s in rows.iter_mut() {
            *s = order.input_index(*s);
        }
    });
    out
}

/// [`exact_labels`] cell by cell along rows, through a [`Locator`].
pub fn row_labels(frame: &Frame, positions: &[DVec2]) -> Vec<u32> {
    let w = frame.grid.width as usize;
    let mut out = vec![0u32; frame.grid.cells()];
    let locator = Locator::new(positions);
    out.par_chunks_mut(w).enumerate().for_each(|(j, row)| {
        let mut near = Neighbourhood::default();
        for (i, label) in row.iter_mut().enumerate() {
            *label = locator.nearest_cached(frame.cell_centre(i as u32, j as u32), &mut near);
        }
    });
    out
}

/// The agents of the 3x3 buckets around one bucket, reused while queries stay in it
/// (consecutive cells of a row usually do), and the last answer, which starts the tree
/// search of the next query.
#[derive(Default)]
pub(crate) struct Neighbourhood {
    bucket: Option<(i64, i64)>,
    /// More than [`CROWDED`] agents in the block: `items` is left empty.
    crowded: bool,
    /// A ring search from this block ran out of its budget: go to the tree.
    rings_failed: bool,
    items: Vec<u32>,
    points: Vec<DVec2>,
    last: Option<u32>,
}

/// Exact nearest-agent queries with the lower-index tie rule.
pub struct Locator<'a> {
    positions: &'a [DVec2],
    buckets: Option<Buckets>,
    /// Built on the first query the buckets cannot answer (spread swarms may need none).
    tree: OnceLock<KdTree>,
}

struct Buckets {
    origin: DVec2,
    size: f64,
    nx: i64,
    ny: i64,
    start: Vec<u32>,
    /// Agent indices in bucket order.
    items: Vec<u32>,
    /// Their positions in the same order, so a query reads memory sequentially instead of
    /// jumping through `positions` (16 MB at a million agents).
    points: Vec<DVec2>,
}

impl Buckets {
    /// Whether `q` lies so far outside the bucket grid that a ring search within
    /// [`RING_SEARCH_RINGS`] rings cannot settle it (its stopping distance would not reach
    /// past the grid's border).
    fn beyond_ring_search(&self, q: DVec2) -> bool {
        let end = self.origin + DVec2::new(self.nx as f64, self.ny as f64) * self.size;
        let out = (self.origin - q).max(q - end).max(DVec2::ZERO).length();
        out >= (RING_SEARCH_RINGS - 1) as f64 * self.size
    }

    /// The bucket column or row of coordinate `v` on an axis starting at `origin` with `n`
    /// buckets: floor by truncation (after clamping below at 0; `f64::floor` is a library
    /// call on baseline x86-64), clamped to the grid.
    fn index(&self, v: f64, origin: f64, n: i64) -> i64 {
        (((v - origin) / self.size).max(0.0) as i64).min(n - 1)
    }
}

impl<'a> Locator<'a> {
    /// Builds the search structure for `positions` (all finite).
    pub fn new(positions: &'a [DVec2]) -> Locator<'a> {
        if positions.len() <= BRUTE_FORCE_MAX {
            return Locator {
                positions,
                buckets: None,
                tree: OnceLock::new(),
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
        let mut b = Buckets {
            origin: lo,
            size,
            nx,
            ny,
            start: vec![0u32; (nx * ny) as usize + 1],
            items: vec![0u32; positions.len()],
            points: vec![DVec2::ZERO; positions.len()],
        };
        let cells: Vec<u32> = positions
            .iter()
            .map(|p| {
                let (bx, by) = (b.index(p.x, lo.x, nx), b.index(p.y, lo.y, ny));
                (by * nx + bx) as u32
            })
            .collect();
        for &c in &cells {
            b.start[c as usize + 1] += 1;
        }
        for c in 0..(nx * ny) as usize {
            b.start[c + 1] += b.start[c];
        }
        let mut fill = b.start.clone();
        for (k, (&c, p)) in cells.iter().zip(positions).enumerate() {
            let at = fill[c as usize] as usize;
            b.items[at] = k as u32;
            b.points[at] = *p;
            fill[c as usize] += 1;
        }
        Locator {
            positions,
            buckets: Some(b),
            tree: OnceLock::new(),
        }
    }

    fn tree(&self) -> &KdTree {
        self.tree.get_or_init(|| {
            KdTree::new(
                (0..self.positions.len() as u32)
                    .zip(self.positions.iter().copied())
                    .collect(),
            )
        })
    }

    /// The tree's answer for `q`, started from agent `hint` when there is one.
    fn nearest_from(&self, q: DVec2, hint: Option<u32>) -> u32 {
        self.tree().nearest(q, self.start(q, hint)).1
    }

    /// [`Locator::nearest`], first trying the agents of the 3x3 buckets around `q`'s bucket
    /// (kept in `near` between calls): every other agent is at least the distance from `q`
    /// to that block's border away, so a candidate nearer than that (less a relative 1e-9
    /// of a bucket against rounding) is the answer. Otherwise a short ring search or the tree
    /// decides, started from that candidate or the previous answer.
    pub(crate) fn nearest_cached(&self, q: DVec2, near: &mut Neighbourhood) -> u32 {
        let Some(b) = &self.buckets else {
            return self.nearest(q);
        };
        let (bx, by) = (
            b.index(q.x, b.origin.x, b.nx),
            b.index(q.y, b.origin.y, b.ny),
        );
        if near.bucket != Some((bx, by)) {
            near.bucket = Some((bx, by));
            near.rings_failed = false;
            near.items.clear();
            near.points.clear();
            // The block's agents lie in one contiguous span per bucket row.
            let rows = ((by - 1).max(0)..=(by + 1).min(b.ny - 1)).map(|y| {
                let row = y * b.nx;
                let lo = b.start[(row + (bx - 1).max(0)) as usize] as usize;
                let hi = b.start[(row + (bx + 1).min(b.nx - 1) + 1) as usize] as usize;
                lo..hi
            });
            near.crowded = rows.clone().map(|r| r.len()).sum::<usize>() > CROWDED;
            if !near.crowded {
                for r in rows {
                    near.items.extend_from_slice(&b.items[r.clone()]);
                    near.points.extend_from_slice(&b.points[r]);
                }
            }
        }
        let answer = if near.crowded {
            self.nearest_from(q, near.last)
        } else if near.items.is_empty() {
            self.rings_or_tree(q, b, near.last, near)
        } else {
            let (d, k) = Self::block_nearest(q, near);
            if Self::within_block(q, b, (bx, by), d) {
                k
            } else {
                self.rings_or_tree(q, b, Some(k), near)
            }
        };
        near.last = Some(answer);
        answer
    }

    /// The ring search from `hint`, else (out of budget, now or before in this block) the
    /// tree's answer.
    fn rings_or_tree(
        &self,
        q: DVec2,
        b: &Buckets,
        hint: Option<u32>,
        near: &mut Neighbourhood,
    ) -> u32 {
        if !near.rings_failed && !b.beyond_ring_search(q) {
            if let Some(k) = self.ring_search(q, b, self.start(q, hint)) {
                return k;
            }
            near.rings_failed = true;
        }
        self.nearest_from(q, hint)
    }

    /// `(squared distance, index)` of agent `hint` from `q`, or a start with no candidate.
    fn start(&self, q: DVec2, hint: Option<u32>) -> (f64, u32) {
        hint.map_or((f64::INFINITY, u32::MAX), |k| {
            ((q - self.positions[k as usize]).length_squared(), k)
        })
    }

    /// Searches rings of buckets around `q`'s from `best` until no unsearched bucket can
    /// hold a nearer agent; `None` when that needs more than [`RING_SEARCH_RINGS`] rings or
    /// [`RING_SEARCH_AGENTS`] agents.
    fn ring_search(&self, q: DVec2, b: &Buckets, mut best: (f64, u32)) -> Option<u32> {
        let bx = b.index(q.x, b.origin.x, b.nx);
        let by = b.index(q.y, b.origin.y, b.ny);
        let mut examined = 0;
        for r in 0..=b.nx.max(b.ny) {
            // Every agent outside rings 0..r is at least r - 1 bucket sides from q's
            // projection onto the box, hence from q: stop once the best is strictly nearer.
            if best.1 != u32::MAX {
                let reach = (r as f64 - 1.0).max(0.0) * b.size;
                if r > 0 && best.0 < reach * reach {
                    return Some(best.1);
                }
            }
            if r > RING_SEARCH_RINGS || examined > RING_SEARCH_AGENTS {
                return None;
            }
            let (x0, x1, y0, y1) = (bx - r, bx + r, by - r, by + r);
            for y in y0.max(0)..=y1.min(b.ny - 1) {
                let on_edge_row = y == y0 || y == y1;
                let mut x = x0.max(0);
                while x <= x1.min(b.nx - 1) {
                    let bucket = (y * b.nx + x) as usize;
                    let span = b.start[bucket] as usize..b.start[bucket + 1] as usize;
                    examined += span.len();
                    for (&k, &p) in b.items[span.clone()].iter().zip(&b.points[span]) {
                        let d = (q - p).length_squared();
                        if d < best.0 || (d == best.0 && k < best.1) {
                            best = (d, k);
                        }
                    }
                    x = if on_edge_row || x == x1 { x + 1 } else { x1 };
                }
            }
        }
        Some(best.1)
    }

    /// `(squared distance, index)` of the nearest of the block's agents (at least one).
    fn block_nearest(q: DVec2, near: &Neighbourhood) -> (f64, u32) {
        // The nearest distance, then the lowest index at it: two branch-free passes (a
        // compare-and-branch per candidate mispredicts about half the time).
        let d_min = near
            .points
            .iter()
            .fold(f64::INFINITY, |m, &p| m.min((q - p).length_squared()));
        let k_min = near
            .items
            .iter()
            .zip(&near.points)
            .fold(u32::MAX, |m, (&k, &p)| {
                if (q - p).length_squared() == d_min {
                    m.min(k)
                } else {
                    m
                }
            });
        (d_min, k_min)
    }

    /// Whether every agent outside the block around bucket `(bx, by)` is farther from `q`
    /// than squared distance `d`.
    fn within_block(q: DVec2, b: &Buckets, (bx, by): (i64, i64), d: f64) -> bool {
        // Distance from q to the border of the block; negative when q lies outside it
        // (beyond the agents' bounding box, where indices clamp).
        let (ox, oy) = (b.origin.x, b.origin.y);
        let reach = [
            q.x - (ox + (bx - 1) as f64 * b.size),
            (ox + (bx + 2) as f64 * b.size) - q.x,
            q.y - (oy + (by - 1) as f64 * b.size),
            (oy + (by + 2) as f64 * b.size) - q.y,
        ]
        .into_iter()
        .fold(f64::INFINITY, f64::min)
            - 1e-9 * b.size;
        reach > 0.0 && d < reach * reach
    }

    /// Index of the agent nearest to `q`; ties go to the lower index.
    pub fn nearest(&self, q: DVec2) -> u32 {
        if self.buckets.is_some() {
            return self.nearest_from(q, None);
        }
        let mut best = (f64::INFINITY, u32::MAX);
        for (k, p) in self.positions.iter().enumerate() {
            let d = (q - *p).length_squared();
            if d < best.0 || (d == best.0 && (k as u32) < best.1) {
                best = (d, k as u32);
            }
        }
        best.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform numbers in [0, 1) from a 64-bit LCG seeded with `s`.
    fn lcg(mut s: u64) -> impl FnMut() -> f64 {
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn bucket_search_matches_brute_force() {
        // Clustered, coincident and far-away agents.
        let mut pts = Vec::new();
        let mut rnd = lcg(12345);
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

    #[test]
    fn cached_neighbourhoods_match_brute_force_along_rows() {
        let mut rnd = lcg(99);
        for (n, clustered) in [(30, false), (500, false), (2000, false), (800, true)] {
            let mut pts: Vec<DVec2> = (0..n)
                .map(|_| {
                    if clustered {
                        DVec2::new(4.0 + rnd() * 0.5, 4.0 + rnd() * 0.5)
                    } else {
                        DVec2::new(rnd() * 10.0, rnd() * 6.0)
                    }
                })
                .collect();
            pts.push(pts[3]);
            // Agents on bucket borders of a regular lattice.
            pts.extend((0..20).map(|k| DVec2::new(k as f64 * 0.5, 3.0)));
            let loc = Locator::new(&pts);
            let mut near = Neighbourhood::default();
            for j in 0..60 {
                // Rows reaching beyond the agents' box on every side.
                let y = -2.0 + j as f64 * 0.17;
                for i in 0..140 {
                    let q = DVec2::new(-2.0 + i as f64 * 0.1, y);
                    assert_eq!(loc.nearest_cached(q, &mut near), loc.nearest(q), "{q:?}");
                }
            }
        }
    }
}
