//! The passes a GPU step records whatever its labelling: the clears, the density, the
//! reduction and its finish, the neighbour pairs, and the step's uniform block; and the
//! density pass alone, read back ([`GpuBackend::sample_density`]). Both the
//! obstacle-free step ([`super::GpuBackend::encode_step`]) and the geodesic one
//! (`super::geo`) record through these, so neither repeats the other's bindings.

use super::GpuBackend;
use crate::density::ResolvedDensity;
use crate::engine::plan::StepPlan;
use crate::error::Result;
use crate::gpu::params::Params;
use crate::integrals::compact;
use crate::integrals::fixed_twin::Quantisation;
use crate::integrals::gpu::RUN;

impl GpuBackend {
    /// Records the clears of the accumulators of `n` records and of the pair counter
    /// (outside any compute pass).
    pub(super) fn clear_sums(&self, encoder: &mut wgpu::CommandEncoder, plan: &StepPlan, n: usize) {
        self.integrals.clear(encoder, n);
        if plan.neighbours {
            self.neighbours.clear(encoder);
        }
    }

    /// Records the density pass (prescaled by `quant`); whether it evaluated the density
    /// (a static one already on the device is not evaluated again).
    pub(super) fn encode_density(
        &mut self,
        pass: &mut wgpu::ComputePass<'_>,
        density: &ResolvedDensity<'_>,
        quant: &Quantisation,
    ) -> Result<bool> {
        let evaluate = self.upload_density(density, quant)?;
        if evaluate {
            self.density.record(pass, &self.frame);
        }
        Ok(evaluate)
    }

    /// Uploads the density's terms (prescaled by `quant`) unless the Psi grid holds them
    /// already; whether the step must evaluate it (by the density pass or the first
    /// labelling pass, see [`crate::density::gpu::DensityStage::upload`]).
    pub(super) fn upload_density(
        &mut self,
        density: &ResolvedDensity<'_>,
        quant: &Quantisation,
    ) -> Result<bool> {
        let frame = self.frame;
        let evaluate =
            self.density
                .upload(&self.ctx, &self.params, density, &frame, quant.prescale())?;
        self.density_scale = quant.prescale();
        Ok(evaluate)
    }

    /// Psi at every cell centre as the GPU evaluates it (f32, row-major): evaluated from the
    /// prescaled terms as in a step, then scaled back (so magnitudes beyond f32's range come
    /// out infinite or zero here, though a step integrates them).
    pub fn sample_density(&mut self, density: &ResolvedDensity<'_>) -> Result<Vec<f32>> {
        self.ensure(1)?;
        let quant = Quantisation::for_bound(density.bound());
        let frame = self.frame;
        let cell = frame.cell_size();
        let params = Params {
            width: frame.grid.width,
            height: frame.grid.height,
            n_agents: 1,
            n_terms: density.terms.len() as u32,
            cell_w: cell.x as f32,
            cell_h: cell.y as f32,
            weight_scale: 0.0,
            seg_per_row: 0,
            pair_capacity: 0,
            fix_shift_x: 0,
            fix_shift_y: 0,
            record_words: 0,
        };
        self.ctx
            .queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            self.density.encode(
                &self.ctx,
                &mut pass,
                &self.params,
                density,
                &frame,
                quant.prescale(),
            )?;
        }
        let bytes = frame.grid.cells() as u64 * 4;
        self.staging.ensure(&self.ctx, bytes)?;
        encoder.copy_buffer_to_buffer(self.density.psi(), 0, self.staging.buffer(), 0, bytes);
        let data = self.submit_and_read(encoder, bytes)?;
        let unscale = 1.0 / quant.prescale();
        Ok(bytemuck::cast_slice::<u8, f32>(&data)
            .iter()
            .map(|&v| (v as f64 * unscale) as f32)
            .collect())
    }

    /// Records the reduction of Psi over `mass_labels` (`None`: the labelling pass already
    /// summed the moments, [`crate::labels::gpu_certify::Fusion`]), the finish of `n` records and, when asked, the
    /// neighbour pairs of `labels`.
    pub(super) fn encode_sums(
        &mut self,
        pass: &mut wgpu::ComputePass<'_>,
        plan: &StepPlan,
        mass_labels: Option<&wgpu::Buffer>,
        labels: &wgpu::Buffer,
        n: usize,
    ) {
        let frame = self.frame;
        if let Some(mass_labels) = mass_labels {
            let psi = self.density.psi().clone();
            self.integrals
                .encode(&self.ctx, pass, &self.params, &psi, mass_labels, &frame);
        }
        self.integrals
            .encode_finalise(&self.ctx, pass, &self.params, n);
        if plan.neighbours {
            self.neighbours
                .encode(&self.ctx, pass, &self.params, labels, &frame);
        }
    }

    /// Writes the uniform block of a step over `n_agents` accumulators; returns the
    /// density's quantisation, the centroid shifts and the block.
    pub(super) fn write_params(
        &self,
        plan: &StepPlan,
        density: &ResolvedDensity<'_>,
        n_agents: usize,
    ) -> (Quantisation, [u32; 2], Params) {
        let frame = self.frame;
        let quant = Quantisation::for_bound(density.bound());
        let cell = frame.cell_size();
        let shifts = compact::shifts(&frame);
        let params = Params {
            width: frame.grid.width,
            height: frame.grid.height,
            n_agents: n_agents as u32,
            n_terms: density.terms.len() as u32,
            cell_w: cell.x as f32,
            cell_h: cell.y as f32,
            weight_scale: quant.scale,
            seg_per_row: frame.grid.width.div_ceil(RUN),
            pair_capacity: self.neighbours.capacity(),
            fix_shift_x: shifts[0],
            fix_shift_y: shifts[1],
            record_words: compact::record_words(plan.costs) as u32,
        };
        self.ctx
            .queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        (quant, shifts, params)
    }
}
