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
//!   bit-identical between runs and independent of the order work-items run in; [`fixed`]
//!   holds the CPU twin of that exact arithmetic and the f64 finalisation both backends share.
//!
//! Invariants: masses sum to the total mass; an empty agent (mass below one quantum of one
//! cell, `bound * 2^-32 * dA`, or no cells) has `empty = true` and its own position as
//! centroid.

pub mod cpu;
pub mod fixed;
pub mod gpu;
pub mod rows;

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

/// Everything [`crate::Engine::integrate`] reports for one step.
#[derive(Clone, Debug, PartialEq)]
pub struct CellStats {
    /// One entry per agent, in input order.
    pub agents: Vec<AgentCell>,
    /// Pairs `(k, l)` with `k < l` whose cells share a side in the label grid, sorted,
    /// without duplicates. Empty unless neighbours were requested.
    pub neighbours: Vec<(u32, u32)>,
    /// Sum of all masses.
    pub total_mass: f64,
    /// Sum of all costs (the paper's locational cost, eq. 5).
    pub total_cost: f64,
    /// The label grid (row-major owner of each cell), when it was requested.
    pub labels: Option<Vec<u32>>,
}

impl CellStats {
    /// Centroids of all agents, in input order.
    pub fn centroids(&self) -> Vec<DVec2> {
        self.agents.iter().map(|a| a.centroid).collect()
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

/// Threshold below which a mass counts as empty: one quantum of one cell.
pub(crate) fn empty_threshold(bound: f64, cell_area: f64) -> f64 {
    bound * cell_area * (0.5 / fixed::WEIGHT_ONE)
}

/// Per-agent statistics from sums; shared by both backends' finalisation.
pub(crate) fn finish(
    agents: Vec<AgentCell>,
    neighbours: Vec<(u32, u32)>,
    labels: Option<Vec<u32>>,
) -> CellStats {
    let total_mass = agents.iter().map(|a| a.mass).sum();
    let total_cost = agents.iter().map(|a| a.cost).sum();
    CellStats {
        agents,
        neighbours,
        total_mass,
        total_cost,
        labels,
    }
}
