//! The paper's unicycle (eq. 7) with true actuator gains.
//!
//! State `(x, y, phi)` in metres and radians; inputs `u` (m/s) and `w` (rad/s) held over the
//! step; true gains `b = (b1, b2)`: `x' = b1 u cos(phi)`, `y' = b1 u sin(phi)`,
//! `phi' = b2 w`. Backward driving is simply `u < 0`.

use super::{rk4, wrap_angle, Pose};
use glam::DVec2;

/// The pose after driving `(u, w)` for `dt` seconds from `pose` with true gains `b`
/// (one RK4 step; the heading is wrapped to `(-pi, pi]`).
pub fn step(pose: Pose, b: DVec2, u: f64, w: f64, dt: f64) -> Pose {
    let (v, omega) = (b.x * u, b.y * w);
    let s = rk4::step([pose.x, pose.y, pose.phi], dt, |s: [f64; 3]| {
        [v * s[2].cos(), v * s[2].sin(), omega]
    });
    Pose::new(s[0], s[1], wrap_angle(s[2]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rk4_follows_the_exact_arc() {
        // Constant (v, omega): exact solution is a circular arc of radius v / omega.
        let (u, w, b) = (1.0, 0.5, DVec2::new(0.7, 1.3));
        let mut p = Pose::new(0.0, 0.0, 0.0);
        for _ in 0..100 {
            p = step(p, b, u, w, 0.01);
        }
        let (v, om, t) = (b.x * u, b.y * w, 1.0);
        let exact = DVec2::new(v / om * (om * t).sin(), v / om * (1.0 - (om * t).cos()));
        assert!((p.position() - exact).length() < 1e-10, "{p:?} vs {exact}");
        assert!((p.phi - om * t).abs() < 1e-12);
    }
}
