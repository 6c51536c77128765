//! What a GPU step moves between host and device: one submit and one read-back per step, and
//! at most 24 bytes per agent (20 without costs) beside a fixed header, with results that
//! stay within the compact record's stated bounds of the f64 CPU reference on adversarial
//! swarms (`src/integrals/compact.rs`).

mod common;
#[path = "common/swarms.rs"]
mod swarms;

use common::*;
use glam::DVec2;
use swarmcover::{
    Backend, Density, Engine, EngineConfig, Grid, LabelMethod, TransferCounts, World,
};

/// Bytes a step may read back beyond the per-agent records: the exact labelling's 16-byte
/// queue header.
const HEADER: u64 = 16;

fn gpu(world: World, grid: Grid, costs: bool, neighbours: bool) -> Option<Engine> {
    let config = EngineConfig::new(world, grid)
        .backend(Backend::Gpu)
        .labels(LabelMethod::Exact)
        .neighbours(neighbours)
        .costs(costs);
    match Engine::new(config) {
        Ok(e) => Some(e),
        Err(swarmcover::Error::NoAdapter { .. }) => {
            harness::skip_no_adapter("GPU read-back");
            None
        }
        Err(e) => panic!("GPU engine failed: {e}"),
    }
}

/// Agents drifting a little each step, as a controller moves them.
fn drift(positions: &mut [DVec2], step: usize) {
    for (k, p) in positions.iter_mut().enumerate() {
        let a = 0.37 * (k + 3 * step) as f64;
        *p += DVec2::new(a.cos(), a.sin()) * 0.05;
        p.x = p.x.clamp(0.1, 9.9);
        p.y = p.y.clamp(0.1, 9.9);
    }
}

fn steps_read_back_at_most_24_bytes_per_agent_in_one_submit() {
    let world = world10();
    let grid = Grid::new(96, 80).unwrap();
    let density =
        Density::parse("gauss:cx=3,cy=6,sigma2=2,w=1 + uniform:value=0.05", &world).unwrap();
    for (costs, per_agent) in [(true, 24u64), (false, 20)] {
        let Some(mut engine) = gpu(world, grid, costs, false) else {
            return;
        };
        let mut total = engine.transfers().unwrap();
        for n in [1usize, 7, 300] {
            let mut positions = random_positions(&mut rng(n as u64), &world, n);
            for step in 0..4 {
                drift(&mut positions, step);
                engine.integrate(&density, step as f64, &positions).unwrap();
                let last = engine.last_step_transfers().unwrap();
                assert_eq!(
                    (last.submits, last.readbacks),
                    (1, 1),
                    "costs {costs}, N={n}"
                );
                let records = per_agent * n as u64;
                assert!(
                    last.readback_bytes >= records && last.readback_bytes <= records + HEADER,
                    "costs {costs}, N={n}: {} bytes for {records} bytes of records",
                    last.readback_bytes
                );
                let now = engine.transfers().unwrap();
                assert_eq!(now.since(&total), last, "the totals add up the steps");
                total = now;
            }
        }
    }
}

fn neighbour_pairs_stay_in_the_one_readback_after_the_first_step() {
    let world = world10();
    let grid = Grid::new(128, 128).unwrap();
    let density = Density::uniform(1.0).unwrap();
    let Some(mut engine) = gpu(world, grid, true, true) else {
        return;
    };
    let mut positions = random_positions(&mut rng(5), &world, 2000);
    let mut pairs_bytes = 0;
    for step in 0..5 {
        drift(&mut positions, step);
        let stats = engine.integrate(&density, 0.0, &positions).unwrap();
        let last = engine.last_step_transfers().unwrap();
        pairs_bytes = 8 * stats.neighbours.len() as u64;
        if step > 0 {
            // The pair buffer's read is sized from the last step's count (plus a quarter).
            assert_eq!(
                (last.submits, last.readbacks),
                (1, 1),
                "step {step}: {last:?}"
            );
        }
        assert!(!stats.neighbours.is_empty());
    }
    let last = engine.last_step_transfers().unwrap();
    assert!(
        last.readback_bytes <= 24 * 2000 + 16 + HEADER + 2 * pairs_bytes + 8 * 1024,
        "{last:?} with {pairs_bytes} bytes of pairs"
    );
}

fn results_without_costs_equal_those_with_costs_but_the_costs() {
    let world = world10();
    let grid = Grid::new(64, 48).unwrap();
    let density =
        Density::parse("ring:cx=5,cy=5,r=3,sigma2=0.5,peak=1,floor=0.01", &world).unwrap();
    let positions = random_positions(&mut rng(9), &world, 40);
    let (Some(mut with), Some(mut without)) =
        (gpu(world, grid, true, true), gpu(world, grid, false, true))
    else {
        return;
    };
    let a = with.integrate(&density, 0.0, &positions).unwrap();
    let b = without.integrate(&density, 0.0, &positions).unwrap();
    assert!(a.total_cost > 0.0);
    assert_eq!(b.total_cost, 0.0);
    assert_eq!(a.neighbours, b.neighbours);
    for (x, y) in a.agents.iter().zip(&b.agents) {
        assert_eq!(
            (x.mass, x.centroid, x.cells, x.empty),
            (y.mass, y.centroid, y.cells, y.empty)
        );
        assert_eq!(y.cost, 0.0);
    }
    // The CPU backend keeps the same contract.
    let mut cpu = Engine::new(
        EngineConfig::new(world, grid)
            .backend(Backend::Cpu)
            .costs(false),
    )
    .unwrap();
    let c = cpu.integrate(&density, 0.0, &positions).unwrap();
    assert!(c.agents.iter().all(|a| a.cost == 0.0) && c.total_cost == 0.0);
    assert_eq!(cpu.transfers(), None);
}

/// GPU (exact labels, compact records) against the CPU's f64 reference on every degenerate
/// swarm shape: labels identical, so cell counts equal; masses, centroids and costs within the
/// fixed-point bounds (relative 1e-6 in mass, 1e-4 cells in centroid, 1e-5 in cost, plus
/// half a weight quantum per cell).
fn compact_results_match_the_f64_reference_on_adversarial_swarms() {
    let world = world10();
    let grid = Grid::new(160, 120).unwrap();
    let frame = swarmcover::Frame::new(world, grid).unwrap();
    let density =
        Density::parse("gauss:cx=3,cy=6,sigma2=2,w=1 + uniform:value=0.05", &world).unwrap();
    let Some(mut g) = gpu(world, grid, true, false) else {
        return;
    };
    let mut c = Engine::new(
        EngineConfig::new(world, grid)
            .backend(Backend::Cpu)
            .neighbours(false),
    )
    .unwrap();
    let bound = density.at(0.0).bound();
    let quantum = frame.cell_area() * bound * 2f64.powi(-31);
    let dx = frame.cell_size().min_element();
    let diag = world.width().hypot(world.height());
    for shape in swarms::Shape::ALL {
        for n in [2usize, 33, 400] {
            let positions = shape.positions(n, &world, grid.width, 17);
            let a = g.integrate(&density, 0.0, &positions).unwrap();
            let r = c.integrate(&density, 0.0, &positions).unwrap();
            let what = format!("{} N={n}", shape.name());
            for (k, (x, y)) in a.agents.iter().zip(&r.agents).enumerate() {
                assert_eq!(x.cells, y.cells, "{what}: agent {k}");
                let rounding = 0.5 * y.cells as f64 * quantum;
                assert!(
                    (x.mass - y.mass).abs() <= 1e-6 * y.mass + rounding,
                    "{what}: agent {k} mass {} vs {}",
                    x.mass,
                    y.mass
                );
                if y.mass > 0.0 {
                    let off = (x.centroid - y.centroid).abs().max_element();
                    assert!(
                        off <= 1e-4 * dx + rounding / y.mass * diag,
                        "{what}: agent {k} centroid {:?} vs {:?}",
                        x.centroid,
                        y.centroid
                    );
                }
                assert!(
                    (x.cost - y.cost).abs() <= 1e-5 * y.cost + rounding * diag * diag,
                    "{what}: agent {k} cost {} vs {}",
                    x.cost,
                    y.cost
                );
            }
        }
    }
}

fn transfer_counts_serialise_by_name() {
    let t = TransferCounts {
        submits: 1,
        readbacks: 2,
        readback_bytes: 3,
        grid_passes: 4,
        grid_bytes: 5,
    };
    let json = serde_json::to_string(&t).unwrap();
    assert_eq!(
        json,
        r#"{"submits":1,"readbacks":2,"readback_bytes":3,"grid_passes":4,"grid_bytes":5}"#
    );
}

harness_main!(
    steps_read_back_at_most_24_bytes_per_agent_in_one_submit,
    neighbour_pairs_stay_in_the_one_readback_after_the_first_step,
    results_without_costs_equal_those_with_costs_but_the_costs,
    compact_results_match_the_f64_reference_on_adversarial_swarms,
    transfer_counts_serialise_by_name,
);
