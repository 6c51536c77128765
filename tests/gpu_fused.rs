//! The reduction fused into the exact labelling (`shaders/certify_fused.wgsl`:
//! `certify_fused`, `brute_fused`, `queued_moments`) against the separate reduction pass and
//! the integer twin, and the density fused in as well (`certify_fused_density`,
//! `brute_fused_density`) against the density pass, the integer twin and the CPU backend, on
//! random and adversarial swarms, with the queued cells' passes exercised; and the grid
//! traffic a step reports (`TransferCounts::grid_passes`, `grid_bytes`) for each plan.

mod common;
#[path = "common/swarms.rs"]
mod swarms;

use common::*;
use swarmcover::density::ImageField;
use swarmcover::gpu::shader;
use swarmcover::{
    Backend, Density, Engine, EngineConfig, Frame, Grid, LabelMethod, Radius, Ring, Term, World,
};
use swarms::Shape;

/// A GPU engine with exact labels (brute force for N <= 32, the tree query above) and the
/// label grid read back, fused or not (with the density fused in where the step can).
fn engine(world: World, grid: Grid, fused: bool, neighbours: bool) -> Option<Engine> {
    engine_with(world, grid, fused, true, neighbours)
}

/// [`engine`], choosing whether the density may be fused in too.
fn engine_with(
    world: World,
    grid: Grid,
    fused: bool,
    fused_density: bool,
    neighbours: bool,
) -> Option<Engine> {
    let config = EngineConfig::new(world, grid)
        .backend(Backend::Gpu)
        .labels(LabelMethod::Auto)
        .read_labels(true)
        .neighbours(neighbours)
        .fused_reduction(fused)
        .fused_density(fused_density);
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
    (density, t): (&Density, f64),
    stats: &swarmcover::CellStats,
    positions: &[glam::DVec2],
    what: &str,
) {
    // The density pass's Psi: the twin's sums over it equal a fused evaluation's only if
    // the fused pass evaluated the same bits.
    let psi = gpu.sample_density(density, t).unwrap();
    let labels = stats.labels.as_ref().unwrap();
    let exact = twin::fixed_cells(frame, &psi, labels, positions, density.at(t).bound());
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
        assert_twin(&frame, &mut fused, (&density, 0.0), &a, &positions, &what);
        queued[0] += u64::from(q[0]);
        queued[1] += u64::from(q[1]);
    }
    // The passes over queued cells ran: ties sent cells to the exact pass, and the tiny
    // budget to the fallback.
    assert!(queued[0] > 0 && queued[1] > 0, "queued cells {queued:?}");
}

/// Densities that change with t, so that every step evaluates them: a growing ring over a
/// Gaussian, and a growing ring over an image (bilinear texel reads, one plane).
fn moving_densities(world: World) -> Vec<(&'static str, Density)> {
    let ring = Ring {
        centre: glam::DVec2::new(4.0, 6.0),
        radius: Radius::Growing {
            r0: 0.5,
            r1: 4.5,
            t0: 0.0,
            duration: 100.0,
        },
        sigma2: 0.3,
        peak: 1.0,
        floor: 0.01,
    };
    // A 19 x 11 image: a gradient with a bright block, stretched over the world.
    let (w, h) = (19u32, 11u32);
    let lum = (0..w * h)
        .map(|k| {
            let (u, v) = (k % w, k / w);
            0.05 + 0.04 * u as f32 + if u < 6 && v > 6 { 0.5 } else { 0.0 }
        })
        .collect();
    let image = ImageField::from_luminance(w, h, lum, 1.5, world).unwrap();
    let gauss = Density::parse("gauss:cx=3,cy=6,sigma2=2,w=1", &world).unwrap();
    let with = |other: swarmcover::Shape| {
        Density::new(vec![
            Term::always(swarmcover::Shape::Ring(ring)),
            Term::always(other),
        ])
        .unwrap()
    };
    vec![
        ("ring + gauss", with(gauss.terms()[0].shape.clone())),
        ("ring + image", with(swarmcover::Shape::Image(image))),
    ]
}

/// Whether the tree query's first pass can evaluate the density on this engine's device.
fn tree_takes_density(gpu: &Engine) -> bool {
    gpu.gpu_context()
        .unwrap()
        .limits
        .max_storage_buffers_per_shader_stage
        >= shader::CERTIFY_FUSED_DENSITY_STORAGE_BUFFERS
}

fn fused_density_equals_the_density_pass_the_twin_and_the_cpu() {
    let world = world10();
    let grid = Grid::new(56, 40).unwrap();
    let frame = Frame::new(world, grid).unwrap();
    // Against the density pass with the reduction fused (which the test above pins to the
    // separate reduction pass bit for bit).
    let (Some(mut fused), Some(mut pass)) = (
        engine_with(world, grid, true, true, false),
        engine_with(world, grid, true, false, false),
    ) else {
        return;
    };
    let mut cpu = cpu_engine(world, grid);
    let tree_inline = tree_takes_density(&fused);
    // Clusters, duplicates, agents on curves and on grid points; brute force (N = 5) and the
    // tree query (N = 300); a budget of 3 sends most cells to the fallback, whose queued
    // cells read the Psi the first pass wrote.
    let mut cases: Vec<(Shape, usize, Option<u32>)> = Vec::new();
    for shape in [
        Shape::Random,
        Shape::Clusters,
        Shape::Coincident,
        Shape::Ring,
        Shape::Lattice,
    ] {
        cases.push((shape, 300, None));
        cases.push((shape, 5, None));
    }
    cases.push((Shape::Random, 300, Some(3)));
    cases.push((Shape::Lattice, 5, Some(3)));
    let mut queued = [0u64; 2];
    for (name, density) in moving_densities(world) {
        for (c, &(shape, n, budget)) in cases.iter().enumerate() {
            // A new instant every case: the ring has grown, so every engine evaluates it.
            let t = 1.0 + 3.0 * c as f64;
            let what = format!("{name} at t={t}: {} N={n} budget {budget:?}", shape.name());
            let positions = shape.positions(n, &world, grid.width, 70 + c as u64);
            let budget = budget.unwrap_or(swarmcover::labels::gpu_certify::DEFAULT_BUDGET);
            fused.set_certify_budget(budget);
            pass.set_certify_budget(budget);
            let a = fused.integrate(&density, t, &positions).unwrap();
            let q = fused.label_queues().unwrap();
            let inline = n <= 32 || tree_inline;
            // Fused in: the labelling's first pass is the only pass over the grid.
            let passes = fused.last_step_transfers().unwrap().grid_passes;
            assert_eq!(passes, if inline { 1 } else { 2 }, "{what}: grid passes");
            let b = pass.integrate(&density, t, &positions).unwrap();
            assert_eq!(pass.last_step_transfers().unwrap().grid_passes, 2, "{what}");
            assert_eq!(a.labels, b.labels, "{what}: labels");
            assert_eq!(
                a.agents, b.agents,
                "{what}: fused and density-pass sums differ"
            );
            assert_eq!(a.total_mass, b.total_mass, "{what}: total mass");
            assert_twin(&frame, &mut fused, (&density, t), &a, &positions, &what);
            // The CPU's f64 reference, within the density's f32 error (2e-5 of its bound per
            // cell, as the density stage's test allows): the total, and every agent whose
            // cells the two label alike (labels may differ at f64 near-ties, which
            // tests/gpu_exact_labels.rs pins).
            let r = cpu.integrate(&density, t, &positions).unwrap();
            let per_cell = 2e-5 * density.at(t).bound() * frame.cell_area();
            let close = |g: f64, c: f64, cells: f64| (g - c).abs() <= 1e-6 * c + per_cell * cells;
            let all = grid.cells() as f64;
            assert!(close(a.total_mass, r.total_mass, all), "{what}: total mass");
            let (gl, cl) = (a.labels.as_ref().unwrap(), r.labels.as_ref().unwrap());
            let mut flipped = vec![false; n];
            for (&g, &c) in gl.iter().zip(cl).filter(|(g, c)| g != c) {
                flipped[g as usize] = true;
                flipped[c as usize] = true;
            }
            for (k, (g, c)) in a.agents.iter().zip(&r.agents).enumerate() {
                if !flipped[k] {
                    assert!(
                        close(g.mass, c.mass, c.cells as f64),
                        "{what}: agent {k}: mass {} on the GPU, {} on the CPU",
                        g.mass,
                        c.mass
                    );
                }
            }
            queued[0] += u64::from(q[0]);
            queued[1] += u64::from(q[1]);
        }
    }
    assert!(queued[0] > 0 && queued[1] > 0, "queued cells {queued:?}");
}

fn a_device_at_the_default_limits_keeps_the_passes_it_cannot_fuse() {
    let world = world10();
    let grid = Grid::new(56, 40).unwrap();
    let cells = grid.cells() as u64;
    let device = match swarmcover::gpu::GpuContext::with_default_limits() {
        Ok(d) => d,
        Err(swarmcover::Error::NoAdapter { .. }) => {
            harness::skip_no_adapter("default limits");
            return;
        }
        Err(e) => panic!("opening the device: {e}"),
    };
    // wgpu's default: too few for the tree query's fused passes (9, 11), enough for brute
    // force's (7).
    let storage = device.limits.max_storage_buffers_per_shader_stage;
    assert!(storage < shader::CERTIFY_FUSED_STORAGE_BUFFERS, "{storage}");
    assert!(
        storage >= shader::BRUTE_FUSED_DENSITY_STORAGE_BUFFERS,
        "{storage}"
    );
    let config = EngineConfig::new(world, grid)
        .backend(Backend::Gpu)
        .read_labels(true)
        .neighbours(false);
    let mut limited = Engine::new_on_device(config.clone(), device).unwrap();
    let Some(mut full) = engine(world, grid, true, false) else {
        return;
    };
    let (_, moving) = &moving_densities(world)[0];
    for (c, n) in [5usize, 300].into_iter().enumerate() {
        let positions = Shape::Clusters.positions(n, &world, grid.width, 90 + c as u64);
        let t = 2.0 + c as f64;
        let a = limited.integrate(moving, t, &positions).unwrap();
        let b = full.integrate(moving, t, &positions).unwrap();
        assert_eq!(a.labels, b.labels, "N={n}: labels");
        assert_eq!(a.agents, b.agents, "N={n}: sums at the default limits");
        // Brute force takes the density and the reduction in; the tree query runs the
        // density pass, itself and the reduction pass.
        let tree = n > 32;
        let q = limited.label_queues().unwrap();
        let step = limited.last_step_transfers().unwrap();
        assert_eq!(
            (step.grid_passes, step.grid_bytes),
            expected(cells, tree, !tree, tree, q),
            "N={n}, queues {q:?}"
        );
    }
}

/// Grid passes and bytes of one step on a grid of `cells`, as `shaders/*.wgsl` touch them
/// (see `src/gpu/traffic.rs`): 4 bytes a cell per per-cell buffer.
fn expected(cells: u64, tree: bool, fused: bool, density: bool, q: [u32; 2]) -> (u64, u64) {
    let [exact, fallback] = q.map(u64::from);
    // The first labelling pass writes labels (and the tree query reads its hint); fused, it
    // also reads Psi, or evaluates it and writes it (the same count: the density pass then
    // does not run); apart, the reduction reads Psi and labels again.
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
    let fixed = Density::parse("ring:cx=5,cy=5,r=3,sigma2=0.5,peak=1,floor=0.01", &world).unwrap();
    let moving = Density::parse(
        "ring:cx=5,cy=5,r0=0.5,r1=4,t0=0,T=100,sigma2=0.5,peak=1,floor=0.01",
        &world,
    )
    .unwrap();
    for (fused, fused_density) in [(true, true), (true, false), (false, true)] {
        let Some(mut gpu) = engine_with(world, grid, fused, fused_density, false) else {
            return;
        };
        let tree_ok = tree_takes_density(&gpu);
        let takes_density = |tree: bool| fused && fused_density && (!tree || tree_ok);
        // The static density first: the engine's first step evaluates it.
        for (density, is_moving) in [(&fixed, false), (&moving, true)] {
            for (n, tree) in [(5usize, false), (400, true)] {
                let positions = Shape::Lattice.positions(n, &world, grid.width, n as u64);
                let mut first = None;
                for step in 0..2 {
                    // A moving density changes every step; a static one is evaluated on the
                    // engine's first step only, then read from the grid.
                    let t = if is_moving { 1.0 + step as f64 } else { 0.0 };
                    let stats = gpu.integrate(density, t, &positions).unwrap();
                    let t_ = gpu.last_step_transfers().unwrap();
                    let q = gpu.label_queues().unwrap();
                    let evaluated = is_moving || (n == 5 && step == 0);
                    let density_pass = evaluated && !takes_density(tree);
                    let want = expected(cells, tree, fused, density_pass, q);
                    assert_eq!(
                        (t_.grid_passes, t_.grid_bytes),
                        want,
                        "fused {fused}, density fused {fused_density}, moving {is_moving}, \
                         N={n}, step {step}, queues {q:?}"
                    );
                    // The grid the first step's fused pass wrote gives the same bits when
                    // the second step reads it.
                    if !is_moving {
                        match &first {
                            None => first = Some(stats),
                            Some(f) => assert_eq!(f.agents, stats.agents, "N={n}: Psi read back"),
                        }
                    }
                }
            }
        }
    }
    // With neighbour pairs: one more pass reading the labels.
    let Some(mut gpu) = engine(world, grid, true, true) else {
        return;
    };
    let positions = Shape::Random.positions(400, &world, grid.width, 1);
    gpu.integrate(&fixed, 0.0, &positions).unwrap();
    gpu.integrate(&fixed, 0.0, &positions).unwrap();
    let t = gpu.last_step_transfers().unwrap();
    let (passes, bytes) = expected(cells, true, true, false, gpu.label_queues().unwrap());
    assert_eq!(
        (t.grid_passes, t.grid_bytes),
        (passes + 1, bytes + 4 * cells)
    );
}

harness_main!(
    fused_reduction_equals_the_separate_pass_and_the_twin,
    fused_density_equals_the_density_pass_the_twin_and_the_cpu,
    a_device_at_the_default_limits_keeps_the_passes_it_cannot_fuse,
    grid_traffic_shows_the_fused_pass_reading_the_grid_once,
);
