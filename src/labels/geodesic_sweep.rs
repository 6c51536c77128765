//! The CPU twin of `shaders/geodesic.wgsl`: geodesic labels by a synchronous (Jacobi)
//! relaxation, in the very integer arithmetic the shader uses, so both give the same labels
//! bit for bit.
//!
//! Inputs: the frame, the blocked-cell [`Mask`], agent positions (m), an optional range (m).
//! Outputs: [`Sweep`]: the owner, the path length (integer units, [`Units`]) and the first
//! path bend of every cell, the number of iterations and whether it converged.
//!
//! The rule is the one of [`super::geodesic`] (a cell holds `(dist, owner, anchor, g)`; a
//! neighbour's anchor is inherited when visible, else the best convex corner of the
//! neighbour's cell visible from both, else the neighbour's centre; ties `(dist, owner)`
//! lexicographic, the first strictly better candidate in the fixed neighbour order wins),
//! applied to every cell at once from the previous iteration's states (ping-pong) until no
//! cell changes. Only neighbours that changed in the previous iteration are looked at: an
//! unchanged neighbour offers the candidate it offered before, which the cell already held
//! or beat, so skipping it changes nothing.
//!
//! Start ([`start`], `labels/geodesic_sweep/start.rs`): the cells whose Euclidean-nearest
//! agent sees them are settled by line of sight (the CPU labeller's shortcut), the agents'
//! own seeds fill the rest they reach; the settled cells are final, and only the frontier
//! (held cells next to an unsettled free cell held by someone else or nobody) starts
//! `changed`: the relaxation walks the shadows behind obstacles only, the iterations about
//! the depth of the deepest shadow.
//!
//! Arithmetic ([`Units`]): points are fixed-point grid coordinates, 1/[`SUB`] of a cell,
//! shifted by half a cell so every coordinate is non-negative (grid lines are multiples of
//! `SUB`, cell centres `SUB k + SUB/2`; agents are rounded to the nearest sub-unit); lengths
//! are integers, 1/[`LEN_PER_CELL`] of the larger cell side, from an exact 64-bit integer
//! square root; sums saturate. Line of sight ([`visible`]) is `Mask::visible`'s grid walk with
//! every crossing compared exactly by cross-multiplication, so for corners and cell centres
//! it agrees with `Mask::visible` (tested), and for agents it is exact for the rounded point.
//!
//! Against the Dijkstra order of [`super::geodesic`] the fixed point can differ at near-ties:
//! where two candidates are equally long to within rounding, the order decides which anchor
//! a cell keeps, and that anchor then propagates. `tests/geodesic_gpu.rs` counts such cells
//! and bounds their distance gap by [`NEAR_TIE_CELLS`].
//!
//! Termination: every change strictly lowers a cell's `(dist, owner)`, so the relaxation
//! ends; [`Sweep::converged`] is false only if it ran into [`iteration_bound`].

use super::NO_LABEL;
use crate::obstacles::Mask;
use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;

mod start;
pub use start::{activation, initial_states, on_frontier, seeds, start, visible_state, Start};

/// Fixed-point sub-units per cell side for points.
pub const SUB: u32 = 64;
/// Length units per larger cell side.
pub const LEN_PER_CELL: f64 = 256.0;
/// The `first` (and unreached `dist`/`owner`) value meaning "none".
pub const NONE: u32 = u32::MAX;
/// The largest distance a sum saturates to (one below [`NONE`]).
pub const SATURATED: u32 = u32::MAX - 1;
/// Near-ties: where the twin's owner differs from the Dijkstra labels', the two paths'
/// lengths differ by at most this many cells (measured by `tests/geodesic_gpu.rs`).
pub const NEAR_TIE_CELLS: f64 = 0.5;

/// One cell's state, as the shader stores it (8 words).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct CellState {
    /// Path length in [`Units`]; [`NONE`] while unreached.
    pub dist: u32,
    /// The owning agent, [`NONE`] while unreached.
    pub owner: u32,
    /// The anchor (fixed-point grid coordinates).
    pub ax: u32,
    pub ay: u32,
    /// Path length from the owner to the anchor.
    pub g: u32,
    /// The first anchor after the owner, [`NONE`] while the anchor is the owner.
    pub fx: u32,
    pub fy: u32,
    /// 1 when the state changed in the iteration that wrote it.
    pub changed: u32,
}

impl CellState {
    /// A cell no agent has reached.
    pub const UNREACHED: CellState = CellState {
        dist: NONE,
        owner: NONE,
        ax: 0,
        ay: 0,
        g: NONE,
        fx: NONE,
        fy: NONE,
        changed: 0,
    };

    fn key(&self) -> (u32, u32) {
        (self.dist, self.owner)
    }

    /// The first bend of a path that leaves this state's anchor for the anchor `(x, y)`.
    fn first_with(&self, x: u32, y: u32) -> (u32, u32) {
        if self.fx == NONE {
            (x, y)
        } else {
            (self.fx, self.fy)
        }
    }
}

/// The integer metric: per-axis weights of the cell sides (the larger is 1024) and the
/// metres of one length unit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Units {
    /// Weight of a sub-unit along x and y.
    pub wx: u32,
    pub wy: u32,
    /// Metres per length unit.
    pub metres: f64,
}

impl Units {
    pub fn new(frame: &Frame) -> Units {
        let c = frame.cell_size();
        let s = c.max_element();
        let w = |v: f64| ((v / s * 1024.0).round() as u32).clamp(1, 1024);
        Units {
            wx: w(c.x),
            wy: w(c.y),
            metres: s / LEN_PER_CELL,
        }
    }

    /// Length units between two fixed-point points: the exact integer square root of the
    /// weighted squared offset (at most 2^61), rounded to units.
    #[inline]
    pub fn len(&self, ax: u32, ay: u32, bx: u32, by: u32) -> u32 {
        let a = ax.abs_diff(bx) as u64 * self.wx as u64;
        let b = ay.abs_diff(by) as u64 * self.wy as u64;
        ((((a * a + b * b).isqrt()) + 128) >> 8) as u32
    }

    /// A distance in metres as units, saturating (for ranges and agents outside the grid).
    pub fn from_metres(&self, d: f64) -> u32 {
        (d / self.metres).round().min(SATURATED as f64) as u32
    }
}

/// `a + b`, saturating at [`SATURATED`].
#[inline]
pub fn add(a: u32, b: u32) -> u32 {
    a.saturating_add(b).min(SATURATED)
}

/// A grid coordinate (cell centres at integers) as a fixed-point coordinate, clamped into
/// `[0, SUB * cells]`.
pub fn to_fixed(x: f64, cells: u32) -> u32 {
    ((x + 0.5) * SUB as f64)
        .round()
        .clamp(0.0, (SUB * cells) as f64) as u32
}

/// A fixed-point coordinate back in grid coordinates.
pub fn from_fixed(x: u32) -> f64 {
    x as f64 / SUB as f64 - 0.5
}

/// Fixed-point centre of cell index `i`.
#[inline]
fn centre(i: i64) -> u32 {
    (i as u32) * SUB + SUB / 2
}

/// Whether the segment between two fixed-point points is visible: `Mask::visible`'s walk
/// (see `obstacles/mask.rs`), each crossing ordered exactly by cross-multiplication.
pub fn visible(mask: &Mask, ax: u32, ay: u32, bx: u32, by: u32) -> bool {
    let s = SUB as i64;
    let (ax, ay, bx, by) = (ax as i64, ay as i64, bx as i64, by as i64);
    let (dx, dy) = (bx - ax, by - ay);
    let on_x = dx == 0 && ax % s == 0;
    let on_y = dy == 0 && ay % s == 0;
    let blocked_piece = |i: i64, j: i64| {
        if on_x {
            mask.blocked(i - 1, j) && mask.blocked(i, j)
        } else if on_y {
            mask.blocked(i, j - 1) && mask.blocked(i, j)
        } else {
            mask.blocked(i, j)
        }
    };
    if dx == 0 && dy == 0 {
        return !blocked_piece(ax.div_euclid(s), ay.div_euclid(s));
    }
    // Per axis: the cell before the first crossing, the step, the offset from `a` to the next
    // grid line (0 when `a` is on one), the reach |d| and the next line's index.
    let axis = |a: i64, d: i64, along: bool| -> (i64, i64, i64, i64, bool) {
        if along || d == 0 {
            return (a.div_euclid(s), 0, 0, 0, false);
        }
        if d > 0 {
            let line = (a + s - 1).div_euclid(s);
            (line - 1, 1, line * s - a, line, true)
        } else {
            let line = a.div_euclid(s);
            (line, -1, a - line * s, line, true)
        }
    };
    let (mut i, sx, mut ex, mut ux, x_moves) = axis(ax, dx, on_x);
    let (mut j, sy, mut ey, mut uy, y_moves) = axis(ay, dy, on_y);
    let (rx, ry) = (dx.abs(), dy.abs());
    let mut ended_at_b = false;
    loop {
        let x_ok = x_moves && ex <= rx;
        let y_ok = y_moves && ey <= ry;
        if !x_ok && !y_ok {
            return ended_at_b || !blocked_piece(i, j);
        }
        // tx = ex / rx against ty = ey / ry.
        let (x_here, y_here) = match (x_ok, y_ok) {
            (true, true) => {
                let (l, r) = (ex * ry, ey * rx);
                (l <= r, r <= l)
            }
            (x, y) => (x, y),
        };
        let at_start = x_here && ex == 0 || y_here && ey == 0;
        if !at_start && blocked_piece(i, j) {
            return false;
        }
        let corner = if on_x {
            Some((ax / s, uy))
        } else if on_y {
            Some((ux, ay / s))
        } else if x_here && y_here {
            Some((ux, uy))
        } else {
            None
        };
        if let Some((u, v)) = corner {
            if mask.corner_blocked(u, v) {
                return false;
            }
        }
        ended_at_b = x_here && ex == rx || y_here && ey == ry;
        if x_here {
            i += sx;
            ex += s;
            ux += sx;
        }
        if y_here {
            j += sy;
            ey += s;
            uy += sy;
        }
    }
}

/// The neighbour offsets in the order candidates are taken (the first strictly better wins):
/// the CPU propagation's order.
pub use super::geodesic::NEIGHBOURS;

/// The candidate neighbour `s` (in cell `(ci, cj)`) offers the cell whose centre is `(tx, ty)`,
/// when it may beat `best`.
#[allow(clippy::too_many_arguments)]
fn candidate(
    mask: &Mask,
    units: &Units,
    s: &CellState,
    ci: i64,
    cj: i64,
    tx: u32,
    ty: u32,
    best: (u32, u32),
) -> Option<CellState> {
    let direct = add(s.g, units.len(s.ax, s.ay, tx, ty));
    if (direct, s.owner) >= best {
        return None;
    }
    if visible(mask, s.ax, s.ay, tx, ty) {
        return Some(CellState {
            dist: direct,
            changed: 1,
            ..*s
        });
    }
    let mut corner: Option<CellState> = None;
    for (u, v) in [(ci, cj), (ci + 1, cj), (ci, cj + 1), (ci + 1, cj + 1)] {
        if !mask.convex_corner(u, v) {
            continue;
        }
        let (qx, qy) = (u as u32 * SUB, v as u32 * SUB);
        let g = add(s.g, units.len(s.ax, s.ay, qx, qy));
        let dist = add(g, units.len(qx, qy, tx, ty));
        if corner.is_some_and(|b| b.dist <= dist) {
            continue;
        }
        if visible(mask, qx, qy, tx, ty) && visible(mask, s.ax, s.ay, qx, qy) {
            let (fx, fy) = s.first_with(qx, qy);
            corner = Some(CellState {
                dist,
                owner: s.owner,
                ax: qx,
                ay: qy,
                g,
                fx,
                fy,
                changed: 1,
            });
        }
    }
    let cand = corner.unwrap_or_else(|| {
        let (cx, cy) = (centre(ci), centre(cj));
        let (fx, fy) = s.first_with(cx, cy);
        CellState {
            dist: add(s.dist, units.len(cx, cy, tx, ty)),
            owner: s.owner,
            ax: cx,
            ay: cy,
            g: s.dist,
            fx,
            fy,
            changed: 1,
        }
    });
    (cand.key() < best).then_some(cand)
}

/// One cell's next state from the previous iteration's states `src` (the shader's `relax`).
pub fn relax_cell(
    mask: &Mask,
    units: &Units,
    src: &[CellState],
    w: i64,
    ni: i64,
    nj: i64,
) -> CellState {
    let own = src[(nj * w + ni) as usize];
    let mut best = CellState { changed: 0, ..own };
    if mask.blocked(ni, nj) {
        return best;
    }
    let (tx, ty) = (centre(ni), centre(nj));
    for (di, dj) in NEIGHBOURS {
        let (ci, cj) = (ni + di, nj + dj);
        if mask.blocked(ci, cj) || di != 0 && dj != 0 && mask.corner_blocked_between(ci, cj, ni, nj)
        {
            continue;
        }
        let s = &src[(cj * w + ci) as usize];
        if s.changed == 0 {
            continue;
        }
        if let Some(c) = candidate(mask, units, s, ci, cj, tx, ty, best.key()) {
            best = c;
        }
    }
    best
}

/// The documented iteration bound: twice the free cells plus the grid's perimeter (a path
/// visits each free cell at most once; the factor 2 leaves room for improvements).
pub fn iteration_bound(mask: &Mask) -> u32 {
    let g = mask.grid();
    let free = mask.blocked_cells().iter().filter(|&&b| !b).count() as u64;
    (2 * free + 2 * (g.width + g.height) as u64).min(u32::MAX as u64) as u32
}

/// The result of a relaxation.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    /// Owner of every cell, [`NO_LABEL`] for blocked, unreached and out-of-range cells.
    pub labels: Vec<u32>,
    /// Path length in units ([`Units::metres`] each), [`NONE`] where unlabelled.
    pub dist: Vec<u32>,
    /// The first path bend (grid coordinates), NaN for a straight path or no label.
    pub first: Vec<DVec2>,
    /// Iterations run, the last one (the first after the last frontier cell joined,
    /// [`activation`], that changed nothing) included, when converged.
    pub iterations: u32,
    /// Whether the relaxation ended before [`iteration_bound`].
    pub converged: bool,
    /// Metres per distance unit.
    pub metres: f64,
}

impl Sweep {
    /// Cell `c`'s path length in metres, infinite where unlabelled.
    pub fn distance(&self, c: usize) -> f64 {
        match self.dist[c] {
            NONE => f64::INFINITY,
            d => d as f64 * self.metres,
        }
    }
}

/// The range in units, rounded down (cells farther are unlabelled), [`SATURATED`] without
/// one.
pub fn range_units(units: &Units, range: Option<f64>) -> u32 {
    range.map_or(SATURATED, |r| {
        (r / units.metres).floor().min(SATURATED as f64) as u32
    })
}

/// The labels of `states` (the shader's `finish`): owners within `limit` units.
pub fn finish(
    states: &[CellState],
    limit: u32,
    iterations: u32,
    converged: bool,
    metres: f64,
) -> Sweep {
    let kept = |s: &CellState| s.owner != NONE && s.dist <= limit;
    let first = |s: &CellState| match (kept(s), s.fx) {
        (true, x) if x != NONE => DVec2::new(from_fixed(s.fx), from_fixed(s.fy)),
        _ => DVec2::NAN,
    };
    Sweep {
        labels: states
            .iter()
            .map(|s| if kept(s) { s.owner } else { NO_LABEL })
            .collect(),
        dist: states
            .iter()
            .map(|s| if kept(s) { s.dist } else { NONE })
            .collect(),
        first: states.iter().map(first).collect(),
        iterations,
        converged,
        metres,
    }
}

/// The relaxation's final states, its iteration count (the last iteration, the first after
/// the last frontier cell joined that changed nothing, included, when converged) and whether
/// it converged: what the shader leaves on the device. Iteration `k` relaxes the cells next
/// to those stamped `k` (changed in iteration `k - 1`, or frontier cells joining now).
pub fn relax_all(frame: &Frame, mask: &Mask, positions: &[DVec2]) -> (Vec<CellState>, u32, bool) {
    let units = Units::new(frame);
    let w = frame.grid.width as i64;
    let (mut src, settled, mut stamps) = initial_states(frame, mask, &units, positions);
    let last = stamps.iter().max().map_or(0, |&t| t.saturating_sub(1));
    let mut dst = src.clone();
    let bound = iteration_bound(mask);
    let mut iterations = 0;
    let converged = loop {
        if iterations >= bound {
            break false;
        }
        iterations += 1;
        let k = iterations;
        // Changed in iteration k - 1: stamped k (by the last iteration, or joining now).
        src.par_iter_mut()
            .zip(&stamps)
            .for_each(|(s, &t)| s.changed = (t == k) as u32);
        dst.par_chunks_mut(w as usize)
            .enumerate()
            .for_each(|(j, row)| {
                for (i, out) in row.iter_mut().enumerate() {
                    let c = j * w as usize + i;
                    *out = match settled[c] {
                        // Settled by line of sight: final (see `start`).
                        NONE => relax_cell(mask, &units, &src, w, i as i64, j as i64),
                        _ => CellState {
                            changed: 0,
                            ..src[c]
                        },
                    };
                }
            });
        std::mem::swap(&mut src, &mut dst);
        stamps
            .par_iter_mut()
            .zip(&src)
            .filter(|(_, s)| s.changed != 0)
            .for_each(|(t, _)| *t = k + 1);
        if k > last && !src.par_iter().any(|s| s.changed != 0) {
            break true;
        }
    };
    (src, iterations, converged)
}

/// Geodesic labels by the Jacobi relaxation (see the module docs).
pub fn labels(frame: &Frame, mask: &Mask, positions: &[DVec2], range: Option<f64>) -> Sweep {
    let units = Units::new(frame);
    let (states, iterations, converged) = relax_all(frame, mask, positions);
    finish(
        &states,
        range_units(&units, range),
        iterations,
        converged,
        units.metres,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::Grid;

    /// A pseudo-random mask of `w x h` with about a third of the cells blocked.
    fn random_mask(w: u32, h: u32, seed: u64) -> Mask {
        let mut x = seed | 1;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let blocked = (0..w * h).map(|_| next() % 3 == 0).collect();
        Mask::new(Grid::new(w, h).unwrap(), blocked).unwrap()
    }

    /// The fixed-point walk agrees with `Mask::visible` between every pair of cell centres
    /// and corners (where that one is exact) on random masks.
    #[test]
    fn visible_agrees_with_the_mask_walk_on_centres_and_corners() {
        let (w, h) = (7u32, 6u32);
        let mut points = Vec::new();
        for v in 0..=h {
            for u in 0..=w {
                points.push((u * SUB, v * SUB));
                if u < w && v < h {
                    points.push((u * SUB + SUB / 2, v * SUB + SUB / 2));
                }
            }
        }
        let mut checked = 0;
        for seed in 1..4 {
            let mask = random_mask(w, h, seed * 7919);
            for &(ax, ay) in &points {
                for &(bx, by) in &points {
                    let expect = mask.visible(
                        DVec2::new(from_fixed(ax), from_fixed(ay)),
                        DVec2::new(from_fixed(bx), from_fixed(by)),
                    );
                    assert_eq!(
                        visible(&mask, ax, ay, bx, by),
                        expect,
                        "({ax},{ay})->({bx},{by}) seed {seed}"
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 10_000);
    }

    #[test]
    fn lengths_are_exact_integer_roots() {
        let units = Units {
            wx: 1024,
            wy: 1024,
            metres: 1.0 / 256.0,
        };
        // One cell along an axis is 256 units; a 3-4-5 triangle of cells is 5 cells.
        assert_eq!(units.len(0, 0, SUB, 0), 256);
        assert_eq!(units.len(0, 0, 3 * SUB, 4 * SUB), 5 * 256);
        let diagonal = units.len(SUB * 16384, 0, 0, SUB * 16384);
        assert!(diagonal.abs_diff((16384.0 * 256.0 * 2f64.sqrt()).round() as u32) <= 1);
    }
}
