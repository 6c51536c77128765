//! Shared helpers for the integration tests: seeded random inputs and engines.
#![allow(dead_code)]

use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarmcover::{Backend, Engine, EngineConfig, Grid, LabelMethod, World};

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

/// A GPU engine, or `None` (with a note on stderr) where no adapter exists. CI installs
/// lavapipe, so there these tests always run; `SWARMCOVER_REQUIRE_GPU=1` makes a missing
/// adapter a failure instead of a skip.
pub fn gpu_engine(world: World, grid: Grid, labels: LabelMethod) -> Option<Engine> {
    let config = EngineConfig::new(world, grid)
        .backend(Backend::Gpu)
        .labels(labels)
        .read_labels(true);
    match Engine::new(config) {
        Ok(e) => Some(e),
        Err(swarmcover::Error::NoAdapter { .. })
            if std::env::var_os("SWARMCOVER_REQUIRE_GPU").is_none() =>
        {
            eprintln!("skipping GPU comparison: no adapter");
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

pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
}
