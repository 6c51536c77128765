//! GPU stage 3: exact integer moments per agent (`shaders/integrals.wgsl`), then one pass
//! per agent (`shaders/finalise.wgsl`) that turns them into the compact record the host
//! reads back ([`super::compact::Record`], 20 or 24 bytes instead of 64); the host finalises
//! it in f64.

use super::compact::record_words;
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
    finalise: wgpu::ComputePipeline,
    acc: GrowBuffer,
    record: GrowBuffer,
    groups: BindCache,
    finalise_group: Option<wgpu::BindGroup>,
}

impl IntegralStage {
    /// Compiles the shader.
    pub fn new(ctx: &GpuContext) -> Result<IntegralStage> {
        Ok(IntegralStage {
            pipeline: ctx.stage_pipeline(&shader::INTEGRALS, "main"),
            finalise: ctx.stage_pipeline(&shader::INTEGRALS, "finalise"),
            acc: GrowBuffer::storage(ctx, "cell integrals", 64)?,
            record: GrowBuffer::storage(ctx, "cell records", 64)?,
            groups: BindCache::default(),
            finalise_group: None,
        })
    }

    /// Bytes of accumulators for `n` agents.
    pub fn bytes(n: usize) -> u64 {
        (n * WORDS_PER_AGENT * 4) as u64
    }

    /// Bytes of compact records for `n` agents, with or without the cost.
    pub fn record_bytes(n: usize, cost: bool) -> u64 {
        (n * record_words(cost) * 4) as u64
    }

    /// Makes room for `n` agents.
    pub fn ensure(&mut self, ctx: &GpuContext, n: usize) -> Result<()> {
        let grew_acc = self.acc.ensure(ctx, Self::bytes(n))?;
        let grew_record = self.record.ensure(ctx, Self::record_bytes(n, true))?;
        if grew_acc || grew_record {
            self.groups.clear();
            self.finalise_group = None;
        }
        Ok(())
    }

    /// Forgets bind groups (an input buffer was replaced).
    pub fn invalidate(&mut self) {
        self.groups.clear();
    }

    /// Records the per-agent finalisation of `n` agents' moments into their records (after
    /// [`IntegralStage::encode`] in the same pass).
    pub fn encode_finalise(
        &mut self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        params: &wgpu::Buffer,
        n: usize,
    ) {
        let group = self.finalise_group.get_or_insert_with(|| {
            bind_group(
                ctx,
                &self.finalise,
                &[
                    (0, params.as_entire_binding()),
                    (3, self.acc.buffer().as_entire_binding()),
                    (4, self.record.buffer().as_entire_binding()),
                ],
            )
        });
        dispatch(
            pass,
            &self.finalise,
            group,
            ((n as u32).div_ceil(shader::FINALISE_WORKGROUP), 1),
        );
    }

    /// The compact records [`IntegralStage::encode_finalise`] writes.
    pub fn records(&self) -> &wgpu::Buffer {
        self.record.buffer()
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
