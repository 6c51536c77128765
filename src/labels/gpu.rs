//! GPU stage 2: labels by brute force (`shaders/labels_exact.wgsl`) or by jump flooding
//! (`shaders/bins.wgsl` + `shaders/jfa.wgsl`).
//!
//! Buffers: agent positions in grid units and their bin cells (uploaded each step), the
//! per-cell list heads and per-agent links, and two label grids that the flood ping-pongs
//! between. [`LabelStage::output`] names the one holding the final labels.

use super::JfaVariant;
use crate::error::Result;
use crate::gpu::buffers::{bind_group, dispatch, GrowBuffer};
use crate::gpu::GpuContext;
use crate::world::Frame;

/// Byte stride of the per-pass uniforms (the WebGPU minimum uniform offset alignment).
const STEP_STRIDE: u64 = 256;
/// Room for the init pass and up to 31 flood passes (grids up to 2^29 cells on a side).
const MAX_PASSES: u64 = 32;

/// Owns the labelling pipelines and buffers.
pub struct LabelStage {
    exact: wgpu::ComputePipeline,
    bins: wgpu::ComputePipeline,
    init: wgpu::ComputePipeline,
    flood: wgpu::ComputePipeline,
    agents: GrowBuffer,
    bin_of: GrowBuffer,
    head: GrowBuffer,
    next: GrowBuffer,
    labels: [GrowBuffer; 2],
    steps: wgpu::Buffer,
    groups: Option<Groups>,
    output: usize,
}

struct Groups {
    exact: wgpu::BindGroup,
    bins: wgpu::BindGroup,
    init: wgpu::BindGroup,
    /// `flood[p][k]`: read labels[p], write labels[1 - p], pass uniform slot k.
    flood: [Vec<wgpu::BindGroup>; 2],
}

fn source(stage: &str) -> String {
    format!("{}{}", include_str!("../../shaders/common.wgsl"), stage)
}

impl LabelStage {
    /// Compiles the shaders; buffers start small and grow.
    pub fn new(ctx: &GpuContext) -> Result<LabelStage> {
        let jfa = source(include_str!("../../shaders/jfa.wgsl"));
        Ok(LabelStage {
            exact: ctx.pipeline(
                "labels exact",
                &source(include_str!("../../shaders/labels_exact.wgsl")),
                "main",
            ),
            bins: ctx.pipeline(
                "bins",
                &source(include_str!("../../shaders/bins.wgsl")),
                "main",
            ),
            init: ctx.pipeline("jfa init", &jfa, "init"),
            flood: ctx.pipeline("jfa flood", &jfa, "flood"),
            agents: GrowBuffer::storage(ctx, "agent grid positions", 16)?,
            bin_of: GrowBuffer::storage(ctx, "agent bins", 16)?,
            head: GrowBuffer::storage(ctx, "bin heads", 16)?,
            next: GrowBuffer::storage(ctx, "bin links", 16)?,
            labels: [
                GrowBuffer::storage(ctx, "labels A", 16)?,
                GrowBuffer::storage(ctx, "labels B", 16)?,
            ],
            steps: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("jfa pass uniforms"),
                size: STEP_STRIDE * MAX_PASSES,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            groups: None,
            output: 0,
        })
    }

    /// Makes room for `frame`'s grid and `n` agents.
    pub fn ensure(&mut self, ctx: &GpuContext, frame: &Frame, n: usize) -> Result<()> {
        let cells = frame.grid.cells() as u64 * 4;
        let mut grown = self.agents.ensure(ctx, n as u64 * 8)?;
        grown |= self.bin_of.ensure(ctx, n as u64 * 4)?;
        grown |= self.next.ensure(ctx, n as u64 * 4)?;
        grown |= self.head.ensure(ctx, cells)?;
        grown |= self.labels[0].ensure(ctx, cells)?;
        grown |= self.labels[1].ensure(ctx, cells)?;
        if grown {
            self.groups = None;
        }
        Ok(())
    }

    /// Uploads agent positions (grid units) and bin cells for this step.
    pub fn upload(&self, ctx: &GpuContext, grid_pos: &[[f32; 2]], bin_of: &[u32]) {
        ctx.queue
            .write_buffer(self.agents.buffer(), 0, bytemuck::cast_slice(grid_pos));
        ctx.queue
            .write_buffer(self.bin_of.buffer(), 0, bytemuck::cast_slice(bin_of));
    }

    /// Records the clears the flood needs (outside any compute pass).
    pub fn clear(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        frame: &Frame,
        method: Option<JfaVariant>,
    ) {
        if method.is_some() {
            encoder.clear_buffer(self.head.buffer(), 0, Some(frame.grid.cells() as u64 * 4));
        }
    }

    fn bind(&mut self, ctx: &GpuContext, params: &wgpu::Buffer) {
        if self.groups.is_none() {
            let slot = |k: u64| {
                wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &self.steps,
                    offset: k * STEP_STRIDE,
                    size: std::num::NonZeroU64::new(16),
                })
            };
            let flood = |p: usize| -> Vec<wgpu::BindGroup> {
                (1..MAX_PASSES)
                    .map(|k| {
                        bind_group(
                            ctx,
                            &self.flood,
                            &[
                                (0, params.as_entire_binding()),
                                (1, self.agents.buffer().as_entire_binding()),
                                (2, self.bin_of.buffer().as_entire_binding()),
                                (3, self.head.buffer().as_entire_binding()),
                                (4, self.next.buffer().as_entire_binding()),
                                (5, self.labels[p].buffer().as_entire_binding()),
                                (6, self.labels[1 - p].buffer().as_entire_binding()),
                                (7, slot(k)),
                            ],
                        )
                    })
                    .collect()
            };
            self.groups = Some(Groups {
                exact: bind_group(
                    ctx,
                    &self.exact,
                    &[
                        (0, params.as_entire_binding()),
                        (1, self.agents.buffer().as_entire_binding()),
                        (2, self.labels[0].buffer().as_entire_binding()),
                    ],
                ),
                bins: bind_group(
                    ctx,
                    &self.bins,
                    &[
                        (0, params.as_entire_binding()),
                        (1, self.bin_of.buffer().as_entire_binding()),
                        (2, self.head.buffer().as_entire_binding()),
                        (3, self.next.buffer().as_entire_binding()),
                    ],
                ),
                init: bind_group(
                    ctx,
                    &self.init,
                    &[
                        (0, params.as_entire_binding()),
                        (1, self.agents.buffer().as_entire_binding()),
                        (3, self.head.buffer().as_entire_binding()),
                        (4, self.next.buffer().as_entire_binding()),
                        (6, self.labels[0].buffer().as_entire_binding()),
                        (7, slot(0)),
                    ],
                ),
                flood: [flood(0), flood(1)],
            });
        }
    }

    /// Records the labelling passes: exact when `method` is `None`, else the flood.
    pub fn encode(
        &mut self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        params: &wgpu::Buffer,
        frame: &Frame,
        n: usize,
        method: Option<JfaVariant>,
    ) {
        let cells = (
            frame.grid.width.div_ceil(16),
            frame.grid.height.div_ceil(16),
        );
        let Some(variant) = method else {
            self.bind(ctx, params);
            let groups = self.groups.as_ref().expect("bound above");
            dispatch(pass, &self.exact, &groups.exact, cells);
            self.output = 0;
            return;
        };
        let steps = variant.steps(frame.grid.width, frame.grid.height);
        let mut uniforms = vec![0u8; (STEP_STRIDE * MAX_PASSES) as usize];
        let reach = u32::from(variant.seeds_neighbourhood());
        uniforms[4..8].copy_from_slice(&reach.to_le_bytes());
        for (k, step) in steps.iter().enumerate() {
            let at = (k + 1) * STEP_STRIDE as usize;
            uniforms[at..at + 4].copy_from_slice(&step.to_le_bytes());
        }
        ctx.queue.write_buffer(&self.steps, 0, &uniforms);
        let agent_groups = ctx.dispatch_2d(n as u32, 256);
        self.bind(ctx, params);
        let groups = self.groups.as_ref().expect("bound above");
        dispatch(pass, &self.bins, &groups.bins, agent_groups);
        dispatch(pass, &self.init, &groups.init, cells);
        let mut src = 0;
        for k in 0..steps.len() {
            dispatch(pass, &self.flood, &groups.flood[src][k], cells);
            src = 1 - src;
        }
        self.output = src;
    }

    /// The label grid written by the last [`LabelStage::encode`].
    pub fn output(&self) -> &wgpu::Buffer {
        self.labels[self.output].buffer()
    }
}
