//! Shared helpers for the integration tests: seeded random inputs and engines.
#![allow(dead_code)]

pub mod harness;
pub mod maps;
pub mod twin;

use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarmcover::{Backend, Engine, EngineConfig, Frame, Grid, LabelMethod, World};

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// `n` uniform random positions inside `world`.
pub fn random_positions(rng: &mut ChaCha8Rng, world: &World, n: usize) -> Vec<DVec2> {
    (0..n)
        .map(|_| {
            DVec2::new(
                rng.random_range(world.x0..world.x1),
                rng.random_range(world.y0..world.y1),
            )
        })
        .collect()
}

/// A GPU engine, or `None` where no adapter exists: the calling test then reports itself as
/// ignored ([`harness::skip_no_adapter`]; its file must use the harness), and under
/// `SWARMCOVER_REQUIRE_GPU=1` (CI, which installs lavapipe) a missing adapter fails instead.
pub fn gpu_engine(world: World, grid: Grid, labels: LabelMethod) -> Option<Engine> {
    let engine = gpu_engine_if_any(world, grid, labels);
    if engine.is_none() {
        harness::skip_no_adapter("GPU comparison");
    }
    engine
}

/// A GPU engine, or `None` where no adapter exists, for tests that run the CPU backend too
/// and add the GPU when there is one (they still count as run without it).
pub fn gpu_engine_if_any(world: World, grid: Grid, labels: LabelMethod) -> Option<Engine> {
    let config = EngineConfig::new(world, grid)
        .backend(Backend::Gpu)
        .labels(labels)
        .read_labels(true);
    match Engine::new(config) {
        Ok(e) => Some(e),
        Err(swarmcover::Error::NoAdapter { .. })
            if std::env::var_os("SWARMCOVER_REQUIRE_GPU").is_none() =>
        {
            None
        }
        Err(e) => panic!("GPU engine failed: {e}"),
    }
}

pub fn cpu_engine(world: World, grid: Grid) -> Engine {
    Engine::new(
        EngineConfig::new(world, grid)
            .backend(Backend::Cpu)
            .read_labels(true),
    )
    .expect("cpu engine")
}

pub fn world10() -> World {
    World::new(0.0, 0.0, 10.0, 10.0).unwrap()
}

/// Asserts that `a`, from row runs and prefix sums, matches `b`, the per-cell f64 reference
/// (`swarmcover::integrals::cpu::integrate`), within the run integration's tolerances: cell
/// counts exact, mass within 1e-12 of itself plus 1e-13 of the `total` mass, centroid within
/// 1e-7 of a cell (`dx`), cost within 1e-9 of itself plus 1e-12 of the `total_cost`. `at`
/// names the case in a failure.
pub fn assert_run_sums_match(
    a: &swarmcover::AgentCell,
    b: &swarmcover::AgentCell,
    (total, total_cost): (f64, f64),
    dx: f64,
    at: &str,
) {
    assert_eq!((a.cells, a.empty), (b.cells, b.empty), "{at}");
    assert!(
        (a.mass - b.mass).abs() <= 1e-12 * b.mass + 1e-13 * total,
        "{at}: mass {} vs {}",
        a.mass,
        b.mass
    );
    assert!(
        (a.centroid - b.centroid).abs().max_element() < 1e-7 * dx,
        "{at}: centroid {} vs {}",
        a.centroid,
        b.centroid
    );
    assert!(
        (a.cost - b.cost).abs() <= 1e-9 * b.cost + 1e-12 * total_cost,
        "{at}: cost {} vs {}",
        a.cost,
        b.cost
    );
}

pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
}

/// Brute force: every cell against every agent, ties to the lower index.
pub fn brute_labels(frame: &Frame, p: &[DVec2]) -> Vec<u32> {
    let (w, h) = (frame.grid.width, frame.grid.height);
    let mut out = Vec::with_capacity(frame.grid.cells());
    for j in 0..h {
        for i in 0..w {
            let c = frame.cell_centre(i, j);
            let mut best = (f64::INFINITY, u32::MAX);
            for (k, q) in p.iter().enumerate() {
                let d = (c - *q).length_squared();
                if d < best.0 {
                    best = (d, k as u32);
                }
            }
            out.push(best.1);
        }
    }
    out
}
