//! The quarters of a tile's block that reach into its narrowed window.
//!
//! Inputs: a [`SpatialOrder`] whose sort split every bucket in quarters (its `quarters`:
//! the sorted slots of quarter `q = 2 upper + right` of bucket `b` are
//! `quarters[4 b + q]..quarters[4 b + q + 1]`), a tile's bucket and the narrowed window the f32
//! kernel filters by. Output: at most [`MOST_SPANS`] ranges of sorted indices, in sorted
//! order, holding every agent of the 3x3 block that may lie inside the window.
//!
//! Invariant: a neighbour's far half is left out only where the window's side lies beyond
//! the half's border by more than the order's slack, which covers the rounding of the
//! quarter's assignment as it does the bucket's: every agent left out lies outside the
//! window, so the kernel, which compares only the agents inside it, compares the same ones.
//!
//! Why: at about one agent a cell (1024^2 x 10^6) a 4 x 4 tile's block is 12 x 12 cells
//! and ~140 agents, of which the window (about 7 x 7 cells) keeps ~45; the filter's pass over
//! the block was a quarter of the f32 kernel. Its quarters within the window hold ~64
//! (8 x 8 cells).

use super::window::Window;
use super::SpatialOrder;
use std::ops::Range;

/// Most ranges [`SpatialOrder::quarter_spans`] returns (each block row gives at most three).
pub(super) const MOST_SPANS: usize = 9;

/// Whether splitting buckets of `side` cells of `cell` m in quarters pays for windows that
/// reach `reach` m past a tile's cell centres: only where they stay clear of the
/// neighbours' far halves (`side / 2 + 1 / 2` cells from the centres), with room to spare
/// so that most tiles' windows do.
pub(super) fn worth_it(reach: f64, side: usize, cell: f64) -> bool {
    reach.is_finite() && side.is_multiple_of(2) && reach < 0.9 * (side as f64 / 2.0 + 0.5) * cell
}

/// The quarters (bit `q` for quarter `q = 2 upper + right`) a bucket keeps from the halves
/// its row and column keep (bit 0: lower or left, bit 1: upper or right).
const HALVES: [[u8; 4]; 4] = {
    let mut t = [[0u8; 4]; 4];
    let mut rows = 0;
    while rows < 4 {
        let mut columns = 0;
        while columns < 4 {
            let mut q = 0;
            while q < 4 {
                if rows >> (q >> 1) & 1 == 1 && columns >> (q & 1) & 1 == 1 {
                    t[rows][columns] |= 1 << q;
                }
                q += 1;
            }
            columns += 1;
        }
        rows += 1;
    }
    t
};

/// For each set of quarters, its runs of consecutive quarters as `(from, to)` offsets into a
/// bucket's five quarter starts (at most two runs: {1, 3} and {0, 2} are the split ones).
const QUARTER_RANGES: [&[(u8, u8)]; 16] = {
    const R: [&[(u8, u8)]; 16] = [
        &[],
        &[(0, 1)],
        &[(1, 2)],
        &[(0, 2)],
        &[(2, 3)],
        &[(0, 1), (2, 3)],
        &[(1, 3)],
        &[(0, 3)],
        &[(3, 4)],
        &[(0, 1), (3, 4)],
        &[(1, 2), (3, 4)],
        &[(0, 2), (3, 4)],
        &[(2, 4)],
        &[(0, 1), (2, 4)],
        &[(1, 4)],
        &[(0, 4)],
    ];
    R
};

/// The halves (bit 0: lower or left, bit 1: upper or right) block column or row `at` keeps
/// for a tile at `tile` along the same axis, whose window spans `lo..=hi` there (`mid`: each
/// bucket's middle): a neighbour keeps only its near half where the window stops short of
/// its middle by more than the slack `s`.
fn kept_halves(at: usize, tile: usize, (lo, hi): (f64, f64), mid: &[f64], s: f64) -> usize {
    if at + 1 == tile && lo > mid[at] + s {
        0b10
    } else if at == tile + 1 && hi < mid[at] - s {
        0b01
    } else {
        0b11
    }
}

impl SpatialOrder<'_> {
    /// The ranges of sorted indices of tile `(bx, by)`'s block quarters that may hold agents
    /// inside `filter`, into `out`; returns how many (see the module docs). Only where the
    /// sort split the buckets (`quarters` not empty).
    pub(super) fn quarter_spans(
        &self,
        bx: usize,
        by: usize,
        filter: &Window,
        out: &mut [Range<usize>; MOST_SPANS],
    ) -> usize {
        let s = self.slack;
        let inside = bx > 0 && by > 0 && bx + 1 < self.nbx && by + 1 < self.nby;
        if inside
            && filter.x0 > self.mid_x[bx - 1] + s
            && filter.x1 < self.mid_x[bx + 1] - s
            && filter.y0 > self.mid_y[by - 1] + s
            && filter.y1 < self.mid_y[by + 1] - s
        {
            // Every neighbour keeps only its near half (the common case, away from the
            // grid's edges): per block row, from the left bucket's quarter to the right one's
            // (`(column, quarter)` pairs; a bucket's fifth quarter start is the next one's
            // first).
            let (l, r) = (bx - 1, bx + 1);
            let runs = [
                (
                    by - 1,
                    [((l, 3), (l, 4)), ((bx, 2), (bx, 4)), ((r, 2), (r, 3))],
                ),
                (by, [((l, 1), (l, 2)), ((l, 3), (r, 1)), ((r, 2), (r, 3))]),
                (
                    by + 1,
                    [((l, 1), (l, 2)), ((bx, 0), (bx, 2)), ((r, 0), (r, 1))],
                ),
            ];
            let mut found = 0;
            for (y, row) in runs {
                let at =
                    |(x, q): (usize, usize)| self.quarters[4 * (y * self.nbx + x) + q] as usize;
                for (from, to) in row {
                    out[found] = at(from)..at(to);
                    found += 1;
                }
            }
            return found;
        }
        let columns = |x: usize| kept_halves(x, bx, (filter.x0, filter.x1), &self.mid_x, s);
        let rows = |y: usize| kept_halves(y, by, (filter.y0, filter.y1), &self.mid_y, s);
        let mut found = 0;
        for y in by.saturating_sub(1)..=(by + 1).min(self.nby - 1) {
            let keep_rows = rows(y);
            let x0 = bx.saturating_sub(1);
            let x1 = (bx + 1).min(self.nbx - 1);
            let row = &self.quarters[4 * (y * self.nbx + x0)..4 * (y * self.nbx + x1) + 5];
            for x in x0..=x1 {
                let at = &row[4 * (x - x0)..4 * (x - x0) + 5];
                let kept = HALVES[keep_rows][columns(x)];
                for &(a, b) in QUARTER_RANGES[kept as usize] {
                    let (a, b) = (at[a as usize] as usize, at[b as usize] as usize);
                    if a == b {
                        continue;
                    }
                    // Adjacent ranges join (nothing lies between them).
                    if found > 0 && out[found - 1].end == a {
                        out[found - 1].end = b;
                    } else {
                        out[found] = a..b;
                        found += 1;
                    }
                }
            }
        }
        found
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::lcg;
    use super::*;
    use crate::world::{Frame, Grid, World};
    use glam::DVec2;

    /// For every tile of a dense swarm (with agents outside the world, in the edge buckets'
    /// outer halves), its narrowed window and windows reaching farther or open on a side:
    /// the ranges lie in the 3x3 block, in sorted order without overlap, and hold every
    /// block agent inside the window (by the kernel's own exact compares).
    #[test]
    fn quarter_spans_hold_every_block_agent_inside_the_window() {
        let world = World::new(-3.0, 2.0, 117.0, 82.0).unwrap();
        let frame = Frame::new(world, Grid::new(120, 80).unwrap()).unwrap();
        let mut r = lcg(5);
        let mut p: Vec<DVec2> = (0..9_000)
            .map(|_| DVec2::new(-3.0 + 120.0 * r(), 2.0 + 80.0 * r()))
            .collect();
        for k in 0..40 {
            p[k * 7] = DVec2::new(-3.0 - 2.0 * r(), 2.0 + 80.0 * r());
            p[k * 7 + 1] = DVec2::new(117.0 + 2.0 * r(), 2.0 + 80.0 * r());
            p[k * 7 + 2] = DVec2::new(-3.0 + 120.0 * r(), 82.0 + 5.0 * r());
            p[k * 7 + 3] = DVec2::new(-3.0 + 120.0 * r(), 2.0 - 5.0 * r());
        }
        let order = SpatialOrder::new(&frame, &p).unwrap();
        if !super::super::narrow::available(p.len()) {
            return;
        }
        assert!(!order.quarters.is_empty(), "the test means split buckets");
        let (mut fast, mut general) = (0, 0);
        for by in 0..order.nby {
            for bx in 0..order.nbx {
                let (ci, cj) = order.tile_cells(bx, by);
                let lo = DVec2::new(order.cx[ci.start], order.cy[cj.start]);
                let hi = DVec2::new(order.cx[ci.end - 1], order.cy[cj.end - 1]);
                let block = order.ring_window(bx, by, 1);
                let narrowed = order.narrow_window(&block, lo, hi);
                let wide = Window {
                    x0: narrowed.x0 - 1.5,
                    y1: narrowed.y1 + 1.5,
                    ..narrowed
                };
                let open = Window {
                    x1: f64::INFINITY,
                    y0: f64::NEG_INFINITY,
                    ..narrowed
                };
                let (spans, _) = order.block(bx, by);
                let in_block = |s: usize| spans.iter().any(|b| b.contains(&s));
                for filter in [narrowed, wide, open, block] {
                    let mut out: [Range<usize>; MOST_SPANS] = Default::default();
                    let found = order.quarter_spans(bx, by, &filter, &mut out);
                    if found == 9 && filter == narrowed {
                        fast += 1;
                    } else {
                        general += 1;
                    }
                    let kept = &out[..found];
                    for w in kept.windows(2) {
                        assert!(w[0].end <= w[1].start, "tile {bx},{by}: order");
                    }
                    let mut taken = vec![false; p.len()];
                    for s in kept.iter().flat_map(|r| r.clone()) {
                        assert!(in_block(s), "tile {bx},{by}: {s} outside the block");
                        taken[s] = true;
                    }
                    for s in spans.iter().flat_map(|r| r.clone()) {
                        let (x, y) = (order.xs[s], order.ys[s]);
                        let inside =
                            x >= filter.x0 && x <= filter.x1 && y >= filter.y0 && y <= filter.y1;
                        assert!(!inside || taken[s], "tile {bx},{by}: agent {s} left out");
                    }
                }
            }
        }
        assert!(
            fast > 100 && general > 100,
            "{fast} fast, {general} general"
        );
    }
}
