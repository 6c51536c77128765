//! The GPU geodesic stage (`shaders/geodesic.wgsl`): the Jacobi relaxation of
//! [`super::geodesic_sweep`] (its CPU twin, same integer arithmetic, same states bit for
//! bit), its pipelines and buffers.
//!
//! Inputs: the blocked-cell mask (uploaded once as bits), agent positions, the range. The
//! starting point is computed on the host ([`geodesic_sweep::start`]: the owners line of
//! sight settles, by the CPU labeller's shortcut, about ten milliseconds at 1024^2; the
//! agents' anchors; their own seeds in unsettled cells) and uploaded each step (4 bytes a
//! cell); the shader builds the starting states and the frontier from it. Outputs on the
//! device: the final cell states, and after [`GeodesicStage::encode_finish`] the label grid
//! (`NO_LABEL` for blocked, unreached and out-of-range cells), the label grid the integrals
//! read (free cells nobody owns carry the label `uncovered`, so their mass is summed as one
//! extra agent) and each cell's first path bend.
//!
//! Iteration: [`BATCH`] iterations per submit, each six dispatches, all over lists, none over
//! the grid: list the free unsettled neighbours of the cells the last iteration changed and of
//! the frontier cells joining now ([`geodesic_sweep::activation`]; each cell once, by a
//! per-cell stamp), size that list, relax the listed cells into a side buffer, apply
//! the changed ones (stamping, listing and counting them into the iteration's counter slot),
//! size the changed list. The host reads the slots (and the last joining iteration) after each
//! submit and stops at the first iteration after the last join that changed nothing (later
//! ones in the batch change nothing either), or errors
//! past [`geodesic_sweep::iteration_bound`]. So an iteration costs about its changed cells,
//! not the grid: the relaxation only walks the shadows behind obstacles.

use super::geodesic_sweep::{self, CellState, Units};
use crate::error::{Error, Result};
use crate::gpu::buffers::{bind_group, dispatch, GrowBuffer, Staging};
use crate::gpu::{shader, GpuContext};
use crate::obstacles::Mask;
use crate::world::Frame;
use glam::DVec2;

/// Relaxation iterations per submit.
pub const BATCH: u32 = 32;

/// The uniform block of `geodesic.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct GeoParams {
    width: u32,
    height: u32,
    n_seeds: u32,
    wx: u32,
    wy: u32,
    limit: u32,
    uncovered: u32,
    _pad: u32,
}

/// What one relaxation took.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RunStats {
    /// Iterations up to and including the first after the last frontier cell joined that
    /// changed nothing (as the twin counts).
    pub iterations: u32,
    /// Submits (each followed by one read-back of the counters).
    pub submits: u32,
}

struct Groups {
    seed_visible: wgpu::BindGroup,
    seed: wgpu::BindGroup,
    frontier: wgpu::BindGroup,
    changed_size: wgpu::BindGroup,
    mark: wgpu::BindGroup,
    mark_frontier: wgpu::BindGroup,
    work_size: wgpu::BindGroup,
    relax: wgpu::BindGroup,
    apply: wgpu::BindGroup,
    finish: wgpu::BindGroup,
}

/// The stage's pipelines (cheap handles: a clone shares them).
#[derive(Clone)]
struct Pipelines {
    seed_visible: wgpu::ComputePipeline,
    seed: wgpu::ComputePipeline,
    frontier: wgpu::ComputePipeline,
    changed_size: wgpu::ComputePipeline,
    mark: wgpu::ComputePipeline,
    mark_frontier: wgpu::ComputePipeline,
    work_size: wgpu::ComputePipeline,
    relax: wgpu::ComputePipeline,
    apply: wgpu::ComputePipeline,
    finish: wgpu::ComputePipeline,
}

/// Owns the geodesic pipelines and buffers.
pub struct GeodesicStage {
    pipelines: Pipelines,
    params: wgpu::Buffer,
    mask: GrowBuffer,
    states: GrowBuffer,
    /// `relax`'s result per listed cell.
    next: GrowBuffer,
    seeds: GrowBuffer,
    /// Line-of-sight owner per cell, fixed-point position per agent.
    owners: GrowBuffer,
    anchors: GrowBuffer,
    counters: GrowBuffer,
    /// The cells each iteration recomputes and the cells it changed, with the indirect
    /// dispatch sizes over them and the list lengths (`args`).
    work: GrowBuffer,
    changed: GrowBuffer,
    args: GrowBuffer,
    work_dispatch: GrowBuffer,
    changed_dispatch: GrowBuffer,
    /// The frontier cells (each joins the relaxation at its own iteration) and the
    /// indirect dispatch size over them.
    frontier: GrowBuffer,
    frontier_dispatch: GrowBuffer,
    /// Per cell: when it last changed, when it was last listed.
    stamp: GrowBuffer,
    listed: GrowBuffer,
    labels: GrowBuffer,
    mass_labels: GrowBuffer,
    first: GrowBuffer,
    staging: Staging,
    groups: Option<Groups>,
    cells: u32,
    bound: u32,
}

/// An indirect-dispatch argument buffer the shader writes.
fn indirect(ctx: &GpuContext, label: &'static str) -> Result<GrowBuffer> {
    GrowBuffer::new(
        ctx,
        label,
        16,
        wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::INDIRECT | wgpu::BufferUsages::COPY_DST,
    )
}

impl GeodesicStage {
    /// Compiles the shader and allocates the grid buffers for `frame` with `mask` uploaded.
    pub fn new(ctx: &GpuContext, frame: &Frame, mask: &Mask) -> Result<GeodesicStage> {
        let cells = frame.grid.cells() as u64;
        let storage = |label, bytes| GrowBuffer::storage(ctx, label, bytes);
        let pipeline = |entry| ctx.stage_pipeline(&shader::GEODESIC, entry);
        let stage = GeodesicStage {
            pipelines: Pipelines {
                seed_visible: pipeline("seed_visible"),
                seed: pipeline("seed"),
                frontier: pipeline("frontier"),
                changed_size: pipeline("changed_size"),
                mark: pipeline("mark"),
                mark_frontier: pipeline("mark_frontier"),
                work_size: pipeline("work_size"),
                relax: pipeline("relax"),
                apply: pipeline("apply"),
                finish: pipeline("finish"),
            },
            params: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("geodesic params"),
                size: std::mem::size_of::<GeoParams>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            mask: storage("geodesic mask", cells.div_ceil(32) * 4)?,
            states: storage("geodesic states", cells * 32)?,
            next: storage("geodesic next states", cells * 32)?,
            seeds: storage("geodesic seeds", 36)?,
            owners: storage("geodesic visible owners", cells * 4)?,
            anchors: storage("geodesic anchors", 8)?,
            counters: storage("geodesic counters", BATCH as u64 * 4)?,
            work: storage("geodesic cell list", cells * 4)?,
            changed: storage("geodesic changed list", cells * 4)?,
            args: storage("geodesic list lengths", 32)?,
            work_dispatch: indirect(ctx, "geodesic cell list dispatch")?,
            changed_dispatch: indirect(ctx, "geodesic changed list dispatch")?,
            frontier: storage("geodesic frontier list", cells * 4)?,
            frontier_dispatch: indirect(ctx, "geodesic frontier list dispatch")?,
            stamp: storage("geodesic change stamps", cells * 4)?,
            listed: storage("geodesic list stamps", cells * 4)?,
            labels: storage("geodesic labels", cells * 4)?,
            mass_labels: storage("geodesic mass labels", cells * 4)?,
            first: storage("geodesic first bends", cells * 8)?,
            staging: Staging::new(ctx, "geodesic counters read-back")?,
            groups: None,
            cells: frame.grid.cells() as u32,
            bound: geodesic_sweep::iteration_bound(mask),
        };
        let mut bits = vec![0u32; frame.grid.cells().div_ceil(32)];
        for (c, _) in mask.blocked_cells().iter().enumerate().filter(|(_, &b)| b) {
            bits[c / 32] |= 1 << (c % 32);
        }
        ctx.queue
            .write_buffer(stage.mask.buffer(), 0, bytemuck::cast_slice(&bits));
        Ok(stage)
    }

    fn groups(&mut self, ctx: &GpuContext) -> &Groups {
        let p = &self.pipelines;
        let params = self.params.as_entire_binding();
        let counters = wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: self.counters.buffer(),
            offset: 0,
            size: wgpu::BufferSize::new(BATCH as u64 * 4),
        });
        // Binding numbers of geodesic.wgsl.
        fn b(k: u32, g: &GrowBuffer) -> (u32, wgpu::BindingResource<'_>) {
            (k, g.buffer().as_entire_binding())
        }
        let (mask, states, next, seeds) = (
            b(1, &self.mask),
            b(2, &self.states),
            b(3, &self.next),
            b(5, &self.seeds),
        );
        let (labels, mass, first) = (
            b(6, &self.labels),
            b(7, &self.mass_labels),
            b(8, &self.first),
        );
        let (work, args, work_dispatch) = (
            b(9, &self.work),
            b(10, &self.args),
            b(11, &self.work_dispatch),
        );
        let (changed, changed_dispatch, stamp, listed) = (
            b(12, &self.changed),
            b(13, &self.changed_dispatch),
            b(14, &self.stamp),
            b(15, &self.listed),
        );
        let (owners, anchors) = (b(16, &self.owners), b(17, &self.anchors));
        let (frontier, frontier_dispatch) = (b(18, &self.frontier), b(19, &self.frontier_dispatch));
        let u = (0, params);
        let group = |pipeline: &wgpu::ComputePipeline,
                     entries: &[&(u32, wgpu::BindingResource)]| {
            let entries: Vec<(u32, wgpu::BindingResource)> =
                entries.iter().map(|&e| e.clone()).collect();
            bind_group(ctx, pipeline, &entries)
        };
        self.groups.get_or_insert_with(|| Groups {
            seed_visible: group(&p.seed_visible, &[&u, &states, &owners, &anchors]),
            seed: group(&p.seed, &[&u, &states, &seeds]),
            frontier: group(
                &p.frontier,
                &[&u, &mask, &states, &frontier, &args, &stamp, &owners],
            ),
            changed_size: group(
                &p.changed_size,
                &[&args, &changed_dispatch, &frontier_dispatch],
            ),
            mark: group(
                &p.mark,
                &[&u, &mask, &work, &args, &changed, &listed, &owners],
            ),
            mark_frontier: group(
                &p.mark_frontier,
                &[&u, &mask, &work, &args, &frontier, &stamp, &listed, &owners],
            ),
            work_size: group(&p.work_size, &[&args, &work_dispatch]),
            relax: group(&p.relax, &[&u, &mask, &states, &next, &work, &args, &stamp]),
            apply: group(
                &p.apply,
                &[
                    &next,
                    &states,
                    &work,
                    &args,
                    &changed,
                    &stamp,
                    &(4, counters),
                ],
            ),
            finish: group(&p.finish, &[&u, &mask, &states, &labels, &mass, &first]),
        })
    }

    /// Uploads the starting point ([`geodesic_sweep::start`]) and the parameters; returns
    /// the number of listed seeds.
    fn upload(
        &mut self,
        ctx: &GpuContext,
        frame: &Frame,
        mask: &Mask,
        positions: &[DVec2],
        range: Option<f64>,
        uncovered: u32,
    ) -> Result<u32> {
        let units = Units::new(frame);
        let start = geodesic_sweep::start(frame, mask, &units, positions);
        let words: Vec<u32> = start
            .seeds
            .iter()
            .flat_map(|(c, s)| std::iter::once(*c).chain(bytemuck::cast::<CellState, [u32; 8]>(*s)))
            .collect();
        let anchors: Vec<u32> = start.anchors.iter().flatten().copied().collect();
        let grew_seeds = self.seeds.ensure(ctx, words.len() as u64 * 4)?;
        let grew_anchors = self.anchors.ensure(ctx, anchors.len() as u64 * 4)?;
        if grew_seeds || grew_anchors {
            self.groups = None;
        }
        for (buffer, data) in [
            (&self.seeds, &words),
            (&self.anchors, &anchors),
            (&self.owners, &start.owners),
        ] {
            if !data.is_empty() {
                ctx.queue
                    .write_buffer(buffer.buffer(), 0, bytemuck::cast_slice(data));
            }
        }
        let params = GeoParams {
            width: frame.grid.width,
            height: frame.grid.height,
            n_seeds: start.seeds.len() as u32,
            wx: units.wx,
            wy: units.wy,
            limit: geodesic_sweep::range_units(&units, range),
            uncovered,
            _pad: 0,
        };
        ctx.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        Ok(params.n_seeds)
    }

    /// Seeds the agents and relaxes until no cell changes (several submits, each followed by
    /// a read-back of the counters). `uncovered` is the label [`Self::encode_finish`] gives
    /// free cells nobody owns in [`Self::mass_labels`].
    pub fn run(
        &mut self,
        ctx: &GpuContext,
        frame: &Frame,
        mask: &Mask,
        positions: &[DVec2],
        range: Option<f64>,
        uncovered: u32,
    ) -> Result<RunStats> {
        let n_seeds = self.upload(ctx, frame, mask, positions, range, uncovered)?;
        let tiles = (
            frame.grid.width.div_ceil(shader::TILE_2D),
            frame.grid.height.div_ceil(shader::TILE_2D),
        );
        let counter_bytes = BATCH as u64 * 4;
        // The counters, then the list lengths (word 6: the last iteration a frontier cell
        // joins at).
        let read_bytes = counter_bytes + 32;
        self.staging.ensure(ctx, read_bytes)?;
        let mut stats = RunStats::default();
        loop {
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            encoder.clear_buffer(self.counters.buffer(), 0, None);
            let first_batch = stats.submits == 0;
            if first_batch {
                for b in [&self.args, &self.stamp, &self.listed] {
                    encoder.clear_buffer(b.buffer(), 0, None);
                }
            }
            {
                let (work_args, changed_args, frontier_args) = (
                    self.work_dispatch.buffer().clone(),
                    self.changed_dispatch.buffer().clone(),
                    self.frontier_dispatch.buffer().clone(),
                );
                // A clone of the handles, so `groups` may borrow `self` mutably.
                let p = self.pipelines.clone();
                let groups = self.groups(ctx);
                let mut pass = encoder.begin_compute_pass(&Default::default());
                if first_batch {
                    dispatch(&mut pass, &p.seed_visible, &groups.seed_visible, tiles);
                    if n_seeds > 0 {
                        let g = n_seeds.div_ceil(shader::GEODESIC_LIST_WORKGROUP);
                        dispatch(&mut pass, &p.seed, &groups.seed, (g, 1));
                    }
                    dispatch(&mut pass, &p.frontier, &groups.frontier, tiles);
                    dispatch(&mut pass, &p.changed_size, &groups.changed_size, (1, 1));
                }
                let indirect = |pass: &mut wgpu::ComputePass<'_>, pipeline, group, args| {
                    pass.set_pipeline(pipeline);
                    pass.set_bind_group(0, group, &[]);
                    pass.dispatch_workgroups_indirect(args, 0);
                };
                for _ in 0..BATCH {
                    indirect(&mut pass, &p.mark, &groups.mark, &changed_args);
                    indirect(
                        &mut pass,
                        &p.mark_frontier,
                        &groups.mark_frontier,
                        &frontier_args,
                    );
                    dispatch(&mut pass, &p.work_size, &groups.work_size, (1, 1));
                    indirect(&mut pass, &p.relax, &groups.relax, &work_args);
                    indirect(&mut pass, &p.apply, &groups.apply, &work_args);
                    dispatch(&mut pass, &p.changed_size, &groups.changed_size, (1, 1));
                }
            }
            encoder.copy_buffer_to_buffer(
                self.counters.buffer(),
                0,
                self.staging.buffer(),
                0,
                counter_bytes,
            );
            encoder.copy_buffer_to_buffer(
                self.args.buffer(),
                0,
                self.staging.buffer(),
                counter_bytes,
                32,
            );
            ctx.queue.submit([encoder.finish()]);
            stats.submits += 1;
            let data = self.staging.read(ctx, read_bytes)?;
            let words: &[u32] = bytemuck::cast_slice(&data);
            let last = words[BATCH as usize + 6];
            // The first iteration k after the last frontier cell joined that changed nothing.
            let base = stats.iterations;
            let done = (0..BATCH as usize).find(|&i| base + i as u32 + 1 > last && words[i] == 0);
            if let Some(k) = done {
                stats.iterations += k as u32 + 1;
                return Ok(stats);
            }
            stats.iterations += BATCH;
            if stats.iterations >= self.bound {
                return Err(Error::Gpu(format!(
                    "the geodesic relaxation did not settle in {} iterations (bound {})",
                    stats.iterations, self.bound
                )));
            }
        }
    }

    /// Records the pass that writes the label grids and first bends from the final states.
    pub fn encode_finish(
        &mut self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        frame: &Frame,
    ) {
        let finish = self.pipelines.finish.clone();
        let groups = self.groups(ctx);
        dispatch(
            pass,
            &finish,
            &groups.finish,
            (
                frame.grid.width.div_ceil(shader::TILE_2D),
                frame.grid.height.div_ceil(shader::TILE_2D),
            ),
        );
    }

    /// The final cell states (8 words each, as [`CellState`]).
    pub fn states(&self) -> &wgpu::Buffer {
        self.states.buffer()
    }

    /// Owner per cell, `NO_LABEL` where unlabelled (after [`Self::encode_finish`]).
    pub fn labels(&self) -> &wgpu::Buffer {
        self.labels.buffer()
    }

    /// Owner per cell with free unowned cells labelled `uncovered` (for the integrals).
    pub fn mass_labels(&self) -> &wgpu::Buffer {
        self.mass_labels.buffer()
    }

    /// First bend per cell (two fixed-point words, `NONE` for none).
    pub fn first(&self) -> &wgpu::Buffer {
        self.first.buffer()
    }

    /// Grid cells.
    pub fn cells(&self) -> u32 {
        self.cells
    }
}

/// Reads `bytes` of `buffer` back (one submit), for tests and one-off labelling.
fn read(ctx: &GpuContext, buffer: &wgpu::Buffer, bytes: u64) -> Result<Vec<u8>> {
    let mut staging = Staging::new(ctx, "geodesic read-back")?;
    staging.ensure(ctx, bytes)?;
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    encoder.copy_buffer_to_buffer(buffer, 0, staging.buffer(), 0, bytes);
    ctx.queue.submit([encoder.finish()]);
    staging.read(ctx, bytes)
}

/// Geodesic labels on the GPU, one call: the final states (as the twin's
/// [`geodesic_sweep::relax_all`] returns them) and the run's statistics.
pub fn states(
    ctx: &GpuContext,
    frame: &Frame,
    mask: &Mask,
    positions: &[DVec2],
) -> Result<(Vec<CellState>, RunStats)> {
    let mut stage = GeodesicStage::new(ctx, frame, mask)?;
    let stats = stage.run(ctx, frame, mask, positions, None, positions.len() as u32)?;
    let data = read(ctx, stage.states(), frame.grid.cells() as u64 * 32)?;
    Ok((bytemuck::cast_slice(&data).to_vec(), stats))
}
