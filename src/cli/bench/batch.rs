//! `swarmcover bench --batch B`: every configuration as B independent worlds stepped in one
//! [`crate::BatchEngine`] call (as the Python environments step them), timed like the
//! single-world rows of [`super`] and reported in world-steps per second.

use super::{
    engine_config, median, random_positions, set_transfers, skipped, BenchArgs, BenchBackend,
    BenchRow, Plan,
};
use crate::error::{Error, Result};
use crate::Density;
use glam::DVec2;
use std::io::Write;
use std::time::Instant;

/// One batched step's input: world `w` with `sets[w]`, all at t = 0.
fn world_steps<'a>(sets: &'a [Vec<DVec2>], density: &'a Density) -> Vec<crate::WorldStep<'a>> {
    sets.iter()
        .enumerate()
        .map(|(world, positions)| crate::WorldStep {
            world,
            density,
            t: 0.0,
            positions,
        })
        .collect()
}

/// `--batch b`: every configuration as `b` worlds in one [`crate::BatchEngine`] call, world
/// `w` with its own random agents (seed + w); one warm-up, then up to `--repeats` timed
/// batched steps within the budget.
pub(super) fn measure_batch(
    args: &BenchArgs,
    p: &Plan,
    b: usize,
    progress: &mut dyn Write,
) -> Result<Vec<BenchRow>> {
    if b == 0 {
        return Err(Error::Input("--batch must be at least 1".into()));
    }
    let mut rows = Vec::new();
    for &(label, backend) in &p.backends {
        for &grid in &p.grids {
            let config = engine_config(args, p, grid, backend);
            let mut engine = match crate::BatchEngine::new(config, b) {
                Ok(e) => e,
                Err(e @ Error::NoAdapter { .. }) if args.backend == BenchBackend::Gpu => {
                    return Err(e)
                }
                Err(e @ (Error::LimitExceeded { .. } | Error::NoAdapter { .. })) => {
                    for set in &p.sets {
                        rows.push(skipped(label, label, grid, set.len(), e.to_string()));
                    }
                    continue;
                }
                Err(e) => return Err(e),
            };
            let name = engine.backend_name();
            let kind = if engine.transfers().is_some() {
                "gpu"
            } else {
                "cpu"
            };
            let shift = DVec2::new(0.25 * p.world.width() / grid.width as f64, 0.0);
            for set in &p.sets {
                let n = set.len();
                let worlds: Vec<Vec<DVec2>> = (0..b)
                    .map(|w| random_positions(n, &p.world, args.seed.wrapping_add(w as u64)))
                    .collect();
                let moved: Vec<Vec<DVec2>> = worlds
                    .iter()
                    .map(|s| s.iter().map(|&q| q + shift).collect())
                    .collect();
                let (even, odd) = (
                    world_steps(&moved, &p.density),
                    world_steps(&worlds, &p.density),
                );
                let start = Instant::now();
                engine.integrate(&odd)?;
                let warm = start.elapsed().as_secs_f64();
                let mut row = skipped(kind, &name, grid, n, String::new());
                row.batch = Some(b);
                row.warmup_ms = Some(warm * 1e3);
                let repeats = args
                    .repeats
                    .min(((args.budget - warm) / warm.max(1e-9)).floor().max(1.0) as usize);
                let before = engine.transfers();
                for k in 0..repeats {
                    let input = if k % 2 == 0 { &even } else { &odd };
                    let start = Instant::now();
                    std::hint::black_box(engine.integrate(input)?);
                    row.samples_ms.push(start.elapsed().as_secs_f64() * 1e3);
                }
                if let (Some(a), Some(t)) = (before, engine.transfers()) {
                    set_transfers(
                        &mut row,
                        t.since(&a),
                        repeats,
                        n * b,
                        grid.cells() as u64 * b as u64,
                    );
                }
                let ms = median(&row.samples_ms);
                row.ms_per_step = Some(ms);
                row.mcells_per_s = Some((grid.cells() * b) as f64 / (ms * 1e-3) / 1e6);
                row.world_steps_per_s = Some(b as f64 / (ms * 1e-3));
                row.skipped = None;
                let _ = writeln!(
                    progress,
                    "bench: {name} {}x{} N={n} x {b} worlds: {ms:.3} ms/step (median of {repeats})",
                    grid.width, grid.height
                );
                rows.push(row);
            }
        }
    }
    Ok(rows)
}
