//! One environment's frame through the project's renderer (`swarmcover::render`).

use crate::env::{Env, EnvConfig};
use swarmcover::agents::Model;
use swarmcover::render::{AgentView, Cells, ColourScale, RenderOptions, Renderer, Scene};
use swarmcover::Result;

/// The current state of `env` as `height x width x 3` RGB bytes, row 0 at the top: the
/// density heat map (its own range), Voronoi borders, each agent (a triangle along its
/// heading for unicycles, a disc for holonomic agents) and a cross on its centroid.
pub fn frame(cfg: &EnvConfig, env: &mut Env, width: u32, height: u32) -> Result<Vec<u8>> {
    let t = env.time(cfg);
    let positions: Vec<glam::DVec2> = env.agents.iter().map(|a| a.pose.position()).collect();
    let density = env.density().clone();
    let engine = env.engine_mut();
    let psi = engine.sample_density(&density, t)?;
    engine.set_read_labels(true);
    let stats = engine.integrate(&density, t, &positions);
    engine.set_read_labels(false);
    let stats = stats?;
    let labels = stats.labels.unwrap_or_default();
    let views: Vec<AgentView<'_>> = env
        .agents
        .iter()
        .zip(&stats.agents)
        .map(|(a, c)| AgentView {
            x: a.pose.x,
            y: a.pose.y,
            phi: match a.model {
                Model::Unicycle => a.pose.phi,
                Model::Holonomic => f64::NAN,
            },
            target: Some(c.centroid),
            trail: &[],
        })
        .collect();
    let scene = Scene {
        frame: cfg.frame,
        cells: Cells::Host {
            density: &psi,
            labels: &labels,
        },
        agents: &views,
        time: t,
        scale: ColourScale::of(&psi),
        options: RenderOptions::sized(width, height),
    };
    scene.validate()?;
    // The CPU twin: the same picture as the GPU renderer, without opening a device per env.
    let rgba = Renderer::Cpu(Default::default()).render(&scene)?;
    Ok(rgba
        .into_raw()
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect())
}
