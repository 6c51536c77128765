//! One object for a run loop to draw a frame every K steps.
//!
//! [`Recorder`] owns a [`Renderer`], a [`FrameWriter`] and the agents' [`Trails`]. Per step
//! the run loop calls, in this order:
//!
//! ```text
//! // labels come back to the host only for frames, and only when the renderer is not on
//! // the engine's device
//! engine.set_read_labels(recorder.is_due(step) && recorder.needs_host_labels(&engine));
//! let stats = engine.integrate(&density, t, &positions)?;
//! let cells = recorder.step_cells(&engine, stats.labels.as_deref());
//! recorder.record(step, t, &density, cells, &poses, &stats.centroids())?;
//! ```
//!
//! and `recorder.finish()?` at the end (it waits for the PNG workers and reports their first
//! error). `record` does nothing on steps that are not due. On due steps it draws from what
//! the step left ([`StepCells`]): the engine's Psi and label buffers on the GPU (with a
//! renderer on the engine's device, [`Renderer::for_engine`] on a hardware GPU); on the
//! host the step's labels and, when the engine kept it, the Psi grid the step sampled; a
//! density the step left no grid of (a moving one sampled row by row on the CPU, any on a
//! GPU the renderer is not on) is sampled here, once per frame, on the calling thread. It then appends every
//! agent's position to its trail, draws the frame and queues it for writing. Trails hold the
//! last `trail_frames` frame positions.

use super::{
    AgentView, Cells, ColourScale, FrameWriter, RenderOptions, Renderer, Scene, Threads, Trails,
    BLOCKED_LABEL,
};
use crate::density::Density;
use crate::engine::Engine;
use crate::error::{Error, Result};
use crate::gpu::GridBuffers;
use crate::obstacles::Mask;
use crate::world::Frame;
use glam::DVec2;
use std::path::{Path, PathBuf};

/// Frames per simulated second when `--frames-every` is not given.
pub const DEFAULT_FRAMES_PER_SECOND: f64 = 25.0;

/// The step stride that gives [`DEFAULT_FRAMES_PER_SECOND`] frames per simulated second at
/// time step `dt` (s): `round(1 / (25 dt))`, at least 1.
pub fn default_frames_every(dt: f64) -> u64 {
    let k = (1.0 / (DEFAULT_FRAMES_PER_SECOND * dt)).round();
    if k.is_finite() && k >= 1.0 {
        k as u64
    } else {
        1
    }
}

/// How a [`Recorder`] draws.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecorderConfig {
    /// Picture size and switches.
    pub options: RenderOptions,
    /// Draw a frame on every step that is a multiple of this (at least 1).
    pub every: u64,
    /// Trail length in frames (default 100: 4 s at 25 frames per second).
    pub trail_frames: usize,
}

impl RecorderConfig {
    /// Defaults for time step `dt`: 800 x 800, [`default_frames_every`], 100-frame trails.
    pub fn for_dt(dt: f64) -> RecorderConfig {
        RecorderConfig {
            options: RenderOptions::default(),
            every: default_frames_every(dt),
            trail_frames: 100,
        }
    }
}

/// The grids a frame is drawn from, as a step left them (see [`Recorder::step_cells`]).
#[derive(Clone, Copy, Debug)]
pub enum StepCells<'a> {
    /// On the host.
    Host {
        /// The label grid; `None` when it was not read back (an error on a due step).
        labels: Option<&'a [u32]>,
        /// The Psi grid the step sampled ([`Engine::step_psi`]), if the engine kept one;
        /// `None`: the recorder samples the density itself.
        psi: Option<&'a [f64]>,
    },
    /// The engine's Psi and label buffers ([`Engine::device_grids`]), drawn on its device.
    Device(GridBuffers<'a>),
}

/// Draws and writes a frame every `every` steps; see the module docs.
pub struct Recorder {
    renderer: Renderer,
    writer: FrameWriter,
    trails: Trails,
    frame: Frame,
    scale: ColourScale,
    config: RecorderConfig,
    /// The f32 Psi grid of the current frame (host cells), reused between frames.
    psi: Vec<f32>,
    /// One row of f64 Psi, where the recorder samples the density itself.
    psi_row: Vec<f64>,
    /// Times `record` sampled the density on the grid itself.
    density_samples: u64,
    /// The obstacle mask's blocked cells ([`Recorder::with_obstacles`]), drawn as walls.
    blocked: Option<Vec<bool>>,
    /// The host labels of the current frame with blocked cells as [`BLOCKED_LABEL`].
    shown_labels: Vec<u32>,
}

impl Recorder {
    /// A recorder writing `out_dir/frames/frame_*.png` for `agents` agents on `frame`, with
    /// the colour `scale` fixed for the run (see [`ColourScale::for_density`]).
    ///
    /// A CPU `renderer` is switched to draw on the calling thread ([`Threads::Calling`]):
    /// the writer's threads encode the frames before this one meanwhile, so the frames
    /// already run in parallel, and drawing on rayon's pool as well would only add the
    /// hand-offs' CPU time (about 0.1 ms of a frame's 2 on the quick start).
    pub fn new(
        out_dir: &Path,
        mut renderer: Renderer,
        frame: Frame,
        agents: usize,
        scale: ColourScale,
        config: RecorderConfig,
    ) -> Result<Recorder> {
        if config.every == 0 {
            return Err(Error::Render(
                "a frame every 0 steps: use at least 1".into(),
            ));
        }
        if let Renderer::Cpu(cpu) = &mut renderer {
            cpu.set_threads(Threads::Calling);
        }
        Ok(Recorder {
            renderer,
            writer: FrameWriter::with_defaults(out_dir)?,
            trails: Trails::new(agents, config.trail_frames),
            frame,
            scale,
            config,
            psi: Vec::new(),
            psi_row: Vec::new(),
            density_samples: 0,
            blocked: None,
            shown_labels: Vec::new(),
        })
    }

    /// Draws the cells `mask` blocks as obstacles: the engine labels them [`NO_LABEL`](super::NO_LABEL) like
    /// unreached free cells, so host frames relabel them [`BLOCKED_LABEL`] (the renderers'
    /// flat dark colour). Frames drawn from device grids keep the engine's labels.
    /// An error when the mask is not on this recorder's grid.
    pub fn with_obstacles(mut self, mask: Option<&Mask>) -> Result<Recorder> {
        self.blocked = match mask {
            Some(m) if m.blocked_cells().len() != self.frame.grid.cells() => {
                return Err(Error::Render(format!(
                    "an obstacle mask of {} cells on a grid of {}",
                    m.blocked_cells().len(),
                    self.frame.grid.cells()
                )))
            }
            Some(m) => Some(m.blocked_cells().to_vec()),
            None => None,
        };
        Ok(self)
    }

    /// Whether frames of `engine`'s steps need the label grid on the host
    /// ([`Engine::set_read_labels`] on due steps): false when the renderer draws on the
    /// engine's GPU device ([`Renderer::for_engine`]).
    pub fn needs_host_labels(&self, engine: &Engine) -> bool {
        !self.renderer.shares_device_with(engine)
    }

    /// What to draw after `engine`'s step that returned `labels`: the engine's device grids
    /// when the renderer shares its device, else the host labels with the Psi grid the step
    /// sampled (when the engine kept one). The engine's grids are used only when its frame
    /// is the recorder's.
    pub fn step_cells<'a>(&self, engine: &'a Engine, labels: Option<&'a [u32]>) -> StepCells<'a> {
        let same_frame = *engine.frame() == self.frame;
        match engine.device_grids() {
            Some(grids) if same_frame && self.renderer.shares_device_with(engine) => {
                StepCells::Device(grids)
            }
            _ => StepCells::Host {
                labels,
                psi: engine.step_psi().filter(|_| same_frame),
            },
        }
    }

    /// Times [`Recorder::record`] sampled the density on the grid itself (frames whose
    /// step left no Psi grid to reuse). For tests that static densities are not re-sampled.
    #[doc(hidden)]
    pub fn density_samples(&self) -> u64 {
        self.density_samples
    }

    /// Whether step `step` gets a frame.
    pub fn is_due(&self, step: u64) -> bool {
        step.is_multiple_of(self.config.every)
    }

    /// Which renderer draws, e.g. `gpu (llvmpipe ...)` or `cpu`.
    pub fn describe(&self) -> String {
        self.renderer.describe()
    }

    /// Frames queued so far.
    pub fn frames(&self) -> u64 {
        self.writer.pushed()
    }

    /// On a due step, draws the frame for time `t` (s) and queues it; returns its path.
    /// `cells` are the step's grids ([`Recorder::step_cells`]; host labels are required on
    /// due steps), `density` the density integrated at `t` (sampled here only when `cells`
    /// hold no Psi grid). `poses` are `[x, y, phi]` (m, m, rad) per agent; `targets` the
    /// centroids. Does nothing on other steps.
    pub fn record(
        &mut self,
        step: u64,
        t: f64,
        density: &Density,
        cells: StepCells<'_>,
        poses: &[[f64; 3]],
        targets: &[DVec2],
    ) -> Result<Option<PathBuf>> {
        if !self.is_due(step) {
            return Ok(None);
        }
        if targets.len() != poses.len() {
            return Err(Error::Render(format!(
                "{} poses but {} targets",
                poses.len(),
                targets.len()
            )));
        }
        let cells = match cells {
            StepCells::Device(grids) => Cells::Device(grids),
            StepCells::Host { labels, psi } => {
                let labels = labels.ok_or_else(|| {
                    Error::Render(format!(
                        "step {step} draws a frame but no label grid was read back (call \
                         engine.set_read_labels(recorder.is_due(step) && \
                         recorder.needs_host_labels(&engine)) before integrate)"
                    ))
                })?;
                self.psi.clear();
                match psi {
                    Some(grid) => self.psi.extend(grid.iter().map(|&v| v as f32)),
                    None => {
                        let resolved = density.at(t);
                        resolved.sample_grid_f32_into(
                            &self.frame,
                            &mut self.psi,
                            &mut self.psi_row,
                        );
                        self.density_samples += 1;
                    }
                }
                let labels = match &self.blocked {
                    Some(blocked) if blocked.len() == labels.len() => {
                        self.shown_labels.clear();
                        self.shown_labels
                            .extend(labels.iter().zip(blocked).map(|(&l, &b)| {
                                if b {
                                    BLOCKED_LABEL
                                } else {
                                    l
                                }
                            }));
                        &self.shown_labels
                    }
                    _ => labels,
                };
                Cells::Host {
                    density: &self.psi,
                    labels,
                }
            }
        };
        self.trails
            .push(poses.iter().map(|p| DVec2::new(p[0], p[1])));
        let agents: Vec<AgentView> = poses
            .iter()
            .zip(targets)
            .enumerate()
            .map(|(k, (p, c))| AgentView {
                x: p[0],
                y: p[1],
                phi: p[2],
                target: Some(*c),
                trail: self.trails.get(k),
            })
            .collect();
        let scene = Scene {
            frame: self.frame,
            cells,
            agents: &agents,
            time: t,
            scale: self.scale,
            options: self.config.options,
        };
        let picture = self
            .renderer
            .render_picture(&scene, self.writer.spare_buffer())?;
        self.writer.push(picture).map(Some)
    }

    /// Waits for every queued frame; returns how many were written.
    pub fn finish(self) -> Result<u64> {
        self.writer.finish()
    }
}

impl ColourScale {
    /// `0 ..= max` of the density's upper bound over `0 ..= duration` seconds (sampled at
    /// 2001 instants), so every frame of a run shares one scale.
    pub fn for_density(density: &Density, duration: f64) -> ColourScale {
        let n = 2000;
        let max = (0..=n)
            .map(|i| density.at(duration.max(0.0) * i as f64 / n as f64).bound())
            .filter(|b| b.is_finite())
            .fold(0.0f64, f64::max);
        ColourScale {
            min: 0.0,
            max: if max > 0.0 { max as f32 } else { 1.0 },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_stride_gives_25_frames_per_second() {
        assert_eq!(default_frames_every(0.01), 4);
        assert_eq!(default_frames_every(0.04), 1);
        assert_eq!(default_frames_every(0.5), 1);
        assert_eq!(default_frames_every(0.0), 1);
    }
}
