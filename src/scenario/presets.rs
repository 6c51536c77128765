//! Embedded scenario presets, selectable by name (`--preset NAME`).
//!
//! - `paper`: Section V of the paper with the printed gains (`presets/paper.toml`);
//! - `paper-tuned`: `paper` with the BGF set under which the estimates converge
//!   ([`crate::control::BgfParams::tuned`]: `R = 100 I`, `k0 = 1`, `P0 = 0.5 I`,
//!   `lambda_f = 10`);
//! - `swarm`: a large holonomic Lloyd run for scaling (`presets/swarm.toml`; set N and the
//!   grid with `--agents` and `--grid`).

use super::Scenario;
use crate::control::BgfParams;
use crate::error::{Error, Result};

/// Names of all presets.
pub const NAMES: [&str; 3] = ["paper", "paper-tuned", "swarm"];

const PAPER: &str = include_str!("presets/paper.toml");
const SWARM: &str = include_str!("presets/swarm.toml");

/// The preset called `name`.
pub fn preset(name: &str) -> Result<Scenario> {
    match name {
        "paper" => Scenario::from_toml(PAPER, "preset paper"),
        "paper-tuned" => {
            let mut s = Scenario::from_toml(PAPER, "preset paper")?;
            s.name = "paper-tuned".into();
            s.controller.bgf = BgfParams::tuned();
            Ok(s)
        }
        "swarm" => Scenario::from_toml(SWARM, "preset swarm"),
        other => Err(Error::Scenario {
            key: "preset".into(),
            reason: format!("unknown preset `{other}` (known: {})", NAMES.join(", ")),
        }),
    }
}
