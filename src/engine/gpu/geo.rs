//! The GPU step with obstacles or a limited range: geodesic labels by the Jacobi relaxation
//! ([`crate::labels::geodesic_gpu`], several submits until it settles), then the usual
//! density, integrals and neighbour passes over its label grid in one more submit and one
//! read-back.
//!
//! The same outputs as the CPU's [`super::super::geo::GeoStep`]: masses, centroids and costs
//! over each agent's own cells (the integrals read a label grid in which free cells nobody
//! owns carry the label `n`, so their mass comes back as one extra record: the uncovered
//! mass; blocked cells carry `NO_LABEL` and no mass), neighbour pairs between owned cells
//! only, and with obstacles the steering targets from the label grid and first bends read
//! back. A range without obstacles relaxes over an all-free mask (every anchor is visible,
//! so distances are Euclidean from the owner): line of sight settles every cell at the start
//! (`labels/geodesic_sweep/start.rs`) but those of agents outside the grid's rectangle, so
//! little or nothing relaxes.

use super::{GpuBackend, Pending};
use crate::density::ResolvedDensity;
use crate::engine::geo::{steering_targets, GeoStep};
use crate::engine::plan::StepPlan;
use crate::error::Result;
use crate::integrals::compact::{self, Record};
use crate::integrals::CellStats;
use crate::labels::geodesic_gpu::GeodesicStage;
use crate::labels::geodesic_sweep::{from_fixed, NONE};
use crate::labels::NO_LABEL;
use crate::obstacles::Mask;
use glam::DVec2;

/// The geodesic stage of a GPU backend and the step it serves.
pub(in crate::engine) struct GpuGeo {
    pub step: GeoStep,
    /// The mask the relaxation runs over (all free for a range alone).
    relax_mask: Mask,
    pub stage: GeodesicStage,
    /// Iterations of the last step's relaxation.
    pub iterations: u32,
}

impl GpuGeo {
    pub fn new(
        ctx: &crate::gpu::GpuContext,
        frame: &crate::world::Frame,
        step: GeoStep,
    ) -> Result<GpuGeo> {
        let relax_mask = match &step.mask {
            Some(m) => m.clone(),
            None => Mask::new(frame.grid, vec![false; frame.grid.cells()])?,
        };
        Ok(GpuGeo {
            stage: GeodesicStage::new(ctx, frame, &relax_mask)?,
            relax_mask,
            step,
            iterations: 0,
        })
    }
}

impl GpuBackend {
    /// One step with obstacles or a range (see the module docs).
    pub(super) fn integrate_geo(
        &mut self,
        plan: &StepPlan,
        density: &ResolvedDensity<'_>,
        positions: &[DVec2],
    ) -> Result<CellStats> {
        let n = positions.len();
        // One more accumulator: the uncovered mass.
        self.ensure(n + 1)?;
        let frame = self.frame;
        let geo = self.geo.as_mut().expect("a geodesic step");
        let run = geo.stage.run(
            &self.ctx,
            &frame,
            &geo.relax_mask,
            positions,
            geo.step.range,
            n as u32,
        )?;
        geo.iterations = run.iterations;
        self.total.submits += run.submits as u64;
        self.total.readbacks += run.submits as u64;
        let obstacles = geo.step.mask.is_some();
        // With obstacles the targets need the label grid and the first bends.
        let inner = StepPlan {
            read_labels: plan.read_labels || obstacles,
            ..*plan
        };
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        let (pending, first_bytes) =
            self.encode_geo(&mut encoder, &inner, density, n, obstacles)?;
        let at_first = pending.layout.total();
        let bytes = at_first + first_bytes;
        self.staging.ensure(&self.ctx, bytes)?;
        let dst = self.staging.buffer().clone();
        self.copy_results(&mut encoder, &dst, 0, &pending.layout);
        if first_bytes > 0 {
            let first = self.geo.as_ref().expect("a geodesic step").stage.first();
            encoder.copy_buffer_to_buffer(first, 0, &dst, at_first, first_bytes);
        }
        let data = self.submit_and_read(encoder, bytes)?;
        let words: &[u32] = bytemuck::cast_slice(&data);
        let (quant, shifts) = (pending.quant, pending.shifts);
        let records = &words[..(pending.layout.acc / 4) as usize];
        let uncovered = Record::from_words(
            &records[n * compact::record_words(plan.costs)..],
            plan.costs,
        )
        .finish(&frame, &quant, shifts, DVec2::ZERO)
        .mass;
        let mut stats = self.decode_step(pending, words, &inner, density, positions)?;
        stats.neighbours.retain(|&(_, l)| l != NO_LABEL);
        stats.uncovered_mass = uncovered;
        if obstacles {
            let first: Vec<DVec2> = words[(at_first / 4) as usize..]
                .chunks_exact(2)
                .map(|f| match f[0] {
                    NONE => DVec2::NAN,
                    x => DVec2::new(from_fixed(x), from_fixed(f[1])),
                })
                .collect();
            let step = &self.geo.as_ref().expect("a geodesic step").step;
            let labels = stats.labels.as_deref().unwrap_or_default();
            stats.targets = step.mask.as_ref().map(|mask| {
                steering_targets(
                    &frame,
                    mask,
                    step.motion.as_ref(),
                    labels,
                    &first,
                    &stats.agents,
                    positions,
                )
            });
        }
        if !plan.read_labels {
            stats.labels = None;
        }
        Ok(stats)
    }

    /// Records the density, finish, integrals and neighbour passes into `encoder`; returns
    /// the pending read-back and the bytes of first bends to read after it.
    fn encode_geo(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        plan: &StepPlan,
        density: &ResolvedDensity<'_>,
        n: usize,
        obstacles: bool,
    ) -> Result<(Pending, u64)> {
        let frame = self.frame;
        let (quant, shifts, params) = self.write_params(plan, density, n + 1);
        self.clear_sums(encoder, plan, n + 1);
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            self.encode_density(&mut pass, density, &quant)?;
            let geo = self.geo.as_mut().expect("a geodesic step");
            geo.stage.encode_finish(&self.ctx, &mut pass, &frame);
            let labels = geo.stage.labels().clone();
            let mass_labels = geo.stage.mass_labels().clone();
            self.encode_sums(&mut pass, plan, Some(&mass_labels), &labels, n + 1);
        }
        let first = if obstacles {
            frame.grid.cells() as u64 * 8
        } else {
            0
        };
        Ok((
            Pending {
                // No label queues: the relaxation is not the exact labelling.
                tree: false,
                fused: false,
                layout: self.layout(n + 1, plan, false),
                quant,
                shifts,
                params,
            },
            first,
        ))
    }
}
