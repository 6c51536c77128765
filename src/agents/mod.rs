//! Agents: the simulated robots the controllers drive.
//!
//! Inputs: a [`Command`] per step (held constant over the step) and the step length `dt` (s).
//! Output: the new [`Pose`]. Two kinematic models:
//! - [`unicycle`]: the paper's eq. (7) robot, `x' = b1 u cos(phi)`, `y' = b1 u sin(phi)`,
//!   `phi' = b2 w`, with true actuator gains `b = (b1, b2)` that no controller is told;
//! - [`holonomic`]: a single integrator `p' = b1 v` for large Lloyd swarms (no heading).
//!
//! Both are advanced by the fixed-step classical RK4 of [`rk4`] with the commanded inputs
//! held over the step. Invariants: a pose that starts finite stays finite (non-finite
//! commands are replaced by zero before they are applied, optional limits clip |u|, |w|
//! and |v|), and the heading is kept wrapped to `(-pi, pi]`.
//!
//! With obstacles, [`safety`] filters every command before it is applied so that no pose
//! comes within the body radius of an obstacle ([`clearance`]: the distance it keeps).

pub mod clearance;
pub mod holonomic;
pub mod rk4;
pub mod safety;
pub mod unicycle;

use glam::DVec2;

/// Position (m) and heading (rad, wrapped to `(-pi, pi]`) of one agent.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// x position (m).
    pub x: f64,
    /// y position (m).
    pub y: f64,
    /// Heading (rad); measured counter-clockwise from +x.
    pub phi: f64,
}

impl Pose {
    /// A pose from position (m) and heading (rad); the heading is wrapped.
    pub fn new(x: f64, y: f64, phi: f64) -> Pose {
        Pose {
            x,
            y,
            phi: wrap_angle(phi),
        }
    }

    /// The position (m).
    pub fn position(&self) -> DVec2 {
        DVec2::new(self.x, self.y)
    }

    /// Whether all three components are finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.phi.is_finite()
    }
}

/// Wraps an angle (rad) to `(-pi, pi]`; non-finite input gives 0.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if !a.is_finite() {
        return 0.0;
    }
    let r = a.rem_euclid(TAU); // [0, 2 pi)
    if r > PI {
        r - TAU
    } else {
        r
    }
}

/// What a controller asks an agent to do over one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    /// Unicycle inputs: forward command `u` (m/s at nominal gain) and turn command `w`
    /// (rad/s at nominal gain). Negative `u` drives backwards.
    Unicycle {
        /// Forward command (m/s).
        u: f64,
        /// Turn-rate command (rad/s).
        w: f64,
    },
    /// A holonomic velocity command (m/s).
    Velocity(DVec2),
}

/// Optional magnitude limits on the commands an agent accepts; `None` means unlimited.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Largest |u| (unicycle) or |v| (holonomic), m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_u: Option<f64>,
    /// Largest |w| (rad/s), unicycles only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_w: Option<f64>,
}

impl Limits {
    /// `v` with NaN/inf replaced by 0 and clipped to `[-max, max]` when a limit is set.
    pub(crate) fn clip(v: f64, max: Option<f64>) -> f64 {
        let v = if v.is_finite() { v } else { 0.0 };
        match max {
            Some(m) => v.clamp(-m, m),
            None => v,
        }
    }

    /// The command as the agent actually applies it: finite and within the limits.
    pub fn apply(&self, command: Command) -> Command {
        match command {
            Command::Unicycle { u, w } => Command::Unicycle {
                u: Limits::clip(u, self.max_u),
                w: Limits::clip(w, self.max_w),
            },
            Command::Velocity(v) => {
                let v = if v.is_finite() { v } else { DVec2::ZERO };
                match self.max_u {
                    Some(m) if v.length() > m => Command::Velocity(v * (m / v.length())),
                    _ => Command::Velocity(v),
                }
            }
        }
    }
}

/// The kinematic model of an agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// The paper's unicycle (eq. 7).
    Unicycle,
    /// A holonomic single integrator.
    Holonomic,
}

/// One simulated agent: its pose, its true gains and its limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Agent {
    /// Current pose.
    pub pose: Pose,
    /// True actuator gains `b = (b1, b2)` (dimensionless; nominal (1, 1)). Unknown to
    /// controllers.
    pub gains: DVec2,
    /// Command limits.
    pub limits: Limits,
    /// Kinematic model.
    pub model: Model,
}

impl Agent {
    /// An agent with the given pose, gains, limits and model.
    pub fn new(pose: Pose, gains: DVec2, limits: Limits, model: Model) -> Agent {
        Agent {
            pose,
            gains,
            limits,
            model,
        }
    }

    /// The true inverse gains `a = (1/b1, 1/b2)` the adaptive controller estimates.
    pub fn true_parameters(&self) -> DVec2 {
        DVec2::new(1.0 / self.gains.x, 1.0 / self.gains.y)
    }

    /// Applies `command` (clipped by the limits) for `dt` seconds with one RK4 step and
    /// returns the command as applied. A command that does not fit the model (a velocity for
    /// a unicycle, or the reverse) is converted: a unicycle given a velocity drives its
    /// projection on the heading, a holonomic agent given (u, w) drives `u` along its heading.
    pub fn step(&mut self, command: Command, dt: f64) -> Command {
        let applied = self.limits.apply(command);
        let next = match (self.model, applied) {
            (Model::Unicycle, Command::Unicycle { u, w }) => {
                unicycle::step(self.pose, self.gains, u, w, dt)
            }
            (Model::Unicycle, Command::Velocity(v)) => {
                let h = DVec2::from_angle(self.pose.phi);
                unicycle::step(self.pose, self.gains, v.dot(h), 0.0, dt)
            }
            (Model::Holonomic, Command::Velocity(v)) => {
                holonomic::step(self.pose, self.gains.x, v, dt)
            }
            (Model::Holonomic, Command::Unicycle { u, .. }) => holonomic::step(
                self.pose,
                self.gains.x,
                DVec2::from_angle(self.pose.phi) * u,
                dt,
            ),
        };
        if next.is_finite() {
            self.pose = next;
        }
        applied
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_stays_in_half_open_interval() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap_angle(f64::NAN), 0.0);
        for k in -20..20 {
            let a = wrap_angle(0.3 + k as f64);
            assert!(a > -PI && a <= PI);
        }
    }

    #[test]
    fn limits_clip_and_sanitise() {
        let l = Limits {
            max_u: Some(1.0),
            max_w: Some(2.0),
        };
        assert_eq!(
            l.apply(Command::Unicycle {
                u: 5.0,
                w: f64::NAN
            }),
            Command::Unicycle { u: 1.0, w: 0.0 }
        );
        match l.apply(Command::Velocity(DVec2::new(3.0, 4.0))) {
            Command::Velocity(v) => assert!((v - DVec2::new(0.6, 0.8)).length() < 1e-15),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn non_finite_commands_keep_the_pose_finite() {
        let mut a = Agent::new(
            Pose::new(1.0, 2.0, 0.5),
            DVec2::ONE,
            Limits::default(),
            Model::Unicycle,
        );
        a.step(
            Command::Unicycle {
                u: f64::INFINITY,
                w: f64::NAN,
            },
            0.01,
        );
        assert_eq!(a.pose, Pose::new(1.0, 2.0, 0.5));
        a.step(Command::Unicycle { u: 1e300, w: 1e300 }, 0.01);
        assert!(a.pose.is_finite());
    }
}
