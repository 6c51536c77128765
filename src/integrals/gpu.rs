//! GPU stage 3: exact integer moments per agent (`shaders/integrals.wgsl`); the host decodes
//! them with [`super::fixed_twin::Moments`] and finalises in f64.

use super::fixed_twin::WORDS_PER_AGENT;
use crate::error::Result;
use crate::gpu::buffers::{bind_group, dispatch, BindCache, GrowBuffer};
use crate::gpu::{shader, GpuContext};
use crate::world::Frame;

/// Cells each invocation walks along its row (must match `RUN` in the shader).
pub const RUN: u32 = 16;

/// Owns the reduction pipeline and the per-agent accumulators.
pub struct IntegralStage {
    pipeline: wgpu::ComputePipeline,
    acc: GrowBuffer,
    groups: BindCache,
}

impl IntegralStage {
    /// Compiles the shader.
    pub fn new(ctx: &GpuContext) -> Result<IntegralStage> {
        Ok(IntegralStage {
            pipeline: ctx.stage_pipeline(&shader::INTEGRALS, "main"),
            acc: GrowBuffer::storage(ctx, "cell integrals", 64)?,
            groups: BindCache::default(),
        })
    }

    /// Bytes of accumulators for `n` agents.
    pub fn bytes(n: usize) -> u64 {
        (n * WORDS_PER_AGENT * 4) as u64
    }

    /// Makes room for `n` agents.
    pub fn ensure(&mut self, ctx: &GpuContext, n: usize) -> Result<()> {
        if self.acc.ensure(ctx, Self::bytes(n))? {
            self.groups.clear();
        }
        Ok(())
    }

    /// Forgets bind groups (an input buffer was replaced).
    pub fn invalidate(&mut self) {
        self.groups.clear();
    }

    /// Records the clear of the accumulators (outside any compute pass).
    pub fn clear(&self, encoder: &mut wgpu::CommandEncoder, n: usize) {
        encoder.clear_buffer(self.acc.buffer(), 0, Some(Self::bytes(n)));
    }

    /// Records the reduction of `psi` over `labels`.
    pub fn encode(
        &mut self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        params: &wgpu::Buffer,
        psi: &wgpu::Buffer,
        labels: &wgpu::Buffer,
        frame: &Frame,
    ) {
        let group = self.groups.get(labels, || {
            bind_group(
                ctx,
                &self.pipeline,
                &[
                    (0, params.as_entire_binding()),
                    (1, psi.as_entire_binding()),
                    (2, labels.as_entire_binding()),
                    (3, self.acc.buffer().as_entire_binding()),
                ],
            )
        });
        let segs = frame.grid.width.div_ceil(RUN);
        dispatch(
            pass,
            &self.pipeline,
            group,
            (
                segs.div_ceil(shader::INTEGRALS_WORKGROUP),
                frame.grid.height,
            ),
        );
    }

    /// The accumulator buffer (16 u32 per agent).
    pub fn accumulators(&self) -> &wgpu::Buffer {
        self.acc.buffer()
    }
}
