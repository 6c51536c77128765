//! One coverage environment: a team of agents over a density, stepped by actions.
//!
//! State: an [`Engine`] (its own, so environments step in parallel), the episode's density,
//! the agents, a seeded ChaCha8 generator and the last integration. Per step:
//! 1. each agent's action in [-1, 1]^2 is clipped and scaled to a command: holonomic
//!    `v = a * max_speed` (m/s per axis), unicycle `u = a0 * max_speed` (m/s) and
//!    `w = a1 * max_turn` (rad/s), driven through the agent's true gains `b` (unknown to
//!    policies) by the library's RK4 step, held for `dt`;
//! 2. positions are clamped to the world rectangle;
//! 3. the engine integrates the new positions: each agent's centroid, mass and cost.
//!
//! The coverage cost reported is the normalised locational cost `H = J / (M A)`: the cost
//! `J = sum_k int |q - p_k|^2 Psi dq` over the mass `M = int Psi dq` (a mean squared distance,
//! m^2) over the world's area `A`, so it is dimensionless and does not depend on the density's
//! scale or the world's size. The reward of a step is the team's decrease of it relative to
//! the episode's start, `(H_{t-1} - H_t) / H_0`: an episode's rewards sum to the fraction
//! `1 - H_T / H_0` of the initial cost the team removed.

use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarmcover::agents::{Agent, Command, Limits, Model, Pose};
use swarmcover::density::{Gaussian, Shape, Term};
use swarmcover::{Backend, CellStats, Density, Engine, EngineConfig, Error, Frame, Result};

/// Where an episode's density comes from.
#[derive(Clone, Debug)]
pub enum DensitySource {
    /// The same density every episode (a SPEC, a `Density`, an image).
    Fixed(Density),
    /// A random isotropic Gaussian mixture per episode plus a uniform floor.
    Mixture(MixtureSpec),
}

/// The random Gaussian mixture drawn at every reset.
#[derive(Clone, Copy, Debug)]
pub struct MixtureSpec {
    /// Number of components, uniform in `[min, max]`.
    pub components: (u32, u32),
    /// Variance of each component (m^2), uniform in the range.
    pub sigma2: (f64, f64),
    /// Weight of each component, uniform in the range.
    pub weight: (f64, f64),
    /// Uniform floor added everywhere (keeps every cell's mass positive).
    pub floor: f64,
    /// Distance (m) the means keep from the world's edges.
    pub margin: f64,
}

/// Everything every environment of a batch shares.
#[derive(Clone, Debug)]
pub struct EnvConfig {
    pub frame: Frame,
    pub backend: Backend,
    pub num_agents: usize,
    pub model: Model,
    pub dt: f64,
    pub max_speed: f64,
    pub max_turn: f64,
    pub gains: DVec2,
    pub density: DensitySource,
    pub k_neighbours: usize,
    /// `(side in samples, extent in m)` of the local density patch, when observed.
    pub patch: Option<(usize, f64)>,
    pub max_steps: u64,
    /// Distance (m) initial positions keep from the world's edges.
    pub spawn_margin: f64,
}

impl EnvConfig {
    /// Checks the values the library does not check itself.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str, v: String| Err(Error::Input(format!("{what} {v}")));
        if self.num_agents == 0 {
            return Err(Error::NoAgents);
        }
        for (what, v) in [
            ("dt", self.dt),
            ("max_speed", self.max_speed),
            ("max_turn", self.max_turn),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(what, format!("must be finite and > 0, got {v}"));
            }
        }
        if !(self.gains.is_finite() && self.gains.x > 0.0 && self.gains.y > 0.0) {
            return bad(
                "gains",
                format!("must be finite and > 0, got {}", self.gains),
            );
        }
        if self.max_steps == 0 {
            return bad("max_steps", "must be >= 1, got 0".into());
        }
        let w = self.frame.world;
        let m = self.spawn_margin;
        if !(m.is_finite() && m >= 0.0 && 2.0 * m < w.width().min(w.height())) {
            return bad(
                "spawn_margin",
                format!("must be >= 0 and leave room inside the world, got {m}"),
            );
        }
        if let Some((side, extent)) = self.patch {
            if side == 0 || !(extent.is_finite() && extent > 0.0) {
                return bad(
                    "patch",
                    format!("needs >= 1 samples and a finite extent > 0, got ({side}, {extent})"),
                );
            }
        }
        if let DensitySource::Mixture(mx) = &self.density {
            let range_ok = |(a, b): (f64, f64), zero_ok: bool| {
                a.is_finite() && b.is_finite() && a <= b && (a > 0.0 || (zero_ok && a >= 0.0))
            };
            if mx.components.0 == 0 || mx.components.0 > mx.components.1 {
                return bad(
                    "components",
                    format!("must be 1 <= min <= max, got {:?}", mx.components),
                );
            }
            if !range_ok(mx.sigma2, false) {
                return bad(
                    "sigma2",
                    format!("must be 0 < min <= max, got {:?}", mx.sigma2),
                );
            }
            if !range_ok(mx.weight, true) {
                return bad(
                    "weight",
                    format!("must be 0 <= min <= max, got {:?}", mx.weight),
                );
            }
            if !(mx.floor.is_finite() && mx.floor > 0.0) {
                return bad("floor", format!("must be finite and > 0, got {}", mx.floor));
            }
            if !(mx.margin.is_finite()
                && mx.margin >= 0.0
                && 2.0 * mx.margin < w.width().min(w.height()))
            {
                return bad(
                    "mixture margin",
                    format!("must leave room inside the world, got {}", mx.margin),
                );
            }
        }
        Ok(())
    }

    /// Length of one agent's observation vector; see [`Env::observe`].
    pub fn obs_dim(&self) -> usize {
        let heading = if self.model == Model::Unicycle { 2 } else { 0 };
        2 + heading + 2 + 1 + 3 * self.k_neighbours + self.patch.map_or(0, |(s, _)| s * s)
    }

    /// Lower and upper bound of every observation entry.
    pub fn obs_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        let w = self.frame.world;
        let (mut lo, mut hi) = (Vec::new(), Vec::new());
        let mut push = |l: f64, h: f64| {
            lo.push(l as f32);
            hi.push(h as f32);
        };
        push(w.x0, w.x1);
        push(w.y0, w.y1);
        if self.model == Model::Unicycle {
            push(-1.0, 1.0);
            push(-1.0, 1.0);
        }
        push(w.x0, w.x1);
        push(w.y0, w.y1);
        push(0.0, 1.0);
        for _ in 0..self.k_neighbours {
            push(-w.width(), w.width());
            push(-w.height(), w.height());
            push(0.0, 1.0);
        }
        for _ in 0..self.patch.map_or(0, |(s, _)| s * s) {
            push(0.0, 1.0);
        }
        (lo, hi)
    }
}

/// One environment; see the module docs.
pub struct Env {
    engine: Engine,
    density: Density,
    pub agents: Vec<Agent>,
    rng: ChaCha8Rng,
    pub steps: u64,
    /// Episodes started (policies keyed on it reset their state).
    pub episode: u64,
    pub stats: CellStats,
    /// Normalised cost `H` now and at the episode's start.
    pub cost: f64,
    cost0: f64,
    /// The normalised cost before the step in progress.
    cost_before: f64,
    /// Largest density value over the world at the episode's start (patch normalisation).
    density_max: f64,
}

/// Normalised cost `J / (M A)` (see the module docs).
fn normalised_cost(stats: &CellStats, frame: &Frame) -> f64 {
    let area = frame.world.width() * frame.world.height();
    if stats.total_mass > 0.0 {
        stats.total_cost / (stats.total_mass * area)
    } else {
        0.0
    }
}

impl Env {
    /// A fresh environment (not yet reset: call [`Env::reset`]).
    pub fn new(cfg: &EnvConfig, seed: u64) -> Result<Env> {
        let engine = Engine::new(
            EngineConfig::new(cfg.frame.world, cfg.frame.grid)
                .backend(cfg.backend)
                .neighbours(true),
        )?;
        let density = match &cfg.density {
            DensitySource::Fixed(d) => d.clone(),
            DensitySource::Mixture(_) => Density::uniform(1.0)?,
        };
        Ok(Env {
            engine,
            density,
            agents: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            steps: 0,
            episode: 0,
            stats: CellStats {
                agents: Vec::new(),
                neighbours: Vec::new(),
                total_mass: 0.0,
                total_cost: 0.0,
                labels: None,
                uncovered_mass: 0.0,
                targets: None,
            },
            cost: 0.0,
            cost0: 0.0,
            cost_before: 0.0,
            density_max: 1.0,
        })
    }

    /// The episode's density.
    pub fn density(&self) -> &Density {
        &self.density
    }

    /// The engine (for rendering).
    pub fn engine_mut(&mut self) -> &mut Engine {
        &mut self.engine
    }

    /// Simulated time (s) of the current state.
    pub fn time(&self, cfg: &EnvConfig) -> f64 {
        self.steps as f64 * cfg.dt
    }

    /// Starts a new episode (reseeding first when `seed` is given): a new density when
    /// it is random, new random poses, and the first integration.
    pub fn reset(&mut self, cfg: &EnvConfig, seed: Option<u64>) -> Result<()> {
        self.start_episode(cfg, seed)?;
        self.integrate(cfg)?;
        self.cost0 = self.cost;
        Ok(())
    }

    /// [`Env::reset`] but for the integration, which the caller runs (a batched engine) and
    /// hands to [`Env::finish_reset`].
    pub fn start_episode(&mut self, cfg: &EnvConfig, seed: Option<u64>) -> Result<()> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        let w = cfg.frame.world;
        if let DensitySource::Mixture(mx) = &cfg.density {
            let n = self.rng.random_range(mx.components.0..=mx.components.1);
            let mut terms = Vec::with_capacity(n as usize + 1);
            for _ in 0..n {
                let mean = DVec2::new(
                    self.rng.random_range(w.x0 + mx.margin..=w.x1 - mx.margin),
                    self.rng.random_range(w.y0 + mx.margin..=w.y1 - mx.margin),
                );
                let sigma2 = self.rng.random_range(mx.sigma2.0..=mx.sigma2.1);
                let weight = self.rng.random_range(mx.weight.0..=mx.weight.1);
                terms.push(Term::always(Shape::Gaussian(Gaussian::isotropic(
                    mean, sigma2, weight,
                ))));
            }
            terms.push(Term::always(Shape::Uniform(mx.floor)));
            self.density = Density::new(terms)?;
        }
        let m = cfg.spawn_margin;
        let limits = Limits::default();
        self.agents = (0..cfg.num_agents)
            .map(|_| {
                let pose = Pose::new(
                    self.rng.random_range(w.x0 + m..=w.x1 - m),
                    self.rng.random_range(w.y0 + m..=w.y1 - m),
                    self.rng
                        .random_range(-std::f64::consts::PI..std::f64::consts::PI),
                );
                Agent::new(pose, cfg.gains, limits, cfg.model)
            })
            .collect();
        self.steps = 0;
        self.episode += 1;
        self.density_max = self.density.at(0.0).bound().max(f64::MIN_POSITIVE);
        Ok(())
    }

    /// Ends a reset with the integration of the new episode's first state.
    pub fn finish_reset(&mut self, cfg: &EnvConfig, stats: CellStats) {
        self.set_stats(cfg, stats);
        self.cost0 = self.cost;
    }

    /// The agents' positions (m), the input of the next integration.
    pub fn positions(&self) -> Vec<DVec2> {
        self.agents.iter().map(|a| a.pose.position()).collect()
    }

    fn set_stats(&mut self, cfg: &EnvConfig, stats: CellStats) {
        self.stats = stats;
        self.cost = normalised_cost(&self.stats, &cfg.frame);
    }

    fn integrate(&mut self, cfg: &EnvConfig) -> Result<()> {
        let t = self.time(cfg);
        let stats = self.engine.integrate(&self.density, t, &self.positions())?;
        self.set_stats(cfg, stats);
        Ok(())
    }

    /// Applies one action per agent (`actions`: N x 2, row-major), integrates and returns
    /// the reward; see the module docs.
    pub fn step(&mut self, cfg: &EnvConfig, actions: &[f64]) -> Result<f64> {
        self.advance(cfg, actions);
        self.integrate(cfg)?;
        Ok(self.reward())
    }

    /// [`Env::step`] but for the integration, which the caller runs and hands to
    /// [`Env::finish_step`].
    pub fn advance(&mut self, cfg: &EnvConfig, actions: &[f64]) {
        let w = cfg.frame.world;
        for (agent, a) in self.agents.iter_mut().zip(actions.chunks_exact(2)) {
            let clip = |v: f64| {
                if v.is_finite() {
                    v.clamp(-1.0, 1.0)
                } else {
                    0.0
                }
            };
            let (a0, a1) = (clip(a[0]), clip(a[1]));
            let command = match cfg.model {
                Model::Holonomic => Command::Velocity(DVec2::new(a0, a1) * cfg.max_speed),
                Model::Unicycle => Command::Unicycle {
                    u: a0 * cfg.max_speed,
                    w: a1 * cfg.max_turn,
                },
            };
            agent.step(command, cfg.dt);
            agent.pose.x = agent.pose.x.clamp(w.x0, w.x1);
            agent.pose.y = agent.pose.y.clamp(w.y0, w.y1);
        }
        self.cost_before = self.cost;
        self.steps += 1;
    }

    /// Ends a step with the integration of the moved agents; returns the reward.
    pub fn finish_step(&mut self, cfg: &EnvConfig, stats: CellStats) -> f64 {
        self.set_stats(cfg, stats);
        self.reward()
    }

    /// The team's decrease of the normalised cost over the last step, relative to the
    /// episode's start.
    fn reward(&self) -> f64 {
        if self.cost0 > 0.0 {
            (self.cost_before - self.cost) / self.cost0
        } else {
            0.0
        }
    }

    /// Whether the episode has run its `max_steps`.
    pub fn truncated(&self, cfg: &EnvConfig) -> bool {
        self.steps >= cfg.max_steps
    }

    /// Writes every agent's observation (`N x obs_dim`, row-major) into `out`:
    /// own position (m); for unicycles `cos phi, sin phi`; own centroid (m); own cell mass as
    /// a fraction of the total; for each of the K nearest Voronoi neighbours (nearest first)
    /// its position relative to the agent (m) and 1, padded with zeros; and with a patch, the
    /// density on a `side x side` lattice of `extent` m centred on the agent (row 0 lowest y),
    /// divided by the density's upper bound, 0 outside the world.
    pub fn observe(&self, cfg: &EnvConfig, out: &mut [f32]) {
        let d = cfg.obs_dim();
        let positions: Vec<DVec2> = self.agents.iter().map(|a| a.pose.position()).collect();
        let adjacency = self.stats.adjacency();
        let total = self.stats.total_mass;
        let resolved = cfg.patch.map(|_| self.density.at(self.time(cfg)));
        let mut near: Vec<(f64, DVec2)> = Vec::new();
        for (k, row) in out.chunks_exact_mut(d).enumerate() {
            let p = positions[k];
            let cell = &self.stats.agents[k];
            let mut i = 0;
            let mut put = |v: f64| {
                row[i] = v as f32;
                i += 1;
            };
            put(p.x);
            put(p.y);
            if cfg.model == Model::Unicycle {
                let phi = self.agents[k].pose.phi;
                put(phi.cos());
                put(phi.sin());
            }
            put(cell.centroid.x);
            put(cell.centroid.y);
            put(if total > 0.0 { cell.mass / total } else { 0.0 });
            near.clear();
            near.extend(adjacency[k].iter().map(|&l| {
                let rel = positions[l as usize] - p;
                (rel.length_squared(), rel)
            }));
            near.sort_by(|a, b| a.0.total_cmp(&b.0));
            for s in 0..cfg.k_neighbours {
                match near.get(s) {
                    Some(&(_, rel)) => {
                        put(rel.x);
                        put(rel.y);
                        put(1.0);
                    }
                    None => {
                        put(0.0);
                        put(0.0);
                        put(0.0);
                    }
                }
            }
            if let (Some((side, extent)), Some(r)) = (cfg.patch, resolved.as_ref()) {
                let step = if side > 1 {
                    extent / (side - 1) as f64
                } else {
                    0.0
                };
                let half = 0.5 * extent * (side > 1) as u8 as f64;
                for j in 0..side {
                    for ii in 0..side {
                        let q = p + DVec2::new(ii as f64 * step - half, j as f64 * step - half);
                        put(if cfg.frame.world.contains(q) {
                            (r.value(q) / self.density_max).min(1.0)
                        } else {
                            0.0
                        });
                    }
                }
            }
        }
    }
}
