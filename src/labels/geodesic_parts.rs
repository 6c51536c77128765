//! The split of the geodesic propagation (`labels/geodesic.rs`) into independent parts that
//! run in parallel, with byte-identical results.
//!
//! Inputs: the owners of the settled cells (the shortcut's, [`NO_LABEL`] elsewhere), the free
//! changeable cells (ascending), the grid's width and the number of parts wanted.
//! Outputs: parts, each whole connected components (8-neighbours) of changeable cells,
//! balanced in cells (largest component first, into the least loaded part), with its
//! frontier (the settled cells next to its cells, ascending); a slot for every changeable
//! cell, each part's slots consecutive.
//!
//! Why the split is exact. The propagation pops a cell and relaxes only its 8-neighbours that
//! are changeable; what it reads is the popped cell's state, the neighbour's `(distance,
//! owner)` and the mask (line of sight and corners are geometry, never another cell's state).
//! Settled cells never change. So a changeable cell's neighbours are settled cells or
//! changeable cells of its own component, and the pops that touch a component are the pops
//! of its own cells and of the settled cells next to it. A queue holding one part's entries
//! (its frontier and every entry pushed for its cells) then pops them in the order the
//! global queue pops them among all entries: the global queue pops the least entry it holds
//! (a total order: distance, owner, cell), which is the least of the part's entries it holds,
//! and what it holds of the part is, step by step, what the part's queue holds. A settled
//! cell next to two parts is popped once in each, relaxing only that part's cells there,
//! as its single global pop relaxes both. Labels, distances and bends are the same bits.

use super::NO_LABEL;
use std::ops::Range;

/// Marks, during the flood, a changeable cell not yet given a slot.
const UNNUMBERED: u32 = u32::MAX - 1;

/// A part of the propagation: whole components of changeable cells.
pub(super) struct Part {
    /// Its cells' slots.
    pub slots: Range<usize>,
    /// Settled cells next to its cells, ascending.
    pub frontier: Vec<usize>,
}

/// Numbers the changeable cells `open` (ascending) component by component and groups whole
/// components into at most `wanted` parts of about equal size (at least one part; their
/// slot ranges ascending, consecutive, covering every slot). `slot` is a grid-sized buffer,
/// `fixed` everywhere on entry; on return it holds each changeable cell's slot. `labels` is
/// [`NO_LABEL`] except at settled cells.
pub(super) fn split(
    labels: &[u32],
    open: &[usize],
    w: usize,
    wanted: usize,
    slot: &mut [u32],
    fixed: u32,
) -> Vec<Part> {
    let h = labels.len() / w.max(1);
    for &c in open {
        slot[c] = UNNUMBERED;
    }
    // Component ends (exclusive, in slots) and each component's frontier, flattened.
    let mut ends = Vec::new();
    let mut order = Vec::with_capacity(open.len());
    let mut borders: Vec<Vec<usize>> = Vec::new();
    for &start in open {
        if slot[start] != UNNUMBERED {
            continue;
        }
        let mut border = Vec::new();
        slot[start] = order.len() as u32;
        order.push(start);
        let mut next = order.len() - 1;
        while next < order.len() {
            let c = order[next];
            next += 1;
            let (i, j) = (c % w, c / w);
            for (di, dj) in super::geodesic::NEIGHBOURS {
                let (ni, nj) = (i as i64 + di, j as i64 + dj);
                if ni < 0 || nj < 0 || ni >= w as i64 || nj >= h as i64 {
                    continue;
                }
                let n = nj as usize * w + ni as usize;
                if slot[n] == UNNUMBERED {
                    slot[n] = order.len() as u32;
                    order.push(n);
                } else if slot[n] == fixed && labels[n] != NO_LABEL {
                    border.push(n);
                }
            }
        }
        ends.push(order.len());
        borders.push(border);
    }
    // Whole components into `wanted` parts, largest first into the least loaded (so that
    // the parts, run in parallel, end at about the same time), then renumbered so that each
    // part's slots are consecutive.
    let bins = wanted.clamp(1, ends.len().max(1));
    let span = |k: usize| (if k == 0 { 0 } else { ends[k - 1] })..ends[k];
    let mut by_size: Vec<usize> = (0..ends.len()).collect();
    by_size.sort_by_key(|&k| (std::cmp::Reverse(span(k).len()), k));
    let (mut load, mut members) = (vec![0usize; bins], vec![Vec::new(); bins]);
    for k in by_size {
        let b = (0..bins).min_by_key(|&b| (load[b], b)).unwrap_or(0);
        load[b] += span(k).len();
        members[b].push(k);
    }
    let mut parts = Vec::new();
    let mut next = 0;
    for components in members.into_iter().filter(|m| !m.is_empty()) {
        let (begin, mut frontier) = (next, Vec::new());
        for k in components {
            for &c in &order[span(k)] {
                slot[c] = next as u32;
                next += 1;
            }
            frontier.extend(&borders[k]);
        }
        frontier.sort_unstable();
        frontier.dedup();
        parts.push(Part {
            slots: begin..next,
            frontier,
        });
    }
    if parts.is_empty() {
        parts.push(Part {
            slots: 0..0,
            frontier: Vec::new(),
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
}
