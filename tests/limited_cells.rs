//! The engine with a limited range and with obstacles (layer 3 of issue 12), on the CPU:
//! r-limited labels, masses, uncovered mass and neighbour pairs exact against brute force
//! without obstacles; with obstacles, blocked cells unowned and massless, mass conserved,
//! cells separated by a wall not neighbours; bad ranges refused with a typed error.

mod common;
#[path = "common/swarms.rs"]
mod swarms;

use common::rng;
use glam::DVec2;
use rand::Rng;
use swarmcover::labels::NO_LABEL;
use swarmcover::obstacles::Obstacles;
use swarmcover::{Backend, CellStats, Density, Engine, EngineConfig, Error, Frame, Grid, World};
use swarms::Shape as Swarm;

fn world() -> World {
    World::new(0.0, 0.0, 10.0, 10.0).unwrap()
}

fn engine(grid: Grid, obstacles: Option<&str>, range: Option<f64>) -> Engine {
    let o = obstacles.map(|s| Obstacles::parse(s, &world()).unwrap());
    Engine::new(
        EngineConfig::new(world(), grid)
            .backend(Backend::Cpu)
            .obstacles(o)
            .range(range)
            .read_labels(true),
    )
    .unwrap()
}

/// Brute-force r-limited labels: the nearest agent (ties to the lower index) when within
/// `r`, else nobody.
fn brute(frame: &Frame, p: &[DVec2], r: f64) -> Vec<u32> {
    let w = frame.grid.width;
    (0..frame.grid.cells() as u32)
        .map(|c| {
            let q = frame.cell_centre(c % w, c / w);
            let mut best = (f64::INFINITY, NO_LABEL);
            for (k, a) in p.iter().enumerate() {
                let d = (q - *a).length_squared();
                if d < best.0 {
                    best = (d, k as u32);
                }
            }
            if best.0 <= r * r {
                best.1
            } else {
                NO_LABEL
            }
        })
        .collect()
}

fn pairs(labels: &[u32], w: usize) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for (c, &a) in labels.iter().enumerate() {
        let right = (c % w + 1 < w).then(|| labels[c + 1]);
        let up = labels.get(c + w).copied();
        for b in [right, up].into_iter().flatten() {
            if a != b && a != NO_LABEL && b != NO_LABEL {
                out.push((a.min(b), a.max(b)));
            }
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

#[test]
fn range_limited_cells_equal_brute_force() {
    let density = Density::parse("gauss:cx=4,cy=6,sigma2=4 + uniform:value=0.1", &world()).unwrap();
    let grid = Grid::new(64, 48).unwrap();
    let frame = Frame::new(world(), grid).unwrap();
    let psi = density.at(0.0).sample_grid(&frame);
    let mut r = rng(7);
    for swarm in Swarm::ALL {
        // 200 agents on a 64-wide grid: more agents than the grid has columns.
        for (n, range) in [
            (1usize, 2.5),
            (7, 1.3),
            (40, 0.6),
            (40, 100.0),
            (200, 0.6),
            (200, 100.0),
        ] {
            let p = swarm.positions(n, &world(), 64, r.random());
            let stats = engine(grid, None, Some(range))
                .integrate(&density, 0.0, &p)
                .unwrap();
            let want = brute(&frame, &p, range);
            let got = stats.labels.clone().unwrap();
            assert_eq!(got, want, "{} n={n} r={range}", swarm.name());
            let mut mass = vec![0.0; n];
            let mut uncovered = 0.0;
            for (c, &l) in want.iter().enumerate() {
                match l {
                    NO_LABEL => uncovered += psi[c] * frame.cell_area(),
                    l => mass[l as usize] += psi[c] * frame.cell_area(),
                }
            }
            for (k, a) in stats.agents.iter().enumerate() {
                assert!(
                    (a.mass - mass[k]).abs() <= 1e-9 * mass[k].max(1.0),
                    "agent {k}"
                );
            }
            assert!((stats.uncovered_mass - uncovered).abs() <= 1e-9 * uncovered.max(1.0));
            assert_eq!(
                stats.neighbours,
                pairs(&want, 64),
                "{} n={n} r={range}",
                swarm.name()
            );
        }
    }
}

fn check_obstacle_invariants(stats: &CellStats, engine: &Engine, psi: &[f64], frame: &Frame) {
    let mask = engine.mask().unwrap().blocked_cells().to_vec();
    let labels = stats.labels.as_ref().unwrap();
    let mut free_mass = 0.0;
    for (c, &l) in labels.iter().enumerate() {
        if mask[c] {
            assert_eq!(l, NO_LABEL, "blocked cell {c} has an owner");
        } else {
            free_mass += psi[c] * frame.cell_area();
        }
    }
    let covered = stats.total_mass + stats.uncovered_mass;
    assert!(
        (covered - free_mass).abs() <= 1e-9 * free_mass,
        "{covered} vs {free_mass}"
    );
}

#[test]
fn obstacles_own_nothing_and_separate_neighbours() {
    let density = Density::parse("uniform", &world()).unwrap();
    let grid = Grid::new(40, 40).unwrap();
    let frame = Frame::new(world(), grid).unwrap();
    let psi = density.at(0.0).sample_grid(&frame);
    // A wall across the whole world: the two sides are never neighbours.
    let p = [
        DVec2::new(2.0, 5.0),
        DVec2::new(8.0, 5.0),
        DVec2::new(8.0, 1.0),
    ];
    let mut e = engine(grid, Some("rect:x0=4.6,y0=0,x1=5.4,y1=10"), None);
    let s = e.integrate(&density, 0.0, &p).unwrap();
    check_obstacle_invariants(&s, &e, &psi, &frame);
    assert_eq!(s.neighbours, vec![(1, 2)]);
    assert_eq!(s.uncovered_mass, 0.0);
    // The left agent owns the whole left side: 18 columns of 40 cells.
    assert_eq!(s.agents[0].cells, 18 * 40);
    // With a door the cells meet through it; with a range, agents far apart do not meet.
    let mut e = engine(grid, Some("rect:x0=4.6,y0=0,x1=5.4,y1=7"), None);
    let s = e.integrate(&density, 0.0, &p).unwrap();
    check_obstacle_invariants(&s, &e, &psi, &frame);
    assert!(s.neighbours.contains(&(0, 1)), "{:?}", s.neighbours);
    let mut e = engine(grid, Some("rect:x0=4.6,y0=0,x1=5.4,y1=7"), Some(1.5));
    let s = e.integrate(&density, 0.0, &p).unwrap();
    check_obstacle_invariants(&s, &e, &psi, &frame);
    assert!(s.neighbours.is_empty(), "{:?}", s.neighbours);
    assert!(s.uncovered_mass > 0.0);
    // An agent inside the wall owns nothing; its cell is empty and it keeps its position.
    let q = [DVec2::new(5.0, 3.0), DVec2::new(2.0, 3.0)];
    let s = e.integrate(&density, 0.0, &q).unwrap();
    assert!(s.agents[0].empty && s.agents[0].cells == 0 && s.agents[0].centroid == q[0]);
}

#[test]
fn auto_picks_the_cpu_and_bad_ranges_are_refused() {
    let grid = Grid::new(16, 16).unwrap();
    let o = Obstacles::parse("disc:cx=5,cy=5,r=1", &world()).unwrap();
    // The GPU backend takes obstacles and ranges (tests/geodesic_gpu.rs), or says it has
    // no adapter.
    for config in [
        EngineConfig::new(world(), grid).obstacles(Some(o.clone())),
        EngineConfig::new(world(), grid).range(Some(2.0)),
    ] {
        match Engine::new(config.backend(Backend::Gpu)) {
            Ok(e) => assert!(e.adapter().is_some()),
            Err(e) => assert!(matches!(e, Error::NoAdapter { .. }), "{e:?}"),
        }
    }
    // Auto picks the CPU.
    let e = Engine::new(EngineConfig::new(world(), grid).obstacles(Some(o))).unwrap();
    assert!(e.adapter().is_none() && e.mask().is_some());
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let e = Engine::new(
            EngineConfig::new(world(), grid)
                .backend(Backend::Cpu)
                .range(Some(bad)),
        );
        assert!(
            matches!(e, Err(Error::Input(ref m)) if m.contains("range")),
            "{bad}: {e:?}"
        );
    }
    let all = Obstacles::parse("rect:x0=-1,y0=-1,x1=11,y1=11", &world()).unwrap();
    let e = Engine::new(EngineConfig::new(world(), grid).obstacles(Some(all)));
    assert!(
        matches!(e, Err(Error::InvalidObstacles(ref m)) if m.contains("no free space")),
        "{e:?}"
    );
}
