//! GPU stage 2: exact labels ([`super::gpu_certify`]: a tree query or brute force) or jump
//! flooding (`shaders/bins.wgsl` + `shaders/jfa.wgsl`), certified by the tree query or not.
//!
//! Buffers: agent positions in grid units and their bin cells (uploaded each step), the
//! per-cell list heads and per-agent links, and two label grids that the flood ping-pongs
//! between. [`LabelStage::output`] names the one holding the final labels.
//!
//! Warm start: when the agents are the same in number and each moved at most
//! [`WARM_MAX_MOVE`] cells (L-infinity) since the previous step, the flood starts from the
//! previous labels (`init_warm`: each cell's previous label against the agents binned within
//! one cell) and runs only the steps [`WARM_STEPS`], instead of log2(n) + 1 passes. Every
//! [`WARM_MAX_RUN`] warm steps, after a larger move, a change of N or a regrown buffer, it
//! floods from scratch. Tested against the exact labels and the full flood over simulated
//! motion (`tests/gpu_vs_cpu.rs`).

use super::gpu_certify::{CertifyStage, Fusion};
use super::LabelPlan;
use crate::error::Result;
use crate::gpu::buffers::{bind_group, dispatch, GrowBuffer};
use crate::gpu::traffic::{buffers, GridTraffic};
use crate::gpu::{shader, GpuContext};
use crate::world::Frame;
use glam::DVec2;

/// Byte stride of the per-pass uniforms (the WebGPU minimum uniform offset alignment).
const STEP_STRIDE: u64 = 256;
/// Room for the init pass and up to 31 flood passes (grids up to 2^29 cells on a side).
const MAX_PASSES: u64 = 32;
/// Largest per-agent move (grid cells, L-infinity) since the previous step that still
/// starts the flood from the previous labels.
pub const WARM_MAX_MOVE: f32 = 1.0;
/// The flood steps of a warm start. Boundaries between neighbours shift by about the agents'
/// move, more where a long boundary swings about a close pair; 8 + 4 + 2 + 1 reaches 15
/// cells. Measured over 32 steps of motion (`tests/gpu_vs_cpu.rs` has the bound): as
/// accurate as the full 1+JFA flood (mean mislabelled fraction 9e-6 against 7e-6 at 0.01
/// agents per cell, 7e-5 against 1.1e-4 at 0.1); steps 4, 2, 1 alone left 1e-4 at 0.01.
pub const WARM_STEPS: [u32; 4] = [8, 4, 2, 1];
/// Consecutive warm starts before a full flood, so no residue outlives a few steps.
pub const WARM_MAX_RUN: u32 = 16;

/// What the previous encode left in the output label grid.
struct Previous {
    n: usize,
    grid_pos: Vec<[f32; 2]>,
    warm_run: u32,
}

/// Owns the labelling pipelines and buffers.
pub struct LabelStage {
    bins: wgpu::ComputePipeline,
    init: wgpu::ComputePipeline,
    init_warm: wgpu::ComputePipeline,
    /// `flood[0]` looks at single agents, `flood[1]` walks bins (`EXPAND_BINS`).
    flood: [wgpu::ComputePipeline; 2],
    agents: GrowBuffer,
    bin_of: GrowBuffer,
    head: GrowBuffer,
    next: GrowBuffer,
    labels: [GrowBuffer; 2],
    steps: wgpu::Buffer,
    groups: Option<Groups>,
    output: usize,
    previous: Option<Previous>,
    passes: usize,
    certify: CertifyStage,
    /// Whether the output label grid holds labels of the current grid.
    has_labels: bool,
    /// The grid traffic of the last encode's full-grid passes.
    traffic: GridTraffic,
}

struct Groups {
    bins: wgpu::BindGroup,
    init: wgpu::BindGroup,
    /// `init_warm[p]`: read labels[p] (the previous output), write labels[1 - p].
    init_warm: [wgpu::BindGroup; 2],
    /// `flood[e][p][k]`: pipeline `flood[e]`, read labels[p], write labels[1 - p], pass
    /// uniform slot k + 1.
    flood: [[Vec<wgpu::BindGroup>; 2]; 2],
}

impl LabelStage {
    /// Compiles the shaders; buffers start small and grow.
    pub fn new(ctx: &GpuContext) -> Result<LabelStage> {
        Ok(LabelStage {
            bins: ctx.stage_pipeline(&shader::BINS, "main"),
            init: ctx.stage_pipeline(&shader::JFA_SINGLE, "init"),
            init_warm: ctx.stage_pipeline(&shader::JFA_SINGLE, "init_warm"),
            flood: [
                ctx.stage_pipeline(&shader::JFA_SINGLE, "flood"),
                ctx.stage_pipeline(&shader::JFA_EXPAND_BINS, "flood"),
            ],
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
            previous: None,
            passes: 0,
            certify: CertifyStage::new(ctx)?,
            has_labels: false,
            traffic: GridTraffic::default(),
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
            self.previous = None;
            self.has_labels = false;
            self.certify.invalidate();
        }
        self.certify.ensure(ctx, frame, n)?;
        Ok(())
    }

    /// Passes the last [`LabelStage::encode`] recorded (bins and init included): for tests
    /// and benchmarks of the warm start.
    pub fn passes(&self) -> usize {
        self.passes
    }

    /// The full-grid passes of the last [`LabelStage::encode`] and the per-cell bytes they
    /// touch (the exact labelling's passes over queued cells are not in it: their counts
    /// come back with the step).
    pub fn grid_traffic(&self) -> GridTraffic {
        self.traffic
    }

    /// Whether the flood for `grid_pos` may start from the previous labels.
    fn can_warm_start(&self, grid_pos: &[[f32; 2]]) -> bool {
        let Some(prev) = &self.previous else {
            return false;
        };
        prev.n == grid_pos.len()
            && prev.warm_run < WARM_MAX_RUN
            && prev.grid_pos.iter().zip(grid_pos).all(|(a, b)| {
                (a[0] - b[0]).abs() <= WARM_MAX_MOVE && (a[1] - b[1]).abs() <= WARM_MAX_MOVE
            })
    }

    /// Uploads agent positions (grid units) and bin cells for this step.
    pub fn upload(&self, ctx: &GpuContext, grid_pos: &[[f32; 2]], bin_of: &[u32]) {
        ctx.queue
            .write_buffer(self.agents.buffer(), 0, bytemuck::cast_slice(grid_pos));
        ctx.queue
            .write_buffer(self.bin_of.buffer(), 0, bytemuck::cast_slice(bin_of));
    }

    /// Records the clears the flood and the tree query need (outside any compute pass).
    pub fn clear(&self, encoder: &mut wgpu::CommandEncoder, frame: &Frame, plan: LabelPlan) {
        if plan.flood().is_some() {
            encoder.clear_buffer(self.head.buffer(), 0, Some(frame.grid.cells() as u64 * 4));
        }
        if plan.is_exact() {
            self.certify.clear(encoder);
        }
    }

    /// Prepares the exact plans' fixed-point coordinates and tree for this step's agents
    /// (`positions` in metres, `grid_pos` as uploaded); refuses agents the GPU cannot label
    /// exactly.
    pub fn prepare(
        &mut self,
        ctx: &GpuContext,
        frame: &Frame,
        positions: &[DVec2],
        grid_pos: &[[f32; 2]],
        plan: LabelPlan,
    ) -> Result<()> {
        if plan.is_exact() {
            // The tree query reads the current output as its hint: a previous step's labels
            // unless the buffers were just (re)made, or a flood's.
            let hinted = self.has_labels || plan.flood().is_some();
            self.certify
                .prepare(ctx, frame, positions, grid_pos, plan.uses_tree(), hinted)?;
        }
        Ok(())
    }

    /// Sets the exact search's per-cell iteration budget (see
    /// [`super::gpu_certify::DEFAULT_BUDGET`]); takes effect from the next step.
    pub fn set_certify_budget(&mut self, budget: u32) {
        self.certify.set_budget(budget);
    }

    /// The exact labelling's queues (exact pass, brute-force fallback): the first word of
    /// each counts the cells the last step queued.
    pub fn certify_queues(&self) -> [&wgpu::Buffer; 2] {
        self.certify.queues()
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
            let flood = |e: usize, p: usize| -> Vec<wgpu::BindGroup> {
                (1..MAX_PASSES)
                    .map(|k| {
                        bind_group(
                            ctx,
                            &self.flood[e],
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
                init_warm: [0, 1].map(|p| {
                    bind_group(
                        ctx,
                        &self.init_warm,
                        &[
                            (0, params.as_entire_binding()),
                            (1, self.agents.buffer().as_entire_binding()),
                            (3, self.head.buffer().as_entire_binding()),
                            (4, self.next.buffer().as_entire_binding()),
                            (5, self.labels[p].buffer().as_entire_binding()),
                            (6, self.labels[1 - p].buffer().as_entire_binding()),
                            (7, slot(0)),
                        ],
                    )
                }),
                flood: [[flood(0, 0), flood(0, 1)], [flood(1, 0), flood(1, 1)]],
            });
        }
    }

    /// Whether `plan`'s labelling can take the reduction in (see [`Fusion`]): the exact
    /// plans, where the device binds enough storage buffers for their first pass.
    pub fn can_fuse(&self, plan: LabelPlan) -> bool {
        plan.is_exact() && self.certify.can_fuse(plan.uses_tree())
    }

    /// Whether `plan`'s labelling can take the density's evaluation in as well (see
    /// [`Fusion::evaluate`]).
    pub fn can_fuse_density(&self, plan: LabelPlan) -> bool {
        self.can_fuse(plan) && self.certify.can_fuse_density(plan.uses_tree())
    }

    /// Records the labelling passes of `plan`: brute force, the tree query from the previous
    /// labels, or the flood (warm started from the previous labels when `warm` allows and the
    /// agents, `grid_pos` in grid units as uploaded, moved little enough), certified by the
    /// tree query when the plan says so. With `fusion` (only where [`LabelStage::can_fuse`]),
    /// the exact labelling also reduces Psi into the accumulators.
    #[allow(clippy::too_many_arguments)]
    pub fn encode(
        &mut self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        params: &wgpu::Buffer,
        frame: &Frame,
        grid_pos: &[[f32; 2]],
        plan: LabelPlan,
        warm: bool,
        fusion: Option<Fusion<'_>>,
    ) {
        let n = grid_pos.len();
        let cells = (
            frame.grid.width.div_ceil(shader::TILE_2D),
            frame.grid.height.div_ceil(shader::TILE_2D),
        );
        let warm_run = match &self.previous {
            Some(prev) if warm && plan.flood().is_some() && self.can_warm_start(grid_pos) => {
                Some(prev.warm_run + 1)
            }
            _ => None,
        };
        self.previous = Some(Previous {
            n,
            grid_pos: grid_pos.to_vec(),
            warm_run: warm_run.unwrap_or(0),
        });
        self.bind(ctx, params);
        self.passes = 0;
        self.traffic = GridTraffic::default();
        if let Some(variant) = plan.flood() {
            self.encode_flood(ctx, pass, frame, n, variant, warm_run.is_some());
        }
        if plan.is_exact() {
            // Brute force writes labels[0]; the tree query reads the current output as its
            // hint and writes the other grid.
            let src = if plan.uses_tree() { self.output } else { 1 };
            let labels = [self.labels[0].buffer(), self.labels[1].buffer()];
            self.certify.encode(
                ctx,
                pass,
                params,
                self.agents.buffer(),
                labels,
                src,
                plan.uses_tree(),
                cells,
                fusion,
            );
            self.output = 1 - src;
            self.passes += if fusion.is_some() { 7 } else { 5 };
            let first = if plan.uses_tree() {
                buffers::CERTIFY
            } else {
                buffers::BRUTE
            };
            let fused = match fusion {
                Some(f) if f.evaluate => buffers::FUSED_DENSITY,
                Some(_) => buffers::FUSED_REDUCTION,
                None => 0,
            };
            self.traffic.pass(frame.grid.cells() as u64, first + fused);
        }
        self.has_labels = true;
    }

    /// Records the bins, the flood's first pass (cold or warm) and its steps.
    fn encode_flood(
        &mut self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        frame: &Frame,
        n: usize,
        variant: super::JfaVariant,
        warm_start: bool,
    ) {
        let cells = (
            frame.grid.width.div_ceil(shader::TILE_2D),
            frame.grid.height.div_ceil(shader::TILE_2D),
        );
        let steps = if warm_start {
            WARM_STEPS.to_vec()
        } else {
            variant.steps(frame.grid.width, frame.grid.height)
        };
        let mut uniforms = vec![0u8; (STEP_STRIDE * MAX_PASSES) as usize];
        let reach = u32::from(warm_start || variant.seeds_neighbourhood());
        uniforms[4..8].copy_from_slice(&reach.to_le_bytes());
        for (k, step) in steps.iter().enumerate() {
            let at = (k + 1) * STEP_STRIDE as usize;
            uniforms[at..at + 4].copy_from_slice(&step.to_le_bytes());
        }
        ctx.queue.write_buffer(&self.steps, 0, &uniforms);
        let agent_groups = ctx.dispatch_2d(n as u32, shader::BINS_WORKGROUP);
        let groups = self.groups.as_ref().expect("bound above");
        dispatch(pass, &self.bins, &groups.bins, agent_groups);
        let n_cells = frame.grid.cells() as u64;
        self.traffic.pass(n_cells, buffers::CLEAR_HEADS);
        let mut src = if warm_start {
            // From the previous output into the other grid.
            dispatch(pass, &self.init_warm, &groups.init_warm[self.output], cells);
            self.traffic.pass(n_cells, buffers::FLOOD_INIT_WARM);
            1 - self.output
        } else {
            dispatch(pass, &self.init, &groups.init, cells);
            self.traffic.pass(n_cells, buffers::FLOOD_INIT);
            0
        };
        // A warm init seeds from the 3x3 bins, so single agents suffice, as after 1+JFA.
        let e = usize::from(!warm_start && variant.expands_bins());
        let step_buffers = [buffers::FLOOD_STEP, buffers::FLOOD_STEP_BINS][e];
        for k in 0..steps.len() {
            dispatch(pass, &self.flood[e], &groups.flood[e][src][k], cells);
            self.traffic.pass(n_cells, step_buffers);
            src = 1 - src;
        }
        self.output = src;
        self.passes = 2 + steps.len();
    }

    /// The label grid written by the last [`LabelStage::encode`].
    pub fn output(&self) -> &wgpu::Buffer {
        self.labels[self.output].buffer()
    }
}
