//! A holonomic single integrator for large Lloyd swarms: `p' = b1 v`, heading unchanged.
//!
//! Input: velocity command `v` (m/s) held over the step, true speed gain `b1`. With a
//! constant command RK4 reduces to the exact update `p + b1 v dt`.

use super::{rk4, Pose};
use glam::DVec2;

/// The pose after moving with velocity command `v` (m/s) for `dt` (s) at speed gain `b1`.
pub fn step(pose: Pose, b1: f64, v: DVec2, dt: f64) -> Pose {
    let d = v * b1;
    let s = rk4::step([pose.x, pose.y, pose.phi], dt, |_| [d.x, d.y, 0.0]);
    Pose::new(s[0], s[1], s[2])
}
