//! The blocked-cell mask and its exact line-of-sight test.
//!
//! Coordinates are continuous grid coordinates ([`crate::world::Frame::to_grid`]): cell
//! `(i, j)` is the closed square `[i - 1/2, i + 1/2] x [j - 1/2, j + 1/2]` and corner `(u, v)`
//! (`0 <= u <= width`, `0 <= v <= height`) is the point `(u - 1/2, v - 1/2)`. Cells outside
//! the grid count as blocked.
//!
//! The free-space model every geodesic in the crate uses: let `B` be the union of the
//! blocked squares. A point is *blocked* when it lies in the interior of `B` (inside a blocked
//! cell, or on a side shared by two blocked cells, or on a corner all four of whose cells
//! are blocked) or on a *pinch* corner (exactly two diagonally opposite cells blocked, so a
//! diagonal wall one cell thick does not leak). A segment is visible when none of its points
//! is blocked: it may run along an obstacle's side and touch its corners, which is where
//! shortest paths bend.

use super::rects::BlockedRects;
use crate::error::{Error, Result};
use crate::world::Grid;
use glam::DVec2;

mod row_runs;
mod steps;
pub use row_runs::RowScratch;
pub use steps::STEPS;

/// Blocked cells of a grid (row-major, `true` = blocked), at least one cell free.
#[derive(Clone, Debug, PartialEq)]
pub struct Mask {
    grid: Grid,
    blocked: Vec<bool>,
    /// The same cells as merged rectangles, for a line of sight without the cell walk
    /// (boxed: the mask travels inside the CPU backend, which should stay small).
    rects: Box<BlockedRects>,
    /// Each cell's open steps to its neighbours (`mask/steps.rs`).
    steps: Vec<u8>,
}

impl Mask {
    /// A mask from row-major flags; errors when the length is wrong or no cell is free.
    pub fn new(grid: Grid, blocked: Vec<bool>) -> Result<Mask> {
        if blocked.len() != grid.cells() {
            return Err(Error::InvalidObstacles(format!(
                "a {}x{} grid needs {} mask cells, got {}",
                grid.width,
                grid.height,
                grid.cells(),
                blocked.len()
            )));
        }
        if blocked.iter().all(|&b| b) {
            return Err(Error::InvalidObstacles(format!(
                "the obstacles block every cell of the {}x{} grid: there is no free space",
                grid.width, grid.height
            )));
        }
        let rects = Box::new(BlockedRects::new(grid.width as usize, &blocked));
        let steps = steps::open_steps(&blocked, grid.width as usize);
        Ok(Mask {
            grid,
            blocked,
            rects,
            steps,
        })
    }

    /// The mask with every blocked cell grown by `cells` cells on each side (a square
    /// dilation), or `None` when nothing would stay free.
    pub fn dilated(&self, cells: u32) -> Option<Mask> {
        let (w, h) = (self.grid.width as i64, self.grid.height as i64);
        let m = cells as i64;
        // Rows first, then columns: the square dilation is separable.
        let mut rows = vec![false; self.blocked.len()];
        for j in 0..h {
            for i in 0..w {
                rows[(j * w + i) as usize] = (i - m..=i + m)
                    .any(|x| (0..w).contains(&x) && self.blocked[(j * w + x) as usize]);
            }
        }
        let mut out = vec![false; self.blocked.len()];
        for j in 0..h {
            for i in 0..w {
                out[(j * w + i) as usize] =
                    (j - m..=j + m).any(|y| (0..h).contains(&y) && rows[(y * w + i) as usize]);
            }
        }
        Mask::new(self.grid, out).ok()
    }

    /// The grid the mask covers.
    pub fn grid(&self) -> Grid {
        self.grid
    }

    /// The row-major flags.
    pub fn blocked_cells(&self) -> &[bool] {
        &self.blocked
    }

    /// Each cell's steps to its 8 neighbours that stay in free space (row-major): bit `t`
    /// for the step [`STEPS`]`[t]`, set when the neighbour is free and, for a diagonal
    /// step, the corner it passes is not a pinch; 0 at a blocked cell.
    pub fn open_steps(&self) -> &[u8] {
        &self.steps
    }

    /// Whether cell `(i, j)` is blocked; cells outside the grid are.
    #[inline]
    pub fn blocked(&self, i: i64, j: i64) -> bool {
        if i < 0 || j < 0 || i >= self.grid.width as i64 || j >= self.grid.height as i64 {
            return true;
        }
        self.blocked[j as usize * self.grid.width as usize + i as usize]
    }

    /// The blocked flags of the 3 x 3 cells around cell `(i, j)` (outside the grid blocked):
    /// bit `3 (dj + 1) + di + 1` for cell `(i + di, j + dj)`. One read of the three rows,
    /// for a cell's eight neighbours and the corners between them.
    #[inline]
    pub fn blocked_around(&self, i: i64, j: i64) -> u16 {
        let (w, h) = (self.grid.width as i64, self.grid.height as i64);
        let mut bits = 0;
        if i > 0 && j > 0 && i < w - 1 && j < h - 1 {
            let c = (j * w + i) as usize;
            for (r, row) in [c - w as usize, c, c + w as usize].into_iter().enumerate() {
                for (k, &b) in self.blocked[row - 1..row + 2].iter().enumerate() {
                    bits |= (b as u16) << (3 * r + k);
                }
            }
        } else {
            for dj in -1..=1 {
                for di in -1..=1 {
                    bits |= (self.blocked(i + di, j + dj) as u16) << (3 * (dj + 1) + di + 1);
                }
            }
        }
        bits
    }

    /// The blocked flags of the four cells around corner `(u, v)`: below-left, below-right,
    /// above-left, above-right.
    #[inline]
    fn around(&self, u: i64, v: i64) -> [bool; 4] {
        [
            self.blocked(u - 1, v - 1),
            self.blocked(u, v - 1),
            self.blocked(u - 1, v),
            self.blocked(u, v),
        ]
    }

    /// Whether corner `(u, v)` is a blocked point (all four cells blocked, or a pinch).
    #[inline]
    pub fn corner_blocked(&self, u: i64, v: i64) -> bool {
        match self.around(u, v) {
            [true, true, true, true] => true,
            [a, b, c, d] => a && d && !b && !c || b && c && !a && !d,
        }
    }

    /// Whether the corner shared by the diagonal neighbours `(i, j)` and `(ni, nj)` is
    /// blocked (a step between them would pass through it).
    #[inline]
    pub fn corner_blocked_between(&self, i: i64, j: i64, ni: i64, nj: i64) -> bool {
        self.corner_blocked(i.max(ni), j.max(nj))
    }

    /// Whether corner `(u, v)` is a convex corner of the obstacles: exactly one of its four
    /// cells blocked. Shortest paths bend only at such corners.
    #[inline]
    pub fn convex_corner(&self, u: i64, v: i64) -> bool {
        self.around(u, v).iter().filter(|&&b| b).count() == 1
    }

    /// Whether the segment `a -> b` (grid coordinates) is visible: no point of it blocked
    /// (see the module docs). Exact for corners and cell centres (their crossing parameters
    /// are correctly rounded quotients of small integers, so equal rationals give equal
    /// floats); for arbitrary points it decides to within rounding of the crossing points.
    ///
    /// Decided against the merged rectangles (`obstacles/rects.rs`, the same answer) when
    /// they are fewer tests than the cells the segment crosses, else by the cell walk.
    pub fn visible(&self, a: DVec2, b: DVec2) -> bool {
        let d = (b - a).abs();
        let crossed = d.x + d.y;
        if (self.rects.tests() as f64) < RECT_TESTS_PER_CELL * crossed + RECT_TESTS_FREE {
            if let Some(v) = self.rects.visible(a, b) {
                return v;
            }
        }
        self.walk_visible(a, b)
    }

    /// [`Mask::visible`] by walking the cells the segment crosses.
    pub fn walk_visible(&self, a: DVec2, b: DVec2) -> bool {
        let d = b - a;
        // Grid lines are x = k + 1/2; `on_x_line`: the segment runs along one (vertical).
        let on_x_line = d.x == 0.0 && (a.x + 0.5).fract() == 0.0;
        let on_y_line = d.y == 0.0 && (a.y + 0.5).fract() == 0.0;
        let mut xs = Crossings::new(a.x, b.x, on_x_line);
        let mut ys = Crossings::new(a.y, b.y, on_y_line);
        let mut t_prev = 0.0;
        loop {
            let (tx, ty) = (xs.peek(), ys.peek());
            let t = tx.min(ty);
            let piece_end = t.min(1.0);
            if piece_end > t_prev {
                // The open piece between two crossings lies inside one cell, or along one
                // grid line between two cells (blocked only when both are).
                let m = a + d * (0.5 * (t_prev + piece_end));
                let (i, j) = ((m.x + 0.5).floor() as i64, (m.y + 0.5).floor() as i64);
                let blocked = if on_x_line {
                    self.blocked(i - 1, j) && self.blocked(i, j)
                } else if on_y_line {
                    self.blocked(i, j - 1) && self.blocked(i, j)
                } else {
                    self.blocked(i, j)
                };
                if blocked {
                    return false;
                }
            }
            if t == f64::INFINITY {
                return true;
            }
            let (x_here, y_here) = (tx == t, ty == t);
            // A crossing through a corner: the corner point itself may be blocked.
            let corner = match (on_x_line, on_y_line) {
                (true, _) => Some(((a.x + 0.5) as i64, ys.line())),
                (_, true) => Some((xs.line(), (a.y + 0.5) as i64)),
                _ if x_here && y_here => Some((xs.line(), ys.line())),
                _ => None,
            };
            if let Some((u, v)) = corner {
                if self.corner_blocked(u, v) {
                    return false;
                }
            }
            if x_here {
                xs.advance();
            }
            if y_here {
                ys.advance();
            }
            t_prev = t;
        }
    }
}

/// Rectangle tests that cost about as much as walking one cell (a box test is a few
/// compares, a walked cell a division, a floor and a lookup), and the tests that are
/// cheaper than any walk.
const RECT_TESTS_PER_CELL: f64 = 2.0;
const RECT_TESTS_FREE: f64 = 16.0;

/// The parameters `t` in [0, 1] at which `from + t (to - from)` crosses the grid lines
/// `k + 1/2` (for one axis), ascending, with the index `k + 1` of the line (the corner
/// index). A segment running along a grid line, or constant on this axis, has none.
struct Crossings {
    from: f64,
    delta: f64,
    /// Index of the next line: the line is at `next - 1/2`.
    next: i64,
    step: i64,
}

impl Crossings {
    fn new(from: f64, to: f64, along: bool) -> Crossings {
        let delta = to - from;
        let (next, step) = if along || delta == 0.0 {
            (0, 0)
        } else if delta > 0.0 {
            // The first line at or after `from`: u - 1/2 >= from.
            ((from + 0.5).ceil() as i64, 1)
        } else {
            ((from + 0.5).floor() as i64, -1)
        };
        Crossings {
            from,
            delta,
            next,
            step,
        }
    }

    /// The next crossing's parameter, or infinity when there is none left.
    fn peek(&self) -> f64 {
        if self.step == 0 {
            return f64::INFINITY;
        }
        let t = (self.next as f64 - 0.5 - self.from) / self.delta;
        if t > 1.0 {
            f64::INFINITY
        } else {
            t
        }
    }

    fn line(&self) -> i64 {
        self.next
    }

    fn advance(&mut self) {
        self.next += self.step;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 6x6 mask from rows written top row first ('#' blocked).
    fn mask(rows: [&str; 6]) -> Mask {
        let mut blocked = vec![false; 36];
        for (r, row) in rows.iter().enumerate() {
            for (i, ch) in row.chars().enumerate() {
                blocked[(5 - r) * 6 + i] = ch == '#';
            }
        }
        Mask::new(Grid::new(6, 6).unwrap(), blocked).unwrap()
    }

    fn p(x: f64, y: f64) -> DVec2 {
        DVec2::new(x, y)
    }

    #[test]
    fn walls_block_and_sides_and_corners_do_not() {
        let m = mask(["......", "..#...", "..#...", "..#...", "......", "......"]);
        // Column 2, rows 2..=4 blocked.
        assert!(!m.visible(p(0.0, 3.0), p(5.0, 3.0)));
        assert!(m.visible(p(0.0, 0.0), p(5.0, 0.0)));
        // Along the wall's left side, and through its top-left corner.
        assert!(m.visible(p(1.5, 0.0), p(1.5, 5.0)));
        assert!(m.visible(p(1.0, 4.0), p(2.0, 5.0)));
        assert!(m.visible(p(1.5, 4.5), p(2.5, 4.5)));
        assert!(m.visible(p(1.0, 5.0), p(1.5, 4.5)));
        // From a corner diagonally through the wall's top cell.
        assert!(!m.visible(p(1.5, 3.5), p(3.0, 5.0)));
        // Outside the grid is blocked.
        assert!(!m.visible(p(0.0, 0.0), p(-1.0, 0.0)));
        assert!(m.visible(p(-0.5, 0.0), p(-0.5, 5.0)));
        // A point.
        assert!(!m.visible(p(2.0, 3.0), p(2.0, 3.0)));
        assert!(m.visible(p(1.0, 3.0), p(1.0, 3.0)));
    }

    #[test]
    fn pinch_corners_do_not_leak() {
        // A diagonal wall: cells (1,1), (2,2), (3,3), (4,4).
        let m = mask(["......", "....#.", "...#..", "..#...", ".#....", "......"]);
        assert!(!m.visible(p(2.0, 1.0), p(1.0, 2.0)));
        assert!(!m.visible(p(3.0, 2.0), p(2.0, 3.0)));
        assert!(!m.visible(p(5.0, 0.0), p(0.0, 5.0)));
        assert!(m.visible(p(2.0, 1.0), p(5.0, 4.0)));
        assert!(m.corner_blocked(2, 2));
        assert!(!m.convex_corner(2, 2));
        assert!(m.convex_corner(1, 1));
    }

    /// The rectangle test against the cell walk on random masks (rectangles, scattered
    /// cells, pinches, the grid's edge): the same answer for every segment between corners
    /// and cell centres, and for random points.
    /// A random `w x h` mask: a few rectangles, then `scattered` single cells (which make
    /// pinches), cell 0 kept free.
    fn random_mask(r: &mut impl rand::Rng, w: i64, h: i64, scattered: usize) -> Mask {
        let mut b = vec![false; (w * h) as usize];
        for _ in 0..r.random_range(1..5) {
            let (i0, j0) = (r.random_range(0..w), r.random_range(0..h));
            let (i1, j1) = (r.random_range(i0..w), r.random_range(j0..h));
            for j in j0..=j1 {
                for i in i0..=i1 {
                    b[(j * w + i) as usize] = true;
                }
            }
        }
        for _ in 0..scattered {
            b[r.random_range(0..(w * h) as usize)] = true;
        }
        b[0] = false;
        Mask::new(Grid::new(w as u32, h as u32).unwrap(), b).unwrap()
    }

    #[test]
    fn merged_rectangles_see_what_the_walk_sees() {
        use rand::{Rng, SeedableRng};
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (w, h) = (17i64, 13i64);
        let (mut decided, mut blocked_seen) = (0usize, 0usize);
        for map in 0..40 {
            let m = random_mask(&mut r, w, h, map % 8);
            let mut point = |kind: u32| -> DVec2 {
                let (x, y) = (r.random_range(-1..=w), r.random_range(-1..=h));
                match kind {
                    0 => p(x as f64, y as f64),
                    1 => p(x as f64 - 0.5, y as f64 - 0.5),
                    _ => p(
                        r.random_range(-0.5..w as f64 - 0.5),
                        r.random_range(-0.5..h as f64 - 0.5),
                    ),
                }
            };
            for k in 0..3000u32 {
                let (a, q) = (point(k % 3), point(k / 3 % 3));
                let walk = m.walk_visible(a, q);
                if let Some(v) = m.rects.visible(a, q) {
                    assert_eq!(v, walk, "map {map}: {a} -> {q}");
                    decided += 1;
                    blocked_seen += usize::from(!v);
                }
            }
        }
        assert!(
            decided > 100_000 && blocked_seen > 20_000,
            "{decided} {blocked_seen}"
        );
    }

    /// A row run decided by the boxes' shadows (`BlockedRects::row_shadows`) sees exactly
    /// what the per-cell test sees, on random masks (with and without pinches), from
    /// agents at random points, cell centres, corners, and just off grid lines (inside and
    /// outside the guard), half of them in one scratch kept from run to run; most runs take
    /// the shadows, they hide cells, and most cells are decided in spans of several cells at
    /// once.
    #[test]
    fn row_shadows_see_what_each_cell_sees() {
        use rand::{Rng, SeedableRng};
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let (w, h) = (23i64, 19i64);
        let (mut runs, mut by_shadow, mut hidden) = (0usize, 0usize, 0usize);
        // Cells decided in spans of more than one cell (the whole-span answers).
        let mut in_spans = 0usize;
        let mut scratch = RowScratch::default();
        for map in 0..60 {
            let m = random_mask(&mut r, w, h, [0, 0, 3][map % 3]);
            for k in 0..200 {
                let (x, y) = (r.random_range(0..w) as f64, r.random_range(0..h) as f64);
                let off = [0.0, 0.5, 0.5 + 1e-5, 0.5 - 3e-4, r.random_range(-0.5..0.5)];
                let a = p(
                    (x + off[k % 5]).min(w as f64 - 0.5),
                    (y + off[k / 5 % 5]).min(h as f64 - 0.5),
                );
                let j = r.random_range(0..h);
                let i0 = r.random_range(0..w);
                let i1 = r.random_range(i0 + 1..=w);
                let mut seen = Vec::new();
                let see = |span: std::ops::Range<i64>, v| {
                    in_spans += if span.end - span.start > 1 {
                        span.end - span.start
                    } else {
                        0
                    } as usize;
                    seen.extend(span.map(|i| (i, v)));
                };
                // Every other run in the scratch the runs before left behind (other masks',
                // agents' and rows'), as the seeds reuse it.
                if k % 2 == 0 {
                    m.visible_along_row(a, j, i0..i1, see);
                } else {
                    m.visible_along_row_in(&mut scratch, a, j, i0..i1, see);
                }
                let each: Vec<_> = (i0..i1)
                    .map(|i| (i, m.visible(a, p(i as f64, j as f64))))
                    .collect();
                assert_eq!(seen, each, "map {map}: from {a} along row {j}, {i0}..{i1}");
                runs += 1;
                let shadows = m.rects.row_shadows(a, j as f64, i0 as f64, (i1 - 1) as f64);
                if shadows.is_some() {
                    by_shadow += 1;
                    hidden += each.iter().filter(|(_, v)| !v).count();
                }
            }
        }
        assert!(
            by_shadow * 2 > runs && hidden > 5000 && in_spans > 20000,
            "{runs} {by_shadow} {hidden} {in_spans}"
        );
    }

    /// The 3 x 3 flags are the per-cell test's, inside, on the edges and at the corners.
    #[test]
    fn blocked_around_reads_the_nine_cells() {
        use rand::{Rng, SeedableRng};
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let (w, h) = (r.random_range(1..9), r.random_range(1..9));
            let m = random_mask(&mut r, w, h, 12);
            let g = m.grid();
            for j in 0..g.height as i64 {
                for i in 0..g.width as i64 {
                    let bits = m.blocked_around(i, j);
                    for (dj, di) in (-1..=1).flat_map(|dj| (-1..=1).map(move |di| (dj, di))) {
                        let bit = bits >> (3 * (dj + 1) + di + 1) & 1 != 0;
                        assert_eq!(bit, m.blocked(i + di, j + dj), "{i},{j} {di},{dj}");
                    }
                }
            }
        }
    }

    #[test]
    fn an_all_blocked_mask_is_refused() {
        let e = Mask::new(Grid::new(2, 1).unwrap(), vec![true, true]).unwrap_err();
        assert!(e.to_string().contains("no free space"), "{e}");
    }
}
