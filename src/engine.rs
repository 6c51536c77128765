//! The engine: one call per simulation step runs density -> labels -> integrals -> neighbours.
//!
//! On the GPU every buffer stays on the device between calls and is reallocated only when the
//! grid or the agent count grows; a step is one submit and one small read-back (per-agent
//! results, and the label grid only when asked for). The density grid is re-evaluated only
//! when the resolved density parameters change (a static density is evaluated once).

use crate::density::Density;
use crate::error::{Error, Result};
use crate::gpu::{AdapterSummary, GpuContext};
use crate::integrals::{self, CellStats};
use crate::labels::{self, LabelMethod};
use crate::pipeline::GpuPipeline;
use crate::world::{validate_positions, Frame, Grid, World};
use glam::DVec2;

/// Where the numerics run.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// A hardware GPU, else lavapipe (software Vulkan), else GL/llvmpipe, else the CPU.
    #[default]
    Auto,
    /// A wgpu adapter (hardware or software); an error if there is none.
    Gpu,
    /// The exact f64 CPU reference (multi-threaded).
    Cpu,
}

/// What [`Engine::new`] needs.
#[derive(Clone, Debug)]
pub struct EngineConfig {
    /// The world rectangle (m).
    pub world: World,
    /// The grid over it.
    pub grid: Grid,
    /// Where to run.
    pub backend: Backend,
    /// How to label cells on the GPU (the CPU backend always labels exactly).
    pub labels: LabelMethod,
    /// Whether to extract neighbour pairs (needed by consensus; off saves a pass).
    pub neighbours: bool,
    /// Whether to read the label grid back every step (for rendering).
    pub read_labels: bool,
}

impl EngineConfig {
    /// Defaults: `Backend::Auto`, `LabelMethod::Auto`, neighbours on, labels not read back.
    pub fn new(world: World, grid: Grid) -> EngineConfig {
        EngineConfig {
            world,
            grid,
            backend: Backend::Auto,
            labels: LabelMethod::Auto,
            neighbours: true,
            read_labels: false,
        }
    }

    /// Sets the backend.
    pub fn backend(mut self, backend: Backend) -> EngineConfig {
        self.backend = backend;
        self
    }

    /// Sets the labelling method.
    pub fn labels(mut self, labels: LabelMethod) -> EngineConfig {
        self.labels = labels;
        self
    }

    /// Sets whether neighbour pairs are extracted.
    pub fn neighbours(mut self, on: bool) -> EngineConfig {
        self.neighbours = on;
        self
    }

    /// Sets whether the label grid is read back every step.
    pub fn read_labels(mut self, on: bool) -> EngineConfig {
        self.read_labels = on;
        self
    }
}

enum Active {
    Cpu,
    Gpu(Box<GpuPipeline>),
}

/// Computes [`CellStats`] for a density and a set of agent positions, step after step.
pub struct Engine {
    config: EngineConfig,
    frame: Frame,
    active: Active,
}

impl Engine {
    /// Opens the backend. `Backend::Auto` falls back to the CPU when no adapter exists;
    /// `Backend::Gpu` errors then, saying how to get one.
    pub fn new(config: EngineConfig) -> Result<Engine> {
        let frame = Frame::new(config.world, config.grid)?;
        let active = match config.backend {
            Backend::Cpu => Active::Cpu,
            Backend::Gpu => Active::Gpu(Box::new(GpuPipeline::new(GpuContext::new()?, frame)?)),
            Backend::Auto => match GpuContext::new() {
                Ok(ctx) => Active::Gpu(Box::new(GpuPipeline::new(ctx, frame)?)),
                Err(Error::NoAdapter { .. }) => Active::Cpu,
                Err(e) => return Err(e),
            },
        };
        Ok(Engine {
            config,
            frame,
            active,
        })
    }

    /// The world and grid.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// The configuration the engine was built with.
    pub fn config(&self) -> &EngineConfig {
        &self.config
    }

    /// The GPU adapter in use, or `None` on the CPU backend.
    pub fn adapter(&self) -> Option<&AdapterSummary> {
        match &self.active {
            Active::Cpu => None,
            Active::Gpu(p) => Some(p.adapter()),
        }
    }

    /// A one-line description of where the engine runs, e.g. `gpu: llvmpipe (Vulkan, Cpu)`.
    pub fn backend_name(&self) -> String {
        match self.adapter() {
            None => "cpu (f64 reference, rayon)".to_string(),
            Some(a) => format!("gpu: {a}"),
        }
    }

    /// Sets whether the label grid is read back from now on.
    pub fn set_read_labels(&mut self, on: bool) {
        self.config.read_labels = on;
    }

    /// Psi at every cell centre at time `t` (s), row-major, as the active backend evaluates
    /// it (f32 on the GPU; the CPU's f64 values rounded to f32). For rendering and tests.
    pub fn sample_density(&mut self, density: &Density, t: f64) -> Result<Vec<f32>> {
        if !t.is_finite() {
            return Err(Error::NonFiniteTime(t));
        }
        let resolved = density.at(t);
        match &mut self.active {
            Active::Cpu => Ok(resolved
                .sample_grid(&self.frame)
                .into_iter()
                .map(|v| v as f32)
                .collect()),
            Active::Gpu(p) => p.sample_density(&resolved),
        }
    }

    /// Mass, centroid, cost and cell count of every agent's Voronoi cell for `density` at time
    /// `t` (s), plus neighbour pairs and totals. `positions` are in metres and may lie
    /// outside the world.
    pub fn integrate(
        &mut self,
        density: &Density,
        t: f64,
        positions: &[DVec2],
    ) -> Result<CellStats> {
        if !t.is_finite() {
            return Err(Error::NonFiniteTime(t));
        }
        validate_positions(positions)?;
        if positions.len() >= labels::NO_LABEL as usize {
            return Err(Error::Input(format!(
                "too many agents: {}",
                positions.len()
            )));
        }
        let resolved = density.at(t);
        match &mut self.active {
            Active::Cpu => Ok(cpu_integrate(
                &self.frame,
                &self.config,
                &resolved,
                positions,
            )),
            Active::Gpu(p) => p.integrate(&self.config, &resolved, positions),
        }
    }
}

fn cpu_integrate(
    frame: &Frame,
    config: &EngineConfig,
    density: &crate::density::ResolvedDensity<'_>,
    positions: &[DVec2],
) -> CellStats {
    let psi = density.sample_grid(frame);
    let labels = labels::cpu::exact_labels(frame, positions);
    let agents = integrals::cpu::integrate(frame, &psi, &labels, positions, density.bound());
    let neighbours = if config.neighbours {
        crate::neighbours::pairs(&labels, frame.grid.width as usize)
    } else {
        Vec::new()
    };
    integrals::finish(agents, neighbours, config.read_labels.then_some(labels))
}
