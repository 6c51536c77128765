//! The world rectangle and the dense grid laid over it.
//!
//! Conventions used everywhere in the crate:
//! - lengths are metres, the world is the closed rectangle `[x0, x1] x [y0, y1]`;
//! - the grid has `width x height` cells; cell `(i, j)` (column `i`, row `j`, row 0 at `y0`)
//!   is sampled at its centre `(x0 + (i + 0.5) dx, y0 + (j + 0.5) dy)`;
//! - cells are stored row-major: index `j * width + i`.
//!
//! Accepted ranges, so that every f64 the stages compute stays finite and meaningful (the
//! README's "Bad input" section lists them with their messages):
//! - world sides from [`MIN_WORLD_SIDE`] to [`MAX_WORLD_SIDE`] m;
//! - a cell side of at least 2^-36 of the world's largest edge coordinate
//!   ([`CELL_RESOLUTION`]), so cell centres and agents are resolved to about 2^-16 of a cell;
//! - agents at most [`MAX_AGENT_REACH`] times the world's larger side outside it.

use crate::error::{Error, Result};
use glam::DVec2;

/// An axis-aligned world rectangle in metres.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct World {
    /// Left edge (m).
    pub x0: f64,
    /// Bottom edge (m).
    pub y0: f64,
    /// Right edge (m), strictly greater than `x0`.
    pub x1: f64,
    /// Top edge (m), strictly greater than `y0`.
    pub y1: f64,
}

impl World {
    /// A validated world rectangle; errors when an edge is not finite, the rectangle is
    /// empty or inverted, or a side lies outside [`MIN_WORLD_SIDE`]..=[`MAX_WORLD_SIDE`].
    pub fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Result<World> {
        let w = World { x0, y0, x1, y1 };
        w.validate()?;
        Ok(w)
    }

    /// Checks the invariants documented on [`World::new`].
    pub fn validate(&self) -> Result<()> {
        let World { x0, y0, x1, y1 } = *self;
        if ![x0, y0, x1, y1].iter().all(|v| v.is_finite()) {
            return Err(Error::InvalidWorld(format!(
                "edges must be finite, got x0={x0}, y0={y0}, x1={x1}, y1={y1}"
            )));
        }
        if x1 <= x0 || y1 <= y0 {
            return Err(Error::InvalidWorld(format!(
                "need x0 < x1 and y0 < y1, got x0={x0}, y0={y0}, x1={x1}, y1={y1}"
            )));
        }
        let (w, h) = (self.width(), self.height());
        if !(w.min(h) >= MIN_WORLD_SIDE && w.max(h) <= MAX_WORLD_SIDE) {
            return Err(Error::InvalidWorld(format!(
                "sides {w} x {h} m: each side must be {MIN_WORLD_SIDE:e} to {MAX_WORLD_SIDE:e} m \
                 (choose other units)"
            )));
        }
        Ok(())
    }

    /// The larger side (m): the unit of [`MAX_AGENT_REACH`].
    pub fn size(&self) -> f64 {
        self.width().max(self.height())
    }

    /// The largest magnitude of an edge coordinate (m).
    fn extent(&self) -> f64 {
        [self.x0, self.y0, self.x1, self.y1]
            .into_iter()
            .fold(0.0, |m, v| m.max(v.abs()))
    }

    /// Width in metres.
    pub fn width(&self) -> f64 {
        self.x1 - self.x0
    }

    /// Height in metres.
    pub fn height(&self) -> f64 {
        self.y1 - self.y0
    }

    /// The centre of the rectangle.
    pub fn centre(&self) -> DVec2 {
        DVec2::new(0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1))
    }

    /// Whether `p` lies in the closed rectangle.
    pub fn contains(&self, p: DVec2) -> bool {
        p.x >= self.x0 && p.x <= self.x1 && p.y >= self.y0 && p.y <= self.y1
    }
}

/// The number of grid cells along each axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Grid {
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
}

/// Largest supported side, so that cell indices, fixed-point moments and `i * i` fit the
/// integer widths the reduction uses (see [`crate::integrals`]).
pub const MAX_GRID_SIDE: u32 = 16384;

impl Grid {
    /// A validated grid; errors on a zero side or a side above [`MAX_GRID_SIDE`].
    pub fn new(width: u32, height: u32) -> Result<Grid> {
        let g = Grid { width, height };
        g.validate()?;
        Ok(g)
    }

    /// Checks the invariants documented on [`Grid::new`].
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 {
            return Err(Error::InvalidGrid(format!(
                "grid {}x{} has a zero side",
                self.width, self.height
            )));
        }
        if self.width > MAX_GRID_SIDE || self.height > MAX_GRID_SIDE {
            return Err(Error::InvalidGrid(format!(
                "grid {}x{} exceeds the largest supported side {MAX_GRID_SIDE}",
                self.width, self.height
            )));
        }
        Ok(())
    }

    /// Total number of cells.
    pub fn cells(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// Smallest world side (m). With at most [`MAX_GRID_SIDE`] cells a side, cell areas and
/// squared distances stay normal f64 numbers.
pub const MIN_WORLD_SIDE: f64 = 1e-100;

/// Largest world side (m). Squared distances over [`MAX_AGENT_REACH`] world sizes, summed over
/// every cell of the largest grid, stay below the largest f64 with a wide margin.
pub const MAX_WORLD_SIDE: f64 = 1e100;

/// A cell side must be at least this fraction of the world's largest edge coordinate, so that
/// f64 cell centres (and agents within [`MAX_AGENT_REACH`]) are resolved to about 2^-16 of a
/// cell: a 10 m world at 1e17 m from the origin would put several cell centres on one number.
pub const CELL_RESOLUTION: f64 = 1.0 / (1u64 << 36) as f64;

/// How far outside the world an agent may lie, in multiples of the world's larger side
/// ([`World::size`]). Beyond it squared distances to the grid lose the sub-cell resolution
/// the labels need (and, at about 1e154 m, overflow f64): such input is almost always a
/// units mistake, and [`validate_agents`] refuses it with [`Error::AgentTooFar`].
pub const MAX_AGENT_REACH: f64 = 1024.0;

/// A world and a grid together: the sampling frame every stage shares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// The world rectangle (m).
    pub world: World,
    /// The grid laid over it.
    pub grid: Grid,
}

impl Frame {
    /// Validates both parts, and that the cells are resolved at the world's coordinates
    /// ([`CELL_RESOLUTION`]).
    pub fn new(world: World, grid: Grid) -> Result<Frame> {
        world.validate()?;
        grid.validate()?;
        let frame = Frame { world, grid };
        let cell = frame.cell_size();
        if cell.min_element() < CELL_RESOLUTION * world.extent() {
            return Err(Error::InvalidWorld(format!(
                "cells of {} x {} m are too small to resolve at coordinates as large as {} m \
                 (a cell side must be at least 2^-36 of the largest edge coordinate); \
                 shift the world nearer the origin or use a coarser grid",
                cell.x,
                cell.y,
                world.extent()
            )));
        }
        Ok(frame)
    }

    /// Cell width and height in metres.
    pub fn cell_size(&self) -> DVec2 {
        DVec2::new(
            self.world.width() / self.grid.width as f64,
            self.world.height() / self.grid.height as f64,
        )
    }

    /// Area of one cell in square metres.
    pub fn cell_area(&self) -> f64 {
        let s = self.cell_size();
        s.x * s.y
    }

    /// Centre of cell `(i, j)` in metres.
    pub fn cell_centre(&self, i: u32, j: u32) -> DVec2 {
        let s = self.cell_size();
        DVec2::new(
            self.world.x0 + (i as f64 + 0.5) * s.x,
            self.world.y0 + (j as f64 + 0.5) * s.y,
        )
    }

    /// Position in continuous grid coordinates: cell `(i, j)`'s centre maps to `(i, j)`.
    pub fn to_grid(&self, p: DVec2) -> DVec2 {
        let s = self.cell_size();
        DVec2::new(
            (p.x - self.world.x0) / s.x - 0.5,
            (p.y - self.world.y0) / s.y - 0.5,
        )
    }

    /// The grid cell nearest to `p`, clamped into the grid (agents outside the world seed
    /// from the border cell nearest to them).
    pub fn clamped_cell(&self, p: DVec2) -> (u32, u32) {
        let g = self.to_grid(p);
        let i = g.x.round().clamp(0.0, (self.grid.width - 1) as f64) as u32;
        let j = g.y.round().clamp(0.0, (self.grid.height - 1) as f64) as u32;
        (i, j)
    }
}

/// Checks agent positions for `world`: at least one, all finite ([`validate_positions`]),
/// and none more than [`MAX_AGENT_REACH`] world sizes outside the world.
pub fn validate_agents(world: &World, positions: &[DVec2]) -> Result<()> {
    validate_positions(positions)?;
    let reach = MAX_AGENT_REACH * world.size();
    let inside = |v: f64, lo: f64, hi: f64| v >= lo - reach && v <= hi + reach;
    for (index, p) in positions.iter().enumerate() {
        if !(inside(p.x, world.x0, world.x1) && inside(p.y, world.y0, world.y1)) {
            return Err(Error::AgentTooFar {
                index,
                x: p.x,
                y: p.y,
                reach,
            });
        }
    }
    Ok(())
}

/// [`validate_agents`] and the largest `f(p)` over the agents, in one pass over the
/// positions, on every core for many agents (at a million agents the checks were three
/// sequential passes, 3% of a step). The error, if any, is [`validate_agents`]'s own (the
/// first offending agent): a failed pass hands over to it.
pub(crate) fn validate_agents_with_max(
    world: &World,
    positions: &[DVec2],
    f: impl Fn(DVec2) -> f64 + Sync,
) -> Result<f64> {
    use rayon::prelude::*;
    let reach = MAX_AGENT_REACH * world.size();
    let inside = |v: f64, lo: f64, hi: f64| v.is_finite() & (v >= lo - reach) & (v <= hi + reach);
    // Lane `k` of four takes the positions at `k` mod 4: four independent chains the
    // compiler keeps in vectors (one running maximum was a chain of dependent `maxsd`s, 1.7
    // ms a step at a million agents on one thread, session 17).
    let chunk = |ps: &[DVec2]| {
        let (mut ok, mut m) = ([true; 4], [0.0f64; 4]);
        let mut take = |k: usize, p: DVec2| {
            ok[k] &= inside(p.x, world.x0, world.x1) & inside(p.y, world.y0, world.y1);
            // A plain compare: with every position finite (else `ok` is false and the
            // largest is not used) `f` is not NaN.
            let v = f(p);
            m[k] = if v > m[k] { v } else { m[k] };
        };
        let quads = ps.chunks_exact(4);
        let rest = quads.remainder();
        for q in quads {
            for (k, &p) in q.iter().enumerate() {
                take(k, p);
            }
        }
        for &p in rest {
            take(0, p);
        }
        let largest = m.iter().fold(0.0f64, |a, &v| if v > a { v } else { a });
        (ok.iter().all(|&o| o), largest)
    };
    let both = |a: (bool, f64), b: (bool, f64)| (a.0 & b.0, a.1.max(b.1));
    let (ok, largest) = if positions.len() < crate::parallel::SMALL_WORK {
        chunk(positions)
    } else {
        positions
            .par_chunks(1 << 14)
            .map(chunk)
            .reduce(|| (true, 0.0), both)
    };
    if !ok || positions.is_empty() {
        validate_agents(world, positions)?;
    }
    Ok(largest)
}

/// Checks agent positions: at least one, all finite.
pub fn validate_positions(positions: &[DVec2]) -> Result<()> {
    if positions.is_empty() {
        return Err(Error::NoAgents);
    }
    for (index, p) in positions.iter().enumerate() {
        if !p.x.is_finite() || !p.y.is_finite() {
            return Err(Error::NonFiniteAgent {
                index,
                x: p.x,
                y: p.y,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Agent counts from 1 to 9 (whole lanes of four and each remainder) and one past the
    /// parallel threshold, with the farthest agent, then a bad one (too far, NaN, infinite),
    /// at each place in turn: the lanes' largest is the plain maximum, and every bad agent
    /// is found, with [`validate_agents`]'s error and index.
    #[test]
    fn the_lanes_find_the_largest_and_every_bad_agent() {
        let world = World::new(-1.0, 2.0, 3.0, 5.0).unwrap();
        let f = |p: DVec2| (p.x - 1.0).abs() + (p.y - 3.5).abs();
        let too_far = world.x1 + 2.0 * MAX_AGENT_REACH * world.size();
        for n in (1..=9).chain([crate::parallel::SMALL_WORK + 5]) {
            let spread: Vec<DVec2> = (0..n)
                .map(|k| DVec2::new(-1.0 + (k % 7) as f64 * 0.5, 2.0 + (k % 5) as f64 * 0.5))
                .collect();
            let places = if n < 10 {
                (0..n).collect()
            } else {
                vec![0, 1, 2, 3, 4, n - 5, n - 1]
            };
            for &k in &places {
                let mut ps = spread.clone();
                ps[k] = DVec2::new(40.0, -30.0);
                let plain = ps.iter().map(|&p| f(p)).fold(0.0, f64::max);
                assert_eq!(
                    validate_agents_with_max(&world, &ps, f).unwrap(),
                    plain,
                    "n {n}, k {k}"
                );
                for bad in [
                    DVec2::new(too_far, 3.0),
                    DVec2::new(0.0, f64::NAN),
                    DVec2::new(f64::INFINITY, 3.0),
                ] {
                    ps[k] = bad;
                    let got = validate_agents_with_max(&world, &ps, f).unwrap_err();
                    let want = validate_agents(&world, &ps).unwrap_err();
                    assert_eq!(got.to_string(), want.to_string(), "n {n}, k {k}");
                    assert!(got.to_string().contains(&format!("{k}")), "{got}");
                }
            }
        }
    }
}
