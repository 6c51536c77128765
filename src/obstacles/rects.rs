//! Line of sight against a mask's blocked cells merged into rectangles: a handful of
//! segment-versus-box tests instead of a walk through every cell the segment crosses.
//!
//! Input: the row-major blocked flags of a grid. Output: [`BlockedRects`], the blocked cells
//! as disjoint rectangles (maximal row runs merged down over rows with the same run) plus
//! the pinch corners, and [`BlockedRects::visible`], which decides the free-space model of
//! `obstacles/mask.rs` exactly as the cell walk does, or answers `None` where it does not
//! apply (then the walk decides).
//!
//! Why it is exact: a segment is blocked when it meets the interior of the blocked union
//! `B` (or the open outside of the grid) or a pinch corner. Let `x` be a point of the
//! segment in the interior of `B`. Near `x` the segment lies in `B`, so each of its points
//! there is inside one rectangle's open box or on a grid line; a straight segment of
//! positive length that is not itself along a grid line meets grid lines in isolated
//! points only, so it enters some rectangle's open box. Hence for every segment except a
//! point and an axis-aligned one on a grid line (both answered `None`), "meets the interior
//! of `B`" is "meets the open box of some rectangle", and corners all four of whose cells
//! are blocked need no test of their own. The crossing parameters compared are quotients
//! of differences of the endpoints and half-integers, so for corners and cell centres they
//! are correctly rounded quotients of small integers and compare as the rationals do, as in
//! the walk; for arbitrary points both decide to within rounding.

use glam::DVec2;

/// The blocked cells of a grid as open boxes in grid coordinates, and its pinch corners.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct BlockedRects {
    /// Open boxes `[x0, x1, y0, y1]` (grid coordinates), one per merged rectangle.
    boxes: Vec<[f64; 4]>,
    /// Pinch corners (exactly two diagonally opposite cells blocked), grid coordinates.
    pinches: Vec<DVec2>,
    /// The closed grid rectangle's upper corner `(w - 1/2, h - 1/2)`; its lower is `-1/2`.
    hi: DVec2,
}

impl BlockedRects {
    /// The decomposition of `blocked` (row-major, `width` cells a row).
    pub fn new(width: usize, blocked: &[bool]) -> BlockedRects {
        let height = blocked.len() / width.max(1);
        let at = |i: i64, j: i64| {
            i >= 0
                && j >= 0
                && (i as usize) < width
                && (j as usize) < height
                && blocked[j as usize * width + i as usize]
        };
        // Open rectangles as (i0, i1, j0, j1) cell ranges, keyed by their row run while
        // they can still grow down.
        let mut done: Vec<[usize; 4]> = Vec::new();
        let mut open: Vec<[usize; 4]> = Vec::new();
        for j in 0..height {
            let row = &blocked[j * width..(j + 1) * width];
            let mut runs = Vec::new();
            let mut i = 0;
            while i < width {
                if row[i] {
                    let start = i;
                    while i < width && row[i] {
                        i += 1;
                    }
                    runs.push((start, i - 1));
                } else {
                    i += 1;
                }
            }
            // Both lists ascend by first column: a run continues the open rectangle with
            // the same columns, the others are finished.
            let mut next = Vec::with_capacity(runs.len());
            let mut k = 0;
            for (i0, i1) in runs {
                while k < open.len() && open[k][0] < i0 {
                    done.push(open[k]);
                    k += 1;
                }
                match open.get(k) {
                    Some(r) if r[0] == i0 && r[1] == i1 => {
                        next.push([i0, i1, r[2], j]);
                        k += 1;
                    }
                    _ => next.push([i0, i1, j, j]),
                }
            }
            done.extend_from_slice(&open[k..]);
            open = next;
        }
        done.append(&mut open);
        let boxes = done
            .iter()
            .map(|r| {
                [
                    r[0] as f64 - 0.5,
                    r[1] as f64 + 0.5,
                    r[2] as f64 - 0.5,
                    r[3] as f64 + 0.5,
                ]
            })
            .collect();
        let mut pinches = Vec::new();
        for v in 1..height as i64 {
            for u in 1..width as i64 {
                let (a, b, c, d) = (at(u - 1, v - 1), at(u, v - 1), at(u - 1, v), at(u, v));
                if a && d && !b && !c || b && c && !a && !d {
                    pinches.push(DVec2::new(u as f64 - 0.5, v as f64 - 0.5));
                }
            }
        }
        BlockedRects {
            boxes,
            pinches,
            hi: DVec2::new(width as f64 - 0.5, height as f64 - 0.5),
        }
    }

    /// The boxes and pinch corners that can block a segment inside the closed box
    /// `lo..hi` (the others are rejected by every such segment's bounding box), so each
    /// such segment gets the same answer from the subset.
    pub fn near(&self, lo: DVec2, hi: DVec2) -> BlockedRects {
        BlockedRects {
            boxes: self
                .boxes
                .iter()
                .filter(|&&[x0, x1, y0, y1]| {
                    !(hi.x <= x0 || lo.x >= x1 || hi.y <= y0 || lo.y >= y1)
                })
                .copied()
                .collect(),
            pinches: self
                .pinches
                .iter()
                .filter(|c| c.cmpge(lo).all() && c.cmple(hi).all())
                .copied()
                .collect(),
            hi: self.hi,
        }
    }

    /// How many tests a segment costs here (boxes and pinch corners).
    pub fn tests(&self) -> usize {
        self.boxes.len() + self.pinches.len()
    }

    /// Whether the segment `a -> b` (grid coordinates) is visible, or `None` for a point or
    /// a segment along a grid line (see the module docs).
    pub fn visible(&self, a: DVec2, b: DVec2) -> Option<bool> {
        let d = b - a;
        let on_line = |x: f64| (x + 0.5).fract() == 0.0;
        if d == DVec2::ZERO || d.x == 0.0 && on_line(a.x) || d.y == 0.0 && on_line(a.y) {
            return None;
        }
        let (lo, hi) = (a.min(b), a.max(b));
        // Outside the closed grid rectangle is the open, blocked outside.
        if lo.cmplt(DVec2::splat(-0.5)).any() || hi.cmpgt(self.hi).any() {
            return Some(false);
        }
        let hit = self.boxes.iter().any(|&[x0, x1, y0, y1]| {
            if hi.x <= x0 || lo.x >= x1 || hi.y <= y0 || lo.y >= y1 {
                return false;
            }
            let (tx0, tx1) = open_slab(a.x, d.x, x0, x1);
            let (ty0, ty1) = open_slab(a.y, d.y, y0, y1);
            let (t0, t1) = (tx0.max(ty0), tx1.min(ty1));
            t0 < t1 && t0 < 1.0 && t1 > 0.0
        });
        if hit {
            return Some(false);
        }
        let pinched = self
            .pinches
            .iter()
            .any(|&c| (c - a).perp_dot(d) == 0.0 && c.cmpge(lo).all() && c.cmple(hi).all());
        Some(!pinched)
    }
}

/// How far (grid units) an agent must be from every nearby box's side lines, and from the
/// row, for [`BlockedRects::row_shadows`] to answer: farther, the shadow ends are computed
/// to within [`SHADOW_BAND`] (quotients whose divisors are at least this large).
const SHADOW_GUARD: f64 = 1e-4;

/// Half the band of columns around a computed shadow end that the exact test decides.
pub(crate) const SHADOW_BAND: f64 = 1e-3;

impl BlockedRects {
    /// The shadows on row `j` (the line `y = j`, columns `x0..=x1`) of the boxes seen from
    /// `a`: for each box that can block a segment from `a` to the row, the open interval of
    /// `x` whose segment `a -> (x, j)` meets its open box, to within [`SHADOW_BAND`].
    /// `None` where this does not apply and each cell must be tested alone: `a` outside the
    /// grid's rectangle, `a` on the row, pinch corners near, or `a` within [`SHADOW_GUARD`]
    /// of a nearby box's side line.
    ///
    /// Why an interval: a box is convex, so the points whose segment from `a` meets it form
    /// a convex set, and its trace on a line is an interval. With `s = j - a.y`, the segment
    /// is inside the box's `y` slab for `t` in an open interval `(t0, t1)` of `(0, 1]`, and
    /// at such a `t` inside its `x` slab when `x` lies in `(a.x + (x0 - a.x) / t,
    /// a.x + (x1 - a.x) / t)`; both ends are monotone in `t`, so the union over `t` is the
    /// open interval between their extremes at `t0` and `t1` (an end at `t = 0` is
    /// infinite: `a` within the slab sees the box's shadow run to the grid's edge).
    #[cfg(test)]
    pub fn row_shadows(&self, a: DVec2, j: f64, x0: f64, x1: f64) -> Option<Vec<(f64, f64)>> {
        let mut shadows = Vec::new();
        self.row_shadows_into(a, j, x0, x1, &mut shadows)
            .then_some(shadows)
    }

    /// [`BlockedRects::row_shadows`] into `shadows` (emptied first): whether it applies
    /// (`Some`), the intervals left in `shadows`.
    pub fn row_shadows_into(
        &self,
        a: DVec2,
        j: f64,
        x0: f64,
        x1: f64,
        shadows: &mut Vec<(f64, f64)>,
    ) -> bool {
        shadows.clear();
        let s = j - a.y;
        let (lo, hi) = (a.min(DVec2::new(x0, j)), a.max(DVec2::new(x1, j)));
        if s.abs() < SHADOW_GUARD
            || a.cmplt(DVec2::splat(-0.5)).any()
            || a.cmpgt(self.hi).any()
            || self
                .pinches
                .iter()
                .any(|c| c.cmpge(lo).all() && c.cmple(hi).all())
        {
            return false;
        }
        for &[bx0, bx1, by0, by1] in &self.boxes {
            if hi.x <= bx0 || lo.x >= bx1 || hi.y <= by0 || lo.y >= by1 {
                continue;
            }
            let near = |p: f64, l: f64| (p - l).abs() < SHADOW_GUARD;
            if near(a.x, bx0) || near(a.x, bx1) || near(a.y, by0) || near(a.y, by1) {
                return false;
            }
            if a.x > bx0 && a.x < bx1 && a.y > by0 && a.y < by1 {
                return false;
            }
            let (ta, tb) = ((by0 - a.y) / s, (by1 - a.y) / s);
            let (t0, t1) = (ta.min(tb).max(0.0), ta.max(tb).min(1.0));
            if t0 >= t1 {
                continue;
            }
            let end = |d: f64, t: f64| a.x + d / t;
            let left = end(bx0 - a.x, t0).min(end(bx0 - a.x, t1));
            let right = end(bx1 - a.x, t0).max(end(bx1 - a.x, t1));
            if left < right {
                shadows.push((left, right));
            }
        }
        true
    }
}

/// The open parameter interval in which `p + t dp` lies strictly between `l` and `u`
/// (everything or nothing when `dp` is zero).
#[inline]
fn open_slab(p: f64, dp: f64, l: f64, u: f64) -> (f64, f64) {
    if dp == 0.0 {
        if p > l && p < u {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            (1.0, 0.0)
        }
    } else {
        let (t0, t1) = ((l - p) / dp, (u - p) / dp);
        (t0.min(t1), t0.max(t1))
    }
}
