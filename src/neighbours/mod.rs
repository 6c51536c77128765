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
    pairs_mapped(labels, width, |k| k)
}

/// The neighbour pairs of the grid whose cells hold `to_label(labels[c])`: for a grid in
/// another numbering of the agents (the CPU's spatial order), mapped as the pairs are found.
pub fn pairs_mapped(
    labels: &[u32],
    width: usize,
    to_label: impl Fn(u32) -> u32 + Sync,
) -> Vec<(u32, u32)> {
    const ROWS: usize = 16;
    let height = labels.len() / width;
    let found: Vec<Vec<(u32, u32)>> =
        crate::parallel::map_indexed(height.div_ceil(ROWS), labels.len(), |c| {
            let mut found = Vec::new();
            for j in c * ROWS..((c + 1) * ROWS).min(height) {
                let row = &labels[j * width..(j + 1) * width];
                for (i, &a) in row.iter().enumerate() {
                    if i + 1 < width && row[i + 1] != a {
                        push_pair(&mut found, to_label(a), to_label(row[i + 1]));
                    }
                    if j + 1 < height && labels[(j + 1) * width + i] != a {
                        push_pair(
                            &mut found,
                            to_label(a),
                            to_label(labels[(j + 1) * width + i]),
                        );
                    }
                }
            }
            found
        });
    dedup_parts(&found)
}

/// The sorted, deduplicated union of the pair lists `parts`: for long lists a parallel
/// counting sort by the first label ([`grouped`]), else a comparison sort.
fn dedup_parts(parts: &[Vec<(u32, u32)>]) -> Vec<(u32, u32)> {
    let len: usize = parts.iter().map(Vec::len).sum();
    let labels = parts
        .iter()
        .flatten()
        .map(|p| p.0 as usize + 1)
        .max()
        .unwrap_or(0);
    if len < crate::parallel::SMALL_WORK || labels > 4 * len {
        let mut out = parts.concat();
        out.sort_unstable();
        out.dedup();
        out
    } else {
        let parts: Vec<&[(u32, u32)]> = parts.iter().map(Vec::as_slice).collect();
        grouped(&parts, labels)
    }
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
    let sorted = dedup_parts(std::slice::from_ref(pairs));
    *pairs = sorted;
}

/// [`sort_dedup`] for long lists over labels below `labels`: a stable parallel counting sort
/// by the first label ([`crate::labels::bucket_search`]'s), then each first label's short list
/// of second labels sorted and deduplicated, in parallel over ranges of first labels.
/// O(pairs + labels) instead of O(pairs log pairs): at a million agents the comparison sort of
/// about three million pairs was a fifth of a CPU step, and the sequential counting sort that
/// replaced it still a tenth.
fn grouped(parts: &[&[(u32, u32)]], labels: usize) -> Vec<(u32, u32)> {
    const LABELS: usize = 1 << 14;
    let (mut start, mut seconds) = (Vec::new(), Vec::new());
    crate::labels::bucket_search::counting_sort(
        parts,
        labels,
        |p| p.0,
        |_, p| p.1,
        &mut start,
        &mut seconds,
    );
    let (start, seconds) = (&start, &seconds);
    let pieces: Vec<Vec<(u32, u32)>> = (0..labels.div_ceil(LABELS))
        .into_par_iter()
        .map(|c| {
            let mut out = Vec::new();
            let mut group = Vec::new();
            for a in c * LABELS..((c + 1) * LABELS).min(labels) {
                group.clear();
                group.extend_from_slice(&seconds[start[a] as usize..start[a + 1] as usize]);
                group.sort_unstable();
                group.dedup();
                out.extend(group.iter().map(|&b| (a as u32, b)));
            }
            out
        })
        .collect();
    pieces.concat()
}

/// All neighbour pairs from label runs (the same pairs as [`pairs`] over the label grid),
/// in O(runs): consecutive runs of a row meet across a side, and so do overlapping runs of
/// adjacent rows.
pub fn pairs_from_runs(runs: &crate::labels::sweep::Runs) -> Vec<(u32, u32)> {
    const ROWS: usize = 64;
    let h = runs.height();
    let found: Vec<Vec<(u32, u32)>> =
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
        });
    dedup_parts(&found)
}

#[cfg(test)]
mod tests {
    #[test]
    fn grouped_dedup_equals_sort_and_dedup() {
        let mut state = 0x1234_5678u64;
        let mut next = |m: u32| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % m as u64) as u32
        };
        for (len, labels) in [(200_000usize, 5000u32), (70_000, 70_000), (100_000, 3)] {
            let pairs: Vec<(u32, u32)> = (0..len)
                .map(|_| {
                    let a = next(labels);
                    (a, a + 1 + next(labels))
                })
                .collect();
            let mut want = pairs.clone();
            want.sort_unstable();
            want.dedup();
            let mut got = pairs;
            super::sort_dedup(&mut got);
            assert_eq!(got, want, "{len} pairs over {labels} labels");
        }
    }
}
