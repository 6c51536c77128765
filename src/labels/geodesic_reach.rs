//! The geodesic propagation's state and driver (`labels/geodesic.rs`, whose module docs
//! give the rule): the seeds, the split into parts, the parts' loops in parallel, the
//! result.
//!
//! Inputs: the frame, the mask, agent positions (m), where the propagation starts
//! ([`Start`]), whether to build the distance grid ([`Output`]), an optional goal cell and
//! number of parts, the reused [`Buffers`]. Output: [`Reach`], every cell's owner (and
//! distance) and the changeable cells' paths, turned into a [`Geodesic`] by [`finish`].
//! Invariant: the result does not depend on the number of parts nor on [`Output`] (the
//! settled cells' distances are recomputed bit for bit where the propagation reads them).

use super::geodesic::{Bends, Buffers, Geodesic, Metric, Output, Parents, Start, State};
use super::geodesic_parts::{self, Part};
use super::geodesic_queue::BucketQueue;
use super::geodesic_relax::{better, key, Relax, View};
use super::{geodesic_seed, NO_LABEL};
use crate::obstacles::Mask;
use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;
use std::ops::Range;

/// `(dist, owner)`: the order in which a cell takes candidates (ties in distance to the
/// lower owner).
pub(super) type Key = (f64, u32);

/// A changeable cell's key and path name during the propagation (here, so that parts of it
/// can run in parallel on disjoint slices, `labels/geodesic_parts.rs`; written to the dense
/// grids after it). Kept apart from the rest of its state ([`Path`]): the propagation
/// reads this of each of a popped cell's 8 neighbours, the rest only where it sets one,
/// and the 16-byte records take a third of the cache lines the whole states did.
///
/// `path` names the cell's path `(owner, anchor, g)`, so that the propagation can tell a
/// neighbour already on the popped cell's path (most of them, inside a shadow) from this
/// record alone. Names are only ever shared by equal paths: the owner's straight line
/// (anchor the owner's origin, `g` zero: every settled cell's path) is named by the
/// owner's index; a state made from another with the same anchor and `g` keeps its name;
/// every other new path takes a name never given before in its part, from the number of
/// agents up ([`View::fresh_path`]; [`NO_PATH`] once they run out, which matches nothing).
/// Equal paths may have different names (two routes to one corner with equal `g`): the
/// propagation then computes what a shared name would have let it skip, to the same result.
///
/// [`View::fresh_path`]: super::geodesic_relax::View::fresh_path
#[derive(Clone, Copy, Debug)]
pub(super) struct Held {
    pub dist: f64,
    pub owner: u32,
    pub path: u32,
}

impl Held {
    /// `(dist, owner)`.
    #[inline]
    pub fn key(self) -> Key {
        (self.dist, self.owner)
    }
}

/// The name no path has (unreached cells, and every path once the names run out).
pub(super) const NO_PATH: u32 = u32::MAX;

const UNREACHED_HELD: Held = Held {
    dist: f64::INFINITY,
    owner: NO_LABEL,
    path: NO_PATH,
};

/// The rest of a changeable cell's state (see [`Key`]).
#[derive(Clone, Copy, Debug)]
pub(super) struct Path {
    pub anchor: DVec2,
    pub g: f64,
    pub first: DVec2,
}

const UNREACHED_PATH: Path = Path {
    anchor: DVec2::ZERO,
    g: f64::INFINITY,
    first: DVec2::NAN,
};

/// Marks a cell the propagation never changes (settled by the shortcut, or blocked).
pub(super) const FIXED: u32 = u32::MAX;

/// Every cell's state, compactly: the owner and distance of every settled cell, dense (they
/// are the output), and the state ([`Path`]) only of the free cells the shortcut did not
/// settle (a few percent in rooms): a settled cell's anchor is its owner's position, its `g`
/// zero and its path straight. A 56-byte state for every cell cost more in memory traffic
/// and page faults than the propagation itself.
pub(super) struct Reach {
    pub labels: Vec<u32>,
    /// The dense distances, when the caller wants them ([`Output`]).
    dist: Option<Vec<f64>>,
    /// Index into `paths` of each changeable cell, [`FIXED`] for the others.
    slot: Vec<u32>,
    /// The changeable cells, ascending.
    open: Vec<usize>,
    keys: Vec<Held>,
    paths: Vec<Path>,
    /// Each agent's position in grid coordinates: the anchor of its settled cells.
    origin: Vec<DVec2>,
}

impl Reach {
    /// `labels` and `dist` as given, the cells of `open` (ascending) changeable and
    /// unreached; the slots and paths in `buffers`' memory; the changeable cells split into
    /// at most `wanted` parts.
    fn new(
        labels: Vec<u32>,
        dist: Option<Vec<f64>>,
        open: Vec<usize>,
        origin: Vec<DVec2>,
        buffers: &mut Buffers,
        (width, wanted): (usize, usize),
    ) -> (Reach, Vec<Part>) {
        let mut slot = std::mem::take(&mut buffers.slot);
        if slot.len() != labels.len() {
            slot = vec![FIXED; labels.len()];
        }
        let parts = geodesic_parts::split(&labels, &open, width, wanted, &mut slot, FIXED);
        let mut keys = std::mem::take(&mut buffers.keys);
        keys.clear();
        keys.resize(open.len(), UNREACHED_HELD);
        // The paths are read only where the keys say a cell was reached (so set since):
        // the last call's values may stay.
        let mut paths = std::mem::take(&mut buffers.paths);
        paths.resize(open.len(), UNREACHED_PATH);
        let reach = Reach {
            keys,
            paths,
            labels,
            dist,
            slot,
            open,
            origin,
        };
        (reach, parts)
    }

    /// The whole propagation state, for one part holding every slot.
    pub fn view(&mut self, settled: Settled) -> View<'_> {
        View {
            labels: &self.labels,
            settled,
            slot: &self.slot,
            origin: &self.origin,
            base: 0,
            keys: &mut self.keys,
            paths: &mut self.paths,
            next_path: self.origin.len() as u32,
        }
    }
}

/// What a settled cell's distance is computed from: its owner's straight line to its
/// centre, in the very arithmetic of the seeds (`labels/geodesic_seed.rs`), so the bits
/// are those of the dense grid the seeds may also fill.
#[derive(Clone, Copy)]
pub(super) struct Settled {
    pub metric: Metric,
    /// The grid's width (cells).
    pub w: usize,
}

impl Settled {
    /// The distance of settled cell `c` from its owner, at grid coordinates `origin`.
    #[inline]
    pub fn dist(self, c: usize, origin: DVec2) -> f64 {
        let centre = DVec2::new((c % self.w) as f64, (c / self.w) as f64);
        self.metric.len(centre - origin)
    }
}

/// Cells per parallel piece of [`finish`].
const FINISH_CELLS: usize = 1 << 15;

/// The labelling from the propagation's state: the changeable cells' `(dist, owner)` written
/// to the dense grids, `range` applied, the bends collected; its slots (reset to [`FIXED`])
/// and paths go back to `buffers`. Without the distance grid ([`Output::Owners`]) the
/// distance is empty and `range` must be `None`.
///
/// One pass, in parallel over pieces of the grid (each piece's changeable cells are a slice of
/// the ascending `open`, its bends ascend, and the pieces are joined in order: the result
/// does not depend on the split). On two cores a serial pass here cost as much wall time
/// as twice its work.
pub(super) fn finish(reach: Reach, range: Option<f64>, buffers: &mut Buffers) -> Geodesic {
    finish_in_pieces(reach, range, buffers, FINISH_CELLS)
}

/// [`finish`] in pieces of `chunk` cells (the same result for every `chunk`, tested).
pub(super) fn finish_in_pieces(
    reach: Reach,
    range: Option<f64>,
    buffers: &mut Buffers,
    chunk: usize,
) -> Geodesic {
    let Reach {
        mut labels,
        dist,
        open,
        keys,
        paths,
        mut slot,
        ..
    } = reach;
    let mut dist = dist.unwrap_or_default();
    debug_assert!(range.is_none() || dist.len() == labels.len());
    let cells = labels.len();
    let chunk = chunk.max(1);
    let pieces = cells.div_ceil(chunk);
    let mut dists: Vec<Option<&mut [f64]>> = if dist.is_empty() {
        (0..pieces).map(|_| None).collect()
    } else {
        dist.chunks_mut(chunk).map(Some).collect()
    };
    let (keys_ref, paths_ref, open_ref) = (&keys, &paths, &open);
    let bends: Vec<Bends> = labels
        .par_chunks_mut(chunk)
        .zip(slot.par_chunks_mut(chunk))
        .zip(dists.par_iter_mut())
        .enumerate()
        .map(|(p, ((labels, slot), dist))| {
            let base = p * chunk;
            let lo = open_ref.partition_point(|&c| c < base);
            let hi = lo + open_ref[lo..].partition_point(|&c| c < base + labels.len());
            let mut first = Bends::default();
            for &c in &open_ref[lo..hi] {
                let k = std::mem::replace(&mut slot[c - base], FIXED) as usize;
                let Held { dist: d, owner, .. } = keys_ref[k];
                labels[c - base] = owner;
                if let Some(dist) = dist {
                    dist[c - base] = d;
                }
                // Only changeable cells bend; an unlabelled one (unreached, or out of
                // range: the pass below) has no bend.
                let f = paths_ref[k].first;
                if owner != NO_LABEL && !range.is_some_and(|r| d > r) && !f.is_nan() {
                    first.cells.push(c);
                    first.points.push(f);
                }
            }
            if let (Some(limit), Some(dist)) = (range, dist) {
                for (l, d) in labels.iter_mut().zip(dist.iter_mut()) {
                    if *d > limit {
                        *l = NO_LABEL;
                        *d = f64::INFINITY;
                    }
                }
            }
            first
        })
        .collect();
    drop(dists);
    let mut first = Bends::default();
    for b in bends {
        first.cells.extend_from_slice(&b.cells);
        first.points.extend_from_slice(&b.points);
    }
    buffers.slot = slot;
    buffers.keys = keys;
    buffers.paths = paths;
    Geodesic {
        labels,
        distance: dist,
        first,
    }
}

/// Changeable cells per part of the propagation, at least: below it a part's queue and
/// task cost more than its pops.
pub(super) const PART_CELLS: usize = 2048;

/// Parts of the propagation per thread, at most: more parts than threads, so that a thread
/// that finishes early (on a busy machine, one whose core was taken away a while) takes
/// another part instead of waiting for the last one.
const PARTS_PER_THREAD: usize = 4;

/// The propagation of the module docs; with `goal` (and one part), also every new anchor's
/// parent (the one of least `g`), stopping when the goal cell leaves the heap. Settled
/// cells (the shortcut's) keep their state. The components of changeable cells propagate
/// in parallel, in at most `parts` parts (by their count when `None`): the same result
/// (`labels/geodesic_parts.rs`). The dense distance grid is built only for
/// [`Output::Distances`]; the rest of the result does not depend on it.
pub(super) fn propagate(
    frame: &Frame,
    mask: &Mask,
    positions: &[DVec2],
    (start, output): (Start, Output),
    goal: Option<usize>,
    parts: Option<usize>,
    buffers: &mut Buffers,
) -> (Reach, Parents, usize) {
    let mut parents = Parents::new();
    let (w, h) = (frame.grid.width as i64, frame.grid.height as i64);
    let metric = Metric(frame.cell_size());
    let origin = positions.iter().map(|&p| frame.to_grid(p)).collect();
    let (labels, dist, open) = match start {
        Start::Agents => {
            let cells = frame.grid.cells();
            let blocked = mask.blocked_cells();
            let free = (0..cells).filter(|&c| !blocked[c]).collect();
            let dist = (output == Output::Distances).then(|| vec![f64::INFINITY; cells]);
            (vec![NO_LABEL; cells], dist, free)
        }
        Start::Shortcut => {
            let grids = (
                std::mem::take(&mut buffers.labels),
                (output == Output::Distances).then(|| std::mem::take(&mut buffers.dist)),
            );
            let seeds = geodesic_seed::settle_visible(frame, mask, positions, grids);
            (seeds.labels, seeds.dist, seeds.unsettled)
        }
    };
    let wanted = match (goal, parts) {
        (Some(_), _) => 1,
        (None, Some(n)) => n,
        (None, None) => {
            (open.len() / PART_CELLS).clamp(1, PARTS_PER_THREAD * rayon::current_num_threads())
        }
    };
    let (mut reach, parts) = Reach::new(labels, dist, open, origin, buffers, (w as usize, wanted));
    // The agents' own cells among the changeable ones start their paths.
    let mut starts = Vec::new();
    let lo = DVec2::splat(-0.5);
    let hi = DVec2::new(w as f64 - 0.5, h as f64 - 0.5);
    let settled = Settled {
        metric,
        w: w as usize,
    };
    let mut view = reach.view(settled);
    for (k, &p) in positions.iter().enumerate() {
        let (i, j) = frame.clamped_cell(p);
        let (i, j) = (i as i64, j as i64);
        if mask.blocked(i, j) {
            continue;
        }
        let raw = frame.to_grid(p);
        let anchor = raw.clamp(lo, hi);
        let g = metric.len(raw - anchor);
        let centre = DVec2::new(i as f64, j as f64);
        let mut s = State {
            dist: g + metric.len(centre - anchor),
            owner: k as u32,
            anchor,
            g,
            first: DVec2::NAN,
            path: k as u32,
        };
        let c = (j * w + i) as usize;
        if !view.fixed(c) && better(key(&s), view.key(c)) {
            // An agent inside the grid starts on its straight line (its settled cells'
            // path); one outside, from the nearest point of the grid, on a path of its own.
            if anchor != raw || g != 0.0 {
                s.path = view.fresh_path();
            }
            view.set(c, s);
            starts.push((view.slot[c] as usize, c));
        }
    }
    // Each part's queue: its frontier and its cells' starts (each cell once, at its final
    // start: a start another agent's replaced would be a stale entry, skipped when popped).
    starts.sort_unstable();
    starts.dedup();
    let buckets = 4 * (w + h) as usize;
    let width = 0.5 * frame.cell_size().max_element();
    let fill = |heap: &mut BucketQueue, slots: &Range<usize>, frontier: &[usize], view: &View| {
        for &c in frontier {
            let (d, owner) = view.key(c);
            heap.push(d, owner, c);
        }
        for &(k, c) in &starts {
            if slots.contains(&k) {
                let (d, owner) = view.key(c);
                heap.push(d, owner, c);
            }
        }
    };
    let relax = Relax { mask, metric, w };
    // A part's components one after the other, each from its own queue (the same bits as
    // one queue for the part, `labels/geodesic_parts.rs`): a queue's pops then stay on one
    // component's front, whose cells' states stay in cache. With a goal, the part's one
    // queue, stopped when the goal leaves it.
    // (Each part's queue is the last call's, reset: its buckets keep their memory.)
    let mut queues = std::mem::take(&mut buffers.queues);
    queues.resize_with(parts.len(), || BucketQueue::new(width, buckets));
    let run_part = |part: &Part, view: &mut View, heap: &mut BucketQueue, record| {
        heap.reset(width, buckets);
        if goal.is_some() {
            fill(heap, &part.slots, &part.frontier(), view);
            relax.run(view, heap, goal, record);
            return;
        }
        for (slots, frontier) in &part.components {
            heap.rewind();
            fill(heap, slots, frontier, view);
            relax.run(view, heap, None, None);
        }
    };
    if let [part] = &parts[..] {
        let record = goal.is_some().then_some(&mut parents);
        run_part(part, &mut view, &mut queues[0], record);
    } else {
        let View {
            labels,
            slot,
            origin,
            mut keys,
            mut paths,
            ..
        } = view;
        let mut views = Vec::with_capacity(parts.len());
        for part in &parts {
            let n = part.slots.len();
            let (my_keys, rest) = std::mem::take(&mut keys).split_at_mut(n);
            keys = rest;
            let (mine, rest) = std::mem::take(&mut paths).split_at_mut(n);
            paths = rest;
            let view = View {
                labels,
                settled,
                slot,
                origin,
                base: part.slots.start,
                keys: my_keys,
                paths: mine,
                next_path: origin.len() as u32,
            };
            views.push((part, view));
        }
        views
            .into_par_iter()
            .zip(&mut queues)
            .for_each(|((part, mut view), heap)| {
                run_part(part, &mut view, heap, None);
            });
    }
    buffers.queues = queues;
    (reach, parents, parts.len())
}
