//! Integrals of a label grid by its row runs: the geodesic and range-limited CPU step's
//! integration ([`crate::engine`]'s `geo` step), from the same row prefix sums as the
//! obstacle-free path ([`super::rows`]).
//!
//! Inputs: a row-major label grid (owners below N, [`crate::labels::NO_LABEL`] for cells
//! nobody owns),
//! the density's [`RowSums`] and its samples, the blocked-cell flags (when there are
//! obstacles), agent positions. Outputs: the label grid as [`Runs`] (maximal runs of one
//! owner per row, unowned runs included), the per-agent
//! [`AgentCell`]s, and the uncovered mass (Psi dA over the free cells nobody owns).
//!
//! Why: a cell of a geodesic label grid costs a load, a compare and an add when a row is
//! scanned for its runs, where summing its five moments cost several multiplies and an
//! indexed accumulator update; owned runs then take their moments from the prefix sums in
//! O(1) ([`super::rows`]'s run helpers, shared), and only the unowned runs (obstacles,
//! out-of-range cells) are read cell by cell, for the uncovered mass, which skips blocked
//! cells (the density is sampled on them too). Accuracy: that of [`super::rows::integrate`]
//! against the per-cell reference [`super::cpu::integrate`] (a run's prefix difference is
//! good to about 1e-16 of its row's total), tested in `tests/geodesic_integrals.rs`. The
//! bands are summed and merged in a fixed order, so the result is deterministic.

use super::cpu::{banded, finish};
use super::rows::{add_run, grid_positions, RowSums, SUMS_AHEAD};
use super::AgentCell;
use crate::labels::sweep::Runs;
use crate::world::Frame;
use glam::DVec2;

/// Rows per parallel piece of [`runs_of`].
const ROWS_PER_PIECE: usize = 32;

/// Cells compared at once where [`runs_of`] skips through a run.
const SKIP: usize = 16;

/// The end of the run of `row[i]`'s owner that starts at `i` (the first index whose owner
/// differs, or the row's length). Runs are long (tens to hundreds of cells): whole blocks of
/// [`SKIP`] cells are compared at once, branch-free (so vectorised), then cell by cell.
fn run_end(row: &[u32], i: usize) -> usize {
    let l = row[i];
    let mut e = i + 1;
    while let Some(block) = row.get(e..e + SKIP) {
        if !block.iter().fold(true, |all, &x| all & (x == l)) {
            break;
        }
        e += SKIP;
    }
    while e < row.len() && row[e] == l {
        e += 1;
    }
    e
}

/// The maximal runs of one owner in every row of the `width`-wide row-major `labels`.
pub fn runs_of(labels: &[u32], width: usize) -> Runs {
    let height = labels.len() / width;
    // Each piece of rows: its run starts and owners, and its rows' run counts.
    let pieces: Vec<(Vec<u32>, Vec<u32>, Vec<u32>)> =
        crate::parallel::map_indexed(height.div_ceil(ROWS_PER_PIECE), labels.len(), |p| {
            let (mut start, mut owner, mut count) = (Vec::new(), Vec::new(), Vec::new());
            for j in p * ROWS_PER_PIECE..((p + 1) * ROWS_PER_PIECE).min(height) {
                let row = &labels[j * width..(j + 1) * width];
                let before = start.len();
                let mut i = 0;
                while i < width {
                    start.push(i as u32);
                    owner.push(row[i]);
                    i = run_end(row, i);
                }
                count.push((start.len() - before) as u32);
            }
            (start, owner, count)
        });
    let total: usize = pieces.iter().map(|p| p.0.len()).sum();
    let mut runs = Runs {
        row_start: Vec::with_capacity(height + 1),
        start: Vec::with_capacity(total),
        owner: Vec::with_capacity(total),
        width: width as u32,
    };
    runs.row_start.push(0);
    for (start, owner, count) in pieces {
        runs.start.extend_from_slice(&start);
        runs.owner.extend_from_slice(&owner);
        for c in count {
            let last = *runs.row_start.last().expect("row 0's start");
            runs.row_start.push(last + c);
        }
    }
    runs
}

/// Per-agent integrals over the owned runs of `runs`, and the uncovered mass (m^2 times Psi
/// units): Psi dA over the cells of unowned runs that `blocked` does not flag. `psi` holds
/// the samples `sums` was built from; `bound` sets the emptiness threshold exactly as in
/// [`super::cpu::integrate`].
pub fn integrate(
    frame: &Frame,
    sums: &RowSums,
    psi: &[f64],
    blocked: Option<&[bool]>,
    runs: &Runs,
    positions: &[DVec2],
    bound: f64,
) -> (Vec<AgentCell>, f64) {
    let grid = grid_positions(frame, positions);
    let d = frame.cell_size();
    let n = positions.len();
    let w = runs.width as usize;
    let h = runs.height();
    // Accumulator `n` collects the uncovered Psi (unscaled) in its mass.
    let mut acc = banded(h, n + 1, runs.start.len(), |j, acc| {
        sums.prefetch_runs(runs, j + SUMS_AHEAD);
        for (a, e, k) in runs.row(j) {
            if (k as usize) < n {
                add_run(acc, j, a, e, k, sums.span(j, a, e), &grid, d);
                continue;
            }
            let cells = j * w + a as usize..j * w + e as usize;
            let free = |c: &usize| !blocked.is_some_and(|b| b[*c]);
            acc[n].mass += cells.filter(free).map(|c| psi[c]).sum::<f64>();
        }
    });
    let uncovered = acc.pop().map_or(0.0, |u| u.mass) * frame.cell_area();
    (finish(frame, acc, positions, bound, sums.scale), uncovered)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labels::NO_LABEL;

    /// Runs of a grid with unowned cells and one-cell runs turn back into the same grid,
    /// and so do long runs (skipped by whole blocks), on rows narrower and wider than a
    /// block, runs ending at a block's edge and just past it.
    #[test]
    fn runs_of_round_trips_long_runs() {
        let mut state = 0x1234_5678u32;
        for w in [1usize, 5, SKIP - 1, SKIP, SKIP + 1, 3 * SKIP, 100] {
            let h = 40;
            let mut labels = Vec::with_capacity(w * h);
            let mut owner = 0;
            for c in 0..w * h {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                // Runs of random length up to 3 blocks, some exactly a block long.
                let (long, edge) = ((2 * SKIP) as u32, c % SKIP == 0);
                if c % w == 0 || state.is_multiple_of(long) || edge && state.is_multiple_of(3) {
                    owner = state % 4;
                }
                labels.push(if owner == 3 { NO_LABEL } else { owner });
            }
            let runs = runs_of(&labels, w);
            assert_eq!(runs.to_labels(), labels, "w={w}");
            for j in 0..h {
                let row: Vec<_> = runs.row(j).collect();
                assert!(row.windows(2).all(|p| p[0].2 != p[1].2), "w={w} row {j}");
            }
        }
    }

    /// Runs of a grid with unowned cells and one-cell runs turn back into the same grid.
    #[test]
    fn runs_of_round_trips() {
        let (w, h) = (7usize, 70usize);
        let mut state = 0x9e37_79b9u32;
        let labels: Vec<u32> = (0..w * h)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                match state % 5 {
                    0 => NO_LABEL,
                    k => k % 3,
                }
            })
            .collect();
        let runs = runs_of(&labels, w);
        assert_eq!(runs.to_labels(), labels);
        for j in 0..h {
            let row: Vec<_> = runs.row(j).collect();
            assert!(row.windows(2).all(|p| p[0].2 != p[1].2), "row {j}");
        }
    }
}
