//! `run(...)`: one whole run written to a directory, the same files as `swarmcover run`.
//!
//! The run is the library's own orchestration ([`swarmcover::sim::outputs::run`]) with hooks
//! that poll Python's signals between steps (at most every 50 ms, re-taking the GIL only
//! then): Ctrl-C stops the run there, the library writes everything a stopped run writes
//! (whole files, `summary.json` marked interrupted), and the `KeyboardInterrupt` is raised
//! afterwards. No process-wide signal handler is installed, so Python's own SIGINT handling
//! is untouched.

use crate::engine::parse_backend;
use crate::errors::IntoPy;
use crate::simulation::{summary_dict, ScenarioChoice};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use swarmcover::sim::outputs::{self, FrameSettings, RunHooks, RunOptions};

/// How often the run loop looks at Python's signals.
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// Stops the run when a Python signal handler raises (Ctrl-C: `KeyboardInterrupt`),
/// keeping the exception to re-raise.
struct PythonSignals {
    last: Instant,
    raised: Option<PyErr>,
}

impl RunHooks for PythonSignals {
    fn stop_requested(&mut self) -> bool {
        if self.raised.is_some() {
            return true;
        }
        if self.last.elapsed() < SIGNAL_POLL {
            return false;
        }
        self.last = Instant::now();
        if let Err(e) = Python::attach(|py| py.check_signals()) {
            self.raised = Some(e);
            return true;
        }
        false
    }
}

/// Runs a preset (default `paper`) or a scenario file into `out`, writing what
/// `swarmcover run` writes (`metrics.csv`, `summary.json`, `scenario.toml`, `plots/`, and
/// `frames/` with `frames=True`, `run.mcap` with `mcap=True`; `plots=False` skips `plots/`), and returns the summary as a dict. Arguments left as None
/// keep the scenario's values. An `out` holding another run is refused unless `force`, which
/// replaces only what that run recorded. Ctrl-C stops the run between steps with every file
/// written so far whole, then raises `KeyboardInterrupt`.
#[pyfunction]
#[pyo3(signature = (preset = None, *, scenario = None, out = None, frames = false, duration = None, controller = None, gains = None, seed = None, backend = "auto", agents = None, grid = None, dt = None, record_every = None, force = false, video = false, mcap = false, plots = true))]
#[allow(clippy::too_many_arguments)]
pub fn run<'py>(
    py: Python<'py>,
    preset: Option<&str>,
    scenario: Option<PathBuf>,
    out: Option<PathBuf>,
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
    video: bool,
    mcap: bool,
    plots: bool,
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
    let options = RunOptions {
        backend: parse_backend(backend)?,
        out,
        force,
        frames: frames.then(FrameSettings::default),
        video,
        mcap,
        skip_plots: !plots,
    };
    let mut signals = PythonSignals {
        last: Instant::now(),
        raised: None,
    };
    let result = py.detach(|| outputs::run(s, &options, &mut signals));
    let outcome = result.py_err()?;
    if let Some(e) = signals.raised.take() {
        return Err(e);
    }
    summary_dict(py, &outcome.summary)
}
