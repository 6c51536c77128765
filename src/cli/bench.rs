//! `swarmcover bench`: times one integration step (density + labels + integrals + neighbours)
//! for every backend x grid x agent count asked for, and prints a markdown table (or JSON).
//!
//! Each configuration gets one untimed warm-up call (it allocates the buffers), then the
//! median of `--repeats` timed steps, each stepping into the last step's results
//! ([`Engine::integrate_into`], as a simulation loop that keeps its [`crate::CellStats`] does). Between steps every agent moves by a quarter of a cell
//! and back, as in a simulation step, so no step's input repeats the previous one's. A
//! configuration whose warm-up alone exceeds the per-configuration `--budget` is reported as
//! skipped, and so is every larger one (same backend, grid and N both at least as big);
//! when the warm-up fits, the repeats are cut so that the timed steps fit the budget too.
//! `--backend gpu` without an adapter is an error ([`Error::NoAdapter`]); `--backend all`
//! then times the CPU and lists the GPU rows as skipped. On the GPU each row also reports the
//! timed steps' host-device traffic per step (submits, read-backs, bytes; see
//! [`crate::TransferCounts`]), in the JSON. `--batch B` times B independent worlds of each
//! configuration stepped together ([`crate::BatchEngine`], as the Python environments do)
//! and reports world-steps per second.

use crate::error::{Error, Result};
use crate::{Backend, Density, Engine, EngineConfig, Grid, World};
use glam::DVec2;
use rand::{Rng, SeedableRng};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

mod batch;
use batch::measure_batch;

/// The default density: a ring with a floor, as in the paper's first trigger.
pub const DEFAULT_DENSITY: &str = "ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001";

/// Which backends `swarmcover bench` times.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchBackend {
    /// What `--backend auto` picks everywhere else.
    Auto,
    /// The wgpu adapter (hardware or software).
    Gpu,
    /// The exact f64 CPU backend.
    Cpu,
    /// The CPU backend, then the GPU adapter when there is one.
    All,
}

/// Arguments of `swarmcover bench`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    swarmcover bench                                     # grids 256,512,1024; N 5,32,1000; auto\n  \
    swarmcover bench --backend all --grid 1024,2048 --agents 32,1000,100000\n  \
    swarmcover bench --backend cpu --world 0,0,1024,1024 --grid 1024 --positions agents.csv --json")]
pub struct BenchArgs {
    /// Grid sizes, comma-separated: N (an N x N grid) or WxH.
    #[arg(long, default_value = "256,512,1024", allow_hyphen_values = true)]
    pub grid: String,
    /// Agent counts, comma-separated (agents placed uniformly at random, seeded).
    #[arg(
        long,
        default_value = "5,32,1000",
        conflicts_with = "positions",
        allow_hyphen_values = true
    )]
    pub agents: String,
    /// CSV file of agent positions `x,y` (header optional), instead of random ones.
    #[arg(long)]
    pub positions: Option<PathBuf>,
    /// Which backends to time.
    #[arg(long, value_enum, default_value_t = BenchBackend::Auto)]
    pub backend: BenchBackend,
    /// Timed steps per configuration (the median is reported).
    #[arg(long, default_value_t = 5, allow_hyphen_values = true)]
    pub repeats: usize,
    /// Time budget per configuration in seconds (warm-up plus timed steps).
    #[arg(long, default_value_t = 10.0, allow_hyphen_values = true)]
    pub budget: f64,
    /// Density SPEC (see `swarmcover cells --help`).
    #[arg(long, default_value = DEFAULT_DENSITY)]
    pub density: String,
    /// World rectangle in metres: x0,y0,x1,y1.
    #[arg(long, default_value = "0,0,10,10", allow_hyphen_values = true)]
    pub world: String,
    /// Seed of the random agent placement.
    #[arg(long, default_value_t = 1, allow_hyphen_values = true)]
    pub seed: u64,
    /// Skip neighbour-pair extraction (on by default, as in a simulation step).
    #[arg(long)]
    pub no_neighbours: bool,
    /// Flood from scratch every step on the GPU, instead of warm starting from the previous
    /// labels (the agents move a quarter cell between timed steps).
    #[arg(long)]
    pub cold_flood: bool,
    /// Run the GPU's reduction as its own pass instead of fused into the exact labelling
    /// (the same sums; to time the fusion).
    #[arg(long)]
    pub separate_reduction: bool,
    /// Evaluate the density in its own pass on the GPU instead of in the exact labelling's
    /// first pass (the same sums; to time the fusion, with a density that changes between
    /// steps: see `--time-step`).
    #[arg(long)]
    pub separate_density: bool,
    /// Time between steps (s): timed step k integrates the density at t = (k + 1) * DT
    /// (the warm-up at 0), so a time-dependent density (e.g. a growing ring,
    /// `ring:cx=5,cy=5,r0=0.2,r1=4,t0=0,T=100,sigma2=0.05,peak=1,floor=0.001`) changes every
    /// step. 0 (the default) integrates every step at t = 0.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub time_step: f64,
    /// Skip per-agent costs (on by default, as the metrics need them): the GPU then reads
    /// back 20 bytes per agent instead of 24.
    #[arg(long)]
    pub no_costs: bool,
    /// Obstacle SPEC (as `cells --obstacles`): times geodesic labels (both backends).
    #[arg(long)]
    pub obstacles: Option<String>,
    /// Sensing range (m): times r-limited cells (both backends).
    #[arg(long, allow_hyphen_values = true)]
    pub range: Option<f64>,
    /// Time B independent worlds per configuration in one batched call (each with its own
    /// random agents), as the batched Python environments step.
    #[arg(long, allow_hyphen_values = true)]
    pub batch: Option<usize>,
    /// Print JSON instead of the markdown table.
    #[arg(long)]
    pub json: bool,
}

/// One configuration's outcome.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BenchRow {
    /// `cpu` or `gpu`.
    pub backend: String,
    /// Where it ran, e.g. `gpu: llvmpipe (...) (Vulkan, Cpu)`.
    pub backend_name: String,
    /// The adapter's name on the GPU backend.
    pub adapter: Option<String>,
    /// Grid width (cells).
    pub width: u32,
    /// Grid height (cells).
    pub height: u32,
    /// Number of agents.
    pub n: usize,
    /// The warm-up call (ms), first-call allocation included.
    pub warmup_ms: Option<f64>,
    /// Every timed step (ms).
    pub samples_ms: Vec<f64>,
    /// The median of `samples_ms`.
    pub ms_per_step: Option<f64>,
    /// Grid cells per second at the median, in millions.
    pub mcells_per_s: Option<f64>,
    /// Why the configuration was not timed.
    pub skipped: Option<String>,
    /// GPU queue submits per timed step (`None` on the CPU).
    pub submits_per_step: Option<f64>,
    /// GPU staging-buffer read-backs per timed step.
    pub readbacks_per_step: Option<f64>,
    /// Bytes read back from the GPU per timed step.
    pub readback_bytes_per_step: Option<f64>,
    /// The same per agent.
    pub readback_bytes_per_agent: Option<f64>,
    /// GPU passes over the whole grid per timed step (dispatches and clears).
    pub grid_passes_per_step: Option<f64>,
    /// Bytes of per-cell buffers those passes read and wrote per timed step, per cell (a
    /// model count: `swarmcover::gpu::traffic`).
    pub grid_bytes_per_cell: Option<f64>,
    /// Worlds per batched step (`--batch`).
    pub batch: Option<usize>,
    /// Worlds stepped per second at the median (`--batch`).
    pub world_steps_per_s: Option<f64>,
}

fn parse_list<T>(flag: &str, s: &str, one: impl Fn(&str) -> Option<T>) -> Result<Vec<T>> {
    let out: Option<Vec<T>> = s.split(',').map(|p| one(p.trim())).collect();
    match out {
        Some(v) if !v.is_empty() => Ok(v),
        _ => Err(Error::Input(format!(
            "--{flag}: expected a comma-separated list, got `{s}`"
        ))),
    }
}

/// Parses `--grid` (e.g. `256,512x256`).
pub fn parse_grids(s: &str) -> Result<Vec<Grid>> {
    let mut out = Vec::new();
    for p in s.split(',') {
        out.push(super::parse_grid(p.trim()).map_err(|e| match e {
            Error::InvalidGrid(m) => Error::InvalidGrid(format!("--grid: {m}")),
            e => e,
        })?);
    }
    Ok(out)
}

/// Parses `--agents` (e.g. `5,32,1000`); every count must be at least 1.
pub fn parse_agents(s: &str) -> Result<Vec<usize>> {
    let v = parse_list("agents", s, |p| p.parse::<usize>().ok())?;
    if v.contains(&0) {
        return Err(Error::Input(format!(
            "--agents: every count must be at least 1, got `{s}`"
        )));
    }
    Ok(v)
}

/// `n` positions uniform over `world`, reproducible from `seed`.
pub fn random_positions(n: usize, world: &World, seed: u64) -> Vec<DVec2> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ (n as u64).rotate_left(32));
    (0..n)
        .map(|_| {
            DVec2::new(
                world.x0 + world.width() * rng.random::<f64>(),
                world.y0 + world.height() * rng.random::<f64>(),
            )
        })
        .collect()
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let m = s.len() / 2;
    if s.len() % 2 == 1 {
        s[m]
    } else {
        0.5 * (s[m - 1] + s[m])
    }
}

struct Plan {
    world: World,
    obstacles: Option<crate::obstacles::Obstacles>,
    density: Density,
    grids: Vec<Grid>,
    sets: Vec<Vec<DVec2>>,
    backends: Vec<(&'static str, Backend)>,
}

fn plan(args: &BenchArgs) -> Result<Plan> {
    let world = super::parse_world(&args.world)?;
    let grids = parse_grids(&args.grid)?;
    let density = Density::parse(&args.density, &world)?;
    if args.repeats == 0 {
        return Err(Error::Input("--repeats must be at least 1".into()));
    }
    if !(args.budget.is_finite() && args.budget > 0.0) {
        return Err(Error::Input(format!(
            "--budget must be a positive number of seconds, got {}",
            args.budget
        )));
    }
    if !(args.time_step.is_finite() && args.time_step >= 0.0) {
        return Err(Error::Input(format!(
            "--time-step must be a finite number of seconds >= 0, got {}",
            args.time_step
        )));
    }
    let sets = match &args.positions {
        Some(path) => {
            let file = std::fs::File::open(path).map_err(|e| Error::Io {
                path: path.display().to_string(),
                source: e,
            })?;
            vec![super::cells::read_positions(
                std::io::BufReader::new(file),
                &path.display().to_string(),
            )?]
        }
        None => parse_agents(&args.agents)?
            .into_iter()
            .map(|n| random_positions(n, &world, args.seed))
            .collect(),
    };
    let backends = match args.backend {
        BenchBackend::Auto => vec![("auto", Backend::Auto)],
        BenchBackend::Gpu => vec![("gpu", Backend::Gpu)],
        BenchBackend::Cpu => vec![("cpu", Backend::Cpu)],
        BenchBackend::All => vec![("cpu", Backend::Cpu), ("gpu", Backend::Gpu)],
    };
    let obstacles = match &args.obstacles {
        Some(spec) => Some(crate::obstacles::Obstacles::parse(spec, &world)?),
        None => None,
    };
    Ok(Plan {
        world,
        obstacles,
        density,
        grids,
        sets,
        backends,
    })
}

fn skipped(backend: &str, name: &str, grid: Grid, n: usize, why: String) -> BenchRow {
    BenchRow {
        backend: backend.to_string(),
        backend_name: name.to_string(),
        adapter: None,
        width: grid.width,
        height: grid.height,
        n,
        warmup_ms: None,
        samples_ms: Vec::new(),
        ms_per_step: None,
        mcells_per_s: None,
        skipped: Some(why),
        submits_per_step: None,
        readbacks_per_step: None,
        readback_bytes_per_step: None,
        readback_bytes_per_agent: None,
        grid_passes_per_step: None,
        grid_bytes_per_cell: None,
        batch: None,
        world_steps_per_s: None,
    }
}

/// Times every configuration of `args`; a progress line per configuration goes to `progress`.
pub fn measure(args: &BenchArgs, progress: &mut dyn Write) -> Result<Vec<BenchRow>> {
    let p = plan(args)?;
    if let Some(b) = args.batch {
        return measure_batch(args, &p, b, progress);
    }
    let mut rows = Vec::new();
    for &(label, backend) in &p.backends {
        // (width, height, n) of configurations that blew the budget on this backend.
        let mut over: Vec<(u32, u32, usize)> = Vec::new();
        for &grid in &p.grids {
            let config = engine_config(args, &p, grid, backend);
            let mut engine = match Engine::new(config) {
                Ok(e) => Some(e),
                // Asked for the GPU alone, no adapter means nothing to time: an error, not an
                // empty table (`--backend all` times the CPU and notes the missing GPU).
                Err(e @ Error::NoAdapter { .. }) if args.backend == BenchBackend::Gpu => {
                    return Err(e)
                }
                Err(e @ (Error::LimitExceeded { .. } | Error::NoAdapter { .. })) => {
                    for set in &p.sets {
                        rows.push(skipped(label, label, grid, set.len(), e.to_string()));
                    }
                    let _ = writeln!(progress, "bench: {label} {grid:?}: skipped: {e}");
                    None
                }
                Err(e) => return Err(e),
            };
            let Some(engine) = engine.as_mut() else {
                continue;
            };
            let name = engine.backend_name();
            let kind = if engine.adapter().is_some() {
                "gpu"
            } else {
                "cpu"
            };
            let adapter = engine.adapter().map(|a| a.name.clone());
            let shift = DVec2::new(0.25 * p.world.width() / grid.width as f64, 0.0);
            for set in &p.sets {
                let n = set.len();
                let grid_s = format!("{}x{}", grid.width, grid.height);
                if let Some(&(w, h, m)) = over
                    .iter()
                    .find(|&&(w, h, m)| grid.width >= w && grid.height >= h && n >= m)
                {
                    let why = format!(
                        "not run: {w}x{h} with N = {m} already exceeded the {} s budget",
                        args.budget
                    );
                    let _ = writeln!(progress, "bench: {name} {grid_s} N={n}: {why}");
                    rows.push(skipped(kind, &name, grid, n, why));
                    continue;
                }
                let moved: Vec<DVec2> = set.iter().map(|&q| q + shift).collect();
                let start = Instant::now();
                let mut stats = crate::CellStats::default();
                let first = engine.integrate_into(&p.density, 0.0, set, &mut stats);
                let warm = start.elapsed().as_secs_f64();
                if let Err(e) = first {
                    match e {
                        Error::LimitExceeded { .. } => {
                            let _ = writeln!(progress, "bench: {name} {grid_s} N={n}: {e}");
                            rows.push(skipped(kind, &name, grid, n, e.to_string()));
                            continue;
                        }
                        e => return Err(e),
                    }
                }
                let mut row = skipped(kind, &name, grid, n, String::new());
                row.adapter = adapter.clone();
                row.warmup_ms = Some(warm * 1e3);
                if warm > args.budget {
                    over.push((grid.width, grid.height, n));
                    let why = format!(
                        "warm-up step took {warm:.1} s, over the {} s budget",
                        args.budget
                    );
                    let _ = writeln!(progress, "bench: {name} {grid_s} N={n}: {why}");
                    row.skipped = Some(why);
                    rows.push(row);
                    continue;
                }
                let repeats = args
                    .repeats
                    .min(((args.budget - warm) / warm.max(1e-9)).floor().max(1.0) as usize);
                let before = engine.transfers();
                for k in 0..repeats {
                    let input = if k % 2 == 0 { &moved } else { set };
                    let t = (k + 1) as f64 * args.time_step;
                    let start = Instant::now();
                    engine.integrate_into(&p.density, t, input, &mut stats)?;
                    row.samples_ms.push(start.elapsed().as_secs_f64() * 1e3);
                    std::hint::black_box(&stats);
                }
                if let (Some(a), Some(b)) = (before, engine.transfers()) {
                    set_transfers(&mut row, b.since(&a), repeats, n, grid.cells() as u64);
                }
                let ms = median(&row.samples_ms);
                row.ms_per_step = Some(ms);
                row.mcells_per_s = Some(grid.cells() as f64 / (ms * 1e-3) / 1e6);
                row.skipped = None;
                let _ = writeln!(
                    progress,
                    "bench: {name} {grid_s} N={n}: {ms:.3} ms/step (median of {repeats})"
                );
                rows.push(row);
            }
        }
    }
    Ok(rows)
}

/// The engine configuration the flags ask for.
fn engine_config(args: &BenchArgs, p: &Plan, grid: Grid, backend: Backend) -> EngineConfig {
    EngineConfig::new(p.world, grid)
        .backend(backend)
        .neighbours(!args.no_neighbours)
        .warm_start(!args.cold_flood)
        .fused_reduction(!args.separate_reduction)
        .fused_density(!args.separate_density)
        .costs(!args.no_costs)
        .obstacles(p.obstacles.clone())
        .range(args.range)
}

/// Per-step traffic of `repeats` timed steps of `agents` agents in all over `cells` cells in
/// all (a batch's worlds' together).
fn set_transfers(
    row: &mut BenchRow,
    t: crate::TransferCounts,
    repeats: usize,
    agents: usize,
    cells: u64,
) {
    let per = |v: u64| Some(v as f64 / repeats as f64);
    row.submits_per_step = per(t.submits);
    row.readbacks_per_step = per(t.readbacks);
    row.readback_bytes_per_step = per(t.readback_bytes);
    row.readback_bytes_per_agent = per(t.readback_bytes).map(|b| b / agents as f64);
    row.grid_passes_per_step = per(t.grid_passes);
    row.grid_bytes_per_cell = per(t.grid_bytes).map(|b| b / cells as f64);
}

/// The markdown table of `rows`, skipped configurations listed under it.
pub fn table(rows: &[BenchRow]) -> String {
    let mut out = String::from(
        "| backend | grid | N | ms/step | Mcells/s | steps |\n|---|---|---|---:|---:|---:|\n",
    );
    let mut notes = Vec::new();
    for r in rows {
        let (ms, rate) = match (r.ms_per_step, r.mcells_per_s) {
            (Some(ms), Some(rate)) => (format!("{ms:.3}"), format!("{rate:.1}")),
            _ => {
                notes.push(format!(
                    "- {} {}x{} N = {}: {}",
                    r.backend_name,
                    r.width,
                    r.height,
                    r.n,
                    r.skipped.as_deref().unwrap_or("skipped")
                ));
                ("skipped".to_string(), "-".to_string())
            }
        };
        let n = match r.batch {
            Some(b) => format!("{} x {b} worlds", r.n),
            None => r.n.to_string(),
        };
        out.push_str(&format!(
            "| {} | {}x{} | {n} | {ms} | {rate} | {} |\n",
            r.backend_name,
            r.width,
            r.height,
            r.samples_ms.len()
        ));
    }
    if !notes.is_empty() {
        out.push_str("\nSkipped:\n");
        for n in notes {
            out.push_str(&n);
            out.push('\n');
        }
    }
    out
}

/// Runs the command: progress on stderr, the table (or JSON) on `out`.
pub fn run(args: &BenchArgs, out: &mut dyn Write) -> Result<()> {
    let rows = measure(args, &mut std::io::stderr())?;
    let text = if args.json {
        let v = serde_json::json!({
            "world": args.world,
            "density": args.density,
            "repeats": args.repeats,
            "budget_s": args.budget,
            "neighbours": !args.no_neighbours,
            "costs": !args.no_costs,
            "batch": args.batch,
            "results": rows,
        });
        serde_json::to_string_pretty(&v).expect("bench rows serialise") + "\n"
    } else {
        format!(
            "swarmcover bench: one integration step (density + labels + integrals{}), \
             median of up to {} steps after one warm-up; world {}; density {}\n\n{}",
            if args.no_neighbours {
                ""
            } else {
                " + neighbours"
            },
            args.repeats,
            args.world,
            args.density,
            table(&rows)
        )
    };
    out.write_all(text.as_bytes()).map_err(|e| Error::Io {
        path: "stdout".into(),
        source: e,
    })
}
