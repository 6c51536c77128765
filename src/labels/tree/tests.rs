//! The tree query against brute force on adversarial swarms, from any hint and after refits.
use super::*;
use crate::labels::jfa_twin::seed_cells;
use crate::world::{Frame, Grid, World};
use glam::DVec2;

fn lcg(mut s: u64) -> impl FnMut() -> f64 {
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn frame() -> Frame {
    Frame::new(
        World::new(0.0, 0.0, 10.0, 7.5).unwrap(),
        Grid::new(40, 30).unwrap(),
    )
    .unwrap()
}

/// The exact nearest agent by brute force over the exact metric.
fn brute(exact: &ExactFrame, n: usize, i: u32, j: u32) -> u32 {
    (0..n as u32)
        .filter(|&k| exact.relevant[k as usize])
        .min_by_key(|&k| (exact.dist2(i, j, k), k))
        .unwrap()
}

/// Swarms that stress the pruning: uniform, a tight cluster with an outlier, exact
/// duplicates, agents on a lattice of cell corners and centres (exact ties), agents on a
/// circle, and one far away that cannot own a cell.
fn swarms() -> Vec<(&'static str, Vec<DVec2>)> {
    let mut r = lcg(7);
    let uniform = (0..700)
        .map(|_| DVec2::new(r() * 10.0, r() * 7.5))
        .collect();
    let mut cluster: Vec<DVec2> = (0..900)
        .map(|_| DVec2::new(3.1 + r() * 0.01, 4.2 + r() * 0.01))
        .collect();
    cluster.push(DVec2::new(-2.0, 9.0));
    let duplicates = (0..600)
        .map(|k| DVec2::new(1.0 + (k % 3) as f64 * 3.0, 5.0))
        .collect();
    let lattice = (0..400)
        .map(|k| DVec2::new((k % 20) as f64 * 0.5, (k / 20) as f64 * 0.375))
        .collect();
    let circle = (0..800)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 800.0;
            DVec2::new(5.0 + 3.0 * a.cos(), 3.75 + 3.0 * a.sin())
        })
        .collect();
    let mut far: Vec<DVec2> = (0..50).map(|_| DVec2::new(r() * 10.0, r() * 7.5)).collect();
    far.push(DVec2::new(1e9, -3e8));
    vec![
        ("uniform", uniform),
        ("cluster", cluster),
        ("duplicates", duplicates),
        ("lattice", lattice),
        ("circle", circle),
        ("far", far),
    ]
}

#[test]
fn queries_equal_exact_brute_force_from_any_hint() {
    let frame = frame();
    let mut total = [0usize; 3];
    for (name, pos) in swarms() {
        let (grid_pos, _) = seed_cells(&frame, &pos);
        let exact = ExactFrame::new(&frame, &pos).unwrap();
        let tree = AgentTree::build(&grid_pos, &exact);
        assert!(tree.nodes[(1 << tree.depth) - 1..]
            .iter()
            .all(|l| l.b as usize <= LEAF_SIZE));
        let mut decided = [0usize; 3];
        for j in 0..30 {
            for i in 0..40 {
                let want = brute(&exact, pos.len(), i, j);
                for hint in [NO_LABEL, 0, (i * 31 + j) % pos.len() as u32, want] {
                    for budget in [u32::MAX, 5] {
                        let (got, how) = tree.nearest(&grid_pos, &exact, i, j, hint, budget);
                        assert_eq!(got, want, "{name}: cell ({i}, {j}) hint {hint} ({how:?})");
                        decided[how as usize] += 1;
                    }
                }
            }
        }
        // A uniform swarm needs the exact pass rarely.
        if name == "uniform" {
            assert!(decided[1] * 100 < decided[0], "{name}: {decided:?}");
        }
        for (t, d) in total.iter_mut().zip(decided) {
            *t += d;
        }
    }
    assert!(
        total.iter().all(|&c| c > 0),
        "every pass exercised: {total:?}"
    );
}

#[test]
fn a_refitted_tree_answers_exactly_after_motion() {
    let frame = frame();
    let (_, pos) = swarms().remove(0);
    let (grid_pos, _) = seed_cells(&frame, &pos);
    let exact = ExactFrame::new(&frame, &pos).unwrap();
    let mut tree = AgentTree::build(&grid_pos, &exact);
    let mut r = lcg(3);
    let moved: Vec<DVec2> = pos
        .iter()
        .map(|p| *p + DVec2::new(r() - 0.5, r() - 0.5))
        .collect();
    let (grid_pos, _) = seed_cells(&frame, &moved);
    let exact = ExactFrame::new(&frame, &moved).unwrap();
    assert!(tree.refit(&grid_pos, &exact));
    for j in 0..30 {
        for i in 0..40 {
            let (got, _) = tree.nearest(&grid_pos, &exact, i, j, NO_LABEL, u32::MAX);
            assert_eq!(got, brute(&exact, moved.len(), i, j));
        }
    }
}

#[test]
fn duplicates_cost_one_leaf_not_all_of_them() {
    // 5000 agents on one point: ties go to agent 0, found without visiting them all.
    let frame = frame();
    let pos = vec![DVec2::new(3.5, 4.25); 5000];
    let (grid_pos, _) = seed_cells(&frame, &pos);
    let exact = ExactFrame::new(&frame, &pos).unwrap();
    let tree = AgentTree::build(&grid_pos, &exact);
    for (i, j) in [(0, 0), (14, 17), (39, 1)] {
        for hint in [NO_LABEL, 4999] {
            let (got, how) = tree.nearest(&grid_pos, &exact, i, j, hint, 200);
            assert_eq!(
                (got, how),
                (0, Decided::Exact),
                "cell ({i}, {j}) hint {hint}"
            );
        }
    }
}

#[test]
fn exceeding_the_budget_is_reported() {
    let frame = frame();
    let pos: Vec<DVec2> = (0..3000)
        .map(|k| DVec2::new(k as f64 * 0.003, 1.0))
        .collect();
    let (grid_pos, _) = seed_cells(&frame, &pos);
    let exact = ExactFrame::new(&frame, &pos).unwrap();
    let tree = AgentTree::build(&grid_pos, &exact);
    let want = brute(&exact, pos.len(), 5, 3);
    assert_eq!(
        tree.nearest(&grid_pos, &exact, 5, 3, NO_LABEL, 3),
        (want, Decided::Fallback)
    );
    assert_eq!(
        tree.nearest(&grid_pos, &exact, 5, 3, NO_LABEL, 200),
        (want, Decided::Fast)
    );
}
