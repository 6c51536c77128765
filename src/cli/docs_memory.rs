//! The device-memory table of BENCHMARKS.md, measured from the buffers a GPU step holds.
//!
//! Three GPU engines, each on its own device, run one step at [`MEASURED_AT`] (uniform
//! density, agents on a fixed low-discrepancy sequence, the engine's defaults: exact labels,
//! neighbour pairs, no label read-back); the bytes every buffer holds afterwards come from
//! the device's ledger ([`crate::gpu::GpuContext::device_bytes`]). Each buffer's size is then
//! fitted exactly as `a * cells + b * agents + c` (three configurations, three unknowns),
//! which gives its bytes per cell and per agent and the extrapolation to [`EXTRAPOLATED`].
//! Buffer sizes do not depend on the adapter (only its limits could cap them, far above
//! these sizes), so any adapter, software included, regenerates the same table.

use crate::density::Density;
use crate::error::{Error, Result};
use crate::world::{Grid, World};
use crate::{Backend, Engine, EngineConfig};
use glam::DVec2;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// (grid side, agents) of the measured steps. Powers of two, so that the k-d tree's node
/// counts (a power-of-two shape) are exactly linear in N across them; cells and N not in
/// one ratio, so that the fit is determined; 16 N neighbour pairs below the cap in each.
pub const MEASURED_AT: [(u32, usize); 3] = [(256, 1024), (512, 4096), (1024, 4096)];

/// (grid side, agents) the fit is extrapolated to: 4096^2 with 2^20 agents.
pub const EXTRAPOLATED: (u32, usize) = (4096, 1 << 20);

/// `n` points of the R2 low-discrepancy sequence over a 10 x 10 m world.
fn positions(n: usize) -> Vec<DVec2> {
    const G: f64 = 1.324_717_957_244_746; // the plastic number
    let (a1, a2) = (1.0 / G, 1.0 / (G * G));
    (0..n)
        .map(|k| {
            let k = k as f64 + 1.0;
            DVec2::new((0.5 + a1 * k).fract(), (0.5 + a2 * k).fract()) * 10.0
        })
        .collect()
}

/// The live bytes per buffer after one step at `side`^2 with `n` agents, or `None` without
/// an adapter.
fn measure(side: u32, n: usize) -> Result<Option<BTreeMap<&'static str, u64>>> {
    let world = World::new(0.0, 0.0, 10.0, 10.0)?;
    let config = EngineConfig::new(world, Grid::new(side, side)?).backend(Backend::Gpu);
    let mut engine = match Engine::new(config) {
        Ok(e) => e,
        Err(Error::NoAdapter { .. }) => return Ok(None),
        Err(e) => return Err(e),
    };
    engine.integrate(&Density::uniform(1.0)?, 0.0, &positions(n))?;
    let ctx = engine.gpu_context().expect("a GPU engine has a device");
    Ok(Some(ctx.device_bytes().into_iter().collect()))
}

/// Solves `a * cells + b * n + c = bytes` through the three measured points.
fn fit(points: &[(f64, f64, f64); 3]) -> [f64; 3] {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let rows = points.map(|(c, n, _)| [c, n, 1.0]);
    let d = det(rows);
    assert!(
        d != 0.0,
        "the measured configurations must determine the fit"
    );
    std::array::from_fn(|col| {
        let mut m = rows;
        for (r, p) in m.iter_mut().zip(points) {
            r[col] = p.2;
        }
        det(m) / d
    })
}

/// `2^k` for powers of two, else the number.
fn agents(n: usize) -> String {
    if n.is_power_of_two() {
        format!("2^{}", n.trailing_zeros())
    } else {
        n.to_string()
    }
}

/// Buffers sized from the previous step's output (the neighbour pairs, and the read-back
/// staging that holds them): not linear in cells and N, so not fitted.
const ON_DEMAND: [&str; 2] = ["pairs", "read-back"];

/// A fitted coefficient with 2 decimals, `0` for what rounds to zero (no `-0.00`).
fn coefficient(v: f64) -> String {
    if v.abs() < 0.005 {
        "0".into()
    } else {
        format!("{v:.2}")
    }
}

fn mib(bytes: f64) -> String {
    format!("{:.2}", bytes / f64::from(1u32 << 20))
}

/// The table, or `None` where no adapter exists.
pub fn table() -> Result<Option<String>> {
    let mut measured = Vec::new();
    for (side, n) in MEASURED_AT {
        match measure(side, n)? {
            Some(m) => measured.push(m),
            None => return Ok(None),
        }
    }
    let labels: std::collections::BTreeSet<&str> =
        measured.iter().flat_map(|m| m.keys().copied()).collect();
    let head: Vec<String> = MEASURED_AT
        .iter()
        .map(|(s, n)| format!("{s}^2, N = {} (MiB)", agents(*n)))
        .collect();
    let (xs, xn) = (f64::from(EXTRAPOLATED.0).powi(2), EXTRAPOLATED.1 as f64);
    let mut t = format!(
        "| buffer | {} | B per cell | B per agent | fixed (B) | {}^2, N = {} (MiB, fitted) |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|\n",
        head.join(" | "),
        EXTRAPOLATED.0,
        agents(EXTRAPOLATED.1)
    );
    let mut totals = [0.0f64; 4];
    for label in labels {
        let bytes: Vec<f64> = measured
            .iter()
            .map(|m| m.get(label).copied().unwrap_or(0) as f64)
            .collect();
        let points: [(f64, f64, f64); 3] = std::array::from_fn(|k| {
            let (s, n) = MEASURED_AT[k];
            (f64::from(s).powi(2), n as f64, bytes[k])
        });
        for (k, v) in bytes.iter().enumerate() {
            totals[k] += v;
        }
        let measured: Vec<String> = bytes.iter().map(|&v| mib(v)).collect();
        if ON_DEMAND.contains(&label) {
            let _ = writeln!(
                t,
                "| {label} | {} | on demand | on demand | | - |",
                measured.join(" | ")
            );
            continue;
        }
        let [a, b, c] = fit(&points);
        let at = a * xs + b * xn + c;
        totals[3] += at;
        let _ = writeln!(
            t,
            "| {label} | {} | {} | {} | {} | {} |",
            measured.join(" | "),
            coefficient(a),
            coefficient(b),
            coefficient(c),
            mib(at)
        );
    }
    let _ = writeln!(
        t,
        "| **all** | {} | | | | **{}** (without {}) |",
        totals[..3]
            .iter()
            .map(|&v| format!("**{}**", mib(v)))
            .collect::<Vec<_>>()
            .join(" | "),
        mib(totals[3]),
        ON_DEMAND.join(" and ")
    );
    Ok(Some(t))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_recovers_a_linear_size() {
        let size = |c: f64, n: f64| 16.0 * c + 80.0 * n + 4096.0;
        let points = MEASURED_AT.map(|(s, n)| {
            let (c, n) = (f64::from(s).powi(2), n as f64);
            (c, n, size(c, n))
        });
        let [a, b, c] = fit(&points);
        assert!((a - 16.0).abs() < 1e-9 && (b - 80.0).abs() < 1e-9 && (c - 4096.0).abs() < 1e-6);
    }

    #[test]
    fn positions_are_inside_the_world_and_distinct() {
        let p = positions(1000);
        assert!(p
            .iter()
            .all(|q| (0.0..10.0).contains(&q.x) && (0.0..10.0).contains(&q.y)));
        let mut keys: Vec<(u64, u64)> = p.iter().map(|q| (q.x.to_bits(), q.y.to_bits())).collect();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), 1000);
    }
}
