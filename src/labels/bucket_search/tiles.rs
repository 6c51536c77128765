//! Exact labels of a spread swarm, tile by tile, in a spatial order of the agents.
//!
//! Inputs: the frame and agent positions (finite, spread over the grid: see
//! [`SpatialOrder::new`]). Output, per cell: the *sorted index* of its nearest agent (its
//! place in the spatial order; [`SpatialOrder::input_index`] maps it back) and the squared
//! distance, handed to a visitor tile by tile, and optionally written to a label grid.
//!
//! The agents are sorted once per step (stably, in two cache-sized passes: `bucket_sort.rs`)
//! into square buckets of `B x B` cells aligned with the grid (`B` chosen for about 2.5 agents per bucket, 3.5 where the f32 kernel takes 6- to 8-cell tiles, and 4 for the f32 kernel's 4 x 4 tiles at about one agent a cell), so that a bucket's agents are
//! one contiguous slice and a row of buckets one contiguous range of sorted indices. Agents
//! outside the world fall into the edge buckets, each of which reaches to infinity outward.
//! A tile (one bucket's cells) takes as candidates the agents of the 3x3 buckets around it
//! and picks each cell's nearest among them (in blocks of cells, [`blocks`]). That answer is certain when it is nearer than
//! the border of the 3x3 block (every agent outside the block lies beyond it); otherwise rings
//! of buckets farther out are searched, and past a small budget (and for every cell of a block
//! crowded with agents) the exact k-d tree decides ([`slow`]). Where the f32 kernel's narrowed windows
//! stay clear of the neighbours' far halves (4 x 4 tiles at about one agent a cell), the sort
//! also orders each bucket's agents by quarter, and the kernel scans only the block's
//! quarters that reach into the window ([`quarters`]).
//!
//! Invariants: distances are `(c - p).length_squared()` in f64 metres with `c` exactly
//! [`Frame::cell_centre`], ties go to the lower input index, so the labels equal a brute-force
//! scan's bit for bit. The border test keeps a slack far above the rounding of the
//! bucket assignment.

use super::bucket_map::BucketMap;
use super::bucket_sort::{sort_into_buckets, BucketBuffers};
use super::kdtree::KdTree;
use crate::world::Frame;
use glam::DVec2;
use std::mem::take;
use std::ops::Range;
use std::sync::OnceLock;

mod blocks;
mod keyed;
mod narrow;
mod quarters;
mod slow;
mod tile;
mod window;

use keyed::nearest_kernel;
pub use tile::TileAnswers;
use tile::{Tile, GROUPED_CELLS, LANES};
use window::Window;

/// Average agents per bucket the bucket side aims at: fewer leave more cells uncertain after
/// their block, more give each cell more candidates (1.5 to 3 measured alike at 1024^2 x
/// 10^5 and 10^6).
const AGENTS_PER_BUCKET: f64 = 2.5;

/// A 3x3 block with more agents than this sends its cells to the tree. The tree is built for
/// the whole swarm when a cell first needs it, several steps' time at 10^6 agents, so this
/// sits far above a spread swarm's blocks: at 64 (until session 12) one block in a few
/// thousand of a uniform swarm with 6 x 6 tiles at 1024^2 x 10^5 passed it by chance, and
/// with 7 x 7 tiles every step built the tree (three times the step). Scanning 120
/// candidates costs a tile far less.
const CROWDED: usize = 120;

/// Swarms whose 3x3 blocks would hold more agents than this on average are left to the
/// adaptive grid of [`super::Locator`] (many agents a cell: even one-cell buckets crowd).
const SPREAD_BLOCK_AGENTS: f64 = 48.0;

/// Average agents per bucket where the f32 kernel takes the tiles (sides 6 to 8): larger
/// tiles than [`AGENTS_PER_BUCKET`] gives fill its vectors better and share a narrowed
/// window's margin among more cells (4096^2 x 10^6, session 12: side 8 against 6, 0.85x the
/// step on one thread, 0.91x on two).
const F32_AGENTS_PER_BUCKET: f64 = 3.5;

/// 4 x 4 tiles take the f32 kernel where their blocks average more agents than this (the
/// side-2 swarms [`SpatialOrder::new`] gives side 4 have at least 58); sparser ones keep the
/// f64 kernels, which scan a block of ~14 agents faster (1024^2 x 10^5, session 11).
const F32_BLOCK_AGENTS: f64 = 48.0;

/// Largest tile side (cells): beyond it the per-tile scratch would outgrow L1.
const MAX_SIDE: usize = 32;

/// Lanes of the grouped kernel's largest tile, padded to whole groups.
const SMALL_LANES: usize = GROUPED_CELLS.next_multiple_of(LANES);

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
    /// Whether the tiles try the f32 kernel first ([`narrow`]).
    f32_tiles: bool,
    /// Where the sort split buckets in quarters ([`quarters`]), their sorted slots (empty
    /// otherwise), and each bucket column's and row's middle (m).
    quarters: Vec<u32>,
    mid_x: Vec<f64>,
    mid_y: Vec<f64>,
    /// How far past a tile's cells the f32 kernel takes candidates (m; infinite: the whole
    /// block), [`window::narrow_reach`].
    narrow_reach: f64,
    /// A 3x3 block with more agents than this is crowded ([`CROWDED`], or three times the
    /// mean block where the narrowed f32 tiles take large blocks).
    crowded: usize,
    /// The exact tree (input indices) and the sorted index of each input index, built when a
    /// cell first needs them.
    tree: OnceLock<(KdTree, Vec<u32>)>,
    /// The sort's staging buffer (its outputs moved out into the fields above), kept only
    /// for [`SpatialOrder::into_buffers`].
    staging: OrderBuffers,
}

/// The per-agent buffers of a [`SpatialOrder`], kept between steps.
#[derive(Debug, Default)]
pub struct OrderBuffers {
    sorted: BucketBuffers,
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
        // Five-cell sides suit neither kernel. The f64 blocks are four columns wide
        // ([`blocks`]): a fifth column costs a padded block of its own, so the side becomes
        // four (about 1.6 agents per bucket instead of 2.5; measured at 1024^2 x 10^5,
        // session 7: a fifth less CPU time a step). Where the f32 kernel runs (tiles of more
        // than 16 cells, [`narrow`]), sides from six to eight at [`F32_AGENTS_PER_BUCKET`]:
        // 36 cells in 8-lane vectors beat side four at 1024^2 x 10^5 (one thread, session
        // 11: 0.91x the step), and 64 beat 36 at 4096^2 x 10^6 (session 12). Session 11's
        // sides 7 and 8 at 10^5 read 1.9x and 3.3x the CPU time of 6: a chance crowded block
        // built the tree every step (see [`CROWDED`]), and at 8 the swarm left the spread
        // path (its blocks average 55 agents). The blocks stay below that limit here.
        let block_agents = |side: usize| 9.0 * per_cell * (side * side) as f64;
        // Many agents per cell: even one-cell buckets would make crowded blocks (every cell
        // to the tree), where the adaptive grid's finer buckets serve better. (The sides
        // chosen below keep their blocks within their crowded limits.)
        if block_agents(side) > SPREAD_BLOCK_AGENTS {
            return None;
        }
        let side = match side {
            5..=7 if narrow::available(positions.len()) => {
                let f32_side = (F32_AGENTS_PER_BUCKET / per_cell).sqrt().round() as usize;
                let mut side = f32_side.clamp(6, 8);
                while side > 6 && block_agents(side) > 0.9 * SPREAD_BLOCK_AGENTS {
                    side -= 1;
                }
                side
            }
            // About one agent a cell (0.4 to 1.1: 1024^2 x 10^6): 2 x 2 tiles scanned a block
            // of ~34 agents for every 4 cells, and their per-tile work matched the scan's.
            // 4 x 4 tiles in the f32 kernel scan only their narrowed window (~45 agents for
            // 16 cells) of a block of ~140 (callgrind, session 13: 0.87x the step's
            // instructions at 10^6, 0.75x at 5 x 10^5; sides 5 and 6 read 0.89x and 0.87x).
            2 if narrow::available(positions.len()) => 4,
            5 => 4,
            _ => side,
        };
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
        // Buckets per metre: a product, not two quotients, per coordinate (the divisions were
        // most of the key pass, session 7). Its rounding, a few ulps of the coordinate, lies
        // far within `slack`.
        let (per_x, per_y) = (1.0 / (d.x * side as f64), 1.0 / (d.y * side as f64));
        let n = positions.len();
        // The f32 kernel takes tiles of more than FEWEST_CELLS cells, and 4 x 4 ones whose
        // blocks are large (where its narrowed window drops most candidates).
        let mean_block = 9.0 * (side * side) as f64 * n as f64 / (w * h) as f64;
        let f32_tiles = narrow::available(n)
            && (side * side > narrow::FEWEST_CELLS
                || (side * side == narrow::FEWEST_CELLS && mean_block > F32_BLOCK_AGENTS));
        let narrow_reach = if f32_tiles {
            let area = (frame.world.x1 - x0) * (frame.world.y1 - y0);
            window::narrow_reach(n, area, side, d.x.min(d.y))
        } else {
            f64::INFINITY
        };
        let map = BucketMap {
            origin: DVec2::new(x0, y0),
            per: DVec2::new(per_x, per_y),
            last: DVec2::new((nbx - 1) as f64, (nby - 1) as f64),
            quarters: quarters::worth_it(narrow_reach, side, d.x.min(d.y)),
        };
        let mut buffers = std::mem::take(spare);
        let largest = sort_into_buckets(positions, nbx, nby, &map, &mut buffers.sorted);
        let largest = [
            frame.world.x0,
            frame.world.x1,
            frame.world.y0,
            frame.world.y1,
        ]
        .iter()
        .fold(largest, |m, v| m.max(v.abs()));
        if check_spread {
            let start = &buffers.sorted.start;
            let empty = start.windows(2).filter(|s| s[0] == s[1]).count() as f64;
            let buckets = (nbx * nby) as f64;
            let expected = (-(n as f64) / buckets).exp();
            if empty > (2.0 * expected + 0.1) * buckets {
                *spare = buffers;
                return None;
            }
        }
        let BucketBuffers {
            start,
            xs,
            ys,
            index,
            quarters,
            ..
        } = &mut buffers.sorted;
        let (start, xs, ys, index) = (take(start), take(xs), take(ys), take(index));
        let quarters = take(quarters);
        let middle = |o: f64, b: usize, d: f64| o + (b as f64 + 0.5) * (side as f64 * d);
        Some(SpatialOrder {
            positions,
            side,
            nbx,
            nby,
            start,
            xs,
            ys,
            index,
            cx: (0..w as u32).map(|i| frame.cell_centre(i, 0).x).collect(),
            cy: (0..h as u32).map(|j| frame.cell_centre(0, j).y).collect(),
            border_x: (0..=nbx).map(|b| x0 + (b * side) as f64 * d.x).collect(),
            border_y: (0..=nby).map(|b| y0 + (b * side) as f64 * d.y).collect(),
            slack: 1e-9 * side as f64 * d.x.max(d.y) + 1e-13 * largest,
            f32_tiles,
            mid_x: if quarters.is_empty() {
                Vec::new()
            } else {
                (0..nbx).map(|b| middle(x0, b, d.x)).collect()
            },
            mid_y: if quarters.is_empty() {
                Vec::new()
            } else {
                (0..nby).map(|b| middle(y0, b, d.y)).collect()
            },
            quarters,
            narrow_reach,
            crowded: if f32_tiles {
                CROWDED.max((3.0 * mean_block) as usize)
            } else {
                CROWDED
            },
            tree: OnceLock::new(),
            staging: buffers,
        })
    }

    /// The buffers of this order, for the next [`SpatialOrder::new_in`].
    pub fn into_buffers(self) -> OrderBuffers {
        let mut buffers = self.staging;
        buffers.sorted.start = self.start;
        buffers.sorted.quarters = self.quarters;
        buffers.sorted.xs = self.xs;
        buffers.sorted.ys = self.ys;
        buffers.sorted.index = self.index;
        buffers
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

    /// Labels the cells of bucket rows `rows`: `visit(tile)` for every tile, with its cells'
    /// squared distances and nearest agents' sorted indices ([`TileAnswers`]); `labels` (the
    /// rows' cells, row-major, or empty) receives the sorted indices. A whole tile at a time,
    /// so that the visitor can sum each of the tile's few agents over all its cells at once.
    ///
    /// Without `distances` a tile's `d` may hold upper bounds of the squared distances
    /// instead (within a relative 1e-6 and `2^-21` times the tile's squared half-diagonal),
    /// which spares the f32 kernel its f64 recomputation when no cost is summed.
    pub fn label_rows(
        &self,
        rows: Range<usize>,
        labels: &mut [u32],
        distances: bool,
        mut visit: impl FnMut(&TileAnswers<'_>),
    ) {
        let w = self.cx.len();
        let first_row = self.cell_rows(rows.clone()).start;
        let mut tile = Tile::default();
        for by in rows {
            for bx in 0..self.nbx {
                let (ci, cj) = self.tile_cells(bx, by);
                let cells = ci.len() * cj.len();
                tile.clear_centres();
                let (spans, total) = self.block(bx, by);
                let crowded = total > self.crowded;
                let from_block = total > 0 && !crowded;
                let corner = DVec2::new(self.cx[ci.start], self.cy[cj.start]);
                let other = DVec2::new(self.cx[ci.end - 1], self.cy[cj.end - 1]);
                let block = self.ring_window(bx, by, 1);
                // Answers are certain within the window their candidates filled: the narrowed
                // one where the f32 kernel took it, else the block.
                let mut window = block;
                if from_block {
                    let filter = if self.narrow_reach.is_finite() {
                        self.narrow_window(&block, corner, other)
                    } else {
                        Window::ALL
                    };
                    let cells = (&ci, &cj);
                    let by_f32 =
                        self.tile_nearest(cells, &spans, &filter, distances, &mut tile, (bx, by));
                    if by_f32 && filter != Window::ALL {
                        window = filter;
                    }
                } else {
                    // Crowded or empty block: cell by cell, each from the previous answer.
                    tile.answers(cells);
                    let mut hint = None;
                    let mut at = 0;
                    for j in cj.clone() {
                        for i in ci.clone() {
                            let q = DVec2::new(self.cx[i], self.cy[j]);
                            let b = self.slow_nearest(q, bx, by, hint, crowded);
                            hint = Some(b);
                            (tile.d[at], tile.slot[at]) = (b.0, b.2 as f64);
                            at += 1;
                        }
                    }
                }
                let (d, slot) = (&mut tile.d[..cells], &mut tile.slot[..cells]);
                // The block's answers are certain where nearer than its border: first for the
                // whole tile at once (from its extreme cells), else cell by cell.
                let sure =
                    !from_block || self.certain_in(corner, other, &window, window::farthest(d));
                // A row pass only for uncertain cells or a label grid to fill.
                let passes = if sure && labels.is_empty() {
                    0
                } else {
                    cj.len()
                };
                let rows = d
                    .chunks_exact_mut(ci.len())
                    .zip(slot.chunks_exact_mut(ci.len()))
                    .take(passes);
                for (j, (row_d, row_slot)) in cj.clone().zip(rows) {
                    if !sure {
                        let row = row_d.iter_mut().zip(row_slot.iter_mut());
                        for (i, (d, slot)) in ci.clone().zip(row) {
                            let q = DVec2::new(self.cx[i], self.cy[j]);
                            if !self.certain_in(q, q, &window, *d) {
                                let s = *slot as u32;
                                let hint = (*d, self.index[s as usize], s);
                                let (nd, _, ns) = self.slow_nearest(q, bx, by, Some(hint), false);
                                (*d, *slot) = (nd, ns as f64);
                            }
                        }
                    }
                    if !labels.is_empty() {
                        let at = (j - first_row) * w + ci.start;
                        for (l, &s) in labels[at..at + ci.len()].iter_mut().zip(row_slot.iter()) {
                            *l = s as u32;
                        }
                    }
                }
                visit(&TileAnswers {
                    i0: ci.start,
                    j0: cj.start,
                    width: ci.len(),
                    height: cj.len(),
                    d,
                    slot,
                });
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
    #[inline]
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
    /// `tile.d` and `tile.slot` (squared distance, sorted index; padded past the tile's
    /// cells). A tile of more than [`narrow::FEWEST_CELLS`] cells first by the f32 kernel
    /// ([`narrow`]), kept where it proves every cell's f64 nearest; else (and without AVX2)
    /// by the keyless f64 kernels of [`blocks`] (a tile of more than [`GROUPED_CELLS`]
    /// cells in blocks of rows, a smaller one in groups of cells), redone by the keyed
    /// [`nearest_kernel`] only where they met a tie. The f64 kernels scan every candidate of
    /// the block (a pruning pass, tried until session 7, cost more per candidate than their
    /// scan of it); the f32 kernel only those inside `filter` (see [`window`]), and without
    /// `distances` it leaves upper bounds in `tile.d`. Returns whether the f32 kernel's
    /// answers stand (then certain within `filter`, else within the block).
    fn tile_nearest(
        &self,
        (ci, cj): (&Range<usize>, &Range<usize>),
        spans: &[Range<usize>; 3],
        filter: &Window,
        distances: bool,
        tile: &mut Tile,
        (bx, by): (usize, usize),
    ) -> bool {
        let cells = ci.len() * cj.len();
        // `from_fn`, not `[Range; 3]::map`, which stayed an out-of-line call per tile.
        let blocks: [blocks::Span<'_>; 3] = std::array::from_fn(|t| {
            let r = spans[t].clone();
            blocks::Span {
                x: &self.xs[r.clone()],
                y: &self.ys[r.clone()],
                first: r.start,
            }
        });
        if self.f32_tiles {
            let padded = cells.next_multiple_of(4);
            tile.answers(padded);
            let (cols, rows) = (&self.cx[ci.clone()], &self.cy[cj.clone()]);
            let answers = (&mut tile.d[..padded], &mut tile.slot[..padded]);
            let sorted = (&self.xs[..], &self.ys[..]);
            let scratch = &mut tile.narrow;
            let ask = (filter, distances);
            // Only the block's quarters that reach into the filter, where the sort split
            // the buckets (the kernel compares the same candidates: the others lie outside).
            let mut parts: [Range<usize>; quarters::MOST_SPANS] = Default::default();
            let candidates = if self.quarters.is_empty() {
                &spans[..]
            } else {
                let found = self.quarter_spans(bx, by, filter, &mut parts);
                &parts[..found]
            };
            let proven = narrow::nearest((cols, rows), candidates, sorted, ask, scratch, answers);
            if proven {
                return true;
            }
        }
        let tie = if cells > GROUPED_CELLS {
            tile.answers(cells);
            let (cols, rows) = (&self.cx[ci.clone()], &self.cy[cj.clone()]);
            let (d, slot) = (&mut tile.d[..cells], &mut tile.slot[..cells]);
            blocks::nearest_blocks(cols, rows, &blocks, d, slot)
        } else {
            // At most GROUPED_CELLS cells (2 x 2 tiles at 1024^2 x 10^6): their centres on the
            // stack, padded with the last, rather than pushed to the tile's vectors.
            let (mut qx, mut qy) = ([0.0; SMALL_LANES], [0.0; SMALL_LANES]);
            let mut at = 0;
            for &y in &self.cy[cj.clone()] {
                for &x in &self.cx[ci.clone()] {
                    (qx[at], qy[at]) = (x, y);
                    at += 1;
                }
            }
            let padded = at.next_multiple_of(LANES);
            for t in at..padded {
                (qx[t], qy[t]) = (qx[at - 1], qy[at - 1]);
            }
            tile.answers(padded);
            let (d, slot) = (&mut tile.d[..padded], &mut tile.slot[..padded]);
            blocks::nearest_groups(&qx[..padded], &qy[..padded], &blocks, d, slot)
        };
        if tie {
            self.keyed_nearest(ci, cj, spans, tile);
        }
        false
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
}

#[cfg(test)]
mod tests;
