//! Issue 13's frame benchmark: one 800 x 800 frame of the paper scene drawn by the CPU
//! renderer and encoded as the frame writer encodes it (PNG through `image`), apart and
//! together.
//!
//! Ids: `draw` (the CPU renderer: [`swarmcover::render::encode::encode`] then the raster),
//! `encode_scene` (that encoding alone: shapes and tile bins), `encode_png`, and
//! `draw_and_encode` (a frame as the recorder makes it, less the file write).
//!
//! The scene: the `paper` preset (CPU backend) run to t = 40 s (after the second trigger),
//! its density sampled on the 200 x 200 grid, every cell labelled with its nearest agent,
//! each agent's target the density-weighted centroid of its cells, and a 100-frame trail
//! (one position per 4 steps, the recorder's default stride at dt = 0.01 s).
//!
//! `cargo bench --bench frames`.

use criterion::{criterion_group, criterion_main, Criterion};
use glam::DVec2;
use std::io::Cursor;
use swarmcover::render::cpu::CpuRenderer;
use swarmcover::render::{AgentView, Cells, ColourScale, RenderOptions, Scene};
use swarmcover::scenario::presets;
use swarmcover::{Backend, Frame, Simulation};

/// Everything the scene borrows.
struct PaperFrame {
    frame: Frame,
    density: Vec<f32>,
    labels: Vec<u32>,
    poses: Vec<[f64; 3]>,
    targets: Vec<DVec2>,
    trails: Vec<Vec<DVec2>>,
    scale: ColourScale,
    time: f64,
}

fn paper_frame() -> PaperFrame {
    let scenario = presets::preset("paper").expect("the paper preset");
    let frame = Frame::new(
        scenario.world().expect("a valid world"),
        scenario.grid().expect("a valid grid"),
    )
    .expect("a valid frame");
    let mut sim = Simulation::new(scenario.clone(), Backend::Cpu).expect("a CPU simulation");
    let (steps, stride, trail) = (4000u64, 4u64, 100usize);
    let mut trails: Vec<Vec<DVec2>> = vec![Vec::new(); sim.agents().len()];
    for step in 0..steps {
        sim.step(&mut []).expect("a step");
        if step % stride == 0 && step + stride * trail as u64 >= steps {
            for (t, a) in trails.iter_mut().zip(sim.agents()) {
                t.push(a.pose.position());
            }
        }
    }
    let time = steps as f64 * scenario.dt;
    let poses: Vec<[f64; 3]> = sim
        .agents()
        .iter()
        .map(|a| [a.pose.x, a.pose.y, a.pose.phi])
        .collect();
    let grid = frame.grid;
    let resolved = sim.density().at(time);
    let density: Vec<f32> = resolved
        .sample_grid(&frame)
        .iter()
        .map(|&v| v as f32)
        .collect();
    let mut labels = Vec::with_capacity(density.len());
    let mut mass = vec![(0.0f64, DVec2::ZERO); poses.len()];
    for j in 0..grid.height {
        for i in 0..grid.width {
            let c = frame.cell_centre(i, j);
            let k = (0..poses.len())
                .min_by(|&a, &b| {
                    let d = |k: usize| c.distance_squared(DVec2::new(poses[k][0], poses[k][1]));
                    d(a).total_cmp(&d(b))
                })
                .expect("agents");
            let w = density[(j * grid.width + i) as usize] as f64;
            mass[k].0 += w;
            mass[k].1 += c * w;
            labels.push(k as u32);
        }
    }
    let targets = mass.iter().map(|(m, s)| *s / m.max(1e-300)).collect();
    PaperFrame {
        frame,
        density,
        labels,
        poses,
        targets,
        trails,
        scale: ColourScale::for_density(sim.density(), scenario.duration),
        time,
    }
}

fn encode_png(image: &image::RgbaImage) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    image
        .write_to(&mut out, image::ImageFormat::Png)
        .expect("PNG encoding into memory");
    out.into_inner()
}

fn frames(c: &mut Criterion) {
    let data = paper_frame();
    let agents: Vec<AgentView> = data
        .poses
        .iter()
        .zip(&data.targets)
        .zip(&data.trails)
        .map(|((p, t), trail)| AgentView {
            x: p[0],
            y: p[1],
            phi: p[2],
            target: Some(*t),
            trail,
        })
        .collect();
    let scene = Scene {
        frame: data.frame,
        cells: Cells::Host {
            density: &data.density,
            labels: &data.labels,
        },
        agents: &agents,
        time: data.time,
        scale: data.scale,
        options: RenderOptions::sized(800, 800),
    };
    let mut renderer = CpuRenderer::new();
    let image = renderer.render(&scene).expect("a frame");
    eprintln!(
        "frames: 800x800 paper frame at t = {} s, {} bytes as PNG",
        data.time,
        encode_png(&image).len()
    );
    let mut g = c.benchmark_group("frame_800");
    g.bench_function("draw", |b| {
        b.iter(|| renderer.render(&scene).expect("a frame"))
    });
    g.bench_function("encode_scene", |b| {
        b.iter(|| swarmcover::render::encode::encode(&scene))
    });
    g.bench_function("encode_png", |b| b.iter(|| encode_png(&image)));
    g.bench_function("draw_and_encode", |b| {
        b.iter(|| encode_png(&renderer.render(&scene).expect("a frame")))
    });
    g.finish();
}

criterion_group!(benches, frames);
criterion_main!(benches);
