//! The native half of `swarmcover.sweep`: a sweep definition built from Python arguments
//! ([`sweep_definition`], its TOML text), its run ids ([`sweep_ids`]), carrying out all runs
//! or one ([`sweep_run`]: the library's [`swarmcover::sim::sweep::run_sweep`], GIL
//! released) and rebuilding the table ([`sweep_collect`]). The Python wrapper uses
//! `sweep_run(..., only=id)` as the one-run entry point of a Ray task.
//!
//! Ctrl-C: the sweep runs on a worker thread while the calling thread, holding the GIL only
//! for a moment every 50 ms, checks Python's signals; a raised `KeyboardInterrupt` stops the
//! runs in flight (they end as interrupted, a rerun runs them) and is raised once they end.

use crate::engine::parse_backend;
use crate::errors::{value_error, IntoPy};
use crate::simulation::ScenarioChoice;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use swarmcover::control::ControllerKind;
use swarmcover::sim::outputs::FrameSettings;
use swarmcover::sim::sweep::{self, Plan, Selection, SetList, SweepDef, SweepHooks, SweepOptions};

/// A stop flag set by the thread that watches Python's signals.
struct StopFlag<'a>(&'a AtomicBool);

impl SweepHooks for StopFlag<'_> {
    fn stop_requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

fn plan_of(definition: &str) -> PyResult<Plan> {
    let def: SweepDef = toml::from_str(definition)
        .map_err(|e| value_error(format!("not a sweep definition: {}", e.message())))?;
    Plan::new(def).py_err()
}

/// The definition's TOML text; every run's scenario is validated here. `sets` are
/// `KEY=V1,V2,...` strings, as on the command line.
#[pyfunction]
#[pyo3(signature = (preset = None, *, scenario = None, controllers = Vec::new(), seeds = Vec::new(), sets = Vec::new(), duration = None, agents = None, grid = None, dt = None, record_every = None))]
#[allow(clippy::too_many_arguments)]
pub fn sweep_definition(
    preset: Option<&str>,
    scenario: Option<PathBuf>,
    controllers: Vec<String>,
    seeds: Vec<u64>,
    sets: Vec<String>,
    duration: Option<f64>,
    agents: Option<usize>,
    grid: Option<u32>,
    dt: Option<f64>,
    record_every: Option<u64>,
) -> PyResult<String> {
    let base = ScenarioChoice {
        preset,
        scenario,
        controller: None,
        agents,
        grid,
        duration,
        dt,
        seed: None,
        gains: None,
        record_every,
    }
    .load()?;
    let controllers = controllers
        .iter()
        .map(|c| {
            ControllerKind::parse(c).ok_or_else(|| {
                value_error(format!(
                    "unknown controller {c:?} (known: baseline, fl, bgf, lloyd)"
                ))
            })
        })
        .collect::<PyResult<Vec<_>>>()?;
    let set = sets
        .iter()
        .map(|s| SetList::parse(s, &base))
        .collect::<swarmcover::Result<Vec<_>>>()
        .py_err()?;
    let plan = Plan::new(SweepDef {
        controllers,
        bgf_gains: Vec::new(),
        seeds,
        set,
        base,
    })
    .py_err()?;
    Ok(toml::to_string(&plan.def).expect("a sweep definition always serialises"))
}

/// The run ids of a definition, in order.
#[pyfunction]
pub fn sweep_ids(definition: &str) -> PyResult<Vec<String>> {
    Ok(plan_of(definition)?
        .runs
        .into_iter()
        .map(|r| r.id)
        .collect())
}

/// Runs every unfinished run of `definition` into `out` (`only`: just that id), `jobs` at a
/// time (0: the cores), and returns what happened as a dict. `plots=False`: no run draws its
/// `plots/`.
#[pyfunction]
#[pyo3(signature = (definition, out, *, only = None, jobs = 0, backend = "auto", frames = false, force = false, plots = true))]
#[allow(clippy::too_many_arguments)]
pub fn sweep_run<'py>(
    py: Python<'py>,
    definition: &str,
    out: PathBuf,
    only: Option<String>,
    jobs: usize,
    backend: &str,
    frames: bool,
    force: bool,
    plots: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let plan = plan_of(definition)?;
    let options = SweepOptions {
        backend: parse_backend(backend)?,
        frames: frames.then(FrameSettings::default),
        video: false,
        skip_plots: !plots,
        jobs,
        force,
    };
    let selection = only.map_or(Selection::All, Selection::Only);
    let stop = AtomicBool::new(false);
    let mut raised = None;
    let result = std::thread::scope(|scope| {
        let worker =
            scope.spawn(|| sweep::run_sweep(&out, &plan, &options, &selection, &StopFlag(&stop)));
        while !worker.is_finished() {
            py.detach(|| std::thread::sleep(Duration::from_millis(50)));
            if raised.is_none() {
                if let Err(e) = py.check_signals() {
                    raised = Some(e);
                    stop.store(true, Ordering::SeqCst);
                }
            }
        }
        worker.join().expect("the sweep thread does not panic")
    });
    let report = result.py_err()?;
    if let Some(e) = raised {
        return Err(e);
    }
    let d = PyDict::new(py);
    d.set_item("out", out)?;
    d.set_item("total", report.total)?;
    d.set_item("ran", report.ran)?;
    d.set_item("skipped", report.skipped)?;
    d.set_item("interrupted", report.interrupted)?;
    d.set_item("failed", report.failed)?;
    d.set_item("missing", report.collected.map(|c| c.missing))?;
    Ok(d)
}

/// Rebuilds `out/results.csv` from its run directories; returns the ids not finished.
#[pyfunction]
pub fn sweep_collect(py: Python<'_>, out: PathBuf) -> PyResult<Vec<String>> {
    py.detach(|| {
        let plan = Plan::new(sweep::read_definition(&out)?)?;
        sweep::collect(&out, &plan).map(|c| c.missing)
    })
    .py_err()
}

/// Checks `definition` against `out/sweep.toml` and stores it (a changed definition is a
/// `ValueError` unless `force`): what the Ray executor does once before its tasks start.
#[pyfunction]
#[pyo3(signature = (definition, out, *, force = false))]
pub fn sweep_prepare(definition: &str, out: PathBuf, force: bool) -> PyResult<()> {
    let plan = plan_of(definition)?;
    sweep::check_definition(&out, &plan.def, force).py_err()
}
