//! Polar tracking errors and the forward/backward driving switch (eqs. 7, 37).
//!
//! Input: the agent's pose and its target (m). Output: the distance `e = |c - p|` (m), the
//! bearing `theta = atan2(c - p)` (rad), the heading error `psi` (rad) and the driving
//! direction. When the raw heading error `wrap(theta - phi)` is strictly beyond pi/2 in
//! magnitude, the agent drives backwards: it uses the reversed heading `phi + pi`, so
//! `psi <- wrap(psi - pi)` and the forward command's sign flips. Hence `|psi| <= pi/2`
//! always. Within [`E_MIN`] of the target the agent counts as on it: `e = psi = 0` (the
//! bearing of a target a micrometre away is numerical noise, and every law then commands
//! zero).

use crate::agents::{wrap_angle, Pose};
use glam::DVec2;
use std::f64::consts::FRAC_PI_2;

/// Distances at or below this (m) count as "on the target": `e = psi = 0` is reported.
pub const E_MIN: f64 = 1e-6;

/// Polar errors of one agent with respect to its target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Polar {
    /// Distance to the target (m), >= 0.
    pub e: f64,
    /// Heading error in the driving frame (rad), in `[-pi/2, pi/2]`.
    pub psi: f64,
    /// +1 driving forwards, -1 backwards (multiplies the forward command).
    pub direction: f64,
}

impl Polar {
    /// The errors of `pose` with respect to `target`.
    pub fn new(pose: Pose, target: DVec2) -> Polar {
        let d = target - pose.position();
        let e = d.length();
        if e.is_nan() || e <= E_MIN {
            return Polar {
                e: 0.0,
                psi: 0.0,
                direction: 1.0,
            };
        }
        let raw = wrap_angle(d.y.atan2(d.x) - pose.phi);
        if raw.abs() > FRAC_PI_2 {
            Polar {
                e,
                psi: wrap_angle(raw - std::f64::consts::PI),
                direction: -1.0,
            }
        } else {
            Polar {
                e,
                psi: raw,
                direction: 1.0,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn target_behind_reverses() {
        let p = Polar::new(Pose::new(0.0, 0.0, 0.0), DVec2::new(-2.0, 0.0));
        assert_eq!(p.direction, -1.0);
        assert!(p.psi.abs() < 1e-12);
        let q = Polar::new(Pose::new(0.0, 0.0, 0.0), DVec2::new(-1.0, -1.0));
        assert_eq!(q.direction, -1.0);
        assert!((q.psi - PI / 4.0).abs() < 1e-12);
    }

    #[test]
    fn switch_is_strict_at_half_pi() {
        let p = Polar::new(Pose::new(0.0, 0.0, 0.0), DVec2::new(0.0, 1.0));
        assert_eq!(p.direction, 1.0);
        assert!((p.psi - PI / 2.0).abs() < 1e-12);
    }

    #[test]
    fn on_target_is_zero() {
        let p = Polar::new(Pose::new(1.0, 1.0, 2.0), DVec2::new(1.0, 1.0));
        assert_eq!((p.e, p.psi, p.direction), (0.0, 0.0, 1.0));
    }
}
