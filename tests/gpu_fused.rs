//! The reduction fused into the exact labelling (`shaders/certify.wgsl`: `certify_fused`,
//! `brute_fused`, `queued_moments`) against the separate reduction pass and the integer
//! twin, on random and adversarial swarms, with the queued cells' passes exercised; and the
//! grid traffic a step reports (`TransferCounts::grid_passes`, `grid_bytes`) for each plan.

mod common;
#[path = "common/swarms.rs"]
mod swarms;

use common::*;
use swarmcover::{Backend, Density, Engine, EngineConfig, Frame, Grid, LabelMethod, World};
use swarms::Shape;

/// A GPU engine with exact labels (brute force for N <= 32, the tree query above) and the
/// label grid read back, fused or not.
fn engine(world: World, grid: Grid, fused: bool, neighbours: bool) -> Option<Engine> {
    let config = EngineConfig::new(world, grid)
        .backend(Backend::Gpu)
        .labels(LabelMethod::Auto)
        .read_labels(true)
        .neighbours(neighbours)
        .fused_reduction(fused);
    match Engine::new(config) {
        Ok(e) => Some(e),
        Err(swarmcover::Error::NoAdapter { .. }) => {
            harness::skip_no_adapter("fused reduction");
            None
        }
        Err(e) => panic!("GPU engine failed: {e}"),
    }
}

/// The integer twin's compact records over the GPU's own Psi and labels, finished as the
/// host finishes the GPU's: every field the fused step returns but the cost (whose last f32
/// sum a GPU may contract), bit for bit.
fn assert_twin(
    frame: &Frame,
    gpu: &mut Engine,
    density: &Density,
    stats: &swarmcover::CellStats,
    positions: &[glam::DVec2],
    what: &str,
) {
    let psi = gpu.sample_density(density, 0.0).unwrap();
    let labels = stats.labels.as_ref().unwrap();
    let exact = twin::fixed_cells(frame, &psi, labels, positions, density.at(0.0).bound());
    for (k, (a, e)) in stats.agents.iter().zip(&exact).enumerate() {
        assert!(
            twin::agrees(a, e),
            "{what}: agent {k}: GPU {a:?} against the twin {e:?}"
        );
    }
}

fn fused_reduction_equals_the_separate_pass_and_the_twin() {
    let world = world10();
    // Neither side a multiple of the 16-cell tile: partial tiles at both edges.
    let grid = Grid::new(72, 40).unwrap();
    let frame = Frame::new(world, grid).unwrap();
    let density =
        Density::parse("gauss:cx=3,cy=6,sigma2=2,w=1 + uniform:value=0.05", &world).unwrap();
    let (Some(mut fused), Some(mut separate)) = (
        engine(world, grid, true, false),
        engine(world, grid, false, false),
    ) else {
        return;
    };
    // Brute force (N = 5) and the tree query (N = 300); a budget of 3 sends every cell of
    // brute force and most of the tree query's to the fallback.
    let mut cases: Vec<(Shape, usize, Option<u32>)> =
        Shape::ALL.iter().map(|&shape| (shape, 300, None)).collect();
    for shape in [
        Shape::Random,
        Shape::Coincident,
        Shape::Ring,
        Shape::Lattice,
    ] {
        cases.push((shape, 5, None));
    }
    for shape in [Shape::Random, Shape::Lattice] {
        cases.push((shape, 5, Some(3)));
        cases.push((shape, 300, Some(3)));
    }
    let mut queued = [0u64; 2];
    for (c, &(shape, n, budget)) in cases.iter().enumerate() {
        let what = format!("{} N={n} budget {budget:?}", shape.name());
        let positions = shape.positions(n, &world, grid.width, 40 + c as u64);
        let budget = budget.unwrap_or(swarmcover::labels::gpu_certify::DEFAULT_BUDGET);
        fused.set_certify_budget(budget);
        separate.set_certify_budget(budget);
        let a = fused.integrate(&density, 0.0, &positions).unwrap();
        let q = fused.label_queues().unwrap();
        let b = separate.integrate(&density, 0.0, &positions).unwrap();
        assert_eq!(a.labels, b.labels, "{what}: labels");
        assert_eq!(a.agents, b.agents, "{what}: fused and separate sums differ");
        assert_eq!(a.total_mass, b.total_mass, "{what}: total mass");
        assert_twin(&frame, &mut fused, &density, &a, &positions, &what);
        queued[0] += u64::from(q[0]);
        queued[1] += u64::from(q[1]);
    }
    // The passes over queued cells ran: ties sent cells to the exact pass, and the tiny
    // budget to the fallback.
    assert!(queued[0] > 0 && queued[1] > 0, "queued cells {queued:?}");
}

/// Grid passes and bytes of one step on a grid of `cells`, as `shaders/*.wgsl` touch them
/// (see `src/gpu/traffic.rs`): 4 bytes a cell per per-cell buffer.
fn expected(cells: u64, tree: bool, fused: bool, density: bool, q: [u32; 2]) -> (u64, u64) {
    let [exact, fallback] = q.map(u64::from);
    // The first labelling pass writes labels (and the tree query reads its hint); fused, it
    // also reads Psi; apart, the reduction reads Psi and labels again.
    let first = if tree { 2 } else { 1 };
    let (mut passes, mut per_cell) = if fused {
        (1, first + 1)
    } else {
        (2, first + 2)
    };
    if density {
        passes += 1;
        per_cell += 1;
    }
    // Queued cells: the exact pass (queue slot, hint, label), the fallback (slot, label),
    // and fused, the moments of the first pass's queued cells (slot, label, Psi).
    let mut queued = 3 * exact + 2 * fallback;
    if fused {
        queued += 3 * if tree { exact } else { fallback };
    }
    (passes, 4 * (cells * per_cell + queued))
}

fn grid_traffic_shows_the_fused_pass_reading_the_grid_once() {
    let world = world10();
    let grid = Grid::new(64, 48).unwrap();
    let cells = grid.cells() as u64;
    let density =
        Density::parse("ring:cx=5,cy=5,r=3,sigma2=0.5,peak=1,floor=0.01", &world).unwrap();
    for fused in [true, false] {
        let Some(mut gpu) = engine(world, grid, fused, false) else {
            return;
        };
        for (n, tree) in [(5usize, false), (400, true)] {
            let positions = Shape::Lattice.positions(n, &world, grid.width, n as u64);
            for step in 0..2 {
                gpu.integrate(&density, 0.0, &positions).unwrap();
                let t = gpu.last_step_transfers().unwrap();
                let q = gpu.label_queues().unwrap();
                // The density is evaluated on the engine's first step only.
                let density_pass = n == 5 && step == 0;
                let want = expected(cells, tree, fused, density_pass, q);
                assert_eq!(
                    (t.grid_passes, t.grid_bytes),
                    want,
                    "fused {fused}, N={n}, step {step}, queues {q:?}"
                );
            }
        }
    }
    // With neighbour pairs: one more pass reading the labels.
    let Some(mut gpu) = engine(world, grid, true, true) else {
        return;
    };
    let positions = Shape::Random.positions(400, &world, grid.width, 1);
    gpu.integrate(&density, 0.0, &positions).unwrap();
    gpu.integrate(&density, 0.0, &positions).unwrap();
    let t = gpu.last_step_transfers().unwrap();
    let (passes, bytes) = expected(cells, true, true, false, gpu.label_queues().unwrap());
    assert_eq!(
        (t.grid_passes, t.grid_bytes),
        (passes + 1, bytes + 4 * cells)
    );
}

harness_main!(
    fused_reduction_equals_the_separate_pass_and_the_twin,
    grid_traffic_shows_the_fused_pass_reading_the_grid_once,
);
