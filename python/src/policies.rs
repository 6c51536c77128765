//! `BgfBatch`: the paper's BGF composite adaptive controller for every agent of a
//! `CoverageBatch` of unicycles, as a batched reference policy.
//!
//! Each agent keeps its own controller state (estimate `a_hat`, gain `P`, filters) and sees
//! only what the paper allows: its pose, its last applied input, its Voronoi centroid and its
//! Voronoi neighbours' estimates. A controller is started afresh whenever its environment
//! starts a new episode (so autoreset needs no bookkeeping by the caller). Its command
//! `(u, w)` is returned as the action `(u / max_speed, w / max_turn)` clipped to [-1, 1],
//! which the environment scales back: exactly the command a `max_u`/`max_w` limit applies.

use crate::arrays::owned;
use crate::batch::PyCoverageBatch;
use crate::errors::value_error;
use glam::DVec2;
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use rayon::prelude::*;
use swarmcover::agents::{Command, Model};
use swarmcover::control::{Bgf, BgfParams, Controller, Observation, Shaping};

struct EnvControllers {
    episode: u64,
    controllers: Vec<Bgf>,
    applied: Vec<Option<Command>>,
}

/// BGF for every agent of a batch; see the module docs.
#[pyclass(name = "BgfBatch", module = "swarmcover")]
pub struct PyBgfBatch {
    params: BgfParams,
    envs: Vec<EnvControllers>,
}

#[pymethods]
impl PyBgfBatch {
    /// Controllers for `num_envs` x `num_agents` agents with the `paper` (printed) or
    /// `tuned` (the `paper-tuned` preset's) parameter set.
    #[new]
    #[pyo3(signature = (num_envs, num_agents, params = "tuned"))]
    fn new(num_envs: usize, num_agents: usize, params: &str) -> PyResult<PyBgfBatch> {
        let params = match params {
            "paper" => BgfParams::default(),
            "tuned" => BgfParams::tuned(),
            other => {
                return Err(value_error(format!(
                    "params must be \"paper\" or \"tuned\", got {other:?}"
                )))
            }
        };
        let fresh = || EnvControllers {
            episode: u64::MAX,
            controllers: Vec::new(),
            applied: vec![None; num_agents],
        };
        Ok(PyBgfBatch {
            params,
            envs: (0..num_envs).map(|_| fresh()).collect(),
        })
    }

    /// Actions (B, N, 2) for the batch's current state.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        batch: PyRef<'py, PyCoverageBatch>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let cfg = &batch.cfg;
        if cfg.model != Model::Unicycle {
            return Err(value_error(
                "BGF drives unicycles: make the environment with dynamics=\"unicycle\"",
            ));
        }
        let (b, n) = (batch.envs.len(), cfg.num_agents);
        if self.envs.len() != b || self.envs.first().is_some_and(|e| e.applied.len() != n) {
            return Err(value_error(format!(
                "policy made for {} environments x {} agents, batch has {b} x {n}",
                self.envs.len(),
                self.envs.first().map_or(0, |e| e.applied.len())
            )));
        }
        let params = self.params;
        let envs = &batch.envs;
        let mine = &mut self.envs;
        let actions = py.detach(|| {
            let mut out = vec![0.0; b * n * 2];
            out.par_chunks_mut(n * 2)
                .zip(mine.par_iter_mut())
                .zip(envs.par_iter())
                .for_each(|((out, state), env)| {
                    if state.episode != env.episode {
                        state.episode = env.episode;
                        state.controllers = vec![Bgf::new(Shaping::default(), params); n];
                        state.applied = vec![None; n];
                    }
                    let estimates: Vec<DVec2> =
                        state.controllers.iter().map(|c| c.estimate()).collect();
                    let adjacency = env.stats.adjacency();
                    let t = env.time(cfg);
                    for k in 0..n {
                        let shared: Vec<DVec2> = adjacency[k]
                            .iter()
                            .map(|&l| estimates[l as usize])
                            .collect();
                        let obs = Observation {
                            t,
                            dt: cfg.dt,
                            pose: env.agents[k].pose,
                            target: env.stats.agents[k].centroid,
                            applied: state.applied[k],
                            neighbour_estimates: &shared,
                        };
                        let (u, w) = match state.controllers[k].command(&obs) {
                            Command::Unicycle { u, w } => (u, w),
                            Command::Velocity(v) => (v.length(), 0.0),
                        };
                        let au = (u / cfg.max_speed).clamp(-1.0, 1.0);
                        let aw = (w / cfg.max_turn).clamp(-1.0, 1.0);
                        state.applied[k] = Some(Command::Unicycle {
                            u: au * cfg.max_speed,
                            w: aw * cfg.max_turn,
                        });
                        out[2 * k] = au;
                        out[2 * k + 1] = aw;
                    }
                });
            out
        });
        owned(py, actions, &[b, n, 2])
    }

    /// (B, N, 2) float64: every controller's current estimate of a = (1/b1, 1/b2) (the
    /// initial estimate before its first action).
    fn estimates<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.envs.first().map_or(0, |e| e.applied.len());
        let a0 = DVec2::from(self.params.a0);
        let v: Vec<f64> = self
            .envs
            .iter()
            .flat_map(|e| {
                (0..n).flat_map(move |k| {
                    let a = e.controllers.get(k).map_or(a0, |c| c.estimate());
                    [a.x, a.y]
                })
            })
            .collect();
        owned(py, v, &[self.envs.len(), n, 2])
    }
}
