//! The integer twin of the GPU reduction as the tests compare with it: what the GPU's compact
//! record (`integrals::compact`) must hold for a Psi grid and label grid.

use glam::DVec2;
use swarmcover::integrals::{compact, fixed_twin as fixed, AgentCell};
use swarmcover::Frame;

/// Every agent's cell as the GPU must return it for the f32 density `psi` (unscaled, as
/// `Engine::sample_density` gives it) and `labels`, by the integer twin: Psi prescaled by the
/// power of two of `bound`'s quantisation (exact in f32), 96-bit moments, the record's fixed
/// point, then the host's finish. The GPU's cost may differ in its last f32 sum (within
/// 2^-20 relative); every other field must be equal.
pub fn fixed_cells(
    frame: &Frame,
    psi: &[f32],
    labels: &[u32],
    positions: &[DVec2],
    bound: f64,
) -> Vec<AgentCell> {
    let quant = fixed::Quantisation::for_bound(bound);
    let prescaled: Vec<f32> = psi
        .iter()
        .map(|&v| (v as f64 * quant.prescale()) as f32)
        .collect();
    let moments = fixed::moments(frame, &prescaled, labels, quant.scale, positions.len());
    let shifts = compact::shifts(frame);
    let cell = [frame.cell_size().x as f32, frame.cell_size().y as f32];
    moments
        .iter()
        .zip(positions)
        .map(|(m, &p)| compact::Record::of(m, shifts, cell, true).finish(frame, &quant, shifts, p))
        .collect()
}

/// Whether `gpu` equals the twin's `exact` in every field, the cost within 2^-20 relative.
pub fn agrees(gpu: &AgentCell, exact: &AgentCell) -> bool {
    let same_but_cost = AgentCell {
        cost: exact.cost,
        ..*gpu
    };
    same_but_cost == *exact && (gpu.cost - exact.cost).abs() <= 2f64.powi(-20) * exact.cost
}
