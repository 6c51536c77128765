//! `run(...)`: one whole run written to a directory, the same files as `swarmcover run`.
//!
//! ADAPTER (until the run orchestration moves into the library, issue 10): this mirrors
//! `swarmcover::cli::run::run_into` step for step — `metrics.csv`, frames, `scenario.toml`,
//! `summary.json`, plots — but without its Ctrl-C handler (the `ctrlc` crate would replace
//! Python's SIGINT handling for the rest of the process); instead the loop polls Python's
//! signals, so Ctrl-C stops the run between steps and raises `KeyboardInterrupt` with every
//! file written so far whole. Replace the body by the library call once it exists.

use crate::engine::parse_backend;
use crate::errors::IntoPy;
use crate::simulation::{summary_dict, ScenarioChoice};
use pyo3::prelude::*;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use swarmcover::cli::run::prepare_dir;
use swarmcover::render::observer::FrameObserver;
use swarmcover::render::recorder::{Recorder, RecorderConfig};
use swarmcover::render::{ColourScale, Renderer};
use swarmcover::sim::metrics::CsvRecorder;
use swarmcover::sim::summary::Summary;
use swarmcover::sim::{Observer, StepView};
use swarmcover::{Backend, Error, Scenario, Simulation};

/// How often the run loop looks at Python's signals.
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// Stops the run when a Python signal handler raises (Ctrl-C: `KeyboardInterrupt`),
/// keeping the exception to re-raise.
struct PythonSignals {
    last: Instant,
    raised: Option<PyErr>,
}

impl Observer for PythonSignals {
    fn observe(&mut self, view: &StepView<'_>) -> swarmcover::Result<()> {
        if self.last.elapsed() < SIGNAL_POLL {
            return Ok(());
        }
        self.last = Instant::now();
        if let Err(e) = Python::attach(|py| py.check_signals()) {
            self.raised = Some(e);
            return Err(Error::Interrupted { t: view.t });
        }
        Ok(())
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |e| Error::Io {
        path: path.display().to_string(),
        source: e,
    }
}

/// The body of the run (GIL released): see the module docs.
fn run_into(
    scenario: Scenario,
    backend: Backend,
    dir: &Path,
    frames: bool,
    signals: &mut PythonSignals,
) -> swarmcover::Result<Summary> {
    let density = scenario.density()?;
    let duration = scenario.duration;
    let dt = scenario.dt;
    let mut sim = Simulation::new(scenario, backend)?;
    let csv_path = dir.join("metrics.csv");
    let file = std::fs::File::create(&csv_path).map_err(io(&csv_path))?;
    let mut csv = CsvRecorder::new(
        std::io::BufWriter::new(file),
        sim.scenario().output.record_every,
        &csv_path.display().to_string(),
    );
    let mut frame_obs = if frames {
        let scale = ColourScale::for_density(&density, duration);
        let recorder = Recorder::new(
            dir,
            Renderer::auto(),
            *sim.engine().frame(),
            sim.agents().len(),
            scale,
            RecorderConfig::for_dt(dt),
        )?;
        Some(FrameObserver::new(recorder, density))
    } else {
        None
    };
    let result = {
        let mut observers: Vec<&mut dyn Observer> = vec![signals, &mut csv];
        if let Some(f) = frame_obs.as_mut() {
            observers.push(f);
        }
        sim.run(&mut observers)
    };
    if let Some(f) = frame_obs.as_mut() {
        f.close()?;
    }
    let summary = result?;
    let toml_path = dir.join("scenario.toml");
    std::fs::write(&toml_path, summary.scenario.to_toml()).map_err(io(&toml_path))?;
    let json_path = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&summary).expect("a summary always serialises");
    std::fs::write(&json_path, json + "\n").map_err(io(&json_path))?;
    let triggers: Vec<f64> = summary.triggers.iter().map(|w| w.at).collect();
    swarmcover::plots::plot_dir(dir, &triggers)?;
    Ok(summary)
}

/// Runs a preset (default `paper`) or a scenario file into `out`, writing what
/// `swarmcover run` writes (`metrics.csv`, `summary.json`, `scenario.toml`, `plots/`, and
/// `frames/` with `frames=True`), and returns the summary as a dict. Arguments left as None
/// keep the scenario's values. An `out` holding another run is refused unless `force`.
#[pyfunction]
#[pyo3(signature = (preset = None, *, scenario = None, out = PathBuf::from("out"), frames = false, duration = None, controller = None, gains = None, seed = None, backend = "auto", agents = None, grid = None, dt = None, record_every = None, force = false))]
#[allow(clippy::too_many_arguments)]
pub fn run<'py>(
    py: Python<'py>,
    preset: Option<&str>,
    scenario: Option<PathBuf>,
    out: PathBuf,
    frames: bool,
    duration: Option<f64>,
    controller: Option<&str>,
    gains: Option<&Bound<'py, PyAny>>,
    seed: Option<u64>,
    backend: &str,
    agents: Option<usize>,
    grid: Option<u32>,
    dt: Option<f64>,
    record_every: Option<u64>,
    force: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let s = ScenarioChoice {
        preset,
        scenario,
        controller,
        agents,
        grid,
        duration,
        dt,
        seed,
        gains,
        record_every,
    }
    .load()?;
    let backend = parse_backend(backend)?;
    prepare_dir(&out, force).py_err()?;
    let mut signals = PythonSignals {
        last: Instant::now(),
        raised: None,
    };
    let result = py.detach(|| run_into(s, backend, &out, frames, &mut signals));
    if let Some(e) = signals.raised.take() {
        return Err(e);
    }
    summary_dict(py, &result.py_err()?)
}
