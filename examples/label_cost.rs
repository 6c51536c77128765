//! The cost of exact GPU labels: one `Engine::integrate` step (paper ring density, agents
//! moved a quarter cell between steps, median of 5) with the uncertified 1+JFA flood, the
//! flood certified by the tree query, and the tree query alone (`LabelMethod::Certified`, the
//! default), in ms, as a markdown table row per configuration (BENCHMARKS.md).
//!
//! `cargo run --release --example label_cost`
use glam::DVec2;
use std::time::Instant;
use swarmcover::{Backend, Density, Engine, EngineConfig, Grid, JfaVariant, LabelMethod, World};
fn main() {
    println!("| grid | agents | N | flood | flood + certify | certified |\n|---|---|---:|---:|---:|---:|");
    let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
    let density = Density::parse(
        "ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001",
        &world,
    )
    .unwrap();
    for (side, n, ring) in [
        (256u32, 3000usize, false),
        (512, 5000, false),
        (512, 100_000, false),
        (1024, 100_000, false),
        (512, 5000, true),
    ] {
        let grid = Grid::new(side, side).unwrap();
        let mut s = 1u64;
        let mut rnd = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let p: Vec<DVec2> = (0..n)
            .map(|k| {
                if ring {
                    let a = k as f64 / n as f64 * std::f64::consts::TAU;
                    DVec2::new(5.0 + 3.5 * a.cos(), 5.0 + 3.5 * a.sin())
                } else {
                    DVec2::new(rnd() * 10.0, rnd() * 10.0)
                }
            })
            .collect();
        let cell = 10.0 / side as f64;
        let mut line = format!(
            "| {side}x{side} | {} | {n} |",
            if ring { "ring" } else { "uniform" }
        );
        for m in [
            LabelMethod::Jfa(JfaVariant::OnePlusJfa),
            LabelMethod::JfaCertified(JfaVariant::OnePlusJfa),
            LabelMethod::Certified,
        ] {
            let mut e = Engine::new(
                EngineConfig::new(world, grid)
                    .backend(Backend::Gpu)
                    .labels(m),
            )
            .unwrap();
            let mut q = p.clone();
            e.integrate(&density, 0.0, &q).unwrap();
            let mut t = vec![];
            for r in 0..5 {
                for x in &mut q {
                    x.x += if r % 2 == 0 {
                        0.25 * cell
                    } else {
                        -0.25 * cell
                    };
                }
                let a = Instant::now();
                e.integrate(&density, 0.0, &q).unwrap();
                t.push(a.elapsed().as_secs_f64() * 1e3);
            }
            t.sort_by(|a, b| a.partial_cmp(b).unwrap());
            line += &format!(" {:.0} |", t[2]);
        }
        println!("{line}");
    }
}
