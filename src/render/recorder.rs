//! One object for a run loop to draw a frame every K steps.
//!
//! [`Recorder`] owns a [`Renderer`], a [`FrameWriter`] and the agents' [`Trails`]. Per step
//! the run loop calls, in this order:
//!
//! ```text
//! engine.set_read_labels(recorder.is_due(step));   // labels are needed only for frames
//! let stats = engine.integrate(&density, t, &positions)?;
//! recorder.record(step, t, &density, stats.labels.as_deref(), &poses, &stats.centroids())?;
//! ```
//!
//! and `recorder.finish()?` at the end (it waits for the PNG workers and reports their first
//! error). `record` does nothing on steps that are not due; on due steps it samples the
//! density on the grid (CPU, f64 -> f32), appends every agent's position to its trail, draws
//! the frame and queues it for writing. Trails hold the last `trail_frames` frame positions.

use super::{AgentView, ColourScale, FrameWriter, RenderOptions, Renderer, Scene, Trails};
use crate::density::Density;
use crate::error::{Error, Result};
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

/// Draws and writes a frame every `every` steps; see the module docs.
pub struct Recorder {
    renderer: Renderer,
    writer: FrameWriter,
    trails: Trails,
    frame: Frame,
    scale: ColourScale,
    config: RecorderConfig,
}

impl Recorder {
    /// A recorder writing `out_dir/frames/frame_*.png` for `agents` agents on `frame`, with
    /// the colour `scale` fixed for the run (see [`ColourScale::for_density`]).
    pub fn new(
        out_dir: &Path,
        renderer: Renderer,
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
        Ok(Recorder {
            renderer,
            writer: FrameWriter::with_defaults(out_dir)?,
            trails: Trails::new(agents, config.trail_frames),
            frame,
            scale,
            config,
        })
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
    /// `poses` are `[x, y, phi]` (m, m, rad) per agent; `targets` the centroids; `labels`
    /// the label grid (required on due steps). Does nothing on other steps.
    pub fn record(
        &mut self,
        step: u64,
        t: f64,
        density: &Density,
        labels: Option<&[u32]>,
        poses: &[[f64; 3]],
        targets: &[DVec2],
    ) -> Result<Option<PathBuf>> {
        if !self.is_due(step) {
            return Ok(None);
        }
        let labels = labels.ok_or_else(|| {
            Error::Render(format!(
                "step {step} draws a frame but no label grid was read back \
                 (call engine.set_read_labels(recorder.is_due(step)) before integrate)"
            ))
        })?;
        if targets.len() != poses.len() {
            return Err(Error::Render(format!(
                "{} poses but {} targets",
                poses.len(),
                targets.len()
            )));
        }
        let psi: Vec<f32> = density
            .at(t)
            .sample_grid(&self.frame)
            .iter()
            .map(|&v| v as f32)
            .collect();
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
            density: &psi,
            labels,
            agents: &agents,
            time: t,
            scale: self.scale,
            options: self.config.options,
        };
        let image = self.renderer.render(&scene)?;
        self.writer.push(image).map(Some)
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
