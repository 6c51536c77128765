//! Where a scenario's agents start: listed poses, or seeded random ones, redrawn until they
//! lie in free space when the world has obstacles.

use super::{Scenario, AGENT_RADIUS};
use crate::agents::clearance::Clearance;
use crate::agents::Pose;
use crate::obstacles::Obstacles;
use glam::DVec2;

impl Scenario {
    /// Initial poses: as listed, or drawn uniformly (positions at least `margin` from the
    /// edges, headings in `[-pi, pi)`) from ChaCha8 seeded with `seed`. With obstacles a
    /// random start is redrawn until it lies in free space ([`AGENT_RADIUS`] from every
    /// obstacle, in a free cell); [`Scenario::validate`] has checked that one exists.
    pub fn initial_poses(&self) -> Vec<Pose> {
        if let Some(ps) = &self.agents.poses {
            return ps.iter().map(|p| Pose::new(p[0], p[1], p[2])).collect();
        }
        if let (Ok(Some(o)), Ok(world), Ok(grid)) = (self.obstacles(), self.world(), self.grid()) {
            if let Ok(frame) = crate::world::Frame::new(world, grid) {
                let mut rng = self.rng();
                let clearance = Clearance::new(&o, &frame);
                let poses: Option<Vec<Pose>> = (0..self.agents.count)
                    .map(|_| free_start(&o, &clearance, &frame, self, &mut rng))
                    .collect();
                if let Some(p) = poses {
                    return p;
                }
            }
        }
        use rand::Rng;
        let mut rng = self.rng();
        let m = self.agents.margin;
        let w = &self.world;
        (0..self.agents.count)
            .map(|_| {
                let x = rng.random_range(w.x0 + m..w.x1 - m);
                let y = rng.random_range(w.y0 + m..w.y1 - m);
                let phi = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                Pose::new(x, y, phi)
            })
            .collect()
    }
}

/// Draws to try for one random start in free space before giving up.
const START_TRIES: usize = 10_000;

/// Whether `q` lies in a blocked cell or within [`AGENT_RADIUS`] of an obstacle (its exact
/// distance, `clearance` of `o`): the start the motion safety filter
/// ([`crate::agents::safety`]) needs to keep every later pose as clear.
pub(super) fn in_obstacle(
    o: &Obstacles,
    clearance: &Clearance,
    frame: &crate::world::Frame,
    q: DVec2,
) -> bool {
    let (i, j) = frame.clamped_cell(q);
    o.contains(frame.cell_centre(i, j)) || clearance.distance(q) < AGENT_RADIUS
}

/// One random pose (as [`Scenario::initial_poses`] draws it) in free space, or `None`
/// after [`START_TRIES`] draws inside obstacles.
pub(super) fn free_start(
    o: &Obstacles,
    clearance: &Clearance,
    frame: &crate::world::Frame,
    s: &Scenario,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Option<Pose> {
    use rand::Rng;
    let (m, w) = (s.agents.margin, &s.world);
    for _ in 0..START_TRIES {
        let x = rng.random_range(w.x0 + m..w.x1 - m);
        let y = rng.random_range(w.y0 + m..w.y1 - m);
        let phi = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        if !in_obstacle(o, clearance, frame, DVec2::new(x, y)) {
            return Some(Pose::new(x, y, phi));
        }
    }
    None
}
