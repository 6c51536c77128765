//! Whole runs with obstacles (issue 12, layer 4): the paper's scenario with a wall across
//! most of the world, under every controller. No pose ever comes within the body radius
//! ([`AGENT_RADIUS`]) of the wall, the coverage cost falls once the ring has stopped
//! growing, and every agent ends at its target, also when all start on one side, where
//! without the motion safety filter (`src/agents/safety.rs`) the same runs clip the wall.
//! Far from obstacles the filter changes nothing. Random starts lie in free space; a listed
//! start inside an obstacle, or within the radius of one, is refused.

use swarmcover::obstacles::{Obstacle, AGENT_RADIUS};
use swarmcover::scenario::presets;
use swarmcover::{Backend, ControllerKind, Error, Scenario, Simulation, StepView};

const WALL: &str = "rect:x0=4.6,y0=0,x1=5.4,y1=6";
const WALL_RECT: [[f64; 4]; 1] = [[4.6, 0.0, 5.4, 6.0]];

/// The distance from `(x, y)` to the nearest rectangle of `s`'s obstacles, computed here
/// independently of the crate's clearance.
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

fn rects(s: &Scenario) -> Vec<[f64; 4]> {
    s.obstacles()
        .unwrap()
        .unwrap()
        .shapes()
        .map(|o| match o {
            Obstacle::Rect { x0, y0, x1, y1 } => [*x0, *y0, *x1, *y1],
            other => panic!("rectangles only: {other:?}"),
        })
        .collect()
}

#[derive(Debug)]
struct Outcome {
    inside: usize,
    too_close: usize,
    min_clearance: f64,
    cost_after_growth: f64,
    cost_end: f64,
    final_error: f64,
    right_side: usize,
    interventions: u64,
}

fn run(s: Scenario, safety: bool) -> Outcome {
    let rects = rects(&s);
    let mut sim = Simulation::new(s, Backend::Cpu).unwrap();
    sim.set_motion_safety(safety).unwrap();
    let mut o = Outcome {
        inside: 0,
        too_close: 0,
        min_clearance: f64::INFINITY,
        cost_after_growth: 0.0,
        cost_end: 0.0,
        final_error: 0.0,
        right_side: 0,
        interventions: 0,
    };
    let mut observe = |v: &StepView<'_>| {
        for p in v.poses {
            let d = rect_distance(&rects, p.x, p.y);
            o.inside += usize::from(d == 0.0);
            o.too_close += usize::from(d < AGENT_RADIUS);
            o.min_clearance = o.min_clearance.min(d);
        }
        if (v.t - 11.0).abs() < 0.5 * v.dt {
            o.cost_after_growth = v.stats.total_cost;
        }
        o.cost_end = v.stats.total_cost;
        o.final_error = v.errors.iter().map(|e| e.e).fold(0.0, f64::max);
        o.right_side = v.poses.iter().filter(|p| p.x > 5.4).count();
        Ok(())
    };
    sim.run(&mut [&mut observe]).unwrap();
    o.interventions = sim.safety_interventions();
    o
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

#[test]
fn every_controller_covers_the_ring_around_the_wall() {
    for kind in [
        ControllerKind::Baseline,
        ControllerKind::Fl,
        ControllerKind::Bgf,
        ControllerKind::Lloyd,
    ] {
        let o = run(scenario(kind, None), true);
        let name = kind.name();
        println!(
            "{name}: within the radius {} cost {} -> {} final e {}",
            o.too_close, o.cost_after_growth, o.cost_end, o.final_error
        );
        assert_eq!(
            o.too_close, 0,
            "{name}: poses within the radius of the wall"
        );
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
    let walls = rects(&s);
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

/// Five agents started left of the wall, `seconds` long.
fn left_start(kind: ControllerKind, seconds: f64) -> Scenario {
    let left: Vec<[f64; 3]> = [(1.0, 1.0), (2.0, 1.0), (3.0, 1.0), (1.0, 3.0), (2.0, 3.0)]
        .map(|(x, y)| [x, y, 0.0])
        .to_vec();
    let mut s = scenario(kind, Some(left));
    s.duration = seconds;
    s
}

/// With the filter: no pose within the radius of the wall, some agents routed round it to
/// the right side, the cost falls once the ring has stopped growing, every agent ends at its
/// target. Without it, the first 6 s of the same run already bring a pose within the radius
/// (unicycles under baseline, FL and BGF drive into the wall itself).
fn routes_round_the_wall_only_clipping_it_without_the_filter(kind: ControllerKind) {
    let name = kind.name();
    let on = run(left_start(kind, 24.0), true);
    let off = run(left_start(kind, 6.0), false);
    println!("{name}: with the filter {on:?}\n  without {off:?}");
    assert!(
        off.too_close > 0,
        "{name}: the run does not clip even without the filter"
    );
    assert_eq!(
        on.too_close, 0,
        "{name}: poses within the radius of the wall"
    );
    assert!(on.min_clearance >= AGENT_RADIUS, "{name}");
    assert!(on.interventions > 0, "{name}: the filter never acted");
    assert!(
        on.right_side >= 1,
        "{name}: nobody crossed to the right side"
    );
    assert!(
        on.cost_end < on.cost_after_growth,
        "{name}: cost {} -> {}",
        on.cost_after_growth,
        on.cost_end
    );
    // Lloyd closes in as exp(-t) and the baseline law's speed falls with cos(psi): both are
    // still closing in at the end of this short run.
    let reach = match kind {
        ControllerKind::Lloyd => 0.15,
        ControllerKind::Baseline => 0.1,
        _ => 0.05,
    };
    assert!(
        on.final_error < reach,
        "{name}: an agent is {} m from its target",
        on.final_error
    );
}

#[test]
fn baseline_unicycles_route_round_the_wall_without_clipping() {
    routes_round_the_wall_only_clipping_it_without_the_filter(ControllerKind::Baseline);
}

#[test]
fn fl_unicycles_route_round_the_wall_without_clipping() {
    routes_round_the_wall_only_clipping_it_without_the_filter(ControllerKind::Fl);
}

#[test]
fn bgf_unicycles_route_round_the_wall_without_clipping() {
    routes_round_the_wall_only_clipping_it_without_the_filter(ControllerKind::Bgf);
}

#[test]
fn holonomic_lloyd_agents_route_round_the_wall_without_clipping() {
    routes_round_the_wall_only_clipping_it_without_the_filter(ControllerKind::Lloyd);
}

/// Where no agent comes near an obstacle the filter passes every command unchanged: the
/// run with it equals the run without, pose for pose, bit for bit.
#[test]
fn far_from_obstacles_the_filter_changes_nothing() {
    let mut s = presets::preset("paper").unwrap();
    s.world.obstacles = Some("rect:x0=9.5,y0=9.5,x1=10,y1=10".into());
    s.duration = 3.0;
    s.dt = 0.04;
    s.grid.width = 32;
    s.grid.height = 32;
    s.validate().unwrap();
    let poses = |safety: bool| {
        let mut sim = Simulation::new(s.clone(), Backend::Cpu).unwrap();
        sim.set_motion_safety(safety).unwrap();
        let mut all = Vec::new();
        let mut observe = |v: &StepView<'_>| {
            all.extend(v.poses.iter().map(|p| [p.x, p.y, p.phi]));
            Ok(())
        };
        sim.run(&mut [&mut observe]).unwrap();
        (all, sim.safety_interventions())
    };
    let (with, cut) = poses(true);
    let (without, _) = poses(false);
    assert_eq!(cut, 0);
    assert_eq!(with.len(), 75 * s.agents.count);
    assert!(
        with == without,
        "the filter changed a run that never nears the obstacle"
    );
}
