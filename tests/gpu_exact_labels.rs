//! Exact GPU labels (`LabelMethod::Certified`, the default above `EXACT_MAX_AGENTS`, and
//! brute force) against the CPU reference on random and adversarial swarms: every cell's
//! owner agrees except where two agents are equally near to within the CPU's f64 rounding,
//! and the GPU's labels equal their CPU twin (`labels::tree::exact_labels`) bit for bit.

mod common;

use common::*;
use glam::DVec2;
use rand::Rng;
use swarmcover::labels::{
    bucket_search as cpu_labels, exact::ExactFrame, jfa_twin::seed_cells, tree,
};
use swarmcover::{Density, Engine, Frame, Grid, LabelMethod, World};

/// Relative difference of squared distances below which the CPU's f64 rounding (a few ulps)
/// may order two agents either way.
const F64_NEAR_TIE: f64 = 1e-14;

/// Compares GPU labels with the CPU reference: every differing cell must be an f64 near-tie;
/// returns how many differ. Also checks the per-agent cell counts the two imply.
fn assert_exact(frame: &Frame, positions: &[DVec2], gpu: &[u32], what: &str) -> usize {
    let cpu = cpu_labels::exact_labels(frame, positions);
    let w = frame.grid.width;
    let mut differ = 0;
    for (idx, (&g, &c)) in gpu.iter().zip(&cpu).enumerate() {
        if g != c {
            let q = frame.cell_centre(idx as u32 % w, idx as u32 / w);
            let dg = (q - positions[g as usize]).length_squared();
            let dc = (q - positions[c as usize]).length_squared();
            assert!(
                (dg - dc).abs() <= F64_NEAR_TIE * dg.max(dc),
                "{what}: cell {idx} GPU {g} (d2 {dg:e}) vs CPU {c} (d2 {dc:e})"
            );
            differ += 1;
        }
    }
    let count = |labels: &[u32]| {
        let mut n = vec![0i64; positions.len()];
        for &l in labels {
            n[l as usize] += 1;
        }
        n
    };
    let moved: i64 = count(gpu)
        .iter()
        .zip(count(&cpu))
        .map(|(a, b)| (a - b).abs())
        .sum();
    assert!(
        moved <= 2 * differ as i64,
        "{what}: cell counts differ by {moved}"
    );
    differ
}

/// The CPU twin of the certified labels, from the same f32 and fixed-point inputs.
fn twin(frame: &Frame, positions: &[DVec2]) -> Vec<u32> {
    let (grid_pos, _) = seed_cells(frame, positions);
    let exact = ExactFrame::new(frame, positions).unwrap();
    tree::exact_labels(frame.grid.width, frame.grid.height, &grid_pos, &exact)
}

fn labels(gpu: &mut Engine, positions: &[DVec2]) -> Vec<u32> {
    gpu.integrate(&Density::uniform(1.0).unwrap(), 0.0, positions)
        .unwrap()
        .labels
        .unwrap()
}

/// Gaussian clusters of very different spreads.
fn clustered(r: &mut rand_chacha::ChaCha8Rng, world: &World, n: usize) -> Vec<DVec2> {
    let centres: Vec<(DVec2, f64)> = (0..6)
        .map(|k| {
            let c = DVec2::new(
                r.random_range(world.x0..world.x1),
                r.random_range(world.y0..world.y1),
            );
            (c, [0.003, 0.05, 0.3, 1.0, 0.01, 2.0][k])
        })
        .collect();
    (0..n)
        .map(|k| {
            let (c, s) = centres[k % centres.len()];
            // Box-Muller.
            let (u, v): (f64, f64) = (r.random_range(1e-12..1.0), r.random_range(0.0..1.0));
            let m = (-2.0 * u.ln()).sqrt() * s;
            c + DVec2::new(
                m * (v * std::f64::consts::TAU).cos(),
                m * (v * std::f64::consts::TAU).sin(),
            )
        })
        .collect()
}

/// `n` agents evenly on the paper's ring (centre (5, 5), radius 3.5).
fn ring(n: usize) -> Vec<DVec2> {
    (0..n)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / n as f64;
            DVec2::new(5.0 + 3.5 * a.cos(), 5.0 + 3.5 * a.sin())
        })
        .collect()
}

/// Exact duplicates (up to 40 agents on a point) and near-duplicates a few ulps apart.
fn duplicated(r: &mut rand_chacha::ChaCha8Rng, world: &World, n: usize) -> Vec<DVec2> {
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let p = random_positions(r, world, 1)[0];
        for k in 0..r.random_range(1..40usize) {
            let ulps = DVec2::new(
                f64::EPSILON * (k % 3) as f64,
                -f64::EPSILON * (k % 2) as f64,
            );
            out.push(if k % 4 == 3 { p + p * ulps } else { p });
        }
    }
    out.truncate(n);
    out
}

/// Agents on cell centres, cell corners and edge midpoints, in shuffled index order: many
/// cells are exactly equidistant from two, four or more agents.
fn grid_aligned(r: &mut rand_chacha::ChaCha8Rng, frame: &Frame, n: usize) -> Vec<DVec2> {
    let d = frame.cell_size();
    (0..n)
        .map(|_| {
            let i = r.random_range(0..frame.grid.width) as f64;
            let j = r.random_range(0..frame.grid.height) as f64;
            let (fi, fj) =
                [(0.5, 0.5), (0.0, 0.0), (0.5, 0.0), (0.0, 0.5)][r.random_range(0..4usize)];
            DVec2::new(
                frame.world.x0 + (i + fi) * d.x,
                frame.world.y0 + (j + fj) * d.y,
            )
        })
        .collect()
}

fn certified_labels_equal_the_cpu_on_random_and_adversarial_swarms() {
    let world = world10();
    let mut r = rng(2024);
    for (side, name, n) in [
        (256u32, "uniform", 3000usize),
        (256, "uniform", 100_000),
        (257, "clustered", 20_000),
        (512, "ring", 5000),
        (256, "duplicated", 8000),
        (256, "grid-aligned", 6000),
        (128, "outside", 400),
        (64, "two", 2),
    ] {
        let grid = Grid::new(side, side).unwrap();
        let frame = Frame::new(world, grid).unwrap();
        let positions = match name {
            "uniform" | "two" => random_positions(&mut r, &world, n),
            "clustered" => clustered(&mut r, &world, n),
            "ring" => ring(n),
            "duplicated" => duplicated(&mut r, &world, n),
            "grid-aligned" => grid_aligned(&mut r, &frame, n),
            _ => {
                // Agents well outside the world, some far enough never to own a cell (the
                // last one near the engine's limit of 1024 world sizes outside the world,
                // `world::MAX_AGENT_REACH`).
                let big = World::new(-30.0, -30.0, 40.0, 40.0).unwrap();
                let mut p = random_positions(&mut r, &big, n);
                p.push(DVec2::new(1e4, -4e3));
                p
            }
        };
        let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Auto) else {
            return;
        };
        let got = labels(&mut gpu, &positions);
        let what = format!("{name} N={} {side}^2", positions.len());
        assert_eq!(got, twin(&frame, &positions), "{what}: GPU vs its CPU twin");
        let differ = assert_exact(&frame, &positions, &got, &what);
        // Only exact ties in real arithmetic can be ordered differently by f64 rounding.
        if name != "grid-aligned" && name != "duplicated" {
            assert_eq!(differ, 0, "{what}: {differ} cells differ from the CPU");
        }
        let queues = gpu.label_queues().unwrap();
        assert_eq!(
            queues[1], 0,
            "{what}: no cell needs the fallback ({queues:?})"
        );
        eprintln!(
            "{what}: {differ} near-tie cells; exact pass {} cells",
            queues[0]
        );
    }
}

fn brute_force_labels_are_exact_too() {
    let world = world10();
    let grid = Grid::new(96, 80).unwrap();
    let frame = Frame::new(world, grid).unwrap();
    let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Exact) else {
        return;
    };
    let mut r = rng(5);
    for n in [1usize, 2, 7, 32, 300] {
        let positions = random_positions(&mut r, &world, n);
        let got = labels(&mut gpu, &positions);
        assert_eq!(assert_exact(&frame, &positions, &got, &format!("N={n}")), 0);
    }
    // Exact ties on a lattice: the lower index, as the exact metric sees them.
    let positions = grid_aligned(&mut r, &frame, 200);
    let got = labels(&mut gpu, &positions);
    assert_eq!(got, twin(&frame, &positions));
    assert_exact(&frame, &positions, &got, "grid-aligned");
}

fn more_than_65535_agents_in_one_grid_cell() {
    // Lavapipe stops each invocation's loops after 65535 iterations: a bin walked as one
    // list used to lose every agent below index N - 65535.
    let world = world10();
    let grid = Grid::new(16, 16).unwrap();
    let frame = Frame::new(world, grid).unwrap();
    let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Auto) else {
        return;
    };
    let mut r = rng(70_000);
    let cell = frame.cell_size();
    let corner = frame.cell_centre(9, 4) - 0.5 * cell;
    let spread: Vec<DVec2> = (0..70_000)
        .map(|_| {
            corner
                + DVec2::new(
                    r.random_range(0.0..1.0) * cell.x,
                    r.random_range(0.0..1.0) * cell.y,
                )
        })
        .collect();
    let got = labels(&mut gpu, &spread);
    assert_eq!(assert_exact(&frame, &spread, &got, "70000 in one cell"), 0);
    // On one point every cell ties: agent 0 owns them all.
    let point = vec![frame.cell_centre(3, 11) + DVec2::new(0.1, -0.05) * cell; 70_000];
    let got = labels(&mut gpu, &point);
    assert!(got.iter().all(|&l| l == 0), "one point: {:?}", &got[..8]);
    // The same through the brute-force fallback only (a budget of one iteration).
    gpu.set_certify_budget(1);
    let got = labels(&mut gpu, &spread);
    let queues = gpu.label_queues().unwrap();
    assert_eq!(queues[1], frame.grid.cells() as u32, "{queues:?}");
    assert_eq!(assert_exact(&frame, &spread, &got, "fallback"), 0);
    let got = labels(&mut gpu, &point);
    assert!(got.iter().all(|&l| l == 0));
}

fn every_pass_labels_exactly_under_any_budget() {
    // A budget too small for most tree queries sends cells through the exact pass and the
    // fallback; the labels stay the same.
    let world = world10();
    let grid = Grid::new(128, 96).unwrap();
    let frame = Frame::new(world, grid).unwrap();
    let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Certified) else {
        return;
    };
    let mut r = rng(17);
    let mut positions = clustered(&mut r, &world, 3000);
    positions.extend(grid_aligned(&mut r, &frame, 500));
    let want = twin(&frame, &positions);
    for budget in [1u32, 6, 12, 40, 16384] {
        gpu.set_certify_budget(budget);
        let got = labels(&mut gpu, &positions);
        assert_eq!(got, want, "budget {budget}: {:?}", gpu.label_queues());
    }
}

fn certified_labels_do_not_depend_on_the_previous_step() {
    // The tree query starts from the previous labels, but its answer is exact: a moving
    // swarm gets the labels a fresh engine gives, step after step (also when N changes).
    let world = world10();
    let grid = Grid::new(160, 144).unwrap();
    let frame = Frame::new(world, grid).unwrap();
    let Some(mut warm) = gpu_engine(world, grid, LabelMethod::Certified) else {
        return;
    };
    let mut r = rng(9);
    let mut positions = random_positions(&mut r, &world, 2000);
    for step in 0..20 {
        for p in &mut positions {
            *p += DVec2::new(r.random_range(-0.1..0.1), r.random_range(-0.1..0.1));
        }
        if step == 12 {
            positions.truncate(1500);
        }
        let got = labels(&mut warm, &positions);
        let mut fresh = gpu_engine(world, grid, LabelMethod::Certified).unwrap();
        assert_eq!(got, labels(&mut fresh, &positions), "step {step}");
        assert_eq!(
            assert_exact(&frame, &positions, &got, "moving"),
            0,
            "step {step}"
        );
    }
}

fn uncertified_floods_stay_selectable_and_are_certified_on_request() {
    use swarmcover::JfaVariant;
    let world = world10();
    let grid = Grid::new(256, 256).unwrap();
    let frame = Frame::new(world, grid).unwrap();
    let positions = random_positions(&mut rng(3000), &world, 3000);
    let want = twin(&frame, &positions);
    for variant in JfaVariant::ALL {
        let Some(mut flood) = gpu_engine(world, grid, LabelMethod::Jfa(variant)) else {
            return;
        };
        let approx = labels(&mut flood, &positions);
        let wrong = approx.iter().zip(&want).filter(|(a, b)| a != b).count();
        assert!(wrong as f64 <= swarmcover::labels::JFA_MISLABEL_BOUND * want.len() as f64);
        let mut certified = gpu_engine(world, grid, LabelMethod::JfaCertified(variant)).unwrap();
        assert_eq!(
            labels(&mut certified, &positions),
            want,
            "{variant:?} certified"
        );
    }
}

fn crowded_uncertified_floods_are_refused_on_software_adapters() {
    // The uncertified flood walks whole bins; a software adapter would cut a walk of 70 000
    // agents short and drop agents (issue 9). It is refused there, and exact elsewhere.
    use swarmcover::JfaVariant;
    let world = world10();
    let grid = Grid::new(16, 16).unwrap();
    let frame = Frame::new(world, grid).unwrap();
    let cell = frame.cell_size();
    let corner = frame.cell_centre(9, 4) - 0.5 * cell;
    let mut r = rng(71_000);
    let spread: Vec<DVec2> = (0..70_000)
        .map(|_| corner + DVec2::new(r.random_range(0.0..1.0), r.random_range(0.0..1.0)) * cell)
        .collect();
    for variant in JfaVariant::ALL {
        let Some(mut flood) = gpu_engine(world, grid, LabelMethod::Jfa(variant)) else {
            return;
        };
        let software = flood.adapter().is_some_and(|a| a.software);
        let got = flood.integrate(&Density::uniform(1.0).unwrap(), 0.0, &spread);
        if software {
            let err = got.expect_err("a crowded flood on a software adapter");
            let msg = err.to_string();
            assert!(
                msg.contains("70000 agents") || msg.contains("agents binned"),
                "{msg}"
            );
            assert!(matches!(err, swarmcover::Error::BeyondGpuRange(_)), "{msg}");
        } else {
            let got = got.unwrap().labels.unwrap();
            assert_eq!(
                assert_exact(&frame, &spread, &got, &format!("{variant:?}")),
                0
            );
        }
        // A modest crowd is not refused, and the flood equals its CPU twin.
        let few = &spread[..2000];
        let seeds = swarmcover::labels::jfa_twin::Seeds::new(&frame, few);
        let want = swarmcover::labels::jfa_twin::jfa_labels(&frame, &seeds, variant);
        assert_eq!(
            labels(&mut flood, few),
            want,
            "{variant:?}: 2000 in one cell"
        );
    }
}

harness_main!(
    crowded_uncertified_floods_are_refused_on_software_adapters,
    certified_labels_equal_the_cpu_on_random_and_adversarial_swarms,
    brute_force_labels_are_exact_too,
    more_than_65535_agents_in_one_grid_cell,
    every_pass_labels_exactly_under_any_budget,
    certified_labels_do_not_depend_on_the_previous_step,
    uncertified_floods_stay_selectable_and_are_certified_on_request,
);
