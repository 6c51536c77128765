//! `CoverageBatch`: B coverage environments stepped together in one native call.
//!
//! Environments are independent (each has its own density and generator), so a batch step
//! runs them in parallel with rayon on the CPU, each with its own engine. On the GPU the
//! batch holds one [`BatchEngine`] (one device for all environments) and a step moves every
//! environment's agents in parallel, then integrates all of them in one submit and one
//! read-back, then finishes them in parallel; the per-environment engines are CPU ones then,
//! used only to render. The whole call releases the GIL.
//! Autoreset is per environment: `step(actions, reset_mask)` resets the environments in
//! the mask instead of stepping them (gymnasium's next-step autoreset, driven from
//! `swarmcover.envs`). Observations and infos come back as fresh numpy arrays the batch no
//! longer holds (numpy owns the vectors they were built in).

use crate::arrays::{self, owned};
use crate::engine::{parse_backend, parse_grid, parse_world, PyDensity};
use crate::env::{DensitySource, Env, EnvConfig, MixtureSpec};
use crate::errors::{value_error, IntoPy};
use glam::DVec2;
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::{PyString, PyTuple};
use rayon::prelude::*;
use swarmcover::agents::Model;
use swarmcover::{Backend, BatchEngine, CellStats, Density, EngineConfig, Frame, WorldStep};

/// B coverage environments; see the module docs and `swarmcover.envs` for the meaning of
/// every option.
#[pyclass(name = "CoverageBatch", module = "swarmcover")]
pub struct PyCoverageBatch {
    pub cfg: EnvConfig,
    pub envs: Vec<Env>,
    /// The batch's GPU engine, when the backend resolved to a GPU.
    gpu: Option<BatchEngine>,
}

/// A GPU batch engine for `cfg` when its backend resolves to a GPU (`gpu`, or `auto` on a
/// machine with a hardware adapter); `None` for the CPU.
fn open_gpu(cfg: &EnvConfig, num_envs: usize) -> swarmcover::Result<Option<BatchEngine>> {
    if cfg.backend == Backend::Cpu {
        return Ok(None);
    }
    let engine = BatchEngine::new(
        EngineConfig::new(cfg.frame.world, cfg.frame.grid)
            .backend(cfg.backend)
            .neighbours(true),
        num_envs,
    )?;
    Ok((engine.config().backend == Backend::Gpu).then_some(engine))
}

/// Integrates the environments `which` on `engine`, in one batched call.
fn integrate_on(
    engine: &mut BatchEngine,
    cfg: &EnvConfig,
    envs: &[Env],
    which: &[usize],
) -> swarmcover::Result<Vec<CellStats>> {
    let positions: Vec<Vec<DVec2>> = which.iter().map(|&i| envs[i].positions()).collect();
    let steps: Vec<WorldStep<'_>> = which
        .iter()
        .zip(&positions)
        .map(|(&i, p)| WorldStep {
            world: i,
            density: envs[i].density(),
            t: envs[i].time(cfg),
            positions: p,
        })
        .collect();
    engine.integrate(&steps)
}

/// Resets the environments in `mask` (reseeding environment i with `seeds[i]` when given):
/// each with its own engine, or all in one call on `gpu`.
fn reset_envs(
    cfg: &EnvConfig,
    envs: &mut [Env],
    gpu: Option<&mut BatchEngine>,
    mask: &[bool],
    seeds: Option<&[u64]>,
) -> swarmcover::Result<()> {
    let seed = |i: usize| seeds.map(|s| s[i]);
    let Some(engine) = gpu else {
        return envs
            .par_iter_mut()
            .enumerate()
            .filter(|(i, _)| mask[*i])
            .try_for_each(|(i, e)| e.reset(cfg, seed(i)));
    };
    envs.par_iter_mut()
        .enumerate()
        .filter(|(i, _)| mask[*i])
        .try_for_each(|(i, e)| e.start_episode(cfg, seed(i)))?;
    let which: Vec<usize> = (0..envs.len()).filter(|&i| mask[i]).collect();
    let stats = integrate_on(engine, cfg, envs, &which)?;
    for (&i, s) in which.iter().zip(stats) {
        envs[i].finish_reset(cfg, s);
    }
    Ok(())
}

/// Seed of environment `i` of a batch seeded with `seed` (gymnasium's vector convention:
/// `seed + i`).
fn env_seed(seed: u64, i: usize) -> u64 {
    seed.wrapping_add(i as u64)
}

type Arr<'py, T> = Bound<'py, PyArrayDyn<T>>;

impl PyCoverageBatch {
    fn b(&self) -> usize {
        self.envs.len()
    }

    /// A `(B,)` bool mask from `None` (all `default`) or an array-like.
    fn mask(&self, obj: Option<&Bound<'_, PyAny>>, default: bool) -> PyResult<Vec<bool>> {
        let b = self.b();
        match obj {
            None => Ok(vec![default; b]),
            Some(o) if o.is_none() => Ok(vec![default; b]),
            Some(o) => {
                let (_, v) = arrays::f64_values(o, "mask", &format!("({b},)"), &[Some(b)])?;
                Ok(v.into_iter().map(|x| x != 0.0).collect())
            }
        }
    }

    /// Observations `(B, N, D)` float32.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py, f32>> {
        let (n, d) = (self.cfg.num_agents, self.cfg.obs_dim());
        let cfg = &self.cfg;
        let envs = &self.envs;
        let obs = py.detach(|| {
            let mut obs = vec![0f32; envs.len() * n * d];
            obs.par_chunks_mut(n * d)
                .zip(envs.par_iter())
                .for_each(|(out, e)| e.observe(cfg, out));
            obs
        });
        owned(py, obs, &[self.b(), n, d])
    }

    /// `(position (B, N, 2), centroid (B, N, 2), coverage_cost (B,), heading (B, N))`.
    fn infos<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let (b, n) = (self.b(), self.cfg.num_agents);
        let mut pos = Vec::with_capacity(b * n * 2);
        let mut cen = Vec::with_capacity(b * n * 2);
        let mut head = Vec::with_capacity(b * n);
        let mut cost = Vec::with_capacity(b);
        for e in &self.envs {
            for (a, c) in e.agents.iter().zip(&e.stats.agents) {
                pos.extend([a.pose.x, a.pose.y]);
                cen.extend([c.centroid.x, c.centroid.y]);
                head.push(a.pose.phi);
            }
            cost.push(e.cost);
        }
        PyTuple::new(
            py,
            [
                owned(py, pos, &[b, n, 2])?.into_any(),
                owned(py, cen, &[b, n, 2])?.into_any(),
                owned(py, cost, &[b])?.into_any(),
                owned(py, head, &[b, n])?.into_any(),
            ],
        )
    }
}

#[pymethods]
impl PyCoverageBatch {
    #[new]
    #[pyo3(signature = (num_envs, num_agents, grid = None, seed = None, *, world = None, dynamics = "holonomic", dt = 0.1, max_speed = 1.0, max_turn = 2.0, gains = None, density = None, components = (1, 4), sigma2 = (0.3, 2.0), weight = (0.5, 1.5), floor = 0.01, mixture_margin = 1.0, k_neighbours = 4, patch = None, max_steps = 200, spawn_margin = 0.5, backend = "cpu"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        num_envs: usize,
        num_agents: usize,
        grid: Option<&Bound<'_, PyAny>>,
        seed: Option<u64>,
        world: Option<&Bound<'_, PyAny>>,
        dynamics: &str,
        dt: f64,
        max_speed: f64,
        max_turn: f64,
        gains: Option<&Bound<'_, PyAny>>,
        density: Option<&Bound<'_, PyAny>>,
        components: (u32, u32),
        sigma2: (f64, f64),
        weight: (f64, f64),
        floor: f64,
        mixture_margin: f64,
        k_neighbours: usize,
        patch: Option<(usize, f64)>,
        max_steps: u64,
        spawn_margin: f64,
        backend: &str,
    ) -> PyResult<PyCoverageBatch> {
        if num_envs == 0 {
            return Err(value_error("num_envs must be >= 1, got 0"));
        }
        let world = match world {
            Some(w) => parse_world(w)?,
            None => swarmcover::World::new(0.0, 0.0, 10.0, 10.0).py_err()?,
        };
        let grid = match grid {
            Some(g) => parse_grid(g)?,
            None => swarmcover::Grid::new(128, 128).py_err()?,
        };
        let model = match dynamics {
            "holonomic" => Model::Holonomic,
            "unicycle" => Model::Unicycle,
            other => {
                return Err(value_error(format!(
                    "dynamics must be \"holonomic\" or \"unicycle\", got {other:?}"
                )))
            }
        };
        let gains = match gains {
            Some(g) => DVec2::from(arrays::pair(g, "gains")?),
            None => DVec2::ONE,
        };
        let source = match density {
            None => DensitySource::Mixture(MixtureSpec {
                components,
                sigma2,
                weight,
                floor,
                margin: mixture_margin,
            }),
            Some(d) => {
                if let Ok(p) = d.cast::<PyDensity>() {
                    DensitySource::Fixed(p.get().density.clone())
                } else if let Ok(s) = d.cast::<PyString>() {
                    DensitySource::Fixed(Density::parse(s.to_str()?, &world).py_err()?)
                } else {
                    return Err(value_error(format!(
                        "density must be None (random mixtures), a SPEC string or a swarmcover.Density, got {}",
                        d.get_type().name()?
                    )));
                }
            }
        };
        let cfg = EnvConfig {
            frame: Frame::new(world, grid).py_err()?,
            backend: parse_backend(backend)?,
            num_agents,
            model,
            dt,
            max_speed,
            max_turn,
            gains,
            density: source,
            k_neighbours,
            patch,
            max_steps,
            spawn_margin,
        };
        cfg.validate().py_err()?;
        let seed = seed.unwrap_or_else(rand::random);
        let (envs, gpu) = py
            .detach(|| {
                let mut gpu = open_gpu(&cfg, num_envs)?;
                // With a batch GPU engine the environments' own engines only render.
                let own = EnvConfig {
                    backend: if gpu.is_some() {
                        Backend::Cpu
                    } else {
                        cfg.backend
                    },
                    ..cfg.clone()
                };
                let mut envs = (0..num_envs)
                    .map(|i| Env::new(&own, env_seed(seed, i)))
                    .collect::<swarmcover::Result<Vec<Env>>>()?;
                reset_envs(&cfg, &mut envs, gpu.as_mut(), &vec![true; num_envs], None)?;
                Ok::<_, swarmcover::Error>((envs, gpu))
            })
            .py_err()?;
        Ok(PyCoverageBatch { cfg, envs, gpu })
    }

    /// Resets the environments in `mask` (all when None), reseeding environment i with
    /// `seeds[i]` when `seeds` is given; returns `(obs, info tuple)` for the whole batch.
    #[pyo3(signature = (mask = None, seeds = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        mask: Option<&Bound<'py, PyAny>>,
        seeds: Option<Vec<u64>>,
    ) -> PyResult<(Arr<'py, f32>, Bound<'py, PyTuple>)> {
        let mask = self.mask(mask, true)?;
        if let Some(s) = &seeds {
            if s.len() != self.b() {
                return Err(value_error(format!(
                    "seeds must have one entry per environment ({}), got {}",
                    self.b(),
                    s.len()
                )));
            }
        }
        let cfg = &self.cfg;
        let envs = &mut self.envs;
        let gpu = self.gpu.as_mut();
        py.detach(|| reset_envs(cfg, envs, gpu, &mask, seeds.as_deref()))
            .py_err()?;
        Ok((self.observations(py)?, self.infos(py)?))
    }

    /// One step of every environment: `actions` is (B, N, 2); the environments in
    /// `reset_mask` are reset instead (their actions ignored, reward 0). Returns
    /// `(obs, reward (B,), terminated (B,), truncated (B,), info tuple)`.
    #[pyo3(signature = (actions, reset_mask = None))]
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        reset_mask: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(
        Arr<'py, f32>,
        Arr<'py, f64>,
        Arr<'py, bool>,
        Arr<'py, bool>,
        Bound<'py, PyTuple>,
    )> {
        let (b, n) = (self.b(), self.cfg.num_agents);
        let (_, acts) = arrays::f64_values(
            actions,
            "actions",
            &format!("({b}, {n}, 2)"),
            &[Some(b), Some(n), Some(2)],
        )?;
        let resets = self.mask(reset_mask, false)?;
        let cfg = &self.cfg;
        let envs = &mut self.envs;
        let gpu = self.gpu.as_mut();
        let rewards = py
            .detach(|| {
                if let Some(engine) = gpu {
                    return step_on(engine, cfg, envs, &acts, &resets);
                }
                envs.par_iter_mut()
                    .zip(acts.par_chunks(n * 2))
                    .zip(resets.par_iter())
                    .map(|((e, a), &reset)| {
                        if reset {
                            e.reset(cfg, None).map(|_| 0.0)
                        } else {
                            e.step(cfg, a)
                        }
                    })
                    .collect::<swarmcover::Result<Vec<f64>>>()
            })
            .py_err()?;
        let terminated = vec![false; b];
        let truncated: Vec<bool> = self.envs.iter().map(|e| e.truncated(&self.cfg)).collect();
        Ok((
            self.observations(py)?,
            owned(py, rewards, &[b])?,
            owned(py, terminated, &[b])?,
            owned(py, truncated, &[b])?,
            self.infos(py)?,
        ))
    }

    /// Observations `(B, N, D)` float32 of the current state.
    fn observe<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py, f32>> {
        self.observations(py)
    }

    /// `(position, centroid, coverage_cost, heading)` of the current state.
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        self.infos(py)
    }

    /// (low, high) float32 bounds of one agent's observation vector, each (D,).
    fn obs_bounds<'py>(&self, py: Python<'py>) -> PyResult<(Arr<'py, f32>, Arr<'py, f32>)> {
        let (lo, hi) = self.cfg.obs_bounds();
        let d = lo.len();
        Ok((owned(py, lo, &[d])?, owned(py, hi, &[d])?))
    }

    /// (M, 2) int64 Voronoi neighbour pairs of environment `env`.
    fn neighbours<'py>(&self, py: Python<'py>, env: usize) -> PyResult<Arr<'py, i64>> {
        let e = self.env(env)?;
        let m = e.stats.neighbours.len();
        owned(
            py,
            e.stats
                .neighbours
                .iter()
                .flat_map(|&(k, l)| [k as i64, l as i64])
                .collect(),
            &[m, 2],
        )
    }

    /// (N,) float64 cell masses of environment `env`.
    fn masses<'py>(&self, py: Python<'py>, env: usize) -> PyResult<Arr<'py, f64>> {
        let e = self.env(env)?;
        let n = e.stats.agents.len();
        owned(py, e.stats.agents.iter().map(|a| a.mass).collect(), &[n])
    }

    /// Steps taken in each environment's current episode, (B,) int64.
    fn episode_steps<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py, i64>> {
        let v = self.envs.iter().map(|e| e.steps as i64).collect();
        owned(py, v, &[self.b()])
    }

    /// The density of environment `env`'s episode, as a `Density`.
    fn density(&self, env: usize) -> PyResult<PyDensity> {
        Ok(PyDensity::wrap(self.env(env)?.density().clone()))
    }

    /// Environment `env`'s current frame as an (height, width, 3) uint8 RGB picture (the
    /// project's renderer: density heat map, Voronoi borders, agents and targets).
    #[pyo3(signature = (env = 0, width = 512, height = 512))]
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        env: usize,
        width: u32,
        height: u32,
    ) -> PyResult<Arr<'py, u8>> {
        self.env(env)?;
        let cfg = &self.cfg;
        let e = &mut self.envs[env];
        let rgb = py
            .detach(|| crate::render::frame(cfg, e, width, height))
            .py_err()?;
        owned(py, rgb, &[height as usize, width as usize, 3])
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.b()
    }

    #[getter]
    fn num_agents(&self) -> usize {
        self.cfg.num_agents
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        self.cfg.obs_dim()
    }

    #[getter]
    fn dt(&self) -> f64 {
        self.cfg.dt
    }

    #[getter]
    fn max_speed(&self) -> f64 {
        self.cfg.max_speed
    }

    #[getter]
    fn max_turn(&self) -> f64 {
        self.cfg.max_turn
    }

    #[getter]
    fn max_steps(&self) -> u64 {
        self.cfg.max_steps
    }

    #[getter]
    fn dynamics(&self) -> &'static str {
        match self.cfg.model {
            Model::Holonomic => "holonomic",
            Model::Unicycle => "unicycle",
        }
    }

    #[getter]
    fn world(&self) -> (f64, f64, f64, f64) {
        let w = self.cfg.frame.world;
        (w.x0, w.y0, w.x1, w.y1)
    }

    #[getter]
    fn grid(&self) -> (u32, u32) {
        (self.cfg.frame.grid.width, self.cfg.frame.grid.height)
    }

    /// Where the numerics run (the batch's GPU engine, else environment 0's).
    #[getter]
    fn adapter(&mut self) -> String {
        match &self.gpu {
            Some(engine) => engine.backend_name(),
            None => self.envs[0].engine_mut().backend_name(),
        }
    }
}

impl PyCoverageBatch {
    fn env(&self, env: usize) -> PyResult<&Env> {
        self.envs.get(env).ok_or_else(|| {
            value_error(format!(
                "environment {env} out of range: the batch has {}",
                self.b()
            ))
        })
    }
}

/// One batched step on the GPU: every environment moves (or starts its next episode when
/// `resets` says so) in parallel, all are integrated in one call, then finished in
/// parallel. Returns the rewards (0 for a reset).
fn step_on(
    engine: &mut BatchEngine,
    cfg: &EnvConfig,
    envs: &mut [Env],
    actions: &[f64],
    resets: &[bool],
) -> swarmcover::Result<Vec<f64>> {
    let n2 = 2 * cfg.num_agents;
    envs.par_iter_mut()
        .zip(actions.par_chunks(n2))
        .zip(resets.par_iter())
        .try_for_each(|((e, a), &reset)| {
            if reset {
                e.start_episode(cfg, None)
            } else {
                e.advance(cfg, a);
                Ok(())
            }
        })?;
    let all: Vec<usize> = (0..envs.len()).collect();
    let stats = integrate_on(engine, cfg, envs, &all)?;
    Ok(envs
        .par_iter_mut()
        .zip(stats)
        .zip(resets.par_iter())
        .map(|((e, s), &reset)| {
            if reset {
                e.finish_reset(cfg, s);
                0.0
            } else {
                e.finish_step(cfg, s)
            }
        })
        .collect())
}
