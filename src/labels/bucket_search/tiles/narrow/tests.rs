//! The f32 kernel against brute force: proven answers equal it bit for bit, near ties are
//! declined.

use super::super::tests::lcg;
use super::*;

/// One tile's inputs: cell centres of `w x h` cells of side `cell` from `(x0, y0)`, and
/// candidates (sorted positions, three spans).
struct Case {
    cols: Vec<f64>,
    rows: Vec<f64>,
    xs: Vec<f64>,
    ys: Vec<f64>,
    cuts: [usize; 4],
}

impl Case {
    fn spans(&self) -> [Range<usize>; 3] {
        std::array::from_fn(|t| self.cuts[t]..self.cuts[t + 1])
    }

    /// Runs the f32 kernel on the candidates inside `filter`; where it proves its
    /// answers, checks them against brute force over those candidates (`ex * ex + ey *
    /// ey` in f64, the f64 kernels' bits; the lowest sorted index of the nearest, though
    /// a proven nearest is unique). Without `exact`, each distance must be an upper bound
    /// within the documented slack. Returns whether proven.
    fn check(&self, what: &str, filter: &Window, exact: bool) -> bool {
        let (w, h) = (self.cols.len(), self.rows.len());
        let padded = (w * h).next_multiple_of(4);
        let (mut d, mut slot) = (vec![f64::NAN; padded], vec![f64::NAN; padded]);
        let mut n = Narrow::default();
        let (xs, ys) = (&self.xs[..], &self.ys[..]);
        let m = self.cuts[3];
        let tile = (&self.cols[..], &self.rows[..]);
        let answers = (&mut d[..], &mut slot[..]);
        let proven = nearest(
            tile,
            &self.spans(),
            (xs, ys),
            (filter, exact),
            &mut n,
            answers,
        );
        assert_eq!(n.redone, !proven as usize);
        let inside = |k: &usize| {
            let (x, y) = (xs[*k], ys[*k]);
            x >= filter.x0 && x <= filter.x1 && y >= filter.y0 && y <= filter.y1
        };
        let half = |v: &[f64]| 0.5 * (v[v.len() - 1] - v[0]);
        let h2 = half(&self.cols).powi(2) + half(&self.rows).powi(2);
        if proven {
            for (c, (d, slot)) in d.iter().zip(&slot).take(w * h).enumerate() {
                let (qx, qy) = (self.cols[c % w], self.rows[c / w]);
                let (best, k) = (0..m)
                    .filter(inside)
                    .map(|k| {
                        let (ex, ey) = (qx - xs[k], qy - ys[k]);
                        (ex * ex + ey * ey, k)
                    })
                    .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                    .unwrap();
                if exact {
                    assert_eq!(d.to_bits(), best.to_bits(), "{what}: cell {c} distance");
                } else {
                    let slack = 1e-6 * best + 2f64.powi(-21) * h2 + 1e-30;
                    assert!(*d >= best && *d <= best + slack, "{what}: cell {c} bound");
                }
                assert_eq!(*slot, k as f64, "{what}: cell {c} slot");
            }
        }
        proven
    }
}

/// Candidates from `place(r)` (metres, absolute) around a `w x h` tile at `(x0, y0)`.
fn case(
    (w, h): (usize, usize),
    (x0, y0, cell): (f64, f64, f64),
    m: usize,
    r: &mut impl FnMut() -> f64,
    mut place: impl FnMut(&mut dyn FnMut() -> f64) -> (f64, f64),
) -> Case {
    let cols = (0..w).map(|i| x0 + (i as f64 + 0.5) * cell).collect();
    let rows = (0..h).map(|j| y0 + (j as f64 + 0.5) * cell).collect();
    let (mut xs, mut ys) = (vec![], vec![]);
    for _ in 0..m {
        let (x, y) = place(r);
        xs.push(x);
        ys.push(y);
    }
    let a = (r() * m as f64) as usize;
    let b = a + ((m - a) as f64 * r()) as usize;
    Case {
        cols,
        rows,
        xs,
        ys,
        cuts: [0, a, b, m],
    }
}

/// The filter's tables: each mask's lane count, and its kept lanes first in order.
#[test]
fn pack_tables_match_the_masks() {
    for mask in 0..16usize {
        assert_eq!(KEPT[mask] as u32, (mask as u32).count_ones(), "mask {mask}");
        let kept: Vec<i32> = (0..4).filter(|l| mask & (1 << l) != 0).collect();
        assert_eq!(&PACK[mask][..kept.len()], &kept[..], "mask {mask}");
    }
}

/// Every shape up to 8 x 8 on worlds near 0, 4096 and 1e5 m: scattered, clustered,
/// grid-aligned (cell centres and corners: exact ties), duplicated candidates, and pairs
/// mirrored through a cell centre to within an ulp. Proven answers equal brute force bit
/// for bit; scattered tiles are mostly proven, and lattice and mirrored ones declined.
#[test]
fn proven_answers_equal_brute_force_and_ties_are_declined() {
    let mut r = lcg(4242);
    let (mut proven, mut declined) = ([0usize; 5], [0usize; 5]);
    for round in 0..3000 {
        let (w, h) = (1 + round % 8, 1 + (round / 8) % 8);
        let (x0, y0, cell) = match round % 3 {
            0 => (0.0, 0.0, 1.0),
            1 => (4090.0 - w as f64, 4000.0, 1.0),
            _ => (1e5, 1e5 + 3.0, 10.0 / 37.0),
        };
        let (sx, sy) = (3.0 * w as f64 * cell, 3.0 * h as f64 * cell);
        let (bx, by) = (x0 - w as f64 * cell, y0 - h as f64 * cell);
        let m = 2 + (r() * 40.0) as usize;
        let kind = round % 5;
        let mut c = match kind {
            0 => case((w, h), (x0, y0, cell), m, &mut r, |r| {
                (bx + r() * sx, by + r() * sy)
            }),
            1 => case((w, h), (x0, y0, cell), m, &mut r, |r| {
                (x0 + 0.3 * cell + r() * 0.01, y0 + 0.2 * cell + r() * 0.01)
            }),
            2 => case((w, h), (x0, y0, cell), m, &mut r, |r| {
                let half = |v: f64| (v * 2.0).floor() * 0.5 * cell;
                (
                    bx + half(r() * 3.0 * w as f64),
                    by + half(r() * 3.0 * h as f64),
                )
            }),
            3 => {
                let mut c = case((w, h), (x0, y0, cell), m, &mut r, |r| {
                    (bx + r() * sx, by + r() * sy)
                });
                // Copies of earlier candidates later in the order.
                for k in (m / 2..m).step_by(2) {
                    (c.xs[k], c.ys[k]) = (c.xs[k - m / 2], c.ys[k - m / 2]);
                }
                c
            }
            _ => case((w, h), (x0, y0, cell), m, &mut r, |r| {
                (bx + r() * sx, by + r() * sy)
            }),
        };
        if kind == 4 {
            // Two candidates mirrored through a cell's centre, nearer than the rest,
            // one of them nudged by an ulp: equal or one-ulp-apart f64 distances.
            let (i, j) = ((r() * w as f64) as usize, (r() * h as f64) as usize);
            let (qx, qy) = (c.cols[i], c.rows[j]);
            let (ex, ey) = ((r() - 0.5) * 0.01 * cell, (r() - 0.5) * 0.01 * cell);
            let (a, b) = (0, m - 1);
            (c.xs[a], c.ys[a]) = (qx + ex, qy + ey);
            let nudge = if r() < 0.5 { 1 } else { 0 };
            (c.xs[b], c.ys[b]) = (f64::from_bits((qx - ex).to_bits() + nudge), qy - ey);
        }
        let what = format!("round {round}, kind {kind}, {w} x {h}");
        let proved = c.check(&what, &Window::ALL, true);
        if proved {
            proven[kind] += 1;
        } else {
            declined[kind] += 1;
        }
        // Upper bounds instead of distances: the same tiles proven.
        assert_eq!(
            c.check(&what, &Window::ALL, false),
            proved,
            "{what}: bounds"
        );
        // A filter window about the tile (some sides open, some bounds on candidates):
        // only the candidates inside it compared.
        let (lo, hi) = ((c.cols[0], c.rows[0]), (c.cols[w - 1], c.rows[h - 1]));
        let open = |side: usize, v: f64, inf: f64| if round % 7 == side { inf } else { v };
        let reach = r() * 2.0 * w.max(h) as f64 * cell;
        let mut filter = Window {
            x0: open(0, lo.0 - reach, f64::NEG_INFINITY),
            x1: open(1, hi.0 + reach, f64::INFINITY),
            y0: open(2, lo.1 - reach, f64::NEG_INFINITY),
            y1: open(3, hi.1 + reach, f64::INFINITY),
        };
        if round % 11 == 0 {
            // A bound exactly on a candidate: kept (bounds are inclusive).
            filter.x1 = c.xs[m / 2];
        }
        c.check(&what, &filter, round % 2 == 0);
    }
    // Scattered tiles are nearly all proven, tight clusters mostly; duplicated ones
    // (a quarter of the candidates copied) only where no copy is a cell's nearest.
    assert!(
        proven[0] > 550 && proven[1] > 400,
        "{proven:?} {declined:?}"
    );
    assert!(proven[3] > 30, "{proven:?} {declined:?}");
    // Lattice tiles tie somewhere mostly; the mirrored pair always.
    assert!(declined[2] > proven[2], "{proven:?} {declined:?}");
    assert_eq!(proven[4], 0, "{proven:?} {declined:?}");
}
