//! Holonomic Lloyd iterations with the library: every agent moves to its cell's centroid
//! and the coverage cost (the paper's eq. 5) falls.
//!
//! `cargo run --release --example lloyd [-- --backend cpu|gpu|auto --agents N --grid N --iterations K]`

use glam::DVec2;
use swarmcover::{Backend, Density, Engine, EngineConfig, Grid, World};

fn arg<T: std::str::FromStr>(name: &str, default: T) -> T {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> Result<(), swarmcover::Error> {
    let backend = match arg("--backend", "auto".to_string()).as_str() {
        "cpu" => Backend::Cpu,
        "gpu" => Backend::Gpu,
        _ => Backend::Auto,
    };
    let n: usize = arg("--agents", 32);
    let side: u32 = arg("--grid", 256);
    let iterations: usize = arg("--iterations", 30);
    let world = World::new(0.0, 0.0, 10.0, 10.0)?;
    let density = Density::parse(
        "gauss:cx=3,cy=3,sigma2=1.5,w=4 + gauss:cx=7.5,cy=6.5,sigma2=0.8,w=2 + uniform:value=0.02",
        &world,
    )?;
    let mut engine = Engine::new(
        EngineConfig::new(world, Grid::new(side, side)?)
            .backend(backend)
            .neighbours(false),
    )?;
    println!("backend: {}", engine.backend_name());
    // Start clustered in one corner, far from the optimum.
    let mut positions: Vec<DVec2> = (0..n)
        .map(|k| {
            let a = k as f64 * 2.399_963;
            DVec2::new(8.5, 8.5) + 0.8 * (k as f64 / n as f64).sqrt() * DVec2::new(a.cos(), a.sin())
        })
        .collect();
    println!("{:>4} {:>12} {:>12}", "iter", "cost J", "max move (m)");
    for k in 0..=iterations {
        let stats = engine.integrate(&density, 0.0, &positions)?;
        let mut max_move: f64 = 0.0;
        for (p, cell) in positions.iter_mut().zip(&stats.agents) {
            max_move = max_move.max((cell.centroid - *p).length());
            *p = cell.centroid;
        }
        println!("{k:>4} {:>12.6} {:>12.6}", stats.total_cost, max_move);
    }
    Ok(())
}
