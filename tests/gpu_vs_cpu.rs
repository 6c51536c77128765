//! Every GPU stage against its CPU twin on random inputs.

mod common;

use common::*;
use glam::DVec2;
use rand::Rng;
use swarmcover::density::ImageField;
use swarmcover::integrals::{cpu as cpu_integrals, fixed_twin as fixed};
use swarmcover::labels::{bucket_search as cpu_labels, jfa_twin as jfa};
use swarmcover::{
    Density, Frame, Gaussian, Grid, JfaVariant, LabelMethod, Radius, Ring, Shape, Term, World,
};

const GRIDS: [(u32, u32); 3] = [(64, 64), (257, 129), (512, 512)];
const AGENT_COUNTS: [usize; 5] = [1, 2, 7, 100, 5000];

fn image_field(world: World) -> ImageField {
    // A 37 x 23 pattern with a bright spot and a gradient, stretched over the world.
    let (w, h) = (37u32, 23u32);
    let lum = (0..w * h)
        .map(|k| {
            let (u, v) = ((k % w) as f32, (k / w) as f32);
            0.1 + 0.6 * u / w as f32
                + if (u - 10.0).abs() < 3.0 && (v - 5.0).abs() < 2.0 {
                    0.3
                } else {
                    0.0
                }
        })
        .collect();
    ImageField::from_luminance(w, h, lum, 2.0, world).unwrap()
}

/// One density of every kind, and their sum, with random parameters.
fn densities(world: World, seed: u64) -> Vec<(&'static str, Density)> {
    let mut r = rng(seed);
    let c = |r: &mut rand_chacha::ChaCha8Rng| {
        DVec2::new(r.random_range(2.0..8.0), r.random_range(2.0..8.0))
    };
    let ring = Ring {
        centre: c(&mut r),
        radius: Radius::Growing {
            r0: 0.2,
            r1: 3.5,
            t0: 0.0,
            duration: 10.0,
        },
        sigma2: 0.05,
        peak: 1.0,
        floor: 0.001,
    };
    let iso = Gaussian::isotropic(c(&mut r), r.random_range(0.3..2.0), 3.0);
    let full = Gaussian {
        mean: c(&mut r),
        cov: [1.5, 0.6, 0.8],
        weight: 2.0,
    };
    let img = image_field(world);
    let all = vec![
        Term::always(Shape::Uniform(0.25)),
        Term::always(Shape::Ring(ring)),
        Term::always(Shape::Gaussian(iso)),
        Term::always(Shape::Gaussian(full)),
        Term::always(Shape::Image(img.clone())),
    ];
    vec![
        ("uniform", Density::uniform(0.7).unwrap()),
        (
            "ring",
            Density::new(vec![Term::always(Shape::Ring(ring))]).unwrap(),
        ),
        (
            "gauss-iso",
            Density::new(vec![Term::always(Shape::Gaussian(iso))]).unwrap(),
        ),
        (
            "gauss-full",
            Density::new(vec![Term::always(Shape::Gaussian(full))]).unwrap(),
        ),
        (
            "image",
            Density::new(vec![Term::always(Shape::Image(img))]).unwrap(),
        ),
        ("sum", Density::new(all).unwrap()),
    ]
}

fn density_stage_matches_cpu_for_every_kind() {
    let world = World::new(-1.0, 0.5, 11.0, 9.5).unwrap();
    for &(w, h) in &GRIDS {
        let grid = Grid::new(w, h).unwrap();
        let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Auto) else {
            return;
        };
        let frame = Frame::new(world, grid).unwrap();
        for (name, density) in densities(world, 7) {
            for t in [0.0, 4.0, 20.0] {
                let g = gpu.sample_density(&density, t).unwrap();
                let resolved = density.at(t);
                let c = resolved.sample_grid(&frame);
                let bound = resolved.bound();
                let worst = g
                    .iter()
                    .zip(&c)
                    .map(|(a, b)| (*a as f64 - b).abs())
                    .fold(0.0, f64::max);
                assert!(
                    worst <= 2e-5 * bound,
                    "{name} at t={t} on {w}x{h}: worst |gpu - cpu| = {worst:e}, bound {bound}"
                );
            }
        }
    }
}

/// Checks GPU integrals against (a) the twin of the compact record the GPU reads back
/// (`integrals::compact`: integer moments, then the record's fixed point), bit for bit but
/// the cost (whose last f32 sum a GPU may fuse: within 2^-20 of it), and (b) the f64
/// reference over the same Psi and labels within the stated tolerances.
fn check_integrals(
    frame: &Frame,
    psi: &[f32],
    labels: &[u32],
    positions: &[DVec2],
    bound: f64,
    gpu: &swarmcover::CellStats,
) -> Result<(), String> {
    let quant = fixed::Quantisation::for_bound(bound);
    let exact = twin::fixed_cells(frame, psi, labels, positions, bound);
    let psi64: Vec<f64> = psi.iter().map(|&v| v as f64).collect();
    let reference = cpu_integrals::integrate(frame, &psi64, labels, positions, bound);
    let dx = frame.cell_size().x.min(frame.cell_size().y);
    for (k, a) in gpu.agents.iter().enumerate() {
        if !twin::agrees(a, &exact[k]) {
            return Err(format!(
                "agent {k}: GPU {a:?} differs from the integer twin {:?}",
                exact[k]
            ));
        }
        let r = &reference[k];
        if a.cells != r.cells {
            return Err(format!("agent {k}: {} cells vs {}", a.cells, r.cells));
        }
        if a.empty || r.empty {
            // Emptiness may differ only for cells lighter than a few quanta.
            if a.empty != r.empty && r.mass > 1e-7 * bound * frame.cell_area() * r.cells as f64 {
                return Err(format!(
                    "agent {k}: empty {} vs {} with mass {}",
                    a.empty, r.empty, r.mass
                ));
            }
            continue;
        }
        // Relative 1e-6 in mass and 1e-4 cell widths in centroid, plus the fixed-point
        // rounding itself: at most half a quantum per cell (only visible for cells whose mass
        // is within ~10^6 quanta per cell of zero, e.g. in a Gaussian's far tail).
        let rounding = 0.5 * r.cells as f64 * frame.cell_area() * quant.per_weight();
        let diag = frame.world.width().hypot(frame.world.height());
        if (a.mass - r.mass).abs() > 1e-6 * r.mass + rounding {
            return Err(format!(
                "agent {k}: mass {} vs {} (rel {:e})",
                a.mass,
                r.mass,
                rel(a.mass, r.mass)
            ));
        }
        let off = (a.centroid - r.centroid).abs().max_element();
        if off > 1e-4 * dx + rounding / r.mass * diag {
            return Err(format!(
                "agent {k}: centroid {:?} vs {:?} ({:e} cell widths)",
                a.centroid,
                r.centroid,
                off / dx
            ));
        }
        if (a.cost - r.cost).abs() > 1e-5 * r.cost + rounding * diag * diag {
            return Err(format!("agent {k}: cost {} vs {}", a.cost, r.cost));
        }
    }
    Ok(())
}

fn integral_stage_matches_twin_and_reference() {
    let world = world10();
    for &(w, h) in &GRIDS {
        let grid = Grid::new(w, h).unwrap();
        let frame = Frame::new(world, grid).unwrap();
        let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Auto) else {
            return;
        };
        for (di, (name, density)) in densities(world, 11).into_iter().enumerate() {
            for (ni, &n) in AGENT_COUNTS.iter().enumerate() {
                let mut r = rng((w as u64) * 1000 + di as u64 * 10 + ni as u64);
                let positions = random_positions(&mut r, &world, n);
                let t = 5.0;
                let stats = gpu.integrate(&density, t, &positions).unwrap();
                let psi = gpu.sample_density(&density, t).unwrap();
                let labels = stats.labels.clone().unwrap();
                let bound = density.at(t).bound();
                check_integrals(&frame, &psi, &labels, &positions, bound, &stats)
                    .unwrap_or_else(|e| panic!("{name}, N={n}, {w}x{h}: {e}"));
                let total: f64 = stats.agents.iter().map(|a| a.mass).sum();
                assert_eq!(total, stats.total_mass);
            }
        }
    }
}

fn negative_control_a_perturbed_label_is_caught() {
    let world = world10();
    let grid = Grid::new(64, 64).unwrap();
    let frame = Frame::new(world, grid).unwrap();
    let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Exact) else {
        return;
    };
    let density =
        Density::parse("ring:cx=5,cy=5,r=3,sigma2=0.5,peak=1,floor=0.01", &world).unwrap();
    let positions = random_positions(&mut rng(3), &world, 7);
    let stats = gpu.integrate(&density, 0.0, &positions).unwrap();
    let psi = gpu.sample_density(&density, 0.0).unwrap();
    let mut labels = stats.labels.clone().unwrap();
    let bound = density.at(0.0).bound();
    check_integrals(&frame, &psi, &labels, &positions, bound, &stats).unwrap();
    // Hand one cell on the boundary between two agents to the other one.
    let idx = (1..labels.len())
        .find(|&i| labels[i] != labels[i - 1])
        .unwrap();
    labels[idx] = labels[idx - 1];
    assert!(check_integrals(&frame, &psi, &labels, &positions, bound, &stats).is_err());
}

/// Cells where two labellings disagree must be near-ties: both agents (almost) equally near.
fn assert_only_near_ties(frame: &Frame, positions: &[DVec2], a: &[u32], b: &[u32], what: &str) {
    let w = frame.grid.width;
    for (idx, (&la, &lb)) in a.iter().zip(b).enumerate() {
        if la != lb {
            let c = frame.cell_centre(idx as u32 % w, idx as u32 / w);
            let da = (c - positions[la as usize]).length_squared();
            let db = (c - positions[lb as usize]).length_squared();
            // What f32 distances can resolve: a few ulps of the squared distance.
            let tol = 1e-6 * da.max(db) + 1e-6 * frame.cell_size().length_squared();
            assert!(
                (da - db).abs() <= tol,
                "{what}: cell {idx} labelled {la} (d2 {da}) vs {lb} (d2 {db})"
            );
        }
    }
}

fn exact_gpu_labels_match_cpu_labels() {
    let world = world10();
    for &(w, h) in &GRIDS {
        let grid = Grid::new(w, h).unwrap();
        let frame = Frame::new(world, grid).unwrap();
        let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Exact) else {
            return;
        };
        let density = Density::uniform(1.0).unwrap();
        for &n in &[1usize, 2, 7, 100] {
            let positions = random_positions(&mut rng(n as u64 + w as u64), &world, n);
            let stats = gpu.integrate(&density, 0.0, &positions).unwrap();
            let exact = cpu_labels::exact_labels(&frame, &positions);
            assert_only_near_ties(
                &frame,
                &positions,
                stats.labels.as_ref().unwrap(),
                &exact,
                "exact",
            );
        }
    }
}

fn jfa_gpu_matches_cpu_twin_and_stays_near_exact() {
    let world = world10();
    for &(w, h) in &GRIDS {
        let grid = Grid::new(w, h).unwrap();
        let frame = Frame::new(world, grid).unwrap();
        for variant in JfaVariant::ALL {
            let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Jfa(variant)) else {
                return;
            };
            for &n in &AGENT_COUNTS {
                let positions = random_positions(&mut rng(n as u64 * 31 + w as u64), &world, n);
                let stats = gpu
                    .integrate(&Density::uniform(1.0).unwrap(), 0.0, &positions)
                    .unwrap();
                let got = stats.labels.unwrap();
                let seeds = jfa::Seeds::new(&frame, &positions);
                let twin = jfa::jfa_labels(&frame, &seeds, variant);
                let differ = got.iter().zip(&twin).filter(|(a, b)| a != b).count();
                assert!(
                    differ as f64 <= 1e-3 * got.len() as f64,
                    "{variant:?} N={n} {w}x{h}: {differ} cells differ from the CPU twin"
                );
                let exact = cpu_labels::exact_labels(&frame, &positions);
                let wrong = got.iter().zip(&exact).filter(|(a, b)| a != b).count() as f64
                    / got.len() as f64;
                assert!(
                    wrong <= swarmcover::labels::JFA_MISLABEL_BOUND,
                    "{variant:?} N={n} {w}x{h}: mislabelled fraction {wrong}"
                );
            }
        }
    }
}

fn jfa_never_empties_an_agent_with_four_exact_cells() {
    // Many agents per grid cell, several sharing cells exactly or nearly.
    let world = world10();
    let grid = Grid::new(64, 64).unwrap();
    let frame = Frame::new(world, grid).unwrap();
    for variant in JfaVariant::ALL {
        let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Jfa(variant)) else {
            return;
        };
        four_exact_cells_survive(&frame, &mut gpu, variant);
    }
}

fn four_exact_cells_survive(frame: &Frame, gpu: &mut swarmcover::Engine, variant: JfaVariant) {
    let world = frame.world;
    let mut r = rng(99);
    for per_cell in [1usize, 4] {
        let mut positions = random_positions(&mut r, &world, 4096 * per_cell / 4);
        let cell = frame.cell_size();
        for k in 0..200 {
            let p = positions[k];
            positions.push(
                p + DVec2::new(
                    r.random_range(-0.3..0.3) * cell.x,
                    r.random_range(-0.3..0.3) * cell.y,
                ),
            );
        }
        let stats = gpu
            .integrate(&Density::uniform(1.0).unwrap(), 0.0, &positions)
            .unwrap();
        let exact = cpu_labels::exact_labels(frame, &positions);
        let mut exact_cells = vec![0u32; positions.len()];
        for &l in &exact {
            exact_cells[l as usize] += 1;
        }
        for (k, a) in stats.agents.iter().enumerate() {
            if exact_cells[k] >= 4 {
                assert!(
                    a.cells > 0,
                    "{variant:?}: agent {k} owns {} exact cells but none under JFA",
                    exact_cells[k]
                );
            }
        }
    }
}

fn gpu_neighbours_match_cpu_pairs() {
    let world = world10();
    for &(w, h) in &GRIDS {
        let grid = Grid::new(w, h).unwrap();
        let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Auto) else {
            return;
        };
        for &n in &AGENT_COUNTS {
            let positions = random_positions(&mut rng(n as u64 + 5), &world, n);
            let stats = gpu
                .integrate(&Density::uniform(1.0).unwrap(), 0.0, &positions)
                .unwrap();
            let labels = stats.labels.as_ref().unwrap();
            let expected = swarmcover::neighbours::pairs(labels, w as usize);
            assert_eq!(stats.neighbours, expected, "N={n} {w}x{h}");
            if n > 1 {
                assert!(!expected.is_empty());
            }
        }
    }
}

fn gpu_results_are_bit_identical_between_runs_and_engines() {
    let world = world10();
    let grid = Grid::new(257, 129).unwrap();
    let Some(mut a) = gpu_engine(world, grid, LabelMethod::Auto) else {
        return;
    };
    let Some(mut b) = gpu_engine(world, grid, LabelMethod::Auto) else {
        return;
    };
    let density =
        Density::parse("ring:cx=5,cy=5,r=3,sigma2=0.1,peak=2,floor=0.001", &world).unwrap();
    let big = random_positions(&mut rng(1), &world, 5000);
    let small = random_positions(&mut rng(2), &world, 7);
    // Interleave sizes on one engine so buffers are reused and regrown.
    let first = a.integrate(&density, 0.0, &big).unwrap();
    let _ = a.integrate(&density, 0.0, &small).unwrap();
    let again = a.integrate(&density, 0.0, &big).unwrap();
    let fresh = b.integrate(&density, 0.0, &big).unwrap();
    assert_eq!(first, again);
    assert_eq!(first, fresh);
    let small_again = b.integrate(&density, 0.0, &small).unwrap();
    let small_cpu = cpu_engine(world, grid)
        .integrate(&density, 0.0, &small)
        .unwrap();
    for (g, c) in small_again.agents.iter().zip(&small_cpu.agents) {
        assert!(rel(g.mass, c.mass) < 1e-4, "{g:?} vs {c:?}");
    }
}

/// A jump flood warm-started from the previous labels, over simulated motion (every agent
/// moving up to 0.6 cells a step), stays as close to the exact labels as the flood from
/// scratch; a move beyond a cell falls back to the full flood, equal bit for bit to an
/// engine that never warm starts.
fn warm_started_jfa_tracks_moving_agents() {
    use swarmcover::{Backend, Engine, EngineConfig};
    let world = world10();
    let method = LabelMethod::Jfa(JfaVariant::OnePlusJfa);
    let density = Density::uniform(1.0).unwrap();
    for (w, h, n) in [
        (128u32, 128u32, 600usize),
        (257, 129, 3000),
        (256, 256, 20000),
    ] {
        let grid = Grid::new(w, h).unwrap();
        let frame = Frame::new(world, grid).unwrap();
        let Some(mut warm) = gpu_engine(world, grid, method) else {
            return;
        };
        let mut cold = Engine::new(
            EngineConfig::new(world, grid)
                .backend(Backend::Gpu)
                .labels(method)
                .read_labels(true)
                .warm_start(false),
        )
        .unwrap();
        let mut r = rng(n as u64 + 17);
        let mut positions = random_positions(&mut r, &world, n);
        let cell = frame.cell_size();
        warm.integrate(&density, 0.0, &positions).unwrap();
        let full_passes = warm.label_passes().unwrap();
        let mut warm_steps = 0;
        let drift = DVec2::new(0.3 * cell.x, -0.2 * cell.y);
        for step in 0..24 {
            for p in &mut positions {
                let noise = DVec2::new(
                    r.random_range(-0.3..0.3) * cell.x,
                    r.random_range(-0.3..0.3) * cell.y,
                );
                *p = (*p + drift + noise).clamp(DVec2::splat(0.01), DVec2::splat(9.99));
            }
            let a = warm.integrate(&density, 0.0, &positions).unwrap();
            let b = cold.integrate(&density, 0.0, &positions).unwrap();
            assert_eq!(
                cold.label_passes(),
                Some(full_passes),
                "cold engines never warm start"
            );
            warm_steps += usize::from(warm.label_passes() < Some(full_passes));
            let (la, lb) = (a.labels.unwrap(), b.labels.unwrap());
            let exact = cpu_labels::exact_labels(&frame, &positions);
            let frac = |x: &[u32], y: &[u32]| {
                x.iter().zip(y).filter(|(p, q)| p != q).count() as f64 / x.len() as f64
            };
            let (wrong, cold_wrong) = (frac(&la, &exact), frac(&lb, &exact));
            assert!(
                wrong <= swarmcover::labels::JFA_MISLABEL_BOUND,
                "{w}x{h} N={n} step {step}: warm start mislabels {wrong} (cold {cold_wrong})"
            );
            assert!(
                frac(&la, &lb) <= swarmcover::labels::JFA_MISLABEL_BOUND,
                "{w}x{h} N={n} step {step}: warm and cold floods differ"
            );
        }
        // 24 steps with a full flood after every 16 warm ones.
        assert!(
            warm_steps >= 22,
            "{w}x{h} N={n}: only {warm_steps} warm starts"
        );
        positions[0].x = (positions[0].x + 2.5 * cell.x).min(9.99);
        let a = warm.integrate(&density, 0.0, &positions).unwrap();
        let b = cold.integrate(&density, 0.0, &positions).unwrap();
        assert_eq!(
            warm.label_passes(),
            Some(full_passes),
            "a 2.5-cell move floods from scratch"
        );
        assert!(
            a.labels == b.labels,
            "{w}x{h} N={n}: the fallback equals the full flood"
        );
    }
}

harness_main!(
    density_stage_matches_cpu_for_every_kind,
    integral_stage_matches_twin_and_reference,
    negative_control_a_perturbed_label_is_caught,
    exact_gpu_labels_match_cpu_labels,
    jfa_gpu_matches_cpu_twin_and_stays_near_exact,
    jfa_never_empties_an_agent_with_four_exact_cells,
    gpu_neighbours_match_cpu_pairs,
    gpu_results_are_bit_identical_between_runs_and_engines,
    warm_started_jfa_tracks_moving_agents,
);
