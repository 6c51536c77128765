//! Feedback linearisation (eqs. 9-14) on the nominal model `b = (1, 1)`.
//!
//! Inverting the nominal eq. (7) for the desired dynamics of [`Shaping`] gives
//! `u = k_e e / cos(psi)` (m/s, signed by the driving direction) and
//! `w = k_e tan(psi) + k_psi psi` (rad/s), i.e. `(u, w) = Y (1, 1)`. With true gains
//! `b != (1, 1)` the inversion is wrong: `e' = -b1 k_e e` still converges but
//! `psi' = (b1 - b2) k_e tan(psi) - b2 k_psi psi`, which is unstable at `psi = 0` once
//! `4 (b1 - b2) Kd1 > b2 Kd2` (at the paper's gains, `b1 > 1.25 b2`).

use super::{Command, Controller, Observation, Polar, Shaping};

/// The FL controller; stateless.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fl {
    /// The desired dynamics.
    pub shaping: Shaping,
}

impl Fl {
    /// An FL controller with the given desired dynamics.
    pub fn new(shaping: Shaping) -> Fl {
        Fl { shaping }
    }
}

impl Controller for Fl {
    fn name(&self) -> &'static str {
        "fl"
    }

    fn command(&mut self, obs: &Observation<'_>) -> Command {
        let p = Polar::new(obs.pose, obs.target);
        let y = self.shaping.regressor(&p);
        Command::Unicycle {
            u: p.direction * y.x,
            w: y.y,
        }
    }
}
