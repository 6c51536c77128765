//! Invariants of the integrals that hold on every backend.

mod common;

use common::*;
use glam::DVec2;
use swarmcover::{Density, Engine, Error, Frame, Grid, LabelMethod, World};

/// The CPU engine and, where an adapter exists, GPU engines with exact and JFA labels.
/// How far an engine's centroid may lie from the exact one (m): the CPU's f64 rounding, or
/// the GPU's compact read-back (a fixed-point mean, `2^-(shift+1)` cells per axis; see
/// `swarmcover::integrals::compact`).
fn centroid_tolerance(name: &str, frame: &Frame, exact: f64) -> f64 {
    if name == "cpu" {
        return exact;
    }
    use swarmcover::integrals::compact::fix_shift;
    let cell = frame.cell_size();
    let axis = |side: u32, d: f64| d * 2f64.powi(-(fix_shift(side) as i32 + 1));
    exact
        + DVec2::new(
            axis(frame.grid.width, cell.x),
            axis(frame.grid.height, cell.y),
        )
        .length()
}

fn engines(world: World, grid: Grid) -> Vec<(&'static str, Engine)> {
    let mut out = vec![("cpu", cpu_engine(world, grid))];
    if let Some(e) = gpu_engine_if_any(world, grid, LabelMethod::Exact) {
        out.push(("gpu-exact", e));
    }
    if let Some(e) = gpu_engine_if_any(world, grid, LabelMethod::Jfa(Default::default())) {
        out.push(("gpu-jfa", e));
    }
    out
}

fn masses_sum_to_the_total_and_to_the_density_integral() {
    let world = world10();
    let grid = Grid::new(257, 129).unwrap();
    let frame = Frame::new(world, grid).unwrap();
    let density =
        Density::parse("gauss:cx=3,cy=4,sigma2=2,w=5 + uniform:value=0.1", &world).unwrap();
    let integral: f64 = density.at(0.0).sample_grid(&frame).iter().sum::<f64>() * frame.cell_area();
    let positions = random_positions(&mut rng(4), &world, 100);
    for (name, mut e) in engines(world, grid) {
        let s = e.integrate(&density, 0.0, &positions).unwrap();
        let sum: f64 = s.agents.iter().map(|a| a.mass).sum();
        assert_eq!(sum, s.total_mass, "{name}");
        assert!(
            rel(s.total_mass, integral) < 1e-5,
            "{name}: {} vs {integral}",
            s.total_mass
        );
        let cells: u32 = s.agents.iter().map(|a| a.cells).sum();
        assert_eq!(cells as usize, grid.cells(), "{name}");
        let cost: f64 = s.agents.iter().map(|a| a.cost).sum();
        assert_eq!(cost, s.total_cost, "{name}");
    }
}

fn uniform_density_on_a_lattice_gives_the_lattice_cell_centres() {
    let world = world10();
    let grid = Grid::new(64, 64).unwrap();
    // A 4 x 4 lattice: each agent's cell is a 16 x 16 block whose centroid is the agent itself.
    let positions: Vec<DVec2> = (0..16)
        .map(|k| DVec2::new(1.25 + 2.5 * (k % 4) as f64, 1.25 + 2.5 * (k / 4) as f64))
        .collect();
    for (name, mut e) in engines(world, grid) {
        let s = e
            .integrate(&Density::uniform(2.0).unwrap(), 0.0, &positions)
            .unwrap();
        let tol = centroid_tolerance(name, &Frame::new(world, grid).unwrap(), 1e-12);
        for (a, p) in s.agents.iter().zip(&positions) {
            assert_eq!(a.cells, 256, "{name}");
            assert!(
                (a.centroid - *p).length() < tol,
                "{name}: {:?} vs {p:?}",
                a.centroid
            );
            assert!(rel(a.mass, 2.0 * 6.25) < 1e-9, "{name}: mass {}", a.mass);
            // Cost of a 2.5 m square about its centre, sampled at cell centres.
            let h = 2.5 / 16.0;
            let mean_sq: f64 = (0..16)
                .map(|i| ((i as f64 + 0.5) * h - 1.25).powi(2))
                .sum::<f64>()
                / 16.0;
            assert!(
                rel(a.cost, 2.0 * 6.25 * 2.0 * mean_sq) < 1e-9,
                "{name}: cost {}",
                a.cost
            );
        }
    }
}

fn permuting_agents_permutes_results() {
    let world = world10();
    let grid = Grid::new(128, 96).unwrap();
    let density =
        Density::parse("ring:cx=5,cy=5,r=3,sigma2=0.3,peak=1,floor=0.01", &world).unwrap();
    let positions = random_positions(&mut rng(8), &world, 100);
    let perm: Vec<usize> = (0..100).map(|k| (k * 37 + 11) % 100).collect();
    let permuted: Vec<DVec2> = perm.iter().map(|&k| positions[k]).collect();
    for (name, mut e) in engines(world, grid) {
        let a = e.integrate(&density, 0.0, &positions).unwrap();
        let b = e.integrate(&density, 0.0, &permuted).unwrap();
        for (slot, &k) in perm.iter().enumerate() {
            assert_eq!(b.agents[slot], a.agents[k], "{name}: agent {k}");
        }
        let mapped: std::collections::BTreeSet<(u32, u32)> = b
            .neighbours
            .iter()
            .map(|&(x, y)| {
                let (x, y) = (perm[x as usize] as u32, perm[y as usize] as u32);
                (x.min(y), x.max(y))
            })
            .collect();
        assert_eq!(mapped, a.neighbours.iter().copied().collect(), "{name}");
    }
}

fn coincident_agents_tie_to_the_lower_index() {
    let world = world10();
    let grid = Grid::new(64, 64).unwrap();
    let p = DVec2::new(3.3, 4.4);
    let positions = [DVec2::new(8.0, 8.0), p, p, DVec2::new(1.0, 9.0)];
    for (name, mut e) in engines(world, grid) {
        let s = e
            .integrate(&Density::uniform(1.0).unwrap(), 0.0, &positions)
            .unwrap();
        assert!(s.agents[1].cells > 0 && !s.agents[1].empty, "{name}");
        let twin = s.agents[2];
        assert!(
            twin.empty && twin.cells == 0 && twin.centroid == p && twin.mass == 0.0,
            "{name}: {twin:?}"
        );
    }
}

fn agents_outside_the_world_own_cells_by_true_distance() {
    let world = world10();
    let grid = Grid::new(100, 100).unwrap();
    // The bisector of (-2, 5) and (4, 5) is x = 1: the outside agent owns the ten left columns.
    let positions = [DVec2::new(-2.0, 5.0), DVec2::new(4.0, 5.0)];
    for (name, mut e) in engines(world, grid) {
        let s = e
            .integrate(&Density::uniform(1.0).unwrap(), 0.0, &positions)
            .unwrap();
        assert_eq!(s.agents[0].cells, 1000, "{name}");
        let tol = centroid_tolerance(name, &Frame::new(world, grid).unwrap(), 1e-9);
        assert!(
            (s.agents[0].centroid - DVec2::new(0.5, 5.0)).length() < tol,
            "{name}: {:?}",
            s.agents[0].centroid
        );
        assert!(
            (s.agents[1].centroid - DVec2::new(5.5, 5.0)).length() < tol,
            "{name}: {:?}",
            s.agents[1].centroid
        );
        assert_eq!(s.neighbours, vec![(0, 1)], "{name}");
    }
}

fn an_agent_far_from_all_density_is_empty_at_its_own_position() {
    let world = world10();
    let grid = Grid::new(128, 128).unwrap();
    let density = Density::parse("gauss:cx=2,cy=2,sigma2=0.1,w=1", &world).unwrap();
    let far = DVec2::new(9.5, 9.5);
    let positions = [DVec2::new(2.0, 2.0), DVec2::new(2.6, 1.8), far];
    for (name, mut e) in engines(world, grid) {
        let s = e.integrate(&density, 0.0, &positions).unwrap();
        let a = s.agents[2];
        assert!(
            a.empty && a.mass == 0.0 && a.centroid == far && a.cells > 1000,
            "{name}: {a:?}"
        );
        assert!(!s.agents[0].empty && !s.agents[1].empty, "{name}");
    }
}

fn time_windows_and_growing_rings_follow_t() {
    let world = world10();
    let grid = Grid::new(64, 64).unwrap();
    let density = Density::parse(
        "ring:cx=5,cy=5,r0=0.5,r1=4,t0=10,T=10,sigma2=0.05,from=10,until=30 + uniform:value=0.001",
        &world,
    )
    .unwrap();
    let positions = [DVec2::new(5.0, 5.0)];
    for (name, mut e) in engines(world, grid) {
        let before = e.integrate(&density, 5.0, &positions).unwrap().total_mass;
        assert!(
            rel(before, 0.1) < 1e-5,
            "{name}: only the floor before the window, got {before}"
        );
        // A ring's mass grows with its radius: 2 pi r sqrt(2 pi sigma2) for r >> sigma.
        let m15 = e.integrate(&density, 15.0, &positions).unwrap().total_mass - 0.1;
        let m25 = e.integrate(&density, 25.0, &positions).unwrap().total_mass - 0.1;
        let ring =
            |r: f64| 2.0 * std::f64::consts::PI * r * (2.0 * std::f64::consts::PI * 0.05f64).sqrt();
        assert!(
            rel(m15, ring(2.25)) < 0.02,
            "{name}: {m15} vs {}",
            ring(2.25)
        );
        assert!(rel(m25, ring(4.0)) < 0.02, "{name}: {m25} vs {}", ring(4.0));
        let after = e.integrate(&density, 30.0, &positions).unwrap().total_mass;
        assert!(rel(after, 0.1) < 1e-5, "{name}");
    }
}

fn bad_input_gets_typed_errors() {
    assert!(matches!(
        World::new(0.0, 0.0, -1.0, 5.0),
        Err(Error::InvalidWorld(_))
    ));
    assert!(matches!(
        World::new(0.0, f64::NAN, 1.0, 5.0),
        Err(Error::InvalidWorld(_))
    ));
    assert!(matches!(Grid::new(0, 5), Err(Error::InvalidGrid(_))));
    assert!(matches!(Grid::new(100_000, 5), Err(Error::InvalidGrid(_))));
    let world = world10();
    assert!(matches!(
        Density::parse("ring:cx=1", &world),
        Err(Error::InvalidDensity(_))
    ));
    assert!(
        matches!(Density::parse("gauss:cx=1,cy=1,sxx=1,sxy=2,syy=1", &world), Err(Error::InvalidDensity(m)) if m.contains("positive definite"))
    );
    assert!(matches!(
        Density::parse("uniform:value=-1", &world),
        Err(Error::InvalidDensity(_))
    ));
    for (name, mut e) in engines(world, Grid::new(16, 16).unwrap()) {
        let d = Density::uniform(1.0).unwrap();
        assert!(
            matches!(e.integrate(&d, 0.0, &[]), Err(Error::NoAgents)),
            "{name}"
        );
        let nan = [DVec2::new(1.0, 1.0), DVec2::new(f64::NAN, 2.0)];
        assert!(
            matches!(
                e.integrate(&d, 0.0, &nan),
                Err(Error::NonFiniteAgent { index: 1, .. })
            ),
            "{name}"
        );
        let inf = [DVec2::new(f64::INFINITY, 2.0)];
        assert!(
            matches!(
                e.integrate(&d, 0.0, &inf),
                Err(Error::NonFiniteAgent { index: 0, .. })
            ),
            "{name}"
        );
        assert!(
            matches!(
                e.integrate(&d, f64::NAN, &[DVec2::ONE]),
                Err(Error::NonFiniteTime(_))
            ),
            "{name}"
        );
        // The engine still works after rejected calls.
        assert_eq!(
            e.integrate(&d, 0.0, &[DVec2::ONE]).unwrap().agents[0].cells,
            256,
            "{name}"
        );
    }
}

fn large_grids_dispatch_in_2d_or_fail_naming_the_limit() {
    let world = world10();
    let positions = [
        DVec2::new(2.0, 3.0),
        DVec2::new(7.0, 7.0),
        DVec2::new(9.0, 1.0),
    ];
    let density = Density::uniform(1.0).unwrap();
    for side in [4096u32, 8192] {
        let grid = Grid::new(side, side).unwrap();
        let config = swarmcover::EngineConfig::new(world, grid).backend(swarmcover::Backend::Gpu);
        match Engine::new(config) {
            Ok(mut e) => {
                let s = e.integrate(&density, 0.0, &positions).unwrap();
                let cells: u64 = s.agents.iter().map(|a| a.cells as u64).sum();
                assert_eq!(cells, grid.cells() as u64);
                assert!(rel(s.total_mass, 100.0) < 1e-6, "{}", s.total_mass);
            }
            Err(Error::LimitExceeded {
                limit,
                needed,
                available,
                ..
            }) => {
                assert!(limit.starts_with("max_"), "{limit}");
                assert!(needed > available);
                assert!(
                    side > 4096,
                    "4096^2 must fit every adapter: {needed} > {available} ({limit})"
                );
            }
            Err(Error::NoAdapter { .. }) => {
                common::harness::skip_no_adapter("large GPU grids");
                return;
            }
            Err(e) => panic!("{side}: {e}"),
        }
    }
}

fn auto_takes_a_hardware_gpu_or_the_cpu() {
    let world = world10();
    let e = Engine::new(swarmcover::EngineConfig::new(
        world,
        Grid::new(8, 8).unwrap(),
    ))
    .unwrap();
    let hardware = swarmcover::gpu::list_adapters().iter().any(|a| !a.software);
    if !swarmcover::gpu::adapter_chosen_by_env() {
        assert_eq!(e.adapter().is_some(), hardware, "{}", e.backend_name());
        assert!(e.adapter().is_none_or(|a| !a.software));
    }
}

fn a_lost_device_is_an_error_not_a_hang_or_panic() {
    let world = world10();
    let Some(mut e) = gpu_engine(world, Grid::new(64, 64).unwrap(), LabelMethod::Auto) else {
        return;
    };
    let d = Density::uniform(1.0).unwrap();
    let p = [DVec2::new(2.0, 2.0), DVec2::new(7.0, 7.0)];
    assert!(e.integrate(&d, 0.0, &p).is_ok());
    e.simulate_device_loss();
    let start = std::time::Instant::now();
    match e.integrate(&d, 0.0, &p) {
        Err(Error::Gpu(msg)) => assert!(!msg.is_empty()),
        other => panic!("expected a GPU error after device loss, got {other:?}"),
    }
    assert!(start.elapsed().as_secs() < 30);
}

harness_main!(
    masses_sum_to_the_total_and_to_the_density_integral,
    uniform_density_on_a_lattice_gives_the_lattice_cell_centres,
    permuting_agents_permutes_results,
    coincident_agents_tie_to_the_lower_index,
    agents_outside_the_world_own_cells_by_true_distance,
    an_agent_far_from_all_density_is_empty_at_its_own_position,
    time_windows_and_growing_rings_follow_t,
    bad_input_gets_typed_errors,
    large_grids_dispatch_in_2d_or_fail_naming_the_limit,
    auto_takes_a_hardware_gpu_or_the_cpu,
    a_lost_device_is_an_error_not_a_hang_or_panic,
);
