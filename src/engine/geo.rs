//! The CPU step with obstacles or a limited range: the one branch the CPU backend takes
//! off its obstacle-free path ([`super::cpu`]), so that path labels exactly as before.
//!
//! Inputs: the sampled Psi grid, the mask (when there are obstacles), the range (m, when
//! limited), agent positions. Labels: geodesic with obstacles
//! ([`crate::labels::geodesic::labels`]), else the exact Euclidean labels cut to the range
//! ([`crate::labels::geodesic::limit_to_range`]). Outputs: [`CellStats`] whose masses,
//! centroids and costs cover each agent's own cells only (the cost stays Euclidean:
//! `sum |c - p_k|^2 Psi dA` over the cell), neighbour pairs only between agents whose
//! cells share a side (a blocked or unowned cell between two cells separates them), and
//! [`CellStats::uncovered_mass`]: Psi over the free cells nobody owns. Blocked cells carry
//! no density.

use super::plan::StepPlan;
use crate::integrals::{self, CellStats};
use crate::labels::{self, geodesic, NO_LABEL};
use crate::obstacles::Mask;
use crate::world::Frame;
use glam::DVec2;

/// What the geodesic or range-limited step needs besides the density.
#[derive(Clone, Debug)]
pub(crate) struct GeoStep {
    /// The blocked cells, when there are obstacles.
    pub mask: Option<Mask>,
    /// The sensing range (m), when limited.
    pub range: Option<f64>,
}

impl GeoStep {
    /// The owner of every cell, [`NO_LABEL`] for blocked, unreached and out-of-range cells.
    pub fn labels(&self, frame: &Frame, positions: &[DVec2]) -> Vec<u32> {
        match &self.mask {
            Some(mask) => geodesic::labels(frame, mask, positions, self.range).labels,
            None => {
                let mut l = labels::bucket_search::exact_labels(frame, positions);
                if let Some(r) = self.range {
                    geodesic::limit_to_range(frame, &mut l, positions, r);
                }
                l
            }
        }
    }

    /// One step's statistics from the sampled `psi` (row-major, f64).
    pub fn integrate(
        &self,
        frame: &Frame,
        plan: &StepPlan,
        psi: &[f64],
        bound: f64,
        positions: &[DVec2],
    ) -> CellStats {
        let labels = self.labels(frame, positions);
        let agents = integrals::cpu::integrate(frame, psi, &labels, positions, bound);
        let neighbours = if plan.neighbours {
            let mut pairs = crate::neighbours::pairs(&labels, frame.grid.width as usize);
            pairs.retain(|&(_, l)| l != NO_LABEL);
            pairs
        } else {
            Vec::new()
        };
        let blocked = self.mask.as_ref().map(Mask::blocked_cells);
        let uncovered: f64 = labels
            .iter()
            .zip(psi)
            .enumerate()
            .filter(|&(c, (&l, _))| l == NO_LABEL && !blocked.is_some_and(|b| b[c]))
            .map(|(_, (_, &v))| v)
            .sum::<f64>()
            * frame.cell_area();
        let mut stats = integrals::finish(agents, neighbours, plan.read_labels.then_some(labels));
        stats.uncovered_mass = uncovered;
        stats
    }
}
