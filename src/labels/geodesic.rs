//! Geodesic labels: each free cell belongs to the agent with the shortest obstacle-avoiding
//! path to its centre; blocked cells, and cells no agent reaches, belong to nobody
//! ([`NO_LABEL`]).
//!
//! Inputs: the frame, the blocked-cell [`Mask`] (its free-space model and line of sight are
//! documented in `obstacles/mask.rs`), agent positions (m) and an optional range (m).
//! Outputs: [`Geodesic`]: the owner and the path length (m) of every cell.
//!
//! Method: first the visible-nearest shortcut (`labels/geodesic_seed.rs`): a free cell whose
//! Euclidean-nearest agent sees its centre is that agent's, at the straight-line distance,
//! exactly, and is settled (most cells in rooms). Then, from the settled cells next to the
//! rest, any-angle propagation with line-of-sight parents (Theta*-like, many sources), in
//! Dijkstra order on the CPU, into the unsettled cells only. Every reached cell stores `(owner, anchor, g)`: the anchor is
//! the owner's position or a convex obstacle corner on the owner's path, `g` the path length
//! from the owner to the anchor, and the cell's distance is `g + |anchor - centre|`. Taking
//! cell `c` off the heap, each of its 8 neighbours `n` gets a candidate:
//! 1. `c`'s anchor, when `n`'s centre is visible from it;
//! 2. else the best of `c`'s four corners `q` that are convex corners (exactly one of the
//!    four cells around them blocked) visible from `c`'s anchor and from `n`:
//!    anchor `q`, `g + |anchor - q|`;
//! 3. else `c`'s centre as the anchor, `g = dist(c)`.
//!
//! An unsettled `n` takes the candidate when `(distance, owner)` is lexicographically smaller than what
//! it holds (ties to the lower index), and is pushed again. The queue
//! (`labels/geodesic_queue.rs`, exactly a binary heap's order) orders by
//! `(distance bits, owner, cell index)`, a total order, so the result does not depend on
//! anything but the input. Every candidate is the length of a real visible polyline, so a
//! cell's distance is never below its owner's true geodesic distance; measured errors above
//! it are in `tests/geodesic.rs` (bound [`GEODESIC_ERROR_CELLS`]).
//!
//! Agents: an agent outside the grid's rectangle starts from the nearest point of it (its
//! distance to that point added); an agent whose cell (the one its position rounds to,
//! [`Frame::clamped_cell`]) is blocked reaches nothing and owns no cells.
//!
//! The loop is `labels/geodesic_relax.rs`, its driver (seeds, parts, result)
//! `labels/geodesic_reach.rs`; the connected components of unsettled cells run it in
//! parallel, each with its own queue, to the same bits (`labels/geodesic_parts.rs`).
//!
//! The GPU stage relaxes the same rule synchronously (Jacobi, in integer arithmetic:
//! `shaders/geodesic.wgsl`, its twin [`super::geodesic_sweep`]); its fixed point may differ
//! from this Dijkstra order's at near-ties (when two candidates' distances differ by rounding,
//! the order decides which anchor a cell keeps), measured in `tests/geodesic_gpu.rs`.

use super::geodesic_queue::BucketQueue;
use super::geodesic_reach::{finish, propagate, Held, Path, Settled};
use super::NO_LABEL;
use crate::obstacles::Mask;
use crate::world::Frame;
use glam::DVec2;

/// The 8 neighbour offsets `(di, dj)` of a cell, in the order its candidates are taken (row
/// below first; the first strictly better candidate wins, so the order is part of the rule):
/// the mask's step order, so that bit `t` of [`Mask::open_steps`] is `NEIGHBOURS[t]`.
pub const NEIGHBOURS: [(i64, i64); 8] = crate::obstacles::STEPS;

/// The documented bound of the grid distance's error over the true Euclidean geodesic
/// distance of the owner, in cells (the larger cell side), measured by `tests/geodesic.rs`
/// on its maps.
pub const GEODESIC_ERROR_CELLS: f64 = 1.0;

/// Geodesic labels of every cell and the path length that decided them.
#[derive(Clone, Debug, PartialEq)]
pub struct Geodesic {
    /// Owner of every cell (row-major), [`NO_LABEL`] for blocked, unreached or out-of-range
    /// cells.
    pub labels: Vec<u32>,
    /// Path length (m) from the owner to each cell's centre; infinite where unlabelled.
    pub distance: Vec<f64>,
    /// The first bend of each cell's path after its owner (grid coordinates: an obstacle
    /// corner, or a cell centre where rule 3 applied): the look-ahead waypoint an agent
    /// steers to. None where the path is straight (the centre is visible from the owner) or
    /// the cell unlabelled.
    pub first: Bends,
}

/// The first path bends of the cells whose paths bend, sparse (a few percent of the cells
/// in rooms): a grid of 16-byte points, NaN for the rest, cost more to fill than the
/// propagation that found them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Bends {
    /// The cells whose path bends, ascending.
    pub(super) cells: Vec<usize>,
    /// Their first bends (grid coordinates).
    pub(super) points: Vec<DVec2>,
}

impl Bends {
    /// Cell `c`'s first bend, `None` for a straight path or an unlabelled cell.
    pub fn get(&self, c: usize) -> Option<DVec2> {
        self.cells.binary_search(&c).ok().map(|k| self.points[k])
    }

    /// The cells whose path bends, ascending, with their first bends.
    pub fn iter(&self) -> impl Iterator<Item = (usize, DVec2)> + '_ {
        self.cells.iter().copied().zip(self.points.iter().copied())
    }
}

/// Where a consumer of first bends (the steering targets) reads them: the CPU's sparse
/// [`Bends`], or a dense grid with NaN for straight paths (the GPU stage's read-back).
pub trait FirstBend {
    /// Cell `c`'s first bend, `None` for a straight path or an unlabelled cell.
    fn first_bend(&self, c: usize) -> Option<DVec2>;
}

impl FirstBend for Bends {
    fn first_bend(&self, c: usize) -> Option<DVec2> {
        self.get(c)
    }
}

impl FirstBend for [DVec2] {
    fn first_bend(&self, c: usize) -> Option<DVec2> {
        Some(self[c]).filter(|b| !b.is_nan())
    }
}

impl FirstBend for Vec<DVec2> {
    fn first_bend(&self, c: usize) -> Option<DVec2> {
        self.as_slice().first_bend(c)
    }
}

/// One cell's state: who reached it, through which anchor.
#[derive(Clone, Copy)]
pub(super) struct State {
    pub dist: f64,
    pub owner: u32,
    pub anchor: DVec2,
    pub g: f64,
    /// The first anchor after the owner, NaN while the anchor is the owner itself.
    pub first: DVec2,
    /// A name for the path `(owner, anchor, g)`: states with equal names have equal
    /// paths (the converse need not hold). See `labels/geodesic_reach.rs`'s [`Held`].
    ///
    /// [`Held`]: super::geodesic_reach::Held
    pub path: u32,
}

/// The grid-sized buffers a labelling reuses from one call to the next
/// ([`labels_reusing`]): at 1024^2 a step otherwise allocates, faults in and frees about
/// 20 MB (owners, distances, slots), which cost about as much as the seeds' work.
#[derive(Debug, Default)]
pub struct Buffers {
    pub(super) labels: Vec<u32>,
    pub(super) dist: Vec<f64>,
    /// [`FIXED`](super::geodesic_reach::FIXED) everywhere between calls (a call resets the slots it set).
    pub(super) slot: Vec<u32>,
    pub(super) keys: Vec<Held>,
    pub(super) paths: Vec<Path>,
    /// The propagation's queues, one per part.
    pub(super) queues: Vec<BucketQueue>,
}

impl Buffers {
    /// Hands a labelling's owner and distance grids back, for the next call to fill.
    pub fn recycle(&mut self, labels: Vec<u32>, distance: Vec<f64>) {
        self.labels = labels;
        self.dist = distance;
    }

    /// Hands an owner grid back ([`owners_reusing`]'s), for the next call to fill.
    pub fn recycle_labels(&mut self, labels: Vec<u32>) {
        self.labels = labels;
    }
}

/// The owners and first bends of a labelling without a range ([`owners_reusing`]): a
/// [`Geodesic`] without its distance grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Owners {
    /// As [`Geodesic::labels`].
    pub labels: Vec<u32>,
    /// As [`Geodesic::first`].
    pub first: Bends,
}

/// Whether a labelling builds the dense distance grid.
#[derive(Clone, Copy, PartialEq)]
pub(super) enum Output {
    /// Owners, bends and distances ([`Geodesic`]).
    Distances,
    /// Owners and bends only ([`Owners`]): no distance is computed for the settled cells.
    Owners,
}

impl State {
    /// The first bend of a path that leaves this state's anchor for a new one, `next`.
    pub(super) fn first_with(&self, next: DVec2) -> DVec2 {
        if self.first.is_nan() {
            next
        } else {
            self.first
        }
    }
}

/// Lengths in metres of vectors in grid coordinates (cells may be rectangular).
#[derive(Clone, Copy)]
pub(super) struct Metric(pub DVec2);

impl Metric {
    #[inline]
    pub fn len(self, v: DVec2) -> f64 {
        (v * self.0).length()
    }
}

/// Labels every cell by the geodesic rule (see the module docs). `range` (m), when given,
/// unlabels cells farther than it from their owner.
pub fn labels(frame: &Frame, mask: &Mask, positions: &[DVec2], range: Option<f64>) -> Geodesic {
    labels_reusing(frame, mask, positions, range, &mut Buffers::default())
}

/// [`labels`] in the memory of `buffers` (a previous call's, its grids handed back with
/// [`Buffers::recycle`]); the same result.
pub fn labels_reusing(
    frame: &Frame,
    mask: &Mask,
    positions: &[DVec2],
    range: Option<f64>,
    buffers: &mut Buffers,
) -> Geodesic {
    let start = (Start::Shortcut, Output::Distances);
    let (reach, _, _) = propagate(frame, mask, positions, start, None, None, buffers);
    finish(reach, range, buffers)
}

/// The owners and first bends of [`labels_reusing`] without a range (the same bits),
/// without the distance grid: what a step needs, at about half the seeds' work
/// (`buffers` as there; hand the owners back with [`Buffers::recycle_labels`]).
pub fn owners_reusing(
    frame: &Frame,
    mask: &Mask,
    positions: &[DVec2],
    buffers: &mut Buffers,
) -> Owners {
    let start = (Start::Shortcut, Output::Owners);
    let (reach, _, _) = propagate(frame, mask, positions, start, None, None, buffers);
    let g = finish(reach, None, buffers);
    Owners {
        labels: g.labels,
        first: g.first,
    }
}

/// [`labels`] by the propagation from the agents alone, without the visible-nearest
/// shortcut (`labels/geodesic_seed.rs`): many times slower; the reference the shortcut is
/// tested against.
pub fn labels_by_full_propagation(
    frame: &Frame,
    mask: &Mask,
    positions: &[DVec2],
    range: Option<f64>,
) -> Geodesic {
    let buffers = &mut Buffers::default();
    let start = (Start::Agents, Output::Distances);
    let (reach, _, _) = propagate(frame, mask, positions, start, None, None, buffers);
    finish(reach, range, buffers)
}

/// Where a propagation starts.
#[derive(Clone, Copy, PartialEq)]
pub(super) enum Start {
    /// From the agents' cells only.
    Agents,
    /// From the cells the visible-nearest shortcut settles, and the agents' cells among
    /// the rest.
    Shortcut,
}

/// The bends (grid coordinates, in order from the source) of the path from `source` (m)
/// to cell `c`'s centre, by the same propagation with one source, stopped when `c` leaves
/// the heap (its path is then a real visible polyline, the one found so far: the rule is
/// not monotone, so a later cell could in rare cases still shorten it); empty for a
/// straight path, `None` when `c` is not reached.
pub fn path_bends(frame: &Frame, mask: &Mask, source: DVec2, c: usize) -> Option<Vec<DVec2>> {
    // A blocked source cell reaches nothing and a blocked goal is never reached: the
    // answer is known without the propagation's whole-grid work.
    let w = frame.grid.width as usize;
    let (i, j) = frame.clamped_cell(source);
    if mask.blocked(i as i64, j as i64) || mask.blocked((c % w) as i64, (c / w) as i64) {
        return None;
    }
    let buffers = &mut Buffers::default();
    let (mut reach, parents, _) = propagate(
        frame,
        mask,
        &[source],
        (Start::Shortcut, Output::Owners),
        Some(c),
        Some(1),
        buffers,
    );
    let settled = Settled {
        metric: Metric(frame.cell_size()),
        w,
    };
    let s = reach.view(settled).state(c);
    if s.owner != 0 {
        return None;
    }
    let mut bends = Vec::new();
    if !s.first.is_nan() {
        let mut a = s.anchor;
        // Each anchor's parent was recorded when it was made; the chain ends at the source.
        while let Some(&(_, parent)) = parents.get(&point_key(a)) {
            bends.push(a);
            if bends.len() > reach.labels.len() {
                break;
            }
            a = parent;
        }
        bends.reverse();
    }
    Some(bends)
}

pub(super) fn point_key(p: DVec2) -> (u64, u64) {
    (p.x.to_bits(), p.y.to_bits())
}

/// Parents of anchors made during a propagation: anchor -> (g, the anchor it was seen from).
pub(super) type Parents = std::collections::HashMap<(u64, u64), (f64, DVec2)>;

/// [`labels`] with the propagation split into at most `parts` parts, and the number of
/// parts it ran in: every split gives the same result (`labels/geodesic_parts.rs`).
#[cfg(test)]
pub(super) fn labels_in_parts(
    frame: &Frame,
    mask: &Mask,
    positions: &[DVec2],
    range: Option<f64>,
    parts: usize,
) -> (Geodesic, usize) {
    let buffers = &mut Buffers::default();
    let start = (Start::Shortcut, Output::Distances);
    let (reach, _, ran) = propagate(frame, mask, positions, start, None, Some(parts), buffers);
    (finish(reach, range, buffers), ran)
}

/// [`labels`] with the result's last pass in pieces of `chunk` cells (the same result,
/// `labels/geodesic_reach.rs`'s `finish`).
#[cfg(test)]
pub(super) fn labels_in_pieces(
    frame: &Frame,
    mask: &Mask,
    positions: &[DVec2],
    range: Option<f64>,
    chunk: usize,
) -> Geodesic {
    let buffers = &mut Buffers::default();
    let start = (Start::Shortcut, Output::Distances);
    let (reach, _, _) = propagate(frame, mask, positions, start, None, None, buffers);
    super::geodesic_reach::finish_in_pieces(reach, range, buffers, chunk)
}

/// Cells farther than `range` (m, Euclidean) from their owner become [`NO_LABEL`]: the
/// r-limited Voronoi cells of an obstacle-free world, from exact labels.
pub fn limit_to_range(frame: &Frame, labels: &mut [u32], positions: &[DVec2], range: f64) {
    let w = (frame.grid.width as usize).max(1);
    let r2 = range * range;
    let cut = |(j, row): (usize, &mut [u32])| {
        for (i, l) in row.iter_mut().enumerate() {
            if let Some(p) = positions.get(*l as usize) {
                let q = frame.cell_centre(i as u32, j as u32);
                if (q - *p).length_squared() > r2 {
                    *l = NO_LABEL;
                }
            }
        }
    };
    if labels.len() < crate::parallel::SMALL_WORK {
        labels.chunks_mut(w).enumerate().for_each(cut);
    } else {
        use rayon::prelude::*;
        labels.par_chunks_mut(w).enumerate().for_each(cut);
    }
}
