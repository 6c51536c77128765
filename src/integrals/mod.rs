//! Stage 3: per-agent cell integrals (the paper's eqs. 3-5).
//!
//! Input: Psi at every cell centre and the label grid (the owning agent of each cell).
//! Output: for every agent its mass `M_k = sum Psi dA`, centroid `C_k = sum c Psi dA / M_k`,
//! cost `J_k = sum |c - p_k|^2 Psi dA` and its number of cells, plus the totals.
//!
//! Two implementations:
//! - [`cpu`]: the exact reference, summing f64 values in a fixed order (deterministic).
//! - [`gpu`] (`shaders/integrals.wgsl`): WGSL has no float atomics, so each cell's Psi is
//!   quantised to an integer weight `w = round(Psi * s)` with `s = 2^31 / bound(Psi)`, and the
//!   integer moments `sum w, sum w i, sum w j, sum w i^2, sum w j^2` are accumulated exactly in
//!   96-bit words (three u32 with carries). Integer addition is associative, so the result is
//!   bit-identical between runs and independent of the order work-items run in; [`fixed_twin`]
//!   holds the CPU twin of that exact arithmetic and the f64 finalisation both backends share.
//!
//! Invariants: masses sum to the total mass; an empty agent (mass below one quantum of one
//! cell, `bound * 2^-32 * dA`, zero mass, or no cells) has `empty = true` and its own
//! position as centroid, so a density that is zero everywhere gives every agent its own
//! position. Every result is finite: [`check_magnitudes`] refuses, before any work, a
//! density whose masses or costs could exceed the largest f64, and the CPU paths sum Psi
//! scaled by a power of two (`sum_scale`) so that no partial sum overflows on the way.

pub mod compact;
pub mod cpu;
pub mod fixed_twin;
pub mod gpu;
pub mod label_runs;
pub mod rows;

use crate::error::{Error, Result};
use crate::world::Frame;
use glam::DVec2;

/// The integrals of one agent's Voronoi cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentCell {
    /// Mass `M_k = sum Psi dA` over the cell (Psi units times m^2).
    pub mass: f64,
    /// Centroid `C_k` (m); the agent's own position when the cell is empty.
    pub centroid: DVec2,
    /// Cost `J_k = sum |c - p_k|^2 Psi dA` (Psi units times m^4).
    pub cost: f64,
    /// Number of grid cells the agent owns.
    pub cells: u32,
    /// Whether the cell has (numerically) zero mass or no grid cells.
    pub empty: bool,
}

/// Everything [`crate::Engine::integrate`] reports for one step. The default is empty (no
/// agents): the starting point of [`crate::Engine::integrate_into`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CellStats {
    /// One entry per agent, in input order.
    pub agents: Vec<AgentCell>,
    /// Pairs `(k, l)` with `k < l` whose cells share a side in the label grid, sorted,
    /// without duplicates. Empty unless neighbours were requested.
    pub neighbours: Vec<(u32, u32)>,
    /// Sum of all masses: in input order, except on the CPU backend's spread step (many
    /// agents a grid column), which sums them in its spatial order as it finishes them, so
    /// within a rounding a term of the input-order sum, and the same for any thread count.
    pub total_mass: f64,
    /// Sum of all costs (the paper's locational cost, eq. 5), in the same order as
    /// [`CellStats::total_mass`].
    pub total_cost: f64,
    /// The label grid (row-major owner of each cell), when it was requested.
    pub labels: Option<Vec<u32>>,
    /// Psi dA summed over the free cells no agent owns: 0 unless a limited range
    /// ([`crate::EngineConfig::range`]) or agents shut in by obstacles leave cells uncovered.
    pub uncovered_mass: f64,
    /// With obstacles, where each agent steers instead of its centroid (which may lie in an
    /// obstacle or another cell): the look-ahead waypoint on the geodesic path to the free
    /// point of its own cell nearest the centroid (`engine/geo.rs`). `None` otherwise.
    pub targets: Option<Vec<DVec2>>,
}

impl AgentCell {
    /// An empty cell of `cells` grid cells (no mass): centroid at the agent's position `p`.
    pub fn empty_at(p: DVec2, cells: u32) -> AgentCell {
        AgentCell {
            mass: 0.0,
            centroid: p,
            cost: 0.0,
            cells,
            empty: true,
        }
    }
}

impl CellStats {
    /// Centroids of all agents, in input order.
    pub fn centroids(&self) -> Vec<DVec2> {
        self.agents.iter().map(|a| a.centroid).collect()
    }

    /// Where each agent steers: [`CellStats::targets`] when the step set them, else the
    /// centroids.
    pub fn steering_targets(&self) -> Vec<DVec2> {
        self.targets.clone().unwrap_or_else(|| self.centroids())
    }

    /// The Voronoi neighbours of each agent, from [`CellStats::neighbours`].
    pub fn adjacency(&self) -> Vec<Vec<u32>> {
        let mut adj = vec![Vec::new(); self.agents.len()];
        for &(k, l) in &self.neighbours {
            adj[k as usize].push(l);
            adj[l as usize].push(k);
        }
        adj
    }
}

/// A power of two `s` with `bound * s` in about [1, 4) (1 for a zero bound): the CPU paths
/// sum `Psi * s` and multiply the finished mass and cost by `1 / s`. Multiplying by a power of
/// two is exact, so the results are bit for bit those of unscaled sums whenever those do not
/// overflow, and a density of 1e308 (whose sums over a row would) integrates the same way as
/// one of 1. The exponent is kept within the normal range, so `1 / s` is exact too.
pub(crate) fn sum_scale(bound: f64) -> f64 {
    if !(bound > 0.0 && bound.is_finite()) {
        return 1.0;
    }
    let e = (bound.log2().floor() as i32).clamp(-1022, 1022);
    f64::from_bits(((1023 - e) as u64) << 52)
}

/// Refuses, with [`Error::InvalidDensity`], a density whose bound `Psi <= bound` (from
/// [`crate::density::ResolvedDensity::bound`]) is not finite, or whose masses
/// (`<= bound * world area`) or costs (`<=` that times the largest squared distance from an
/// agent to the world) could exceed the largest f64 (by a factor 2 margin against rounding).
/// The agents must already have passed [`crate::world::validate_agents`].
pub fn check_magnitudes(frame: &Frame, bound: f64, positions: &[DVec2]) -> Result<()> {
    let far = positions
        .iter()
        .fold(0.0f64, |m, &p| m.max(far_squared(&frame.world, p)));
    check_bounds(frame, bound, far)
}

/// The squared distance from `p` to the farthest corner of `w` (NaN or anything for a
/// non-finite `p`, which the callers reject).
#[inline]
pub(crate) fn far_squared(w: &crate::world::World, p: DVec2) -> f64 {
    // Plain compares (`maxsd`), not `f64::max`'s NaN handling: this runs per agent per step.
    let larger = |a: f64, b: f64| if a > b { a } else { b };
    let dx = larger((p.x - w.x0).abs(), (p.x - w.x1).abs());
    let dy = larger((p.y - w.y0).abs(), (p.y - w.y1).abs());
    dx * dx + dy * dy
}

/// [`check_magnitudes`] given `far`, the largest [`far_squared`] of the agents.
pub(crate) fn check_bounds(frame: &Frame, bound: f64, far: f64) -> Result<()> {
    if !bound.is_finite() {
        return Err(Error::InvalidDensity(format!(
            "its terms add up to more than the largest f64 (bound {bound}); scale it down"
        )));
    }
    let w = frame.world;
    let area = w.width() * w.height();
    let limit = 0.5 * f64::MAX;
    if bound * area > limit {
        return Err(Error::InvalidDensity(format!(
            "values up to {bound:e} over a world of {area:e} m^2 give masses beyond the \
             largest f64; scale the density down"
        )));
    }
    if bound * area * far > limit {
        return Err(Error::InvalidDensity(format!(
            "values up to {bound:e} over a world of {area:e} m^2, with agents up to \
             {:e} m from its far corner, give costs beyond the largest f64; scale the \
             density down",
            far.sqrt()
        )));
    }
    Ok(())
}

/// Threshold below which a mass counts as empty: one quantum of one cell.
pub(crate) fn empty_threshold(bound: f64, cell_area: f64) -> f64 {
    bound * cell_area * (0.5 / fixed_twin::WEIGHT_ONE)
}

/// Per-agent statistics from sums; shared by both backends' finalisation.
pub(crate) fn finish(
    agents: Vec<AgentCell>,
    neighbours: Vec<(u32, u32)>,
    labels: Option<Vec<u32>>,
) -> CellStats {
    // Both totals in one pass, each summed in agent order as before (the same bits).
    let (total_mass, total_cost) = agents
        .iter()
        .fold((0.0, 0.0), |(m, c), a| (m + a.mass, c + a.cost));
    finish_with_totals(agents, neighbours, labels, total_mass, total_cost)
}

/// [`finish`] with the totals already summed (by the spread step's bands, in their order).
pub(crate) fn finish_with_totals(
    agents: Vec<AgentCell>,
    neighbours: Vec<(u32, u32)>,
    labels: Option<Vec<u32>>,
    total_mass: f64,
    total_cost: f64,
) -> CellStats {
    CellStats {
        agents,
        neighbours,
        total_mass,
        total_cost,
        labels,
        uncovered_mass: 0.0,
        targets: None,
    }
}
