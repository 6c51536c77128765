//! The README's library example, as a dependent crate with `default-features = false` runs it.
//! Exits non-zero when the results are not those of two agents splitting a Gaussian.

use swarmcover::glam::DVec2;
use swarmcover::{Backend, Density, Engine, EngineConfig, Grid, World};

fn main() -> Result<(), swarmcover::Error> {
    let world = World::new(0.0, 0.0, 10.0, 10.0)?;
    let mut engine =
        Engine::new(EngineConfig::new(world, Grid::new(512, 512)?).backend(Backend::Auto))?;
    let density = Density::parse("gauss:cx=3,cy=3,sigma2=1,w=1 + uniform:value=0.01", &world)?;
    let positions = [DVec2::new(2.0, 2.0), DVec2::new(7.0, 6.0)];
    let stats = engine.integrate(&density, 0.0, &positions)?;
    for a in &stats.agents {
        println!(
            "mass {} centroid {} cost {} cells {}",
            a.mass, a.centroid, a.cost, a.cells
        );
    }
    // The Gaussian (unit weight) plus 0.01 over 100 m^2 is about 2 in all; the agent near the
    // Gaussian's centre holds most of it, and the cells tile the grid.
    let total: f64 = stats.agents.iter().map(|a| a.mass).sum();
    let cells: u64 = stats.agents.iter().map(|a| a.cells as u64).sum();
    let ok = (total - 2.0).abs() < 0.02
        && stats.agents[0].mass > stats.agents[1].mass
        && cells == 512 * 512
        && stats.agents.iter().all(|a| world.contains(a.centroid));
    if !ok {
        eprintln!("swarmcover-downstream: unexpected results (total mass {total}, {cells} cells)");
        std::process::exit(1);
    }
    println!("downstream example: ok on {}", engine.backend_name());
    Ok(())
}
