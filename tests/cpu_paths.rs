//! The CPU backend's two exact paths agree: row sweeps with prefix sums (small N) and the
//! per-cell bucket search with per-cell sums (large N).

mod common;

use common::*;
use swarmcover::integrals::{cpu, rows};
use swarmcover::labels::sweep;
use swarmcover::{Density, Frame, Grid, World};

#[test]
fn sweep_integrals_and_pairs_match_the_per_cell_path() {
    let world = World::new(-1.0, 0.5, 11.0, 9.5).unwrap();
    let densities = [
        "uniform",
        "ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001",
        "gauss:cx=3,cy=4,sxx=1.5,sxy=0.6,syy=0.8,w=2 + uniform:value=0.01",
    ];
    for (w, h) in [(64u32, 64u32), (257, 129), (100, 300)] {
        let frame = Frame::new(world, Grid::new(w, h).unwrap()).unwrap();
        for spec in densities {
            let density = Density::parse(spec, &world).unwrap();
            let resolved = density.at(0.0);
            let psi = resolved.sample_grid(&frame);
            let sums = rows::RowSums::new(&psi, w as usize);
            for n in [1usize, 2, 7, 100, 500] {
                let positions = random_positions(&mut rng(n as u64 * 3 + w as u64), &world, n);
                let runs = sweep::runs(&frame, &positions);
                let labels = runs.to_labels();
                let fast = rows::integrate(&frame, &sums, &runs, &positions, resolved.bound());
                let slow = cpu::integrate(&frame, &psi, &labels, &positions, resolved.bound());
                let dx = frame.cell_size().x;
                // Prefix sums cancel: a run's sums are good to ~1e-16 of its row's total.
                let total: f64 = slow.iter().map(|a| a.mass).sum();
                let total_cost: f64 = slow.iter().map(|a| a.cost).sum();
                for (k, (a, b)) in fast.iter().zip(&slow).enumerate() {
                    assert_eq!(
                        (a.cells, a.empty),
                        (b.cells, b.empty),
                        "{spec} N={n} agent {k}"
                    );
                    assert!(
                        (a.mass - b.mass).abs() <= 1e-12 * b.mass + 1e-13 * total,
                        "{spec} N={n} agent {k}: {} vs {}",
                        a.mass,
                        b.mass
                    );
                    assert!(
                        (a.centroid - b.centroid).abs().max_element() < 1e-7 * dx,
                        "{spec} N={n} agent {k}: {} vs {}",
                        a.centroid,
                        b.centroid
                    );
                    assert!(
                        (a.cost - b.cost).abs() <= 1e-9 * b.cost + 1e-12 * total_cost,
                        "{spec} N={n} agent {k}: {} vs {}",
                        a.cost,
                        b.cost
                    );
                }
                assert_eq!(
                    swarmcover::neighbours::pairs_from_runs(&runs),
                    swarmcover::neighbours::pairs(&labels, w as usize),
                    "{spec} N={n}"
                );
            }
        }
    }
}
