//! The CPU backend of [`crate::Engine`]: the exact f64 reference, multi-threaded with rayon.
//!
//! Inputs: the frame, the step's [`StepPlan`], the density resolved at t, agent positions.
//! Outputs: [`CellStats`] (labels exact, ties to the lower index). Small swarms are labelled
//! by row sweeps and integrated from row prefix sums ([`crate::labels::sweep`],
//! [`crate::integrals::rows`]), large ones cell by cell: a spread swarm in one pass over
//! tiles in the agents' spatial order (`spread_step`, [`crate::labels::bucket_search::SpatialOrder`]),
//! any other (clustered, collinear, coincident) by the adaptive bucket search and per-cell
//! sums; the sampled density is cached while
//! the resolved density stays the same, and offered to the frame renderer
//! ([`CpuBackend::step_psi`]) so a frame does not sample it again.

use super::geo::GeoStep;
use super::plan::StepPlan;
use crate::density::ResolvedDensity;
use crate::integrals::cpu::SpreadSums;
use crate::integrals::rows::RowSums;
use crate::integrals::{self, AgentCell, CellStats};
use crate::labels;
use crate::labels::bucket_search::{OrderBuffers, SpatialOrder};
use crate::world::Frame;
use glam::DVec2;

/// The CPU backend's cache: the sampled density and its row sums, kept while the resolved
/// density stays the same. A density that changes every step (the paper's growing ring,
/// [`crate::density::ResolvedDensity::is_moving`]) is sampled row by row and summed per run
/// instead, on the row-sweep path: building the cache would write three grid-sized arrays
/// to be read once.
pub(super) struct CpuBackend {
    /// The density `psi` and `sums` hold.
    key: Option<Vec<u64>>,
    psi: Vec<f64>,
    sums: RowSums,
    /// Whether the last step read `psi` (false when it sampled rows on the fly).
    step_used_psi: bool,
    /// Full-grid samplings of the density so far (for tests of the cache).
    grid_samples: u64,
    /// Obstacles or a limited range: the step goes to [`GeoStep`] instead (boxed: it
    /// holds two masks and the labelling's buffers).
    pub(super) geo: Option<Box<GeoStep>>,
    /// The spread step's per-agent buffers, kept between steps (at a million agents a step
    /// otherwise allocates and page-faults about 70 MB afresh); boxed, as the GPU backend is.
    spread: Box<SpreadBuffers>,
}

/// The buffers [`spread_step`] reuses.
#[derive(Default)]
struct SpreadBuffers {
    order: OrderBuffers,
    sums: SpreadSums,
}

/// The CPU backend labels by row sweeps while `N <= SWEEP_AGENTS_PER_COLUMN * width` (cost
/// O(height * N)), and by the per-cell bucket search above (cost O(cells)).
pub const SWEEP_AGENTS_PER_COLUMN: usize = 2;

impl CpuBackend {
    /// A backend for `frame`'s grid, its grid-sized caches reserved up front and fallibly
    /// ([`crate::memory::try_reserve`]): an allocator refusal is [`crate::Error::OutOfMemory`]
    /// here, before any step, instead of an abort inside one.
    pub(super) fn new(frame: &Frame) -> crate::error::Result<CpuBackend> {
        let mut psi = Vec::new();
        crate::memory::try_reserve(&mut psi, frame.grid.cells(), "the density grid")?;
        let mut sums = RowSums::empty();
        sums.reserve(frame)?;
        Ok(CpuBackend {
            key: None,
            psi,
            sums,
            step_used_psi: false,
            grid_samples: 0,
            geo: None,
            spread: Box::default(),
        })
    }
}

impl CpuBackend {
    /// The Psi grid (f64, row-major) of the last step's density, when that step read the
    /// cached grid; `None` when it sampled a moving density row by row (or before a step).
    pub(super) fn step_psi(&self) -> Option<&[f64]> {
        self.step_used_psi.then_some(self.psi.as_slice())
    }

    /// A backend whose steps go to `geo` (obstacles or a limited range).
    pub(super) fn with_geo(
        frame: &Frame,
        geo: Option<GeoStep>,
    ) -> crate::error::Result<CpuBackend> {
        Ok(CpuBackend {
            geo: geo.map(Box::new),
            ..CpuBackend::new(frame)?
        })
    }

    /// How many times the density was sampled on the whole grid so far.
    pub(super) fn grid_samples(&self) -> u64 {
        self.grid_samples
    }

    /// One step's cells. With `plan.costs` off every cost (and their total) is 0: the
    /// spread step does not accumulate them, the other paths' are cleared after.
    pub(super) fn integrate(
        &mut self,
        frame: &Frame,
        plan: &StepPlan,
        density: &ResolvedDensity<'_>,
        positions: &[DVec2],
    ) -> CellStats {
        self.integrate_reusing(frame, plan, density, positions, Vec::new())
    }

    /// [`CpuBackend::integrate`] with `spare` as memory for the per-agent results (the last
    /// step's, or empty): the spread step writes into it, the other paths drop it.
    pub(super) fn integrate_reusing(
        &mut self,
        frame: &Frame,
        plan: &StepPlan,
        density: &ResolvedDensity<'_>,
        positions: &[DVec2],
        spare: Vec<AgentCell>,
    ) -> CellStats {
        let (mut stats, costs_left) = self.cells(frame, plan, density, positions, spare);
        if costs_left && !plan.costs {
            stats.agents.iter_mut().for_each(|a| a.cost = 0.0);
            stats.total_cost = 0.0;
        }
        stats
    }

    /// [`CpuBackend::integrate`]'s cells, and whether their costs were computed regardless
    /// of `plan.costs`.
    fn cells(
        &mut self,
        frame: &Frame,
        plan: &StepPlan,
        density: &ResolvedDensity<'_>,
        positions: &[DVec2],
        spare: Vec<AgentCell>,
    ) -> (CellStats, bool) {
        let bound = density.bound();
        let width = frame.grid.width as usize;
        let sweep = self.geo.is_none() && positions.len() <= SWEEP_AGENTS_PER_COLUMN * width;
        // The per-cell path always reads the sampled grid.
        let fresh = sweep && density.is_moving();
        if !fresh {
            let key = density.key();
            if self.key.as_ref() != Some(&key) {
                self.sums.sample(density, frame, &mut self.psi);
                self.key = Some(key);
                self.grid_samples += 1;
            }
        }
        self.step_used_psi = !fresh;
        if sweep {
            let runs = labels::sweep::runs(frame, positions);
            let agents = if fresh {
                integrals::rows::integrate_sampled(frame, density, &runs, positions, bound)
            } else {
                integrals::rows::integrate(frame, &self.sums, &runs, positions, bound)
            };
            let neighbours = if plan.neighbours {
                crate::neighbours::pairs_from_runs(&runs)
            } else {
                Vec::new()
            };
            let labels = plan.read_labels.then(|| runs.to_labels());
            return (integrals::finish(agents, neighbours, labels), true);
        }
        if let Some(geo) = &self.geo {
            return (
                geo.integrate(frame, plan, (&self.psi, &self.sums), bound, positions),
                true,
            );
        }
        if let Some(order) = SpatialOrder::new_in(frame, positions, &mut self.spread.order) {
            let sums = &mut self.spread.sums;
            let stats = spread_step(frame, plan, &self.psi, &order, bound, sums, spare);
            self.spread.order = order.into_buffers();
            return (stats, false);
        }
        let labels = labels::bucket_search::exact_labels(frame, positions);
        let agents = integrals::cpu::integrate(frame, &self.psi, &labels, positions, bound);
        let neighbours = if plan.neighbours {
            crate::neighbours::pairs(&labels, width)
        } else {
            Vec::new()
        };
        let labels = plan.read_labels.then_some(labels);
        (integrals::finish(agents, neighbours, labels), true)
    }
}

/// The per-cell step of a spread swarm: labels and integrals in one pass in the agents'
/// spatial order ([`integrals::cpu::integrate_spatial`], in the kept buffers `sums`),
/// neighbour pairs from the sorted label grid mapped back to input indices as they are found;
/// costs only when the plan asks for them (else every cost is 0). The per-agent results go
/// into `spare`'s memory.
fn spread_step(
    frame: &Frame,
    plan: &StepPlan,
    psi: &[f64],
    order: &SpatialOrder<'_>,
    bound: f64,
    sums: &mut SpreadSums,
    spare: Vec<AgentCell>,
) -> CellStats {
    let want = plan.neighbours || plan.read_labels;
    let (agents, totals) =
        integrals::cpu::integrate_spatial(frame, psi, order, bound, want, plan.costs, sums, spare);
    let sorted = &sums.labels;
    let width = frame.grid.width as usize;
    let neighbours = if plan.neighbours {
        crate::neighbours::pairs_mapped(sorted, width, |s| order.input_index(s))
    } else {
        Vec::new()
    };
    let labels = plan.read_labels.then(|| {
        use rayon::prelude::*;
        sorted.par_iter().map(|&s| order.input_index(s)).collect()
    });
    integrals::finish_with_totals(agents, neighbours, labels, totals.mass, totals.cost)
}
