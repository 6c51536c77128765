//! The run loop's frame hook: a [`Recorder`] as an [`Observer`].
//!
//! It asks for the label grid only on the steps that get a frame, and only when the
//! renderer is not on the engine's GPU device: a hardware-GPU run with
//! [`Renderer::for_engine`] draws from the engine's own buffers and reads no labels back; a
//! CPU run builds the label grid on 1 step in K and hands the frame the Psi grid the step
//! sampled (a software-adapter run reads the labels back on 1 step in K and samples Psi on
//! the host, once per frame, for the faster CPU twin). It lives with the
//! run orchestration (not in `render/`) so that the renderer knows nothing of the
//! simulation.
//!
//! [`Renderer::for_engine`]: crate::render::Renderer::for_engine

use crate::density::Density;
use crate::engine::Engine;
use crate::error::Result;
use crate::render::recorder::Recorder;
use crate::sim::{Observer, StepView};

/// Draws a frame on every due step of a simulation.
pub struct FrameObserver {
    recorder: Option<Recorder>,
    renderer: String,
    density: Density,
    /// Whether due steps need the label grid on the host (see the module docs).
    host_labels: bool,
    next_step: u64,
    written: u64,
    density_samples: u64,
}

impl FrameObserver {
    /// Frames of `engine`'s steps over `density` (the run's density, for the heat map when
    /// a step leaves no Psi grid to reuse) through `recorder`.
    pub fn new(recorder: Recorder, density: Density, engine: &Engine) -> FrameObserver {
        FrameObserver {
            renderer: recorder.describe(),
            host_labels: recorder.needs_host_labels(engine),
            recorder: Some(recorder),
            density,
            next_step: 0,
            written: 0,
            density_samples: 0,
        }
    }

    /// Times the recorder sampled the density itself ([`Recorder::density_samples`]).
    #[doc(hidden)]
    pub fn density_samples(&self) -> u64 {
        self.recorder
            .as_ref()
            .map_or(self.density_samples, Recorder::density_samples)
    }

    /// Waits for every queued PNG and returns how many frames were written. Safe to call
    /// more than once (also after the run stopped early: every frame written is whole).
    pub fn close(&mut self) -> Result<u64> {
        if let Some(r) = self.recorder.take() {
            self.density_samples = r.density_samples();
            self.written = r.finish()?;
        }
        Ok(self.written)
    }

    /// Frames queued so far (all of them written once [`FrameObserver::close`] returned).
    pub fn queued(&self) -> u64 {
        self.recorder
            .as_ref()
            .map_or(self.written, Recorder::frames)
    }

    /// Which renderer draws.
    pub fn describe(&self) -> String {
        self.renderer.clone()
    }
}

impl Observer for FrameObserver {
    fn wants_labels(&self) -> bool {
        self.recorder
            .as_ref()
            .is_some_and(|r| self.host_labels && r.is_due(self.next_step))
    }

    fn observe(&mut self, view: &StepView<'_>) -> Result<()> {
        self.next_step = view.step + 1;
        let Some(recorder) = self.recorder.as_mut() else {
            return Ok(());
        };
        let poses: Vec<[f64; 3]> = view.poses.iter().map(|p| [p.x, p.y, p.phi]).collect();
        let cells = recorder.step_cells(view.engine, view.stats.labels.as_deref());
        recorder.record(
            view.step,
            view.t,
            &self.density,
            cells,
            &poses,
            view.targets,
        )?;
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        self.close().map(|_| ())
    }
}
