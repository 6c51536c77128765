//! Embedded scenario presets, selectable by name (`--preset NAME`).
//!
//! - `paper`: Section V of the paper with the printed gains (`presets/paper.toml`);
//! - `paper-tuned`: `paper` with the BGF set under which the estimates converge
//!   ([`crate::control::BgfParams::tuned`]: `R = 100 I`, `k0 = 1`, `P0 = 0.5 I`,
//!   `lambda_f = 10`);
//! - `swarm`: a large holonomic Lloyd run for scaling (`presets/swarm.toml`; set N and the
//!   grid with `--agents` and `--grid`);
//! - `rooms`: four rooms joined by 1 m doors, hot spots appearing over time, 12 unicycles
//!   under BGF (`presets/rooms.toml`).

use super::Scenario;
use crate::control::BgfParams;
use crate::error::{Error, Result};

/// Names of all presets.
pub const NAMES: [&str; 4] = ["paper", "paper-tuned", "swarm", "rooms"];

const PAPER: &str = include_str!("presets/paper.toml");
const SWARM: &str = include_str!("presets/swarm.toml");
const ROOMS: &str = include_str!("presets/rooms.toml");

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
        "rooms" => Scenario::from_toml(ROOMS, "preset rooms"),
        other => Err(Error::Scenario {
            key: "preset".into(),
            reason: format!("unknown preset `{other}` (known: {})", NAMES.join(", ")),
        }),
    }
}
