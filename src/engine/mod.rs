//! The engine: one call per simulation step runs density -> labels -> integrals -> neighbours.
//!
//! On the GPU every buffer stays on the device between calls and is reallocated only when the
//! grid or the agent count grows; a step is one submit and one small read-back (per-agent
//! results, and the label grid only when asked for). On the CPU small swarms are labelled by
//! row sweeps and integrated from row prefix sums ([`crate::labels::sweep`],
//! [`crate::integrals::rows`]), large ones cell by cell. On both, the density grid is
//! re-evaluated only when the resolved density parameters change (a static density is
//! evaluated once).
//!
//! After a step the engine offers what it computed to the frame renderer, so frames cost no
//! extra copies: on the GPU the Psi and label buffers themselves ([`Engine::device_grids`],
//! drawn on the same device, [`Engine::gpu_context`]), on the CPU the Psi grid the step read
//! ([`Engine::step_psi`]).

use crate::density::Density;
use crate::error::{Error, Result};
use crate::gpu::{AdapterSummary, GpuContext, GridBuffers};
use crate::integrals::{AgentCell, CellStats};
use crate::labels::{self, LabelMethod};
use crate::obstacles::Obstacles;
use crate::world::{Frame, Grid, World};
use cpu::CpuBackend;
use gpu::GpuBackend;
use plan::StepPlan;
pub use plan::TransferCounts;

mod batch;
mod cpu;
mod geo;
mod gpu;
mod plan;

pub use batch::{BatchEngine, WorldStep};
pub use cpu::SWEEP_AGENTS_PER_COLUMN;
use glam::DVec2;

/// Where the numerics run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// A hardware GPU, else the CPU backend (faster than software adapters on every size
    /// measured, see BENCHMARKS.md); with `WGPU_BACKEND` or `WGPU_ADAPTER_NAME` set, the best
    /// adapter they allow, software included.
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
    /// Whether the GPU's jump flood may start from the previous step's labels when the
    /// agents moved at most a cell (a few short passes instead of log2(grid side) + 1; see
    /// [`crate::labels::gpu`]). A warm-started step's labels then depend on the previous
    /// call's as well as on this one's input: the same sequence of calls gives the same
    /// results, but one call in isolation may differ from a cold flood within the JFA bound.
    /// Off, every step floods from scratch.
    pub warm_start: bool,
    /// Whether the GPU's exact labelling takes the reduction into its first pass, so the
    /// grid's labels and Psi are read once (see [`crate::labels::gpu_certify::Fusion`]). The
    /// sums are the same bits either way; off, the separate reduction pass runs (for timing
    /// the fusion).
    pub fused_reduction: bool,
    /// Whether, with the reduction fused in, the exact labelling's first pass also evaluates
    /// the density on a step whose density the Psi grid does not hold yet (a moving one, or a
    /// static one's first step), writing the grid itself instead of after a density pass of
    /// its own: one pass over the grid fewer and Psi not read back in (see
    /// [`crate::labels::gpu_certify::Fusion::evaluate`]). Same WGSL, so the same bits either
    /// way; off, the density pass runs (for timing the fusion).
    pub fused_density: bool,
    /// Whether per-agent costs `J_k` (and their total) are computed. Off, every cost is 0
    /// on both backends and the GPU reads back 20 bytes per agent instead of 24: for
    /// callers that use only masses and centroids.
    pub costs: bool,
    /// Obstacles: cells are then labelled by the geodesic rule
    /// ([`crate::labels::geodesic`] on the CPU, [`crate::labels::geodesic_gpu`]'s Jacobi
    /// relaxation with `Backend::Gpu`; `Backend::Auto` picks the CPU for them).
    pub obstacles: Option<Obstacles>,
    /// Sensing range (m): cells farther than it (geodesically, with obstacles) from their
    /// nearest agent belong to nobody and count as [`CellStats::uncovered_mass`]. Backends as
    /// for `obstacles`.
    pub range: Option<f64>,
}

impl EngineConfig {
    /// Defaults: `Backend::Auto`, `LabelMethod::Auto`, neighbours on, labels not read back,
    /// warm-started floods.
    pub fn new(world: World, grid: Grid) -> EngineConfig {
        EngineConfig {
            world,
            grid,
            backend: Backend::Auto,
            labels: LabelMethod::Auto,
            neighbours: true,
            read_labels: false,
            warm_start: true,
            fused_reduction: true,
            fused_density: true,
            costs: true,
            obstacles: None,
            range: None,
        }
    }

    /// Sets whether per-agent costs are computed.
    pub fn costs(mut self, on: bool) -> EngineConfig {
        self.costs = on;
        self
    }

    /// Sets the obstacles (none when empty).
    pub fn obstacles(mut self, obstacles: Option<Obstacles>) -> EngineConfig {
        self.obstacles = obstacles.filter(|o| !o.is_empty());
        self
    }

    /// Sets the sensing range (m), or none for unlimited.
    pub fn range(mut self, range: Option<f64>) -> EngineConfig {
        self.range = range;
        self
    }

    /// The geodesic or range-limited step, when the configuration asks for one.
    fn geo_step(&self, frame: &Frame) -> Result<Option<geo::GeoStep>> {
        if let Some(r) = self.range {
            if !(r.is_finite() && r > 0.0) {
                return Err(Error::Input(format!(
                    "range must be a positive, finite distance in metres, got {r}"
                )));
            }
        }
        if self.obstacles.is_none() && self.range.is_none() {
            return Ok(None);
        }
        let mask = match &self.obstacles {
            Some(o) => Some(o.rasterise(frame)?),
            None => None,
        };
        Ok(Some(geo::GeoStep::new(frame, mask, self.range)))
    }

    /// Sets whether the GPU's exact labelling takes the reduction in.
    pub fn fused_reduction(mut self, on: bool) -> EngineConfig {
        self.fused_reduction = on;
        self
    }

    /// Sets whether the GPU's exact labelling evaluates the density itself where it can.
    pub fn fused_density(mut self, on: bool) -> EngineConfig {
        self.fused_density = on;
        self
    }

    /// Sets whether the GPU flood may warm start from the previous labels.
    pub fn warm_start(mut self, on: bool) -> EngineConfig {
        self.warm_start = on;
        self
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

    /// The host bytes an engine of this configuration plans to hold, which
    /// [`Engine::new`] checks against the available memory ([`crate::memory`]): the
    /// backend's grid buffers, plus the geodesic step's state with obstacles.
    pub fn host_bytes(&self) -> u64 {
        let cells = self.grid.cells();
        let geodesic = match self.obstacles {
            Some(_) => crate::memory::geodesic_bytes(cells),
            None => 0,
        };
        crate::memory::engine_bytes(cells, self.backend != Backend::Gpu).saturating_add(geodesic)
    }

    /// What a step asks of the backend.
    fn plan(&self) -> StepPlan {
        StepPlan {
            labels: self.labels,
            neighbours: self.neighbours,
            read_labels: self.read_labels,
            warm_start: self.warm_start,
            fused_reduction: self.fused_reduction,
            fused_density: self.fused_density,
            costs: self.costs,
        }
    }
}

enum Active {
    Cpu(CpuBackend),
    Gpu(Box<GpuBackend>),
}

/// Computes [`CellStats`] for a density and a set of agent positions, step after step.
pub struct Engine {
    config: EngineConfig,
    frame: Frame,
    active: Active,
    /// Whether the GPU's Psi and label buffers hold the last integrated step.
    grids_current: bool,
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine")
            .field("backend", &self.backend_name())
            .field("frame", &self.frame)
            .finish_non_exhaustive()
    }
}

impl Engine {
    /// Opens the backend. `Backend::Auto` falls back to the CPU when no adapter exists;
    /// `Backend::Gpu` errors then, saying how to get one.
    pub fn new(config: EngineConfig) -> Result<Engine> {
        Engine::open(config, None)
    }

    /// Opens a `Backend::Gpu` engine on an opened device (for tests of what a device with
    /// other limits does, [`GpuContext::with_default_limits`]).
    #[doc(hidden)]
    pub fn new_on_device(config: EngineConfig, device: GpuContext) -> Result<Engine> {
        if config.backend != Backend::Gpu {
            return Err(Error::Input(
                "an engine on a given device needs Backend::Gpu".into(),
            ));
        }
        Engine::open(config, Some(device))
    }

    /// Opens the backend, on `device` when given.
    fn open(config: EngineConfig, device: Option<GpuContext>) -> Result<Engine> {
        let frame = Frame::new(config.world, config.grid)?;
        let gpu = || device.clone().map_or_else(GpuContext::new, Ok);
        // The CPU backend's grid buffers are the larger: checked for every backend, as Auto
        // may fall back to it.
        let cpu = config.backend != Backend::Gpu;
        crate::memory::check(
            &format!(
                "a {}x{} grid{} on the {} backend",
                config.grid.width,
                config.grid.height,
                if config.obstacles.is_some() {
                    " with obstacles"
                } else {
                    ""
                },
                if cpu { "CPU" } else { "GPU" }
            ),
            config.host_bytes(),
        )?;
        let geo = config.geo_step(&frame)?;
        let active = match config.backend {
            Backend::Gpu if geo.is_some() => {
                let step = geo.expect("a geodesic step");
                Active::Gpu(Box::new(GpuBackend::with_geo(gpu()?, frame, step)?))
            }
            _ if geo.is_some() => Active::Cpu(CpuBackend::with_geo(&frame, geo)?),
            Backend::Cpu => Active::Cpu(CpuBackend::new(&frame)?),
            Backend::Gpu => Active::Gpu(Box::new(GpuBackend::new(gpu()?, frame)?)),
            Backend::Auto => {
                // A software adapter only when the environment asks for one: on a CPU-only
                // machine the CPU backend measured faster than lavapipe and llvmpipe.
                let hardware_only = !crate::gpu::adapter_chosen_by_env();
                match GpuContext::open(hardware_only) {
                    Ok(ctx) => Active::Gpu(Box::new(GpuBackend::new(ctx, frame)?)),
                    Err(Error::NoAdapter { .. }) => Active::Cpu(CpuBackend::new(&frame)?),
                    Err(e) => return Err(e),
                }
            }
        };
        Ok(Engine {
            config,
            frame,
            active,
            grids_current: false,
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

    /// The blocked-cell mask of the configured obstacles, or `None` without obstacles.
    pub fn mask(&self) -> Option<&crate::obstacles::Mask> {
        match &self.active {
            Active::Cpu(c) => c.geo.as_ref().and_then(|g| g.mask.as_ref()),
            Active::Gpu(p) => p.mask(),
        }
    }

    /// The GPU adapter in use, or `None` on the CPU backend.
    pub fn adapter(&self) -> Option<&AdapterSummary> {
        match &self.active {
            Active::Cpu(_) => None,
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

    /// The GPU backend's device and queue, or `None` on the CPU backend. A clone shares them:
    /// the frame renderer draws on the engine's device this way.
    pub fn gpu_context(&self) -> Option<&GpuContext> {
        match &self.active {
            Active::Cpu(_) => None,
            Active::Gpu(p) => Some(p.context()),
        }
    }

    /// The Psi grid (f32) and the label grid the last [`Engine::integrate`] left on the GPU
    /// device, to draw a frame there without reading them back. `None` on the CPU backend,
    /// before the first step, after a failed one, or after [`Engine::sample_density`]
    /// overwrote the Psi grid. The next `integrate` overwrites both.
    pub fn device_grids(&self) -> Option<GridBuffers<'_>> {
        match &self.active {
            Active::Gpu(p) if self.grids_current => Some(p.grids()),
            _ => None,
        }
    }

    /// The Psi grid (f64, row-major) the last step read on the CPU backend: the cached
    /// sampling of a static density (or of any density when cells are labelled one by one).
    /// `None` on the GPU backend, before a step, or when the step sampled a moving density
    /// row by row on the fly (a frame then samples it itself, once).
    pub fn step_psi(&self) -> Option<&[f64]> {
        match &self.active {
            Active::Cpu(c) => c.step_psi(),
            Active::Gpu(_) => None,
        }
    }

    /// Label-grid bytes read back from the GPU so far (0 on the CPU backend). For tests
    /// that frames drawn on the engine's device need no read-back.
    #[doc(hidden)]
    pub fn label_bytes_read(&self) -> u64 {
        match &self.active {
            Active::Gpu(p) => p.label_bytes_read(),
            Active::Cpu(_) => 0,
        }
    }

    /// Queue submits, read-backs and bytes read back by the GPU backend since it was
    /// opened (`None` on the CPU backend).
    pub fn transfers(&self) -> Option<TransferCounts> {
        match &self.active {
            Active::Gpu(p) => Some(p.transfers()),
            Active::Cpu(_) => None,
        }
    }

    /// The same counts for the last [`Engine::integrate`] call alone: one submit and one
    /// read-back, unless the neighbour pairs outgrew their buffer (`None` on the CPU).
    pub fn last_step_transfers(&self) -> Option<TransferCounts> {
        match &self.active {
            Active::Gpu(p) => Some(p.last_step_transfers()),
            Active::Cpu(_) => None,
        }
    }

    /// Times the CPU backend sampled the density on the whole grid (`None` on the GPU). For
    /// tests that a static density is sampled once per run, frames included.
    #[doc(hidden)]
    pub fn density_grid_samples(&self) -> Option<u64> {
        match &self.active {
            Active::Cpu(c) => Some(c.grid_samples()),
            Active::Gpu(_) => None,
        }
    }

    /// Destroys the GPU device as a driver reset or a removed card would; later calls must
    /// fail with [`Error::Gpu`]. For tests of that path; does nothing on the CPU backend.
    #[doc(hidden)]
    pub fn simulate_device_loss(&mut self) {
        if let Active::Gpu(p) = &self.active {
            p.lose_device();
        }
    }

    /// GPU label passes of the last step (exact: 1; flood: bins, init and flood passes);
    /// `None` on the CPU backend. For tests and benchmarks of the warm start.
    #[doc(hidden)]
    pub fn label_passes(&self) -> Option<usize> {
        match &self.active {
            Active::Gpu(p) => Some(p.label_passes()),
            Active::Cpu(_) => None,
        }
    }

    /// Cells of the last GPU step that the exact labelling could not decide in f32 alone
    /// (queued for its exact pass) and that ran out of iteration budget (labelled by its
    /// brute-force fallback); `None` on the CPU backend. For tests and benchmarks.
    #[doc(hidden)]
    pub fn label_queues(&self) -> Option<[u32; 2]> {
        match &self.active {
            Active::Gpu(p) => Some(p.label_queues()),
            Active::Cpu(_) => None,
        }
    }

    /// Iterations of the last GPU step's geodesic relaxation (`None` on the CPU backend or
    /// without obstacles and range). For tests and benchmarks.
    #[doc(hidden)]
    pub fn geodesic_iterations(&self) -> Option<u32> {
        match &self.active {
            Active::Gpu(p) => p.geodesic_iterations(),
            Active::Cpu(_) => None,
        }
    }

    /// Sets the GPU exact labelling's per-cell iteration budget (tests use a tiny one to
    /// exercise the fallback); does nothing on the CPU backend.
    #[doc(hidden)]
    pub fn set_certify_budget(&mut self, budget: u32) {
        if let Active::Gpu(p) = &mut self.active {
            p.set_certify_budget(budget);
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
            Active::Cpu(_) => Ok(resolved
                .sample_grid(&self.frame)
                .into_iter()
                .map(|v| v as f32)
                .collect()),
            Active::Gpu(p) => {
                self.grids_current = false;
                p.sample_density(&resolved)
            }
        }
    }

    /// Mass, centroid, cost and cell count of every agent's Voronoi cell for `density` at time
    /// `t` (s), plus neighbour pairs and totals. `positions` are in metres and may lie
    /// outside the world, up to [`crate::world::MAX_AGENT_REACH`] times its larger side.
    ///
    /// Refused before any work, with the error named: no agents or a non-finite position
    /// ([`Error::NoAgents`], [`Error::NonFiniteAgent`]), an agent too far outside the world
    /// ([`Error::AgentTooFar`]), a non-finite `t`, and a density whose masses or costs could
    /// exceed the largest f64 ([`crate::integrals::check_magnitudes`]). Every number
    /// returned is finite.
    pub fn integrate(
        &mut self,
        density: &Density,
        t: f64,
        positions: &[DVec2],
    ) -> Result<CellStats> {
        let resolved = checked_step(&self.frame, density, t, positions)?;
        self.step(&resolved, positions, &mut Vec::new())
    }

    /// [`Engine::integrate`] into `stats`, reusing the memory of its per-agent results: a
    /// caller stepping the same swarm again hands back the last step's [`CellStats`] (or
    /// starts from [`CellStats::default`]), and the CPU backend's spread step writes the new
    /// results over the old ones instead of page-faulting a fresh vector (40 MB at a million
    /// agents). Memory kept this way is backed by huge pages where the system offers them
    /// (as the engine's own per-agent buffers are, `src/huge_pages.rs`). `stats` is replaced
    /// whole on success and left as it was on an error (the same refusals as
    /// [`Engine::integrate`]); the results are those [`Engine::integrate`] returns, bit for
    /// bit.
    pub fn integrate_into(
        &mut self,
        density: &Density,
        t: f64,
        positions: &[DVec2],
        stats: &mut CellStats,
    ) -> Result<()> {
        let resolved = checked_step(&self.frame, density, t, positions)?;
        if matches!(self.active, Active::Cpu(_)) {
            // Only the CPU backend writes into the kept memory; the GPU's results replace it.
            crate::huge_pages::reserve(&mut stats.agents, positions.len());
        }
        *stats = self.step(&resolved, positions, &mut stats.agents)?;
        Ok(())
    }

    /// One step of checked input; the CPU backend takes `spare`'s memory for the per-agent
    /// results (the GPU backend, which can fail, leaves it).
    fn step(
        &mut self,
        resolved: &crate::density::ResolvedDensity<'_>,
        positions: &[DVec2],
        spare: &mut Vec<AgentCell>,
    ) -> Result<CellStats> {
        match &mut self.active {
            Active::Cpu(state) => Ok(state.integrate_reusing(
                &self.frame,
                &self.config.plan(),
                resolved,
                positions,
                std::mem::take(spare),
            )),
            Active::Gpu(p) => {
                self.grids_current = false;
                let stats = p.integrate(&self.config.plan(), resolved, positions)?;
                self.grids_current = true;
                Ok(stats)
            }
        }
    }
}

/// The checks [`Engine::integrate`] makes before any work, and the density resolved at `t`.
fn checked_step<'d>(
    frame: &Frame,
    density: &'d Density,
    t: f64,
    positions: &[DVec2],
) -> Result<crate::density::ResolvedDensity<'d>> {
    if !t.is_finite() {
        return Err(Error::NonFiniteTime(t));
    }
    // The agents' checks and their reach for the magnitudes' in one pass.
    let far = crate::world::validate_agents_with_max(&frame.world, positions, |p| {
        crate::integrals::far_squared(&frame.world, p)
    })?;
    if positions.len() >= labels::NO_LABEL as usize {
        return Err(Error::Input(format!(
            "too many agents: {}",
            positions.len()
        )));
    }
    let resolved = density.at(t);
    crate::integrals::check_bounds(frame, resolved.bound(), far)?;
    Ok(resolved)
}
