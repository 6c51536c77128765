//! The `swarmcover` command line: one module per subcommand.

pub mod bench;
pub mod cells;
pub mod compare;
pub mod docs;
pub mod docs_memory;
pub mod frames;
pub mod info;
pub mod plot;
pub mod positions_csv;
pub mod progress;
pub mod run;
pub mod sweep;

use crate::error::{Error, Result};

/// Parses `x0,y0,x1,y1` into a world rectangle.
pub fn parse_world(s: &str) -> Result<crate::World> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| Error::InvalidWorld(format!("expected x0,y0,x1,y1 numbers, got `{s}`")))?;
    match v[..] {
        [x0, y0, x1, y1] => crate::World::new(x0, y0, x1, y1),
        _ => Err(Error::InvalidWorld(format!(
            "expected 4 numbers x0,y0,x1,y1, got `{s}`"
        ))),
    }
}

/// Parses `WxH` (or a single `N` for N x N) into a grid.
pub fn parse_grid(s: &str) -> Result<crate::Grid> {
    let bad = || Error::InvalidGrid(format!("expected WxH (e.g. 256x256) or N, got `{s}`"));
    let (w, h) = match s.split_once(['x', 'X']) {
        Some((w, h)) => (
            w.trim().parse().map_err(|_| bad())?,
            h.trim().parse().map_err(|_| bad())?,
        ),
        None => {
            let n = s.trim().parse().map_err(|_| bad())?;
            (n, n)
        }
    };
    crate::Grid::new(w, h)
}
