//! The holonomic Lloyd law `p' = -k (p - C)` for large swarms (no heading).
//!
//! Output: a velocity command `-k (p - C)` (m/s) towards the Voronoi centroid `C`; with
//! `b1 = 1` the distance to a fixed centroid decays as `exp(-k t)`.

use super::{Command, Controller, Model, Observation};

/// Gain of the Lloyd law.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LloydParams {
    /// `k` (1/s), > 0.
    pub k: f64,
}

impl Default for LloydParams {
    /// `k = 1`.
    fn default() -> LloydParams {
        LloydParams { k: 1.0 }
    }
}

/// The Lloyd controller; stateless.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lloyd {
    /// Its gain.
    pub params: LloydParams,
}

impl Lloyd {
    /// A Lloyd controller with gain `params.k`.
    pub fn new(params: LloydParams) -> Lloyd {
        Lloyd { params }
    }
}

impl Controller for Lloyd {
    fn name(&self) -> &'static str {
        "lloyd"
    }

    fn model(&self) -> Model {
        Model::Holonomic
    }

    fn command(&mut self, obs: &Observation<'_>) -> Command {
        Command::Velocity((obs.target - obs.pose.position()) * self.params.k)
    }
}
