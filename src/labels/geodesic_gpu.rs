//! The GPU geodesic stage (`shaders/geodesic.wgsl`): the Jacobi relaxation of
//! [`super::geodesic_sweep`] (its CPU twin, same integer arithmetic, same states bit for
//! bit), its pipelines and buffers.
//!
//! Inputs: the blocked-cell mask (uploaded once as bits), agent positions (seeded on the host
//! by [`geodesic_sweep::seeds`]), the range. Outputs on the device: the final cell states,
//! and after [`GeodesicStage::encode_finish`] the label grid (`NO_LABEL` for blocked,
//! unreached and out-of-range cells), the label grid the integrals read (free cells nobody
//! owns carry the label `uncovered`, so their mass is summed as one extra agent) and each
//! cell's first path bend.
//!
//! Iteration: [`BATCH`] iterations per submit, each three dispatches (list the cells with a
//! changed neighbour, size the list, relax the listed cells; the rest keep their state), each
//! counting its changed cells into its own counter slot; the host reads the slots after each submit and stops at the
//! first iteration that changed nothing (later ones in the batch change nothing either), or
//! errors past [`geodesic_sweep::iteration_bound`].

use super::geodesic_sweep::{self, CellState, Units};
use crate::error::{Error, Result};
use crate::gpu::buffers::{bind_group, dispatch, GrowBuffer, Staging};
use crate::gpu::{shader, GpuContext};
use crate::obstacles::Mask;
use crate::world::Frame;
use glam::DVec2;

/// Relaxation dispatches per submit (even, so each batch leaves the states in buffer 0).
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
    /// Iterations up to and including the first that changed nothing (as the twin counts).
    pub iterations: u32,
    /// Submits (each followed by one read-back of the counters).
    pub submits: u32,
}

struct Groups {
    init: wgpu::BindGroup,
    seed: wgpu::BindGroup,
    mark: [wgpu::BindGroup; 2],
    work_size: wgpu::BindGroup,
    relax: Vec<wgpu::BindGroup>,
    finish: wgpu::BindGroup,
}

/// Owns the geodesic pipelines and buffers.
pub struct GeodesicStage {
    init: wgpu::ComputePipeline,
    seed: wgpu::ComputePipeline,
    mark: wgpu::ComputePipeline,
    work_size: wgpu::ComputePipeline,
    relax: wgpu::ComputePipeline,
    finish: wgpu::ComputePipeline,
    params: wgpu::Buffer,
    mask: GrowBuffer,
    states: [GrowBuffer; 2],
    seeds: GrowBuffer,
    counters: GrowBuffer,
    /// The cells each iteration recomputes, and the indirect dispatch size over them.
    work: GrowBuffer,
    work_args: GrowBuffer,
    work_dispatch: GrowBuffer,
    labels: GrowBuffer,
    mass_labels: GrowBuffer,
    first: GrowBuffer,
    staging: Staging,
    slot: u64,
    groups: Option<Groups>,
    cells: u32,
    bound: u32,
}

impl GeodesicStage {
    /// Compiles the shader and allocates the grid buffers for `frame` with `mask` uploaded.
    pub fn new(ctx: &GpuContext, frame: &Frame, mask: &Mask) -> Result<GeodesicStage> {
        let cells = frame.grid.cells() as u64;
        let slot = ctx.limits.min_storage_buffer_offset_alignment.max(16) as u64;
        let storage = |label, bytes| GrowBuffer::storage(ctx, label, bytes);
        let stage = GeodesicStage {
            init: ctx.stage_pipeline(&shader::GEODESIC, "init"),
            seed: ctx.stage_pipeline(&shader::GEODESIC, "seed"),
            mark: ctx.stage_pipeline(&shader::GEODESIC, "mark"),
            work_size: ctx.stage_pipeline(&shader::GEODESIC, "work_size"),
            relax: ctx.stage_pipeline(&shader::GEODESIC, "relax"),
            finish: ctx.stage_pipeline(&shader::GEODESIC, "finish"),
            params: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("geodesic params"),
                size: std::mem::size_of::<GeoParams>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            mask: storage("geodesic mask", cells.div_ceil(32) * 4)?,
            states: [
                storage("geodesic states", cells * 32)?,
                storage("geodesic states", cells * 32)?,
            ],
            seeds: storage("geodesic seeds", 36)?,
            counters: storage("geodesic counters", BATCH as u64 * slot)?,
            work: storage("geodesic cell list", cells * 4)?,
            work_args: storage("geodesic cell list length", 32)?,
            work_dispatch: GrowBuffer::new(
                ctx,
                "geodesic cell list dispatch",
                16,
                wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::INDIRECT
                    | wgpu::BufferUsages::COPY_DST,
            )?,
            labels: storage("geodesic labels", cells * 4)?,
            mass_labels: storage("geodesic mass labels", cells * 4)?,
            first: storage("geodesic first bends", cells * 8)?,
            staging: Staging::new(ctx, "geodesic counters read-back")?,
            slot,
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
        let (p, m, s, c) = (&self.params, &self.mask, &self.states, &self.counters);
        let slot = self.slot;
        let (seeds, labels, mass, first) =
            (&self.seeds, &self.labels, &self.mass_labels, &self.first);
        let (init, seed, relax, finish) = (&self.init, &self.seed, &self.relax, &self.finish);
        let (mark, work_size, work, args) =
            (&self.mark, &self.work_size, &self.work, &self.work_args);
        let dispatch_args = &self.work_dispatch;
        let mark_group = |k: usize| {
            bind_group(
                ctx,
                mark,
                &[
                    (0, p.as_entire_binding()),
                    (1, m.buffer().as_entire_binding()),
                    (2, s[k].buffer().as_entire_binding()),
                    (3, s[1 - k].buffer().as_entire_binding()),
                    (9, work.buffer().as_entire_binding()),
                    (10, args.buffer().as_entire_binding()),
                ],
            )
        };
        self.groups.get_or_insert_with(|| Groups {
            init: bind_group(
                ctx,
                init,
                &[
                    (0, p.as_entire_binding()),
                    (3, s[0].buffer().as_entire_binding()),
                ],
            ),
            seed: bind_group(
                ctx,
                seed,
                &[
                    (0, p.as_entire_binding()),
                    (3, s[0].buffer().as_entire_binding()),
                    (5, seeds.buffer().as_entire_binding()),
                ],
            ),
            mark: [mark_group(0), mark_group(1)],
            work_size: bind_group(
                ctx,
                work_size,
                &[
                    (10, args.buffer().as_entire_binding()),
                    (11, dispatch_args.buffer().as_entire_binding()),
                ],
            ),
            relax: (0..BATCH as usize)
                .map(|k| {
                    let counter = wgpu::BufferBinding {
                        buffer: c.buffer(),
                        offset: k as u64 * slot,
                        size: wgpu::BufferSize::new(16),
                    };
                    bind_group(
                        ctx,
                        relax,
                        &[
                            (0, p.as_entire_binding()),
                            (1, m.buffer().as_entire_binding()),
                            (2, s[k % 2].buffer().as_entire_binding()),
                            (3, s[1 - k % 2].buffer().as_entire_binding()),
                            (4, wgpu::BindingResource::Buffer(counter)),
                            (9, work.buffer().as_entire_binding()),
                            (10, args.buffer().as_entire_binding()),
                        ],
                    )
                })
                .collect(),
            finish: bind_group(
                ctx,
                finish,
                &[
                    (0, p.as_entire_binding()),
                    (1, m.buffer().as_entire_binding()),
                    (2, s[0].buffer().as_entire_binding()),
                    (6, labels.buffer().as_entire_binding()),
                    (7, mass.buffer().as_entire_binding()),
                    (8, first.buffer().as_entire_binding()),
                ],
            ),
        })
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
        let units = Units::new(frame);
        let seeds = geodesic_sweep::seeds(frame, mask, &units, positions);
        let words: Vec<u32> = seeds
            .iter()
            .flat_map(|(c, s)| std::iter::once(*c).chain(bytemuck::cast::<CellState, [u32; 8]>(*s)))
            .collect();
        if self.seeds.ensure(ctx, words.len() as u64 * 4)? {
            self.groups = None;
        }
        if !words.is_empty() {
            ctx.queue
                .write_buffer(self.seeds.buffer(), 0, bytemuck::cast_slice(&words));
        }
        let params = GeoParams {
            width: frame.grid.width,
            height: frame.grid.height,
            n_seeds: seeds.len() as u32,
            wx: units.wx,
            wy: units.wy,
            limit: geodesic_sweep::range_units(&units, range),
            uncovered,
            _pad: 0,
        };
        ctx.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        let tiles = (
            frame.grid.width.div_ceil(shader::TILE_2D),
            frame.grid.height.div_ceil(shader::TILE_2D),
        );
        let counter_bytes = BATCH as u64 * self.slot;
        self.staging.ensure(ctx, counter_bytes)?;
        let mut stats = RunStats::default();
        loop {
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            encoder.clear_buffer(self.counters.buffer(), 0, None);
            if stats.submits == 0 {
                encoder.clear_buffer(self.work_args.buffer(), 0, None);
            }
            {
                let (init, seed, relax) =
                    (self.init.clone(), self.seed.clone(), self.relax.clone());
                let (mark, work_size) = (self.mark.clone(), self.work_size.clone());
                let args = self.work_dispatch.buffer().clone();
                let n_seeds = seeds.len() as u32;
                let first_batch = stats.submits == 0;
                let groups = self.groups(ctx);
                let mut pass = encoder.begin_compute_pass(&Default::default());
                if first_batch {
                    dispatch(&mut pass, &init, &groups.init, tiles);
                    if n_seeds > 0 {
                        dispatch(
                            &mut pass,
                            &seed,
                            &groups.seed,
                            (n_seeds.div_ceil(shader::GEODESIC_LIST_WORKGROUP), 1),
                        );
                    }
                }
                for (k, group) in groups.relax.iter().enumerate() {
                    dispatch(&mut pass, &mark, &groups.mark[k % 2], tiles);
                    dispatch(&mut pass, &work_size, &groups.work_size, (1, 1));
                    pass.set_pipeline(&relax);
                    pass.set_bind_group(0, group, &[]);
                    pass.dispatch_workgroups_indirect(&args, 0);
                }
            }
            encoder.copy_buffer_to_buffer(
                self.counters.buffer(),
                0,
                self.staging.buffer(),
                0,
                counter_bytes,
            );
            ctx.queue.submit([encoder.finish()]);
            stats.submits += 1;
            let data = self.staging.read(ctx, counter_bytes)?;
            let words: &[u32] = bytemuck::cast_slice(&data);
            let step = (self.slot / 4) as usize;
            let done = (0..BATCH as usize).find(|&k| words[k * step] == 0);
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
        let finish = self.finish.clone();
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
        self.states[0].buffer()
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
