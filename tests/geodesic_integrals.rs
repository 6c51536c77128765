//! The geodesic step's integration by label runs (`integrals/label_runs.rs`) against the
//! per-cell f64 reference: on every shared obstacle map, geodesic labels with and without a
//! range and agents inside obstacles (they own nothing), the masses, centroids and costs
//! agree within the row-sum path's stated tolerance (`tests/cpu_paths.rs`), the uncovered
//! mass equals Psi dA over the free unowned cells (the density is sampled on blocked cells
//! too, so counting them would be far off), the cell counts are exact, and the neighbour
//! pairs from the runs equal the per-cell ones.

mod common;

use common::maps::MAPS;
use common::rng;
use glam::DVec2;
use rand::Rng;
use swarmcover::integrals::{cpu, label_runs, rows};
use swarmcover::labels::geodesic;
use swarmcover::labels::NO_LABEL;
use swarmcover::obstacles::Obstacles;
use swarmcover::{Density, Frame, Grid, World};

#[test]
fn label_runs_integrate_like_the_per_cell_reference() {
    let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
    let density = Density::parse(
        "gauss:cx=3,cy=4,sxx=1.5,sxy=0.6,syy=0.8,w=2 + uniform:value=0.05",
        &world,
    )
    .unwrap();
    let resolved = density.at(0.0);
    let (mut uncovered_seen, mut blocked_mass_seen) = (0, 0.0f64);
    for (case, &(name, spec, w, h)) in MAPS.iter().enumerate() {
        let frame = Frame::new(world, Grid::new(w, h).unwrap()).unwrap();
        let mask = Obstacles::parse(spec, &world)
            .unwrap()
            .rasterise(&frame)
            .unwrap();
        let blocked = mask.blocked_cells();
        let psi = resolved.sample_grid(&frame);
        let sums = rows::RowSums::new(&psi, w as usize);
        let bound = resolved.bound();
        let mut r = rng(case as u64 + 40);
        for (n, range) in [(1usize, None), (7, Some(2.5)), (30, None), (30, Some(1.2))] {
            // Random agents anywhere: some stand in obstacles and own no cells.
            let p: Vec<DVec2> = (0..n)
                .map(|_| DVec2::new(r.random_range(0.0..10.0), r.random_range(0.0..10.0)))
                .collect();
            let labels = geodesic::labels(&frame, &mask, &p, range).labels;
            let runs = label_runs::runs_of(&labels, w as usize);
            assert_eq!(runs.to_labels(), labels, "{name} N={n}");
            let (fast, uncovered) =
                label_runs::integrate(&frame, &sums, &psi, Some(blocked), &runs, &p, bound);
            let slow = cpu::integrate(&frame, &psi, &labels, &p, bound);
            let total: f64 = slow.iter().map(|a| a.mass).sum();
            let total_cost: f64 = slow.iter().map(|a| a.cost).sum();
            let dx = frame.cell_size().x;
            for (k, (a, b)) in fast.iter().zip(&slow).enumerate() {
                let at = format!("{name} N={n} range {range:?} agent {k}");
                common::assert_run_sums_match(a, b, (total, total_cost), dx, &at);
            }
            let unowned = |c: &usize| labels[*c] == NO_LABEL;
            let expected: f64 = (0..labels.len())
                .filter(unowned)
                .filter(|&c| !blocked[c])
                .map(|c| psi[c])
                .sum::<f64>()
                * frame.cell_area();
            let blocked_mass: f64 = (0..labels.len())
                .filter(|&c| blocked[c])
                .map(|c| psi[c])
                .sum::<f64>()
                * frame.cell_area();
            assert!(
                (uncovered - expected).abs() <= 1e-12 * (expected + total),
                "{name} N={n} range {range:?}: uncovered {uncovered} vs {expected}"
            );
            uncovered_seen += usize::from(expected > 1e-3 * total);
            blocked_mass_seen = blocked_mass_seen.max(blocked_mass / total);
            let pairs = |mut v: Vec<(u32, u32)>| {
                v.retain(|&(_, l)| l != NO_LABEL);
                v
            };
            assert_eq!(
                pairs(swarmcover::neighbours::pairs_from_runs(&runs)),
                pairs(swarmcover::neighbours::pairs(&labels, w as usize)),
                "{name} N={n} range {range:?}"
            );
        }
    }
    // The cases exercise what they claim: ranges leave mass uncovered, obstacles hold mass.
    assert!(uncovered_seen >= 6, "{uncovered_seen}");
    assert!(blocked_mass_seen > 0.02, "{blocked_mass_seen}");
}
