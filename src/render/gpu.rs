//! The GPU renderer: `shaders/render.wgsl` in one compute dispatch, off-screen.
//!
//! Input: a [`Scene`], encoded on the CPU ([`super::encode`]) and uploaded. Its grids are
//! uploaded when they are host slices ([`Cells::Host`]); device buffers ([`Cells::Device`],
//! e.g. the engine's Psi and labels on a shared [`GpuContext`]) are bound as they are, so
//! nothing grid-sized crosses the bus. Output: the RGBA8 picture, written by the shader into
//! a storage buffer, copied into a mappable buffer and read back into an
//! [`image::RgbaImage`]. No window or surface is involved.
//!
//! Every buffer is kept between frames and reallocated only when a frame needs more room;
//! the bind group is rebuilt only then or when the bound device grids change (the engine's
//! flood alternates between two label buffers), so a run of same-sized frames allocates
//! once.

use super::encode::{self, Encoded, TILE};
use super::{Cells, Scene};
use crate::error::{Error, Result};
use crate::gpu::buffers::{self, GrowBuffer, Staging};
use crate::gpu::{shader, AdapterSummary, GpuContext};

/// Room for one `Prim` or `Params`: no binding may be smaller than one element.
const MIN_BYTES: u64 = 64;

/// Ensures room for `data` in `buf` and writes it at offset 0; returns whether the buffer
/// was replaced.
fn upload(ctx: &GpuContext, buf: &mut GrowBuffer, data: &[u8]) -> Result<bool> {
    let grew = buf.ensure(ctx, data.len() as u64)?;
    if !data.is_empty() {
        // write_buffer needs a multiple of 4 bytes: every array here is of 4-byte words.
        ctx.queue.write_buffer(buf.buffer(), 0, data);
    }
    Ok(grew)
}

/// Draws scenes with a compute shader; owns its pipeline and buffers.
pub struct GpuRenderer {
    ctx: GpuContext,
    pipeline: wgpu::ComputePipeline,
    /// Bindings 0 to 8 in shader order: params, density, labels, pixel_cells, colours,
    /// prims, tile_offsets, tile_prims, out.
    slots: [GrowBuffer; 9],
    readback: Staging,
    bind_group: Option<wgpu::BindGroup>,
    /// The device grids (density, labels) the bind group uses in place of slots 1 and 2;
    /// `None` when it uses the slots.
    bound_grids: Option<(wgpu::Buffer, wgpu::Buffer)>,
}

const PARAMS: usize = 0;
const DENSITY: usize = 1;
const LABELS: usize = 2;
const OUT: usize = 8;

impl GpuRenderer {
    /// A renderer on the given device (compiles the shader).
    pub fn new(ctx: GpuContext) -> Result<GpuRenderer> {
        let pipeline = ctx.stage_pipeline(&shader::RENDER, "main");
        ctx.check()?;
        let input = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let make = |label, usage| GrowBuffer::new(&ctx, label, MIN_BYTES, usage);
        let slots = [
            make(
                "render params",
                wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            )?,
            make("render density", input)?,
            make("render labels", input)?,
            make("render pixel cells", input)?,
            make("render colours", input)?,
            make("render prims", input)?,
            make("render tile offsets", input)?,
            make("render tile prims", input)?,
            make(
                "render output",
                wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            )?,
        ];
        Ok(GpuRenderer {
            pipeline,
            slots,
            readback: Staging::new(&ctx, "render readback")?,
            bind_group: None,
            bound_grids: None,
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

    /// The device it draws on.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// Draws `scene` after validating it; blocks until the picture is read back. Device
    /// grids must be on this renderer's device.
    pub fn render(&mut self, scene: &Scene) -> Result<image::RgbaImage> {
        scene.validate()?;
        if let Cells::Device(g) = scene.cells {
            if !g.context.same_device(&self.ctx) {
                return Err(Error::Render(
                    "the scene's grids are on another GPU device than the renderer's \
                     (Renderer::on_engine_device shares the engine's)"
                        .into(),
                ));
            }
        }
        let mut enc = encode::encode(scene);
        if let Cells::Device(g) = scene.cells {
            // The device grid holds Psi times a power of two: scale the colour range alike
            // (exact in binary, so the colours equal those of the host values).
            let s = g.density_scale as f32;
            enc.params.cmin *= s;
            enc.params.inv_range /= s;
        }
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
            let group = self.bind_group.as_ref().expect("built by upload");
            let counts = (w.div_ceil(TILE), h.div_ceil(TILE));
            buffers::dispatch(&mut pass, &self.pipeline, group, counts);
        }
        let out = self.slots[OUT].buffer();
        encoder.copy_buffer_to_buffer(out, 0, self.readback.buffer(), 0, bytes);
        self.ctx.queue.submit([encoder.finish()]);
        let pixels = self.readback.read(&self.ctx, bytes)?;
        image::RgbaImage::from_raw(w, h, pixels)
            .ok_or_else(|| Error::Gpu("frame read-back has the wrong size".into()))
    }

    fn upload(&mut self, enc: &Encoded, scene: &Scene) -> Result<()> {
        let ctx = &self.ctx;
        let out_bytes = enc.params.width as u64 * enc.params.height as u64 * 4;
        let (host, device): ([&[u8]; 2], _) = match scene.cells {
            Cells::Host { density, labels } => (
                [bytemuck::cast_slice(density), bytemuck::cast_slice(labels)],
                None,
            ),
            Cells::Device(g) => ([&[], &[]], Some((g.density.clone(), g.labels.clone()))),
        };
        let data: [&[u8]; 8] = [
            bytemuck::bytes_of(&enc.params),
            host[0],
            host[1],
            bytemuck::cast_slice(&enc.pixel_cells),
            bytemuck::cast_slice(&enc.colours),
            bytemuck::cast_slice(&enc.prims),
            bytemuck::cast_slice(&enc.tile_offsets),
            bytemuck::cast_slice(&enc.tile_prims),
        ];
        let mut grew = false;
        for (i, (slot, bytes)) in self.slots[PARAMS..OUT].iter_mut().zip(data).enumerate() {
            // Device grids are bound in place of their slots, which keep their contents.
            if device.is_none() || !matches!(i, DENSITY | LABELS) {
                grew |= upload(ctx, slot, bytes)?;
            }
        }
        grew |= self.slots[OUT].ensure(ctx, out_bytes)?;
        self.readback.ensure(ctx, out_bytes)?;
        if grew || self.bind_group.is_none() || device != self.bound_grids {
            let entries: Vec<(u32, wgpu::BindingResource)> = self
                .slots
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let buffer = match (&device, i) {
                        (Some((d, _)), DENSITY) => d,
                        (Some((_, l)), LABELS) => l,
                        _ => s.buffer(),
                    };
                    (i as u32, buffer.as_entire_binding())
                })
                .collect();
            self.bind_group = Some(buffers::bind_group(ctx, &self.pipeline, &entries));
            self.bound_grids = device;
        }
        Ok(())
    }
}
