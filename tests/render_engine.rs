//! Frames drawn from what the engine's step left: on a GPU backend the engine's own Psi and
//! label buffers on its own device (no label read-back), on the CPU backend the Psi grid the
//! step sampled (no second sampling of a static density).
//!
//! GPU tests run on whatever adapter exists (lavapipe on CI) and print a note and return when
//! there is none, unless `SWARMCOVER_REQUIRE_GPU` is set.

mod common;

use common::{random_positions, rng, world10};
use glam::DVec2;
use std::path::PathBuf;
use swarmcover::gpu::{GpuContext, GridBuffers};
use swarmcover::render::{
    AgentView, Cells, ColourScale, CpuRenderer, GpuRenderer, Recorder, RecorderConfig,
    RenderOptions, Renderer, Scene,
};
use swarmcover::scenario::{presets::preset, DensitySpec, GridSpec};
use swarmcover::sim::outputs::frames::FrameObserver;
use swarmcover::{
    Backend, Density, Engine, EngineConfig, Error, Frame, Grid, JfaVariant, LabelMethod, Observer,
    Scenario, Simulation,
};

/// `None` stands for "no adapter": the test then reports itself ignored (a failure under
/// `SWARMCOVER_REQUIRE_GPU`; see tests/common/harness.rs).
fn or_skip<T>(r: swarmcover::Result<T>) -> Option<T> {
    match r {
        Ok(v) => Some(v),
        Err(Error::NoAdapter { .. }) => {
            common::harness::skip_no_adapter("GPU renderer on the engine's device");
            None
        }
        Err(e) => panic!("GPU failed: {e}"),
    }
}

/// Max channel difference and the fraction of pixels that differ at all.
fn difference(a: &image::RgbaImage, b: &image::RgbaImage) -> (u8, f64) {
    assert_eq!(a.dimensions(), b.dimensions());
    let (mut max, mut differing) = (0u8, 0usize);
    for (p, q) in a.pixels().zip(b.pixels()) {
        let d = p.0.iter().zip(&q.0).map(|(x, y)| x.abs_diff(*y)).max();
        let d = d.unwrap();
        max = max.max(d);
        differing += (d > 0) as usize;
    }
    (max, differing as f64 / a.pixels().len() as f64)
}

/// Agents as drawn: position, a heading, the centroid as target, no trail.
fn views(positions: &[DVec2], targets: &[DVec2]) -> Vec<AgentView<'static>> {
    positions
        .iter()
        .zip(targets)
        .enumerate()
        .map(|(k, (p, c))| AgentView {
            x: p.x,
            y: p.y,
            phi: k as f64 * 1.1,
            target: Some(*c),
            trail: &[],
        })
        .collect()
}

/// Positions of step `s`: random, then a tight cluster with a duplicate, then points on a
/// line through cell centres (ties on grid-aligned bisectors).
fn positions_at(s: usize, world: &swarmcover::World) -> Vec<DVec2> {
    match s % 3 {
        0 => random_positions(&mut rng(s as u64), world, 7),
        1 => {
            let mut p: Vec<DVec2> = (0..6)
                .map(|k| DVec2::new(3.0 + 0.01 * k as f64, 6.0 - 0.013 * k as f64))
                .collect();
            p.push(p[2]);
            p
        }
        _ => (0..7)
            .map(|k| DVec2::new(0.625 + 1.25 * k as f64, 0.125 + 1.25 * k as f64))
            .collect(),
    }
}

fn gpu_frames_from_the_engines_buffers_match_the_read_back_path() {
    let (world, grid) = (world10(), Grid::new(48, 40).unwrap());
    let frame = Frame::new(world, grid).unwrap();
    // JFA with warm starts: the flood leaves its labels in either of two buffers, so the
    // renderer's bindings must follow the engine's output from step to step.
    let config = EngineConfig::new(world, grid)
        .backend(Backend::Gpu)
        .labels(LabelMethod::Jfa(JfaVariant::default()))
        .read_labels(true);
    let Some(mut engine) = or_skip(Engine::new(config)) else {
        return;
    };
    let Some(mut own_device) = or_skip(GpuRenderer::open()) else {
        return;
    };
    let mut shared = Renderer::on_engine_device(&engine).unwrap();
    assert!(shared.shares_device_with(&engine), "{}", shared.describe());
    // A run's renderer shares a hardware device; on a software one it is the CPU twin.
    let software = engine.adapter().unwrap().software;
    let chosen = Renderer::for_engine(&engine).unwrap();
    assert_eq!(
        chosen.shares_device_with(&engine),
        !software,
        "{}",
        chosen.describe()
    );
    assert!(!Renderer::Gpu(Box::new(GpuRenderer::open().unwrap())).shares_device_with(&engine));
    let density = Density::parse(
        "ring:cx=5,cy=5,r0=0.5,r1=4,t0=0,T=1,sigma2=0.1 + gauss:cx=2,cy=7,sigma2=0.5,w=2",
        &world,
    )
    .unwrap();
    let scale = ColourScale::for_density(&density, 1.0);
    let sizes = [
        (96, 80),
        (131, 97),
        (96, 80),
        (40, 30),
        (200, 160),
        (64, 64),
    ];
    let mut passes = Vec::new();
    for (s, &(w, h)) in sizes.iter().enumerate() {
        let t = 0.2 * s as f64;
        // Odd steps move the agents of the step before by a fraction of a cell, so the
        // flood warm-starts (fewer passes, possibly the other label buffer).
        let shift = DVec2::new(0.03, -0.02) * (s % 2) as f64;
        let positions: Vec<DVec2> = positions_at(s / 2, &world)
            .iter()
            .map(|&p| p + shift)
            .collect();
        let stats = engine.integrate(&density, t, &positions).unwrap();
        passes.push(engine.label_passes().unwrap());
        let targets = stats.centroids();
        let agents = views(&positions, &targets);
        let labels = stats.labels.as_deref().unwrap();
        let options = RenderOptions {
            tint: true,
            ..RenderOptions::sized(w, h)
        };
        let scene = |cells| Scene {
            frame,
            cells,
            agents: &agents,
            time: t,
            scale,
            options,
        };
        let from_engine = {
            let grids = engine.device_grids().expect("a GPU step leaves its grids");
            let scene = Scene {
                cells: Cells::Device(grids),
                ..scene(Cells::Host {
                    density: &[],
                    labels: &[],
                })
            };
            shared.render(&scene).unwrap()
        };

        // Today's path on a software adapter: CPU-sampled Psi, labels read back, CPU twin.
        let psi: Vec<f32> = density
            .at(t)
            .sample_grid(&frame)
            .iter()
            .map(|&v| v as f32)
            .collect();
        let host = Cells::Host {
            density: &psi,
            labels,
        };
        let today = CpuRenderer::new().render(&scene(host)).unwrap();
        let (max, fraction) = difference(&from_engine, &today);
        println!(
            "step {s} at {w}x{h}: max {max}, {:.4} % differ",
            100.0 * fraction
        );
        assert!(max <= 2, "max channel difference {max} > 2 at step {s}");
        assert!(
            fraction <= 0.005,
            "{:.4} % differ at step {s}",
            100.0 * fraction
        );

        // The same shader on a second device, fed the same grids read back: bit-identical.
        let gpu_psi = engine.sample_density(&density, t).unwrap();
        assert!(
            engine.device_grids().is_none(),
            "sample_density overwrote the Psi grid"
        );
        let host = Cells::Host {
            density: &gpu_psi,
            labels,
        };
        let read_back = own_device.render(&scene(host)).unwrap();
        assert!(
            from_engine == read_back,
            "step {s}: frame from the engine's buffers differs from the read-back one"
        );
    }
    // Warm starts happened: each writes the other label buffer than the flood before it,
    // so frames were drawn from both.
    println!("label passes per step: {passes:?}");
    assert!(passes.iter().any(|&p| p < passes[0]), "{passes:?}");
}

/// A storage buffer on `ctx` holding `words`.
fn device_buffer(ctx: &GpuContext, words: &[u32]) -> wgpu::Buffer {
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("test grid"),
        size: words.len() as u64 * 4,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    ctx.queue
        .write_buffer(&buffer, 0, bytemuck::cast_slice(words));
    buffer
}

fn the_renderer_follows_device_grids_from_frame_to_frame() {
    let Some(ctx) = or_skip(GpuContext::new()) else {
        return;
    };
    let frame = Frame::new(world10(), Grid::new(16, 12).unwrap()).unwrap();
    let cells = frame.grid.cells();
    let density: Vec<f32> = (0..cells).map(|c| (c % 7) as f32 / 7.0).collect();
    let halves: Vec<u32> = (0..cells as u32).map(|c| (c % 16 >= 8) as u32).collect();
    let rows: Vec<u32> = (0..cells as u32).map(|c| (c / 16 >= 6) as u32).collect();
    let psi = device_buffer(&ctx, bytemuck::cast_slice(&density));
    let (a, b) = (device_buffer(&ctx, &halves), device_buffer(&ctx, &rows));
    let mut gpu = GpuRenderer::new(ctx.clone()).unwrap();
    let options = RenderOptions {
        tint: true,
        ..RenderOptions::sized(64, 48)
    };
    fn bare(frame: Frame, cells: Cells<'_>, options: RenderOptions) -> Scene<'_> {
        Scene {
            frame,
            cells,
            agents: &[],
            time: 0.0,
            scale: ColourScale { min: 0.0, max: 1.0 },
            options,
        }
    }
    let host = |labels| Cells::Host {
        density: &density,
        labels,
    };
    let expected = |labels| CpuRenderer::new().render(&bare(frame, host(labels), options));
    let (want_a, want_b) = (expected(&halves).unwrap(), expected(&rows).unwrap());
    assert!(want_a != want_b);
    // Same-sized frames, so only a change of the bound buffers can rebind them: device to
    // device, device to host (the renderer's own buffers) and back.
    let sequence = [
        Some(&a),
        Some(&b),
        Some(&a),
        None,
        Some(&b),
        None,
        None,
        Some(&b),
    ];
    for (k, labels) in sequence.into_iter().enumerate() {
        let (cells, want) = match labels {
            Some(labels) => {
                let grids = GridBuffers {
                    context: &ctx,
                    density: &psi,
                    density_scale: 1.0,
                    labels,
                };
                (
                    Cells::Device(grids),
                    if labels == &a { &want_a } else { &want_b },
                )
            }
            None => (host(&halves), &want_a),
        };
        let drawn = gpu.render(&bare(frame, cells, options)).unwrap();
        assert!(&drawn == want, "frame {k} drawn from stale grids");
    }
}

fn device_grids_are_refused_where_they_cannot_be_drawn() {
    let (world, grid) = (world10(), Grid::new(8, 6).unwrap());
    let config = EngineConfig::new(world, grid).backend(Backend::Gpu);
    let Some(mut engine) = or_skip(Engine::new(config)) else {
        return;
    };
    assert!(engine.device_grids().is_none(), "grids before any step");
    let density = Density::parse("uniform", &world).unwrap();
    engine
        .integrate(&density, 0.0, &[DVec2::new(2.0, 2.0), DVec2::new(8.0, 8.0)])
        .unwrap();
    let grids = engine.device_grids().unwrap();
    let scene = |frame| Scene {
        frame,
        cells: Cells::Device(grids),
        agents: &[],
        time: 0.0,
        scale: ColourScale { min: 0.0, max: 1.0 },
        options: RenderOptions::sized(32, 24),
    };
    let own = Frame::new(world, grid).unwrap();
    let cpu_engine = Engine::new(EngineConfig::new(world, grid).backend(Backend::Cpu)).unwrap();
    let e = Renderer::on_engine_device(&cpu_engine).err().unwrap();
    assert!(e.to_string().contains("no GPU device to share"), "{e}");
    let e = CpuRenderer::new().render(&scene(own)).unwrap_err();
    assert!(
        e.to_string().contains("CPU renderer draws host grids"),
        "{e}"
    );
    let e = GpuRenderer::open()
        .unwrap()
        .render(&scene(own))
        .unwrap_err();
    assert!(e.to_string().contains("another GPU device"), "{e}");
    // A frame larger than the engine's grid: the buffers are too small for it.
    let larger = Frame::new(world, Grid::new(48, 40).unwrap()).unwrap();
    let mut shared = Renderer::on_engine_device(&engine).unwrap();
    let e = shared.render(&scene(larger)).unwrap_err();
    assert!(e.to_string().contains("needs 7680 bytes"), "{e}");
    assert!(shared.render(&scene(own)).is_ok());
}

/// The paper's scenario on a small grid for `steps` steps (its ring grows: a moving
/// density), or with a static density instead.
fn small_scenario(steps: u64, static_density: bool) -> Scenario {
    let mut s = preset("paper").unwrap();
    s.grid = GridSpec {
        width: 48,
        height: 48,
    };
    s.duration = steps as f64 * s.dt;
    if static_density {
        s.density = DensitySpec {
            spec: Some("ring:cx=5,cy=5,r=3,sigma2=0.2 + uniform:value=0.01".into()),
            ..DensitySpec::default()
        };
    }
    s
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarmcover-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

struct FramedRun {
    sim: Simulation,
    frames: u64,
    recorder_samples: u64,
    dir: PathBuf,
}

/// Runs `scenario` with a frame every 5 steps, drawn by `renderer` (default: on the
/// engine's device, or the CPU twin on the CPU backend).
fn run_with_frames(
    name: &str,
    scenario: Scenario,
    backend: Backend,
    renderer: Option<Renderer>,
) -> Option<FramedRun> {
    let mut sim = or_skip(Simulation::new(scenario, backend))?;
    let dir = temp_dir(name);
    let renderer = renderer.unwrap_or_else(|| match backend {
        Backend::Cpu => Renderer::for_engine(sim.engine()).unwrap(),
        _ => Renderer::on_engine_device(sim.engine()).unwrap(),
    });
    let config = RecorderConfig {
        options: RenderOptions::sized(64, 64),
        every: 5,
        trail_frames: 10,
    };
    let density = sim.density().clone();
    let scale = ColourScale::for_density(&density, sim.scenario().duration);
    let frame = *sim.engine().frame();
    let recorder = Recorder::new(&dir, renderer, frame, sim.agents().len(), scale, config);
    let mut observer = FrameObserver::new(recorder.unwrap(), density, sim.engine());
    sim.run(&mut [&mut observer as &mut dyn Observer]).unwrap();
    let frames = observer.close().unwrap();
    assert_eq!(
        std::fs::read_dir(dir.join("frames")).unwrap().count() as u64,
        frames
    );
    Some(FramedRun {
        sim,
        frames,
        recorder_samples: observer.density_samples(),
        dir,
    })
}

fn gpu_run_draws_its_frames_without_reading_labels_back() {
    let Some(run) = run_with_frames("gpu-frames", small_scenario(20, false), Backend::Gpu, None)
    else {
        return;
    };
    assert_eq!(run.frames, 4);
    let engine = run.sim.engine();
    assert_eq!(
        engine.label_bytes_read(),
        0,
        "labels were read back for frames"
    );
    assert_eq!(
        run.recorder_samples, 0,
        "the recorder sampled Psi on the host"
    );
    std::fs::remove_dir_all(&run.dir).unwrap();

    // The counter counts: a renderer off the engine's device needs the labels on the host,
    // one grid per frame and no more.
    let cpu = Renderer::Cpu(CpuRenderer::new());
    let Some(run) = run_with_frames(
        "gpu-cpu",
        small_scenario(20, false),
        Backend::Gpu,
        Some(cpu),
    ) else {
        return;
    };
    assert_eq!(run.sim.engine().label_bytes_read(), 4 * 48 * 48 * 4);
    assert_eq!(run.recorder_samples, 4, "one host sampling per frame");
    std::fs::remove_dir_all(&run.dir).unwrap();
}

fn cpu_frames_reuse_the_density_the_step_sampled() {
    let run = run_with_frames("cpu-static", small_scenario(20, true), Backend::Cpu, None).unwrap();
    assert_eq!(run.frames, 4);
    assert_eq!(
        run.sim.engine().density_grid_samples(),
        Some(1),
        "a static density is sampled once per run"
    );
    assert_eq!(
        run.recorder_samples, 0,
        "a frame sampled the static density again"
    );
    std::fs::remove_dir_all(&run.dir).unwrap();

    // A moving density is sampled row by row inside the step; each frame samples it once.
    let run = run_with_frames("cpu-moving", small_scenario(20, false), Backend::Cpu, None).unwrap();
    assert_eq!(run.frames, 4);
    assert_eq!(run.sim.engine().density_grid_samples(), Some(0));
    assert_eq!(run.recorder_samples, 4, "one sampling per frame, never two");
    std::fs::remove_dir_all(&run.dir).unwrap();
}

fn cpu_frames_from_the_steps_psi_are_pixel_identical_to_a_fresh_sampling() {
    let (world, grid) = (world10(), Grid::new(48, 40).unwrap());
    let frame = Frame::new(world, grid).unwrap();
    let config = EngineConfig::new(world, grid)
        .backend(Backend::Cpu)
        .read_labels(true);
    let mut engine = Engine::new(config).unwrap();
    let stat = Density::parse("gauss:cx=3,cy=6,sigma2=2,w=1 + uniform:value=0.01", &world);
    let moving = Density::parse("ring:cx=5,cy=5,r0=0.5,r1=4,t0=0,T=1,sigma2=0.1", &world);
    let (stat, moving) = (stat.unwrap(), moving.unwrap());
    let scale = ColourScale { min: 0.0, max: 1.0 };
    for s in 0..5 {
        let t = 0.2 * s as f64;
        let density = if s < 3 { &stat } else { &moving };
        let positions = positions_at(s, &world);
        let stats = engine.integrate(density, t, &positions).unwrap();
        let fresh = density.at(t).sample_grid(&frame);
        match engine.step_psi() {
            Some(psi) => assert!(psi == fresh.as_slice(), "step {s}: cached Psi differs"),
            None => {
                assert!(s >= 3, "step {s}: a static density left no Psi grid");
                continue;
            }
        }
        let targets = stats.centroids();
        let agents = views(&positions, &targets);
        let labels = stats.labels.as_deref().unwrap();
        let draw = |psi: &[f64]| {
            let psi: Vec<f32> = psi.iter().map(|&v| v as f32).collect();
            let scene = Scene {
                frame,
                cells: Cells::Host {
                    density: &psi,
                    labels,
                },
                agents: &agents,
                time: t,
                scale,
                options: RenderOptions::sized(96, 80),
            };
            CpuRenderer::new().render(&scene).unwrap()
        };
        assert!(draw(engine.step_psi().unwrap()) == draw(&fresh), "step {s}");
    }
    assert_eq!(engine.density_grid_samples(), Some(1));
}

harness_main!(
    gpu_frames_from_the_engines_buffers_match_the_read_back_path,
    the_renderer_follows_device_grids_from_frame_to_frame,
    device_grids_are_refused_where_they_cannot_be_drawn,
    gpu_run_draws_its_frames_without_reading_labels_back,
    cpu_frames_reuse_the_density_the_step_sampled,
    cpu_frames_from_the_steps_psi_are_pixel_identical_to_a_fresh_sampling,
);
