//! Scenarios: everything one run needs, as a TOML file or an embedded preset.
//!
//! A [`Scenario`] names the world (m), the grid, the agents (count, initial poses or a seeded
//! random placement, true gains `b`, command limits), the density with its timed triggers,
//! the controller and its parameters, `dt` and `duration` (s) and the outputs. Parsing is
//! strict: unknown keys are errors that name the key (serde `deny_unknown_fields`), and
//! [`Scenario::validate`] rejects non-finite or out-of-range values with
//! [`Error::Scenario`] naming the key. Presets ([`presets`]): `paper`, `paper-tuned`,
//! `swarm`.
//!
//! Invariant: a validated scenario and its seed determine the run completely (the random
//! placement uses ChaCha8 seeded from `seed`).

pub mod presets;
mod starts;

pub use crate::obstacles::AGENT_RADIUS;
use starts::{free_start, in_obstacle};

use crate::agents::Limits;
use crate::control::{ControllerConfig, ControllerKind};
use crate::density::{Density, Radius, Ring, Shape, Term};
use crate::error::{Error, Result};
use crate::obstacles::Obstacles;
use crate::world::{Grid, World};
use glam::DVec2;

/// A whole run, as read from a scenario file.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// A name for reports.
    pub name: String,
    /// Seed of the random initial placement.
    #[serde(default)]
    pub seed: u64,
    /// Simulated time (s), > 0.
    pub duration: f64,
    /// Step (s), > 0: the engine, the controllers and the integrator all use it.
    pub dt: f64,
    /// The world rectangle (m).
    pub world: WorldSpec,
    /// The grid over it.
    pub grid: GridSpec,
    /// The agents.
    pub agents: AgentsSpec,
    /// The density and its triggers.
    pub density: DensitySpec,
    /// The control law and its parameters.
    #[serde(default)]
    pub controller: ControllerConfig,
    /// What to write.
    #[serde(default)]
    pub output: OutputSpec,
}

/// `[world]`: the rectangle in metres, its obstacles and the agents' sensing range.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// Left edge (m).
    pub x0: f64,
    /// Bottom edge (m).
    pub y0: f64,
    /// Right edge (m).
    pub x1: f64,
    /// Top edge (m).
    pub y1: f64,
    /// Obstacles in the `--obstacles` SPEC grammar ([`crate::obstacles::spec`]); cells are
    /// then labelled geodesically (CPU backend).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obstacles: Option<String>,
    /// Sensing range (m): cells farther than it from their agent belong to nobody (CPU
    /// backend).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<f64>,
}

/// `[grid]`: cells along each axis.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
}

/// `[agents]`: who drives.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentsSpec {
    /// Number of agents, >= 1.
    pub count: usize,
    /// True actuator gains `b = (b1, b2)` of the whole team (nominal `[1, 1]`).
    #[serde(default = "nominal_gains")]
    pub gains: [f64; 2],
    /// Per-agent true gains, overriding `gains` (one entry per agent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agent_gains: Option<Vec<[f64; 2]>>,
    /// Initial poses `[x, y, phi]` (m, m, rad), one per agent; random when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poses: Option<Vec<[f64; 3]>>,
    /// Distance (m) the random placement keeps from the world's edges.
    #[serde(default = "default_margin")]
    pub margin: f64,
    /// Optional command limits.
    #[serde(default)]
    pub limits: Limits,
}

fn nominal_gains() -> [f64; 2] {
    [1.0, 1.0]
}

fn default_margin() -> f64 {
    0.5
}

/// `[density]`: a SPEC string (always active) and/or the paper's triggered expanding ring.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DensitySpec {
    /// A density in the CLI grammar (see [`Density::parse`]), active at all times.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spec: Option<String>,
    /// The ring every trigger restarts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ring: Option<RingSpec>,
    /// Trigger instants, strictly increasing; each one replaces the ring by a new one growing
    /// from `ring.r0` to its `radius` over `ring.grow` seconds, until the next trigger.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub triggers: Vec<TriggerSpec>,
}

/// `[density.ring]`: the expanding circle of Gaussians (Section V).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RingSpec {
    /// Centre (m).
    pub centre: [f64; 2],
    /// Radial variance (m^2).
    pub sigma2: f64,
    /// Height on the ring.
    pub peak: f64,
    /// Uniform floor (keeps every cell's mass positive).
    pub floor: f64,
    /// Radius at each trigger (m).
    pub r0: f64,
    /// Growth time from `r0` to a trigger's radius (s).
    pub grow: f64,
}

/// `[[density.triggers]]`: one trigger.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriggerSpec {
    /// Trigger time (s).
    pub at: f64,
    /// Final radius of the ring (m).
    pub radius: f64,
}

/// `[output]`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSpec {
    /// Record one metrics row every this many steps (>= 1).
    pub record_every: u64,
    /// Output directory; the CLI's `--out` overrides it (default `out`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dir: Option<String>,
    /// Also write `run.mcap` (ROS 2 messages for `ros2 bag` and Foxglove); the CLI's
    /// `--mcap` turns it on too.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub mcap: bool,
}

impl Default for OutputSpec {
    fn default() -> OutputSpec {
        OutputSpec {
            record_every: 1,
            dir: None,
            mcap: false,
        }
    }
}

/// Command-line overrides applied on top of a scenario (each `None` keeps the file's value).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    /// `--controller`.
    pub controller: Option<ControllerKind>,
    /// `--agents N`: a new count; listed poses and per-agent gains of another length are
    /// dropped (random placement).
    pub agents: Option<usize>,
    /// `--grid N`: an N x N grid.
    pub grid: Option<u32>,
    /// `--duration S` (s).
    pub duration: Option<f64>,
    /// `--dt S` (s).
    pub dt: Option<f64>,
    /// `--seed N`.
    pub seed: Option<u64>,
    /// `--gains b1,b2`: team gains; per-agent gains are dropped.
    pub gains: Option<[f64; 2]>,
    /// `--record-every K`.
    pub record_every: Option<u64>,
}

fn bad(key: &str, reason: impl Into<String>) -> Error {
    Error::Scenario {
        key: key.to_string(),
        reason: reason.into(),
    }
}

/// `Ok` when `v` is finite and `> 0` (or `>= 0` when `zero_ok`).
fn positive(key: &str, v: f64, zero_ok: bool) -> Result<()> {
    let ok = v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0));
    if ok {
        Ok(())
    } else {
        let need = if zero_ok { ">= 0" } else { "> 0" };
        Err(bad(key, format!("must be finite and {need}, got {v}")))
    }
}

fn finite(key: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(bad(key, format!("must be finite, got {v}")))
    }
}

impl Scenario {
    /// Parses and validates TOML text; `source` names it in errors (a path or `preset`).
    pub fn from_toml(text: &str, source: &str) -> Result<Scenario> {
        let s: Scenario = toml::from_str(text).map_err(|e| Error::ScenarioFile {
            source_name: source.to_string(),
            reason: e.message().to_string(),
            key: unknown_key(e.message()),
        })?;
        s.validate()?;
        Ok(s)
    }

    /// Reads, parses and validates a scenario file.
    pub fn load(path: &std::path::Path) -> Result<Scenario> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        Scenario::from_toml(&text, &path.display().to_string())
    }

    /// The scenario as TOML text (parses back to an equal scenario).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scenario always serialises")
    }

    /// Applies command-line overrides, then validates.
    pub fn apply(&mut self, o: &Overrides) -> Result<()> {
        if let Some(k) = o.controller {
            self.controller.kind = k;
        }
        if let Some(n) = o.agents {
            self.agents.count = n;
            if self.agents.poses.as_ref().is_some_and(|p| p.len() != n) {
                self.agents.poses = None;
            }
            if self
                .agents
                .agent_gains
                .as_ref()
                .is_some_and(|g| g.len() != n)
            {
                self.agents.agent_gains = None;
            }
        }
        if let Some(n) = o.grid {
            self.grid = GridSpec {
                width: n,
                height: n,
            };
        }
        if let Some(d) = o.duration {
            self.duration = d;
        }
        if let Some(dt) = o.dt {
            self.dt = dt;
        }
        if let Some(s) = o.seed {
            self.seed = s;
        }
        if let Some(g) = o.gains {
            self.agents.gains = g;
            self.agents.agent_gains = None;
        }
        if let Some(k) = o.record_every {
            self.output.record_every = k;
        }
        self.validate()
    }

    /// Checks every value; the error names the first offending key.
    pub fn validate(&self) -> Result<()> {
        positive("duration", self.duration, false)?;
        positive("dt", self.dt, false)?;
        if self.dt > self.duration {
            return Err(bad(
                "dt",
                format!(
                    "must not exceed duration = {}, got {}",
                    self.duration, self.dt
                ),
            ));
        }
        if self.steps() > 1 << 40 {
            return Err(bad("dt", "gives too many steps for the duration"));
        }
        self.world().map_err(|e| bad("world", e.to_string()))?;
        Grid::new(self.grid.width, self.grid.height).map_err(|e| bad("grid", e.to_string()))?;
        self.validate_agents()?;
        self.validate_controller()?;
        self.validate_density_spec()?;
        self.validate_obstacles()?;
        if self.output.record_every == 0 {
            return Err(bad("output.record_every", "must be >= 1"));
        }
        Ok(())
    }

    fn validate_agents(&self) -> Result<()> {
        let a = &self.agents;
        if a.count == 0 {
            return Err(bad("agents.count", "must be >= 1"));
        }
        for (i, g) in a.gains.iter().enumerate() {
            positive(&format!("agents.gains[{i}]"), *g, false)?;
        }
        if let Some(gs) = &a.agent_gains {
            if gs.len() != a.count {
                return Err(bad(
                    "agents.agent_gains",
                    format!("has {} entries for {} agents", gs.len(), a.count),
                ));
            }
            for (k, g) in gs.iter().enumerate() {
                for (i, v) in g.iter().enumerate() {
                    positive(&format!("agents.agent_gains[{k}][{i}]"), *v, false)?;
                }
            }
        }
        if let Some(ps) = &a.poses {
            if ps.len() != a.count {
                return Err(bad(
                    "agents.poses",
                    format!("has {} entries for {} agents", ps.len(), a.count),
                ));
            }
            for (k, p) in ps.iter().enumerate() {
                for (i, v) in p.iter().enumerate() {
                    finite(&format!("agents.poses[{k}][{i}]"), *v)?;
                }
            }
        }
        positive("agents.margin", a.margin, true)?;
        let w = self.world.x1 - self.world.x0;
        let h = self.world.y1 - self.world.y0;
        if 2.0 * a.margin >= w.min(h) {
            return Err(bad(
                "agents.margin",
                format!("{} m leaves no room in a {w} x {h} m world", a.margin),
            ));
        }
        if let Some(m) = a.limits.max_u {
            positive("agents.limits.max_u", m, false)?;
        }
        if let Some(m) = a.limits.max_w {
            positive("agents.limits.max_w", m, false)?;
        }
        Ok(())
    }

    fn validate_controller(&self) -> Result<()> {
        let c = &self.controller;
        positive("controller.shaping.s", c.shaping.s, false)?;
        positive("controller.shaping.xi", c.shaping.xi, true)?;
        for (i, v) in c.shaping.kd.iter().enumerate() {
            positive(&format!("controller.shaping.kd[{i}]"), *v, false)?;
        }
        positive("controller.baseline.gamma", c.baseline.gamma, false)?;
        positive("controller.baseline.lambda", c.baseline.lambda, false)?;
        let b = &c.bgf;
        positive("controller.bgf.chi0", b.chi0, true)?;
        for i in 0..2 {
            positive(&format!("controller.bgf.p0[{i}]"), b.p0[i], false)?;
            positive(&format!("controller.bgf.r[{i}]"), b.r[i], true)?;
            positive(&format!("controller.bgf.a0[{i}]"), b.a0[i], false)?;
        }
        positive("controller.bgf.lambda_f", b.lambda_f, false)?;
        positive("controller.bgf.k0", b.k0, false)?;
        positive("controller.bgf.lambda0", b.lambda0, true)?;
        positive("controller.bgf.eta", b.eta, true)?;
        positive("controller.bgf.bounds[0]", b.bounds[0], false)?;
        positive("controller.bgf.bounds[1]", b.bounds[1], false)?;
        if b.bounds[0] >= b.bounds[1] {
            return Err(bad("controller.bgf.bounds", "needs lo < hi"));
        }
        positive("controller.lloyd.k", c.lloyd.k, false)
    }

    fn validate_density_spec(&self) -> Result<()> {
        let d = &self.density;
        if d.spec.is_none() && d.ring.is_none() {
            return Err(bad("density", "needs `spec` or `ring` with `triggers`"));
        }
        if let Some(r) = &d.ring {
            finite("density.ring.centre[0]", r.centre[0])?;
            finite("density.ring.centre[1]", r.centre[1])?;
            positive("density.ring.sigma2", r.sigma2, false)?;
            positive("density.ring.peak", r.peak, true)?;
            positive("density.ring.floor", r.floor, true)?;
            positive("density.ring.r0", r.r0, true)?;
            positive("density.ring.grow", r.grow, true)?;
            if d.triggers.is_empty() {
                return Err(bad("density.triggers", "a ring needs at least one trigger"));
            }
        } else if !d.triggers.is_empty() {
            return Err(bad("density.triggers", "triggers need a `density.ring`"));
        }
        for (i, t) in d.triggers.iter().enumerate() {
            finite(&format!("density.triggers[{i}].at"), t.at)?;
            positive(&format!("density.triggers[{i}].radius"), t.radius, true)?;
            if i > 0 && t.at <= d.triggers[i - 1].at {
                return Err(bad(
                    &format!("density.triggers[{i}].at"),
                    "triggers must be strictly increasing in time",
                ));
            }
        }
        self.density().map(|_| ())
    }

    /// The world rectangle.
    pub fn world(&self) -> Result<World> {
        let w = &self.world;
        World::new(w.x0, w.y0, w.x1, w.y1)
    }

    /// The obstacles of `[world] obstacles`, if any.
    pub fn obstacles(&self) -> Result<Option<Obstacles>> {
        let world = self.world().map_err(|e| bad("world", e.to_string()))?;
        match &self.world.obstacles {
            Some(spec) => Obstacles::parse(spec, &world)
                .map(Some)
                .map_err(|e| bad("world.obstacles", e.to_string())),
            None => Ok(None),
        }
    }

    /// Checks `[world] obstacles` and `range`, and that listed starts lie in free space.
    fn validate_obstacles(&self) -> Result<()> {
        if let Some(r) = self.world.range {
            positive("world.range", r, false)?;
        }
        let Some(obstacles) = self.obstacles()? else {
            return Ok(());
        };
        let frame = crate::world::Frame::new(self.world()?, self.grid()?)
            .map_err(|e| bad("world", e.to_string()))?;
        obstacles
            .rasterise(&frame)
            .map_err(|e| bad("world.obstacles", e.to_string()))?;
        let clearance = crate::agents::clearance::Clearance::new(&obstacles, &frame);
        if let Some(ps) = &self.agents.poses {
            for (index, p) in ps.iter().enumerate() {
                let q = DVec2::new(p[0], p[1]);
                if in_obstacle(&obstacles, &clearance, &frame, q) {
                    return Err(Error::AgentInObstacle {
                        index,
                        x: q.x,
                        y: q.y,
                    });
                }
            }
        } else if free_start(&obstacles, &clearance, &frame, self, &mut self.rng()).is_none() {
            return Err(bad(
                "world.obstacles",
                "leave no free point for a random start within agents.margin of the edges",
            ));
        }
        Ok(())
    }

    fn rng(&self) -> rand_chacha::ChaCha8Rng {
        use rand::SeedableRng;
        rand_chacha::ChaCha8Rng::seed_from_u64(self.seed)
    }

    /// The grid.
    pub fn grid(&self) -> Result<Grid> {
        Grid::new(self.grid.width, self.grid.height)
    }

    /// Number of steps: `round(duration / dt)`.
    pub fn steps(&self) -> u64 {
        (self.duration / self.dt).round().max(1.0) as u64
    }

    /// The density: the SPEC terms plus one growing ring per trigger, each active from its
    /// trigger until the next one (the last one forever).
    pub fn density(&self) -> Result<Density> {
        let world = self.world().map_err(|e| bad("world", e.to_string()))?;
        let mut terms = match &self.density.spec {
            Some(s) => Density::parse(s, &world)
                .map_err(|e| bad("density.spec", e.to_string()))?
                .terms()
                .to_vec(),
            None => Vec::new(),
        };
        if let Some(r) = &self.density.ring {
            let tr = &self.density.triggers;
            for (i, t) in tr.iter().enumerate() {
                let until = tr.get(i + 1).map_or(f64::INFINITY, |n| n.at);
                let ring = Ring {
                    centre: DVec2::from(r.centre),
                    radius: Radius::Growing {
                        r0: r.r0,
                        r1: t.radius,
                        t0: t.at,
                        duration: r.grow,
                    },
                    sigma2: r.sigma2,
                    peak: r.peak,
                    floor: r.floor,
                };
                terms.push(Term::during(Shape::Ring(ring), t.at, until));
            }
        }
        Density::new(terms).map_err(|e| bad("density", e.to_string()))
    }

    /// The start times (s) of the windows reported per trigger: the trigger instants inside
    /// the run, or `[0]` when the density has no triggers.
    pub fn trigger_times(&self) -> Vec<f64> {
        let t: Vec<f64> = self
            .density
            .triggers
            .iter()
            .map(|t| t.at)
            .filter(|&at| at >= 0.0 && at < self.duration)
            .collect();
        if t.is_empty() {
            vec![0.0]
        } else {
            t
        }
    }

    /// True gains `b` of agent `k`.
    pub fn gains_of(&self, k: usize) -> DVec2 {
        let g = self
            .agents
            .agent_gains
            .as_ref()
            .and_then(|g| g.get(k))
            .unwrap_or(&self.agents.gains);
        DVec2::from(*g)
    }
}

/// The key named by a serde "unknown field `k`" message, if any.
fn unknown_key(message: &str) -> Option<String> {
    let rest = message.split("unknown field `").nth(1)?;
    Some(rest.split('`').next()?.to_string())
}
