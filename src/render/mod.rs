//! Off-screen rendering of one simulation step to an RGBA picture, and writing the pictures
//! as a PNG sequence (and optionally a video).
//!
//! Input: a [`Scene`] — the [`Frame`] (world and grid), the density and the Voronoi label of
//! every grid cell (row-major, row 0 at the bottom `y0`, as everywhere in the crate) as
//! [`Cells`]: slices on the host, or buffers on a GPU device (the engine's own, so a GPU run
//! draws its frames without reading the grids back), each agent's pose, centroid target and
//! recent trail, the simulated time, a [`ColourScale`] fixed for the whole run, and
//! [`RenderOptions`] (picture size, tint, clock).
//!
//! Output: an [`image::RgbaImage`] of `width x height` pixels, row 0 at the top. The world is
//! fitted into the picture preserving its aspect ratio and centred; pixels outside it are the
//! background colour. The picture shows:
//! - the density as a viridis heat map, `t = (density - min) / (max - min)` clamped to
//!   `[0, 1]`;
//! - optionally a faint tint of each Voronoi cell in its agent's colour;
//! - blocked cells (label [`BLOCKED_LABEL`]) in a flat dark colour and free cells no agent
//!   reaches (label [`NO_LABEL`], e.g. beyond a limited range) in a flat pale one, with
//!   neither heat map nor tint; a border is drawn where they meet owned cells, as between
//!   any two labels, so walls and the reach of the agents are outlined;
//! - the Voronoi borders: pixel `(x, y)` is a border pixel exactly when the label under it
//!   differs from the label under pixel `(x + 1, y)` or `(x, y + 1)` (both inside the world),
//!   so a border is one pixel wide and lies where the labels change;
//! - each agent's trail (oldest first, fading in), a thin line to its centroid target and a
//!   small cross on the target, and the agent as a filled triangle whose centroid is the
//!   agent's position and whose tip points along its heading `phi` (counter-clockwise from
//!   +x); an agent with a non-finite `phi` (no heading, e.g. a holonomic Lloyd agent) is a
//!   disc;
//! - the clock `t = 12.34 s` in the top-left corner in a built-in 5x7 bitmap font
//!   ([`font`]).
//!
//! Two renderers draw the same picture from one shared encoding of the scene ([`encode`]):
//! [`GpuRenderer`] in a wgpu compute pass (`shaders/render.wgsl`) writing RGBA8 into a storage
//! buffer that is copied back (no window, no surface), and [`CpuRenderer`], its plain-Rust
//! twin doing the same f32 arithmetic in the same order. Vector shapes are drawn with
//! analytic anti-aliasing (coverage from the signed distance in pixels), which is a
//! continuous function of the inputs, and the pixel-to-cell lookup is a shared table, so the
//! two can differ only by float rounding (a GPU may fuse multiply-adds). On lavapipe they are
//! bit-identical; `tests/render.rs` allows at most 2 units per channel on at most 0.5 % of
//! the pixels.
//!
//! [`FrameWriter`] encodes PNGs on worker threads behind a bounded queue and publishes each
//! file atomically (temporary name, then rename), RGB from the CPU twin (drawn into the
//! buffers of frames already written), RGBA from the GPU; [`assemble_video`] calls `ffmpeg` if it is
//! on `PATH`. [`Recorder`] ties renderer, writer and trails together for a run loop that
//! draws a frame every K steps (see [`recorder`] for the calls it expects).
//! [`Renderer::for_engine`] picks the renderer for a run: on a hardware GPU the GPU renderer
//! on the engine's own device (it binds the engine's Psi and label buffers: no read-back),
//! else the CPU twin (on the CPU backend it takes the Psi grid the step sampled).

mod base_rows;
pub mod colour;
pub mod cpu;
pub mod encode;
pub mod font;
pub mod gpu;
mod overlay;
mod paint;
mod png_encode;
pub mod recorder;
#[cfg(test)]
mod reference;
pub mod writer;

pub use cpu::{CpuRenderer, Threads};
pub use gpu::GpuRenderer;
pub use recorder::{Recorder, RecorderConfig, StepCells};
pub use writer::{
    assemble_video, encode_png, find_program, frame_path, FrameWriter, Picture, VideoOutcome,
    FRAMES_DIR, VIDEO_FILE, VIDEO_FPS,
};

use crate::engine::Engine;
use crate::error::{Error, Result};
use crate::gpu::GridBuffers;
pub use crate::labels::NO_LABEL;
use crate::world::Frame;
use glam::DVec2;
use std::collections::VecDeque;

/// The label a frame shows as an obstacle: the recorder gives it to the cells the obstacle
/// mask blocks (the engine labels them [`NO_LABEL`], as it does unreached free cells).
pub const BLOCKED_LABEL: u32 = NO_LABEL - 1;

/// Largest picture side the renderers accept.
pub const MAX_FRAME_SIDE: u32 = 8192;

/// One agent as drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentView<'a> {
    /// Position x (m).
    pub x: f64,
    /// Position y (m).
    pub y: f64,
    /// Heading (rad, counter-clockwise from +x); non-finite draws a disc without heading.
    pub phi: f64,
    /// The agent's centroid target (m), drawn as a cross joined to the agent; `None` draws
    /// neither.
    pub target: Option<DVec2>,
    /// Recent positions (m), oldest first; drawn as a line fading in towards the newest
    /// point, which is joined to the current position.
    pub trail: &'a [DVec2],
}

/// The density range mapped onto the colour map: `min` is the darkest colour, `max` the
/// brightest. Keep it fixed for a whole run so frames are comparable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColourScale {
    /// Density shown as the darkest colour.
    pub min: f32,
    /// Density shown as the brightest colour; a range `max <= min` shows everything dark.
    pub max: f32,
}

impl ColourScale {
    /// The range of the finite values in `values` (`0..1` when there are none).
    pub fn of(values: &[f32]) -> ColourScale {
        let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
        for &v in values.iter().filter(|v| v.is_finite()) {
            min = min.min(v);
            max = max.max(v);
        }
        if min > max {
            ColourScale { min: 0.0, max: 1.0 }
        } else {
            ColourScale { min, max }
        }
    }

    /// The smallest range holding both.
    pub fn union(self, other: ColourScale) -> ColourScale {
        ColourScale {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }
}

/// How to draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Picture width in pixels (default 800).
    pub width: u32,
    /// Picture height in pixels (default 800).
    pub height: u32,
    /// Tint each Voronoi cell faintly in its agent's colour (default off).
    pub tint: bool,
    /// Draw the clock in the top-left corner (default on).
    pub show_time: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 800,
            height: 800,
            tint: false,
            show_time: true,
        }
    }
}

impl RenderOptions {
    /// Options with the given picture size and the other defaults.
    pub fn sized(width: u32, height: u32) -> RenderOptions {
        RenderOptions {
            width,
            height,
            ..RenderOptions::default()
        }
    }
}

/// The density at every cell centre and the owning agent of every cell, row-major.
#[derive(Clone, Copy, Debug)]
pub enum Cells<'a> {
    /// On the host: `frame.grid.cells()` finite density values and as many labels.
    Host {
        /// Density per cell.
        density: &'a [f32],
        /// Owning agent per cell.
        labels: &'a [u32],
    },
    /// On a GPU device, e.g. the engine's ([`Engine::device_grids`]): only a
    /// [`GpuRenderer`] on that device draws them. The density is not checked for finite
    /// values here (the engine evaluates it from validated parameters).
    Device(GridBuffers<'a>),
}

/// Everything one frame shows.
#[derive(Clone, Copy, Debug)]
pub struct Scene<'a> {
    /// World and grid.
    pub frame: Frame,
    /// The density and labels of every grid cell.
    pub cells: Cells<'a>,
    /// The agents, in the same order as the labels number them.
    pub agents: &'a [AgentView<'a>],
    /// Simulated time (s), shown by the clock.
    pub time: f64,
    /// The density range of the colour map.
    pub scale: ColourScale,
    /// Picture size and switches.
    pub options: RenderOptions,
}

impl Scene<'_> {
    /// Checks sizes and values: grid-sized density and labels (host slices, or device
    /// buffers of at least `cells * 4` bytes), finite host density and scale, a picture of 1
    /// to [`MAX_FRAME_SIDE`] pixels per side.
    pub fn validate(&self) -> Result<()> {
        let cells = self.frame.grid.cells();
        let o = &self.options;
        if o.width == 0 || o.height == 0 || o.width > MAX_FRAME_SIDE || o.height > MAX_FRAME_SIDE {
            return Err(Error::Render(format!(
                "frame size {}x{} must be 1 to {MAX_FRAME_SIDE} pixels per side",
                o.width, o.height
            )));
        }
        let grid = self.frame.grid;
        match self.cells {
            Cells::Host { density, labels } => {
                if density.len() != cells || labels.len() != cells {
                    return Err(Error::Render(format!(
                        "grid {}x{} has {cells} cells but got {} density values and {} labels",
                        grid.width,
                        grid.height,
                        density.len(),
                        labels.len()
                    )));
                }
                // Blocks folded without an early exit, which vectorises; the position
                // is looked for only when there is one.
                let finite = |c: &[f32]| c.iter().fold(true, |ok, v| ok & v.is_finite());
                if !density.chunks(64).all(finite) {
                    let i = density.iter().position(|v| !v.is_finite()).unwrap_or(0);
                    return Err(Error::Render(format!(
                        "density at cell {i} is not finite ({})",
                        density[i]
                    )));
                }
            }
            Cells::Device(g) => {
                let need = cells as u64 * 4;
                if g.density.size() < need || g.labels.size() < need {
                    return Err(Error::Render(format!(
                        "grid {}x{} needs {need} bytes per device grid but the density buffer \
                         has {} and the label buffer {}",
                        grid.width,
                        grid.height,
                        g.density.size(),
                        g.labels.size()
                    )));
                }
            }
        }
        if !self.scale.min.is_finite() || !self.scale.max.is_finite() {
            return Err(Error::Render(format!(
                "colour scale {}..{} is not finite",
                self.scale.min, self.scale.max
            )));
        }
        Ok(())
    }
}

/// Recent positions of every agent, a bounded history for [`AgentView::trail`].
#[derive(Clone, Debug, Default)]
pub struct Trails {
    len: usize,
    paths: Vec<VecDeque<DVec2>>,
}

impl Trails {
    /// Trails of at most `len` points for `agents` agents.
    pub fn new(agents: usize, len: usize) -> Trails {
        Trails {
            len,
            paths: vec![VecDeque::with_capacity(len + 1); agents],
        }
    }

    /// Appends one position per agent (in agent order), dropping the oldest beyond `len`.
    /// Call it once per drawn frame (or every few steps) so the trail spans a useful time.
    pub fn push(&mut self, positions: impl IntoIterator<Item = DVec2>) {
        for (path, p) in self.paths.iter_mut().zip(positions) {
            path.push_back(p);
            while path.len() > self.len {
                path.pop_front();
            }
            path.make_contiguous();
        }
    }

    /// Agent `k`'s trail, oldest first (empty for an unknown agent).
    pub fn get(&self, k: usize) -> &[DVec2] {
        self.paths.get(k).map_or(&[], |p| p.as_slices().0)
    }
}

/// A renderer of either kind, chosen at run time.
pub enum Renderer {
    /// The compute-shader renderer.
    Gpu(Box<GpuRenderer>),
    /// The CPU twin.
    Cpu(CpuRenderer),
}

impl Renderer {
    /// The GPU renderer on a hardware adapter, else the CPU twin. On a software adapter
    /// (lavapipe, llvmpipe) the twin draws the same picture faster: at 800 x 800 with five
    /// agents about 30 ms against 50-100 ms on two shared cores.
    pub fn auto() -> Renderer {
        match GpuRenderer::open() {
            Ok(g) if !g.adapter().software => Renderer::Gpu(Box::new(g)),
            _ => Renderer::Cpu(CpuRenderer::new()),
        }
    }

    /// The GPU renderer on the best adapter, software ones included; errors without one.
    pub fn gpu() -> Result<Renderer> {
        Ok(Renderer::Gpu(Box::new(GpuRenderer::open()?)))
    }

    /// The renderer for frames of `engine`'s steps, never on a second device. On a hardware
    /// GPU: [`Renderer::on_engine_device`], drawing straight from the engine's Psi and label
    /// buffers, so frames need no label read-back and no density sampling on the host; only
    /// the picture comes back. On the CPU backend: the CPU twin, fed the Psi grid the step
    /// sampled ([`Engine::step_psi`]) and its labels. On a software adapter (lavapipe,
    /// llvmpipe) also the CPU twin, with the labels read back: there a read-back is a memory
    /// copy and the shader is the slow part (800 x 800 frames of the paper run: about 60 ms
    /// a frame in the shader against 15 ms with the twin, on two shared cores). Errors only
    /// when the render shader fails to compile on the engine's device.
    pub fn for_engine(engine: &Engine) -> Result<Renderer> {
        match engine.gpu_context() {
            Some(ctx) if !ctx.adapter.software => Renderer::on_engine_device(engine),
            _ => Ok(Renderer::Cpu(CpuRenderer::new())),
        }
    }

    /// The GPU renderer on `engine`'s own device (a shared [`crate::gpu::GpuContext`]),
    /// software adapters included; it draws the engine's [`Engine::device_grids`] without a
    /// read-back. Errors on the CPU backend, which has no device.
    pub fn on_engine_device(engine: &Engine) -> Result<Renderer> {
        let ctx = engine.gpu_context().ok_or_else(|| {
            Error::Render(
                "the engine runs on the CPU backend: it has no GPU device to share".into(),
            )
        })?;
        Ok(Renderer::Gpu(Box::new(GpuRenderer::new(ctx.clone())?)))
    }

    /// Whether this renderer draws on `engine`'s GPU device, and so can draw its
    /// [`Engine::device_grids`] without a read-back.
    pub fn shares_device_with(&self, engine: &Engine) -> bool {
        match (self, engine.gpu_context()) {
            (Renderer::Gpu(r), Some(ctx)) => r.context().same_device(ctx),
            _ => false,
        }
    }

    /// Draws `scene`.
    pub fn render(&mut self, scene: &Scene) -> Result<image::RgbaImage> {
        match self {
            Renderer::Gpu(r) => r.render(scene),
            Renderer::Cpu(r) => r.render(scene),
        }
    }

    /// Draws `scene` for the frame writer: the CPU twin's RGB into `buffer` (a
    /// [`FrameWriter::spare_buffer`], reused whole), the GPU renderer's RGBA as it comes
    /// back (`buffer` is then dropped). Both hold the pixels [`Renderer::render`] draws.
    pub fn render_picture(&mut self, scene: &Scene, buffer: Vec<u8>) -> Result<Picture> {
        match self {
            Renderer::Gpu(r) => r.render(scene).map(Picture::Rgba),
            Renderer::Cpu(r) => r.render_rgb(scene, buffer).map(Picture::Rgb),
        }
    }

    /// `gpu (<adapter>)` or `cpu`.
    pub fn describe(&self) -> String {
        match self {
            Renderer::Gpu(r) => format!("gpu ({})", r.adapter()),
            Renderer::Cpu(_) => "cpu".to_string(),
        }
    }
}
