//! The CPU twins of the GPU jump flood (`labels::jfa_twin`) against the exact labels, on every
//! machine (no adapter needed): cold floods of every variant and warm-started floods over a
//! sequence of small moves stay within `labels::JFA_MISLABEL_BOUND` of the exact labels on
//! uniform and crowded swarms (several agents per grid cell).
//!
//! The uncertified flood is not that good on adversarial swarms, which is why the GPU
//! certifies its labels. Measured with these tests' swarms (96 x 80 grid): 400 agents on a
//! circle, cold: Plain 4.8%, 1+JFA 22.8%, JFA+1 3.9%, JFA+2 3.4% of cells mislabelled; 200
//! agents in a 0.6 m square: 1+JFA 2.0% cold, and the warm-started flood 54% after 16 steps
//! (the cells far from a cluster change owner with tiny moves, beyond the reach of steps 8,
//! 4, 2, 1). `adversarial_swarms_defeat_the_uncertified_flood` pins that down.

mod common;

use common::{random_positions, rng, world10};
use glam::DVec2;
use rand::Rng;
use swarmcover::labels::{
    bucket_search::exact_labels, gpu::WARM_STEPS, jfa_twin as jfa, JfaVariant, JFA_MISLABEL_BOUND,
};
use swarmcover::{Frame, Grid};

const VARIANTS: [JfaVariant; 4] = [
    JfaVariant::Plain,
    JfaVariant::OnePlusJfa,
    JfaVariant::JfaPlusOne,
    JfaVariant::JfaPlusTwo,
];

fn mislabelled(a: &[u32], b: &[u32]) -> f64 {
    a.iter().zip(b).filter(|(x, y)| x != y).count() as f64 / a.len() as f64
}

/// Swarms that stress a flood: uniform, one tight cluster, agents on a circle, several agents
/// per grid cell.
fn swarms(frame: &Frame) -> Vec<(&'static str, Vec<DVec2>)> {
    let world = frame.world;
    let mut r = rng(7);
    let uniform = random_positions(&mut r, &world, 300);
    let cluster: Vec<DVec2> = (0..200)
        .map(|_| {
            DVec2::new(
                5.0 + r.random_range(-0.3..0.3),
                5.0 + r.random_range(-0.3..0.3),
            )
        })
        .collect();
    let circle: Vec<DVec2> = (0..400)
        .map(|k| {
            let a = k as f64 / 400.0 * std::f64::consts::TAU;
            DVec2::new(5.0 + 3.5 * a.cos(), 5.0 + 3.5 * a.sin())
        })
        .collect();
    let cell = frame.cell_size();
    let crowded: Vec<DVec2> = (0..240)
        .map(|k| {
            let c = DVec2::new((k % 40) as f64 * 7.3 % 10.0, (k / 40) as f64 * 1.6 + 0.4);
            c + DVec2::new(r.random_range(0.0..cell.x), r.random_range(0.0..cell.y)) * 0.3
        })
        .collect();
    vec![
        ("uniform", uniform),
        ("cluster", cluster),
        ("circle", circle),
        ("crowded", crowded),
    ]
}

#[test]
fn cold_floods_of_every_variant_stay_near_the_exact_labels() {
    let frame = Frame::new(world10(), Grid::new(96, 80).unwrap()).unwrap();
    for (name, positions) in swarms(&frame) {
        let exact = exact_labels(&frame, &positions);
        let seeds = jfa::Seeds::new(&frame, &positions);
        for variant in VARIANTS {
            let labels = jfa::jfa_labels(&frame, &seeds, variant);
            assert!(
                labels.iter().all(|&l| (l as usize) < positions.len()),
                "{name} {variant:?}: a cell without a label"
            );
            let f = mislabelled(&labels, &exact);
            if name == "uniform" || name == "crowded" {
                assert!(
                    f <= JFA_MISLABEL_BOUND,
                    "{name} {variant:?}: {f} mislabelled"
                );
            }
        }
    }
}

#[test]
fn warm_started_floods_track_moving_agents() {
    let frame = Frame::new(world10(), Grid::new(96, 96).unwrap()).unwrap();
    let cell = frame.cell_size().x;
    for (name, mut positions) in swarms(&frame) {
        let mut r = rng(11);
        let seeds = jfa::Seeds::new(&frame, &positions);
        let mut labels = jfa::jfa_labels(&frame, &seeds, JfaVariant::OnePlusJfa);
        let mut worst: f64 = 0.0;
        for _ in 0..16 {
            // Every agent moves at most 0.6 cells (L-infinity): the warm start's condition.
            for p in &mut positions {
                *p += DVec2::new(r.random_range(-0.6..0.6), r.random_range(-0.6..0.6)) * cell;
            }
            let seeds = jfa::Seeds::new(&frame, &positions);
            labels = jfa::jfa_labels_warm(&frame, &seeds, &labels, &WARM_STEPS);
            let f = mislabelled(&labels, &exact_labels(&frame, &positions));
            worst = worst.max(f);
            eprintln!("warm {name}: {f}");
        }
        if name == "uniform" || name == "crowded" {
            assert!(
                worst <= JFA_MISLABEL_BOUND,
                "{name}: worst warm step {worst} mislabelled"
            );
        }
    }
}

#[test]
fn a_warm_start_from_stale_labels_is_caught() {
    // The warm flood only corrects locally: started from labels of a different swarm (a
    // jump far beyond one cell), its passes of 8, 4, 2, 1 cannot reach the truth everywhere.
    // This is why the GPU floods from scratch after a large move, and it shows the accuracy
    // assertions above can fail.
    let frame = Frame::new(world10(), Grid::new(96, 96).unwrap()).unwrap();
    let mut r = rng(3);
    let before = random_positions(&mut r, &frame.world, 40);
    let after: Vec<DVec2> = before.iter().map(|p| DVec2::new(10.0 - p.y, p.x)).collect();
    let stale = exact_labels(&frame, &before);
    let seeds = jfa::Seeds::new(&frame, &after);
    let warm = jfa::jfa_labels_warm(&frame, &seeds, &stale, &WARM_STEPS);
    assert!(mislabelled(&warm, &exact_labels(&frame, &after)) > JFA_MISLABEL_BOUND);
}

#[test]
fn adversarial_swarms_defeat_the_uncertified_flood() {
    // Agents on a curve: the default 1+JFA flood loses far more than the uniform bound.
    let frame = Frame::new(world10(), Grid::new(96, 80).unwrap()).unwrap();
    let (_, circle) = swarms(&frame).swap_remove(2);
    let seeds = jfa::Seeds::new(&frame, &circle);
    let labels = jfa::jfa_labels(&frame, &seeds, JfaVariant::OnePlusJfa);
    let f = mislabelled(&labels, &exact_labels(&frame, &circle));
    assert!(f > 10.0 * JFA_MISLABEL_BOUND, "circle, 1+JFA: {f}");
}
