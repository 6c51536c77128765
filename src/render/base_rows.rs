//! The CPU renderer's base rows: each grid row's cells as a picture row shows them where no
//! shape reaches, kept from frame to frame.
//!
//! Input: an [`Encoded`] scene, the labels, the picture's column runs ([`column_runs`]) and
//! the frame's [`CellPaints`] with what changed since the previous frame ([`Changes`]).
//! Output: per grid row `cj` (and one row for [`NO_CELL`], the background) the pixels
//! [`base_row`] draws: per run of picture columns over one cell, the cell's colour, mixed
//! with white on the run's last pixel where the label to its right differs.
//!
//! Invariant: a kept row equals what [`base_row`] would draw now. A run's pixels depend
//! only on its own cell's paint and label and on the label of the next run's cell, so a
//! frame redraws only the runs whose cell or right-hand cell changed density or label
//! (in a run, a few hundred cells of tens of thousands, along the moving borders), and
//! every run when anything else may differ: another picture, grid, world or colour table,
//! another pixel format, or paint changes this cache did not see (it must see every
//! update of the paint cache, `Changes::update`). Rows are kept only when the grid has no
//! more rows than the picture (then they take at most a picture's memory); else
//! [`BaseRows::update`] declines and the renderer draws base rows per band as before.

use super::cpu::Threads;
use super::encode::{Encoded, Params, NO_CELL};
use super::paint::{mix, quantise, CellPaint, CellPaints, Changes};
use rayon::prelude::*;

/// Runs `(ci, x0, x1)`: picture columns `x0..x1` over grid column `ci` (or [`NO_CELL`]).
pub(super) type Runs = [(u32, usize, usize)];

/// The runs `(ci, x0, x1)` of picture columns `x0..x1` over one grid column `ci` (or
/// [`NO_CELL`]), left to right.
pub(super) fn column_runs(columns: &[u32]) -> Vec<(u32, usize, usize)> {
    let mut runs: Vec<(u32, usize, usize)> = Vec::new();
    for (x, &ci) in columns.iter().enumerate() {
        match runs.last_mut() {
            Some(run) if run.0 == ci => run.2 = x + 1,
            _ => runs.push((ci, x, x + 1)),
        }
    }
    runs
}

/// No run: a grid column no picture column lies over ([`runs_by_column`]).
pub(super) const NO_RUN: u32 = u32::MAX;

/// For each grid column (of `grid_w`) the index of its run in `runs`, or [`NO_RUN`]; `None`
/// when a column has more than one run or lies outside the grid (then the renderer's
/// `border_below` tests every run).
pub(super) fn runs_by_column(runs: &Runs, grid_w: u32) -> Option<Vec<u32>> {
    let mut of = vec![NO_RUN; grid_w as usize];
    for (k, &(ci, _, _)) in runs.iter().enumerate() {
        if ci == NO_CELL {
            continue;
        }
        let slot = of.get_mut(ci as usize)?;
        if *slot != NO_RUN {
            return None;
        }
        *slot = k as u32;
    }
    Some(of)
}

/// Writes pixel `x` of `row` as one 4-byte store: for RGB the store also writes the next
/// pixel's first byte, so the caller must write pixel `x + 1` after it (as [`base_row`],
/// left to right, does); the row's last pixel is written alone.
#[inline(always)]
fn put<const C: usize>(row: &mut [u8], x: usize, rgba: [u8; 4]) {
    match row.get_mut(x * C..x * C + 4) {
        Some(word) => word.copy_from_slice(&rgba),
        None => row[x * C..x * C + C].copy_from_slice(&rgba[..C]),
    }
}

/// A cell's colour mixed with a border's white, quantised.
pub(super) fn bordered(enc: &Encoded, cell: &CellPaint) -> [u8; 4] {
    quantise(mix(cell.colour, [1.0; 3], enc.params.border_alpha))
}

/// Draws run `k` of the row over grid row `cj` into `row` (see [`base_row`]). With
/// `alone` its last pixel is written with exactly `C` bytes, so the next run's pixels are
/// left as they are; else the caller draws the next run after it.
#[inline(always)]
fn draw_run<const C: usize>(
    enc: &Encoded,
    labels: &[u32],
    (ci, x0, x1): (u32, usize, usize),
    cj: u32,
    cells: &CellPaints,
    row: &mut [u8],
    alone: bool,
) {
    let p = &enc.params;
    let cell = cells.get(ci, cj);
    let right = ci != NO_CELL && cj != NO_CELL && x1 < p.width as usize && {
        let ci2 = enc.pixel_cells[x1];
        let row_start = (cj * p.grid_w) as usize;
        ci2 != NO_CELL && labels[row_start + ci2 as usize] != labels[row_start + ci as usize]
    };
    for x in x0..x1 - 1 {
        put::<C>(row, x, cell.rgba);
    }
    let last = if right {
        bordered(enc, &cell)
    } else {
        cell.rgba
    };
    match alone {
        true => row[(x1 - 1) * C..x1 * C].copy_from_slice(&last[..C]),
        false => put::<C>(row, x1 - 1, last),
    }
}

/// A row's pixels over grid row `cj` as the shader draws them where no shape reaches and
/// the next row lies in the same grid row: per run of columns over one cell, the cell's
/// colour, mixed with white on the run's last pixel where the label to its right differs
/// (within a run the right neighbour is the same cell). The renderer adds the borders
/// below and the shapes.
pub(super) fn base_row<const C: usize>(
    enc: &Encoded,
    labels: &[u32],
    runs: &Runs,
    cj: u32,
    cells: &CellPaints,
    row: &mut [u8],
) {
    for &run in runs {
        draw_run::<C>(enc, labels, run, cj, cells, row, false);
    }
}

/// The base rows of every grid row, kept between frames; see the module docs.
#[derive(Debug, Default)]
pub(super) struct BaseRows {
    /// Bytes per pixel of the kept rows.
    channels: usize,
    /// The parameters and pixel-to-cell map the rows were drawn for.
    params: Option<Params>,
    pixel_cells: Vec<u32>,
    /// The paint cache update the rows are in step with.
    update: Option<u64>,
    /// Grid row `cj` at `cj * width * C`, then the background row.
    rows: Vec<u8>,
}

impl BaseRows {
    /// Brings every row up to date with this frame, in parallel with [`Threads::Pool`];
    /// false (nothing kept) when the rows are not kept for this picture (no paint table,
    /// or more grid rows than picture rows).
    pub fn update<const C: usize>(
        &mut self,
        enc: &Encoded,
        labels: &[u32],
        runs: &Runs,
        cells: &CellPaints,
        threads: Threads,
    ) -> bool {
        let p = &enc.params;
        let Some(Changes {
            update,
            cells: changed,
        }) = cells.changes()
        else {
            self.update = None;
            return false;
        };
        if p.grid_h > p.height {
            self.update = None;
            return false;
        }
        let (row_len, gw, gh) = (p.width as usize * C, p.grid_w as usize, p.grid_h as usize);
        let changed = changed.filter(|_| {
            self.channels == C
                && self.params == Some(*p)
                && self.pixel_cells == enc.pixel_cells
                && self.update.map(|u| u + 1) == Some(update)
        });
        if changed.is_none() {
            self.channels = C;
            self.params = Some(*p);
            self.pixel_cells.clone_from(&enc.pixel_cells);
            self.rows.clear();
            self.rows.resize((gh + 1) * row_len, 0);
        }
        self.update = Some(update);
        let redraw = |(j, row): (usize, &mut [u8])| {
            let cj = if j == gh { NO_CELL } else { j as u32 };
            match changed {
                None => base_row::<C>(enc, labels, runs, cj, cells, row),
                // The background row depends on nothing that changes.
                Some(_) if cj == NO_CELL => {}
                Some(changed) => {
                    let changed = &changed[j * gw..(j + 1) * gw];
                    // Most rows have no changed cell: one scan of the flags, not one test
                    // per run.
                    if !changed.contains(&true) {
                        return;
                    }
                    let moved = |ci: u32| ci != NO_CELL && changed[ci as usize];
                    for (k, &run) in runs.iter().enumerate() {
                        let next = runs.get(k + 1).is_some_and(|r| moved(r.0));
                        if moved(run.0) || next {
                            draw_run::<C>(enc, labels, run, cj, cells, row, true);
                        }
                    }
                }
            }
        };
        if threads.pool() {
            let per_thread = (gh + 1).div_ceil(rayon::current_num_threads()).max(1);
            self.rows
                .par_chunks_mut(row_len)
                .enumerate()
                .with_min_len(per_thread)
                .for_each(redraw);
        } else {
            self.rows.chunks_mut(row_len).enumerate().for_each(redraw);
        }
        true
    }

    /// The kept row over grid row `cj` (or the background's, [`NO_CELL`]), after an
    /// [`BaseRows::update`] that returned true.
    pub fn row(&self, cj: u32, row_len: usize) -> &[u8] {
        let j = match cj {
            NO_CELL => self.rows.len() / row_len - 1,
            cj => cj as usize,
        };
        &self.rows[j * row_len..(j + 1) * row_len]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_by_column_maps_each_column_to_its_one_run() {
        // Letterboxed: background, columns 0 and 1 two pixels each, column 3 (2 has none).
        let runs = column_runs(&[NO_CELL, 0, 0, 1, 1, 3, NO_CELL]);
        assert_eq!(runs_by_column(&runs, 4), Some(vec![1, 2, NO_RUN, 3]));
        // A column with two runs, or one outside the grid: no map.
        assert_eq!(runs_by_column(&column_runs(&[0, 1, 0]), 2), None);
        assert_eq!(runs_by_column(&column_runs(&[0, 5]), 2), None);
    }
}
