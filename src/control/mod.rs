//! Controllers: one trait, one module per control law.
//!
//! Every step each agent's controller gets an [`Observation`] with only what that agent can
//! know (its own pose, its own last applied input, its Voronoi centroid, the estimates its
//! Voronoi neighbours share) and returns a [`Command`]. The laws, after the paper's eqs.
//! (7)-(30) as read by `docs/paper.md`:
//! - [`baseline`]: eq. (8), `u = gamma e cos(psi)`, `w = lambda psi + gamma sin cos`;
//! - [`fl`]: feedback linearisation on the nominal model, eq. (14);
//! - [`bgf`]: the bounded-gain-forgetting composite adaptive controller, eqs. (24)-(30);
//! - [`lloyd`]: the holonomic Lloyd law `p' = -k (p - C)`.
//!
//! Shared pieces: [`polar`] (the polar errors `e`, `psi` and the forward/backward switch) and
//! [`shaping`] (the desired error dynamics and the regressor `Y` shared by FL and BGF).
//! Invariant: every command returned is finite.

pub mod baseline;
pub mod bgf;
pub mod fl;
pub mod lloyd;
pub mod polar;
pub mod shaping;

pub use crate::agents::{Command, Model, Pose};
pub use baseline::{Baseline, BaselineParams};
pub use bgf::{Bgf, BgfParams};
pub use fl::Fl;
pub use lloyd::{Lloyd, LloydParams};
pub use polar::Polar;
pub use shaping::Shaping;

use glam::DVec2;

/// What one agent knows at one step.
#[derive(Clone, Copy, Debug)]
pub struct Observation<'a> {
    /// Simulation time (s).
    pub t: f64,
    /// Step length (s); the command is held for this long.
    pub dt: f64,
    /// The agent's own pose, measured now.
    pub pose: Pose,
    /// The centroid of the agent's Voronoi cell (m).
    pub target: DVec2,
    /// The command the agent applied over the previous step (after its limits), `None` at
    /// the first step.
    pub applied: Option<Command>,
    /// The parameter estimates its current Voronoi neighbours share (for consensus).
    pub neighbour_estimates: &'a [DVec2],
}

/// A per-agent control law.
pub trait Controller: Send {
    /// The law's short name (`baseline`, `fl`, `bgf`, `lloyd`).
    fn name(&self) -> &'static str;

    /// The kinematic model the law is written for.
    fn model(&self) -> Model {
        Model::Unicycle
    }

    /// The command for this step; also advances any internal state (filters, estimates) by
    /// `obs.dt`. Always finite.
    fn command(&mut self, obs: &Observation<'_>) -> Command;

    /// The current estimate of the inverse gains `a = (1/b1, 1/b2)`; laws that do not adapt
    /// report the nominal model they assume, `(1, 1)`.
    fn estimate(&self) -> DVec2 {
        DVec2::ONE
    }
}

/// Which control law to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// Eq. (8).
    Baseline,
    /// Feedback linearisation, eq. (14).
    Fl,
    /// BGF composite adaptive control, eqs. (24)-(30).
    Bgf,
    /// Holonomic Lloyd descent.
    Lloyd,
}

impl ControllerKind {
    /// The name used on the command line and in scenario files.
    pub fn name(&self) -> &'static str {
        match self {
            ControllerKind::Baseline => "baseline",
            ControllerKind::Fl => "fl",
            ControllerKind::Bgf => "bgf",
            ControllerKind::Lloyd => "lloyd",
        }
    }

    /// Parses a name as written by [`ControllerKind::name`].
    pub fn parse(s: &str) -> Option<ControllerKind> {
        [
            ControllerKind::Baseline,
            ControllerKind::Fl,
            ControllerKind::Bgf,
            ControllerKind::Lloyd,
        ]
        .into_iter()
        .find(|k| k.name() == s.trim())
    }

    /// The kinematic model agents driven by this law have.
    pub fn model(&self) -> Model {
        match self {
            ControllerKind::Lloyd => Model::Holonomic,
            _ => Model::Unicycle,
        }
    }
}

/// Which law to run and all its parameters (each law reads its own part): the
/// `[controller]` table of a scenario file.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// The law.
    pub kind: ControllerKind,
    /// Desired error dynamics shared by FL and BGF (eqs. 13, 31).
    pub shaping: Shaping,
    /// Eq. (8) gains.
    pub baseline: BaselineParams,
    /// BGF parameters (eqs. 24-30).
    pub bgf: BgfParams,
    /// Lloyd gain.
    pub lloyd: LloydParams,
}

impl Default for ControllerConfig {
    /// BGF with every parameter at the paper's printed value.
    fn default() -> ControllerConfig {
        ControllerConfig {
            kind: ControllerKind::Bgf,
            shaping: Shaping::default(),
            baseline: BaselineParams::default(),
            bgf: BgfParams::default(),
            lloyd: LloydParams::default(),
        }
    }
}

/// A fresh controller for one agent, of the kind and with the parameters of `params`.
pub fn build(params: &ControllerConfig) -> Box<dyn Controller> {
    match params.kind {
        ControllerKind::Baseline => Box::new(Baseline::new(params.baseline)),
        ControllerKind::Fl => Box::new(Fl::new(params.shaping)),
        ControllerKind::Bgf => Box::new(Bgf::new(params.shaping, params.bgf)),
        ControllerKind::Lloyd => Box::new(Lloyd::new(params.lloyd)),
    }
}
