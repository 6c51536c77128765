//! The baseline law, eq. (8) after Luna et al.
//!
//! `u = gamma e cos(psi)` (m/s, signed by the driving direction), `w = lambda psi +
//! gamma sin(psi) cos(psi)` (rad/s). For a target at rest and `b = (1, 1)` the Lyapunov
//! function `V = e^2/2 + psi^2/2` has `V' = -gamma e^2 cos^2(psi) - lambda psi^2 <= 0`.
//! (The print's `2 gamma sin cos + lambda (psi + theta)` uses `theta` as a goal orientation,
//! which coverage does not have.)

use super::{Command, Controller, Observation, Polar};

/// Gains of eq. (8).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaselineParams {
    /// `gamma` (1/s), > 0.
    pub gamma: f64,
    /// `lambda` (1/s), > 0.
    pub lambda: f64,
}

impl Default for BaselineParams {
    /// `gamma = 1.6`, `lambda = 0.4`: the rates of FL at the paper's gains with `S = 1`.
    fn default() -> BaselineParams {
        BaselineParams {
            gamma: 1.6,
            lambda: 0.4,
        }
    }
}

/// The eq. (8) controller; stateless.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Baseline {
    /// Its gains.
    pub params: BaselineParams,
}

impl Baseline {
    /// A baseline controller with the given gains.
    pub fn new(params: BaselineParams) -> Baseline {
        Baseline { params }
    }
}

impl Controller for Baseline {
    fn name(&self) -> &'static str {
        "baseline"
    }

    fn command(&mut self, obs: &Observation<'_>) -> Command {
        let p = Polar::new(obs.pose, obs.target);
        let BaselineParams { gamma, lambda } = self.params;
        let (s, c) = p.psi.sin_cos();
        Command::Unicycle {
            u: p.direction * gamma * p.e * c,
            w: lambda * p.psi + gamma * s * c,
        }
    }
}
