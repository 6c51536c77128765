//! Tests of the spatial-order labels against brute force.

use super::keyed::{group_avx2, group_portable, Candidate, Group};
use super::*;
use crate::world::{Grid, World};

pub(super) fn lcg(mut s: u64) -> impl FnMut() -> f64 {
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A candidate or cell coordinate for the kernel tests, near 1e5 m: on a half-metre lattice
/// (exact ties) or anywhere in a 4 m span.
pub(super) fn kernel_coordinate(lattice: bool, r: &mut impl FnMut() -> f64) -> f64 {
    if lattice {
        (r() * 8.0).floor() * 0.5 + 1e5
    } else {
        r() * 4.0 + 1e5
    }
}

/// Every cell's nearest agent and distance by brute force, ties to the lower index.
fn brute(frame: &Frame, p: &[DVec2]) -> Vec<(f64, u32)> {
    let (w, h) = (frame.grid.width, frame.grid.height);
    (0..h)
        .flat_map(|j| (0..w).map(move |i| (i, j)))
        .map(|(i, j)| {
            let c = frame.cell_centre(i, j);
            p.iter()
                .enumerate()
                .fold((f64::INFINITY, u32::MAX), |b, (k, q)| {
                    let d = (c - *q).length_squared();
                    if d < b.0 {
                        (d, k as u32)
                    } else {
                        b
                    }
                })
        })
        .collect()
}

/// Labels and distances from every bucket row of `order`, in input indices.
fn tiled(frame: &Frame, order: &SpatialOrder<'_>) -> Vec<(f64, u32)> {
    tiled_with(frame, order, true)
}

/// [`tiled`], asking for exact distances or not.
fn tiled_with(frame: &Frame, order: &SpatialOrder<'_>, distances: bool) -> Vec<(f64, u32)> {
    let w = frame.grid.width as usize;
    let mut out = vec![(f64::NAN, u32::MAX); frame.grid.cells()];
    let mut labels = vec![u32::MAX; frame.grid.cells()];
    let rows = order.bucket_rows();
    // Two bands, as the integrals split them.
    for band in [0..rows / 2, rows / 2..rows] {
        let cells = order.cell_rows(band.clone());
        let lab = &mut labels[cells.start * w..cells.end * w];
        order.label_rows(band, lab, distances, |t| {
            assert_eq!(t.d.len(), t.slot.len());
            assert!(t.d.len().is_multiple_of(t.width));
            for (c, (&d, &s)) in t.d.iter().zip(t.slot).enumerate() {
                let (i, j) = (t.i0 + c % t.width, t.j0 + c / t.width);
                assert!(
                    out[j * w + i].1 == u32::MAX,
                    "cell ({i}, {j}) visited twice"
                );
                out[j * w + i] = (d, order.input_index(s as u32));
            }
        });
    }
    for (l, o) in labels.iter().zip(&out) {
        assert_eq!(order.input_index(*l), o.1, "label grid and visit disagree");
    }
    out
}

#[test]
fn tiles_match_brute_force_on_adversarial_swarms() {
    let mut r = lcg(2024);
    for (world, (w, h)) in [
        (World::new(0.0, 0.0, 10.0, 10.0).unwrap(), (40u32, 40u32)),
        (World::new(1e5, -3.0, 1e5 + 7.0, 2.0).unwrap(), (37, 23)),
    ] {
        let frame = Frame::new(world, Grid::new(w, h).unwrap()).unwrap();
        let d = frame.cell_size();
        let (x0, y0) = (world.x0, world.y0);
        let at = |u: f64, v: f64| DVec2::new(x0 + u * d.x, y0 + v * d.y);
        let n = (w * h) as usize / 3;
        let mut swarms: Vec<(&str, Vec<DVec2>)> = vec![
            (
                "uniform",
                (0..n).map(|_| at(r() * w as f64, r() * h as f64)).collect(),
            ),
            (
                "cell centres (ties)",
                (0..n)
                    .map(|_| {
                        at(
                            (r() * w as f64).floor() + 0.5,
                            (r() * h as f64).floor() + 0.5,
                        )
                    })
                    .collect(),
            ),
            (
                "cell corners (bucket borders)",
                (0..n)
                    .map(|_| at((r() * w as f64).floor(), (r() * h as f64).floor()))
                    .collect(),
            ),
            ("coincident", vec![at(3.3, 4.4); 200]),
            (
                "cluster",
                (0..300).map(|_| at(5.0 + r(), 6.0 + r() * 0.5)).collect(),
            ),
            (
                "diagonal",
                (0..300)
                    .map(|_| {
                        let t = r();
                        at(t * w as f64, t * h as f64)
                    })
                    .collect(),
            ),
            (
                "outside",
                (0..200)
                    .map(|_| at(-30.0 + r() * 10.0, r() * h as f64 * 3.0 - h as f64))
                    .collect(),
            ),
            (
                "few, far apart",
                vec![at(1.0, 1.0), at(w as f64 - 1.0, h as f64 - 2.0)],
            ),
        ];
        // Shuffled duplicates: a later copy must never win.
        for (_, p) in swarms.iter_mut() {
            let copies: Vec<DVec2> = (0..p.len() / 5).map(|k| p[(k * 7) % p.len()]).collect();
            let mid = p.len() / 2;
            p.splice(mid..mid, copies);
        }
        for (name, p) in &swarms {
            let want = brute(&frame, p);
            for side in [1, 2, 3, 4, 5, 8, 16] {
                let order =
                    SpatialOrder::with_side(&frame, p, side, false, &mut Default::default())
                        .unwrap();
                let got = tiled(&frame, &order);
                for (c, (g, e)) in got.iter().zip(&want).enumerate() {
                    assert_eq!(g.1, e.1, "{name}, side {side}, cell {c}: label");
                    assert_eq!(g.0, e.0, "{name}, side {side}, cell {c}: distance");
                }
            }
        }
    }
}

/// Sparse swarms (about 0.08 agents a cell, as 1024^2 x 10^5), where the f32 kernel scans
/// only a narrowed window and the cells it leaves uncertain search rings: uniform, on a
/// circle, on cell centres (ties), denser on one half (the other half's cells reach far), on
/// a world far from the origin. Labels equal brute force's; distances too, or, without
/// `distances`, are upper bounds within the documented slack.
#[test]
fn narrowed_windows_match_brute_force_on_sparse_swarms() {
    let mut r = lcg(99);
    for world in [
        World::new(0.0, 0.0, 120.0, 90.0).unwrap(),
        World::new(1e5, -40.0, 1e5 + 60.0, 5.0).unwrap(),
    ] {
        let frame = Frame::new(world, Grid::new(120, 90).unwrap()).unwrap();
        let (x0, y0, sx, sy) = (world.x0, world.y0, world.x1 - world.x0, world.y1 - world.y0);
        let n = 120 * 90 * 8 / 100;
        let at = |u: f64, v: f64| DVec2::new(x0 + u * sx, y0 + v * sy);
        let swarms: Vec<(&str, Vec<DVec2>)> = vec![
            ("uniform", (0..n).map(|_| at(r(), r())).collect()),
            (
                "circle",
                (0..n)
                    .map(|k| {
                        let t = k as f64 / n as f64 * std::f64::consts::TAU;
                        at(0.5 + 0.45 * t.cos(), 0.5 + 0.45 * t.sin())
                    })
                    .collect(),
            ),
            (
                "cell centres",
                (0..n)
                    .map(|_| {
                        at(
                            ((r() * 120.0).floor() + 0.5) / 120.0,
                            ((r() * 90.0).floor() + 0.5) / 90.0,
                        )
                    })
                    .collect(),
            ),
            (
                "one half denser",
                (0..n)
                    .map(|k| {
                        if k % 8 == 0 {
                            at(0.5 + 0.5 * r(), r())
                        } else {
                            at(0.5 * r(), r())
                        }
                    })
                    .collect(),
            ),
        ];
        for (name, p) in &swarms {
            let want = brute(&frame, p);
            let order =
                SpatialOrder::with_side(&frame, p, 6, false, &mut Default::default()).unwrap();
            if narrow::available(p.len()) {
                assert!(order.narrow_reach.is_finite(), "{name}: no narrowed window");
            }
            let exact = tiled_with(&frame, &order, true);
            let bounds = tiled_with(&frame, &order, false);
            for (c, ((g, b), e)) in exact.iter().zip(&bounds).zip(&want).enumerate() {
                assert_eq!(g.1, e.1, "{name}, cell {c}: label");
                assert_eq!(g.0, e.0, "{name}, cell {c}: distance");
                assert_eq!(b.1, e.1, "{name}, cell {c}: label without distances");
                assert!(
                    b.0 >= e.0 && b.0 <= e.0 * (1.0 + 1e-6) + 1e-4,
                    "{name}, cell {c}: bound"
                );
            }
        }
    }
}

/// Uniform swarms at the f32 tiles' densities (0.045 to 0.12 agents a cell) take sides 6 to
/// 8 there, stay on the spread path, and label every cell without building the tree (which
/// costs several steps; session 11's sides 7 and 8 built it every step).
#[test]
fn f32_tile_sides_never_build_the_tree_for_uniform_swarms() {
    // 1024^2: enough blocks (about 29 000 at 0.12 a cell, 6 x 6 tiles, 39 agents a block)
    // that a limit of 64 would be passed by chance.
    let world = World::new(0.0, 0.0, 1024.0, 1024.0).unwrap();
    let frame = Frame::new(world, Grid::new(1024, 1024).unwrap()).unwrap();
    let mut r = lcg(31);
    for per_cell in [0.045, 0.06, 0.08, 0.12] {
        let n = (per_cell * 1024.0 * 1024.0) as usize;
        let p: Vec<DVec2> = (0..n)
            .map(|_| DVec2::new(r() * 1024.0, r() * 1024.0))
            .collect();
        let order = SpatialOrder::new(&frame, &p).expect("a uniform swarm is spread");
        if narrow::available(n) {
            assert!(
                (6..=8).contains(&order.side),
                "{per_cell}: side {}",
                order.side
            );
        }
        let mut labels = vec![0u32; frame.grid.cells()];
        order.label_rows(0..order.bucket_rows(), &mut labels, false, |_| {});
        assert!(order.tree.get().is_none(), "{per_cell}: the tree was built");
    }
}

/// Swarms of about one agent a cell (0.45 to 1.05), where [`SpatialOrder::new`] gives the
/// f32 kernel 4 x 4 tiles over blocks of 60 to 150 agents: uniform (never building the
/// tree: a block limit of [`CROWDED`] would send a chance large block there), with
/// duplicates and agents on cell centres (ties), on a lattice, and with a clump. Labels and
/// distances equal brute force's, and without `distances` the bounds hold.
#[test]
fn dense_swarms_take_f32_four_by_four_tiles_and_match_brute_force() {
    let world = World::new(-3.0, 2.0, 157.0, 122.0).unwrap();
    let frame = Frame::new(world, Grid::new(160, 120).unwrap()).unwrap();
    let cells = 160 * 120;
    let mut r = lcg(77);
    let at = |u: f64, v: f64| DVec2::new(-3.0 + 160.0 * u, 2.0 + 120.0 * v);
    for per_cell in [0.45, 0.7, 1.05] {
        let n = (per_cell * cells as f64) as usize;
        let uniform: Vec<DVec2> = (0..n).map(|_| at(r(), r())).collect();
        let mut ties = uniform.clone();
        for k in 0..n / 10 {
            ties[n / 2 + k] = ties[k];
            ties[k * 3 + 1] = frame.cell_centre((k * 7 % 160) as u32, (k * 3 % 120) as u32);
        }
        let lattice: Vec<DVec2> = (0..n)
            .map(|k| {
                let side = (n as f64).sqrt().ceil() as usize;
                at(
                    (k % side) as f64 / side as f64,
                    (k / side) as f64 / side as f64,
                )
            })
            .collect();
        // A clump of 250 agents in 3 x 3 m: tiles near it keep more candidates than the f32
        // scratch holds and fall back to the f64 kernels.
        let mut clump = uniform.clone();
        for a in clump.iter_mut().take(250) {
            *a = DVec2::new(60.0 + 3.0 * r(), 50.0 + 3.0 * r());
        }
        let swarms = [
            ("uniform", &uniform),
            ("ties", &ties),
            ("lattice", &lattice),
            ("clump", &clump),
        ];
        for (name, p) in swarms {
            let Some(order) = SpatialOrder::new(&frame, p) else {
                panic!("{name} {per_cell}: not spread");
            };
            if narrow::available(n) {
                assert_eq!(order.side, 4, "{name} {per_cell}");
                assert!(order.f32_tiles && order.narrow_reach.is_finite());
                assert!(!order.quarters.is_empty(), "{name} {per_cell}: quarters");
            }
            let want = brute(&frame, p);
            let exact = tiled_with(&frame, &order, true);
            let bounds = tiled_with(&frame, &order, false);
            for (c, ((g, b), e)) in exact.iter().zip(&bounds).zip(&want).enumerate() {
                assert_eq!(*g, *e, "{name} {per_cell}, cell {c}");
                assert_eq!(
                    b.1, e.1,
                    "{name} {per_cell}, cell {c}: label without distances"
                );
                assert!(b.0 >= e.0 && b.0 <= e.0 * (1.0 + 1e-6) + 1e-4);
            }
            if name == "uniform" {
                assert!(order.tree.get().is_none(), "{per_cell}: the tree was built");
            }
        }
    }
}

#[test]
fn clustered_swarms_are_left_to_the_adaptive_grid() {
    let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
    let frame = Frame::new(world, Grid::new(64, 64).unwrap()).unwrap();
    let mut r = lcg(5);
    let uniform: Vec<DVec2> = (0..5000)
        .map(|_| DVec2::new(r() * 10.0, r() * 10.0))
        .collect();
    let cluster: Vec<DVec2> = (0..5000)
        .map(|_| DVec2::new(2.0 + r() * 0.3, 7.0 + r() * 0.3))
        .collect();
    assert!(SpatialOrder::new(&frame, &uniform).is_some());
    assert!(SpatialOrder::new(&frame, &cluster).is_none());
    // Fifteen agents a cell: every one-cell block would be crowded.
    let packed: Vec<DVec2> = (0..64 * 64 * 15)
        .map(|_| DVec2::new(r() * 10.0, r() * 10.0))
        .collect();
    assert!(SpatialOrder::new(&frame, &packed).is_none());
}

/// The AVX2 group update gives the portable one's bits, on candidates that tie: cell
/// centres and agents on a half-cell lattice (equal distances from several agents), repeated
/// positions under other indices, in shuffled order, from cold and from warm bests.
#[test]
fn the_avx2_kernel_equals_the_portable_one() {
    #[cfg(target_arch = "x86_64")]
    {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let mut r = lcg(77);
        for round in 0..200 {
            let lattice = round % 2 == 0;
            let mut coord = || kernel_coordinate(lattice, &mut r);
            let n = 1 + round % 40;
            let mut cx: Vec<f64> = (0..n).map(|_| coord()).collect();
            let mut cy: Vec<f64> = (0..n).map(|_| coord()).collect();
            // Copies of earlier candidates under other (higher and lower) indices.
            for c in 0..n / 3 {
                cx.push(cx[c]);
                cy.push(cy[c]);
            }
            let m = cx.len();
            let ck: Vec<u32> = (0..m as u32).map(|k| (k * 7919 + 13) % 1000).collect();
            let candidates = Candidate {
                cx: &cx,
                cy: &cy,
                ck: &ck,
            };
            let warm = round % 3 == 0;
            let mut group = || Group {
                x: std::array::from_fn(|_| coord()),
                y: std::array::from_fn(|_| coord()),
                d: [if warm { 1.0 } else { f64::INFINITY }; LANES],
                key: [if warm { 500.0 } else { f64::INFINITY }; LANES],
                slot: [0.0; LANES],
            };
            let mut want = group();
            let mut got = Group {
                x: want.x,
                y: want.y,
                d: want.d,
                key: want.key,
                slot: want.slot,
            };
            let slot_of = |c: usize| (3 * c + 1) as f64;
            group_portable(&mut want, &candidates, &slot_of);
            // SAFETY: AVX2 checked above.
            unsafe { group_avx2(&mut got, &candidates, &slot_of) };
            for t in 0..LANES {
                assert_eq!(got.d[t].to_bits(), want.d[t].to_bits(), "round {round}");
                assert_eq!(got.key[t], want.key[t], "round {round}, lane {t}: key");
                assert_eq!(got.slot[t], want.slot[t], "round {round}, lane {t}: slot");
            }
        }
    }
}
