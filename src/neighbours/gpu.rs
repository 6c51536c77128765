//! GPU stage 4: boundary-run pair emission (`shaders/neighbours.wgsl`) into a counted list.
//! The buffer starts with room for 16 pairs per agent; when a step emits more, the host
//! grows it and runs the pass again, so no pair is ever dropped.

use crate::error::Result;
use crate::gpu::buffers::{bind_group, dispatch, BindCache, GrowBuffer};
use crate::gpu::{shader, GpuContext};
use crate::world::Frame;

/// Owns the pair pipeline, the emission counter and the pair list.
pub struct NeighbourStage {
    pipeline: wgpu::ComputePipeline,
    counter: GrowBuffer,
    pairs: GrowBuffer,
    groups: BindCache,
}

impl NeighbourStage {
    /// Compiles the shader.
    pub fn new(ctx: &GpuContext) -> Result<NeighbourStage> {
        Ok(NeighbourStage {
            pipeline: ctx.stage_pipeline(&shader::NEIGHBOURS, "main"),
            counter: GrowBuffer::storage(ctx, "pair counter", 16)?,
            pairs: GrowBuffer::storage(ctx, "pairs", 1024 * 8)?,
            groups: BindCache::default(),
        })
    }

    /// How many pairs fit.
    pub fn capacity(&self) -> u32 {
        (self.pairs.capacity() / 8).min(u32::MAX as u64) as u32
    }

    /// Makes room for `pairs` pairs.
    pub fn ensure(&mut self, ctx: &GpuContext, pairs: u64) -> Result<()> {
        if self.pairs.ensure(ctx, pairs * 8)? {
            self.groups.clear();
        }
        Ok(())
    }

    /// Records the counter reset (outside any compute pass).
    pub fn clear(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.clear_buffer(self.counter.buffer(), 0, None);
    }

    /// Records the emission pass over `labels`.
    pub fn encode(
        &mut self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        params: &wgpu::Buffer,
        labels: &wgpu::Buffer,
        frame: &Frame,
    ) {
        let group = self.groups.get(labels, || {
            bind_group(
                ctx,
                &self.pipeline,
                &[
                    (0, params.as_entire_binding()),
                    (1, labels.as_entire_binding()),
                    (2, self.counter.buffer().as_entire_binding()),
                    (3, self.pairs.buffer().as_entire_binding()),
                ],
            )
        });
        dispatch(
            pass,
            &self.pipeline,
            group,
            (
                frame.grid.width.div_ceil(shader::TILE_2D),
                frame.grid.height.div_ceil(shader::TILE_2D),
            ),
        );
    }

    /// The counter (first u32) and the pair list.
    pub fn buffers(&self) -> (&wgpu::Buffer, &wgpu::Buffer) {
        (self.counter.buffer(), self.pairs.buffer())
    }
}
