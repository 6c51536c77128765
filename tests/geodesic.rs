//! Geodesic labels (`labels::geodesic`) against an exact reference: a visibility graph
//! through the mask's convex corners, Dijkstra from every agent, and each cell's distance
//! as the best visible node plus the straight line. The reference has its own visibility
//! predicate (segment against every blocked square, shared side and blocked corner), so it
//! does not share the grid walk of `Mask::visible`.
//!
//! Asserted on several maps (a wall, rooms with doors, a maze of rectangles, a disc, a
//! diagonal polygon wall, rectangular cells): every labelled cell's distance is at least its
//! owner's exact geodesic distance (the paths are real) and at most
//! `GEODESIC_ERROR_CELLS` cells above it; a cell's owner is exactly nearest, or within that
//! bound of the nearest; reachability is the same. The worst error is printed.

mod common;

use common::rng;
use glam::DVec2;
use rand::Rng;
use swarmcover::labels::geodesic::{self, GEODESIC_ERROR_CELLS};
use swarmcover::labels::NO_LABEL;
use swarmcover::obstacles::{Mask, Obstacles};
use swarmcover::{Frame, Grid, World};

/// The blocked set of the padded mask (a ring of blocked cells around the grid), as
/// primitive pieces, in grid coordinates.
struct Blocked {
    /// Centres of blocked squares (open squares of side 1).
    squares: Vec<DVec2>,
    /// Open unit sides shared by two blocked cells: (midpoint, vertical?).
    sides: Vec<(DVec2, bool)>,
    /// Blocked corner points (all four around blocked, or a pinch).
    corners: Vec<DVec2>,
}

fn padded(mask: &Mask) -> impl Fn(i64, i64) -> bool + '_ {
    move |i, j| mask.blocked(i, j)
}

impl Blocked {
    fn new(mask: &Mask) -> Blocked {
        let g = mask.grid();
        let (w, h) = (g.width as i64, g.height as i64);
        let b = padded(mask);
        let (mut squares, mut sides, mut corners) = (vec![], vec![], vec![]);
        for j in -1..=h {
            for i in -1..=w {
                if b(i, j) {
                    squares.push(DVec2::new(i as f64, j as f64));
                    if b(i + 1, j) {
                        sides.push((DVec2::new(i as f64 + 0.5, j as f64), true));
                    }
                    if b(i, j + 1) {
                        sides.push((DVec2::new(i as f64, j as f64 + 0.5), false));
                    }
                }
            }
        }
        for v in -1..=h + 1 {
            for u in -1..=w + 1 {
                let q = [b(u - 1, v - 1), b(u, v - 1), b(u - 1, v), b(u, v)];
                let all = q.iter().all(|&x| x);
                let pinch = q == [true, false, false, true] || q == [false, true, true, false];
                if all || pinch {
                    corners.push(DVec2::new(u as f64 - 0.5, v as f64 - 0.5));
                }
            }
        }
        Blocked {
            squares,
            sides,
            corners,
        }
    }

    /// Whether the closed segment `a b` meets the blocked set.
    fn hits(&self, a: DVec2, b: DVec2) -> bool {
        let d = b - a;
        let (lo, hi) = (a.min(b), a.max(b));
        let open_range = |p: f64, dp: f64, l: f64, u: f64| -> (f64, f64) {
            if dp == 0.0 {
                if p > l && p < u {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    (1.0, 0.0)
                }
            } else {
                let (t0, t1) = ((l - p) / dp, (u - p) / dp);
                (t0.min(t1), t0.max(t1))
            }
        };
        for c in &self.squares {
            if hi.x <= c.x - 0.5 || lo.x >= c.x + 0.5 || hi.y <= c.y - 0.5 || lo.y >= c.y + 0.5 {
                continue;
            }
            let (x0, x1) = open_range(a.x, d.x, c.x - 0.5, c.x + 0.5);
            let (y0, y1) = open_range(a.y, d.y, c.y - 0.5, c.y + 0.5);
            let (t0, t1) = (x0.max(y0), x1.min(y1));
            if t0 < t1 && t0 < 1.0 && t1 > 0.0 {
                return true;
            }
        }
        for &(m, vertical) in &self.sides {
            // The open side: x = m.x, y in (m.y - 1/2, m.y + 1/2) when vertical.
            let (p, dp, q, dq, s, r) = match vertical {
                true => (a.x, d.x, a.y, d.y, m.x, m.y),
                false => (a.y, d.y, a.x, d.x, m.y, m.x),
            };
            let (l, u) = (r - 0.5, r + 0.5);
            if dp == 0.0 {
                if p == s && q.max(q + dq) > l && q.min(q + dq) < u {
                    return true;
                }
            } else {
                let t = (s - p) / dp;
                let y = q + t * dq;
                if (0.0..=1.0).contains(&t) && y > l && y < u {
                    return true;
                }
            }
        }
        for &c in &self.corners {
            if (c - a).perp_dot(d) == 0.0 && c.cmpge(lo).all() && c.cmple(hi).all() {
                return true;
            }
        }
        false
    }
}

/// Exact geodesic distances (m) from every agent to every cell centre: `[agent][cell]`,
/// infinite where unreachable or blocked.
fn reference(frame: &Frame, mask: &Mask, positions: &[DVec2]) -> Vec<Vec<f64>> {
    let (w, h) = (frame.grid.width as i64, frame.grid.height as i64);
    let s = frame.cell_size();
    let len = |v: DVec2| (v * s).length();
    let blocked = Blocked::new(mask);
    let mut nodes = Vec::new();
    for v in 0..=h {
        for u in 0..=w {
            if mask.convex_corner(u, v) {
                nodes.push(DVec2::new(u as f64 - 0.5, v as f64 - 0.5));
            }
        }
    }
    let n = nodes.len();
    let mut seen = vec![vec![false; n]; n];
    for a in 0..n {
        for b in a + 1..n {
            let v = !blocked.hits(nodes[a], nodes[b]);
            seen[a][b] = v;
            seen[b][a] = v;
        }
    }
    let centres: Vec<DVec2> = (0..frame.grid.cells() as i64)
        .map(|c| DVec2::new((c % w) as f64, (c / w) as f64))
        .collect();
    // Which nodes every free cell centre sees.
    let cell_sees: Vec<Vec<usize>> = centres
        .iter()
        .map(|&c| {
            if mask.blocked(c.x as i64, c.y as i64) {
                return vec![];
            }
            (0..n).filter(|&v| !blocked.hits(nodes[v], c)).collect()
        })
        .collect();
    positions
        .iter()
        .map(|&p| {
            let (ci, cj) = frame.clamped_cell(p);
            let mut out = vec![f64::INFINITY; centres.len()];
            if mask.blocked(ci as i64, cj as i64) {
                return out;
            }
            let a = frame.to_grid(p);
            // Dijkstra over the corners, dense.
            let mut dist: Vec<f64> = nodes
                .iter()
                .map(|&q| {
                    if blocked.hits(a, q) {
                        f64::INFINITY
                    } else {
                        len(q - a)
                    }
                })
                .collect();
            let mut done = vec![false; n];
            for _ in 0..n {
                let Some(u) = (0..n)
                    .filter(|&u| !done[u] && dist[u].is_finite())
                    .min_by(|&x, &y| dist[x].total_cmp(&dist[y]))
                else {
                    break;
                };
                done[u] = true;
                for v in 0..n {
                    if seen[u][v] && dist[u] + len(nodes[v] - nodes[u]) < dist[v] {
                        dist[v] = dist[u] + len(nodes[v] - nodes[u]);
                    }
                }
            }
            for (c, &q) in centres.iter().enumerate() {
                if mask.blocked(q.x as i64, q.y as i64) {
                    continue;
                }
                let mut best = if blocked.hits(a, q) {
                    f64::INFINITY
                } else {
                    len(q - a)
                };
                for &v in &cell_sees[c] {
                    best = best.min(dist[v] + len(q - nodes[v]));
                }
                out[c] = best;
            }
            out
        })
        .collect()
}

/// Runs the geodesic labels and the reference on one map and asserts the documented bounds;
/// returns the worst distance error in cells and the number of cells whose owner's path
/// detours by more than a cell around an obstacle.
fn check(name: &str, frame: &Frame, spec: &str, positions: &[DVec2]) -> (f64, usize) {
    let obstacles = Obstacles::parse(spec, &frame.world).unwrap();
    let mask = obstacles.rasterise(frame).unwrap();
    let got = geodesic::labels(frame, &mask, positions, None);
    let exact = reference(frame, &mask, positions);
    let cell = frame.cell_size().max_element();
    let (mut worst, mut relabelled, mut detoured) = (0.0f64, 0usize, 0usize);
    for (c, (&l, &d)) in got.labels.iter().zip(&got.distance).enumerate() {
        let best = exact.iter().enumerate().map(|(k, e)| (e[c], k)).fold(
            (f64::INFINITY, usize::MAX),
            |m, x| if x.0 < m.0 { x } else { m },
        );
        if !best.0.is_finite() {
            assert_eq!(l, NO_LABEL, "{name}: cell {c} is unreachable but labelled");
            continue;
        }
        assert_ne!(l, NO_LABEL, "{name}: cell {c} is reachable but unlabelled");
        let own = exact[l as usize][c];
        assert!(
            d >= own - 1e-9 * own.max(1.0),
            "{name}: cell {c}: {d} below the geodesic {own}"
        );
        let err = (d - own) / cell;
        let straight = frame.cell_centre(c as u32 % frame.grid.width, c as u32 / frame.grid.width)
            - positions[l as usize];
        if own > straight.length() + cell {
            detoured += 1;
        }
        worst = worst.max(err);
        assert!(
            err <= GEODESIC_ERROR_CELLS,
            "{name}: cell {c}: distance {d} vs exact {own} ({err} cells)"
        );
        if l as usize != best.1 {
            relabelled += 1;
            let gap = (own - best.0) / cell;
            assert!(
                gap <= GEODESIC_ERROR_CELLS,
                "{name}: cell {c} owned by {l}, {gap} cells farther than agent {}",
                best.1
            );
        }
    }
    println!(
        "{name}: worst distance error {worst:.3} cells, {relabelled} of {} cells owned by a \
         near-tie other than the exact nearest, {detoured} reached around an obstacle",
        frame.grid.cells()
    );
    (worst, detoured)
}

fn frame(w: u32, h: u32) -> Frame {
    Frame::new(
        World::new(0.0, 0.0, 10.0, 10.0).unwrap(),
        Grid::new(w, h).unwrap(),
    )
    .unwrap()
}

/// `n` random agents in free space.
fn free_agents(frame: &Frame, spec: &str, n: usize, seed: u64) -> Vec<DVec2> {
    let o = Obstacles::parse(spec, &frame.world).unwrap();
    let mut r = rng(seed);
    let mut out = Vec::new();
    while out.len() < n {
        let p = DVec2::new(r.random_range(0.0..10.0), r.random_range(0.0..10.0));
        let (i, j) = frame.clamped_cell(p);
        if !o.contains(frame.cell_centre(i, j)) {
            out.push(p);
        }
    }
    out
}

use common::maps::{MAPS, WALL};

#[test]
fn random_agents_on_several_maps_are_within_the_bound() {
    let mut worst = 0.0f64;
    for &(name, spec, w, h) in MAPS {
        let f = frame(w, h);
        for (seed, n) in [(1u64, 1usize), (2, 5), (3, 12)] {
            let p = free_agents(&f, spec, n, seed);
            let (err, detoured) = check(&format!("{name}, {n} agents"), &f, spec, &p);
            worst = worst.max(err);
            if n == 1 {
                assert!(detoured > 0, "{name}: the map does not make anyone detour");
            }
        }
    }
    println!("worst over all maps: {worst:.3} cells (bound {GEODESIC_ERROR_CELLS})");
}

#[test]
fn adversarial_agents() {
    let f = frame(40, 40);
    // Agents on a line across the wall, duplicates, one touching the wall's side, one on a
    // cell centre next to it, one on a cell corner.
    let line: Vec<DVec2> = (0..8)
        .map(|k| DVec2::new(0.6 + 1.25 * k as f64, 5.0))
        .collect();
    let line: Vec<DVec2> = line
        .into_iter()
        .filter(|p| !(4.5..=5.5).contains(&p.x))
        .collect();
    check("agents on a line", &f, WALL, &line);
    let dup = vec![
        DVec2::new(2.0, 2.0),
        DVec2::new(2.0, 2.0),
        DVec2::new(8.0, 2.0),
        DVec2::new(8.0, 2.0),
    ];
    let g = geodesic::labels(
        &f,
        &Obstacles::parse(WALL, &f.world)
            .unwrap()
            .rasterise(&f)
            .unwrap(),
        &dup,
        None,
    );
    assert!(
        !g.labels.contains(&1) && !g.labels.contains(&3),
        "a duplicate owns cells"
    );
    check("duplicates", &f, WALL, &dup);
    let near = vec![
        DVec2::new(4.5, 3.0),
        DVec2::new(5.5, 3.0),
        DVec2::new(4.375, 7.875),
        DVec2::new(4.25, 9.0),
    ];
    check("next to the wall", &f, WALL, &near);
}

#[test]
fn an_agent_in_an_obstacle_owns_nothing_and_range_cuts_cells() {
    let f = frame(40, 40);
    let mask = Obstacles::parse(WALL, &f.world)
        .unwrap()
        .rasterise(&f)
        .unwrap();
    let p = [DVec2::new(5.0, 3.0), DVec2::new(2.0, 3.0)];
    let g = geodesic::labels(&f, &mask, &p, None);
    assert!(!g.labels.contains(&0));
    // Every free cell reachable by agent 1 (the wall leaves a gap at the top).
    let free = mask.blocked_cells().iter().filter(|b| !**b).count();
    assert_eq!(g.labels.iter().filter(|&&l| l == 1).count(), free);
    let r = geodesic::labels(&f, &mask, &p, Some(3.0));
    for ((&rl, &rd), (&gl, &gd)) in r
        .labels
        .iter()
        .zip(&r.distance)
        .zip(g.labels.iter().zip(&g.distance))
    {
        match rl {
            NO_LABEL => assert!(gd > 3.0 || gl == NO_LABEL),
            l => {
                assert_eq!(l, gl);
                assert!(rd <= 3.0);
            }
        }
    }
}

/// The visible-nearest shortcut (`labels::geodesic::labels`) against the propagation from
/// the agents alone (`labels_by_full_propagation`), both against the exact reference, on
/// every map and agent set above: the same cells reached; an owner that differs is a
/// near-tie (the two owners' exact distances within `GEODESIC_ERROR_CELLS`), on at most 2%
/// of the cells; every straight-path cell's distance is its owner's Euclidean distance; and
/// the shortcut's total error over the exact distances is no larger than the full
/// propagation's (its settled cells are exact).
#[test]
#[allow(clippy::needless_range_loop)] // `c` indexes five grids and the reference's rows
fn the_shortcut_matches_the_full_propagation() {
    let (mut differing, mut cells) = (0usize, 0usize);
    for &(name, spec, w, h) in MAPS {
        let f = frame(w, h);
        let mask = Obstacles::parse(spec, &f.world)
            .unwrap()
            .rasterise(&f)
            .unwrap();
        let cell = f.cell_size().max_element();
        for (seed, n) in [(1u64, 1usize), (2, 5), (3, 12), (4, 30)] {
            let p = free_agents(&f, spec, n, seed);
            let fast = geodesic::labels(&f, &mask, &p, None);
            let full = geodesic::labels_by_full_propagation(&f, &mask, &p, None);
            let exact = reference(&f, &mask, &p);
            let (mut here, mut err_fast, mut err_full) = (0usize, 0.0f64, 0.0f64);
            for c in 0..f.grid.cells() {
                let (lf, lp) = (fast.labels[c], full.labels[c]);
                assert_eq!(
                    lf == NO_LABEL,
                    lp == NO_LABEL,
                    "{name}: cell {c} reached by one"
                );
                if lf == NO_LABEL {
                    continue;
                }
                err_fast += fast.distance[c] - exact[lf as usize][c];
                err_full += full.distance[c] - exact[lp as usize][c];
                if fast.first.get(c).is_none() {
                    let q = f.cell_centre(c as u32 % w, c as u32 / w);
                    let straight = (q - p[lf as usize]).length();
                    assert!(
                        (fast.distance[c] - straight).abs() <= 1e-9 * straight.max(1.0),
                        "{name}: straight cell {c}: {} vs {straight}",
                        fast.distance[c]
                    );
                }
                if lf != lp {
                    here += 1;
                    let gap = (exact[lf as usize][c] - exact[lp as usize][c]).abs() / cell;
                    assert!(
                        gap <= GEODESIC_ERROR_CELLS,
                        "{name}, {n} agents: cell {c}: owners {lf} and {lp}, {gap} cells apart"
                    );
                }
            }
            assert!(
                here * 50 <= f.grid.cells(),
                "{name}, {n} agents: {here} cells change owner"
            );
            assert!(
                err_fast <= err_full + 1e-9,
                "{name}, {n} agents: total error {err_fast} above the full propagation's {err_full}"
            );
            println!(
                "{name}, {n} agents: {here} near-tie cells change owner; total error {:.3} \
                 cells (full propagation {:.3})",
                err_fast / cell,
                err_full / cell
            );
            differing += here;
            cells += f.grid.cells();
        }
    }
    println!("{differing} of {cells} cells change owner");
}

/// Labelling into a previous call's buffers gives what a fresh labelling gives: one set of
/// buffers over every map (grids of different sizes), agent sets of different sizes, with
/// and without a range, the grids handed back after each call (so stale owners, distances
/// and slots from a different map are overwritten or reset).
#[test]
fn reused_buffers_label_like_fresh_ones() {
    let mut buffers = geodesic::Buffers::default();
    for round in 0..2 {
        for (m, &(name, spec, w, h)) in MAPS.iter().enumerate() {
            let f = frame(w, h);
            let mask = Obstacles::parse(spec, &f.world)
                .unwrap()
                .rasterise(&f)
                .unwrap();
            for (seed, n, range) in [(5u64, 3usize, None), (6, 17, Some(2.0)), (7, 1, None)] {
                let p = free_agents(&f, spec, n, seed + 10 * (m + 7 * round) as u64);
                let fresh = geodesic::labels(&f, &mask, &p, range);
                let reused = geodesic::labels_reusing(&f, &mask, &p, range, &mut buffers);
                assert_eq!(reused, fresh, "{name}, {n} agents, range {range:?}");
                buffers.recycle(reused.labels, reused.distance);
            }
        }
    }
}
