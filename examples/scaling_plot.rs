//! Draws the scaling figure (`docs/img/scaling.png`) from `swarmcover bench --json` output:
//! time per step against grid cells + agents, log-log, with the memory-traffic floor (a
//! plain copy of each configuration's unavoidable bytes, measured here and now).
//!
//! `cargo run --release --example scaling_plot -- bench.json docs/img/scaling.png`

use swarmcover::plots::scaling;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [input, output] = &args[..] else {
        eprintln!("usage: scaling_plot BENCH.json OUT.png");
        std::process::exit(2);
    };
    let run = || -> swarmcover::Result<()> {
        let text = std::fs::read_to_string(input).map_err(|e| swarmcover::Error::Io {
            path: input.clone(),
            source: e,
        })?;
        let points = scaling::read_bench_json(&text, input)?;
        let floor: Vec<f64> = points
            .iter()
            .map(|p| scaling::copy_floor_ms(scaling::step_bytes(p.cells, p.n), 7))
            .collect();
        for (p, f) in points.iter().zip(&floor) {
            println!(
                "cells {:>9} N {:>8}: {:>9.3} ms/step, floor {:>7.3} ms ({:.0}x)",
                p.cells,
                p.n,
                p.ms,
                f,
                p.ms / f
            );
        }
        let title = format!("Time per step, {}", points[0].backend_name);
        scaling::plot_scaling(&points, &floor, &title, std::path::Path::new(output))
    };
    if let Err(e) = run() {
        eprintln!("scaling_plot: {e}");
        std::process::exit(1);
    }
}
