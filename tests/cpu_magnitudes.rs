//! Extreme numbers on the CPU backend: densities that are zero everywhere, huge or tiny,
//! worlds and agents at coordinates where f64 runs out. Each is answered with finite numbers
//! or refused with a typed error before any work, on every CPU integral path: the row sweep
//! with prefix sums (static density), the sweep with freshly sampled rows (moving density)
//! and the per-cell search (more agents than twice the grid width).

mod common;

use common::*;
use glam::DVec2;
use swarmcover::integrals::{cpu, rows};
use swarmcover::labels::sweep;
use swarmcover::world::{MAX_AGENT_REACH, MAX_WORLD_SIDE, MIN_WORLD_SIDE};
use swarmcover::{CellStats, Density, Error, Frame, Grid, World};

/// A static uniform density of `value`, and a ring in its growth phase whose floor is
/// `value` (peak 0), which the CPU backend samples row by row instead of caching.
fn densities(value: f64, world: &World) -> [(Density, f64); 2] {
    [
        (
            Density::parse(&format!("uniform:value={value:e}"), world).unwrap(),
            0.0,
        ),
        (
            Density::parse(
                &format!("ring:cx=5,cy=5,r0=0,r1=4,t0=0,T=10,sigma2=1,peak=0,floor={value:e}"),
                world,
            )
            .unwrap(),
            5.0,
        ),
    ]
}

/// Agent sets for every CPU path on a 16 x 16 grid: 3 agents (row sweep) and 40 (per cell).
fn swarms(world: &World) -> [Vec<DVec2>; 2] {
    [
        vec![
            DVec2::new(2.0, 2.0),
            DVec2::new(7.0, 6.0),
            DVec2::new(5.0, 9.0),
        ],
        random_positions(&mut rng(3), world, 40),
    ]
}

fn integrate(world: World, density: &Density, t: f64, p: &[DVec2]) -> CellStats {
    cpu_engine(world, Grid::new(16, 16).unwrap())
        .integrate(density, t, p)
        .unwrap()
}

#[test]
fn zero_density_gives_every_agent_its_own_position() {
    let world = world10();
    for (density, t) in densities(0.0, &world) {
        assert!(density.at(t).is_moving() == (t > 0.0));
        for p in swarms(&world) {
            let stats = integrate(world, &density, t, &p);
            for (a, &q) in stats.agents.iter().zip(&p) {
                assert!(a.empty, "{a:?}");
                assert_eq!((a.mass, a.cost, a.centroid), (0.0, 0.0, q), "{a:?}");
            }
            assert_eq!(stats.total_mass, 0.0);
        }
    }
}

#[test]
fn huge_and_tiny_densities_scale_the_answer_of_one() {
    let world = world10();
    // (value, relative tolerance): subnormal densities keep only their significant bits, and
    // at the smallest one only finiteness and the centroids are checked.
    for (value, tol) in [
        (1e300, 1e-12),
        (4e303, 1e-12),
        (1e-300, 1e-12),
        (1e-310, 1e-9),
        (5e-324, f64::INFINITY),
    ] {
        for ((density, t), (unit, _)) in densities(value, &world)
            .into_iter()
            .zip(densities(1.0, &world))
        {
            for p in swarms(&world) {
                let got = integrate(world, &density, t, &p);
                let want = integrate(world, &unit, t, &p);
                for (k, (a, b)) in got.agents.iter().zip(&want.agents).enumerate() {
                    let what = format!("Psi = {value:e}, N = {}, agent {k}", p.len());
                    assert!(a.mass.is_finite() && a.cost.is_finite(), "{what}: {a:?}");
                    assert_eq!((a.cells, a.empty), (b.cells, b.empty), "{what}");
                    if b.empty {
                        continue;
                    }
                    assert!(rel(a.mass, b.mass * value) < tol, "{what}: {a:?} vs {b:?}");
                    assert!(rel(a.cost, b.cost * value) < tol, "{what}: {a:?} vs {b:?}");
                    assert!(
                        (a.centroid - b.centroid).abs().max_element() < 1e-12,
                        "{what}: {a:?} vs {b:?}"
                    );
                }
            }
        }
    }
}

/// Every CPU integral path on its own, with a density whose total mass fits f64 but whose
/// row sums of Psi (4096 cells of 1e306 on a 1 m^2 world) do not.
#[test]
fn no_path_overflows_where_the_answer_fits() {
    let world = World::new(0.0, 0.0, 1.0, 1.0).unwrap();
    let frame = Frame::new(world, Grid::new(64, 64).unwrap()).unwrap();
    let p = [DVec2::new(0.25, 0.5), DVec2::new(0.75, 0.5)];
    for (density, t) in densities(1e306, &world) {
        let resolved = density.at(t);
        let bound = resolved.bound();
        let psi = resolved.sample_grid(&frame);
        let runs = sweep::runs(&frame, &p);
        let labels = runs.to_labels();
        let paths = [
            cpu::integrate(&frame, &psi, &labels, &p, bound),
            rows::integrate(&frame, &rows::RowSums::new(&psi, 64), &runs, &p, bound),
            rows::integrate_sampled(&frame, &resolved, &runs, &p, bound),
        ];
        for agents in paths {
            for (a, q) in agents.iter().zip(&p) {
                assert!(rel(a.mass, 0.5e306) < 1e-12, "{a:?}");
                assert!((a.centroid - *q).length() < 1e-12, "{a:?}");
                // A 0.5 x 1 m half about its agent: (1/12 (0.5^2 + 1)) per unit mass.
                assert!(rel(a.cost, 0.5e306 * (0.25 + 1.0) / 12.0) < 1e-3, "{a:?}");
            }
        }
    }
}

#[test]
fn densities_whose_answers_overflow_are_refused() {
    let world = world10();
    let p = [DVec2::new(2.0, 2.0), DVec2::new(7.0, 6.0)];
    for (spec, needle) in [
        ("uniform:value=1e308", "give masses beyond the largest f64"),
        (
            "uniform:value=1e308 + uniform:value=1e308",
            "add up to more than the largest f64",
        ),
        ("gauss:cx=5,cy=5,sigma2=1,w=1e308", "masses beyond"),
        ("uniform:value=1e304", "give costs beyond the largest f64"),
    ] {
        let density = Density::parse(spec, &world).unwrap();
        let err = cpu_engine(world, Grid::new(16, 16).unwrap())
            .integrate(&density, 0.0, &p)
            .unwrap_err();
        assert!(matches!(err, Error::InvalidDensity(_)), "{spec}: {err}");
        assert!(err.to_string().contains(needle), "{spec}: {err}");
    }
    // 1e304 fits with the agents in the world; 1e3 world sizes away its costs do not.
    let density = Density::parse("uniform:value=1e303", &world).unwrap();
    let mut engine = cpu_engine(world, Grid::new(16, 16).unwrap());
    assert!(engine.integrate(&density, 0.0, &p).is_ok());
    let far = [DVec2::new(2.0, 2.0), DVec2::new(1e4, 6.0)];
    assert!(engine.integrate(&density, 0.0, &far).is_err());
}

#[test]
fn agents_too_far_outside_the_world_are_refused() {
    let world = World::new(-5.0, 0.0, 5.0, 4.0).unwrap();
    let reach = MAX_AGENT_REACH * 10.0;
    let mut engine = cpu_engine(world, Grid::new(32, 16).unwrap());
    let density = Density::parse("uniform", &world).unwrap();
    // The example of the issue: squared distances tie (or overflow) in f64 at about 1e154.
    for far in [
        DVec2::new(1e154, 2.0),
        DVec2::new(2.0, -1.4e154),
        DVec2::new(5.0 + reach * 1.0001, 2.0),
        DVec2::new(0.0, -reach * 1.0001),
    ] {
        let p = [DVec2::new(1.0, 1.0), far];
        match engine.integrate(&density, 0.0, &p) {
            Err(Error::AgentTooFar { index: 1, x, y, .. }) => assert_eq!((x, y), (far.x, far.y)),
            other => panic!("{far}: {other:?}"),
        }
    }
    // Just inside the reach: answered, and on every path the near agent owns every cell.
    for n_far in [1usize, 80] {
        let mut p = vec![DVec2::new(1.0, 1.0)];
        p.extend((0..n_far).map(|k| DVec2::new(5.0 + reach * 0.999, k as f64)));
        let stats = engine.integrate(&density, 0.0, &p).unwrap();
        assert_eq!(stats.agents[0].cells, 32 * 16, "N = {}", p.len());
        assert!(stats.agents.iter().all(|a| a.mass.is_finite()));
    }
}

#[test]
fn worlds_beyond_f64_resolution_are_refused() {
    let bad = |r: swarmcover::Result<Frame>, needle: &str| {
        let err = r.unwrap_err();
        assert!(matches!(err, Error::InvalidWorld(_)), "{err}");
        assert!(err.to_string().contains(needle), "{err}");
    };
    let grid = Grid::new(256, 256).unwrap();
    let frame = |x0: f64, y0: f64, x1: f64, y1: f64| {
        World::new(x0, y0, x1, y1).and_then(|w| Frame::new(w, grid))
    };
    // Sides whose width overflows, and sides outside the accepted range.
    bad(frame(-1e308, 0.0, 1e308, 1.0), "each side must be");
    bad(
        frame(0.0, 0.0, MAX_WORLD_SIDE * 2.0, 1.0),
        "each side must be",
    );
    bad(
        frame(0.0, 0.0, MIN_WORLD_SIDE / 2.0, 1.0),
        "each side must be",
    );
    // A 10 m world 1e17 m from the origin: its cell centres would share f64 values.
    bad(frame(1e17, 0.0, 1e17 + 10.0, 10.0), "too small to resolve");
    // Resolved worlds far from the origin and at the extremes of size are accepted.
    assert!(frame(1e9, -1e9, 1e9 + 10.0, -1e9 + 10.0).is_ok());
    assert!(frame(0.0, 0.0, MAX_WORLD_SIDE, MAX_WORLD_SIDE).is_ok());
    assert!(frame(0.0, 0.0, MIN_WORLD_SIDE, MIN_WORLD_SIDE).is_ok());
}

/// The checks of a large swarm (one parallel pass) name the same first offending agent as
/// those of a small one: a non-finite position before a far one, the lower index of two,
/// and the costs' bound from the farthest agent anywhere in the swarm.
#[test]
fn large_swarms_are_checked_agent_by_agent_too() {
    let world = world10();
    let mut engine = cpu_engine(world, Grid::new(64, 64).unwrap());
    let density = Density::parse("uniform", &world).unwrap();
    let base = random_positions(&mut rng(5), &world, 200_000);
    let with = |bad: &[(usize, DVec2)]| {
        let mut p = base.clone();
        for &(k, v) in bad {
            p[k] = v;
        }
        p
    };
    let too_far = DVec2::new(1e9, 1.0);
    let nan = DVec2::new(f64::NAN, 1.0);
    let cases = [
        (vec![(150_001, too_far), (90_000, too_far)], "far 90000"),
        (vec![(190_000, nan), (120_000, too_far)], "nan 190000"),
        (
            vec![(70_000, DVec2::new(1.0, f64::INFINITY)), (199_999, nan)],
            "nan 70000",
        ),
    ];
    for (bad, want) in cases {
        let got = match engine.integrate(&density, 0.0, &with(&bad)).unwrap_err() {
            Error::AgentTooFar { index, .. } => format!("far {index}"),
            Error::NonFiniteAgent { index, .. } => format!("nan {index}"),
            other => panic!("{want}: {other}"),
        };
        assert_eq!(got, want);
    }
    // 1e303 fits with every agent in the world, not with one of them 1e3 world sizes away.
    let huge = Density::parse("uniform:value=1e303", &world).unwrap();
    assert!(engine.integrate(&huge, 0.0, &base).is_ok());
    let err = engine
        .integrate(&huge, 0.0, &with(&[(123_456, DVec2::new(1e4, 6.0))]))
        .unwrap_err();
    assert!(err.to_string().contains("costs beyond"), "{err}");
}
