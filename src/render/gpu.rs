//! The GPU renderer: `shaders/render.wgsl` in one compute dispatch, off-screen.
//!
//! Input: a [`Scene`], encoded on the CPU ([`super::encode`]) and uploaded. Output: the
//! RGBA8 picture, written by the shader into a storage buffer, copied into a mappable buffer
//! and read back into an [`image::RgbaImage`]. No window or surface is involved.
//!
//! Every buffer is kept between frames and reallocated only when a frame needs more room
//! (the bind group is rebuilt only then), so a run of same-sized frames allocates once.

use super::encode::{self, Encoded, TILE};
use super::Scene;
use crate::error::{Error, Result};
use crate::gpu::{AdapterSummary, GpuContext};

const SHADER: &str = include_str!("../../shaders/render.wgsl");

/// A device buffer that grows on demand.
struct Slot {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buffer: Option<wgpu::Buffer>,
}

impl Slot {
    fn new(label: &'static str, usage: wgpu::BufferUsages) -> Slot {
        Slot {
            label,
            usage,
            buffer: None,
        }
    }

    /// Makes room for `bytes` (at least 64, one `Prim` or `Params`); returns whether the buffer
    /// was replaced.
    fn ensure(&mut self, ctx: &GpuContext, bytes: u64) -> Result<bool> {
        let bytes = bytes.max(64).next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
        if self.buffer.as_ref().is_some_and(|b| b.size() >= bytes) {
            return Ok(false);
        }
        if self.usage.contains(wgpu::BufferUsages::STORAGE) {
            ctx.check_storage_size(self.label, bytes)?;
        }
        self.buffer = Some(ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(self.label),
            size: bytes,
            usage: self.usage,
            mapped_at_creation: false,
        }));
        Ok(true)
    }

    fn get(&self) -> &wgpu::Buffer {
        self.buffer.as_ref().expect("ensured before use")
    }

    /// Ensures room for `data` and writes it at offset 0.
    fn upload(&mut self, ctx: &GpuContext, data: &[u8]) -> Result<bool> {
        let grew = self.ensure(ctx, data.len() as u64)?;
        if !data.is_empty() {
            // write_buffer needs a length that is a multiple of 4; all our data is.
            ctx.queue.write_buffer(self.get(), 0, data);
        }
        Ok(grew)
    }
}

/// Draws scenes with a compute shader; owns its pipeline and buffers.
pub struct GpuRenderer {
    ctx: GpuContext,
    pipeline: wgpu::ComputePipeline,
    params: Slot,
    density: Slot,
    labels: Slot,
    pixel_cells: Slot,
    colours: Slot,
    prims: Slot,
    tile_offsets: Slot,
    tile_prims: Slot,
    out: Slot,
    readback: Slot,
    bind_group: Option<wgpu::BindGroup>,
}

impl GpuRenderer {
    /// A renderer on the given device (compiles the shader).
    pub fn new(ctx: GpuContext) -> Result<GpuRenderer> {
        let pipeline = ctx.pipeline("render", SHADER, "main");
        ctx.check()?;
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        Ok(GpuRenderer {
            pipeline,
            params: Slot::new(
                "render params",
                wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            ),
            density: Slot::new("render density", storage),
            labels: Slot::new("render labels", storage),
            pixel_cells: Slot::new("render pixel cells", storage),
            colours: Slot::new("render colours", storage),
            prims: Slot::new("render prims", storage),
            tile_offsets: Slot::new("render tile offsets", storage),
            tile_prims: Slot::new("render tile prims", storage),
            out: Slot::new(
                "render output",
                wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            ),
            readback: Slot::new(
                "render readback",
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            ),
            bind_group: None,
            ctx,
        })
    }

    /// A renderer on a device of its own ([`GpuContext::new`]: the best adapter).
    pub fn open() -> Result<GpuRenderer> {
        GpuRenderer::new(GpuContext::new()?)
    }

    /// The adapter it runs on.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.ctx.adapter
    }

    /// Draws `scene` after validating it; blocks until the picture is read back.
    pub fn render(&mut self, scene: &Scene) -> Result<image::RgbaImage> {
        scene.validate()?;
        let enc = encode::encode(scene);
        self.upload(&enc, scene)?;
        let (w, h) = (enc.params.width, enc.params.height);
        let bytes = w as u64 * h as u64 * 4;

        let mut encoder = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("render"),
            });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("render"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, self.bind_group.as_ref(), &[]);
            pass.dispatch_workgroups(w.div_ceil(TILE), h.div_ceil(TILE), 1);
        }
        encoder.copy_buffer_to_buffer(self.out.get(), 0, self.readback.get(), 0, bytes);
        self.ctx.queue.submit([encoder.finish()]);

        let slice = self.readback.get().slice(..bytes);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.ctx.wait()?;
        match rx.try_recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(Error::Gpu(format!("mapping the frame: {e}"))),
            Err(_) => return Err(Error::Gpu("frame read-back did not complete".into())),
        }
        let pixels = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("reading the frame: {e}")))?;
            view.to_vec()
        };
        self.readback.get().unmap();
        image::RgbaImage::from_raw(w, h, pixels)
            .ok_or_else(|| Error::Gpu("frame read-back has the wrong size".into()))
    }

    fn upload(&mut self, enc: &Encoded, scene: &Scene) -> Result<()> {
        let ctx = &self.ctx;
        let out_bytes = enc.params.width as u64 * enc.params.height as u64 * 4;
        let mut grew = self.params.upload(ctx, bytemuck::bytes_of(&enc.params))?;
        grew |= self
            .density
            .upload(ctx, bytemuck::cast_slice(scene.density))?;
        grew |= self
            .labels
            .upload(ctx, bytemuck::cast_slice(scene.labels))?;
        grew |= self
            .pixel_cells
            .upload(ctx, bytemuck::cast_slice(&enc.pixel_cells))?;
        grew |= self
            .colours
            .upload(ctx, bytemuck::cast_slice(&enc.colours))?;
        grew |= self.prims.upload(ctx, bytemuck::cast_slice(&enc.prims))?;
        grew |= self
            .tile_offsets
            .upload(ctx, bytemuck::cast_slice(&enc.tile_offsets))?;
        grew |= self
            .tile_prims
            .upload(ctx, bytemuck::cast_slice(&enc.tile_prims))?;
        grew |= self.out.ensure(ctx, out_bytes)?;
        self.readback.ensure(ctx, out_bytes)?;
        if grew || self.bind_group.is_none() {
            let slots = [
                &self.params,
                &self.density,
                &self.labels,
                &self.pixel_cells,
                &self.colours,
                &self.prims,
                &self.tile_offsets,
                &self.tile_prims,
                &self.out,
            ];
            let entries: Vec<wgpu::BindGroupEntry> = slots
                .iter()
                .enumerate()
                .map(|(i, s)| wgpu::BindGroupEntry {
                    binding: i as u32,
                    resource: s.get().as_entire_binding(),
                })
                .collect();
            self.bind_group = Some(ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("render"),
                layout: &self.pipeline.get_bind_group_layout(0),
                entries: &entries,
            }));
        }
        Ok(())
    }
}
