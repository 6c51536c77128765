//! `Simulation`: the closed loop of one scenario, stepped from Python, with the team's state
//! as numpy arrays after every step.

use crate::arrays::{self, owned};
use crate::engine::parse_backend;
use crate::errors::{value_error, IntoPy};
use glam::DVec2;
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use std::sync::Mutex;
use swarmcover::control::ControllerKind;
use swarmcover::scenario::{presets, Overrides, Scenario};
use swarmcover::sim::summary::{Accumulator, Summary};
use swarmcover::sim::{Observer, StepView};
use swarmcover::Simulation;

/// The scenario selection shared by `Simulation` and `run`: a file or a preset (default
/// `paper`), then the overrides the CLI also takes.
pub struct ScenarioChoice<'a, 'py> {
    pub preset: Option<&'a str>,
    pub scenario: Option<std::path::PathBuf>,
    pub controller: Option<&'a str>,
    pub agents: Option<usize>,
    pub grid: Option<u32>,
    pub duration: Option<f64>,
    pub dt: Option<f64>,
    pub seed: Option<u64>,
    pub gains: Option<&'a Bound<'py, PyAny>>,
    pub record_every: Option<u64>,
}

impl ScenarioChoice<'_, '_> {
    /// The scenario with the overrides applied and validated.
    pub fn load(&self) -> PyResult<Scenario> {
        let mut s = match (&self.scenario, self.preset) {
            (Some(_), Some(_)) => {
                return Err(value_error("give either scenario= or preset=, not both"))
            }
            (Some(path), None) => Scenario::load(path).py_err()?,
            (None, name) => presets::preset(name.unwrap_or("paper")).py_err()?,
        };
        let controller = match self.controller {
            None => None,
            Some(name) => Some(ControllerKind::parse(name).ok_or_else(|| {
                value_error(format!(
                    "unknown controller {name:?} (known: baseline, fl, bgf, lloyd)"
                ))
            })?),
        };
        let gains = self.gains.map(|g| arrays::pair(g, "gains")).transpose()?;
        let o = Overrides {
            controller,
            agents: self.agents,
            grid: self.grid,
            duration: self.duration,
            dt: self.dt,
            seed: self.seed,
            gains,
            record_every: self.record_every,
        };
        s.apply(&o).py_err()?;
        Ok(s)
    }
}

/// What the last step showed, kept for the getters.
#[derive(Default)]
struct Last {
    t: f64,
    targets: Vec<DVec2>,
    distance_errors: Vec<f64>,
    coverage_cost: f64,
    mass_total: f64,
    consensus_error: f64,
}

impl Observer for Last {
    fn observe(&mut self, v: &StepView<'_>) -> swarmcover::Result<()> {
        self.t = v.t;
        self.targets.clear();
        self.targets.extend_from_slice(v.targets);
        self.distance_errors.clear();
        self.distance_errors.extend(v.errors.iter().map(|p| p.e));
        self.coverage_cost = v.stats.total_cost;
        self.mass_total = v.stats.total_mass;
        self.consensus_error = v.consensus_error;
        Ok(())
    }
}

struct State {
    sim: Simulation,
    acc: Option<Accumulator>,
    last: Last,
    wall: f64,
    steps: u64,
}

impl State {
    /// Runs up to `n` steps, stopping at the scenario's end; returns how many ran.
    fn steps(&mut self, n: u64) -> swarmcover::Result<u64> {
        let start = std::time::Instant::now();
        let total = self.sim.scenario().steps();
        let mut ran = 0;
        while ran < n && self.sim.steps_done() < total {
            let acc = self
                .acc
                .as_mut()
                .expect("accumulator present until summary");
            self.sim.step(&mut [acc, &mut self.last])?;
            ran += 1;
        }
        self.wall += start.elapsed().as_secs_f64();
        self.steps += ran;
        Ok(ran)
    }

    fn summary(&mut self) -> Summary {
        let scenario = self.sim.scenario().clone();
        let fresh = Accumulator::new(&scenario);
        let acc = self.acc.replace(fresh).expect("accumulator present");
        let s = acc.finish(
            &scenario,
            self.sim.engine().backend_name(),
            self.steps,
            self.wall,
        );
        // Keep accumulating from here as if nothing happened: rebuild by replaying is not
        // possible, so a later summary covers only the steps after this one.
        self.steps = 0;
        self.wall = 0.0;
        s
    }
}

/// A closed-loop run of one scenario (agents, controllers, engine), stepped from Python.
///
/// `Simulation(preset="paper"|"paper-tuned"|"swarm", *, scenario=PATH, controller=,
/// agents=, grid=, duration=, dt=, seed=, gains=(b1, b2), backend="auto")`: the CLI's
/// scenario selection and overrides (None keeps the scenario's value).
#[pyclass(name = "Simulation", module = "swarmcover")]
pub struct PySimulation {
    state: Mutex<State>,
}

/// Steps run between checks for Ctrl-C (and other Python signals).
const SIGNAL_CHECK_STEPS: u64 = 64;

impl PySimulation {
    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Runs `n` steps with the GIL released, checking Python signals between chunks.
    fn advance(&self, py: Python<'_>, n: u64) -> PyResult<u64> {
        let mut done = 0;
        while done < n {
            let chunk = (n - done).min(SIGNAL_CHECK_STEPS);
            let ran = py.detach(|| self.lock().steps(chunk)).py_err()?;
            done += ran;
            py.check_signals()?;
            if ran < chunk {
                break;
            }
        }
        Ok(done)
    }
}

#[pymethods]
impl PySimulation {
    /// A simulation of a preset (`paper`, `paper-tuned`, `swarm`; default `paper`) or a
    /// scenario file, with the CLI's overrides.
    #[new]
    #[pyo3(signature = (preset = None, *, scenario = None, controller = None, agents = None, grid = None, duration = None, dt = None, seed = None, gains = None, backend = "auto"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        preset: Option<&str>,
        scenario: Option<std::path::PathBuf>,
        controller: Option<&str>,
        agents: Option<usize>,
        grid: Option<u32>,
        duration: Option<f64>,
        dt: Option<f64>,
        seed: Option<u64>,
        gains: Option<&Bound<'_, PyAny>>,
        backend: &str,
    ) -> PyResult<PySimulation> {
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
            record_every: None,
        }
        .load()?;
        let backend = parse_backend(backend)?;
        let acc = Accumulator::new(&s);
        let sim = py.detach(|| Simulation::new(s, backend)).py_err()?;
        Ok(PySimulation {
            state: Mutex::new(State {
                sim,
                acc: Some(acc),
                last: Last::default(),
                wall: 0.0,
                steps: 0,
            }),
        })
    }

    /// Runs `n` steps (fewer at the end of the scenario); returns how many ran.
    #[pyo3(signature = (n = 1))]
    fn step(&self, py: Python<'_>, n: u64) -> PyResult<u64> {
        self.advance(py, n)
    }

    /// Runs until the simulated time reaches `until` (s), or to the scenario's end when
    /// `until` is None; returns the number of steps run.
    #[pyo3(signature = (until = None))]
    fn run(&self, py: Python<'_>, until: Option<f64>) -> PyResult<u64> {
        let (dt, done, total) = {
            let st = self.lock();
            (
                st.sim.scenario().dt,
                st.sim.steps_done(),
                st.sim.scenario().steps(),
            )
        };
        let target = match until {
            None => total,
            Some(t) if t.is_finite() => ((t / dt) - 1e-9).ceil().max(0.0) as u64,
            Some(t) => return Err(value_error(format!("until = {t} is not finite"))),
        };
        self.advance(py, target.min(total).saturating_sub(done))
    }

    /// The run summary (what `summary.json` holds) of the steps since the start or since
    /// the last call, as a dict.
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let s = self.lock().summary();
        summary_dict(py, &s)
    }

    /// Simulated time of the next step (s): steps done times dt.
    #[getter]
    fn t(&self) -> f64 {
        let st = self.lock();
        st.sim.steps_done() as f64 * st.sim.scenario().dt
    }

    /// Steps run so far.
    #[getter]
    fn steps_done(&self) -> u64 {
        self.lock().sim.steps_done()
    }

    /// Steps in the whole scenario.
    #[getter]
    fn total_steps(&self) -> u64 {
        self.lock().sim.scenario().steps()
    }

    /// Step length (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.lock().sim.scenario().dt
    }

    /// (N, 3) float64: every agent's current pose (x, y, phi) (m, m, rad).
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let st = self.lock();
        let v: Vec<f64> = st
            .sim
            .agents()
            .iter()
            .flat_map(|a| [a.pose.x, a.pose.y, a.pose.phi])
            .collect();
        owned(py, v, &[st.sim.agents().len(), 3])
    }

    /// (N, 2) float64: each agent's target (its Voronoi centroid) at the last step (m);
    /// the current positions before the first step.
    #[getter]
    fn targets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let st = self.lock();
        if st.last.targets.is_empty() {
            let p: Vec<DVec2> = st.sim.agents().iter().map(|a| a.pose.position()).collect();
            return arrays::points(py, &p);
        }
        arrays::points(py, &st.last.targets)
    }

    /// (N, 2) float64: each controller's current estimate of a = (1/b1, 1/b2).
    #[getter]
    fn estimates<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let st = self.lock();
        let e: Vec<DVec2> = st.sim.controllers().iter().map(|c| c.estimate()).collect();
        arrays::points(py, &e)
    }

    /// (N, 2) float64: each agent's true a = (1/b1, 1/b2).
    #[getter]
    fn truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let st = self.lock();
        let e: Vec<DVec2> = st
            .sim
            .agents()
            .iter()
            .map(|a| a.true_parameters())
            .collect();
        arrays::points(py, &e)
    }

    /// (N,) float64: each agent's distance to its target at the last step (m).
    #[getter]
    fn distance_errors<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let st = self.lock();
        let v = st.last.distance_errors.clone();
        let n = v.len();
        owned(py, v, &[n])
    }

    /// The locational cost J at the last step.
    #[getter]
    fn coverage_cost(&self) -> f64 {
        self.lock().last.coverage_cost
    }

    /// Sum over neighbour pairs of |a_hat_k - a_hat_l| at the last step.
    #[getter]
    fn consensus_error(&self) -> f64 {
        self.lock().last.consensus_error
    }

    /// Where the numerics run.
    #[getter]
    fn adapter(&self) -> String {
        self.lock().sim.engine().backend_name()
    }

    /// The scenario as run, as TOML text (the `scenario.toml` a run writes).
    #[getter]
    fn scenario_toml(&self) -> String {
        self.lock().sim.scenario().to_toml()
    }

    fn __repr__(&self) -> String {
        let st = self.lock();
        format!(
            "Simulation({}, {} agents, step {}/{}, {})",
            st.sim.scenario().name,
            st.sim.agents().len(),
            st.sim.steps_done(),
            st.sim.scenario().steps(),
            st.sim.engine().backend_name()
        )
    }
}

/// A summary as a Python dict (through its JSON form, so it matches `summary.json`).
pub fn summary_dict<'py>(py: Python<'py>, s: &Summary) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(s).expect("a summary always serialises");
    py.import("json")?.call_method1("loads", (text,))
}
