//! GPU stage 1: evaluates the resolved density terms at every cell centre
//! (`shaders/density.wgsl`) into a device buffer of f32 Psi values that the later stages read.
//!
//! The terms are encoded in a small storage buffer; images are concatenated luminance planes.
//! The grid is re-evaluated only when the encoded terms or the frame change, so a static
//! density costs one pass for the whole run. Where the step fuses it in, the exact
//! labelling's first pass evaluates the density itself with the same WGSL
//! (`shaders/density_terms.wgsl`) and writes the grid, and this stage only uploads the terms
//! ([`DensityStage::upload`]) instead of also recording its pass ([`DensityStage::record`]).

use super::{Resolved, ResolvedDensity};
use crate::error::Result;
use crate::gpu::buffers::{bind_group, dispatch, GrowBuffer};
use crate::gpu::{shader, GpuContext};
use crate::world::Frame;

/// One term as the shader reads it (48 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct GpuTerm {
    kind: u32,
    img_offset: u32,
    img_w: u32,
    img_h: u32,
    p0: [f32; 4],
    p1: [f32; 4],
}

/// Encodes terms relative to the world's lower-left corner, every amplitude multiplied by
/// `prescale` (a power of two that brings the density's bound into f32's range, see
/// [`crate::integrals::fixed_twin::Quantisation`]); returns the terms and, in buffer order, the
/// image planes they index (borrowed: copied to the device only when they change).
pub(crate) fn encode<'a>(
    density: &ResolvedDensity<'a>,
    frame: &Frame,
    prescale: f64,
) -> (Vec<GpuTerm>, Vec<&'a [f32]>) {
    let (ox, oy) = (frame.world.x0, frame.world.y0);
    let mut images: Vec<&'a [f32]> = Vec::new();
    let mut texels = 0usize;
    let terms = density
        .terms
        .iter()
        .map(|t| {
            let mut g = GpuTerm {
                kind: 0,
                img_offset: 0,
                img_w: 0,
                img_h: 0,
                p0: [0.0; 4],
                p1: [0.0; 4],
            };
            match t {
                Resolved::Uniform(v) => g.p0[0] = (v * prescale) as f32,
                Resolved::Ring {
                    centre,
                    radius,
                    sigma2,
                    peak,
                    floor,
                } => {
                    g.kind = 1;
                    g.p0 = [
                        (centre.x - ox) as f32,
                        (centre.y - oy) as f32,
                        *radius as f32,
                        *sigma2 as f32,
                    ];
                    g.p1 = [
                        (peak * prescale) as f32,
                        (floor * prescale) as f32,
                        0.0,
                        0.0,
                    ];
                }
                Resolved::Gaussian { mean, inv, peak } => {
                    g.kind = 2;
                    g.p0 = [
                        (mean.x - ox) as f32,
                        (mean.y - oy) as f32,
                        inv[0] as f32,
                        inv[1] as f32,
                    ];
                    g.p1 = [inv[2] as f32, (peak * prescale) as f32, 0.0, 0.0];
                }
                Resolved::Image(img) => {
                    let w = img.world();
                    let (iw, ih) = img.size();
                    g.kind = 3;
                    g.img_offset = texels as u32;
                    g.img_w = iw;
                    g.img_h = ih;
                    g.p0 = [
                        (w.x0 - ox) as f32,
                        (w.y1 - oy) as f32,
                        w.width() as f32,
                        w.height() as f32,
                    ];
                    g.p1 = [(img.scale() * prescale) as f32, 0.0, 0.0, 0.0];
                    images.push(img.luminance());
                    texels += img.luminance().len();
                }
            }
            g
        })
        .collect();
    (terms, images)
}

/// What the Psi grid currently holds: encoded terms, the identity of each image's pixels,
/// and the grid size.
type Key = (Vec<GpuTerm>, Vec<usize>, (u32, u32));

/// Owns the density pipeline, the term and image buffers, and the Psi grid.
pub struct DensityStage {
    pipeline: wgpu::ComputePipeline,
    terms: GrowBuffer,
    images: GrowBuffer,
    psi: GrowBuffer,
    group: Option<wgpu::BindGroup>,
    last: Option<Key>,
}

impl DensityStage {
    /// Compiles the shader; buffers start small and grow with the grid.
    pub fn new(ctx: &GpuContext) -> Result<DensityStage> {
        Ok(DensityStage {
            pipeline: ctx.stage_pipeline(&shader::DENSITY, "main"),
            terms: GrowBuffer::storage(ctx, "density terms", 48)?,
            images: GrowBuffer::storage(ctx, "density images", 16)?,
            psi: GrowBuffer::storage(ctx, "psi grid", 16)?,
            group: None,
            last: None,
        })
    }

    /// The Psi grid (f32 per cell, row-major).
    pub fn psi(&self) -> &wgpu::Buffer {
        self.psi.buffer()
    }

    /// Makes room for the grid; returns whether the Psi buffer was replaced.
    pub fn ensure(&mut self, ctx: &GpuContext, frame: &Frame) -> Result<bool> {
        let grown = self.psi.ensure(ctx, frame.grid.cells() as u64 * 4)?;
        if grown {
            self.group = None;
            self.last = None;
        }
        Ok(grown)
    }

    /// The density's encoded terms and its image planes, for a pass that evaluates the
    /// density itself (the exact labelling's first pass, `shaders/certify_fused.wgsl`).
    pub fn terms_and_images(&self) -> (&wgpu::Buffer, &wgpu::Buffer) {
        (self.terms.buffer(), self.images.buffer())
    }

    /// Uploads the terms, amplitudes multiplied by `prescale`, unless the grid already holds
    /// exactly this density on this frame; returns whether it must be evaluated this step,
    /// by [`DensityStage::record`] or by a pass that evaluates it itself and writes the grid.
    /// Either way the grid holds this density once the step ran. `params` is the shared
    /// uniform buffer.
    pub fn upload(
        &mut self,
        ctx: &GpuContext,
        params: &wgpu::Buffer,
        density: &ResolvedDensity<'_>,
        frame: &Frame,
        prescale: f64,
    ) -> Result<bool> {
        let (terms, images) = encode(density, frame, prescale);
        // An image's pixels never change after loading, so their address identifies them.
        let image_ids: Vec<usize> = images.iter().map(|p| p.as_ptr() as usize).collect();
        let texels: usize = images.iter().map(|p| p.len()).sum();
        let key = (
            terms.clone(),
            image_ids,
            (frame.grid.width, frame.grid.height),
        );
        if self.last.as_ref() == Some(&key) {
            return Ok(false);
        }
        let mut rebind = self.terms.ensure(ctx, (terms.len().max(1) * 48) as u64)?;
        let images_moved = self.images.ensure(ctx, (texels.max(1) * 4) as u64)?;
        rebind |= images_moved;
        if rebind || self.group.is_none() {
            self.group = Some(bind_group(
                ctx,
                &self.pipeline,
                &[
                    (0, params.as_entire_binding()),
                    (1, self.terms.buffer().as_entire_binding()),
                    (2, self.images.buffer().as_entire_binding()),
                    (3, self.psi.buffer().as_entire_binding()),
                ],
            ));
        }
        if !terms.is_empty() {
            ctx.queue
                .write_buffer(self.terms.buffer(), 0, bytemuck::cast_slice(&terms));
        }
        if images_moved || self.last.as_ref().is_none_or(|l| l.1 != key.1) {
            let mut at = 0u64;
            for plane in &images {
                ctx.queue
                    .write_buffer(self.images.buffer(), at, bytemuck::cast_slice(plane));
                at += plane.len() as u64 * 4;
            }
        }
        self.last = Some(key);
        Ok(true)
    }

    /// Records the evaluation pass of the density [`DensityStage::upload`] uploaded last.
    pub fn record(&self, pass: &mut wgpu::ComputePass<'_>, frame: &Frame) {
        let groups = (
            frame.grid.width.div_ceil(shader::TILE_2D),
            frame.grid.height.div_ceil(shader::TILE_2D),
        );
        dispatch(
            pass,
            &self.pipeline,
            self.group.as_ref().expect("bound by upload"),
            groups,
        );
    }

    /// Uploads the density and records its evaluation pass, unless the grid already holds
    /// it ([`DensityStage::upload`]); returns whether it recorded the pass.
    pub fn encode(
        &mut self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        params: &wgpu::Buffer,
        density: &ResolvedDensity<'_>,
        frame: &Frame,
        prescale: f64,
    ) -> Result<bool> {
        let evaluate = self.upload(ctx, params, density, frame, prescale)?;
        if evaluate {
            self.record(pass, frame);
        }
        Ok(evaluate)
    }
}
