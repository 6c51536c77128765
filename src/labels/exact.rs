//! The exact metric of the GPU's certified labels, and the f32 error bound that decides when
//! it is needed.
//!
//! Input: the frame and the f64 agent positions. Output ([`ExactFrame`]): every agent's and
//! every cell centre's coordinates in 64-bit fixed point, from which the shaders compute
//! squared distances exactly (128-bit integers), plus the f32 error bound's parameters.
//!
//! The fixed-point unit is `2^unit_exp` metres with `unit_exp` chosen so that the largest
//! coordinate that matters, `R`, stays below `2^62` units: every f64 coordinate of magnitude at
//! least `R / 2^9` is then represented exactly (53 mantissa bits), smaller ones to within half
//! a unit (`R * 2^-63`). Cell centres are the CPU's own f64 values (`Frame::cell_centre`), so
//! the exact squared distance is that between the very points the CPU compares, without its
//! rounding: the two backends can only disagree where two agents' distances agree to about
//! 1e-16 relative. Agents that cannot be the nearest to any cell (farther from the world than
//! twice the largest distance from the best-placed agent to a world corner) do not widen `R`;
//! their fixed coordinates are clamped and never compared exactly.
//!
//! The shaders first compare f32 squared distances in the normalised metric
//! `(ox * metric.x)^2 + (oy * metric.y)^2` (offsets in cells, the larger cell side scaled to
//! 1), each with the bound [`err_bound`] on its difference from the exact value; only
//! candidates whose intervals overlap are compared exactly.

use crate::error::{Error, Result};
use crate::pow2::{exponent_above, scale_pow2};
use crate::world::Frame;
use glam::DVec2;

/// Agents farther than this many cells from grid cell (0, 0) are refused on the GPU: their
/// f32 squared distances would leave the range the error bound is derived for.
pub const MAX_GRID_COORDINATE: f64 = (1u64 << 50) as f64;

/// Fixed-point coordinates and f32 error parameters for one step.
#[derive(Clone, Debug)]
pub struct ExactFrame {
    /// log2 of the fixed-point unit (m).
    pub unit_exp: i32,
    /// Each agent's (x, y) in units; clamped for agents that cannot be nearest to a cell.
    pub agents: Vec<[i64; 2]>,
    /// Whether each agent can be the nearest to some cell (only those widen `R`).
    pub relevant: Vec<bool>,
    /// The x of every column's cell centre, then the y of every row's, in units.
    pub centres: Vec<i64>,
    /// Grid width (columns before rows in `centres`).
    pub width: u32,
    /// The f32 metric: cell sides divided by the larger one.
    pub metric: [f32; 2],
    /// The error bound's constant position magnitude (cells): 1 plus the f64 rounding of
    /// the world's coordinates relative to the cell, scaled to f32's epsilon.
    pub g_floor: f32,
}

impl ExactFrame {
    /// The fixed-point frame for `positions` (finite) on `frame`; refuses agents farther
    /// than [`MAX_GRID_COORDINATE`] cells from the grid.
    pub fn new(frame: &Frame, positions: &[DVec2]) -> Result<ExactFrame> {
        let w = frame.world;
        let cell = frame.cell_size();
        for (k, &p) in positions.iter().enumerate() {
            let g = frame.to_grid(p);
            if g.abs().max_element() > MAX_GRID_COORDINATE {
                return Err(Error::BeyondGpuRange(format!(
                    "agent {k} at ({}, {}) lies {:.3e} cells from the grid, past the \
                     {MAX_GRID_COORDINATE:e} its f32 labelling reaches (use --backend cpu)",
                    p.x,
                    p.y,
                    g.abs().max_element()
                )));
            }
        }
        let corners = [
            DVec2::new(w.x0, w.y0),
            DVec2::new(w.x1, w.y0),
            DVec2::new(w.x0, w.y1),
            DVec2::new(w.x1, w.y1),
        ];
        // Every cell centre lies within `reach` of the best-placed agent.
        let reach = positions
            .iter()
            .map(|&p| {
                corners
                    .iter()
                    .map(|&c| (c - p).length())
                    .fold(0.0, f64::max)
            })
            .fold(f64::INFINITY, f64::min);
        let limit = 2.0 * reach * (1.0 + 1e-9);
        let relevant: Vec<bool> = positions
            .iter()
            .map(|&p| {
                let outside = DVec2::new(
                    (w.x0 - p.x).max(p.x - w.x1).max(0.0),
                    (w.y0 - p.y).max(p.y - w.y1).max(0.0),
                );
                outside.length() <= limit
            })
            .collect();
        let r = positions
            .iter()
            .zip(&relevant)
            .filter(|(_, &rel)| rel)
            .map(|(p, _)| p.abs().max_element())
            .chain(corners.iter().map(|c| c.abs().max_element()))
            .fold(0.0, f64::max);
        let unit_exp = exponent_above(r.max(f64::MIN_POSITIVE)) - 62;
        let max = (1i64 << 62) - 1;
        let fixed = |v: f64| (scale_pow2(v, -unit_exp).round() as i64).clamp(-max, max);
        let agents = positions.iter().map(|p| [fixed(p.x), fixed(p.y)]).collect();
        let mut centres: Vec<i64> = (0..frame.grid.width)
            .map(|i| fixed(frame.cell_centre(i, 0).x))
            .collect();
        centres.extend((0..frame.grid.height).map(|j| fixed(frame.cell_centre(0, j).y)));
        let side = cell.max_element();
        let world_cells =
            (w.x0.abs().max(w.x1.abs()) / cell.x).max(w.y0.abs().max(w.y1.abs()) / cell.y);
        Ok(ExactFrame {
            unit_exp,
            agents,
            relevant,
            centres,
            width: frame.grid.width,
            metric: [(cell.x / side) as f32, (cell.y / side) as f32],
            g_floor: (1.0 + world_cells * f64::from(f32::EPSILON)) as f32,
        })
    }

    /// The exact squared distance (units^2) from cell (i, j)'s centre to agent `k`.
    pub fn dist2(&self, i: u32, j: u32, k: u32) -> u128 {
        let a = self.agents[k as usize];
        let dx = (self.centres[i as usize] as i128 - a[0] as i128).unsigned_abs();
        let dy = (self.centres[(self.width + j) as usize] as i128 - a[1] as i128).unsigned_abs();
        dx * dx + dy * dy
    }

    /// The exact squared distance from cell (i, j)'s centre to the box `lo..=hi` (units).
    pub fn box_dist2(&self, i: u32, j: u32, lo: [i64; 2], hi: [i64; 2]) -> u128 {
        let q = [
            self.centres[i as usize],
            self.centres[(self.width + j) as usize],
        ];
        let off = |axis: usize| -> u128 {
            if q[axis] < lo[axis] {
                (lo[axis] as i128 - q[axis] as i128) as u128
            } else if q[axis] > hi[axis] {
                (q[axis] as i128 - hi[axis] as i128) as u128
            } else {
                0
            }
        };
        let (x, y) = (off(0), off(1));
        x * x + y * y
    }
}

/// Squared distance in the f32 metric from offsets in cells: the one formula for agents and
/// for boxes of agents, in the shaders as here.
pub fn dist2_offsets(ox: f32, oy: f32, metric: [f32; 2]) -> f32 {
    let dx = ox * metric[0];
    let dy = oy * metric[1];
    dx * dx + dy * dy
}

/// A bound on `|d - exact|` for an f32 squared distance `d` (normalised metric) between a
/// cell centre and agents whose f32 grid coordinates are at most `g` in magnitude (plus
/// [`ExactFrame::g_floor`]): twice the first-order error of the f32 evaluation (about
/// `2^-21 d` for the six roundings, `2^-22 sqrt(d) g` for the rounding of the coordinates).
pub fn err_bound(d: f32, g: f32) -> f32 {
    d * (1.0 / 1048576.0) + d.sqrt() * g * (1.0 / 2097152.0) + 1e-30
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Grid, World};

    #[test]
    fn world_coordinates_are_exact_and_far_agents_do_not_widen_the_unit() {
        let frame = Frame::new(
            World::new(-3.0, 1.0, 7.0, 6.0).unwrap(),
            Grid::new(40, 20).unwrap(),
        )
        .unwrap();
        let positions = [
            DVec2::new(0.1, 2.0),
            DVec2::new(6.9, 5.9),
            DVec2::new(1e12, -4e11),
        ];
        let e = ExactFrame::new(&frame, &positions).unwrap();
        assert_eq!(e.relevant, [true, true, false]);
        // |7| < 8 = 2^3: the unit is 2^(3 - 62).
        assert_eq!(e.unit_exp, 3 - 62);
        let back = |x: i64| scale_pow2(x as f64, e.unit_exp);
        assert_eq!(back(e.agents[0][0]), 0.1);
        assert_eq!(back(e.agents[1][1]), 5.9);
        assert_eq!(back(e.centres[5]), frame.cell_centre(5, 0).x);
        assert_eq!(back(e.centres[40 + 7]), frame.cell_centre(0, 7).y);
        // Exact squared distance between the f64 points: 0.1 - cell centre, scaled.
        let c = frame.cell_centre(3, 2);
        let want = (c - positions[0]).length_squared();
        let got = e.dist2(3, 2, 0) as f64 * scale_pow2(1.0, 2 * e.unit_exp);
        assert!((got - want).abs() <= 1e-15 * want, "{got} vs {want}");
    }

    #[test]
    fn exact_ties_and_one_unit_differences_are_seen() {
        let frame = Frame::new(
            World::new(0.0, 0.0, 8.0, 8.0).unwrap(),
            Grid::new(8, 8).unwrap(),
        )
        .unwrap();
        // Cell (4, 4) is centred at (4.5, 4.5): agents at offsets (3, 4) and (5, 0) tie
        // exactly; f64 rounding of 0.3 and 0.4 offsets does not.
        let positions = [DVec2::new(7.5, 8.5), DVec2::new(9.5, 4.5)];
        let e = ExactFrame::new(&frame, &positions).unwrap();
        assert_eq!(e.dist2(4, 4, 0), e.dist2(4, 4, 1));
        let positions = [DVec2::new(4.5 + 0.3, 4.5 + 0.4), DVec2::new(4.5 + 0.5, 4.5)];
        let e = ExactFrame::new(&frame, &positions).unwrap();
        assert_ne!(e.dist2(4, 4, 0), e.dist2(4, 4, 1));
    }

    #[test]
    fn agents_beyond_the_f32_range_are_refused() {
        let frame = Frame::new(
            World::new(0.0, 0.0, 1.0, 1.0).unwrap(),
            Grid::new(4, 4).unwrap(),
        )
        .unwrap();
        let err =
            ExactFrame::new(&frame, &[DVec2::new(0.5, 0.5), DVec2::new(1e20, 0.0)]).unwrap_err();
        assert!(matches!(err, Error::BeyondGpuRange(_)), "{err}");
        assert!(err.to_string().contains("agent 1"), "{err}");
    }
}
