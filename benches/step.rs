//! Issue 5's step benchmark: one `Engine::integrate_into` call into the last call's results
//! (density + labels + integrals + neighbours, as a simulation loop keeping its `CellStats`
//! steps) over grids {256, 512, 1024, 2048, 4096} x N {5, 32, 1000, 100000, 1000000}
//! on every backend available here, the adapter named in the id; and a whole `paper` preset
//! run (120 s simulated, dt 0.01, 256^2 grid, no frames) per backend.
//!
//! Before a configuration is benchmarked it is pre-timed with one call: configurations that
//! exceed the adapter's limits (`Error::LimitExceeded`), whose pre-timed call takes longer
//! than `SWARMCOVER_BENCH_MAX_S` seconds (default 1.5; criterion needs at least 10 calls),
//! or that are at least as large in both grid and N as one that did, are skipped with a
//! line on stderr. Between iterations every agent moves by a quarter of a cell and back, as
//! in a simulation step.
//!
//! `cargo bench --bench step` (`SWARMCOVER_BENCH_QUICK=1`: grids up to 1024, N up to 100000,
//! and a 12 s `paper` run; `cargo bench --bench step -- paper` for the paper run only).

mod common;

use criterion::{
    criterion_group, criterion_main, BenchmarkId, Criterion, SamplingMode, Throughput,
};
use glam::DVec2;
use std::time::{Duration, Instant};
use swarmcover::scenario::{presets, Overrides};
use swarmcover::{Backend, Density, Engine, EngineConfig, Error, Grid, Simulation, World};

fn quick() -> bool {
    std::env::var_os("SWARMCOVER_BENCH_QUICK").is_some()
}

fn max_seconds() -> f64 {
    std::env::var("SWARMCOVER_BENCH_MAX_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.5)
}

fn positions(n: usize, world: &World) -> Vec<DVec2> {
    common::uniform_points(world).take(n).collect()
}

/// `(id prefix, backend)` for the CPU and, when an adapter exists, the GPU.
fn backends() -> Vec<(String, Backend)> {
    let mut out = vec![("cpu".to_string(), Backend::Cpu)];
    let world = World::new(0.0, 0.0, 1.0, 1.0).unwrap();
    match Engine::new(EngineConfig::new(world, Grid::new(16, 16).unwrap()).backend(Backend::Gpu)) {
        Ok(e) => {
            let a = e.adapter().expect("a gpu engine has an adapter");
            out.push((format!("gpu[{} {}]", a.name, a.backend), Backend::Gpu));
        }
        Err(e) => eprintln!("step: no GPU backend: {e}"),
    }
    out
}

fn step(c: &mut Criterion) {
    let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
    let density = Density::parse(
        "ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001",
        &world,
    )
    .unwrap();
    let (grids, counts): (&[u32], &[usize]) = if quick() {
        (&[256, 512, 1024], &[5, 32, 1000, 100_000])
    } else {
        (
            &[256, 512, 1024, 2048, 4096],
            &[5, 32, 1000, 100_000, 1_000_000],
        )
    };
    let limit = max_seconds();
    let sets: Vec<Vec<DVec2>> = counts.iter().map(|&n| positions(n, &world)).collect();
    let mut group = c.benchmark_group("step");
    group
        .sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_millis(200))
        .measurement_time(Duration::from_secs(2));
    for (name, backend) in backends() {
        let mut over: Vec<(u32, usize)> = Vec::new();
        for &side in grids {
            let grid = Grid::new(side, side).unwrap();
            let mut engine = match Engine::new(EngineConfig::new(world, grid).backend(backend)) {
                Ok(e) => e,
                Err(e) => {
                    eprintln!("step: {name} {side}x{side}: skipped: {e}");
                    continue;
                }
            };
            let shift = DVec2::new(0.25 * world.width() / side as f64, 0.0);
            for set in &sets {
                let n = set.len();
                if let Some((s, m)) = over.iter().find(|&&(s, m)| side >= s && n >= m) {
                    eprintln!(
                        "step: {name} {side}x{side} N={n}: skipped: {s}x{s} N={m} already took over {limit} s"
                    );
                    continue;
                }
                let start = Instant::now();
                match engine.integrate(&density, 0.0, set) {
                    Ok(_) => {}
                    Err(e @ Error::LimitExceeded { .. }) => {
                        eprintln!("step: {name} {side}x{side} N={n}: skipped: {e}");
                        continue;
                    }
                    Err(e) => panic!("{name} {side}x{side} N={n}: {e}"),
                }
                let pre = start.elapsed().as_secs_f64();
                if pre > limit {
                    eprintln!(
                        "step: {name} {side}x{side} N={n}: skipped: one call took {pre:.2} s (> {limit} s)"
                    );
                    over.push((side, n));
                    continue;
                }
                let moved: Vec<DVec2> = set.iter().map(|&q| q + shift).collect();
                let mut flip = false;
                let mut stats = swarmcover::CellStats::default();
                group.throughput(Throughput::Elements(grid.cells() as u64));
                group.bench_function(
                    BenchmarkId::new(&name, format!("{side}x{side}/N={n}")),
                    |b| {
                        b.iter(|| {
                            flip = !flip;
                            let p = if flip { &moved } else { set };
                            engine.integrate_into(&density, 0.0, p, &mut stats).unwrap();
                            stats.total_mass
                        })
                    },
                );
            }
        }
    }
    group.finish();
}

fn paper(c: &mut Criterion) {
    let mut scenario = presets::preset("paper").unwrap();
    scenario
        .apply(&Overrides {
            grid: Some(256),
            duration: quick().then_some(12.0),
            ..Overrides::default()
        })
        .unwrap();
    let steps = scenario.steps();
    let mut group = c.benchmark_group("paper");
    group
        .sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_millis(1))
        .measurement_time(Duration::from_secs(1))
        .throughput(Throughput::Elements(steps));
    for (name, backend) in backends() {
        group.bench_function(
            BenchmarkId::new(name, format!("256x256/{}s", scenario.duration)),
            |b| {
                b.iter(|| {
                    let mut sim = Simulation::new(scenario.clone(), backend).unwrap();
                    sim.run(&mut []).unwrap()
                })
            },
        );
    }
    group.finish();
}

criterion_group!(benches, step, paper);
criterion_main!(benches);
