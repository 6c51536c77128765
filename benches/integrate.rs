//! One `Engine::integrate` call (density + labels + integrals + neighbours) per iteration,
//! over grids x agent counts, on every backend available here; the adapter is named in the
//! benchmark ids. `labels_threshold` times exact against jump-flood labelling by N, which is
//! how `labels::EXACT_MAX_AGENTS` was picked. `degenerate` times the CPU backend on swarms
//! that once fell off a cliff (1e5 agents at one point: 54 s against 0.1 s for random ones):
//! coincident, clustered, collinear, on a ring, on a lattice and outside the world, beside
//! random agents (`cargo bench --bench integrate -- degenerate`).
//!
//! `cargo bench --bench integrate` (set `SWARMCOVER_BENCH_QUICK=1` for the small sizes only).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use glam::DVec2;
use std::time::Duration;
use swarmcover::{Backend, Density, Engine, EngineConfig, Grid, JfaVariant, LabelMethod, World};

#[path = "../tests/common/swarms.rs"]
mod swarms;

fn positions(n: usize, world: &World) -> Vec<DVec2> {
    let mut s = 0x2545_f491_4f6c_dd1du64;
    (0..n)
        .map(|_| {
            let mut next = || {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 11) as f64 / (1u64 << 53) as f64
            };
            DVec2::new(
                world.x0 + world.width() * next(),
                world.y0 + world.height() * next(),
            )
        })
        .collect()
}

fn engine(world: World, side: u32, backend: Backend, labels: LabelMethod) -> Option<Engine> {
    Engine::new(
        EngineConfig::new(world, Grid::new(side, side).ok()?)
            .backend(backend)
            .labels(labels),
    )
    .ok()
}

fn backends() -> Vec<(String, Backend)> {
    let mut out = vec![("cpu".to_string(), Backend::Cpu)];
    let world = World::new(0.0, 0.0, 1.0, 1.0).unwrap();
    if let Some(e) = engine(world, 16, Backend::Gpu, LabelMethod::Auto) {
        let a = e.adapter().expect("gpu engine has an adapter");
        out.push((format!("gpu[{} {}]", a.name, a.backend), Backend::Gpu));
    }
    out
}

fn quick() -> bool {
    std::env::var_os("SWARMCOVER_BENCH_QUICK").is_some()
}

fn integrate(c: &mut Criterion) {
    let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
    let density = Density::parse(
        "ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001",
        &world,
    )
    .unwrap();
    let grids: &[u32] = if quick() {
        &[256, 512]
    } else {
        &[256, 512, 1024, 2048]
    };
    let mut group = c.benchmark_group("integrate");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2));
    for (name, backend) in backends() {
        for &side in grids {
            for n in [10usize, 1000, 100_000] {
                let Some(mut e) = engine(world, side, backend, LabelMethod::Auto) else {
                    continue;
                };
                let p = positions(n, &world);
                group.bench_with_input(
                    BenchmarkId::new(&name, format!("{side}x{side}/N={n}")),
                    &p,
                    |b, p| b.iter(|| e.integrate(&density, 0.0, p).unwrap()),
                );
            }
        }
    }
    group.finish();
}

fn labels_threshold(c: &mut Criterion) {
    let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
    let density = Density::uniform(1.0).unwrap();
    let mut group = c.benchmark_group("labels_threshold");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    for (name, backend) in backends().into_iter().filter(|(_, b)| *b == Backend::Gpu) {
        for side in [512u32, 1024] {
            for n in [8usize, 16, 32, 64, 128] {
                for (label, method) in [
                    ("exact", LabelMethod::Exact),
                    ("jfa", LabelMethod::Jfa(JfaVariant::default())),
                ] {
                    let Some(mut e) = engine(world, side, backend, method) else {
                        continue;
                    };
                    let p = positions(n, &world);
                    group.bench_with_input(
                        BenchmarkId::new(format!("{name}/{label}"), format!("{side}x{side}/N={n}")),
                        &p,
                        |b, p| b.iter(|| e.integrate(&density, 0.0, p).unwrap()),
                    );
                }
            }
        }
    }
    group.finish();
}

fn degenerate(c: &mut Criterion) {
    let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
    let density = Density::parse(
        "ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001",
        &world,
    )
    .unwrap();
    let mut group = c.benchmark_group("degenerate");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    let sides: &[u32] = if quick() { &[256] } else { &[256, 1024] };
    for &side in sides {
        for shape in swarms::Shape::ALL {
            let n = 100_000;
            let Some(mut e) = engine(world, side, Backend::Cpu, LabelMethod::Auto) else {
                continue;
            };
            let p = shape.positions(n, &world, side, 1);
            group.bench_with_input(
                BenchmarkId::new(
                    format!("cpu/{}", shape.name()),
                    format!("{side}x{side}/N={n}"),
                ),
                &p,
                |b, p| b.iter(|| e.integrate(&density, 0.0, p).unwrap()),
            );
        }
    }
    group.finish();
}

criterion_group!(benches, integrate, labels_threshold, degenerate);
criterion_main!(benches);
