//! The relaxation's starting states (twin and GPU alike): the cells line of sight settles,
//! the agents' own seeds in the rest, and the frontier that the first iteration relaxes from.
//!
//! Inputs: the frame, the blocked-cell [`Mask`], the [`Units`], agent positions (m).
//! Output: [`Start`] (what the GPU stage uploads) and, from it, every cell's starting
//! [`CellState`] ([`initial_states`], the twin's; the shader builds the same states on the
//! device: `seed_visible`, `seed`, `frontier`).
//!
//! 1. Visibility ([`super::super::geodesic_seed`], the CPU labeller's shortcut): a free cell
//!    whose Euclidean-nearest agent (among those whose own cell is free, ties to the lower
//!    index) lies in the grid's rectangle and sees the cell's centre is that agent's:
//!    `(dist = len(anchor, centre), owner, anchor, g = 0, first NONE)`, the anchor the agent's
//!    fixed-point position. Why: every agent's path to the centre is at least its straight
//!    line, which no other agent's undercuts, so the straight path is the answer (up to
//!    rounding: the owner is chosen in metres and the line of sight is `Mask`'s walk from the
//!    unrounded position, where the relaxation measures in integer units from the rounded
//!    anchor; at such near-ties the state is still a real, visible-up-to-rounding path).
//! 2. The agents' own seeds ([`seeds`]) in the cells visibility leaves unsettled (an agent
//!    outside the rectangle, or a cluster whose nearest agent does not see a neighbour cell).
//! 3. Settled cells are final: the relaxation never lists them (as the CPU labeller never
//!    changes them). The frontier: a held cell starts `changed` only when one of its 8
//!    neighbours is free, unsettled and not held by the same owner (unseeded, or another
//!    agent's seed): a settled neighbour takes nothing, and one held by the same owner holds
//!    that owner's straight line already, which the cell's candidate (the same anchor) cannot
//!    beat. So the relaxation only walks the shadows; with a range and no obstacles every cell
//!    is settled and nothing relaxes. Each frontier cell joins at the iteration its owner's
//!    wave would reach it ([`activation`]), so paths enter the shadows in about wave order;
//!    the relaxation runs until the last has joined and an iteration changed nothing.

use super::{add, centre, to_fixed, visible, CellState, Units, NEIGHBOURS, NONE};
use crate::labels::geodesic_seed::settle_visible;
use crate::labels::NO_LABEL;
use crate::obstacles::Mask;
use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;

// The visibility owners mark unsettled cells with NO_LABEL, the states with NONE.
const _: () = assert!(NO_LABEL == NONE);

/// What the relaxation starts from, before the frontier is marked.
#[derive(Clone, Debug, PartialEq)]
pub struct Start {
    /// Per cell: the owner line of sight settles it to, [`NONE`] where unsettled (and on
    /// blocked cells).
    pub owners: Vec<u32>,
    /// Per agent: its fixed-point position (x, y), clamped into the grid's rectangle (the
    /// anchor of the cells it settles; those agents lie in the rectangle, so `g = 0`).
    pub anchors: Vec<[u32; 2]>,
    /// The agents' own seeds in unsettled cells (cell index, state), ascending.
    pub seeds: Vec<(u32, CellState)>,
}

/// The settled owners, the anchors and the remaining seeds (see the module docs).
pub fn start(frame: &Frame, mask: &Mask, units: &Units, positions: &[DVec2]) -> Start {
    let (w, h) = (frame.grid.width, frame.grid.height);
    let owners = settle_visible(frame, mask, positions, (Vec::new(), None)).labels;
    let anchors = positions
        .iter()
        .map(|&p| {
            let g = frame.to_grid(p).clamp(
                DVec2::splat(-0.5),
                DVec2::new(w as f64 - 0.5, h as f64 - 0.5),
            );
            [to_fixed(g.x, w), to_fixed(g.y, h)]
        })
        .collect();
    let mut seeds = seeds(frame, mask, units, positions);
    seeds.retain(|(c, _)| owners[*c as usize] == NONE);
    Start {
        owners,
        anchors,
        seeds,
    }
}

/// The state of cell `(i, j)` settled by line of sight to `owner` at `anchor` (the shader's
/// `seed_visible`).
#[inline]
pub fn visible_state(units: &Units, owner: u32, anchor: [u32; 2], i: i64, j: i64) -> CellState {
    let [ax, ay] = anchor;
    CellState {
        dist: add(0, units.len(ax, ay, centre(i), centre(j))),
        owner,
        ax,
        ay,
        g: 0,
        fx: NONE,
        fy: NONE,
        changed: 0,
    }
}

/// Whether cell `(i, j)` starts on the frontier (the shader's `frontier`): it is held, and a
/// free neighbour not settled by line of sight (`owners`, [`Start::owners`]) is held by
/// someone else or nobody.
pub fn on_frontier(
    mask: &Mask,
    owners: &[u32],
    states: &[CellState],
    (w, h): (i64, i64),
    (i, j): (i64, i64),
) -> bool {
    let owner = states[(j * w + i) as usize].owner;
    owner != NONE
        && NEIGHBOURS.iter().any(|&(di, dj)| {
            let (ni, nj) = (i + di, j + dj);
            let m = (nj * w + ni) as usize;
            (0..w).contains(&ni)
                && (0..h).contains(&nj)
                && !mask.blocked(ni, nj)
                && owners[m] == NONE
                && states[m].owner != owner
        })
}

/// When a frontier cell joins the relaxation (the shader's `frontier`): the iteration a wave
/// from its owner would reach it, the Chebyshev distance in cells from its anchor's cell. All
/// at once, the far frontier (the edges of what an agent sees through a door) would send in
/// poor paths (cell-centre anchors) long before the door's corner paths arrive, and every
/// cell behind would change once per arrival; in wave order, about as the agent's own wave
/// would, the good paths come first.
#[inline]
pub fn activation(w: u32, h: u32, s: &CellState, i: i64, j: i64) -> u32 {
    let ai = (s.ax / super::SUB).min(w - 1) as i64;
    let aj = (s.ay / super::SUB).min(h - 1) as i64;
    (i - ai).unsigned_abs().max((j - aj).unsigned_abs()) as u32
}

/// The starting state of every cell (`start`'s, `changed` on the frontier, see the module
/// docs), the settled owners ([`Start::owners`]: those cells the relaxation keeps), and the
/// change stamps: `k + 1` for a frontier cell joining at iteration `k + 1` (as if changed in
/// iteration `k`, [`activation`]), 0 elsewhere.
pub fn initial_states(
    frame: &Frame,
    mask: &Mask,
    units: &Units,
    positions: &[DVec2],
) -> (Vec<CellState>, Vec<u32>, Vec<u32>) {
    let start = start(frame, mask, units, positions);
    let (gw, gh) = (frame.grid.width, frame.grid.height);
    let (w, h) = (gw as i64, gh as i64);
    let mut states: Vec<CellState> = start
        .owners
        .par_iter()
        .enumerate()
        .map(|(c, &o)| match o {
            NONE => CellState::UNREACHED,
            o => {
                let (i, j) = (c as i64 % w, c as i64 / w);
                visible_state(units, o, start.anchors[o as usize], i, j)
            }
        })
        .collect();
    for (c, s) in start.seeds {
        states[c as usize] = CellState { changed: 0, ..s };
    }
    let stamps: Vec<u32> = (0..states.len())
        .into_par_iter()
        .map(|c| {
            let (i, j) = (c as i64 % w, c as i64 / w);
            match on_frontier(mask, &start.owners, &states, (w, h), (i, j)) {
                true => activation(gw, gh, &states[c], i, j) + 1,
                false => 0,
            }
        })
        .collect();
    for (s, &t) in states.iter_mut().zip(&stamps) {
        s.changed = (t != 0) as u32;
    }
    (states, start.owners, stamps)
}

/// The seeded states (cell index, state), one per seeded cell, ascending: each agent seeds
/// the cell its position rounds to ([`Frame::clamped_cell`]) unless it is blocked, and each
/// free neighbour of that cell whose centre it sees, with itself as the anchor; an agent
/// outside the grid's rectangle starts from the nearest point of it, the distance to it
/// added. Where seeds meet in a cell the lower `(dist, owner)` keeps it.
///
/// The neighbours are seeded so that agents sharing a cell (a cluster) each keep the cells
/// next to them they are nearest to: with one state per cell, an agent that loses its own
/// cell would otherwise own nothing, where the CPU labels (which settle every cell that
/// sees its Euclidean-nearest agent exactly) give it its neighbourhood.
pub fn seeds(
    frame: &Frame,
    mask: &Mask,
    units: &Units,
    positions: &[DVec2],
) -> Vec<(u32, CellState)> {
    let (w, h) = (frame.grid.width, frame.grid.height);
    let lo = DVec2::splat(-0.5);
    let hi = DVec2::new(w as f64 - 0.5, h as f64 - 0.5);
    let mut out: Vec<(u32, CellState)> = Vec::new();
    for (k, &p) in positions.iter().enumerate() {
        let (i, j) = frame.clamped_cell(p);
        if mask.blocked(i as i64, j as i64) {
            continue;
        }
        let raw = frame.to_grid(p);
        let anchor = raw.clamp(lo, hi);
        let g = units.from_metres(((raw - anchor) * frame.cell_size()).length());
        let (ax, ay) = (to_fixed(anchor.x, w), to_fixed(anchor.y, h));
        for (di, dj) in std::iter::once((0, 0)).chain(NEIGHBOURS) {
            let (ni, nj) = (i as i64 + di, j as i64 + dj);
            let inside = (0..w as i64).contains(&ni) && (0..h as i64).contains(&nj);
            if !inside || mask.blocked(ni, nj) {
                continue;
            }
            let (cx, cy) = (centre(ni), centre(nj));
            if (di, dj) != (0, 0) && !visible(mask, ax, ay, cx, cy) {
                continue;
            }
            let s = CellState {
                dist: add(g, units.len(ax, ay, cx, cy)),
                owner: k as u32,
                ax,
                ay,
                g,
                fx: NONE,
                fy: NONE,
                changed: 1,
            };
            out.push((nj as u32 * w + ni as u32, s));
        }
    }
    out.sort_by_key(|(c, s)| (*c, s.key()));
    out.dedup_by_key(|(c, _)| *c);
    out
}

#[cfg(test)]
mod tests {
    use super::super::{relax_all, relax_cell};
    use super::*;
    use crate::world::{Grid, World};

    fn frame(w: u32, h: u32) -> Frame {
        Frame::new(
            World::new(0.0, 0.0, 10.0, 10.0).unwrap(),
            Grid::new(w, h).unwrap(),
        )
        .unwrap()
    }

    fn xorshift(seed: u64) -> impl FnMut() -> u64 {
        let mut x = seed | 1;
        move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        }
    }

    /// Random walls (short horizontal and vertical runs), agents at random, a few on blocked
    /// cells, sharing cells and outside the grid.
    fn case(w: u32, h: u32, seed: u64) -> (Frame, Mask, Vec<DVec2>) {
        let frame = frame(w, h);
        let mut r = xorshift(seed);
        let mut blocked = vec![false; (w * h) as usize];
        for _ in 0..(w + h) / 3 {
            let (i, j) = ((r() % w as u64) as u32, (r() % h as u64) as u32);
            let horizontal = r() & 1 == 0;
            for k in 0..(3 + r() % 8) as u32 {
                let (a, b) = if horizontal { (i + k, j) } else { (i, j + k) };
                if a < w && b < h {
                    blocked[(b * w + a) as usize] = true;
                }
            }
        }
        let mask = Mask::new(frame.grid, blocked).unwrap();
        let mut p: Vec<DVec2> = (0..12)
            .map(|_| DVec2::new((r() % 1000) as f64 / 100.0, (r() % 1000) as f64 / 100.0))
            .collect();
        p.push(p[0] + DVec2::new(0.01, 0.0));
        p.push(DVec2::new(-0.7, 3.3));
        (frame, mask, p)
    }

    /// The frontier rule loses nothing: from the final states with every cell marked changed,
    /// one more full iteration changes no unsettled cell (so the relaxation ended at a true
    /// fixed point of the rule over the unsettled cells), and the settled cells kept their
    /// line-of-sight states.
    #[test]
    fn the_frontier_start_reaches_the_full_fixed_point() {
        let mut unsettled = 0;
        for seed in 1..6 {
            let (frame, mask, p) = case(40, 31, seed * 7717);
            let units = Units::new(&frame);
            let (states, iterations, converged) = relax_all(&frame, &mask, &p);
            assert!(converged && iterations >= 1);
            let start = start(&frame, &mask, &units, &p);
            let w = frame.grid.width as i64;
            let all: Vec<CellState> = states
                .iter()
                .map(|s| CellState { changed: 1, ..*s })
                .collect();
            for (c, s) in states.iter().enumerate() {
                let (i, j) = (c as i64 % w, c as i64 / w);
                match start.owners[c] {
                    NONE => {
                        let again = relax_cell(&mask, &units, &all, w, i, j);
                        assert_eq!(again.changed, 0, "seed {seed}: cell {c} improves");
                        unsettled += !mask.blocked(i, j) as usize;
                    }
                    o => {
                        let want = visible_state(&units, o, start.anchors[o as usize], i, j);
                        assert_eq!(*s, want, "seed {seed}: settled cell {c}");
                    }
                }
            }
        }
        assert!(
            unsettled > 100,
            "{unsettled} unsettled cells: the maps test nothing"
        );
    }

    /// Without obstacles and with every agent in the grid, line of sight settles every cell:
    /// nothing starts changed, the relaxation takes one (empty) iteration, and the owners are
    /// the Euclidean-nearest agents'.
    #[test]
    fn without_obstacles_everything_is_settled() {
        let frame = frame(37, 29);
        let mask = Mask::new(frame.grid, vec![false; frame.grid.cells()]).unwrap();
        let mut r = xorshift(99);
        let p: Vec<DVec2> = (0..9)
            .map(|_| DVec2::new((r() % 1000) as f64 / 100.0, (r() % 1000) as f64 / 100.0))
            .collect();
        let units = Units::new(&frame);
        let (states, settled, stamps) = initial_states(&frame, &mask, &units, &p);
        assert!(settled.iter().all(|&o| o != NONE));
        assert!(states.iter().all(|s| s.changed == 0));
        assert!(stamps.iter().all(|&t| t == 0));
        let (_, iterations, converged) = relax_all(&frame, &mask, &p);
        assert!(converged);
        assert_eq!(iterations, 1);
        let exact = crate::labels::bucket_search::exact_labels(&frame, &p);
        assert_eq!(settled, exact);
    }
}
