//! GPU stage 2, exact for any N (`shaders/certify.wgsl`): each cell's nearest agent in the
//! exact metric ([`super::exact`]), ties to the lower index.
//!
//! Input: the agents in grid units (the label stage's f32 buffer), their fixed-point frame
//! (uploaded each step), the k-d tree ([`super::tree`]) and, for the tree query, a label grid
//! to start from (any content: an entry that is not an agent index is ignored). Output: the
//! exact labels in the other label grid, and per step the numbers of cells the exact pass and
//! the fallback took (the first word of each of [`CertifyStage::queues`]).
//!
//! Passes, in one compute pass: the tree query in f32 (or brute force for small N) labels
//! every cell whose comparisons its error bounds decide; an exact pass repeats the query for
//! the rest, comparing fixed-point distances where the bounds overlap; a brute-force fallback,
//! one workgroup per cell, takes cells whose query exceeded its iteration budget. The budget
//! exists because lavapipe ends every invocation's loops after 65535 iterations in total; a
//! hardware GPU has no such limit, and the budget costs nothing there. The later passes are
//! dispatched indirectly (their sizes computed on the device), so a step stays one submit.
//!
//! Fused reduction (when the engine asks for it): the first pass also reads each labelled
//! cell's Psi and adds its moments to the agents' accumulators, tile row by tile row in
//! workgroup memory (`certify_fused`, `brute_fused`); one more pass adds the moments of the
//! cells it queued once the exact pass or the fallback has labelled them
//! (`queued_moments`). The sums are the reduction pass's bit for bit (integer moments are
//! order-independent), and that pass (`shaders/integrals.wgsl`) is then skipped. The tree
//! query's fused variant binds [`shader::CERTIFY_FUSED_STORAGE_BUFFERS`] storage buffers; a
//! device that allows fewer keeps the separate pass for it.
//!
//! Fused density (when the engine asks for it, on a step whose density the Psi grid does not
//! hold yet): the first pass evaluates each cell's Psi itself, by the density pass's own WGSL
//! (`shaders/density_terms.wgsl`, so the same bits), and writes it to the Psi grid for the
//! queued cells' pass, frames drawn on the device and later steps of a static density
//! (`certify_fused_density`, `brute_fused_density`); the density pass is then skipped. The
//! tree query's variant binds [`shader::CERTIFY_FUSED_DENSITY_STORAGE_BUFFERS`], more than
//! wgpu's default 8: a device that allows fewer keeps the density pass for it.
//!
//! The tree is built on the host; while the set of agents that can own cells stays the same,
//! later steps refit its boxes to the new positions instead (O(N)), and rebuild it every
//! [`REBUILD_EVERY`] steps so that drift does not slow the queries down.

use super::exact::ExactFrame;
use super::tree::{split, AgentTree};
use crate::error::Result;
use crate::gpu::buffers::{bind_group, dispatch, GrowBuffer};
use crate::gpu::{shader, GpuContext};
use crate::world::Frame;
use glam::DVec2;

/// Loop iterations (node visits plus agent comparisons) a cell may use before it is handed
/// to the brute-force fallback; well below lavapipe's 65535.
pub const DEFAULT_BUDGET: u32 = 16384;

/// Steps a tree is refitted before it is rebuilt.
pub const REBUILD_EVERY: u32 = 16;

/// The query's uniform block (`QueryInfo` in the shader).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct QueryInfo {
    budget: u32,
    depth: u32,
    centre_base: u32,
    g_floor: f32,
    metric: [f32; 2],
    hinted: u32,
    pad: u32,
}

/// The buffers the fused reduction reads and adds to.
#[derive(Clone, Copy)]
pub struct Fusion<'a> {
    /// Psi per cell (prescaled): the grid the density stage wrote, or with `density` the
    /// grid the first pass writes.
    pub psi: &'a wgpu::Buffer,
    /// The agents' moment accumulators, cleared before the pass.
    pub acc: &'a wgpu::Buffer,
    /// The density stage's terms and images.
    pub density: FusedDensity<'a>,
    /// Whether the first pass evaluates the density from them and writes Psi, instead of
    /// reading it (only where [`CertifyStage::can_fuse_density`]).
    pub evaluate: bool,
}

/// The density stage's encoded terms and image planes ([`crate::density::gpu`]), for a first
/// pass that evaluates the density itself.
#[derive(Clone, Copy)]
pub struct FusedDensity<'a> {
    /// The encoded terms.
    pub terms: &'a wgpu::Buffer,
    /// The concatenated image planes.
    pub images: &'a wgpu::Buffer,
}

/// The pipelines of the fused reduction; the tree query's are absent where the device binds
/// too few storage buffers.
struct FusedPipelines {
    certify: Option<wgpu::ComputePipeline>,
    brute: wgpu::ComputePipeline,
    certify_density: Option<wgpu::ComputePipeline>,
    brute_density: wgpu::ComputePipeline,
    queued_args: wgpu::ComputePipeline,
    queued_moments: wgpu::ComputePipeline,
}

/// The fused passes' bind groups for one hint grid and first pass.
struct FusedGroups {
    first: wgpu::BindGroup,
    queued_args: wgpu::BindGroup,
    queued_moments: wgpu::BindGroup,
}

/// Fused bind groups for the buffers they were built with (Psi, the accumulators, the
/// density's terms and images), indexed by `4 * density + 2 * tree + src` (`None` where the
/// tree query has no such pipeline).
struct FusedCache {
    buffers: [wgpu::Buffer; 4],
    groups: [Option<FusedGroups>; 8],
}

/// Owns the exact-label pipelines, the tree and fixed-point buffers and the fallback queue.
pub struct CertifyStage {
    certify: wgpu::ComputePipeline,
    brute: wgpu::ComputePipeline,
    exact_args: wgpu::ComputePipeline,
    exact_query: wgpu::ComputePipeline,
    overflow_args: wgpu::ComputePipeline,
    overflow: wgpu::ComputePipeline,
    nodes: GrowBuffer,
    boxes: GrowBuffer,
    tree_agents: GrowBuffer,
    exact: GrowBuffer,
    queue_exact: GrowBuffer,
    queue_fallback: GrowBuffer,
    sizes: GrowBuffer,
    info: wgpu::Buffer,
    query: QueryInfo,
    tree: Option<AgentTree>,
    refits: u32,
    /// Bind groups for labels[p] as hint and labels[1 - p] as output.
    groups: Option<[Groups; 2]>,
    fused: FusedPipelines,
    fused_groups: Option<FusedCache>,
}

struct Groups {
    certify: wgpu::BindGroup,
    brute: wgpu::BindGroup,
    exact_args: wgpu::BindGroup,
    exact_query: wgpu::BindGroup,
    overflow_args: wgpu::BindGroup,
    overflow: wgpu::BindGroup,
}

impl CertifyStage {
    /// Compiles the shaders; buffers start small and grow.
    pub fn new(ctx: &GpuContext) -> Result<CertifyStage> {
        let m = &shader::CERTIFY;
        let storage = ctx.limits.max_storage_buffers_per_shader_stage;
        Ok(CertifyStage {
            certify: ctx.stage_pipeline(m, "certify"),
            brute: ctx.stage_pipeline(m, "brute"),
            exact_args: ctx.stage_pipeline(m, "exact_args"),
            exact_query: ctx.stage_pipeline(m, "exact_query"),
            overflow_args: ctx.stage_pipeline(m, "overflow_args"),
            overflow: ctx.stage_pipeline(m, "overflow"),
            fused: FusedPipelines {
                certify: (storage >= shader::CERTIFY_FUSED_STORAGE_BUFFERS)
                    .then(|| ctx.stage_pipeline(m, "certify_fused")),
                brute: ctx.stage_pipeline(m, "brute_fused"),
                certify_density: (storage >= shader::CERTIFY_FUSED_DENSITY_STORAGE_BUFFERS)
                    .then(|| ctx.stage_pipeline(m, "certify_fused_density")),
                brute_density: ctx.stage_pipeline(m, "brute_fused_density"),
                queued_args: ctx.stage_pipeline(m, "queued_args"),
                queued_moments: ctx.stage_pipeline(m, "queued_moments"),
            },
            fused_groups: None,
            nodes: GrowBuffer::storage(ctx, "agent tree nodes", 32)?,
            boxes: GrowBuffer::storage(ctx, "agent tree fixed-point boxes", 32)?,
            tree_agents: GrowBuffer::storage(ctx, "agent tree leaves", 16)?,
            exact: GrowBuffer::storage(ctx, "fixed-point coordinates", 16)?,
            queue_exact: GrowBuffer::storage(ctx, "exact pass queue", 16)?,
            queue_fallback: GrowBuffer::storage(ctx, "fallback queue", 16)?,
            sizes: GrowBuffer::new(
                ctx,
                "exact pass and fallback sizes",
                32,
                wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::INDIRECT,
            )?,
            info: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("exact label info"),
                size: std::mem::size_of::<QueryInfo>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            query: QueryInfo {
                budget: DEFAULT_BUDGET,
                depth: 0,
                centre_base: 0,
                g_floor: 1.0,
                metric: [1.0, 1.0],
                hinted: 0,
                pad: 0,
            },
            tree: None,
            refits: 0,
            groups: None,
        })
    }

    /// Sets the per-cell iteration budget (tests use a tiny one to exercise the fallback).
    pub fn set_budget(&mut self, budget: u32) {
        self.query.budget = budget;
    }

    /// Makes room for `n` agents on `frame`'s grid.
    pub fn ensure(&mut self, ctx: &GpuContext, frame: &Frame, n: usize) -> Result<()> {
        let (nodes, agents) = AgentTree::sizes(n);
        let centres = (frame.grid.width + frame.grid.height) as u64;
        let mut grown = self.nodes.ensure(ctx, nodes as u64 * 32)?;
        grown |= self.boxes.ensure(ctx, nodes as u64 * 32)?;
        grown |= self.tree_agents.ensure(ctx, agents as u64 * 16)?;
        grown |= self.exact.ensure(ctx, (4 * n as u64 + centres) * 8)?;
        let queue = (frame.grid.cells() as u64 + 1) * 4;
        grown |= self.queue_exact.ensure(ctx, queue)?;
        grown |= self.queue_fallback.ensure(ctx, queue)?;
        if grown {
            self.invalidate();
        }
        Ok(())
    }

    /// Forgets bind groups (a buffer they use was replaced).
    pub fn invalidate(&mut self) {
        self.groups = None;
        self.fused_groups = None;
    }

    /// Whether the reduction can be fused into the tree query (`tree`) or brute force.
    pub fn can_fuse(&self, tree: bool) -> bool {
        !tree || self.fused.certify.is_some()
    }

    /// Whether the density's evaluation can be fused in too (a [`FusedDensity`]).
    pub fn can_fuse_density(&self, tree: bool) -> bool {
        !tree || self.fused.certify_density.is_some()
    }

    /// Computes and uploads this step's fixed-point frame and, when `tree`, the agent tree
    /// (refitted where it can be). `hinted` says whether the label grid the tree query will
    /// read as its hint holds labels of this grid (a previous step's). Refuses agents the
    /// GPU cannot label exactly.
    #[allow(clippy::too_many_arguments)]
    pub fn prepare(
        &mut self,
        ctx: &GpuContext,
        frame: &Frame,
        positions: &[DVec2],
        grid_pos: &[[f32; 2]],
        tree: bool,
        hinted: bool,
    ) -> Result<()> {
        let exact = ExactFrame::new(frame, positions)?;
        if tree {
            let refitted = match &mut self.tree {
                Some(t) if self.refits < REBUILD_EVERY => t.refit(grid_pos, &exact),
                _ => false,
            };
            if refitted {
                self.refits += 1;
            } else {
                self.tree = Some(AgentTree::build(grid_pos, &exact));
                self.refits = 0;
            }
            let t = self.tree.as_ref().expect("built above");
            self.query.depth = t.depth;
            ctx.queue
                .write_buffer(self.nodes.buffer(), 0, bytemuck::cast_slice(&t.nodes));
            ctx.queue
                .write_buffer(self.boxes.buffer(), 0, bytemuck::cast_slice(&t.boxes));
            ctx.queue.write_buffer(
                self.tree_agents.buffer(),
                0,
                bytemuck::cast_slice(&t.agents),
            );
        }
        let leaf_of = |k: usize| match &self.tree {
            Some(t) if tree => t.leaf_of[k],
            _ => super::NO_LABEL,
        };
        let mut words: Vec<[u32; 2]> =
            Vec::with_capacity(4 * positions.len() + exact.centres.len());
        for (k, (a, g)) in exact.agents.iter().zip(grid_pos).enumerate() {
            words.extend([
                split(a[0]),
                split(a[1]),
                [leaf_of(k), g[0].to_bits()],
                [g[1].to_bits(), 0],
            ]);
        }
        words.extend(exact.centres.iter().map(|&v| split(v)));
        ctx.queue
            .write_buffer(self.exact.buffer(), 0, bytemuck::cast_slice(&words));
        self.query.centre_base = 4 * positions.len() as u32;
        self.query.g_floor = exact.g_floor;
        self.query.metric = exact.metric;
        self.query.hinted = u32::from(hinted);
        ctx.queue
            .write_buffer(&self.info, 0, bytemuck::bytes_of(&self.query));
        Ok(())
    }

    /// Records the clear of the queues' counts (outside any compute pass).
    pub fn clear(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.clear_buffer(self.queue_exact.buffer(), 0, Some(4));
        encoder.clear_buffer(self.queue_fallback.buffer(), 0, Some(4));
    }

    fn bind(
        &mut self,
        ctx: &GpuContext,
        params: &wgpu::Buffer,
        agents: &wgpu::Buffer,
        labels: [&wgpu::Buffer; 2],
    ) {
        if self.groups.is_some() {
            return;
        }
        let make = |p: usize| {
            let group = |pipeline: &wgpu::ComputePipeline, bindings: &[u32]| {
                let at = Bindings {
                    params,
                    agents,
                    labels,
                    src: p,
                    fusion: None,
                    tree: false,
                };
                self.bind_group(ctx, pipeline, bindings, &at)
            };
            // The bindings each entry point uses (its layout is derived from them).
            Groups {
                certify: group(&self.certify, &[0, 2, 3, 4, 5, 6, 7, 8, 9]),
                brute: group(&self.brute, &[0, 1, 6, 9, 11]),
                exact_args: group(&self.exact_args, &[7, 10]),
                exact_query: group(&self.exact_query, &[0, 2, 3, 4, 5, 6, 7, 8, 9, 11]),
                overflow_args: group(&self.overflow_args, &[10, 11]),
                overflow: group(&self.overflow, &[0, 1, 6, 8, 9, 11]),
            }
        };
        self.groups = Some([make(0), make(1)]);
    }

    /// A bind group of `pipeline` with the buffers `bindings` name (the shader's numbers).
    fn bind_group(
        &self,
        ctx: &GpuContext,
        pipeline: &wgpu::ComputePipeline,
        bindings: &[u32],
        at: &Bindings<'_>,
    ) -> wgpu::BindGroup {
        let fusion = || at.fusion.expect("fused bindings come with a Fusion");
        let entries: Vec<_> = bindings
            .iter()
            .map(|&b| {
                let buffer = match b {
                    0 => at.params,
                    1 => at.agents,
                    2 => self.nodes.buffer(),
                    3 => self.boxes.buffer(),
                    4 => self.tree_agents.buffer(),
                    5 => at.labels[at.src],
                    6 => at.labels[1 - at.src],
                    7 => self.queue_exact.buffer(),
                    8 => self.exact.buffer(),
                    9 => &self.info,
                    10 => self.sizes.buffer(),
                    11 => self.queue_fallback.buffer(),
                    12 => fusion().psi,
                    13 => fusion().acc,
                    15 => fusion().density.terms,
                    16 => fusion().density.images,
                    17 => fusion().psi,
                    // 14: the cells the first pass queued.
                    _ if at.tree => self.queue_exact.buffer(),
                    _ => self.queue_fallback.buffer(),
                };
                (b, buffer.as_entire_binding())
            })
            .collect();
        bind_group(ctx, pipeline, &entries)
    }

    /// Builds (or keeps) the fused passes' bind groups for `fusion`'s buffers.
    fn bind_fused(
        &mut self,
        ctx: &GpuContext,
        params: &wgpu::Buffer,
        agents: &wgpu::Buffer,
        labels: [&wgpu::Buffer; 2],
        fusion: Fusion<'_>,
    ) {
        // The cache holds both kinds of first pass, reading Psi and evaluating it.
        let buffers = [
            fusion.psi,
            fusion.acc,
            fusion.density.terms,
            fusion.density.images,
        ];
        if let Some(cache) = &self.fused_groups {
            if cache.buffers.iter().zip(buffers).all(|(a, b)| a == b) {
                return;
            }
        }
        let make = |k: usize| {
            let (evaluate, tree, src) = (k >= 4, k % 4 >= 2, k % 2);
            let first = match (evaluate, tree) {
                (false, true) => self.fused.certify.as_ref()?,
                (false, false) => &self.fused.brute,
                (true, true) => self.fused.certify_density.as_ref()?,
                (true, false) => &self.fused.brute_density,
            };
            let at = Bindings {
                params,
                agents,
                labels,
                src,
                fusion: Some(fusion),
                tree,
            };
            // Psi is read (12) or evaluated from the terms and images and written (15-17).
            let first_bindings: &[u32] = match (evaluate, tree) {
                (false, true) => &[0, 2, 3, 4, 5, 6, 7, 8, 9, 12, 13],
                (false, false) => &[0, 1, 6, 9, 11, 12, 13],
                (true, true) => &[0, 2, 3, 4, 5, 6, 7, 8, 9, 13, 15, 16, 17],
                (true, false) => &[0, 1, 6, 9, 11, 13, 15, 16, 17],
            };
            Some(FusedGroups {
                first: self.bind_group(ctx, first, first_bindings, &at),
                queued_args: self.bind_group(ctx, &self.fused.queued_args, &[10, 14], &at),
                queued_moments: self.bind_group(
                    ctx,
                    &self.fused.queued_moments,
                    &[0, 6, 12, 13, 14],
                    &at,
                ),
            })
        };
        self.fused_groups = Some(FusedCache {
            buffers: buffers.map(Clone::clone),
            groups: std::array::from_fn(make),
        });
    }

    /// Records the labelling of every cell into `labels[1 - src]`: by the tree query from the
    /// hint `labels[src]`, or by brute force when `tree` is false; then the fallback. With
    /// `fusion` (where [`CertifyStage::can_fuse`]), also the reduction of the cells' Psi
    /// into `fusion.acc`; with `fusion.evaluate` (where [`CertifyStage::can_fuse_density`])
    /// the first pass evaluates Psi from `fusion.density` and writes it to `fusion.psi`
    /// instead of reading it.
    #[allow(clippy::too_many_arguments)]
    pub fn encode(
        &mut self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        params: &wgpu::Buffer,
        agents: &wgpu::Buffer,
        labels: [&wgpu::Buffer; 2],
        src: usize,
        tree: bool,
        cell_groups: (u32, u32),
        fusion: Option<Fusion<'_>>,
    ) {
        self.bind(ctx, params, agents, labels);
        if let Some(f) = fusion {
            self.bind_fused(ctx, params, agents, labels, f);
        }
        let evaluate = fusion.is_some_and(|f| f.evaluate);
        let at = 4 * usize::from(evaluate) + 2 * usize::from(tree) + src;
        let fused = fusion.and_then(|_| {
            let cache = self.fused_groups.as_ref().expect("bound above");
            cache.groups[at].as_ref()
        });
        let groups = &self.groups.as_ref().expect("bound above")[src];
        match (fused, tree) {
            (Some(f), true) => {
                let pipeline = if evaluate {
                    &self.fused.certify_density
                } else {
                    &self.fused.certify
                };
                let pipeline = pipeline.as_ref().expect("a fused group");
                dispatch(pass, pipeline, &f.first, cell_groups);
            }
            (Some(f), false) => {
                let pipeline = if evaluate {
                    &self.fused.brute_density
                } else {
                    &self.fused.brute
                };
                dispatch(pass, pipeline, &f.first, cell_groups);
            }
            (None, true) => dispatch(pass, &self.certify, &groups.certify, cell_groups),
            (None, false) => dispatch(pass, &self.brute, &groups.brute, cell_groups),
        }
        dispatch(pass, &self.exact_args, &groups.exact_args, (1, 1));
        pass.set_pipeline(&self.exact_query);
        pass.set_bind_group(0, &groups.exact_query, &[]);
        pass.dispatch_workgroups_indirect(self.sizes.buffer(), 0);
        dispatch(pass, &self.overflow_args, &groups.overflow_args, (1, 1));
        pass.set_pipeline(&self.overflow);
        pass.set_bind_group(0, &groups.overflow, &[]);
        pass.dispatch_workgroups_indirect(self.sizes.buffer(), 16);
        if let Some(f) = fused {
            dispatch(pass, &self.fused.queued_args, &f.queued_args, (1, 1));
            pass.set_pipeline(&self.fused.queued_moments);
            pass.set_bind_group(0, &f.queued_moments, &[]);
            pass.dispatch_workgroups_indirect(self.sizes.buffer(), 0);
        }
    }

    /// The queues of the exact pass and of the brute-force fallback; the first word of each
    /// counts the cells the last step queued.
    pub fn queues(&self) -> [&wgpu::Buffer; 2] {
        [self.queue_exact.buffer(), self.queue_fallback.buffer()]
    }
}

/// The buffers behind the shader's binding numbers for one bind group.
struct Bindings<'a> {
    params: &'a wgpu::Buffer,
    agents: &'a wgpu::Buffer,
    labels: [&'a wgpu::Buffer; 2],
    /// The hint grid: labels[src] is read, labels[1 - src] written.
    src: usize,
    fusion: Option<Fusion<'a>>,
    /// Whether the first pass is the tree query (its queue is `queue_exact`).
    tree: bool,
}
