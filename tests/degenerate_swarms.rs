//! Degenerate swarms on the CPU backend: coincident, clustered, collinear, on a curve, on a
//! lattice of cell centres and outside the world. The labels stay exact (each cell's
//! nearest agent by f64 distance, ties to the lower index) on both CPU labelling paths: the
//! per-cell search (the bucket grid and its k-d tree) and the row sweep. Their speed is
//! benchmarked, not asserted: `cargo bench --bench integrate -- degenerate`.

mod common;
#[path = "common/swarms.rs"]
mod swarms;

use common::*;
use glam::DVec2;
use swarmcover::labels::{bucket_search as cpu, sweep};
use swarmcover::{Density, Frame, Grid};
use swarms::Shape;

/// The first cell where `got` differs from `want`, unless the two agents are equally near
/// to within `tol` (relative); `tol = 0` asks for the exact labels.
fn first_difference(
    frame: &Frame,
    p: &[DVec2],
    got: &[u32],
    want: &[u32],
    tol: f64,
) -> Option<String> {
    let w = frame.grid.width;
    (0..got.len()).find_map(|i| {
        let c = frame.cell_centre(i as u32 % w, i as u32 / w);
        let (a, b) = (got[i] as usize, want[i] as usize);
        let (da, db) = ((c - p[a]).length_squared(), (c - p[b]).length_squared());
        (a != b && (da - db).abs() > tol * da.max(db))
            .then(|| format!("cell {i}: got agent {a} (d2 {da}), want {b} (d2 {db})"))
    })
}

#[test]
fn per_cell_labels_are_exact_on_degenerate_swarms() {
    let world = world10();
    let frame = Frame::new(world, Grid::new(48, 40).unwrap()).unwrap();
    for shape in Shape::ALL {
        for (n, seed) in [(30usize, 1u64), (2000, 2)] {
            let mut p = shape.positions(n, &world, 48, seed);
            // Shuffled duplicates: a later copy of an agent must never win its cells.
            let copies: Vec<DVec2> = (0..n / 10).map(|k| p[(k * 7) % n]).collect();
            p.splice(n / 3..n / 3, copies);
            let want = brute_labels(&frame, &p);
            let got = cpu::exact_labels(&frame, &p);
            if let Some(d) = first_difference(&frame, &p, &got, &want, 0.0) {
                panic!("{} N={}: {d}", shape.name(), p.len());
            }
        }
    }
}

#[test]
fn sweep_labels_are_exact_on_degenerate_swarms() {
    let world = world10();
    let frame = Frame::new(world, Grid::new(64, 50).unwrap()).unwrap();
    for shape in Shape::ALL {
        let p = shape.positions(120, &world, 64, 3);
        let want = brute_labels(&frame, &p);
        let got = sweep::runs(&frame, &p).to_labels();
        // The sweep's documented rounding: agents equally near to within 1e-12 relative.
        if let Some(d) = first_difference(&frame, &p, &got, &want, 1e-12) {
            panic!("{} N={}: {d}", shape.name(), p.len());
        }
    }
}

/// The case of the issue through the engine (54 s before the k-d tree): every cell goes to
/// the lowest of 1e5 coincident agents, and a second point's group keeps its lowest index.
#[test]
fn a_hundred_thousand_coincident_agents() {
    let world = world10();
    let mut engine = cpu_engine(world, Grid::new(256, 256).unwrap());
    let density = Density::parse("uniform", &world).unwrap();
    let (a, b) = (DVec2::new(3.3, 4.4), DVec2::new(7.0, 6.0));
    let p: Vec<DVec2> = (0..100_000)
        .map(|k| if k % 3 == 2 { b } else { a })
        .collect();
    let stats = engine.integrate(&density, 0.0, &p).unwrap();
    let labels = stats.labels.unwrap();
    let frame = Frame::new(world, Grid::new(256, 256).unwrap()).unwrap();
    let want = brute_labels(&frame, &[a, b]);
    for (got, want) in labels.iter().zip(&want) {
        assert_eq!(*got, [0, 2][*want as usize]);
    }
    assert_eq!(stats.agents[0].cells + stats.agents[2].cells, 256 * 256);
    assert!(stats.agents[3..].iter().all(|a| a.empty && a.cells == 0));
}
