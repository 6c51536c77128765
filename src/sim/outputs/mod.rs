//! A scenario run written to a directory: the one orchestration every front end calls
//! (`swarmcover run`, `compare`, `sweep`, the Python package).
//!
//! Input: a [`Scenario`] (overrides already applied, e.g. through
//! [`crate::scenario::Overrides`]; `output.record_every` is one of them), plain
//! [`RunOptions`] (backend, directory, `force`, frames, video) and [`RunHooks`] from the
//! caller (progress, and a stop request such as Ctrl-C; [`NoHooks`] for none).
//!
//! Output, in the directory ([`out_dir`]; see [`dir`] for the guard that comes first):
//! `metrics.csv`, `summary.json`, `scenario.toml`, `frames/frame_NNNNN.png`, `plots/*.png` (unless
//! `skip_plots`),
//! `run.mp4` (with `video`), `run.mcap` (with `mcap` or the scenario's `output.mcap`;
//! [`mcap_log`]), and the bookkeeping `.swarmcover.lock` ([`lock`]) and
//! `.swarmcover-manifest.json` ([`manifest`]). Returns a [`RunOutcome`]: the summary and
//! one-line notes for the user.
//!
//! Invariants:
//! - the density is built once ([`Simulation::new`]) and shared by the steps and the frames;
//! - every file is whole under its final name or absent ([`crate::atomic_file`]);
//!   `metrics.csv` and `run.mcap` hold the whole rows (messages) written so far also after
//!   an error or a stop, unless writing them is what failed (then they are absent);
//! - a stopped run (the hook's [`RunHooks::stop_requested`], checked between steps) still
//!   writes `summary.json` (`"interrupted": true`, `time_reached`), `scenario.toml`, the
//!   plots and every frame queued, and returns `Ok` with `summary.interrupted` set; only
//!   the video is skipped;
//! - a failed run keeps its whole files and `scenario.toml`, records them in the manifest
//!   (state `failed`) and returns the error.

pub mod cdr;
pub mod dir;
pub mod frames;
pub mod lock;
pub mod manifest;
pub mod mcap_log;
pub mod mcap_msgs;

pub use dir::RunDir;
pub use manifest::{Manifest, RunState};

use self::dir::RUN_FILES;
use self::frames::FrameObserver;
use self::mcap_log::{McapRates, McapRecorder, MCAP_FILE};
use super::metrics::CsvRecorder;
use super::summary::Summary;
use super::{Observer, Simulation};
use crate::atomic_file::{write_atomic, AtomicFile};
use crate::engine::Backend;
use crate::error::Result;
use crate::plots::{Figure, PLOTS_DIR};
use crate::render::recorder::{Recorder, RecorderConfig};
use crate::render::{assemble_video, ColourScale, RenderOptions, Renderer, VideoOutcome};
use crate::render::{FRAMES_DIR, VIDEO_FILE};
use crate::scenario::Scenario;
use std::path::{Path, PathBuf};

/// Frame settings: a frame every `every` steps (`None`: 25 per simulated second) of
/// `width` x `height` pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameSettings {
    /// Draw a frame every this many steps (at least 1); `None` for 25 per simulated second.
    pub every: Option<u64>,
    /// Picture width (px).
    pub width: u32,
    /// Picture height (px).
    pub height: u32,
    /// Tint each Voronoi cell faintly in its agent's colour.
    pub tint: bool,
}

impl Default for FrameSettings {
    /// 800 x 800, 25 frames per simulated second, no tint.
    fn default() -> FrameSettings {
        FrameSettings {
            every: None,
            width: 800,
            height: 800,
            tint: false,
        }
    }
}

impl FrameSettings {
    /// The recorder settings for time step `dt` (s).
    pub fn recorder_config(&self, dt: f64) -> RecorderConfig {
        let mut c = RecorderConfig::for_dt(dt);
        c.every = self.every.unwrap_or(c.every);
        c.options = RenderOptions {
            width: self.width,
            height: self.height,
            tint: self.tint,
            show_time: true,
        };
        c
    }
}

/// How a run is carried out and written: plain data each front end fills in.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunOptions {
    /// Where the grid numerics run.
    pub backend: Backend,
    /// Output directory; `None`: the scenario's `output.dir`, else `out` ([`out_dir`]).
    pub out: Option<PathBuf>,
    /// Replace the outputs an earlier run recorded in the directory (nothing else).
    pub force: bool,
    /// Frames to draw; `None` for none (`frames/` is then not made).
    pub frames: Option<FrameSettings>,
    /// Assemble `run.mp4` from the frames when ffmpeg is on `PATH`.
    pub video: bool,
    /// Write `run.mcap` ([`mcap_log`]); the scenario's `output.mcap` turns it on too.
    pub mcap: bool,
    /// Skip `plots/` (its four figures, about 0.5 MB a run): for sweeps of many runs, whose
    /// `results.csv` holds the figures that matter. `plots/` is then not made.
    pub skip_plots: bool,
}

/// What the caller hears from a run, and how it stops one. Every method has a default that
/// does nothing, so a caller implements only what it needs.
pub trait RunHooks {
    /// Called before each step with the steps done so far and the steps in the run.
    fn progress(&mut self, _done: u64, _total: u64) {}

    /// Asked before each step: `true` stops the run there (see the module docs).
    fn stop_requested(&mut self) -> bool {
        false
    }

    /// Called once the steps are over, before the summary and plots are written.
    fn finished(&mut self) {}
}

/// No progress reports and no stop requests.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoHooks;

impl RunHooks for NoHooks {}

/// What a run produced.
#[derive(Clone, Debug)]
pub struct RunOutcome {
    /// The summary (also in `summary.json`).
    pub summary: Summary,
    /// The directory written.
    pub dir: PathBuf,
    /// Frames written.
    pub frames: u64,
    /// One-line remarks for the user: frames and plots written, video made or skipped.
    pub notes: Vec<String>,
}

/// The output directory for `scenario`: `out` if given, else its `output.dir`, else `out`.
pub fn out_dir(scenario: &Scenario, out: Option<&Path>) -> PathBuf {
    out.map(Path::to_path_buf)
        .or_else(|| scenario.output.dir.as_ref().map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("out"))
}

/// Runs `scenario` into its directory: [`RunDir::prepare`], then [`run_in`].
pub fn run(
    scenario: Scenario,
    options: &RunOptions,
    hooks: &mut dyn RunHooks,
) -> Result<RunOutcome> {
    let dir = RunDir::prepare(&out_dir(&scenario, options.out.as_deref()), options.force)?;
    run_in(dir, scenario, options, hooks)
}

/// Runs `scenario` into the prepared `dir` (for callers that prepare several directories
/// before running anything, like `compare`); `options.out` and `options.force` are not used
/// here. The lock is released when this returns.
pub fn run_in(
    mut dir: RunDir,
    scenario: Scenario,
    options: &RunOptions,
    hooks: &mut dyn RunHooks,
) -> Result<RunOutcome> {
    let sim = match Simulation::new(scenario, options.backend) {
        Ok(sim) => sim,
        Err(e) => {
            // Refused before any output: leave no directory or lock behind.
            dir.abandon();
            return Err(e);
        }
    };
    let frames = options.frames.map(|f| f.recorder_config(sim.scenario().dt));
    let mcap = (options.mcap || sim.scenario().output.mcap).then(|| McapRates {
        metrics_every: sim.scenario().output.record_every,
        frames_every: frames.as_ref().map_or_else(
            || RecorderConfig::for_dt(sim.scenario().dt).every,
            |c| c.every,
        ),
    });
    let wants = Wants {
        video: options.video,
        mcap: mcap.is_some(),
        plots: !options.skip_plots,
    };
    plan(dir.manifest_mut(), &sim, frames.as_ref(), wants);
    dir.save(RunState::Running)?;
    let outcome = simulate_and_write(dir.path(), sim, frames, mcap, wants, hooks);
    let state = match &outcome {
        Ok(o) if o.summary.interrupted => RunState::Interrupted,
        Ok(_) => RunState::Complete,
        Err(_) => RunState::Failed,
    };
    let written = outcome.as_ref().map_or_else(|e| e.1, |o| o.frames);
    record_written(&mut dir, written);
    let recorded = dir.save(state);
    match outcome {
        Ok(o) => recorded.map(|()| o),
        Err((e, _)) => Err(e),
    }
}

/// The optional outputs a run writes besides its frames.
#[derive(Clone, Copy)]
struct Wants {
    video: bool,
    mcap: bool,
    plots: bool,
}

/// Everything the run may write, recorded before it writes anything.
fn plan(m: &mut Manifest, sim: &Simulation, frames: Option<&RecorderConfig>, wants: Wants) {
    let wanted = |f: &str| (f != VIDEO_FILE || wants.video) && (f != MCAP_FILE || wants.mcap);
    for f in RUN_FILES.iter().filter(|&&f| wanted(f)) {
        m.add_file(f);
    }
    if wants.plots {
        m.add_dir(PLOTS_DIR);
        for f in Figure::ALL {
            m.add_file(&format!("{PLOTS_DIR}/{}", f.file_name()));
        }
    }
    if let Some(c) = frames {
        m.add_dir(FRAMES_DIR);
        m.frames = sim.scenario().steps().div_ceil(c.every.max(1));
    }
}

/// After the run: keeps in the manifest only what exists, with the frames written.
fn record_written(dir: &mut RunDir, frames: u64) {
    let path = dir.path().to_path_buf();
    let m = dir.manifest_mut();
    m.files.retain(|f| path.join(f).is_file());
    m.dirs.retain(|d| path.join(d).is_dir());
    m.frames = m.frames.min(frames);
}

/// The run proper. An error comes with the number of frames that may have been written.
fn simulate_and_write(
    dir: &Path,
    mut sim: Simulation,
    frames: Option<RecorderConfig>,
    mcap: Option<McapRates>,
    wants: Wants,
    hooks: &mut dyn RunHooks,
) -> std::result::Result<RunOutcome, (crate::Error, u64)> {
    let csv_path = dir.join("metrics.csv");
    let csv_file = AtomicFile::create(&csv_path).map_err(|e| (e, 0))?;
    let mut csv = CsvRecorder::new(
        csv_file,
        sim.scenario().output.record_every,
        &csv_path.display().to_string(),
    );
    let mut frames = match frames {
        Some(config) => {
            let density = sim.density().clone();
            let scale = ColourScale::for_density(&density, sim.scenario().duration);
            let renderer = Renderer::for_engine(sim.engine()).map_err(|e| (e, 0))?;
            let recorder = Recorder::new(
                dir,
                renderer,
                *sim.engine().frame(),
                sim.agents().len(),
                scale,
                config,
            )
            .and_then(|r| r.with_obstacles(sim.engine().mask()))
            .map_err(|e| (e, 0))?;
            Some(FrameObserver::new(recorder, density, sim.engine()))
        }
        None => None,
    };
    let mut mcap = match mcap {
        Some(rates) => Some(
            McapRecorder::create(
                &dir.join(MCAP_FILE),
                *sim.engine().frame(),
                sim.density().clone(),
                rates,
            )
            .map_err(|e| (e, 0))?,
        ),
        None => None,
    };
    let total = sim.scenario().steps();
    let result = {
        let mut observers: Vec<&mut dyn Observer> = vec![&mut csv];
        if let Some(f) = frames.as_mut() {
            observers.push(f);
        }
        if let Some(m) = mcap.as_mut() {
            observers.push(m);
        }
        sim.run_until(&mut observers, &mut |done| {
            hooks.progress(done, total);
            hooks.stop_requested()
        })
    };
    hooks.finished();
    // Every queued frame is written (or has failed) before anything else happens.
    let (closed, queued, renderer) = match frames.as_mut() {
        Some(f) => (f.close().map(Some), f.queued(), f.describe()),
        None => (Ok(None), 0, String::new()),
    };
    let metrics = csv.into_inner().commit();
    let mcap = mcap.as_mut().map_or(Ok(()), McapRecorder::close);
    let toml_path = dir.join("scenario.toml");
    let toml = write_atomic(&toml_path, sim.scenario().to_toml().as_bytes());
    let fail = |e| (e, queued);
    let summary = result.map_err(fail)?;
    let written = closed.map_err(fail)?;
    metrics.map_err(fail)?;
    mcap.map_err(fail)?;
    toml.map_err(fail)?;
    finish(dir, summary, written.map(|n| (n, renderer)), wants).map_err(fail)
}

/// Writes `summary.json`, the video and the plots, and says what was written.
fn finish(
    dir: &Path,
    summary: Summary,
    frames: Option<(u64, String)>,
    wants: Wants,
) -> Result<RunOutcome> {
    let json = serde_json::to_string_pretty(&summary).expect("a summary always serialises");
    write_atomic(&dir.join("summary.json"), (json + "\n").as_bytes())?;
    let mut notes = Vec::new();
    if let Some((n, renderer)) = &frames {
        notes.push(format!(
            "wrote {n} frames to {} ({renderer} renderer)",
            dir.join(FRAMES_DIR).display()
        ));
        if wants.video && summary.interrupted {
            notes.push(format!(
                "--video: the run was interrupted, so no {VIDEO_FILE} was made"
            ));
        } else if wants.video {
            match assemble_video(dir, std::env::var_os("PATH").as_deref())? {
                VideoOutcome::Written(p) => notes.push(format!("wrote {}", p.display())),
                VideoOutcome::Skipped(why) => notes.push(why),
            }
        }
    }
    if wants.plots {
        let triggers: Vec<f64> = summary.triggers.iter().map(|w| w.at).collect();
        let report = crate::plots::plot_dir(dir, &triggers)?;
        notes.push(format!(
            "wrote {} plots to {}",
            report.written.len(),
            dir.join(PLOTS_DIR).display()
        ));
        for s in &report.skipped {
            notes.push(format!("plot skipped: {s}"));
        }
    }
    Ok(RunOutcome {
        summary,
        dir: dir.to_path_buf(),
        frames: frames.map_or(0, |(n, _)| n),
        notes,
    })
}
