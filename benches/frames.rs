//! Issue 13's frame benchmark: one 800 x 800 frame of the paper scene drawn by the CPU
//! renderer and encoded as the frame writer encodes it, apart and together.
//!
//! Two groups with the same ids: `frame_800` in wall time and `frame_800_cpu` in process
//! CPU time (user + system of every thread, rayon's included: the target is CPU
//! time, and the rows may be drawn in parallel). Ids: `draw` (what the recorder does: the
//! CPU renderer's RGB into a reused buffer, [`CpuRenderer::render_rgb`], on the calling
//! thread, [`Threads::Calling`]), `draw_pool` (the same on rayon's pool, the renderer's
//! default), `draw_rgba` ([`CpuRenderer::render`], a fresh RGBA picture, on the pool),
//! `encode_scene` (the scene encoding
//! alone: shapes and tile bins), `encode_png` (the writer's [`encode_png`] of that RGB
//! frame into memory), and `draw_and_encode` (a frame as the recorder makes it, less the
//! file write).
//!
//! The scene: the `paper` preset (CPU backend) run to t = 40 s (after the second trigger),
//! its density sampled on the 200 x 200 grid, every cell labelled with its nearest agent,
//! each agent's target the density-weighted centroid of its cells, and a 100-frame trail
//! (one position per 4 steps, the recorder's default stride at dt = 0.01 s); and the same
//! one frame stride later (t = 40.04 s). The drawing benches alternate between the two, as
//! a run's consecutive frames do, so the renderer's kept paints and base rows redraw what
//! changed between them (drawing one scene again would find nothing changed).
//!
//! `cargo bench --bench frames`.

use criterion::{criterion_group, criterion_main, Bencher, Criterion};
use glam::DVec2;
use std::time::Duration;
use swarmcover::render::cpu::{CpuRenderer, Threads};
use swarmcover::render::{
    encode_png, AgentView, Cells, ColourScale, Picture, RenderOptions, Scene,
};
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

/// Two consecutive frames of the paper run as the recorder draws them: at 4000 steps
/// (t = 40 s) and one frame stride (4 steps) later. The benches alternate between them, so
/// the renderer's kept paints and base rows do a real frame's work (the cells that changed
/// in 4 steps), not the nothing a repeated frame needs.
fn paper_frames() -> [PaperFrame; 2] {
    let scenario = presets::preset("paper").expect("the paper preset");
    let frame = Frame::new(
        scenario.world().expect("a valid world"),
        scenario.grid().expect("a valid grid"),
    )
    .expect("a valid frame");
    let mut sim = Simulation::new(scenario.clone(), Backend::Cpu).expect("a CPU simulation");
    let (steps, stride, trail) = (4000u64, 4u64, 100usize);
    let mut trails: Vec<Vec<DVec2>> = vec![Vec::new(); sim.agents().len()];
    let mut first = None;
    for step in 0..steps + stride {
        sim.step(&mut []).expect("a step");
        if step % stride == 0 && step + stride * trail as u64 >= steps {
            for (t, a) in trails.iter_mut().zip(sim.agents()) {
                t.push(a.pose.position());
                if t.len() > trail {
                    t.remove(0);
                }
            }
        }
        if step + 1 == steps {
            first = Some(snapshot(&sim, frame, &trails, steps as f64 * scenario.dt));
        }
    }
    let time = (steps + stride) as f64 * scenario.dt;
    [
        first.expect("the first frame"),
        snapshot(&sim, frame, &trails, time),
    ]
}

/// The frame of `sim`'s current state at `time`.
fn snapshot(sim: &Simulation, frame: Frame, trails: &[Vec<DVec2>], time: f64) -> PaperFrame {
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
        trails: trails.to_vec(),
        scale: ColourScale::for_density(sim.density(), sim.scenario().duration),
        time,
    }
}

fn png_bytes(picture: &Picture) -> Vec<u8> {
    let mut out = Vec::new();
    encode_png(picture, &mut out).expect("PNG encoding into memory");
    out
}

/// CPU time used so far by the whole process, every thread.
fn process_cpu_time() -> Duration {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid, writable timespec, and CLOCK_PROCESS_CPUTIME_ID is a clock
    // every Linux has; clock_gettime writes nothing else.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_PROCESS_CPUTIME_ID) failed");
    Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
}

/// Times `f` in wall time, or in process CPU time when `cpu`.
fn measure<R>(b: &mut Bencher, cpu: bool, mut f: impl FnMut() -> R) {
    if cpu {
        b.iter_custom(|iters| {
            let start = process_cpu_time();
            for _ in 0..iters {
                std::hint::black_box(f());
            }
            process_cpu_time() - start
        })
    } else {
        b.iter(f)
    }
}

/// The agents of `data` as drawn.
fn agent_views(data: &PaperFrame) -> Vec<AgentView<'_>> {
    data.poses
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
        .collect()
}

/// The 800 x 800 scene of `data` with `agents`.
fn scene<'a>(data: &'a PaperFrame, agents: &'a [AgentView<'a>]) -> Scene<'a> {
    Scene {
        frame: data.frame,
        cells: Cells::Host {
            density: &data.density,
            labels: &data.labels,
        },
        agents,
        time: data.time,
        scale: data.scale,
        options: RenderOptions::sized(800, 800),
    }
}

fn frames(c: &mut Criterion) {
    let data = paper_frames();
    let agents = [agent_views(&data[0]), agent_views(&data[1])];
    let scenes = [scene(&data[0], &agents[0]), scene(&data[1], &agents[1])];
    let changed = data[0]
        .density
        .iter()
        .zip(&data[1].density)
        .zip(data[0].labels.iter().zip(&data[1].labels))
        .filter(|((a, b), (k, l))| a.to_bits() != b.to_bits() || k != l)
        .count();
    // One renderer per pixel format and threading, as a run has one: each keeps its own
    // rows.
    let mut renderer = CpuRenderer::with_threads(Threads::Calling);
    let (mut pool_renderer, mut rgba_renderer) = (CpuRenderer::new(), CpuRenderer::new());
    let picture = Picture::Rgb(
        renderer
            .render_rgb(&scenes[0], Vec::new())
            .expect("a frame"),
    );
    eprintln!(
        "frames: 800x800 paper frames at t = {} s and {} s ({changed} of {} cells differ), \
         {} bytes as PNG",
        data[0].time,
        data[1].time,
        data[0].density.len(),
        png_bytes(&picture).len()
    );
    let mut buffer = Some(Vec::new());
    // Which of the two scenes the next frame draws.
    let mut next = 0;
    for (group, cpu) in [("frame_800", false), ("frame_800_cpu", true)] {
        let mut g = c.benchmark_group(group);
        g.bench_function("draw", |b| {
            measure(b, cpu, || {
                next ^= 1;
                let rgb = renderer
                    .render_rgb(&scenes[next], buffer.take().unwrap_or_default())
                    .expect("a frame");
                buffer = Some(rgb.into_raw());
            })
        });
        g.bench_function("draw_pool", |b| {
            measure(b, cpu, || {
                next ^= 1;
                let rgb = pool_renderer
                    .render_rgb(&scenes[next], buffer.take().unwrap_or_default())
                    .expect("a frame");
                buffer = Some(rgb.into_raw());
            })
        });
        g.bench_function("draw_rgba", |b| {
            measure(b, cpu, || {
                next ^= 1;
                rgba_renderer.render(&scenes[next]).expect("a frame")
            })
        });
        g.bench_function("encode_scene", |b| {
            measure(b, cpu, || swarmcover::render::encode::encode(&scenes[0]))
        });
        g.bench_function("encode_png", |b| measure(b, cpu, || png_bytes(&picture)));
        g.bench_function("draw_and_encode", |b| {
            measure(b, cpu, || {
                next ^= 1;
                let rgb = renderer
                    .render_rgb(&scenes[next], buffer.take().unwrap_or_default())
                    .expect("a frame");
                let picture = Picture::Rgb(rgb);
                let len = png_bytes(&picture).len();
                buffer = Some(picture.into_raw());
                len
            })
        });
        g.finish();
    }
}

criterion_group!(benches, frames);
criterion_main!(benches);
