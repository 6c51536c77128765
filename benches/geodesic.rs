//! Issue 12's geodesic speed target: at 1024^2, N = 100, the rooms map, a geodesic step
//! within 5x of an obstacle-free step on the same backend. Times, on the rooms map of the
//! `rooms` preset's walls (CPU backend):
//! - `labels/{grid}/N={n}`: `labels::geodesic::labels` alone (the visible-nearest shortcut
//!   and the propagation into the shadows), grids 256 and 1024, N 5 and 100;
//! - `full_propagation/256/N=100`: the same labels without the shortcut (the old path);
//! - `step_rooms/{grid}/N=100` and `step_free/{grid}/N=100`: one `Engine::integrate` with
//!   and without the obstacles (labels, integrals, neighbours and, with obstacles, the
//!   steering targets), grids 256 and 1024: their ratio is the target's.
//!
//! `cargo bench --bench geodesic` (a few seconds a configuration; `SWARMCOVER_BENCH_QUICK=1`:
//! 256^2 only).

mod common;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, SamplingMode};
use glam::DVec2;
use std::time::Duration;
use swarmcover::labels::geodesic;
use swarmcover::obstacles::Obstacles;
use swarmcover::{Backend, Density, Engine, EngineConfig, Frame, Grid, World};

/// The walls of `src/scenario/presets/rooms.toml`: four rooms joined by doors.
const ROOMS: &str = "rect:x0=4.9,y0=0,x1=5.1,y1=2 + rect:x0=4.9,y0=3,x1=5.1,y1=7 \
    + rect:x0=4.9,y0=8,x1=5.1,y1=10 + rect:x0=0,y0=4.9,x1=2,y1=5.1 \
    + rect:x0=3,y0=4.9,x1=4.9,y1=5.1 + rect:x0=5.1,y0=4.9,x1=7,y1=5.1 \
    + rect:x0=8,y0=4.9,x1=10,y1=5.1";

/// `n` seeded agents in the free space of `obstacles`.
fn free_positions(n: usize, world: &World, obstacles: &Obstacles) -> Vec<DVec2> {
    common::uniform_points(world)
        .filter(|&p| !obstacles.contains(p))
        .take(n)
        .collect()
}

fn geodesic_bench(c: &mut Criterion) {
    let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
    let obstacles = Obstacles::parse(ROOMS, &world).unwrap();
    let density = Density::parse(
        "ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001",
        &world,
    )
    .unwrap();
    let grids: &[u32] = if std::env::var_os("SWARMCOVER_BENCH_QUICK").is_some() {
        &[256]
    } else {
        &[256, 1024]
    };
    let mut group = c.benchmark_group("geodesic");
    group
        .sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_millis(200))
        .measurement_time(Duration::from_secs(2));
    for &side in grids {
        let frame = Frame::new(world, Grid::new(side, side).unwrap()).unwrap();
        let mask = obstacles.rasterise(&frame).unwrap();
        for n in [5, 100] {
            let p = free_positions(n, &world, &obstacles);
            group.bench_function(BenchmarkId::new("labels", format!("{side}/N={n}")), |b| {
                b.iter(|| geodesic::labels(&frame, &mask, &p, None))
            });
            if side == 256 && n == 100 {
                group.bench_function(BenchmarkId::new("full_propagation", "256/N=100"), |b| {
                    b.iter(|| geodesic::labels_by_full_propagation(&frame, &mask, &p, None))
                });
            }
        }
        let p = free_positions(100, &world, &obstacles);
        for (name, o) in [("step_rooms", Some(obstacles.clone())), ("step_free", None)] {
            let config = EngineConfig::new(world, frame.grid)
                .backend(Backend::Cpu)
                .obstacles(o);
            let mut engine = Engine::new(config).unwrap();
            group.bench_function(BenchmarkId::new(name, format!("{side}/N=100")), |b| {
                b.iter(|| engine.integrate(&density, 0.0, &p).unwrap())
            });
        }
    }
    group.finish();
}

criterion_group!(benches, geodesic_bench);
criterion_main!(benches);
