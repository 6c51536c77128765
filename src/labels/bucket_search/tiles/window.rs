//! The boxes a tile's answers are certain within.
//!
//! Inputs: the bucket geometry of a [`SpatialOrder`] (bucket borders, the slack that covers
//! the rounding of the bucket assignment) and a tile's cell box. Output: a [`Window`], the box
//! (metres, bounds inclusive, infinite where unbounded) that holds every agent a kernel
//! compared, so that a cell's answer is certain when nearer than the window's border.
//!
//! Invariant: every agent outside a window lies outside it by the bucket assignment itself,
//! not by rounding: a ring window's sides are bucket borders with [`SpatialOrder`]'s slack
//! taken off every reach, and a narrowed window ([`SpatialOrder::narrow_window`]) lies that
//! slack inside its block, its bounds compared exactly by the kernel that filters by them.
//!
//! Why narrow windows: at about 0.1 agents a cell (1024^2 x 10^5, 4096^2 x 10^6) a tile of
//! 6 x 6 cells takes the agents of 3 x 3 buckets, 18 x 18 cells, as candidates, although a
//! cell's nearest agent is rarely more than 4 or 5 cells away. The f32 kernel ([`super::narrow`])
//! scans only the candidates within [`NARROW_SPACINGS`] agent spacings of the tile's cells,
//! about two thirds of them at 1024^2 x 10^5; the cells left uncertain (a few in a thousand
//! at the tile's edges) search rings of buckets, as before.
//!
//! [`SpatialOrder`]: super::SpatialOrder
//! [`SpatialOrder::narrow_window`]: super::SpatialOrder::narrow_window

use super::SpatialOrder;
use glam::DVec2;

/// How far past a tile's cells the f32 kernel looks, in mean agent spacings (the square root
/// of the world's area per agent). At 1.4, a uniform swarm leaves a tile's edge cell with no
/// agent within its reach with probability about `exp(-pi 1.4^2) = 0.2%`.
pub(super) const NARROW_SPACINGS: f64 = 1.4;

/// A narrowed window is used only where it is at most this fraction of the block's margin
/// (the bucket side): nearer the whole block, the filter costs more than it saves.
const NARROWER_THAN: f64 = 0.85;

/// A box in metres, bounds inclusive; infinite bounds leave a side open.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Window {
    pub(super) x0: f64,
    pub(super) x1: f64,
    pub(super) y0: f64,
    pub(super) y1: f64,
}

impl Window {
    /// The window that keeps every agent.
    pub(super) const ALL: Window = Window {
        x0: f64::NEG_INFINITY,
        x1: f64::INFINITY,
        y0: f64::NEG_INFINITY,
        y1: f64::INFINITY,
    };
}

/// The reach of the narrowed windows (metres), or infinity where they would not pay: with
/// `n` agents over a world of `area` m^2, in buckets of `side` cells of `cell` m (the smaller
/// side).
pub(super) fn narrow_reach(n: usize, area: f64, side: usize, cell: f64) -> f64 {
    let reach = NARROW_SPACINGS * (area / n.max(1) as f64).sqrt();
    if reach.is_finite() && reach < NARROWER_THAN * side as f64 * cell {
        reach
    } else {
        f64::INFINITY
    }
}

impl SpatialOrder<'_> {
    /// The buckets within Chebyshev distance `r` of `(bx, by)` as a window: bucket borders,
    /// open where the ring reaches an edge bucket (which reaches to infinity outward).
    pub(super) fn ring_window(&self, bx: usize, by: usize, r: usize) -> Window {
        let mut w = Window::ALL;
        if bx > r {
            w.x0 = self.border_x[bx - r];
        }
        if bx + r + 2 <= self.nbx {
            w.x1 = self.border_x[bx + r + 1];
        }
        if by > r {
            w.y0 = self.border_y[by - r];
        }
        if by + r + 2 <= self.nby {
            w.y1 = self.border_y[by + r + 1];
        }
        w
    }

    /// The window the f32 kernel filters a tile's `block` ([`SpatialOrder::ring_window`] at
    /// ring 1) by, for its cells from `lo` to `hi`: the cells' box widened by the order's
    /// narrow reach, within the block by the slack on every bounded side, and open where the
    /// block is (next to an edge bucket).
    pub(super) fn narrow_window(&self, block: &Window, lo: DVec2, hi: DVec2) -> Window {
        let (r, s) = (self.narrow_reach, self.slack);
        if !r.is_finite() {
            return *block;
        }
        let low = |edge: f64, at: f64| {
            if edge.is_finite() {
                (at - r).max(edge + s)
            } else {
                edge
            }
        };
        let high = |edge: f64, at: f64| {
            if edge.is_finite() {
                (at + r).min(edge - s)
            } else {
                edge
            }
        };
        Window {
            x0: low(block.x0, lo.x),
            x1: high(block.x1, hi.x),
            y0: low(block.y0, lo.y),
            y1: high(block.y1, hi.y),
        }
    }

    /// Whether an answer at squared distance at most `d` is certain for every point of the
    /// box with corners `lo <= hi` (inside `w`): every agent outside `w` lies farther, by more
    /// than the slack.
    #[inline(always)]
    pub(super) fn certain_in(&self, lo: DVec2, hi: DVec2, w: &Window, d: f64) -> bool {
        let reach = (lo.x - w.x0)
            .min(w.x1 - hi.x)
            .min(lo.y - w.y0)
            .min(w.y1 - hi.y);
        if reach == f64::INFINITY {
            return true;
        }
        let reach = reach - self.slack;
        reach > 0.0 && d < reach * reach
    }
}

/// The largest of a tile's squared distances (0 for none), for its whole-tile certainty
/// test. Distances are never NaN, so plain compares serve (`f64::max`'s NaN handling costs
/// several instructions); four running maxima let the compiler use vector `maxpd`, where
/// one running maximum was a chain of three scalar instructions a cell (50 M a step at
/// 4096^2 x 10^6, callgrind, session 16).
#[inline]
pub(super) fn farthest(d: &[f64]) -> f64 {
    let mut m = [0.0f64; 4];
    let mut fours = d.chunks_exact(4);
    for four in &mut fours {
        for (m, &b) in m.iter_mut().zip(four) {
            *m = if b > *m { b } else { *m };
        }
    }
    for &b in fours.remainder() {
        m[0] = if b > m[0] { b } else { m[0] };
    }
    m.into_iter().fold(0.0, |a, b| if b > a { b } else { a })
}

#[cfg(test)]
mod tests {
    /// `farthest` is the largest distance, wherever it lies among the fours and the
    /// remainder, for every length up to past a full 8 x 8 tile (0 for none).
    #[test]
    fn farthest_is_the_largest_distance() {
        let mut state = 7u64;
        for len in 0..70usize {
            for at in 0..len.max(1) {
                let mut d: Vec<f64> = (0..len)
                    .map(|_| {
                        state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
                        (state >> 40) as f64 / 1e3
                    })
                    .collect();
                if len > 0 {
                    d[at] = 1e9 + at as f64;
                }
                let want = d.iter().fold(0.0f64, |m, &b| m.max(b));
                assert_eq!(super::farthest(&d), want, "len {len}, largest at {at}");
            }
        }
    }
}
