//! Exact labels row by row, as runs of cells, without touching every cell.
//!
//! Along grid row `j` the squared distance to agent `k` is a parabola in the column `x`:
//! `dx^2 (x - x_k)^2 + dy^2 (j - y_k)^2`, with the same curvature for every agent, so the
//! nearest agent along the row is the lower envelope of N parabolas: each agent owns one
//! interval at most, and the envelope of agents sorted by `x_k` is built in O(N) per row
//! (Felzenszwalb & Huttenlocher's distance-transform sweep). The cells on either side of each
//! breakpoint are re-decided by direct comparison with the lower-index tie rule. Distances are
//! f64 in grid units scaled by the cell size, so the runs equal [`super::bucket_search::exact_labels`]
//! except where two agents are equally near to within rounding (relative 1e-15), where
//! either answer is exact. Cost O(H N) plus the runs written; the caller uses it while `N`
//! is small against the grid width.

use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;

/// Every row's label runs: row `j` has runs `row_start[j]..row_start[j + 1]`, run `r`
/// covering columns `start[r]..` up to the next run's start (or the row's end) owned by
/// `owner[r]`. Consecutive runs of a row have different owners.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Runs {
    /// Index of each row's first run; `height + 1` entries.
    pub row_start: Vec<u32>,
    /// First column of each run.
    pub start: Vec<u32>,
    /// Owning agent of each run.
    pub owner: Vec<u32>,
    /// Grid width (cells).
    pub width: u32,
}

impl Runs {
    /// The runs of row `j` as `(first column, end column (exclusive), owner)`.
    pub fn row(&self, j: usize) -> impl Iterator<Item = (u32, u32, u32)> + '_ {
        let (a, b) = (self.row_start[j] as usize, self.row_start[j + 1] as usize);
        (a..b).map(move |r| {
            let end = if r + 1 < b {
                self.start[r + 1]
            } else {
                self.width
            };
            (self.start[r], end, self.owner[r])
        })
    }

    /// Indices `a..b` of row `j`'s runs.
    pub(crate) fn span(&self, j: usize) -> (usize, usize) {
        (self.row_start[j] as usize, self.row_start[j + 1] as usize)
    }

    /// The end column (exclusive) of run `r` of a row whose runs end at index `row_end`.
    pub(crate) fn end(&self, r: usize, row_end: usize) -> u32 {
        if r + 1 < row_end {
            self.start[r + 1]
        } else {
            self.width
        }
    }

    /// Number of rows.
    pub fn height(&self) -> usize {
        self.row_start.len() - 1
    }

    /// The full label grid, row-major; rows in parallel only on grids of at least
    /// `parallel::SMALL_WORK` (65536) cells (filling a smaller grid costs less than handing
    /// it to the pool: the quick start's 200 x 200 grid on every frame's step).
    pub fn to_labels(&self) -> Vec<u32> {
        let mut out = vec![0u32; self.width as usize * self.height()];
        let fill = |(j, row): (usize, &mut [u32])| {
            for (a, b, k) in self.row(j) {
                row[a as usize..b as usize].fill(k);
            }
        };
        let width = (self.width as usize).max(1);
        if out.len() < crate::parallel::SMALL_WORK {
            out.chunks_mut(width).enumerate().for_each(fill);
        } else {
            out.par_chunks_mut(width).enumerate().for_each(fill);
        }
        out
    }
}

/// Exact label runs of every row.
pub fn runs(frame: &Frame, positions: &[DVec2]) -> Runs {
    let w = frame.grid.width;
    let h = frame.grid.height as usize;
    let d = frame.cell_size();
    let grid: Vec<DVec2> = positions.iter().map(|&p| frame.to_grid(p)).collect();
    let mut order: Vec<u32> = (0..positions.len() as u32).collect();
    order.sort_by(|&a, &b| {
        grid[a as usize]
            .x
            .total_cmp(&grid[b as usize].x)
            .then(a.cmp(&b))
    });
    // Rows in chunks, each reusing its scratch space; chunks in row order.
    const ROWS: usize = 32;
    let chunks = crate::parallel::map_indexed(h.div_ceil(ROWS), h * positions.len(), |c| {
        let mut scratch = Scratch::default();
        let mut lens = Vec::with_capacity(ROWS);
        let mut runs = Vec::new();
        for j in c * ROWS..((c + 1) * ROWS).min(h) {
            let before = runs.len();
            row_runs(frame, &grid, &order, d, j as u32, &mut scratch, &mut runs);
            lens.push((runs.len() - before) as u32);
        }
        (lens, runs)
    });
    let mut out = Runs {
        row_start: Vec::with_capacity(h + 1),
        start: Vec::new(),
        owner: Vec::new(),
        width: w,
    };
    for (lens, runs) in chunks {
        let mut at = 0;
        for len in lens {
            out.row_start.push(out.start.len() as u32);
            for &(s, k) in &runs[at..at + len as usize] {
                out.start.push(s);
                out.owner.push(k);
            }
            at += len as usize;
        }
    }
    out.row_start.push(out.start.len() as u32);
    out
}

/// Space one chunk of rows reuses: the envelope's parabolas and breakpoints, and the runs
/// before their fix-up.
#[derive(Default)]
struct Scratch {
    v: Vec<u32>,
    z: Vec<f64>,
    runs: Vec<(u32, u32)>,
}

/// Appends row `j`'s runs `(first column, owner)` to `out`. `#[inline]`: its one caller is
/// the per-row loop of [`runs`], and whether it was inlined there followed the crate's
/// split into codegen units: at 1024^2, N = 1000 with obstacles, out of line the step was
/// about 1.3x slower (an unrelated change to another module moved it).
#[inline]
fn row_runs(
    frame: &Frame,
    grid: &[DVec2],
    order: &[u32],
    d: DVec2,
    j: u32,
    scratch: &mut Scratch,
    out: &mut Vec<(u32, u32)>,
) {
    let Scratch { v, z, runs } = scratch;
    let a = d.x * d.x;
    // Offset of each parabola: the squared distance across rows (m^2).
    let c = |k: u32| {
        let dy = (j as f64 - grid[k as usize].y) * d.y;
        dy * dy
    };
    let x = |k: u32| grid[k as usize].x;
    // The column where parabolas k (left) and q (right) are equal.
    let cross = |k: u32, q: u32| {
        ((c(q) + a * x(q) * x(q)) - (c(k) + a * x(k) * x(k))) / (2.0 * a * (x(q) - x(k)))
    };
    v.clear();
    z.clear();
    for &q in order {
        loop {
            let Some(&top) = v.last() else {
                v.push(q);
                z.push(f64::NEG_INFINITY);
                break;
            };
            if x(q) == x(top) {
                // Parallel parabolas: the lower one wins everywhere; on a tie the earlier
                // (lower index, by the sort) stays.
                if c(q) < c(top) {
                    v.pop();
                    z.pop();
                    continue;
                }
                break;
            }
            let s = cross(top, q);
            if s <= *z.last().expect("z tracks v") {
                v.pop();
                z.pop();
                continue;
            }
            v.push(q);
            z.push(s);
            break;
        }
    }
    // Walk the columns through the envelope.
    let w = frame.grid.width;
    runs.clear();
    let mut m = 0usize;
    let mut i = 0u32;
    while i < w {
        while m + 1 < v.len() && z[m + 1] <= i as f64 {
            m += 1;
        }
        // This envelope piece owns columns up to (not including) the next breakpoint.
        let end = if m + 1 < v.len() {
            // z[m + 1] > i >= 0 here, so truncation is floor; `f64::ceil` is a library call
            // on baseline x86-64.
            let b = z[m + 1];
            if b >= w as f64 {
                w
            } else {
                let t = b as u32;
                (t + u32::from((t as f64) < b)).max(i + 1)
            }
        } else {
            w
        };
        match runs.last_mut() {
            Some(last) if last.1 == v[m] => {}
            _ => runs.push((i, v[m])),
        }
        i = end;
    }
    // Re-decide the two cells at each boundary by direct comparison and the tie rule.
    let dist = |i: u32, k: u32| {
        let g = grid[k as usize];
        let (ex, ey) = ((i as f64 - g.x) * d.x, (j as f64 - g.y) * d.y);
        ex * ex + ey * ey
    };
    for r in 1..runs.len() {
        let (left, right) = (runs[r - 1].1, runs[r].1);
        let better = |i: u32| {
            let (dl, dr) = (dist(i, left), dist(i, right));
            if dl < dr || (dl == dr && left < right) {
                left
            } else {
                right
            }
        };
        let b = runs[r].0;
        let left_start = runs[r - 1].0;
        if better(b) == left {
            runs[r].0 = b + 1;
        } else if b > left_start + 1 && better(b - 1) == right {
            runs[r].0 = b - 1;
        }
    }
    // Drop runs emptied by the fix-up and merge equal neighbours.
    let first = out.len();
    for (k, run) in runs.iter().enumerate() {
        let end = runs.get(k + 1).map_or(w, |n| n.0);
        if run.0 >= end {
            continue;
        }
        match out[first..].last() {
            Some(last) if last.1 == run.1 => {}
            _ => out.push(*run),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Grid, World};

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn runs_equal_exact_labels() {
        let mut s = 5u64;
        for (w, h, n) in [
            (64u32, 64u32, 1usize),
            (257, 129, 7),
            (100, 37, 200),
            (31, 300, 50),
            // At least SMALL_WORK cells: to_labels fills its rows in parallel.
            (257, 300, 7),
        ] {
            let frame = Frame::new(
                World::new(-2.0, 1.0, 8.0, 6.0).unwrap(),
                Grid::new(w, h).unwrap(),
            )
            .unwrap();
            let mut p: Vec<DVec2> = (0..n)
                .map(|_| DVec2::new(-3.0 + 12.0 * lcg(&mut s), 0.0 + 7.0 * lcg(&mut s)))
                .collect();
            if n > 2 {
                // Coincident agents, equal columns and lattice ties.
                p[1] = p[0];
                p[2].x = p[0].x;
            }
            let exact = crate::labels::bucket_search::exact_labels(&frame, &p);
            assert_eq!(runs(&frame, &p).to_labels(), exact, "{w}x{h} N={n}");
        }
    }

    #[test]
    fn runs_equal_exact_labels_on_many_random_swarms() {
        let mut s = 77u64;
        for trial in 0..40 {
            let w = 8 + (lcg(&mut s) * 120.0) as u32;
            let h = 8 + (lcg(&mut s) * 120.0) as u32;
            let n = 1 + (lcg(&mut s) * 300.0) as usize;
            let frame = Frame::new(
                World::new(0.0, 0.0, 10.0, 4.0).unwrap(),
                Grid::new(w, h).unwrap(),
            )
            .unwrap();
            // Snap some agents to cell centres and edges to provoke ties.
            let p: Vec<DVec2> = (0..n)
                .map(|_| {
                    let q = DVec2::new(10.0 * lcg(&mut s), 4.0 * lcg(&mut s));
                    if lcg(&mut s) < 0.3 {
                        let c = frame.cell_size() * 0.5;
                        (q / c).round() * c
                    } else {
                        q
                    }
                })
                .collect();
            let exact = crate::labels::bucket_search::exact_labels(&frame, &p);
            let got = runs(&frame, &p).to_labels();
            let near_tie = |i: usize| {
                let c = frame.cell_centre(i as u32 % w, i as u32 / w);
                let (da, db) = (
                    (c - p[got[i] as usize]).length_squared(),
                    (c - p[exact[i] as usize]).length_squared(),
                );
                (da - db).abs() <= 1e-12 * da.max(db)
            };
            if let Some(idx) = (0..got.len()).find(|&i| got[i] != exact[i] && !near_tie(i)) {
                let c = frame.cell_centre(idx as u32 % w, idx as u32 / w);
                let (a, b) = (got[idx] as usize, exact[idx] as usize);
                panic!(
                    "trial {trial}: {w}x{h} N={n}: cell {idx} ({}, {}) got {a} (d2 {}) want {b} (d2 {}), p_a {:?} p_b {:?}",
                    idx as u32 % w,
                    idx as u32 / w,
                    (c - p[a]).length_squared(),
                    (c - p[b]).length_squared(),
                    frame.to_grid(p[a]),
                    frame.to_grid(p[b])
                );
            }
        }
    }

    #[test]
    fn lattice_ties_go_to_the_lower_index() {
        let frame = Frame::new(
            World::new(0.0, 0.0, 8.0, 8.0).unwrap(),
            Grid::new(8, 8).unwrap(),
        )
        .unwrap();
        // Agents symmetric about cell centres: many exact ties.
        let p = [
            DVec2::new(2.5, 2.5),
            DVec2::new(4.5, 2.5),
            DVec2::new(2.5, 4.5),
            DVec2::new(4.5, 4.5),
            DVec2::new(3.5, 3.5),
        ];
        assert_eq!(
            runs(&frame, &p).to_labels(),
            crate::labels::bucket_search::exact_labels(&frame, &p)
        );
    }
}
