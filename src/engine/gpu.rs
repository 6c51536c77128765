//! The GPU backend of [`crate::Engine`]: density -> labels -> integrals -> neighbours in one submit and one read-back.
//!
//! Owns the shared uniform block and the four stages; every buffer persists across steps and
//! grows only when the grid or the agent count does. Per agent the step reads back the
//! compact record of `shaders/finalise.wgsl` (20 bytes, 24 with costs; see
//! [`crate::integrals::compact`]), not the 64 bytes of raw moments. Every submit and
//! read-back is counted ([`TransferCounts`]) so tests and `bench --json` can show a step is
//! one of each, and so is the step's grid traffic ([`crate::gpu::traffic`]).
//!
//! With exact labels the reduction runs inside the labelling's first pass (see
//! [`crate::labels::gpu_certify::Fusion`]): the grid's labels and Psi are read once, and the
//! separate reduction pass is skipped, unless the plan turns that off (for tests and timings
//! comparing the two; the sums are the same bits). On a step whose density the Psi grid does
//! not hold yet, that pass also evaluates the density and writes the grid, and the density
//! pass is skipped ([`crate::EngineConfig::fused_density`]; same WGSL, same bits).

use super::plan::{StepPlan, TransferCounts};
use crate::density::gpu::DensityStage;
use crate::density::ResolvedDensity;
use crate::error::{Error, Result};
use crate::gpu::buffers::Staging;
use crate::gpu::params::Params;
use crate::gpu::traffic::{buffers, GridTraffic};
use crate::gpu::{AdapterSummary, GpuContext, GridBuffers};
use crate::integrals::compact::{self, Record};
use crate::integrals::fixed_twin::Quantisation;
use crate::integrals::gpu::IntegralStage;
use crate::integrals::{self, CellStats};
use crate::labels::flood_walk;
use crate::labels::gpu::LabelStage;
use crate::labels::gpu_certify::{FusedDensity, Fusion};
use crate::labels::jfa_twin::seed_cells;
use crate::neighbours::gpu::NeighbourStage;
use crate::world::Frame;
use glam::DVec2;

mod geo;
mod passes;

/// The GPU backend of [`crate::Engine`].
pub(crate) struct GpuBackend {
    ctx: GpuContext,
    frame: Frame,
    params: wgpu::Buffer,
    density: DensityStage,
    labels: LabelStage,
    integrals: IntegralStage,
    neighbours: NeighbourStage,
    staging: Staging,
    /// Pairs emitted by the last step: the next step reads back about that many, not the
    /// whole pair buffer (which is sized for the worst case), and fetches the rest only if
    /// more were emitted.
    pairs_hint: u64,
    /// Cells the last step's exact labelling queued for its exact pass and for its
    /// brute-force fallback.
    label_queues: [u32; 2],
    /// Label-grid bytes read back to the host so far (frames drawn on this device need none).
    label_bytes_read: u64,
    /// The prescale of the density the Psi buffer holds (see [`GridBuffers::density_scale`]).
    density_scale: f64,
    /// Submits and read-backs since the backend was opened.
    total: TransferCounts,
    /// Those of the last [`GpuBackend::integrate`] call.
    last_step: TransferCounts,
    /// Obstacles or a range: steps go to [`GpuBackend::integrate_geo`].
    geo: Option<geo::GpuGeo>,
}

/// Byte layout of one read-back: compact records, pair counter (16 bytes), pairs, labels,
/// the tree query's queue header (16 bytes, when it ran).
pub(super) struct ReadbackLayout {
    acc: u64,
    counter: u64,
    pairs: u64,
    labels: u64,
    queue: u64,
}

impl ReadbackLayout {
    /// Bytes in all.
    pub(super) fn total(&self) -> u64 {
        self.acc + self.counter + self.pairs + self.labels + self.queue
    }
}

/// A step recorded into an encoder whose results are not read back yet.
pub(super) struct Pending {
    pub(super) layout: ReadbackLayout,
    /// Whether the first labelling pass was the tree query (else brute force), and whether
    /// it took the reduction in: what the queued cells' passes touch.
    pub(super) tree: bool,
    pub(super) fused: bool,
    quant: Quantisation,
    shifts: [u32; 2],
    params: Params,
}

impl GpuBackend {
    pub fn new(ctx: GpuContext, frame: Frame) -> Result<GpuBackend> {
        let cells = frame.grid.cells() as u64 * 4;
        ctx.check_storage_size(
            &format!("a {}x{} grid of f32", frame.grid.width, frame.grid.height),
            cells,
        )?;
        let params = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("params"),
            size: std::mem::size_of::<Params>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut pipeline = GpuBackend {
            density: DensityStage::new(&ctx)?,
            labels: LabelStage::new(&ctx)?,
            integrals: IntegralStage::new(&ctx)?,
            neighbours: NeighbourStage::new(&ctx)?,
            staging: Staging::new(&ctx, "read-back")?,
            pairs_hint: 0,
            label_queues: [0; 2],
            label_bytes_read: 0,
            density_scale: 1.0,
            total: TransferCounts::default(),
            last_step: TransferCounts::default(),
            geo: None,
            params,
            frame,
            ctx,
        };
        pipeline.ensure(1)?;
        pipeline.ctx.check()?;
        Ok(pipeline)
    }

    /// A backend whose steps label by the geodesic relaxation (obstacles or a range).
    pub fn with_geo(
        ctx: GpuContext,
        frame: Frame,
        step: super::geo::GeoStep,
    ) -> Result<GpuBackend> {
        let mut backend = GpuBackend::new(ctx, frame)?;
        backend.geo = Some(geo::GpuGeo::new(&backend.ctx, &frame, step)?);
        Ok(backend)
    }

    /// The blocked-cell mask, when there are obstacles.
    pub fn mask(&self) -> Option<&crate::obstacles::Mask> {
        self.geo.as_ref().and_then(|g| g.step.mask.as_ref())
    }

    /// Iterations of the last step's geodesic relaxation (`None` without one).
    pub fn geodesic_iterations(&self) -> Option<u32> {
        self.geo.as_ref().map(|g| g.iterations)
    }

    /// The label grid steps leave on the device.
    fn label_output(&self) -> &wgpu::Buffer {
        match &self.geo {
            Some(g) => g.stage.labels(),
            None => self.labels.output(),
        }
    }

    pub fn adapter(&self) -> &AdapterSummary {
        &self.ctx.adapter
    }

    /// The device and queue (a clone shares them, e.g. with the frame renderer).
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// The Psi grid and the label grid the last step left on the device.
    pub fn grids(&self) -> GridBuffers<'_> {
        GridBuffers {
            context: &self.ctx,
            density: self.density.psi(),
            density_scale: self.density_scale,
            labels: self.label_output(),
        }
    }

    /// Label-grid bytes read back to the host so far.
    pub fn label_bytes_read(&self) -> u64 {
        self.label_bytes_read
    }

    /// Submits and read-backs since the backend was opened.
    pub fn transfers(&self) -> TransferCounts {
        self.total
    }

    /// Submits and read-backs of the last step.
    pub fn last_step_transfers(&self) -> TransferCounts {
        self.last_step
    }

    /// Label passes of the last step (see [`crate::labels::gpu::LabelStage::passes`]).
    pub fn label_passes(&self) -> usize {
        self.labels.passes()
    }

    /// Cells of the last step that the exact labelling queued for its exact pass and for
    /// its brute-force fallback.
    pub fn label_queues(&self) -> [u32; 2] {
        self.label_queues
    }

    /// Sets the tree query's per-cell iteration budget (for tests of the fallback).
    pub fn set_certify_budget(&mut self, budget: u32) {
        self.labels.set_certify_budget(budget);
    }

    /// Destroys the device, as a driver reset would (for tests of the error path).
    pub fn lose_device(&self) {
        self.ctx.device.destroy();
    }

    fn ensure(&mut self, n: usize) -> Result<()> {
        let frame = self.frame;
        if self.density.ensure(&self.ctx, &frame)? {
            self.integrals.invalidate();
        }
        self.labels.ensure(&self.ctx, &frame, n)?;
        self.integrals.ensure(&self.ctx, n)?;
        // Room for 16 boundary runs per agent, but never more than a quarter of the cells
        // (each cell emits at most two); larger outputs grow the buffer on demand.
        let pairs = (16 * n as u64).min(frame.grid.cells() as u64 / 4 + 1024);
        self.neighbours.ensure(&self.ctx, pairs)?;
        Ok(())
    }

    fn layout(&self, n: usize, plan: &StepPlan, tree: bool) -> ReadbackLayout {
        let acc = IntegralStage::record_bytes(n, plan.costs);
        let pairs = if plan.neighbours {
            // The last step's count and a margin (agents move little between steps), or 1024
            // pairs before the first step. More pairs than this cost a second read.
            let margin = if self.pairs_hint == 0 {
                1024
            } else {
                self.pairs_hint / 4 + 64
            };
            let expected = self.pairs_hint + margin;
            expected.min(self.neighbours.capacity() as u64) * 8
        } else {
            0
        };
        let labels = if plan.read_labels {
            self.frame.grid.cells() as u64 * 4
        } else {
            0
        };
        ReadbackLayout {
            acc,
            counter: if plan.neighbours { 16 } else { 0 },
            pairs,
            labels,
            queue: if tree { 16 } else { 0 },
        }
    }

    pub fn integrate(
        &mut self,
        plan: &StepPlan,
        density: &ResolvedDensity<'_>,
        positions: &[DVec2],
    ) -> Result<CellStats> {
        let before = self.total;
        let result = self.integrate_counted(plan, density, positions);
        self.last_step = self.total.since(&before);
        result
    }

    fn integrate_counted(
        &mut self,
        plan: &StepPlan,
        density: &ResolvedDensity<'_>,
        positions: &[DVec2],
    ) -> Result<CellStats> {
        if self.geo.is_some() {
            return self.integrate_geo(plan, density, positions);
        }
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        let pending = self.encode_step(&mut encoder, plan, density, positions)?;
        let bytes = pending.layout.total();
        self.staging.ensure(&self.ctx, bytes)?;
        let dst = self.staging.buffer().clone();
        self.copy_results(&mut encoder, &dst, 0, &pending.layout);
        let data = self.submit_and_read(encoder, bytes)?;
        self.decode_step(
            pending,
            bytemuck::cast_slice(&data),
            plan,
            density,
            positions,
        )
    }

    /// Records one step (clears, then one compute pass) into `encoder`; the results stay on
    /// the device until [`GpuBackend::copy_results`] copies them out.
    pub(super) fn encode_step(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        plan: &StepPlan,
        density: &ResolvedDensity<'_>,
        positions: &[DVec2],
    ) -> Result<Pending> {
        let n = positions.len();
        self.ensure(n)?;
        let frame = self.frame;
        let labelling = plan.labels.resolve(n);
        let (grid_pos, bin_of) = seed_cells(&frame, positions);
        let adapter = &self.ctx.adapter;
        flood_walk::check(
            &frame,
            &bin_of,
            labelling,
            plan.warm_start,
            adapter.software,
            &adapter.name,
        )?;
        self.labels.upload(&self.ctx, &grid_pos, &bin_of);
        self.labels
            .prepare(&self.ctx, &frame, positions, &grid_pos, labelling)?;
        let (quant, shifts, params) = self.write_params(plan, density, n);
        self.labels.clear(encoder, &frame, labelling);
        self.clear_sums(encoder, plan, n);
        let fused = plan.fused_reduction && self.labels.can_fuse(labelling);
        let cells = frame.grid.cells() as u64;
        let mut traffic = GridTraffic::default();
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            let evaluate = self.upload_density(density, &quant)?;
            // A density the grid does not hold yet is evaluated by the first labelling pass
            // where it can take it in, else by its own pass.
            let inline =
                evaluate && fused && plan.fused_density && self.labels.can_fuse_density(labelling);
            if evaluate && !inline {
                self.density.record(&mut pass, &frame);
                traffic.pass(cells, buffers::DENSITY);
            }
            let (terms, images) = self.density.terms_and_images();
            let fusion = fused.then_some(Fusion {
                psi: self.density.psi(),
                acc: self.integrals.accumulators(),
                density: FusedDensity { terms, images },
                evaluate: inline,
            });
            self.labels.encode(
                &self.ctx,
                &mut pass,
                &self.params,
                &frame,
                &grid_pos,
                labelling,
                plan.warm_start,
                fusion,
            );
            traffic = traffic.plus(self.labels.grid_traffic());
            let labels = self.labels.output().clone();
            if !fused {
                traffic.pass(cells, buffers::INTEGRALS);
            }
            if plan.neighbours {
                traffic.pass(cells, buffers::NEIGHBOURS);
            }
            let mass_labels = (!fused).then_some(&labels);
            self.encode_sums(&mut pass, plan, mass_labels, &labels, n);
        }
        self.total.add_grid(traffic);
        Ok(Pending {
            tree: labelling.uses_tree(),
            fused,
            layout: self.layout(n, plan, labelling.is_exact()),
            quant,
            shifts,
            params,
        })
    }

    /// Decodes a step's read-back `words` (laid out as `pending.layout`), fetching the
    /// neighbour pairs again only if they outgrew what was read.
    pub(super) fn decode_step(
        &mut self,
        pending: Pending,
        words: &[u32],
        plan: &StepPlan,
        density: &ResolvedDensity<'_>,
        positions: &[DVec2],
    ) -> Result<CellStats> {
        let Pending {
            layout,
            tree,
            fused,
            quant,
            shifts,
            mut params,
        } = pending;
        let frame = self.frame;
        let at = |bytes: u64| (bytes / 4) as usize;
        if layout.queue > 0 {
            let at_queue = at(layout.acc + layout.counter + layout.pairs + layout.labels);
            self.label_queues = [words[at_queue], words[at_queue + 1]];
            let [exact, fallback] = self.label_queues.map(u64::from);
            let mut queued = GridTraffic::default();
            queued.visit(exact, buffers::EXACT_QUERY);
            queued.visit(fallback, buffers::OVERFLOW);
            if fused {
                // The cells the first pass queued: the exact pass's, or brute force's.
                queued.visit(if tree { exact } else { fallback }, buffers::QUEUED_MOMENTS);
            }
            self.total.add_grid(queued);
        }
        let agents = words[..at(layout.acc)]
            .chunks_exact(compact::record_words(plan.costs))
            .zip(positions)
            .map(|(w, &p)| Record::from_words(w, plan.costs).finish(&frame, &quant, shifts, p))
            .collect::<Vec<_>>();
        if let Some((k, a)) = agents
            .iter()
            .enumerate()
            .find(|(_, a)| !(a.mass.is_finite() && a.cost.is_finite()))
        {
            return Err(Error::BeyondGpuRange(format!(
                "agent {k}'s cell integrates to mass {:e}, cost {:e}: the density (bound {:e}) \
                 is too large for f64",
                a.mass,
                a.cost,
                density.bound()
            )));
        }
        let pairs_at = at(layout.acc + layout.counter);
        let labels_at = pairs_at + at(layout.pairs);
        let labels = plan
            .read_labels
            .then(|| words[labels_at..labels_at + at(layout.labels)].to_vec());
        let neighbours = if plan.neighbours {
            let emitted = words[at(layout.acc)] as u64;
            self.pairs_hint = emitted;
            if emitted > self.neighbours.capacity() as u64 {
                // Grow and re-run only the pair pass over the same labels.
                self.neighbours.ensure(&self.ctx, emitted)?;
                params.pair_capacity = self.neighbours.capacity();
                self.ctx
                    .queue
                    .write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
                self.pairs_again(&frame)?
            } else if emitted * 8 > layout.pairs {
                // All pairs are on the device; only more of them than expected: fetch them.
                self.read_pairs(emitted)?
            } else {
                let flat = &words[pairs_at..pairs_at + 2 * emitted as usize];
                let mut pairs: Vec<(u32, u32)> =
                    flat.chunks_exact(2).map(|p| (p[0], p[1])).collect();
                crate::neighbours::sort_dedup(&mut pairs);
                pairs
            }
        } else {
            Vec::new()
        };
        Ok(integrals::finish(agents, neighbours, labels))
    }

    /// Records the copies of what `layout` names into `dst` from byte `base` on.
    pub(super) fn copy_results(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        dst: &wgpu::Buffer,
        base: u64,
        layout: &ReadbackLayout,
    ) {
        let total = layout.total();
        self.label_bytes_read += layout.labels;
        encoder.copy_buffer_to_buffer(self.integrals.records(), 0, dst, base, layout.acc);
        let (counter, pairs) = self.neighbours.buffers();
        let at = base + layout.acc;
        if layout.pairs > 0 {
            encoder.copy_buffer_to_buffer(counter, 0, dst, at, layout.counter);
            encoder.copy_buffer_to_buffer(pairs, 0, dst, at + layout.counter, layout.pairs);
        }
        if layout.labels > 0 {
            encoder.copy_buffer_to_buffer(
                self.label_output(),
                0,
                dst,
                at + layout.counter + layout.pairs,
                layout.labels,
            );
        }
        if layout.queue > 0 {
            for (k, queue) in self.labels.certify_queues().into_iter().enumerate() {
                let at = base + total - layout.queue + 4 * k as u64;
                encoder.copy_buffer_to_buffer(queue, 0, dst, at, 4);
            }
        }
    }

    /// Copies what `layout` names into the staging buffer, submits, and maps it.
    fn read_back(
        &mut self,
        mut encoder: wgpu::CommandEncoder,
        layout: &ReadbackLayout,
    ) -> Result<Vec<u8>> {
        let total = layout.total();
        self.staging.ensure(&self.ctx, total)?;
        let dst = self.staging.buffer().clone();
        self.copy_results(&mut encoder, &dst, 0, layout);
        self.submit_and_read(encoder, total)
    }

    /// Submits `encoder` (whose last commands copy into the staging buffer) and maps the
    /// first `bytes` of the staging buffer: one submit and one read-back, counted.
    fn submit_and_read(&mut self, encoder: wgpu::CommandEncoder, bytes: u64) -> Result<Vec<u8>> {
        self.ctx.queue.submit([encoder.finish()]);
        self.total.submits += 1;
        let data = self.staging.read(&self.ctx, bytes)?;
        self.total.readbacks += 1;
        self.total.readback_bytes += bytes;
        Ok(data)
    }

    /// Reads back the first `emitted` pairs of the pair buffer.
    fn read_pairs(&mut self, emitted: u64) -> Result<Vec<(u32, u32)>> {
        let bytes = emitted * 8;
        self.staging.ensure(&self.ctx, bytes)?;
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(
            self.neighbours.buffers().1,
            0,
            self.staging.buffer(),
            0,
            bytes,
        );
        let data = self.submit_and_read(encoder, bytes)?;
        let words: &[u32] = bytemuck::cast_slice(&data);
        let mut pairs: Vec<(u32, u32)> = words.chunks_exact(2).map(|p| (p[0], p[1])).collect();
        crate::neighbours::sort_dedup(&mut pairs);
        Ok(pairs)
    }

    fn pairs_again(&mut self, frame: &Frame) -> Result<Vec<(u32, u32)>> {
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        self.neighbours.clear(&mut encoder);
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            let labels = self.label_output().clone();
            self.neighbours
                .encode(&self.ctx, &mut pass, &self.params, &labels, frame);
        }
        let layout = ReadbackLayout {
            acc: 0,
            counter: 16,
            pairs: self.neighbours.capacity() as u64 * 8,
            labels: 0,
            queue: 0,
        };
        let data = self.read_back(encoder, &layout)?;
        let words: &[u32] = bytemuck::cast_slice(&data);
        let emitted = (words[0] as usize).min(self.neighbours.capacity() as usize);
        let mut pairs: Vec<(u32, u32)> = words[4..4 + 2 * emitted]
            .chunks_exact(2)
            .map(|p| (p[0], p[1]))
            .collect();
        crate::neighbours::sort_dedup(&mut pairs);
        Ok(pairs)
    }
}
