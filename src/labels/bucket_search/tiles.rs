//! Exact labels of a spread swarm, tile by tile, in a spatial order of the agents.
//!
//! Inputs: the frame and agent positions (finite, spread over the grid: see
//! [`SpatialOrder::new`]). Output, per cell: the *sorted index* of its nearest agent (its
//! place in the spatial order; [`SpatialOrder::input_index`] maps it back) and the squared
//! distance, handed to a visitor tile by tile, and optionally written to a label grid.
//!
//! The agents are counting-sorted once per step into square buckets of `B x B` cells aligned
//! with the grid (`B` chosen for about 1.5 agents per bucket), so that a bucket's agents are
//! one contiguous slice and a row of buckets one contiguous range of sorted indices. Agents
//! outside the world fall into the edge buckets, each of which reaches to infinity outward.
//! A tile (one bucket's cells) takes as candidates the agents of the 3x3 buckets around it
//! and picks each cell's nearest among them (in blocks of cells, [`blocks`]). That answer is certain when it is nearer than
//! the border of the 3x3 block (every agent outside the block lies beyond it); otherwise rings
//! of buckets farther out are searched, and past a small budget (and for every cell of a block
//! crowded with agents) the exact k-d tree decides.
//!
//! Invariants: distances are `(c - p).length_squared()` in f64 metres with `c` exactly
//! [`Frame::cell_centre`], ties go to the lower input index, so the labels equal a brute-force
//! scan's bit for bit. The border test keeps a slack far above the rounding of the
//! bucket assignment.

use super::counting_sort::counting_sort;
use super::kdtree::KdTree;
use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::OnceLock;

mod blocks;

/// Average agents per bucket the bucket side aims at: fewer leave more cells uncertain after
/// their block, more give each cell more candidates (1.5 to 3 measured alike at 1024^2 x
/// 10^5 and 10^6).
const AGENTS_PER_BUCKET: f64 = 2.5;

/// A 3x3 block with more agents than this sends its cells to the tree.
const CROWDED: usize = 64;

/// Rings of buckets (beyond the block) and agents the fallback search may examine before it
/// hands a cell to the tree.
const RING_SEARCH_RINGS: usize = 4;
const RING_SEARCH_AGENTS: usize = 256;

/// Agents per parallel piece of the bucket-key pass.
const KEY_CHUNK: usize = 1 << 14;

/// Largest tile side (cells): beyond it the per-tile scratch would outgrow L1.
const MAX_SIDE: usize = 32;

/// The agents in bucket order, with the grid geometry the tiles need.
pub struct SpatialOrder<'a> {
    positions: &'a [DVec2],
    /// Cells per bucket side.
    side: usize,
    nbx: usize,
    nby: usize,
    /// Sorted indices of bucket `b`'s agents: `start[b]..start[b + 1]`.
    start: Vec<u32>,
    /// Positions and input indices in sorted order.
    xs: Vec<f64>,
    ys: Vec<f64>,
    index: Vec<u32>,
    /// Cell centres (exactly those of [`Frame::cell_centre`]) and bucket borders (m).
    cx: Vec<f64>,
    cy: Vec<f64>,
    border_x: Vec<f64>,
    border_y: Vec<f64>,
    /// Subtracted from every border distance: covers the rounding of the bucket assignment.
    slack: f64,
    /// The exact tree (input indices) and the sorted index of each input index, built when a
    /// cell first needs them.
    tree: OnceLock<(KdTree, Vec<u32>)>,
    /// Each agent's bucket, in input order (kept only for [`SpatialOrder::into_buffers`]).
    keys: Vec<u32>,
}

/// The per-agent buffers of a [`SpatialOrder`], kept between steps.
#[derive(Debug, Default)]
pub struct OrderBuffers {
    keys: Vec<u32>,
    start: Vec<u32>,
    xs: Vec<f64>,
    ys: Vec<f64>,
    index: Vec<u32>,
}

impl<'a> SpatialOrder<'a> {
    /// Sorts `positions` into buckets, or `None` when they are not spread (more than twice the
    /// empty buckets a uniform swarm leaves, plus a tenth: a cluster, a line, a point) or
    /// outnumber the cells several times, where the adaptive bucket grid of
    /// [`super::Locator`] serves better.
    pub fn new(frame: &Frame, positions: &'a [DVec2]) -> Option<SpatialOrder<'a>> {
        Self::new_in(frame, positions, &mut OrderBuffers::default())
    }

    /// [`SpatialOrder::new`] in `buffers` (taken, and left there again when the swarm is
    /// not spread; [`SpatialOrder::into_buffers`] gives them back after the step), so that a
    /// step reuses the last step's memory instead of allocating and page-faulting 20 bytes
    /// per agent afresh.
    pub fn new_in(
        frame: &Frame,
        positions: &'a [DVec2],
        buffers: &mut OrderBuffers,
    ) -> Option<SpatialOrder<'a>> {
        let (w, h) = (frame.grid.width as usize, frame.grid.height as usize);
        let per_cell = positions.len() as f64 / (w * h) as f64;
        let side = ((AGENTS_PER_BUCKET / per_cell).sqrt().round() as usize).clamp(1, MAX_SIDE);
        // A tile's blocks are four columns wide ([`blocks`]): a fifth column costs a padded
        // block of its own, so five-cell sides become four (about 1.6 agents per bucket
        // instead of 2.5; measured at 1024^2 x 10^5, session 7: a fifth less CPU time a step).
        let side = if side == 5 { 4 } else { side };
        // Many agents per cell: even one-cell buckets would make crowded blocks (every cell
        // to the tree), where the adaptive grid's finer buckets serve better.
        if 9.0 * per_cell * (side * side) as f64 > 0.75 * CROWDED as f64 {
            return None;
        }
        Self::with_side(frame, positions, side, true, buffers)
    }

    /// [`SpatialOrder::new`] with a given bucket side; `check_spread` off accepts any swarm
    /// (the labels are exact for all; only the speed needs a spread one).
    pub(crate) fn with_side(
        frame: &Frame,
        positions: &'a [DVec2],
        side: usize,
        check_spread: bool,
        spare: &mut OrderBuffers,
    ) -> Option<SpatialOrder<'a>> {
        let (w, h) = (frame.grid.width as usize, frame.grid.height as usize);
        let side = side.clamp(1, MAX_SIDE);
        let (nbx, nby) = (w.div_ceil(side), h.div_ceil(side));
        let d = frame.cell_size();
        let (x0, y0) = (frame.world.x0, frame.world.y0);
        let bucket = |p: &DVec2| {
            let bx = (((p.x - x0) / d.x / side as f64).max(0.0) as usize).min(nbx - 1);
            let by = (((p.y - y0) / d.y / side as f64).max(0.0) as usize).min(nby - 1);
            (by * nbx + bx) as u32
        };
        let n = positions.len();
        let mut buffers = std::mem::take(spare);
        // Bucket keys and the largest coordinate in one parallel pass.
        for v in [&mut buffers.keys, &mut buffers.index] {
            crate::huge_pages::reserve(v, n);
        }
        buffers.keys.resize(n, 0);
        let chunk = |(keys, points): (&mut [u32], &[DVec2])| {
            let mut largest = 0.0f64;
            for (key, p) in keys.iter_mut().zip(points) {
                *key = bucket(p);
                largest = largest.max(p.x.abs()).max(p.y.abs());
            }
            largest
        };
        let pieces = buffers
            .keys
            .chunks_mut(KEY_CHUNK)
            .zip(positions.chunks(KEY_CHUNK));
        let largest = if n < crate::parallel::SMALL_WORK {
            pieces.map(chunk).fold(0.0, f64::max)
        } else {
            let pieces = buffers.keys.par_chunks_mut(KEY_CHUNK);
            pieces
                .zip(positions.par_chunks(KEY_CHUNK))
                .map(chunk)
                .reduce(|| 0.0, f64::max)
        };
        let largest = [
            frame.world.x0,
            frame.world.x1,
            frame.world.y0,
            frame.world.y1,
        ]
        .iter()
        .fold(largest, |m, v| m.max(v.abs()));
        let OrderBuffers {
            keys,
            start,
            xs,
            ys,
            index,
        } = &mut buffers;
        counting_sort(&[keys], nbx * nby, |&k| k, |k, _| k as u32, start, index);
        if check_spread {
            let empty = start.windows(2).filter(|s| s[0] == s[1]).count() as f64;
            let buckets = (nbx * nby) as f64;
            let expected = (-(n as f64) / buckets).exp();
            if empty > (2.0 * expected + 0.1) * buckets {
                *spare = buffers;
                return None;
            }
        }
        // Positions in sorted order (structure of arrays for the tile kernel).
        crate::huge_pages::reserve(xs, n);
        crate::huge_pages::reserve(ys, n);
        xs.resize(n, 0.0);
        ys.resize(n, 0.0);
        let gather = |((x, y), &k): ((&mut f64, &mut f64), &u32)| {
            (*x, *y) = (positions[k as usize].x, positions[k as usize].y);
        };
        if n < crate::parallel::SMALL_WORK {
            xs.iter_mut()
                .zip(ys.iter_mut())
                .zip(index.iter())
                .for_each(gather);
        } else {
            xs.par_iter_mut()
                .zip(ys.par_iter_mut())
                .zip(index.par_iter())
                .for_each(gather);
        }
        Some(SpatialOrder {
            positions,
            side,
            nbx,
            nby,
            start: buffers.start,
            xs: buffers.xs,
            ys: buffers.ys,
            index: buffers.index,
            cx: (0..w as u32).map(|i| frame.cell_centre(i, 0).x).collect(),
            cy: (0..h as u32).map(|j| frame.cell_centre(0, j).y).collect(),
            border_x: (0..=nbx).map(|b| x0 + (b * side) as f64 * d.x).collect(),
            border_y: (0..=nby).map(|b| y0 + (b * side) as f64 * d.y).collect(),
            slack: 1e-9 * side as f64 * d.x.max(d.y) + 1e-13 * largest,
            tree: OnceLock::new(),
            keys: buffers.keys,
        })
    }

    /// The buffers of this order, for the next [`SpatialOrder::new_in`].
    pub fn into_buffers(self) -> OrderBuffers {
        OrderBuffers {
            keys: self.keys,
            start: self.start,
            xs: self.xs,
            ys: self.ys,
            index: self.index,
        }
    }

    /// Number of bucket rows; row `r` holds the cell rows [`SpatialOrder::cell_rows`]`(r)`.
    pub fn bucket_rows(&self) -> usize {
        self.nby
    }

    /// The cell rows of bucket rows `rows`.
    pub fn cell_rows(&self, rows: Range<usize>) -> Range<usize> {
        let h = self.cy.len();
        (rows.start * self.side).min(h)..(rows.end * self.side).min(h)
    }

    /// The sorted indices of the agents in bucket rows `rows`.
    pub fn sorted_range(&self, rows: Range<usize>) -> Range<usize> {
        self.start[rows.start * self.nbx] as usize..self.start[rows.end * self.nbx] as usize
    }

    /// The input index of the agent at sorted index `s`.
    #[inline(always)]
    pub fn input_index(&self, s: u32) -> u32 {
        self.index[s as usize]
    }

    /// The position of the agent at sorted index `s` (the same bits as its input position).
    #[inline(always)]
    pub fn sorted_position(&self, s: usize) -> DVec2 {
        DVec2::new(self.xs[s], self.ys[s])
    }

    /// The positions in input order (those the order was made from).
    pub fn positions(&self) -> &'a [DVec2] {
        self.positions
    }

    /// Input indices in sorted order.
    pub fn input_indices(&self) -> &[u32] {
        &self.index
    }

    /// Labels the cells of bucket rows `rows`: `visit(i0, j, row)` for every row of every
    /// tile (tile by tile, each tile row by row), `row[t]` being cell `(i0 + t, j)`'s squared
    /// distance and nearest agent's sorted index; `labels` (the rows' cells, row-major, or
    /// empty) receives the sorted indices. A tile row at a time, so that the visitor can sum
    /// a run of cells of the same agent in registers.
    pub fn label_rows(
        &self,
        rows: Range<usize>,
        labels: &mut [u32],
        mut visit: impl FnMut(usize, usize, &[(f64, u32)]),
    ) {
        let w = self.cx.len();
        let first_row = self.cell_rows(rows.clone()).start;
        let mut tile = Tile::default();
        for by in rows {
            for bx in 0..self.nbx {
                let (ci, cj) = self.tile_cells(bx, by);
                tile.clear();
                let (spans, total) = self.block(bx, by);
                let crowded = total > CROWDED;
                let from_block = total > 0 && !crowded;
                if from_block {
                    self.tile_nearest(&ci, &cj, &spans, &mut tile);
                } else {
                    // Crowded or empty block: cell by cell, each from the previous answer.
                    let mut hint = None;
                    for j in cj.clone() {
                        for i in ci.clone() {
                            let q = DVec2::new(self.cx[i], self.cy[j]);
                            let b = self.slow_nearest(q, bx, by, hint, crowded);
                            hint = Some(b);
                            tile.best.push((b.0, b.2));
                        }
                    }
                }
                // The block's answers are certain where nearer than its border: first for the
                // whole tile at once (from its extreme cells), else cell by cell.
                let sure = !from_block || {
                    let far = tile.best.iter().fold(0.0f64, |m, b| m.max(b.0));
                    let corner = DVec2::new(self.cx[ci.start], self.cy[cj.start]);
                    let other = DVec2::new(self.cx[ci.end - 1], self.cy[cj.end - 1]);
                    self.certain_box(corner, other, bx, by, 1, far)
                };
                for (j, row) in cj.clone().zip(tile.best.chunks_exact_mut(ci.len())) {
                    if !sure {
                        for (i, b) in ci.clone().zip(row.iter_mut()) {
                            let q = DVec2::new(self.cx[i], self.cy[j]);
                            if !self.certain(q, bx, by, 1, b.0) {
                                let hint = (b.0, self.index[b.1 as usize], b.1);
                                let (d, _, s) = self.slow_nearest(q, bx, by, Some(hint), false);
                                *b = (d, s);
                            }
                        }
                    }
                    if !labels.is_empty() {
                        let at = (j - first_row) * w + ci.start;
                        for (l, b) in labels[at..at + ci.len()].iter_mut().zip(row.iter()) {
                            *l = b.1;
                        }
                    }
                    visit(ci.start, j, row);
                }
            }
        }
    }

    /// Columns and rows of the cells in bucket `(bx, by)`.
    fn tile_cells(&self, bx: usize, by: usize) -> (Range<usize>, Range<usize>) {
        let s = self.side;
        (
            bx * s..((bx + 1) * s).min(self.cx.len()),
            by * s..((by + 1) * s).min(self.cy.len()),
        )
    }

    /// The 3x3 block of buckets around `(bx, by)`: one span of sorted indices per bucket row
    /// (empty where the row lies outside the grid), and their total length.
    fn block(&self, bx: usize, by: usize) -> ([Range<usize>; 3], usize) {
        let (x0, x1) = (bx.saturating_sub(1), (bx + 1).min(self.nbx - 1));
        let mut spans = [0..0, 0..0, 0..0];
        for (at, y) in (by.saturating_sub(1)..=(by + 1).min(self.nby - 1)).enumerate() {
            let row = y * self.nbx;
            spans[at] = self.start[row + x0] as usize..self.start[row + x1 + 1] as usize;
        }
        let total = spans.iter().map(|r| r.len()).sum();
        (spans, total)
    }

    /// Each cell's nearest agent of the block `spans`, row-major over the tile, into
    /// `tile.best` as `(d2, sorted index)`: by the keyless kernels of [`blocks`] (a tile of
    /// more than [`GROUPED_CELLS`] cells in blocks of rows, a smaller one in groups of cells),
    /// redone by the keyed [`nearest_kernel`] only where they met a tie. Every candidate of
    /// the block is scanned: a pruning pass (tried until session 7) cost more per candidate
    /// than the block kernel's scan of it.
    fn tile_nearest(
        &self,
        ci: &Range<usize>,
        cj: &Range<usize>,
        spans: &[Range<usize>; 3],
        tile: &mut Tile,
    ) {
        let cells = ci.len() * cj.len();
        let blocks = spans.clone().map(|r| blocks::Span {
            x: &self.xs[r.clone()],
            y: &self.ys[r.clone()],
            first: r.start,
        });
        let tie = if cells > GROUPED_CELLS {
            tile.d.resize(cells, 0.0);
            tile.slot.resize(cells, 0.0);
            let (cols, rows) = (&self.cx[ci.clone()], &self.cy[cj.clone()]);
            blocks::nearest_blocks(cols, rows, &blocks, &mut tile.d, &mut tile.slot)
        } else {
            tile.set_cells(&self.cx[ci.clone()], &self.cy[cj.clone()]);
            tile.pad();
            tile.d.resize(tile.qx.len(), 0.0);
            tile.slot.resize(tile.qx.len(), 0.0);
            blocks::nearest_groups(&tile.qx, &tile.qy, &blocks, &mut tile.d, &mut tile.slot)
        };
        if tie {
            self.keyed_nearest(ci, cj, spans, tile);
        }
        for (&d, &s) in tile.d[..cells].iter().zip(&tile.slot[..cells]) {
            tile.best.push((d, s as u32));
        }
    }

    /// [`SpatialOrder::tile_nearest`]'s answers with the keyed kernel (ties to the lower
    /// input index), into `tile.d` and `tile.slot`.
    fn keyed_nearest(
        &self,
        ci: &Range<usize>,
        cj: &Range<usize>,
        spans: &[Range<usize>; 3],
        tile: &mut Tile,
    ) {
        tile.clear();
        tile.set_cells(&self.cx[ci.clone()], &self.cy[cj.clone()]);
        if tile.qx.len() <= GROUPED_CELLS {
            tile.pad();
        }
        let padded = tile.qx.len();
        tile.d.resize(padded, f64::INFINITY);
        tile.key.resize(padded, f64::INFINITY);
        tile.slot.resize(padded, 0.0);
        let Tile {
            qx,
            qy,
            d,
            key,
            slot,
            ..
        } = tile;
        for r in spans.iter().filter(|r| !r.is_empty()) {
            let (x, y, k) = (
                &self.xs[r.clone()],
                &self.ys[r.clone()],
                &self.index[r.clone()],
            );
            let first = r.start;
            crate::simd::vectorised(
                #[inline(always)]
                || nearest_kernel(qx, qy, x, y, k, |c| (first + c) as f64, d, key, slot),
            );
        }
    }

    /// [`SpatialOrder::certain`] for every point of the box with corners `lo <= hi`.
    fn certain_box(&self, lo: DVec2, hi: DVec2, bx: usize, by: usize, r: usize, d: f64) -> bool {
        let mut reach = f64::INFINITY;
        if bx > r {
            reach = reach.min(lo.x - self.border_x[bx - r]);
        }
        if bx + r + 2 <= self.nbx {
            reach = reach.min(self.border_x[bx + r + 1] - hi.x);
        }
        if by > r {
            reach = reach.min(lo.y - self.border_y[by - r]);
        }
        if by + r + 2 <= self.nby {
            reach = reach.min(self.border_y[by + r + 1] - hi.y);
        }
        if reach == f64::INFINITY {
            return true;
        }
        let reach = reach - self.slack;
        reach > 0.0 && d < reach * reach
    }

    /// Whether every agent outside the buckets within `r` of `(bx, by)` lies farther from `q`
    /// than squared distance `d` (edge buckets reach to infinity outward).
    #[inline(always)]
    fn certain(&self, q: DVec2, bx: usize, by: usize, r: usize, d: f64) -> bool {
        self.certain_box(q, q, bx, by, r, d)
    }

    /// The nearest agent to `q` (in bucket `(bx, by)`) as `(d2, input index, sorted index)`,
    /// from `hint`: rings of buckets outward while the budget lasts (unless `skip_rings`, for a
    /// crowded block), else the tree.
    fn slow_nearest(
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

/// Cells the kernel handles at once: one AVX2 vector of f64.
const LANES: usize = 4;

/// Tiles of more cells than this go to [`nearest_loop`]: measured (cpu-clock samples, one
/// run) at 28 and 36 cells (1024^2 x 10^5, 4096^2 x 10^6) it took 8 and 12% fewer than the
/// groups, whose one dependent compare-and-blend chain per group overlaps less; at 4 cells
/// (1024^2 x 10^6) the groups took half the kernel's time.
const GROUPED_CELLS: usize = 8;

/// Each cell's nearest candidate over the tile's cell centres `qx`, `qy`: its squared
/// distance `d`, input index `key` and `slot(c)` (its sorted index), updated from candidates
/// `cx`, `cy`, `ck`. Nearer, or as near with a lower index, replaces the best, so the result
/// does not depend on the candidates' order (indices below 2^32 are exact in f64).
///
/// A tile of up to
/// [`GROUPED_CELLS`] cells (four at a million agents on 1024^2; padded to a multiple of
/// [`LANES`], [`Tile::pad`]) goes in groups of [`LANES`],
/// each group against every candidate with its bests held in registers ([`group_avx2`] where
/// the CPU has AVX2, else [`group_portable`]), where the loop over a run-time count of cells
/// ([`nearest_loop`], kept for larger tiles) ran masked loads and stores of all three bests
/// per candidate.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn nearest_kernel(
    qx: &[f64],
    qy: &[f64],
    cx: &[f64],
    cy: &[f64],
    ck: &[u32],
    slot_of: impl Fn(usize) -> f64,
    d: &mut [f64],
    key: &mut [f64],
    slot: &mut [f64],
) {
    let n = qx.len();
    let (qy, d, key, slot) = (&qy[..n], &mut d[..n], &mut key[..n], &mut slot[..n]);
    if n > GROUPED_CELLS {
        return nearest_loop(qx, qy, cx, cy, ck, slot_of, d, key, slot);
    }
    debug_assert!(n.is_multiple_of(LANES));
    let candidates = Candidate { cx, cy, ck };
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        unsafe { each_group_avx2(qx, qy, d, key, slot, &candidates, &slot_of) };
        return;
    }
    each_group(qx, qy, d, key, slot, |g| {
        group_portable(g, &candidates, &slot_of)
    });
}

/// [`nearest_kernel`] for tiles of many cells: every candidate against the cells in one loop
/// that the compiler vectorises (and unrolls, so that several vectors' compare-and-blend
/// chains overlap), the bests in memory.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn nearest_loop(
    qx: &[f64],
    qy: &[f64],
    cx: &[f64],
    cy: &[f64],
    ck: &[u32],
    slot_of: impl Fn(usize) -> f64,
    d: &mut [f64],
    key: &mut [f64],
    slot: &mut [f64],
) {
    let n = qx.len();
    let (qy, d, key, slot) = (&qy[..n], &mut d[..n], &mut key[..n], &mut slot[..n]);
    for (c, ((&x, &y), &k)) in cx.iter().zip(cy).zip(ck).enumerate() {
        let (k, id) = (k as f64, slot_of(c));
        for t in 0..n {
            let (ex, ey) = (qx[t] - x, qy[t] - y);
            let e = ex * ex + ey * ey;
            let better = e < d[t] || (e == d[t] && k < key[t]);
            d[t] = if better { e } else { d[t] };
            key[t] = if better { k } else { key[t] };
            slot[t] = if better { id } else { slot[t] };
        }
    }
}

/// Runs `update` on each [`Group`] of the cells, storing its bests back.
#[inline(always)]
fn each_group(
    qx: &[f64],
    qy: &[f64],
    d: &mut [f64],
    key: &mut [f64],
    slot: &mut [f64],
    mut update: impl FnMut(&mut Group),
) {
    let lanes = |v: &[f64], g: usize| -> [f64; LANES] { v[g..g + LANES].try_into().unwrap() };
    for g in (0..qx.len()).step_by(LANES) {
        let mut group = Group {
            x: lanes(qx, g),
            y: lanes(qy, g),
            d: lanes(d, g),
            key: lanes(key, g),
            slot: lanes(slot, g),
        };
        update(&mut group);
        d[g..g + LANES].copy_from_slice(&group.d);
        key[g..g + LANES].copy_from_slice(&group.key);
        slot[g..g + LANES].copy_from_slice(&group.slot);
    }
}

/// [`each_group`] with [`group_avx2`], the whole loop compiled for AVX2 (one feature check
/// per tile, not per group).
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn each_group_avx2(
    qx: &[f64],
    qy: &[f64],
    d: &mut [f64],
    key: &mut [f64],
    slot: &mut [f64],
    candidates: &Candidate<'_>,
    slot_of: &impl Fn(usize) -> f64,
) {
    // SAFETY: this function's callers guarantee AVX2.
    each_group(qx, qy, d, key, slot, |g| unsafe {
        group_avx2(g, candidates, slot_of)
    });
}

/// [`LANES`] cells' centres and running bests (see [`nearest_kernel`]).
struct Group {
    x: [f64; LANES],
    y: [f64; LANES],
    d: [f64; LANES],
    key: [f64; LANES],
    slot: [f64; LANES],
}

/// The candidates of [`nearest_kernel`]: positions and input indices.
struct Candidate<'c> {
    cx: &'c [f64],
    cy: &'c [f64],
    ck: &'c [u32],
}

/// [`nearest_kernel`]'s update of one group, lane by lane.
#[inline(always)]
fn group_portable(g: &mut Group, c: &Candidate<'_>, slot_of: &impl Fn(usize) -> f64) {
    for (at, ((&x, &y), &k)) in c.cx.iter().zip(c.cy).zip(c.ck).enumerate() {
        let (k, id) = (k as f64, slot_of(at));
        for t in 0..LANES {
            let (ex, ey) = (g.x[t] - x, g.y[t] - y);
            let e = ex * ex + ey * ey;
            let better = e < g.d[t] || (e == g.d[t] && k < g.key[t]);
            g.d[t] = if better { e } else { g.d[t] };
            g.key[t] = if better { k } else { g.key[t] };
            g.slot[t] = if better { id } else { g.slot[t] };
        }
    }
}

/// [`group_portable`] in AVX2 vectors: the same subtractions, products and sum (no fused
/// multiply-add) and the same comparisons, so the same bits.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn group_avx2(g: &mut Group, c: &Candidate<'_>, slot_of: &impl Fn(usize) -> f64) {
    use std::arch::x86_64::*;
    // SAFETY (every intrinsic below): AVX2 is enabled, and the loads and stores go through
    // arrays of exactly four f64.
    let (gx, gy) = (_mm256_loadu_pd(g.x.as_ptr()), _mm256_loadu_pd(g.y.as_ptr()));
    let mut d = _mm256_loadu_pd(g.d.as_ptr());
    let mut key = _mm256_loadu_pd(g.key.as_ptr());
    let mut slot = _mm256_loadu_pd(g.slot.as_ptr());
    for (at, ((&x, &y), &k)) in c.cx.iter().zip(c.cy).zip(c.ck).enumerate() {
        let k = _mm256_set1_pd(k as f64);
        let ex = _mm256_sub_pd(gx, _mm256_set1_pd(x));
        let ey = _mm256_sub_pd(gy, _mm256_set1_pd(y));
        let e = _mm256_add_pd(_mm256_mul_pd(ex, ex), _mm256_mul_pd(ey, ey));
        let nearer = _mm256_cmp_pd::<_CMP_LT_OQ>(e, d);
        let tie = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_EQ_OQ>(e, d),
            _mm256_cmp_pd::<_CMP_LT_OQ>(k, key),
        );
        let better = _mm256_or_pd(nearer, tie);
        d = _mm256_blendv_pd(d, e, better);
        key = _mm256_blendv_pd(key, k, better);
        slot = _mm256_blendv_pd(slot, _mm256_set1_pd(slot_of(at)), better);
    }
    _mm256_storeu_pd(g.d.as_mut_ptr(), d);
    _mm256_storeu_pd(g.key.as_mut_ptr(), key);
    _mm256_storeu_pd(g.slot.as_mut_ptr(), slot);
}

/// One tile's scratch: cell centres, the kernel's running bests, the answers.
#[derive(Default)]
struct Tile {
    qx: Vec<f64>,
    qy: Vec<f64>,
    d: Vec<f64>,
    key: Vec<f64>,
    slot: Vec<f64>,
    /// `(d2, sorted index)` per cell, row-major over the tile.
    best: Vec<(f64, u32)>,
}

impl Tile {
    /// Repeats the last cell centre up to a multiple of [`LANES`] cells (their answers are
    /// computed and dropped), for [`nearest_kernel`].
    fn pad(&mut self) {
        let (Some(&x), Some(&y)) = (self.qx.last(), self.qy.last()) else {
            return;
        };
        let padded = self.qx.len().next_multiple_of(LANES);
        self.qx.resize(padded, x);
        self.qy.resize(padded, y);
    }

    /// The centres of the cells of columns `cols` by rows `rows`, row-major.
    fn set_cells(&mut self, cols: &[f64], rows: &[f64]) {
        for &y in rows {
            for &x in cols {
                self.qx.push(x);
                self.qy.push(y);
            }
        }
    }

    fn clear(&mut self) {
        self.qx.clear();
        self.qy.clear();
        self.d.clear();
        self.key.clear();
        self.slot.clear();
        self.best.clear();
    }
}

#[cfg(test)]
mod tests;
