//! Stage 4: Voronoi neighbour pairs from the label grid.
//!
//! Input: the label grid. Output: every pair `(k, l)`, `k < l`, of labels that meet across a
//! cell side, sorted and without duplicates. The GPU pass (`shaders/neighbours.wgsl`) emits a
//! pair only where a boundary run starts, so its output grows with the boundary length
//! rather than with the grid or N^2; the CPU sorts and deduplicates the short list.

pub mod gpu;

use rayon::prelude::*;

/// All neighbour pairs of a `width`-wide label grid (the CPU twin).
pub fn pairs(labels: &[u32], width: usize) -> Vec<(u32, u32)> {
    let height = labels.len() / width;
    let mut out: Vec<(u32, u32)> = (0..height)
        .into_par_iter()
        .flat_map_iter(|j| {
            let mut row_pairs = Vec::new();
            for i in 0..width {
                let a = labels[j * width + i];
                if i + 1 < width {
                    push_pair(&mut row_pairs, a, labels[j * width + i + 1]);
                }
                if j + 1 < height {
                    push_pair(&mut row_pairs, a, labels[(j + 1) * width + i]);
                }
            }
            row_pairs
        })
        .collect();
    sort_dedup(&mut out);
    out
}

/// How many of the latest pairs [`push_pair`] checks before appending: neighbouring rows
/// repeat the same few pairs, so this keeps the list to sort short (the final sort and
/// dedup make the result independent of it).
const RECENT: usize = 8;

fn push_pair(out: &mut Vec<(u32, u32)>, a: u32, b: u32) {
    if a != b {
        let pair = (a.min(b), a.max(b));
        if !out[out.len().saturating_sub(RECENT)..].contains(&pair) {
            out.push(pair);
        }
    }
}

/// Sorts pairs and removes repeats.
pub(crate) fn sort_dedup(pairs: &mut Vec<(u32, u32)>) {
    if pairs.len() < crate::parallel::SMALL_WORK {
        pairs.sort_unstable();
    } else {
        pairs.par_sort_unstable();
    }
    pairs.dedup();
}

/// All neighbour pairs from label runs (the same pairs as [`pairs`] over the label grid),
/// in O(runs): consecutive runs of a row meet across a side, and so do overlapping runs of
/// adjacent rows.
pub fn pairs_from_runs(runs: &crate::labels::sweep::Runs) -> Vec<(u32, u32)> {
    const ROWS: usize = 64;
    let h = runs.height();
    let mut out: Vec<(u32, u32)> =
        crate::parallel::map_indexed(h.div_ceil(ROWS), runs.start.len(), |c| {
            let mut found = Vec::new();
            for j in c * ROWS..((c + 1) * ROWS).min(h) {
                let (a, b) = runs.span(j);
                for r in a + 1..b {
                    push_pair(&mut found, runs.owner[r - 1], runs.owner[r]);
                }
                if j + 1 < h {
                    let (c0, c1) = runs.span(j + 1);
                    let (mut p, mut q) = (a, c0);
                    while p < b && q < c1 {
                        let (a0, a1) = (runs.start[p], runs.end(p, b));
                        let (b0, b1) = (runs.start[q], runs.end(q, c1));
                        if a0.max(b0) < a1.min(b1) {
                            push_pair(&mut found, runs.owner[p], runs.owner[q]);
                        }
                        if a1 <= b1 {
                            p += 1;
                        } else {
                            q += 1;
                        }
                    }
                }
            }
            found
        })
        .concat();
    sort_dedup(&mut out);
    out
}
