//! The CPU backend's exact paths agree: row sweeps with prefix sums (small N, cached
//! density), row sweeps with per-run sums of freshly sampled rows (small N, moving density)
//! and the per-cell bucket search with per-cell sums (large N).

mod common;

use common::*;
use swarmcover::integrals::{cpu, rows};
use swarmcover::labels::sweep;
use swarmcover::{Density, Frame, Grid, World};

#[test]
fn sweep_integrals_and_pairs_match_the_per_cell_path() {
    let world = World::new(-1.0, 0.5, 11.0, 9.5).unwrap();
    // (density, time): the growing ring is mid-growth at 3 s.
    let densities = [
        ("uniform", 0.0),
        ("ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001", 0.0),
        (
            "ring:cx=5,cy=5,r0=0.2,r1=3.5,t0=0,T=10,sigma2=0.05,peak=1,floor=0.001",
            3.0,
        ),
        (
            "gauss:cx=3,cy=4,sxx=1.5,sxy=0.6,syy=0.8,w=2 + uniform:value=0.01",
            0.0,
        ),
    ];
    for (w, h) in [(64u32, 64u32), (257, 129), (100, 300)] {
        let frame = Frame::new(world, Grid::new(w, h).unwrap()).unwrap();
        for (spec, t) in densities {
            let density = Density::parse(spec, &world).unwrap();
            let resolved = density.at(t);
            let psi = resolved.sample_grid(&frame);
            let sums = rows::RowSums::new(&psi, w as usize);
            for n in [1usize, 2, 7, 100, 500] {
                let positions = random_positions(&mut rng(n as u64 * 3 + w as u64), &world, n);
                let runs = sweep::runs(&frame, &positions);
                let labels = runs.to_labels();
                let bound = resolved.bound();
                let fast = rows::integrate(&frame, &sums, &runs, &positions, bound);
                let fresh = rows::integrate_sampled(&frame, &resolved, &runs, &positions, bound);
                let slow = cpu::integrate(&frame, &psi, &labels, &positions, bound);
                let dx = frame.cell_size().x;
                // Prefix sums cancel: a run's sums are good to ~1e-16 of its row's total.
                let total: f64 = slow.iter().map(|a| a.mass).sum();
                let total_cost: f64 = slow.iter().map(|a| a.cost).sum();
                let paths = fast.iter().zip(&slow).chain(fresh.iter().zip(&slow));
                for (k, (a, b)) in paths.enumerate() {
                    let k = k % n;
                    let at = format!("{spec} N={n} agent {k}");
                    assert_run_sums_match(a, b, (total, total_cost), dx, &at);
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

#[test]
fn only_a_ring_in_its_growth_phase_is_moving() {
    let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
    let grow = "ring:cx=5,cy=5,r0=0.2,r1=3.5,t0=2,T=10,sigma2=0.05,peak=1,floor=0.001";
    let density = Density::parse(grow, &world).unwrap();
    for (t, moving) in [
        (0.0, false),
        (2.0, true),
        (7.0, true),
        (12.0, false),
        (50.0, false),
    ] {
        assert_eq!(density.at(t).is_moving(), moving, "t = {t}");
    }
    let windowed = Density::parse(&format!("{grow},from=0,until=5"), &world).unwrap();
    assert!(windowed.at(4.0).is_moving());
    assert!(!windowed.at(6.0).is_moving(), "inactive terms do not move");
    let fixed = Density::parse("ring:cx=5,cy=5,r=3,sigma2=0.05,peak=1,floor=0", &world).unwrap();
    assert!(!fixed.at(1.0).is_moving());
}
