//! A self-contained demo of the renderer, frame writer and plots, independent of the
//! controllers: five unicycles chase their Voronoi centroids with a plain proportional law
//! (not the paper's controllers) while the ring density of the paper's scenario expands,
//! shrinks at t = 30 s and so on.
//!
//! ```text
//! cargo run --release --example render_demo -- [OUT_DIR] [--cpu] [--tint]
//! ```
//!
//! Writes `OUT_DIR/frames/frame_*.png` (400 x 400, one per 0.5 s), `OUT_DIR/metrics.csv` in
//! the `swarmcover run` layout (adaptation columns are NaN: nothing adapts here) and
//! `OUT_DIR/plots/*.png`. OUT_DIR defaults to `render-demo`.

use glam::DVec2;
use std::fmt::Write as _;
use std::path::PathBuf;
use swarmcover::render::{
    ColourScale, CpuRenderer, Recorder, RecorderConfig, RenderOptions, Renderer,
};
use swarmcover::{plots, Backend, Density, Engine, EngineConfig, Frame, Grid, World};

const RING: &str = "sigma2=0.05,peak=1,floor=0.001";

fn main() -> swarmcover::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cpu_only = args.iter().any(|a| a == "--cpu");
    let tint = args.iter().any(|a| a == "--tint");
    let out = PathBuf::from(
        args.iter()
            .find(|a| !a.starts_with("--"))
            .map_or("render-demo", String::as_str),
    );
    std::fs::create_dir_all(&out).map_err(|e| swarmcover::Error::Io {
        path: out.display().to_string(),
        source: e,
    })?;

    let world = World::new(0.0, 0.0, 10.0, 10.0)?;
    let grid = Grid::new(128, 128)?;
    let frame = Frame::new(world, grid)?;
    let triggers = [0.0, 30.0];
    let spec = format!(
        "ring:cx=5,cy=5,r0=0.2,r1=3.5,t0=0,T=8,{RING},until=30+\
         ring:cx=5,cy=5,r0=3.5,r1=2,t0=30,T=8,{RING},from=30"
    );
    let density = Density::parse(&spec, &world)?;
    let mut engine = Engine::new(EngineConfig::new(world, grid).backend(Backend::Cpu))?;
    let renderer = if cpu_only {
        Renderer::Cpu(CpuRenderer::new())
    } else {
        Renderer::gpu().unwrap_or(Renderer::Cpu(CpuRenderer::new()))
    };

    let n = 5;
    let mut pose: Vec<(DVec2, f64)> = (0..n)
        .map(|k| {
            let a = k as f64 * 0.4;
            (DVec2::new(1.0 + 0.6 * a.cos(), 1.0 + 0.6 * a.sin()), a)
        })
        .collect();
    let (dt, steps) = (0.05, 1200u64);
    let config = RecorderConfig {
        options: RenderOptions {
            tint,
            ..RenderOptions::sized(400, 400)
        },
        every: 10,
        trail_frames: 20,
    };
    let scale = ColourScale::for_density(&density, steps as f64 * dt);
    let mut recorder = Recorder::new(&out, renderer, frame, n, scale, config)?;
    eprintln!("rendering on {}", recorder.describe());
    let mut csv = String::from("t,J,mass_total,consensus_error");
    for k in 0..n {
        for q in swarmcover::plots::metrics::AGENT_QUANTITIES {
            write!(csv, ",{q}_{k}").unwrap();
        }
    }
    csv.push('\n');

    for step in 0..=steps {
        let t = step as f64 * dt;
        let positions: Vec<DVec2> = pose.iter().map(|p| p.0).collect();
        engine.set_read_labels(recorder.is_due(step) && recorder.needs_host_labels(&engine));
        let stats = engine.integrate(&density, t, &positions)?;
        let centroids = stats.centroids();
        write!(csv, "{t},{},{},nan", stats.total_cost, stats.total_mass).unwrap();
        let mut controls = Vec::new();
        for k in 0..n {
            let (p, phi) = pose[k];
            let d = centroids[k] - p;
            let e = d.length();
            let psi = if e > 1e-9 {
                wrap(d.y.atan2(d.x) - phi)
            } else {
                0.0
            };
            let (u, w) = (0.8 * e * psi.cos(), 2.5 * psi);
            write!(csv, ",{e},{psi},{u},{w},nan,nan,nan,{},{},{phi}", p.x, p.y).unwrap();
            controls.push((u, w));
        }
        csv.push('\n');

        let poses: Vec<[f64; 3]> = pose.iter().map(|(p, phi)| [p.x, p.y, *phi]).collect();
        let cells = recorder.step_cells(&engine, stats.labels.as_deref());
        recorder.record(step, t, &density, cells, &poses, &centroids)?;
        for (k, (u, w)) in controls.into_iter().enumerate() {
            let (p, phi) = &mut pose[k];
            *p += DVec2::new(phi.cos(), phi.sin()) * u * dt;
            *phi = wrap(*phi + w * dt);
        }
    }
    let frames = recorder.finish()?;
    let metrics = out.join("metrics.csv");
    std::fs::write(&metrics, csv).map_err(|e| swarmcover::Error::Io {
        path: metrics.display().to_string(),
        source: e,
    })?;
    let report = plots::plot_dir(&out, &triggers)?;
    println!("{frames} frames in {}", out.join("frames").display());
    for p in report.written {
        println!("wrote {}", p.display());
    }
    for s in report.skipped {
        println!("skipped: {s}");
    }
    Ok(())
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI
}
