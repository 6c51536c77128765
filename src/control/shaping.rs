//! The desired error dynamics shared by FL and BGF (eqs. 13, 31) and the regressor `Y`
//! (eq. 19).
//!
//! With `x = (e, psi)`, `K = diag(4 cos(psi) + xi, 1)` and `Kd = diag(Kd1, Kd2)`, the desired
//! dynamics are `x'_d = -S K Kd x`: `e'_d = -k_e e` with `k_e = S (4 cos(psi) + xi) Kd1` and
//! `psi'_d = -k_psi psi` with `k_psi = S Kd2` (both 1/s). The input realising them on the
//! model with inverse gains `a` is `(u, w) = Y a` with the diagonal regressor
//! `Y = diag(k_e e / cos(psi), k_psi psi + k_e tan(psi))` (m/s and rad/s). `cos(psi)` is
//! floored at [`COS_FLOOR`] so that `Y` stays finite at `|psi| = pi/2`.

use super::polar::Polar;
use glam::DVec2;

/// Floor on `cos(psi)` in `1/cos` and `tan` (dimensionless).
pub const COS_FLOOR: f64 = 1e-6;

/// Desired-dynamics parameters (eqs. 13, 31).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Shaping {
    /// Overall rate scale `S` (dimensionless). 1 is the literal eq. (31); the paper's eqs.
    /// (36)/(42) imply `S = chi0 = 0.1`, ten times slower.
    pub s: f64,
    /// The small positive `xi` of `K` (eq. 13).
    pub xi: f64,
    /// `Kd = diag(Kd1, Kd2)` (1/s).
    pub kd: [f64; 2],
}

impl Default for Shaping {
    /// The paper's values: `S = 1`, `xi = 0.01`, `Kd = (0.4, 0.4)`.
    fn default() -> Shaping {
        Shaping {
            s: 1.0,
            xi: 0.01,
            kd: [0.4, 0.4],
        }
    }
}

impl Shaping {
    /// The rates `(k_e, k_psi)` (1/s) at heading error `psi` (rad).
    pub fn rates(&self, psi: f64) -> (f64, f64) {
        (
            self.s * (4.0 * psi.cos() + self.xi) * self.kd[0],
            self.s * self.kd[1],
        )
    }

    /// The diagonal of the regressor `Y` at the polar errors `p` (driving frame).
    pub fn regressor(&self, p: &Polar) -> DVec2 {
        let (k_e, k_psi) = self.rates(p.psi);
        let c = p.psi.cos().max(COS_FLOOR);
        DVec2::new(k_e * p.e / c, k_psi * p.psi + k_e * p.psi.sin() / c)
    }
}
