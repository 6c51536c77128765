//! The run loop's frame hook: a [`Recorder`] as an [`Observer`].
//!
//! It asks for the label grid only on the steps that get a frame, so runs with frames every
//! K steps read labels back on 1 step in K. It lives with the run orchestration (not in
//! `render/`) so that the renderer knows nothing of the simulation.

use crate::density::Density;
use crate::error::Result;
use crate::render::recorder::Recorder;
use crate::sim::{Observer, StepView};

/// Draws a frame on every due step of a simulation.
pub struct FrameObserver {
    recorder: Option<Recorder>,
    renderer: String,
    density: Density,
    next_step: u64,
    written: u64,
}

impl FrameObserver {
    /// Frames of `density` (the run's density, sampled for the heat map) through `recorder`.
    pub fn new(recorder: Recorder, density: Density) -> FrameObserver {
        FrameObserver {
            renderer: recorder.describe(),
            recorder: Some(recorder),
            density,
            next_step: 0,
            written: 0,
        }
    }

    /// Waits for every queued PNG and returns how many frames were written. Safe to call
    /// more than once (also after the run stopped early: every frame written is whole).
    pub fn close(&mut self) -> Result<u64> {
        if let Some(r) = self.recorder.take() {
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
            .is_some_and(|r| r.is_due(self.next_step))
    }

    fn observe(&mut self, view: &StepView<'_>) -> Result<()> {
        self.next_step = view.step + 1;
        let Some(recorder) = self.recorder.as_mut() else {
            return Ok(());
        };
        let poses: Vec<[f64; 3]> = view.poses.iter().map(|p| [p.x, p.y, p.phi]).collect();
        recorder.record(
            view.step,
            view.t,
            &self.density,
            view.stats.labels.as_deref(),
            &poses,
            view.targets,
        )?;
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        self.close().map(|_| ())
    }
}
