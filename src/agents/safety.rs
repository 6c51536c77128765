//! Motion safety: the filter every command passes between its controller and its agent
//! when the world has obstacles.
//!
//! Inputs: the agent (pose, true gains, limits, model), the command its controller gave
//! (after the agent's limits), its steering waypoint, the step `dt` (s) and the obstacles'
//! [`Clearance`]. Output: the command to apply over the step.
//!
//! # The invariant
//!
//! Let `d(p)` be the distance from `p` to the nearest obstacle and `R` the body radius
//! ([`AGENT_RADIUS`]). A step from `p` to `p'` along a path of length `L` is *admissible*
//! when `d(p') >= R` (at the end of the step the body overlaps no obstacle) and
//! `L <= d(p) + d(p') - R`: a point of the path at arc length `s` lies within `s` of `p`
//! and `L - s` of `p'`, so the centre's whole path keeps at least
//! `(d(p) + d(p') - L) / 2 >= R / 2` from every obstacle and never enters one between two
//! poses either. **No pose ever comes within `R` of an obstacle, given a start that does
//! not** (what a scenario's start check demands), whatever the controller commands, on
//! both models. (A pose already within `R` may only move away: `d(p') >= d(p)`.)
//!
//! # The filter
//!
//! A command whose step is admissible passes unchanged, bit for bit: a run whose agents
//! never come near an obstacle is exactly the unfiltered run, and without obstacles there is
//! no filter at all. Otherwise the step is scaled: the largest fraction of the forward
//! speed `u` (unicycles, turn rate kept) or of the velocity (holonomic) whose step is
//! admissible, found by bisection ([`BISECTIONS`] halvings). A holonomic agent also tries
//! the velocity without its component towards the nearest obstacle (sliding along it) and
//! keeps the step that moves farther along the command. A unicycle whose forward speed is
//! cut below half turns in place instead, towards its waypoint's direction slid along the
//! obstacle and tilted away from it ([`TILT`]), so its next steps drive along the wall
//! rather than into it.
//!
//! # Why it cannot livelock or hang
//!
//! Standing still, and a unicycle turning in place, do not move the centre, so the step of
//! fraction 0 is always admissible: a safe command always exists, and the filter returns one
//! after a fixed number of trial steps. It never waits for a condition to change. Progress
//! is the waypoints' job (`src/engine/geo.rs`): they lie in the free space of the obstacles
//! grown by `R` plus half a cell, where straight paths between them are admissible, so the
//! filter only trims the controllers' arcs where they would cut a corner.
//!
//! The filter models an onboard safety layer that knows the map and the robot's motion: in
//! simulation it predicts each step with the agent's true gains (a real robot would add a
//! margin for what it does not know about them).

use super::clearance::Clearance;
use super::{wrap_angle, Agent, Command, Model, Pose};
use crate::obstacles::{Obstacles, AGENT_RADIUS};
use crate::world::Frame;
use glam::DVec2;

/// Halvings of the speed fraction: the step found is within `2^-BISECTIONS` of the longest
/// admissible fraction.
pub const BISECTIONS: u32 = 30;

/// How far (as a fraction of the slide direction) a blocked unicycle turns away from the
/// obstacle in front of it, so that driving on moves it off the wall rather than along its
/// exact edge.
pub const TILT: f64 = 0.25;

/// The turn rate (rad/s per rad of heading error) of a blocked unicycle turning in place.
pub const TURN_GAIN: f64 = 2.0;

/// The motion safety filter (see the module docs).
#[derive(Clone, Debug)]
pub struct MotionGuard {
    clearance: Clearance,
    radius: f64,
}

impl MotionGuard {
    /// The filter for `obstacles` (image obstacles rasterised on `frame`), body radius
    /// [`AGENT_RADIUS`].
    pub fn new(obstacles: &Obstacles, frame: &Frame) -> MotionGuard {
        MotionGuard {
            clearance: Clearance::new(obstacles, frame),
            radius: AGENT_RADIUS,
        }
    }

    /// The distances it keeps from.
    pub fn clearance(&self) -> &Clearance {
        &self.clearance
    }

    /// Whether the step from `from` to `to` along a path of length `len` is admissible.
    fn admissible(&self, from: DVec2, to: DVec2, len: f64) -> bool {
        let (a, b) = (self.clearance.distance(from), self.clearance.distance(to));
        if a < self.radius {
            return b >= a;
        }
        b >= self.radius && len <= a + b - self.radius
    }

    /// Whether `command`, applied by `agent` for `dt`, makes an admissible step; and the
    /// pose it reaches.
    fn try_step(&self, agent: &Agent, command: Command, dt: f64) -> (bool, Pose) {
        let mut moved = *agent;
        moved.step(command, dt);
        let len = path_length(agent, command, dt);
        let ok = self.admissible(agent.pose.position(), moved.pose.position(), len);
        (ok, moved.pose)
    }

    /// The largest fraction `s` in `[0, 1]` (to [`BISECTIONS`] halvings) for which
    /// `scaled(s)` makes an admissible step, given that `s = 1` does not.
    fn longest(&self, agent: &Agent, dt: f64, scaled: impl Fn(f64) -> Command) -> f64 {
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..BISECTIONS {
            let mid = 0.5 * (lo + hi);
            if self.try_step(agent, scaled(mid), dt).0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// The command `agent` applies over `dt` in place of `command` (already within its
    /// limits), steering for `waypoint` (m): `command` itself when its step is admissible.
    pub fn filter(&self, agent: &Agent, command: Command, waypoint: DVec2, dt: f64) -> Command {
        if self.try_step(agent, command, dt).0 {
            return command;
        }
        match command {
            Command::Unicycle { u, w } => {
                let s = self.longest(agent, dt, |s| Command::Unicycle { u: u * s, w });
                if s >= 0.5 || agent.model != Model::Unicycle {
                    return Command::Unicycle { u: u * s, w };
                }
                let heading = self.slide(agent.pose.position(), waypoint);
                let heading = if u < 0.0 { -heading } else { heading };
                let err = wrap_angle(heading.to_angle() - agent.pose.phi);
                agent.limits.apply(Command::Unicycle {
                    u: 0.0,
                    w: TURN_GAIN * err,
                })
            }
            Command::Velocity(v) => {
                let p = agent.pose.position();
                let n = self.away(p);
                let slide = v - v.dot(n).min(0.0) * n;
                let s = self.longest(agent, dt, |s| Command::Velocity(v * s));
                let t = self.longest(agent, dt, |s| Command::Velocity(slide * s));
                let progress = |c: Command| (self.try_step(agent, c, dt).1.position() - p).dot(v);
                let (a, b) = (Command::Velocity(v * s), Command::Velocity(slide * t));
                if progress(b) > progress(a) {
                    b
                } else {
                    a
                }
            }
        }
    }

    /// The unit vector from the obstacle point nearest `p` to `p` (zero when `p` lies in
    /// an obstacle).
    fn away(&self, p: DVec2) -> DVec2 {
        (p - self.clearance.nearest(p).1).normalize_or_zero()
    }

    /// The direction a blocked unicycle at `p` turns to: towards `waypoint`, without the
    /// part that points into the nearest obstacle, tilted away from it by [`TILT`].
    fn slide(&self, p: DVec2, waypoint: DVec2) -> DVec2 {
        let n = self.away(p);
        let to = (waypoint - p).normalize_or_zero();
        let along = (to - to.dot(n).min(0.0) * n).normalize_or(n.perp());
        (along + TILT * n).normalize_or(n)
    }
}

/// The length (m) of the path `agent` drives applying `command` (within its limits) for
/// `dt`: its speed is constant over a step, so speed times `dt`. Mirrors the model
/// conversions of [`Agent::step`].
fn path_length(agent: &Agent, command: Command, dt: f64) -> f64 {
    let b1 = agent.gains.x.abs();
    let speed = match (agent.model, agent.limits.apply(command)) {
        (_, Command::Unicycle { u, .. }) => u.abs(),
        (Model::Unicycle, Command::Velocity(v)) => v.dot(DVec2::from_angle(agent.pose.phi)).abs(),
        (Model::Holonomic, Command::Velocity(v)) => v.length(),
    };
    b1 * speed * dt
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agents::Limits;
    use crate::world::{Grid, World};
    use rand::{Rng, SeedableRng};

    /// A 10 x 10 m world with a wall `[4, 5] x [0, 6]`, a disc and a triangle.
    fn guard() -> MotionGuard {
        let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
        let frame = Frame::new(world, Grid::new(64, 64).unwrap()).unwrap();
        let o = Obstacles::parse(
            "rect:x0=4,y0=0,x1=5,y1=6 + disc:cx=2,cy=8,r=1 + polygon:x=7;9;9,y=7;7;9",
            &world,
        )
        .unwrap();
        MotionGuard::new(&o, &frame)
    }

    fn agent(x: f64, y: f64, phi: f64, model: Model) -> Agent {
        Agent::new(Pose::new(x, y, phi), DVec2::ONE, Limits::default(), model)
    }

    #[test]
    fn a_clear_step_passes_unchanged() {
        let g = guard();
        let a = agent(1.0, 1.0, 0.0, Model::Unicycle);
        let c = Command::Unicycle { u: 0.7, w: -0.3 };
        assert_eq!(g.filter(&a, c, DVec2::new(3.0, 1.0), 0.04), c);
        let h = agent(1.0, 1.0, 0.0, Model::Holonomic);
        let v = Command::Velocity(DVec2::new(0.5, 0.2));
        assert_eq!(g.filter(&h, v, DVec2::new(3.0, 2.0), 0.04), v);
    }

    /// Random clear poses near the obstacles (within half a metre of the radius), random
    /// (often huge) commands and steps, gains away from nominal: every filtered step ends
    /// at least the radius from every obstacle.
    #[test]
    fn every_filtered_step_keeps_the_body_clear() {
        let g = guard();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        let mut cut = 0;
        for trial in 0..20000 {
            let p = DVec2::new(rng.random_range(0.0..10.0), rng.random_range(0.0..10.0));
            let d = g.clearance.distance(p);
            if !(AGENT_RADIUS..AGENT_RADIUS + 0.5).contains(&d) {
                continue;
            }
            let model = if trial % 2 == 0 {
                Model::Unicycle
            } else {
                Model::Holonomic
            };
            let mut a = agent(p.x, p.y, rng.random_range(-3.2..3.2), model);
            a.gains = DVec2::new(rng.random_range(0.5..2.0), rng.random_range(0.5..2.0));
            let speed = 10f64.powf(rng.random_range(-1.0..1.5));
            let c = match model {
                Model::Unicycle => Command::Unicycle {
                    u: speed * rng.random_range(-1.0..1.0),
                    w: rng.random_range(-5.0..5.0),
                },
                Model::Holonomic => {
                    Command::Velocity(DVec2::from_angle(rng.random_range(-3.2..3.2)) * speed)
                }
            };
            let waypoint = DVec2::new(rng.random_range(0.0..10.0), rng.random_range(0.0..10.0));
            let dt = rng.random_range(0.005..0.1);
            let safe = g.filter(&a, c, waypoint, dt);
            cut += usize::from(safe != c);
            a.step(safe, dt);
            let d = g.clearance.distance(a.pose.position());
            assert!(
                d >= AGENT_RADIUS,
                "trial {trial}: {c:?} -> {safe:?} ends {d} m clear"
            );
        }
        assert!(
            cut > 300,
            "only {cut} commands needed cutting: the test is too easy"
        );
    }

    /// Driven straight at the wall, a unicycle stops at the radius and turns along the wall
    /// towards its waypoint (round the wall's top end), then drives off: no pose is ever
    /// within the radius, and it ends beyond the wall's end.
    #[test]
    fn a_blocked_unicycle_turns_in_place_and_slides_along_the_wall() {
        let g = guard();
        let mut a = agent(3.0, 5.0, 0.0, Model::Unicycle);
        let waypoint = DVec2::new(3.9, 6.5);
        let mut turned = false;
        for _ in 0..100 {
            // A controller that always drives straight ahead, hard.
            let c = Command::Unicycle { u: 2.0, w: 0.0 };
            let safe = g.filter(&a, c, waypoint, 0.02);
            if let Command::Unicycle { u, w } = safe {
                turned |= u == 0.0 && w > 0.0;
            }
            a.step(safe, 0.02);
            assert!(
                g.clearance.distance(a.pose.position()) >= AGENT_RADIUS,
                "{a:?}"
            );
        }
        assert!(turned, "never turned in place");
        assert!(a.pose.y > 6.0, "did not get past the wall's end: {a:?}");
    }

    /// A holonomic agent pushed diagonally into the wall slides along it.
    #[test]
    fn a_holonomic_agent_slides_along_the_wall() {
        let g = guard();
        let mut a = agent(3.85, 2.0, 0.0, Model::Holonomic);
        for _ in 0..100 {
            let c = Command::Velocity(DVec2::new(1.0, 1.0));
            a.step(g.filter(&a, c, DVec2::new(6.0, 4.0), 0.02), 0.02);
            assert!(g.clearance.distance(a.pose.position()) >= AGENT_RADIUS);
        }
        assert!(a.pose.y > 3.5 && a.pose.x <= 3.9 + 1e-12, "{a:?}");
    }

    /// A pose already within the radius (which a validated start never is) may only move
    /// away from the obstacle.
    #[test]
    fn a_pose_inside_the_margin_only_moves_away() {
        let g = guard();
        let a = agent(3.95, 3.0, 0.0, Model::Holonomic);
        let d0 = g.clearance.distance(a.pose.position());
        for c in [
            DVec2::new(1.0, 0.0),
            DVec2::new(-1.0, 0.0),
            DVec2::new(0.3, 1.0),
        ] {
            let mut b = a;
            b.step(g.filter(&a, Command::Velocity(c), DVec2::ZERO, 0.04), 0.04);
            assert!(g.clearance.distance(b.pose.position()) >= d0, "{c}: {b:?}");
        }
    }
}
