//! Measures how often jump flooding disagrees with the exact labels, per grid size, agent
//! density and variant, on the GPU adapter found (the table in the README comes from here).
//!
//! `cargo run --release --example jfa_accuracy`

use glam::DVec2;
use swarmcover::labels::bucket_search::exact_labels;
use swarmcover::{
    Backend, Density, Engine, EngineConfig, Frame, Grid, JfaVariant, LabelMethod, World,
};

fn main() -> Result<(), swarmcover::Error> {
    let world = World::new(0.0, 0.0, 10.0, 10.0)?;
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let variants = JfaVariant::ALL;
    println!("| grid | agents per cell | N | plain | 1+JFA | JFA+1 | JFA+2 |");
    println!("|---|---|---|---|---|---|---|");
    for side in [64u32, 256, 512] {
        let grid = Grid::new(side, side)?;
        let frame = Frame::new(world, grid)?;
        for per_cell in [0.001, 0.01, 0.1, 1.0, 4.0] {
            let n = ((grid.cells() as f64 * per_cell) as usize).max(2);
            let positions: Vec<DVec2> = (0..n)
                .map(|_| DVec2::new(10.0 * uniform(), 10.0 * uniform()))
                .collect();
            let exact = exact_labels(&frame, &positions);
            let mut row = format!("| {side}x{side} | {per_cell} | {n} |");
            for v in variants {
                let mut e = Engine::new(
                    EngineConfig::new(world, grid)
                        .backend(Backend::Gpu)
                        .labels(LabelMethod::Jfa(v))
                        .read_labels(true)
                        .neighbours(false),
                )?;
                let labels = e
                    .integrate(&Density::uniform(1.0)?, 0.0, &positions)?
                    .labels
                    .expect("requested");
                let wrong = labels.iter().zip(&exact).filter(|(a, b)| a != b).count();
                row.push_str(&format!(" {:.2e} |", wrong as f64 / labels.len() as f64));
            }
            println!("{row}");
        }
    }
    Ok(())
}
