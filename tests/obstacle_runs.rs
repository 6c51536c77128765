//! Whole runs with obstacles (issue 12, layer 4): the paper's scenario with a wall across
//! most of the world, under every controller. No pose ever comes within the body radius
//! ([`AGENT_RADIUS`]) of the wall, the coverage cost falls once the ring has stopped
//! growing, and every agent ends at its target. Agents all started on one side, which clip
//! the wall without the motion safety filter, are in `tests/motion_safety.rs`.
//! Random starts lie in free space; a listed start inside an obstacle is refused.

use swarmcover::obstacles::AGENT_RADIUS;
use swarmcover::scenario::presets;
use swarmcover::{Backend, ControllerKind, Error, Scenario, Simulation, StepView};

const WALL: &str = "rect:x0=4.6,y0=0,x1=5.4,y1=6";
const WALL_RECT: [[f64; 4]; 1] = [[4.6, 0.0, 5.4, 6.0]];

/// The distance from `(x, y)` to the nearest of the rectangles `[x0, y0, x1, y1]`.
fn rect_distance(rects: &[[f64; 4]], x: f64, y: f64) -> f64 {
    rects
        .iter()
        .map(|&[x0, y0, x1, y1]| {
            let dx = (x0 - x).max(x - x1).max(0.0);
            let dy = (y0 - y).max(y - y1).max(0.0);
            dx.hypot(dy)
        })
        .fold(f64::INFINITY, f64::min)
}

fn scenario(kind: ControllerKind, poses: Option<Vec<[f64; 3]>>) -> Scenario {
    let mut s = presets::preset("paper").unwrap();
    s.world.obstacles = Some(WALL.into());
    s.duration = 24.0;
    s.dt = 0.04;
    s.grid.width = 64;
    s.grid.height = 64;
    s.controller.kind = kind;
    s.agents.poses = poses;
    s.validate().unwrap();
    s
}

struct Outcome {
    inside: usize,
    cost_after_growth: f64,
    cost_end: f64,
    final_error: f64,
}

fn run(s: Scenario) -> Outcome {
    let mut sim = Simulation::new(s, Backend::Cpu).unwrap();
    let mut o = Outcome {
        inside: 0,
        cost_after_growth: 0.0,
        cost_end: 0.0,
        final_error: 0.0,
    };
    let mut observe = |v: &StepView<'_>| {
        o.inside += v
            .poses
            .iter()
            .filter(|p| rect_distance(&WALL_RECT, p.x, p.y) < AGENT_RADIUS)
            .count();
        if (v.t - 11.0).abs() < 0.5 * v.dt {
            o.cost_after_growth = v.stats.total_cost;
        }
        o.cost_end = v.stats.total_cost;
        o.final_error = v.errors.iter().map(|e| e.e).fold(0.0, f64::max);
        Ok(())
    };
    sim.run(&mut [&mut observe]).unwrap();
    o
}

#[test]
fn every_controller_covers_the_ring_around_the_wall() {
    for kind in [
        ControllerKind::Baseline,
        ControllerKind::Fl,
        ControllerKind::Bgf,
        ControllerKind::Lloyd,
    ] {
        let o = run(scenario(kind, None));
        let name = kind.name();
        println!(
            "{name}: inside {} cost {} -> {} final e {}",
            o.inside, o.cost_after_growth, o.cost_end, o.final_error
        );
        assert_eq!(o.inside, 0, "{name}: poses within the radius of the wall");
        assert!(
            o.cost_end < o.cost_after_growth,
            "{name}: cost {} -> {}",
            o.cost_after_growth,
            o.cost_end
        );
        // Lloyd's speed is proportional to the distance left (`p' = -k (p - C)`, k = 1), so
        // it is still closing in at the end of this short run.
        let reach = if kind == ControllerKind::Lloyd {
            0.1
        } else {
            0.05
        };
        assert!(
            o.final_error < reach,
            "{name}: an agent is {} m from its target",
            o.final_error
        );
    }
}

#[test]
fn starts_are_in_free_space_or_refused() {
    let s = scenario(ControllerKind::Bgf, None);
    for p in s.initial_poses() {
        assert!(rect_distance(&WALL_RECT, p.x, p.y) >= AGENT_RADIUS, "{p:?}");
    }
    let mut s = presets::preset("paper").unwrap();
    s.world.obstacles = Some(WALL.into());
    s.agents.poses = Some(vec![
        [1.0, 1.0, 0.0],
        [5.0, 3.0, 0.0],
        [1.0, 2.0, 0.0],
        [2.0, 2.0, 0.0],
        [3.0, 3.0, 0.0],
    ]);
    match s.validate() {
        Err(Error::AgentInObstacle { index: 1, .. }) => {}
        other => panic!("{other:?}"),
    }
    // 0.095 m from the wall's top right corner, between the directions a test of eight
    // points on the body's circle would look: the exact distance refuses it.
    let a = std::f64::consts::PI / 8.0;
    s.agents.poses.as_mut().unwrap()[1] = [5.4 + 0.095 * a.cos(), 6.0 + 0.095 * a.sin(), 0.0];
    match s.validate() {
        Err(Error::AgentInObstacle { index: 1, .. }) => {}
        other => panic!("{other:?}"),
    }
    s.agents.poses = None;
    s.world.obstacles = Some("rect:x0=0.4,y0=0.4,x1=9.6,y1=9.6".into());
    let e = s.validate().unwrap_err();
    assert!(e.to_string().contains("world.obstacles"), "{e}");
}

/// The `rooms` preset on a coarse grid (50 x 50) with a 0.04 s step: no pose ever within the
/// body radius of a wall, and after each hot spot appears (0, 20, 40, 60 s) the coverage cost falls: the
/// cost 1 s after the appearance exceeds the cost just before the next one (or the end).
#[test]
fn rooms_preset_stays_out_of_the_walls_and_covers_each_new_hot_spot() {
    let mut s = presets::preset("rooms").unwrap();
    s.dt = 0.04;
    s.grid.width = 50;
    s.grid.height = 50;
    s.validate().unwrap();
    assert_eq!(s.agents.count, 12);
    assert_eq!(s.controller.kind, ControllerKind::Bgf);
    let walls: Vec<[f64; 4]> = s
        .obstacles()
        .unwrap()
        .expect("rooms has walls")
        .shapes()
        .map(|o| match o {
            swarmcover::obstacles::Obstacle::Rect { x0, y0, x1, y1 } => [*x0, *y0, *x1, *y1],
            other => panic!("rooms has rectangular walls, not {other:?}"),
        })
        .collect();
    let appear = [0.0, 20.0, 40.0, 60.0];
    let ends = [20.0, 40.0, 60.0, s.duration];
    let (mut inside, mut after, mut before) = (0usize, [f64::NAN; 4], [f64::NAN; 4]);
    let mut sim = Simulation::new(s, Backend::Cpu).unwrap();
    let mut observe = |v: &StepView<'_>| {
        inside += v
            .poses
            .iter()
            .filter(|p| rect_distance(&walls, p.x, p.y) < AGENT_RADIUS)
            .count();
        for k in 0..4 {
            if (v.t - (appear[k] + 1.0)).abs() < 0.5 * v.dt {
                after[k] = v.stats.total_cost;
            }
            if v.t < ends[k] - 0.5 * v.dt {
                before[k] = v.stats.total_cost;
            }
        }
        Ok(())
    };
    sim.run(&mut [&mut observe]).unwrap();
    println!("rooms: inside {inside}, cost after appearing {after:?}, before the next {before:?}");
    assert_eq!(inside, 0, "poses within the radius of a wall");
    for k in 0..4 {
        assert!(
            before[k] < after[k],
            "hot spot {k}: cost {} at {} s did not fall (to {} before {} s)",
            after[k],
            appear[k] + 1.0,
            before[k],
            ends[k]
        );
    }
}
