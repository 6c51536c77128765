//! The CPU backend's path for spread swarms (labels and integrals in one pass in the agents'
//! spatial order, `labels::bucket_search::SpatialOrder`) against the reference: labels by
//! brute force (exact, ties to the lower index), integrals summed cell by cell from those
//! labels (`integrals::cpu::integrate`), neighbour pairs from those labels.

mod common;

use common::*;
use glam::DVec2;
use swarmcover::integrals::cpu;
use swarmcover::labels::bucket_search::SpatialOrder;
use swarmcover::{Density, Frame, Grid, World};

#[test]
fn spread_swarms_match_the_reference() {
    let world = World::new(-1.0, 0.5, 11.0, 9.5).unwrap();
    let densities = [
        "uniform",
        "ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001",
        "gauss:cx=3,cy=4,sxx=1.5,sxy=0.6,syy=0.8,w=2 + uniform:value=0.01",
    ];
    for (w, h) in [(64u32, 64u32), (97, 41)] {
        let frame = Frame::new(world, Grid::new(w, h).unwrap()).unwrap();
        let dx = frame.cell_size().x;
        // From a few agents per bucket of many cells to several agents per cell, with
        // duplicates and agents on cell centres (exact ties) and outside the world.
        for n in [300usize, 2000, 9000] {
            let mut p = random_positions(&mut rng(n as u64 + w as u64), &world, n);
            for k in 0..n / 20 {
                p[n / 2 + k] = p[k * 3];
                p[k * 5 + 1] = frame.cell_centre((k * 7) as u32 % w, (k * 3) as u32 % h);
            }
            p[n - 1] = DVec2::new(world.x0 - 3.0, world.y1 + 2.0);
            assert!(
                SpatialOrder::new(&frame, &p).is_some(),
                "{w}x{h} N={n}: the test means the spread path"
            );
            let labels = brute_labels(&frame, &p);
            let pairs = swarmcover::neighbours::pairs(&labels, w as usize);
            for spec in densities {
                let density = Density::parse(spec, &world).unwrap();
                let resolved = density.at(0.0);
                let psi = resolved.sample_grid(&frame);
                let want = cpu::integrate(&frame, &psi, &labels, &p, resolved.bound());
                let mut engine = cpu_engine(world, Grid::new(w, h).unwrap());
                let got = engine.integrate(&density, 0.0, &p).unwrap();
                assert_eq!(got.labels.as_ref(), Some(&labels), "{spec} N={n}: labels");
                assert_eq!(got.neighbours, pairs, "{spec} N={n}: neighbour pairs");
                let total: f64 = want.iter().map(|a| a.mass).sum();
                // The totals, summed by the bands in their order (with the agents finished
                // again after cells kept aside traded in), against the results' own sums.
                let (mass, cost) = got
                    .agents
                    .iter()
                    .fold((0.0, 0.0), |(m, c), a| (m + a.mass, c + a.cost));
                assert!(
                    (got.total_mass - mass).abs() <= 1e-13 * mass,
                    "{spec} N={n}: total mass {} vs {mass}",
                    got.total_mass
                );
                assert!(
                    (got.total_cost - cost).abs() <= 1e-13 * cost,
                    "{spec} N={n}: total cost {} vs {cost}",
                    got.total_cost
                );
                for (k, (a, b)) in got.agents.iter().zip(&want).enumerate() {
                    assert_eq!(
                        (a.cells, a.empty),
                        (b.cells, b.empty),
                        "{spec} N={n} agent {k}"
                    );
                    assert!(
                        (a.mass - b.mass).abs() <= 1e-13 * b.mass + 1e-15 * total,
                        "{spec} N={n} agent {k}: mass {} vs {}",
                        a.mass,
                        b.mass
                    );
                    assert!(
                        (a.centroid - b.centroid).abs().max_element() <= 1e-10 * dx,
                        "{spec} N={n} agent {k}: centroid {} vs {}",
                        a.centroid,
                        b.centroid
                    );
                    assert!(
                        (a.cost - b.cost).abs() <= 1e-12 * b.cost + 1e-300,
                        "{spec} N={n} agent {k}: cost {} vs {}",
                        a.cost,
                        b.cost
                    );
                }
            }
        }
    }
}

/// Every pair of labels meeting across a cell side, by a plain set (independent of
/// `swarmcover::neighbours`).
fn plain_pairs(labels: &[u32], w: usize) -> Vec<(u32, u32)> {
    let mut set = std::collections::BTreeSet::new();
    for (c, &a) in labels.iter().enumerate() {
        let right = (c % w + 1 < w).then(|| labels[c + 1]);
        let below = labels.get(c + w).copied();
        for b in right.into_iter().chain(below).filter(|&b| b != a) {
            set.insert((a.min(b), a.max(b)));
        }
    }
    set.into_iter().collect()
}

/// A 256 m world of 256^2 cells with a peaked density, a small spread swarm and a cluster
/// with a few agents spread around it (seeded from `seed`).
struct Mixed {
    world: World,
    grid: Grid,
    frame: Frame,
    density: Density,
    small: Vec<DVec2>,
    cluster: Vec<DVec2>,
}

fn mixed(seed: u64) -> Mixed {
    let world = World::new(0.0, 0.0, 256.0, 256.0).unwrap();
    let grid = Grid::new(256, 256).unwrap();
    let density = Density::parse(
        "gauss:cx=100,cy=140,sxx=900,sxy=0,syy=600,w=1e4 + uniform:value=0.01",
        &world,
    )
    .unwrap();
    let mut cluster = random_positions(
        &mut rng(seed + 2),
        &World::new(10.0, 10.0, 20.0, 20.0).unwrap(),
        5_000,
    );
    cluster.extend(random_positions(&mut rng(seed + 3), &world, 600));
    Mixed {
        world,
        grid,
        frame: Frame::new(world, grid).unwrap(),
        density,
        small: random_positions(&mut rng(seed + 1), &world, 3_000),
        cluster,
    }
}

/// Sizes where the step's sorts and scatters run in parallel (tens of thousands of agents,
/// a hundred thousand neighbour pairs), and one engine reusing its per-agent buffers across
/// swarms of other sizes and shapes: each step equals a fresh engine's bit for bit, and the
/// large swarm's labels and pairs equal the exact row-by-row search's.
#[test]
fn large_spread_swarms_reuse_buffers_exactly() {
    let Mixed {
        world,
        grid,
        frame,
        density,
        small,
        cluster,
    } = mixed(7);
    let large = random_positions(&mut rng(7), &world, 60_000);
    let mut reused = cpu_engine(world, grid);
    for (name, p) in [
        ("large", &large),
        ("small", &small),
        ("cluster", &cluster),
        ("large again", &large),
    ] {
        let got = reused.integrate(&density, 0.0, p).unwrap();
        let fresh = cpu_engine(world, grid).integrate(&density, 0.0, p).unwrap();
        assert_eq!(
            got, fresh,
            "{name}: a reused engine differs from a fresh one"
        );
        if std::ptr::eq(p, &large) {
            assert!(
                SpatialOrder::new(&frame, p).is_some(),
                "the test means the spread path"
            );
            let labels = swarmcover::labels::bucket_search::row_labels(&frame, p);
            assert_eq!(got.labels.as_ref(), Some(&labels), "{name}: labels");
            let pairs = plain_pairs(&labels, 256);
            assert!(
                pairs.len() > 100_000,
                "{} pairs: the test means the parallel sort",
                pairs.len()
            );
            assert_eq!(got.neighbours, pairs, "{name}: neighbour pairs");
            assert_eq!(
                got.agents.iter().map(|a| a.cells as usize).sum::<usize>(),
                grid.cells()
            );
        }
    }
}

/// The spread step's totals are summed by its bands in a fixed order, so a pool of one
/// thread and one of two give the same bits, near the sums of the results.
#[test]
fn spread_totals_do_not_depend_on_the_thread_count() {
    let Mixed {
        world,
        grid,
        frame,
        density,
        ..
    } = mixed(11);
    let p = random_positions(&mut rng(11), &world, 60_000);
    assert!(SpatialOrder::new(&frame, &p).is_some());
    let step = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            cpu_engine(world, grid)
                .integrate(&density, 0.0, &p)
                .unwrap()
        })
    };
    let (one, two) = (step(1), step(2));
    assert_eq!(one, two, "one thread against two");
    let mass: f64 = one.agents.iter().map(|a| a.mass).sum();
    let cost: f64 = one.agents.iter().map(|a| a.cost).sum();
    assert!((one.total_mass - mass).abs() <= 1e-13 * mass);
    assert!((one.total_cost - cost).abs() <= 1e-13 * cost);
}

/// Costs off on the CPU, on every path (row sweep, spread, clustered, and a batch of
/// worlds): every cost and the total are 0, and everything else equals the costs-on step's
/// bit for bit (the spread path then does not sum costs at all).
#[test]
fn costs_off_are_zero_and_change_nothing_else() {
    let world = World::new(0.0, 0.0, 64.0, 64.0).unwrap();
    let grid = Grid::new(128, 128).unwrap();
    let frame = Frame::new(world, grid).unwrap();
    let density = Density::parse(
        "gauss:cx=20,cy=30,sigma2=200,w=50 + uniform:value=0.1",
        &world,
    )
    .unwrap();
    let spread = random_positions(&mut rng(21), &world, 9_000);
    let mut cluster = random_positions(
        &mut rng(22),
        &World::new(5.0, 5.0, 9.0, 9.0).unwrap(),
        2_000,
    );
    cluster.extend(random_positions(&mut rng(23), &world, 100));
    let few = random_positions(&mut rng(24), &world, 40);
    assert!(
        SpatialOrder::new(&frame, &spread).is_some()
            && SpatialOrder::new(&frame, &cluster).is_none()
    );
    let config = |costs: bool| {
        swarmcover::EngineConfig::new(world, grid)
            .backend(swarmcover::Backend::Cpu)
            .costs(costs)
    };
    let off_of = |mut s: swarmcover::CellStats| {
        assert!(s.total_cost > 0.0 && s.agents.iter().any(|a| a.cost > 0.0));
        s.agents.iter_mut().for_each(|a| a.cost = 0.0);
        s.total_cost = 0.0;
        s
    };
    let mut on = swarmcover::Engine::new(config(true)).unwrap();
    let mut off = swarmcover::Engine::new(config(false)).unwrap();
    for (name, p) in [("spread", &spread), ("cluster", &cluster), ("few", &few)] {
        let want = off_of(on.integrate(&density, 0.0, p).unwrap());
        assert_eq!(off.integrate(&density, 0.0, p).unwrap(), want, "{name}");
    }
    let steps: Vec<swarmcover::WorldStep<'_>> = [&spread, &few]
        .iter()
        .enumerate()
        .map(|(w, p)| swarmcover::WorldStep {
            world: w,
            density: &density,
            t: 0.0,
            positions: p,
        })
        .collect();
    let batch = |costs| {
        swarmcover::BatchEngine::new(config(costs), 2)
            .unwrap()
            .integrate(&steps)
            .unwrap()
    };
    let want: Vec<_> = batch(true).into_iter().map(off_of).collect();
    assert_eq!(batch(false), want, "batch");
}

/// `Engine::integrate_into` chained through one `CellStats` across swarms of other sizes and
/// paths equals a fresh engine's `integrate` bit for bit, writes over the last spread step's
/// results in place (the same memory), and leaves `stats` as it was when it refuses. The
/// 120 000 agents put the step's per-agent buffers above the huge-page threshold (4 MB).
#[test]
fn integrate_into_reuses_results_exactly() {
    let Mixed {
        world,
        grid,
        frame,
        density,
        small,
        cluster,
    } = mixed(31);
    let large = random_positions(&mut rng(31), &world, 120_000);
    let moved: Vec<DVec2> = large.iter().map(|&p| p + DVec2::new(0.25, 0.0)).collect();
    assert!(
        SpatialOrder::new(&frame, &large).is_some()
            && SpatialOrder::new(&frame, &cluster).is_none()
    );
    let mut engine = cpu_engine(world, grid);
    let mut stats = swarmcover::CellStats::default();
    let mut last_spread: Option<*const swarmcover::AgentCell> = None;
    for (name, p) in [
        ("large", &large),
        ("moved", &moved),
        ("small", &small),
        ("cluster", &cluster),
        ("large again", &large),
    ] {
        engine.integrate_into(&density, 0.0, p, &mut stats).unwrap();
        let fresh = cpu_engine(world, grid).integrate(&density, 0.0, p).unwrap();
        assert_eq!(
            stats, fresh,
            "{name}: integrate_into differs from integrate"
        );
        if name == "moved" {
            assert_eq!(
                Some(stats.agents.as_ptr()),
                last_spread,
                "{name}: the spread step wrote into a new vector"
            );
            let labels = swarmcover::labels::bucket_search::row_labels(&frame, p);
            assert_eq!(stats.labels.as_ref(), Some(&labels), "{name}: labels");
            // The sums against the cell-by-cell reference, in input order (the results'
            // parallel write-back from the spatial order).
            let resolved = density.at(0.0);
            let psi = resolved.sample_grid(&frame);
            let want = cpu::integrate(&frame, &psi, &labels, p, resolved.bound());
            for (k, (a, b)) in stats.agents.iter().zip(&want).enumerate() {
                assert_eq!((a.cells, a.empty), (b.cells, b.empty), "agent {k}");
                assert!((a.mass - b.mass).abs() <= 1e-12 * b.mass, "agent {k}: mass");
                assert!(
                    (a.centroid - b.centroid).abs().max_element() <= 1e-9,
                    "agent {k}"
                );
            }
        }
        last_spread = Some(stats.agents.as_ptr());
    }
    let before = stats.clone();
    let mut bad = small.clone();
    bad[17] = DVec2::new(f64::NAN, 1.0);
    assert!(matches!(
        engine.integrate_into(&density, 0.0, &bad, &mut stats),
        Err(swarmcover::Error::NonFiniteAgent { index: 17, .. })
    ));
    assert_eq!(stats, before, "a refused step changed the results");
}
