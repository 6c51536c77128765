//! The split of the geodesic propagation (`labels/geodesic.rs`) into independent parts that
//! run in parallel, with byte-identical results.
//!
//! Inputs: the owners of the settled cells (the shortcut's, [`NO_LABEL`] elsewhere), the free
//! changeable cells (ascending), the grid's width and the number of parts wanted.
//! Outputs: parts, each whole components of changeable cells (8-connected, and joined where
//! two share a settled neighbour), balanced in cells (largest component first, into the
//! least loaded part), with each component's frontier (the settled cells next to its
//! cells, ascending); a slot for every changeable
//! cell, each part's slots consecutive, each component's slots in row-major order (so that
//! a cell's neighbours in its row are the next slots, and the propagation, which reads a
//! popped cell's 8 neighbours, touches few cache lines of the paths).
//!
//! Why the split is exact. The propagation pops a cell and relaxes only its 8-neighbours that
//! are changeable; what it reads is the popped cell's state, the neighbour's `(distance,
//! owner)` and the mask (line of sight and corners are geometry, never another cell's state).
//! Settled cells never change. So a changeable cell's neighbours are settled cells or
//! changeable cells of its own component, and, components that share a settled neighbour
//! being joined, a settled cell's changeable neighbours all lie in one component: the pops
//! that touch a component are the pops of its own cells and of its frontier, and they
//! touch no other component. A queue holding one component's entries (its frontier and
//! every entry pushed for its cells) then pops them in the order the global queue pops them
//! among all entries: the global queue pops the least entry it holds (a total order:
//! distance, owner, cell), which is the least of the component's entries it holds, and
//! what it holds of the component is, step by step, what the component's queue holds. So
//! each component may run from its own queue, in any order or in parallel (a part runs its
//! components one after the other). Labels, distances and bends are the same bits.

use super::NO_LABEL;
use std::ops::Range;

/// A part of the propagation: whole components of changeable cells.
pub(super) struct Part {
    /// Its cells' slots.
    pub slots: Range<usize>,
    /// Its components: each one's slots (consecutive ranges, covering `slots` in order) and
    /// frontier (the settled cells next to its cells, ascending).
    pub components: Vec<(Range<usize>, Vec<usize>)>,
}

impl Part {
    /// The settled cells next to the part's cells, ascending.
    pub fn frontier(&self) -> Vec<usize> {
        let mut all: Vec<usize> = self.components.iter().flat_map(|c| c.1.clone()).collect();
        all.sort_unstable();
        all.dedup();
        all
    }
}

/// A row run of changeable cells: row `j`, columns `i0..i1`.
#[derive(Clone, Copy)]
struct Run {
    j: usize,
    i0: usize,
    i1: usize,
}

/// Cells of `open` per parallel piece of [`runs`] and of the frontier scan, at least.
const PIECE_CELLS: usize = 4096;

/// The row runs of the ascending cells `open`, in order (row-major): in parallel over pieces
/// of `open` cut at row starts (so no run spans two pieces, and the pieces' runs, joined in
/// order, are the whole list's).
fn runs(open: &[usize], w: usize) -> Vec<Run> {
    let pieces = (open.len() / PIECE_CELLS).max(1);
    // Piece p starts at the first cell of a row at or after p len / pieces.
    let mut cuts: Vec<usize> = (0..pieces)
        .map(|p| {
            let mut k = p * open.len() / pieces;
            while k > 0 && k < open.len() && open[k] / w == open[k - 1] / w {
                k += 1;
            }
            k
        })
        .collect();
    cuts.push(open.len());
    cuts.dedup();
    let parts: Vec<Vec<Run>> = crate::parallel::map_indexed(cuts.len() - 1, open.len(), |p| {
        runs_in_piece(&open[cuts[p]..cuts[p + 1]], w)
    });
    parts.concat()
}

/// Runs per parallel piece of the frontier scan in [`split`].
const PIECE_RUNS: usize = 256;

/// [`runs`] of one piece, serially.
fn runs_in_piece(open: &[usize], w: usize) -> Vec<Run> {
    let mut runs: Vec<Run> = Vec::new();
    // The row of the last cell and its first cell: a division per new row only, not per
    // cell (the cells ascend).
    let (mut j, mut row) = (0, 0);
    for &c in open {
        if c >= row + w {
            (j, row) = (c / w, c / w * w);
        }
        let i = c - row;
        debug_assert_eq!((i, j), (c % w, c / w));
        match runs.last_mut() {
            Some(r) if r.j == j && r.i1 == i => r.i1 += 1,
            _ => runs.push(Run {
                j,
                i0: i,
                i1: i + 1,
            }),
        }
    }
    runs
}

/// The root of run `k` in the union-find forest `up`, halving the path on the way.
fn root(up: &mut [u32], mut k: usize) -> usize {
    while up[k] as usize != k {
        let parent = up[k] as usize;
        up[k] = up[parent];
        k = parent;
    }
    k
}

/// Numbers the changeable cells `open` (ascending) component by component and groups whole
/// components into at most `wanted` parts of about equal size (at least one part; their
/// slot ranges ascending, consecutive, covering every slot). `slot` is a grid-sized buffer,
/// `fixed` everywhere on entry; on return it holds each changeable cell's slot. `labels` is
/// [`NO_LABEL`] except at settled cells.
///
/// The components are found on the cells' row runs (a few thousand, where the cells are
/// tens of thousands): runs of neighbouring rows are 8-connected when their column ranges,
/// each grown by one, overlap; a union-find joins them. The frontier of a component is
/// the settled cells (owned) among its runs' 8-neighbourhoods, read row by row.
pub(super) fn split(
    labels: &[u32],
    open: &[usize],
    w: usize,
    wanted: usize,
    slot: &mut [u32],
    fixed: u32,
) -> Vec<Part> {
    debug_assert!(open.iter().all(|&c| slot[c] == fixed));
    let h = labels.len() / w.max(1);
    let runs = runs(open, w.max(1));
    // The settled cells (owned) next to each run, in order of runs and cells, found in
    // parallel (the labels' reads are most of the split's work); used below.
    let border: Vec<(u32, usize)> =
        crate::parallel::map_indexed(runs.len().div_ceil(PIECE_RUNS), open.len(), |p| {
            let mut found = Vec::new();
            let end = ((p + 1) * PIECE_RUNS).min(runs.len());
            for (k, r) in runs.iter().enumerate().take(end).skip(p * PIECE_RUNS) {
                let (lo, hi) = (r.i0.saturating_sub(1), (r.i1 + 1).min(w));
                for nj in r.j.saturating_sub(1)..(r.j + 2).min(h) {
                    let row = nj * w;
                    let owned = labels[row + lo..row + hi].iter().enumerate();
                    let owned = owned.filter(|&(_, &l)| l != NO_LABEL);
                    found.extend(owned.map(|(i, _)| (k as u32, row + lo + i)));
                }
            }
            found
        })
        .concat();
    // Join the runs of each pair of neighbouring rows: both lists ascend by column.
    let mut up: Vec<u32> = (0..runs.len() as u32).collect();
    let mut row_start = 0;
    let mut above = 0..0;
    while row_start < runs.len() {
        let j = runs[row_start].j;
        let row_end = row_start + runs[row_start..].iter().take_while(|r| r.j == j).count();
        if above.end > above.start && runs[above.start].j + 1 == j {
            let mut a = above.start;
            for b in row_start..row_end {
                // Runs of the row below ending before b's grown range cannot meet later runs.
                while a < above.end && runs[a].i1 < runs[b].i0 {
                    a += 1;
                }
                let mut k = a;
                while k < above.end && runs[k].i0 <= runs[b].i1 {
                    let (x, y) = (root(&mut up, k), root(&mut up, b));
                    up[x.max(y)] = x.min(y) as u32;
                    k += 1;
                }
            }
        }
        above = row_start..row_end;
        row_start = row_end;
    }
    // The settled cells (owned) next to each run; components sharing one are joined, so
    // that each settled cell's changeable neighbours lie in one component (what lets each
    // run from its own queue). A settled cell's slot holds, meanwhile, the first run that
    // found it.
    for &(k, n) in &border {
        if slot[n] == fixed {
            slot[n] = k;
        } else {
            let (x, y) = (root(&mut up, k as usize), root(&mut up, slot[n] as usize));
            up[x.max(y)] = x.min(y) as u32;
        }
    }
    // Components numbered by their first run (so by their least cell; a root is its set's
    // least run), their sizes and frontiers.
    let mut component = vec![0u32; runs.len()];
    let mut sizes: Vec<usize> = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        let top = root(&mut up, k);
        let id = if top == k {
            sizes.push(0);
            sizes.len() - 1
        } else {
            component[top] as usize
        };
        component[k] = id as u32;
        sizes[id] += r.i1 - r.i0;
    }
    let mut borders: Vec<Vec<usize>> = vec![Vec::new(); sizes.len()];
    for (k, n) in border {
        slot[n] = fixed;
        borders[component[k as usize] as usize].push(n);
    }
    // Whole components into `wanted` parts, largest first into the least loaded (so that
    // the parts, run in parallel, end at about the same time), then numbered so that each
    // part's slots are consecutive, and each component's ascend with its cells.
    let bins = wanted.clamp(1, sizes.len().max(1));
    let mut by_size: Vec<usize> = (0..sizes.len()).collect();
    by_size.sort_by_key(|&k| (std::cmp::Reverse(sizes[k]), k));
    let (mut load, mut members) = (vec![0usize; bins], vec![Vec::new(); bins]);
    for k in by_size {
        let b = (0..bins).min_by_key(|&b| (load[b], b)).unwrap_or(0);
        load[b] += sizes[k];
        members[b].push(k);
    }
    let mut parts = Vec::new();
    // Each component's next slot.
    let mut first = vec![0u32; sizes.len()];
    let mut next = 0;
    for members in members.into_iter().filter(|m| !m.is_empty()) {
        let (begin, mut components) = (next, Vec::with_capacity(members.len()));
        for k in members {
            first[k] = next as u32;
            next += sizes[k];
            let mut frontier = std::mem::take(&mut borders[k]);
            frontier.sort_unstable();
            frontier.dedup();
            components.push((first[k] as usize..next, frontier));
        }
        parts.push(Part {
            slots: begin..next,
            components,
        });
    }
    for (r, &k) in runs.iter().zip(&component) {
        let k = k as usize;
        for s in &mut slot[r.j * w + r.i0..r.j * w + r.i1] {
            *s = first[k];
            first[k] += 1;
        }
    }
    if parts.is_empty() {
        parts.push(Part {
            slots: 0..0,
            components: Vec::new(),
        });
    }
    parts
}

#[cfg(test)]
mod tests {
    use crate::labels::geodesic;
    use crate::obstacles::Obstacles;
    use crate::world::{Frame, Grid, World};
    use glam::DVec2;
    use rand::{Rng, SeedableRng};

    /// The rooms of the benchmarks (walls with doors), and a maze of small blocks whose
    /// shadows make many components.
    const MAPS: [&str; 2] = [
        "rect:x0=4.9,y0=0,x1=5.1,y1=2 + rect:x0=4.9,y0=3,x1=5.1,y1=7 + \
         rect:x0=4.9,y0=8,x1=5.1,y1=10 + rect:x0=0,y0=4.9,x1=2,y1=5.1 + \
         rect:x0=3,y0=4.9,x1=4.9,y1=5.1 + rect:x0=5.1,y0=4.9,x1=7,y1=5.1 + \
         rect:x0=8,y0=4.9,x1=10,y1=5.1",
        "rect:x0=1,y0=1,x1=1.6,y1=1.6 + rect:x0=3,y0=1.2,x1=3.3,y1=4 + \
         rect:x0=6,y0=6,x1=9,y1=6.3 + rect:x0=7,y0=1,x1=7.4,y1=1.4 + \
         rect:x0=2,y0=7,x1=2.5,y1=9 + rect:x0=5,y0=3,x1=5.5,y1=3.5",
    ];

    /// The row runs found in pieces (cut at row starts, in parallel) are those of one serial
    /// pass, on random cell sets of many pieces: rows of one cell, full rows, empty rows,
    /// rows longer than a piece, a grid one cell wide.
    #[test]
    fn runs_in_pieces_are_the_runs_of_one_pass() {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut multi = 0;
        for (w, h, p) in [
            (300, 200, 0.5),
            (9000, 3, 0.9),
            (1, 20000, 0.7),
            (64, 900, 0.05),
        ] {
            let open: Vec<usize> = (0..w * h).filter(|_| r.random_bool(p)).collect();
            let one = super::runs_in_piece(&open, w);
            let pieces = super::runs(&open, w);
            multi += usize::from(open.len() >= 2 * super::PIECE_CELLS);
            let key = |v: &[super::Run]| v.iter().map(|r| (r.j, r.i0, r.i1)).collect::<Vec<_>>();
            assert_eq!(key(&one), key(&pieces), "{w}x{h}");
        }
        assert!(multi >= 3, "{multi}");
    }

    /// Labels, distances (bit for bit) and first bends are the same whatever the number of
    /// parts, on maps with several components, for random agents plus adversarial ones: in
    /// walls, outside the world, on cell centres and corners, duplicated.
    #[test]
    fn every_split_gives_the_same_labelling() {
        let f = Frame::new(
            World::new(0.0, 0.0, 10.0, 10.0).unwrap(),
            Grid::new(96, 80).unwrap(),
        )
        .unwrap();
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        let mut split_runs = 0;
        for spec in MAPS {
            let mask = Obstacles::parse(spec, &f.world)
                .unwrap()
                .rasterise(&f)
                .unwrap();
            for n in [1usize, 3, 9, 40] {
                let mut p: Vec<DVec2> = (0..n)
                    .map(|_| DVec2::new(r.random_range(0.0..10.0), r.random_range(0.0..10.0)))
                    .collect();
                p.extend([
                    DVec2::new(5.0, 1.0),
                    DVec2::new(-1.0, 4.0),
                    f.cell_centre(10, 70),
                    DVec2::new(2.5, 2.5),
                ]);
                p.push(p[0]);
                for range in [None, Some(2.0)] {
                    let (one, _) = geodesic::labels_in_parts(&f, &mask, &p, range, 1);
                    for wanted in [2, 5, 1000] {
                        let (many, ran) = geodesic::labels_in_parts(&f, &mask, &p, range, wanted);
                        split_runs += usize::from(ran > 1);
                        assert_eq!(one.labels, many.labels, "{spec} n={n} parts={ran}");
                        let bits = |g: &geodesic::Geodesic| {
                            g.distance.iter().map(|d| d.to_bits()).collect::<Vec<_>>()
                        };
                        assert_eq!(bits(&one), bits(&many), "{spec} n={n} parts={ran}");
                        assert_eq!(one.first, many.first, "{spec} n={n} parts={ran}");
                    }
                    assert_eq!(one, geodesic::labels(&f, &mask, &p, range));
                }
            }
        }
        assert!(split_runs > 20, "{split_runs}");
    }

    /// The result's last pass (`geodesic_reach::finish`: owners and distances written
    /// back, range, bends) gives the same labelling in pieces of any size, down to one cell
    /// (pieces that hold no changeable cell, or part of a run of them), with and without a
    /// range: what the split of that pass into parallel pieces relies on.
    #[test]
    fn the_last_pass_in_any_pieces_gives_the_same_labelling() {
        let f = Frame::new(
            World::new(0.0, 0.0, 10.0, 10.0).unwrap(),
            Grid::new(96, 80).unwrap(),
        )
        .unwrap();
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for spec in MAPS {
            let mask = Obstacles::parse(spec, &f.world)
                .unwrap()
                .rasterise(&f)
                .unwrap();
            let p: Vec<DVec2> = (0..12)
                .map(|_| DVec2::new(r.random_range(0.0..10.0), r.random_range(0.0..10.0)))
                .collect();
            for range in [None, Some(2.0)] {
                let whole = geodesic::labels(&f, &mask, &p, range);
                assert!(!whole.first.cells.is_empty(), "{spec}: no bends to split");
                for chunk in [1, 5, 96, 1000, 96 * 80] {
                    let pieces = geodesic::labels_in_pieces(&f, &mask, &p, range, chunk);
                    assert_eq!(whole, pieces, "{spec} range={range:?} chunk={chunk}");
                }
            }
        }
    }

    /// The 8-connected components of the free cells the seeds leave unsettled, by a plain
    /// flood (the reference), and how many settled cells have unsettled neighbours in two
    /// of them.
    fn settled_cells_between_components(
        f: &Frame,
        mask: &crate::obstacles::Mask,
        p: &[DVec2],
    ) -> usize {
        let seeds = crate::labels::geodesic_seed::settle_visible(f, mask, p, (Vec::new(), None));
        let (w, h) = (f.grid.width as i64, f.grid.height as i64);
        let mut component = vec![usize::MAX; seeds.labels.len()];
        let mut count = 0;
        for &start in &seeds.unsettled {
            if component[start] != usize::MAX {
                continue;
            }
            component[start] = count;
            let mut todo = vec![start];
            while let Some(c) = todo.pop() {
                let (i, j) = ((c as i64) % w, (c as i64) / w);
                for (di, dj) in geodesic::NEIGHBOURS {
                    let (ni, nj) = (i + di, j + dj);
                    if (0..w).contains(&ni) && (0..h).contains(&nj) {
                        let n = (nj * w + ni) as usize;
                        if seeds.unsettled.binary_search(&n).is_ok() && component[n] == usize::MAX {
                            component[n] = count;
                            todo.push(n);
                        }
                    }
                }
            }
            count += 1;
        }
        (0..seeds.labels.len())
            .filter(|&c| seeds.labels[c] != super::NO_LABEL)
            .filter(|&c| {
                let (i, j) = ((c as i64) % w, (c as i64) / w);
                let mut seen: Vec<usize> = geodesic::NEIGHBOURS
                    .iter()
                    .map(|&(di, dj)| (i + di, j + dj))
                    .filter(|&(ni, nj)| (0..w).contains(&ni) && (0..h).contains(&nj))
                    .map(|(ni, nj)| component[(nj * w + ni) as usize])
                    .filter(|&k| k != usize::MAX)
                    .collect();
                seen.sort_unstable();
                seen.dedup();
                seen.len() > 1
            })
            .count()
    }

    /// A wall with a one-cell slit: the ray seen through it is about one cell wide, between
    /// the shadows of the wall's two halves, so settled cells have changeable neighbours in
    /// two 8-connected components (joined into one by the split): every split gives the
    /// same labelling.
    #[test]
    fn components_sharing_a_settled_cell_split_alike() {
        let f = Frame::new(
            World::new(0.0, 0.0, 10.0, 10.0).unwrap(),
            Grid::new(96, 80).unwrap(),
        )
        .unwrap();
        let spec = "rect:x0=0,y0=5,x1=4.9,y1=5.3 + rect:x0=5,y0=5,x1=10,y1=5.3";
        let mask = Obstacles::parse(spec, &f.world)
            .unwrap()
            .rasterise(&f)
            .unwrap();
        let mut shared = 0;
        for p in [
            vec![DVec2::new(4.95, 2.0)],
            vec![DVec2::new(4.95, 1.0), DVec2::new(1.0, 1.0)],
            vec![
                DVec2::new(4.7, 3.5),
                DVec2::new(9.0, 0.5),
                DVec2::new(4.95, 9.0),
            ],
        ] {
            shared += settled_cells_between_components(&f, &mask, &p);
            let (one, _) = geodesic::labels_in_parts(&f, &mask, &p, None, 1);
            for wanted in [2, 1000] {
                let (many, _) = geodesic::labels_in_parts(&f, &mask, &p, None, wanted);
                assert_eq!(one, many, "{p:?} parts={wanted}");
            }
        }
        assert!(shared > 0, "{shared}");
    }
}
