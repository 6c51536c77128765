//! The visible-nearest shortcut of the geodesic labels: the cells it settles exactly before
//! any propagation.
//!
//! Inputs: the frame, the mask, agent positions (m). Output: [`Seeds`]: for every cell the
//! settled owner and distance ([`NO_LABEL`] and infinity elsewhere: a settled cell's path
//! is straight, so the rest of its state is its owner's position) and the free unsettled
//! cells, into which `labels/geodesic.rs` propagates from the settled cells next to them
//! (found with the components of unsettled cells, `labels/geodesic_parts.rs`).
//!
//! Why it is exact: every obstacle-avoiding path is at least as long as the straight line,
//! so every agent's geodesic distance to a cell centre is at least its Euclidean one (an
//! agent outside the grid's rectangle starts from the nearest point of it, a longer way
//! still). Let `k` be the Euclidean-nearest agent of a free cell among the agents that can
//! own cells (their own cell free), ties to the lower index, as the obstacle-free labeller
//! gives it. When `k` lies in the grid's rectangle and the cell's centre is visible from
//! it, `k`'s geodesic distance is its Euclidean one, which no other agent's geodesic
//! distance undercuts and only a higher index equals: the cell is `k`'s, its distance the
//! straight line's, its path straight. Only the other cells (shadows behind walls) need
//! propagation. Up to rounding: the obstacle-free labeller measures in metres, the
//! propagation in grid units times the cell size, so at near-ties (distances within an
//! ulp) the two may pick different owners.
//!
//! The propagation from the frontier then runs as before; its seeds are exact, where the
//! full propagation's values for these cells are only at least exact, so its candidates
//! (each a real path through a seed) are as good as the ones the full propagation would
//! have built from the same cells. `tests/geodesic.rs` measures the result against the
//! exact reference and counts the cells whose owner differs from the full propagation's.

use super::geodesic::Metric;
use super::{bucket_search, sweep, NO_LABEL};
use crate::engine::SWEEP_AGENTS_PER_COLUMN;
use crate::obstacles::{Mask, RowScratch};
use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;
use std::ops::Range;

// The seeds write a blocked cell's owner as all ones.
const _: () = assert!(NO_LABEL == u32::MAX);

/// What the shortcut settles (see the module docs).
pub(super) struct Seeds {
    /// The owner of every settled cell, [`NO_LABEL`] elsewhere.
    pub labels: Vec<u32>,
    /// The (straight-line) distance of every settled cell, infinity elsewhere; only when
    /// asked for (a settled cell's distance is its owner's straight line, which the
    /// propagation recomputes, bit for bit, at the few settled cells it reads).
    pub dist: Option<Vec<f64>>,
    /// The free cells not settled, ascending.
    pub unsettled: Vec<usize>,
}

/// Settles every free cell whose Euclidean-nearest eligible agent sees its centre.
/// `labels` and `dist` are buffers to fill (a previous call's, so that a step writes into
/// memory already faulted in): every cell of them is overwritten. Without `dist` no
/// distance is computed: the square root per settled cell was about half the seeds' work.
pub(super) fn settle_visible(
    frame: &Frame,
    mask: &Mask,
    positions: &[DVec2],
    (mut labels, mut dist): (Vec<u32>, Option<Vec<f64>>),
) -> Seeds {
    let cells = frame.grid.cells();
    let w = frame.grid.width as usize;
    // Agents that can own cells, in input order (so ties still go to the lower index).
    let ids: Vec<u32> = (0..positions.len() as u32)
        .filter(|&k| {
            let (i, j) = frame.clamped_cell(positions[k as usize]);
            !mask.blocked(i as i64, j as i64)
        })
        .collect();
    labels.resize(cells, NO_LABEL);
    if let Some(dist) = &mut dist {
        dist.resize(cells, f64::INFINITY);
    }
    let blocked = mask.blocked_cells();
    if ids.is_empty() {
        labels.fill(NO_LABEL);
        if let Some(dist) = &mut dist {
            dist.fill(f64::INFINITY);
        }
        return Seeds {
            labels,
            dist,
            unsettled: (0..cells).filter(|&c| !blocked[c]).collect(),
        };
    }
    let eligible: Vec<DVec2> = ids.iter().map(|&k| positions[k as usize]).collect();
    // The obstacle-free labeller the CPU step uses: row sweeps while they are cheap.
    let runs =
        (eligible.len() <= SWEEP_AGENTS_PER_COLUMN * w).then(|| sweep::runs(frame, &eligible));
    let nearest = match runs {
        Some(_) => Vec::new(),
        None => bucket_search::exact_labels(frame, &eligible),
    };
    let metric = Metric(frame.cell_size());
    let lo = DVec2::splat(-0.5);
    let hi = DVec2::new(w as f64 - 0.5, frame.grid.height as f64 - 0.5);
    // Grid coordinates of each eligible agent, `None` outside the grid's rectangle.
    let inside: Vec<Option<DVec2>> = eligible
        .iter()
        .map(|&p| {
            let g = frame.to_grid(p);
            (g.clamp(lo, hi) == g).then_some(g)
        })
        .collect();
    // Each row's distances, when asked for.
    let rows: Vec<Option<&mut [f64]>> = match &mut dist {
        Some(dist) => dist.chunks_mut(w).map(Some).collect(),
        None => (0..frame.grid.height).map(|_| None).collect(),
    };
    // Each row settles its runs and lists the free cells of the spans it does not settle
    // (runs and spans cover the row in order, so the list ascends).
    // (Each rayon job's runs share one scratch for their line of sight.)
    let unsettled: Vec<Vec<usize>> = labels
        .par_chunks_mut(w)
        .zip(rows)
        .enumerate()
        .map_init(
            RowScratch::default,
            |scratch, (j, (owners, mut lengths))| {
                let blocked = &blocked[j * w..(j + 1) * w];
                if let Some(lengths) = lengths.as_deref_mut() {
                    lengths.fill(f64::INFINITY);
                }
                let mut unsettled = Vec::new();
                let mut settle = |i0: usize, i1: usize, k: usize| {
                    // The spans cover the row, so each writes all its owners (no fill before).
                    let unseen = |owners: &mut [u32], out: &mut Vec<usize>, span: Range<usize>| {
                        owners[span.clone()].fill(NO_LABEL);
                        out.extend(span.filter(|&i| !blocked[i]).map(|i| j * w + i));
                    };
                    let Some(a) = inside[k] else {
                        unseen(owners, &mut unsettled, i0..i1);
                        return;
                    };
                    let y = j as f64 - a.y;
                    let id = ids[k];
                    let cols = i0 as i64..i1 as i64;
                    mask.visible_along_row_in(scratch, a, j as i64, cols, |span, seen| {
                        let span = span.start as usize..span.end as usize;
                        if !seen {
                            unseen(owners, &mut unsettled, span);
                            return;
                        }
                        // The owner, or NO_LABEL (all ones) on a blocked cell, branch-free, from
                        // a local copy: read through `ids` (or a captured reference) it was
                        // reloaded at every cell, and the loop did not vectorise.
                        let owner = id;
                        for (o, &b) in owners[span.clone()].iter_mut().zip(&blocked[span.clone()]) {
                            *o = owner | (b as u32).wrapping_neg();
                        }
                        if let Some(lengths) = lengths.as_deref_mut() {
                            for i in span.filter(|&i| !blocked[i]) {
                                lengths[i] = metric.len(DVec2::new(i as f64 - a.x, y));
                            }
                        }
                    });
                };
                match &runs {
                    Some(r) => r
                        .row(j)
                        .for_each(|(i0, i1, k)| settle(i0 as usize, i1 as usize, k as usize)),
                    None => {
                        let labels = &nearest[j * w..(j + 1) * w];
                        let mut i0 = 0;
                        for i in 1..=w {
                            if i == w || labels[i] != labels[i0] {
                                settle(i0, i, labels[i0] as usize);
                                i0 = i;
                            }
                        }
                    }
                }
                debug_assert!(unsettled.is_sorted());
                unsettled
            },
        )
        .collect();
    Seeds {
        labels,
        dist,
        unsettled: unsettled.concat(),
    }
}
