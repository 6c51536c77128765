//! The GPU geodesic stage (`shaders/geodesic.wgsl`) against its CPU twin
//! (`labels::geodesic_sweep`), the twin against the Dijkstra labels (`labels::geodesic`), and
//! the engine's GPU step with obstacles or a range against sums over its own label grid and
//! against the CPU step.
//!
//! Asserted on a wall, rooms with doors, a maze of rectangles, a disc and a diagonal polygon
//! (square and rectangular cells), with agents at random, clustered, duplicated, on a line,
//! next to a wall, on a blocked cell and outside the grid:
//! - GPU states (distance, owner, anchor, g, first bend, all 8 words of every cell) equal the
//!   twin's bit for bit, after the same number of iterations;
//! - the twin labels the same cells as the Dijkstra order; where the owner differs, the two
//!   path lengths differ by at most `NEAR_TIE_CELLS` cells (near-ties), such cells are under
//!   2% of the free cells, and every distance is within `GEODESIC_ERROR_CELLS` of Dijkstra's;
//! - the engine's GPU step: masses, centroids and the uncovered mass equal the sums over its
//!   own labels of the CPU-sampled density to f32 accuracy, neighbour pairs exactly those of
//!   its labels, targets finite; and against the CPU step, the same owners up to near-ties.

mod common;

use common::{harness, rng};
use glam::DVec2;
use rand::Rng;
use swarmcover::gpu::GpuContext;
use swarmcover::labels::geodesic::{self, GEODESIC_ERROR_CELLS};
use swarmcover::labels::geodesic_sweep::{self as twin, NEAR_TIE_CELLS};
use swarmcover::labels::{geodesic_gpu, NO_LABEL};
use swarmcover::obstacles::{Mask, Obstacles};
use swarmcover::{Backend, Density, Engine, EngineConfig, Error, Frame, Grid, World};

fn world() -> World {
    World::new(0.0, 0.0, 10.0, 10.0).unwrap()
}

fn frame(w: u32, h: u32) -> Frame {
    Frame::new(world(), Grid::new(w, h).unwrap()).unwrap()
}

use common::maps::{MAPS, MAZE, ROOMS};

fn mask(frame: &Frame, spec: &str) -> Mask {
    Obstacles::parse(spec, &frame.world)
        .unwrap()
        .rasterise(frame)
        .unwrap()
}

/// The agent sets: random free, clustered, duplicates, on a line, next to the wall at
/// x = 4.6, one on a blocked cell and two outside the grid.
fn swarms(frame: &Frame, mask: &Mask, seed: u64) -> Vec<(&'static str, Vec<DVec2>)> {
    let mut r = rng(seed);
    let free = |p: DVec2| {
        let (i, j) = frame.clamped_cell(p);
        !mask.blocked(i as i64, j as i64)
    };
    let mut random = Vec::new();
    while random.len() < 9 {
        let p = DVec2::new(r.random_range(0.0..10.0), r.random_range(0.0..10.0));
        if free(p) {
            random.push(p);
        }
    }
    let c = random[0];
    let clustered = (0..6)
        .map(|k| c + DVec2::new(0.05 * k as f64, 0.03 * (k % 3) as f64))
        .collect();
    let duplicates = vec![random[1], random[1], random[2], random[1], random[2]];
    let line = (0..10).map(|k| DVec2::new(0.5 + k as f64, 9.3)).collect();
    let by_wall = vec![
        DVec2::new(4.5, 2.0),
        DVec2::new(4.5, 6.0),
        DVec2::new(5.5, 4.0),
        random[3],
    ];
    let odd = vec![
        DVec2::new(5.0, 3.0),
        DVec2::new(-1.5, 4.0),
        DVec2::new(11.0, 10.5),
        random[4],
    ];
    vec![
        ("random", random),
        ("clustered", clustered),
        ("duplicates", duplicates),
        ("on a line", line),
        ("by the wall", by_wall),
        ("blocked and outside", odd),
    ]
}

fn context() -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(c) => Some(c),
        Err(Error::NoAdapter { .. }) => {
            harness::skip_no_adapter("geodesic GPU stage");
            None
        }
        Err(e) => panic!("GPU context: {e}"),
    }
}

fn gpu_states_equal_the_twin_bit_for_bit() {
    let Some(ctx) = context() else { return };
    let mut compared = 0;
    for (k, &(name, spec, w, h)) in MAPS.iter().enumerate() {
        let frame = frame(w, h);
        let mask = mask(&frame, spec);
        // Two of the six agent sets per map, each set on two maps (seconds on lavapipe).
        let sets = swarms(&frame, &mask, 40 + k as u64);
        for (swarm, p) in [&sets[k % 6], &sets[(k + 3) % 6]] {
            let (want, iterations, converged) = twin::relax_all(&frame, &mask, p);
            assert!(converged, "{name}, {swarm}");
            let (got, stats) = geodesic_gpu::states(&ctx, &frame, &mask, p).unwrap();
            assert_eq!(stats.iterations, iterations, "{name}, {swarm}: iterations");
            let differ = got.iter().zip(&want).filter(|(a, b)| a != b).count();
            assert_eq!(differ, 0, "{name}, {swarm}: {differ} cells differ");
            assert!(want.iter().any(|s| s.owner != u32::MAX));
            compared += got.len();
        }
    }
    println!("{compared} cell states equal");
}

fn twin_agrees_with_dijkstra_up_to_near_ties() {
    let (mut worst_tie, mut worst_gap, mut ties, mut free) = (0.0f64, 0.0f64, 0, 0);
    for (k, &(name, spec, w, h)) in MAPS.iter().enumerate() {
        let frame = frame(w, h);
        let mask = mask(&frame, spec);
        let cell = frame.cell_size().max_element();
        for (swarm, p) in swarms(&frame, &mask, 40 + k as u64) {
            for range in [None, Some(3.0)] {
                let a = twin::labels(&frame, &mask, &p, range);
                let b = geodesic::labels(&frame, &mask, &p, range);
                for c in 0..a.labels.len() {
                    let (da, db) = (a.distance(c), b.distance[c]);
                    if mask.blocked_cells()[c] {
                        assert_eq!(a.labels[c], NO_LABEL);
                        continue;
                    }
                    free += 1;
                    // At the range's edge one side may drop a cell the other keeps.
                    let edge = range.is_some_and(|r| (da.min(db) - r).abs() < 0.5 * cell);
                    if edge {
                        continue;
                    }
                    assert_eq!(
                        a.labels[c] == NO_LABEL,
                        b.labels[c] == NO_LABEL,
                        "{name}, {swarm}, {range:?}: reach of cell {c}"
                    );
                    if a.labels[c] == NO_LABEL {
                        continue;
                    }
                    let gap = (da - db).abs() / cell;
                    worst_gap = worst_gap.max(gap);
                    assert!(
                        gap <= GEODESIC_ERROR_CELLS,
                        "{name}, {swarm}: cell {c} {da} vs {db}"
                    );
                    if a.labels[c] != b.labels[c] {
                        ties += 1;
                        worst_tie = worst_tie.max(gap);
                        assert!(
                            gap <= NEAR_TIE_CELLS,
                            "{name}, {swarm}: cell {c} owners {} vs {}, {da} vs {db}",
                            a.labels[c],
                            b.labels[c]
                        );
                    }
                }
            }
        }
    }
    println!(
        "{ties} of {free} free cells owned differently (worst gap {worst_tie:.3} cells); \
         worst distance gap {worst_gap:.3} cells"
    );
    assert!((ties as f64) < 0.02 * free as f64, "{ties} of {free}");
}

fn engine(backend: Backend, spec: Option<&str>, range: Option<f64>, grid: Grid) -> Option<Engine> {
    let o = spec.map(|s| Obstacles::parse(s, &world()).unwrap());
    let config = EngineConfig::new(world(), grid)
        .backend(backend)
        .obstacles(o)
        .range(range)
        .read_labels(true);
    match Engine::new(config) {
        Ok(e) => Some(e),
        Err(Error::NoAdapter { .. }) => {
            harness::skip_no_adapter("geodesic GPU step");
            None
        }
        Err(e) => panic!("engine: {e}"),
    }
}

fn gpu_step_with_obstacles_and_range_matches_its_labels_and_the_cpu() {
    let grid = Grid::new(48, 40).unwrap();
    let density = Density::parse("gauss:cx=3,cy=7,sigma2=4 + uniform:value=0.2", &world()).unwrap();
    let p: Vec<DVec2> = (0..12)
        .map(|k| DVec2::new(0.7 + 0.8 * k as f64, 1.0 + 0.7 * ((k * 7) % 11) as f64))
        .chain([DVec2::new(5.0, 3.0), DVec2::new(-0.5, 5.5)])
        .collect();
    for (spec, range) in [
        (Some(ROOMS), None),
        (Some(MAZE), Some(2.5)),
        (None, Some(2.0)),
    ] {
        let what = format!("{spec:?}, range {range:?}");
        let Some(mut gpu) = engine(Backend::Gpu, spec, range, grid) else {
            return;
        };
        let mut cpu = engine(Backend::Cpu, spec, range, grid).unwrap();
        let g = gpu.integrate(&density, 0.0, &p).unwrap();
        let c = cpu.integrate(&density, 0.0, &p).unwrap();
        assert!(gpu.geodesic_iterations().unwrap() > 1, "{what}");
        let psi = cpu.step_psi().unwrap().to_vec();
        let frame = *cpu.frame();
        let labels = g.labels.clone().unwrap();
        let blocked = |c: usize| cpu.mask().is_some_and(|m| m.blocked_cells()[c]);
        // Sums over the GPU's own labels of the CPU's density.
        let area = frame.cell_area();
        let w = grid.width;
        let mut mass = vec![0.0; p.len()];
        let mut moment = vec![DVec2::ZERO; p.len()];
        let mut uncovered = 0.0;
        for (cell, &l) in labels.iter().enumerate() {
            let v = psi[cell] * area;
            if l == NO_LABEL {
                if !blocked(cell) {
                    uncovered += v;
                }
                continue;
            }
            mass[l as usize] += v;
            moment[l as usize] += v * frame.cell_centre(cell as u32 % w, cell as u32 / w);
        }
        let total: f64 = psi.iter().sum::<f64>() * area;
        for (k, a) in g.agents.iter().enumerate() {
            assert!(
                (a.mass - mass[k]).abs() <= 1e-4 * total,
                "{what}: agent {k} mass"
            );
            if mass[k] > 0.0 {
                let want = moment[k] / mass[k];
                assert!(
                    (a.centroid - want).length() < 1e-3,
                    "{what}: agent {k} centroid"
                );
            }
        }
        assert!(
            (g.uncovered_mass - uncovered).abs() <= 1e-4 * total,
            "{what}: uncovered"
        );
        // The agent at (5, 3) stands in the wall of both maps: it owns nothing.
        if spec.is_some() {
            assert_eq!(labels[frame_cell(&frame, p[12])], NO_LABEL, "{what}");
            assert!(g.agents[12].empty, "{what}");
        }
        let mut pairs = swarmcover::neighbours::pairs(&labels, w as usize);
        pairs.retain(|&(_, l)| l != NO_LABEL);
        assert_eq!(g.neighbours, pairs, "{what}: neighbours");
        if spec.is_some() {
            let targets = g.targets.as_ref().expect("targets with obstacles");
            assert!(targets.iter().all(|t| t.is_finite()), "{what}");
        }
        // Against the CPU step: the same owners up to near-ties.
        let cpu_labels = c.labels.unwrap();
        let differ = labels
            .iter()
            .zip(&cpu_labels)
            .filter(|(a, b)| a != b)
            .count();
        assert!(
            differ * 50 <= labels.len(),
            "{what}: {differ} labels differ from the CPU"
        );
        println!(
            "{what}: {} iterations, {differ} labels differ from the CPU, uncovered {:.4} / {:.4}",
            gpu.geodesic_iterations().unwrap(),
            g.uncovered_mass,
            c.uncovered_mass
        );
    }
}

fn frame_cell(frame: &Frame, p: DVec2) -> usize {
    let (i, j) = frame.clamped_cell(p);
    (j * frame.grid.width + i) as usize
}

harness_main!(
    gpu_states_equal_the_twin_bit_for_bit,
    twin_agrees_with_dijkstra_up_to_near_ties,
    gpu_step_with_obstacles_and_range_matches_its_labels_and_the_cpu,
);
