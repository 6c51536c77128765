//! A stable counting sort, parallel and without shared writes (used for the neighbour pairs
//! of many agents; the spread step's agents are sorted by `bucket_sort.rs`).
//!
//! Inputs: items in one or more slices (taken in order, as one list), a key per item below
//! `buckets`, a value to store per item. Outputs: `start` (`buckets + 1` offsets: bucket `b`
//! holds sorted slots `start[b]..start[b + 1]`) and the values in key order, items of equal
//! key in input order (stable), so the result does not depend on the thread count.
//!
//! The keys are split into as many contiguous ranges as there are threads; each thread reads
//! every key and handles only its range's, counting them and later writing them into its own
//! contiguous part of the output. Every key is read twice per thread, but no two threads
//! write the same memory, so the sort needs neither atomics nor unsafe code, and it runs at
//! the speed of sequential reads (the sequential sort it replaces was a seventh of a step at
//! a million agents). The count does not branch on whether a key is in the thread's range
//! (a branch mispredicted for about half of random keys): it adds 0 or 1. [`is_permutation`]
//! checks the sort's output in debug builds where a caller writes through it in parallel.

use rayon::prelude::*;
use std::ops::Range;

/// Below this many items the sort runs on the calling thread.
const PARALLEL_ITEMS: usize = 1 << 15;

/// Sorts the items of `parts` by `key(item)` (below `buckets`) into `start` and `out`,
/// storing `value(position, item)` per item, `position` counting items across all parts.
/// Both buffers are resized (so they can be reused between calls).
pub(crate) fn counting_sort<T: Sync, V: Copy + Default + Send>(
    parts: &[&[T]],
    buckets: usize,
    key: impl Fn(&T) -> u32 + Sync,
    value: impl Fn(usize, &T) -> V + Sync,
    start: &mut Vec<u32>,
    out: &mut Vec<V>,
) {
    let n: usize = parts.iter().map(|p| p.len()).sum();
    start.clear();
    start.resize(buckets + 1, 0);
    // Not cleared: the scatter writes every one of the `n` places (the ranges' parts of `out`
    // cover it, each holding exactly its range's items), so only a new length is filled
    // (clearing rewrote 4 MB a step at a million agents).
    out.resize(n, V::default());
    let threads = sort_threads(n, PARALLEL_ITEMS);
    let ranges = even_ranges(buckets, threads);
    // Counts: each range counts its own keys into its own part of `start` (shifted by one).
    let counts = &mut start[1..];
    let mut slices = split_by(counts, &ranges);
    // Without a branch on the key (mispredicted for about half of random keys): a key of
    // another range adds 0 to this range's last count.
    let count = |(range, slice): (&Range<usize>, &mut &mut [u32])| {
        let last = range.len() - 1;
        for part in parts {
            for item in *part {
                let k = (key(item) as usize).wrapping_sub(range.start);
                slice[k.min(last)] += (k <= last) as u32;
            }
        }
    };
    if threads == 1 {
        ranges.iter().zip(slices.iter_mut()).for_each(count);
    } else {
        ranges.par_iter().zip(slices.par_iter_mut()).for_each(count);
    }
    for b in 0..buckets {
        start[b + 1] += start[b];
    }
    // Scatter: each range writes its items into its own contiguous part of `out`.
    let bounds: Vec<Range<usize>> = ranges
        .iter()
        .map(|r| start[r.start] as usize..start[r.end] as usize)
        .collect();
    let mut outs = split_by(out, &bounds);
    let start = &start[..];
    // The scatter keeps its branch: a select of the destination (writing other ranges' items
    // to a spare) was slower still, measured at 1024^2 x 10^6 (session 8).
    let scatter = |(range, slice): (&Range<usize>, &mut &mut [V])| {
        let base = start[range.start] as usize;
        let mut fill: Vec<u32> = start[range.clone()]
            .iter()
            .map(|&s| s - base as u32)
            .collect();
        let mut position = 0;
        for part in parts {
            for item in *part {
                let k = key(item) as usize;
                if range.contains(&k) {
                    let at = &mut fill[k - range.start];
                    slice[*at as usize] = value(position, item);
                    *at += 1;
                }
                position += 1;
            }
        }
    };
    if threads == 1 {
        ranges.iter().zip(outs.iter_mut()).for_each(scatter);
    } else {
        ranges.par_iter().zip(outs.par_iter_mut()).for_each(scatter);
    }
}

/// How many threads a sort of `items` items splits its work over: one below `parallel_from`
/// items, else the pool's (at most 16).
pub(crate) fn sort_threads(items: usize, parallel_from: usize) -> usize {
    if items < parallel_from {
        1
    } else {
        rayon::current_num_threads().clamp(1, 16)
    }
}

/// `0..len` cut into at most `parts` contiguous ranges of equal length (the last shorter),
/// in order; none for an empty `len`.
pub(crate) fn even_ranges(len: usize, parts: usize) -> Vec<Range<usize>> {
    let per = len.div_ceil(parts.max(1)).max(1);
    (0..len.div_ceil(per))
        .map(|r| r * per..((r + 1) * per).min(len))
        .collect()
}

/// Whether `index` holds every number of `0..n` once (one pass over a bit set).
pub(crate) fn is_permutation(index: &[u32], n: usize) -> bool {
    if index.len() != n {
        return false;
    }
    let mut seen = vec![0u64; n.div_ceil(64)];
    for &k in index {
        // Distinct values of which one is `n` or more would leave a number of `0..n` out.
        if k as usize >= n {
            return false;
        }
        let (word, bit) = (k as usize / 64, 1u64 << (k % 64));
        match seen.get_mut(word) {
            Some(w) if *w & bit == 0 => *w |= bit,
            _ => return false,
        }
    }
    true
}

/// `data` cut into the consecutive, disjoint `ranges` (which cover it from 0 in order).
pub(crate) fn split_by<'s, X>(mut data: &'s mut [X], ranges: &[Range<usize>]) -> Vec<&'s mut [X]> {
    let mut pieces = Vec::with_capacity(ranges.len());
    for r in ranges {
        let (head, tail) = data.split_at_mut(r.len());
        pieces.push(head);
        data = tail;
    }
    pieces
}

#[cfg(test)]
mod tests {
    use super::counting_sort;

    #[test]
    fn is_permutation_rejects_repeats_and_gaps() {
        assert!(super::is_permutation(&[2, 0, 1], 3));
        assert!(!super::is_permutation(&[2, 0, 0], 3));
        assert!(!super::is_permutation(&[0, 1, 3], 3));
        assert!(!super::is_permutation(&[0, 1], 3));
    }

    /// The same output for any thread count: one range of buckets (every key in it), and
    /// several, where each thread's count meets other ranges' keys (counted as 0).
    #[test]
    fn equals_a_stable_sort_for_any_thread_count() {
        for threads in [1, 3, 4] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(equals_a_stable_sort_for_any_split);
        }
    }

    #[test]
    fn equals_a_stable_sort_for_any_split() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = |m: u64| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % m) as u32
        };
        // Sequential and parallel sizes, few and many buckets, empty buckets and parts; the
        // buffers reused from the last sort (stale values, longer and shorter than needed).
        let (mut start, mut out) = (vec![7; 2], vec![9u32; 5]);
        for (n, buckets) in [
            (0usize, 3usize),
            (1000, 7),
            (100_000, 5),
            (200_000, 150_000),
            (1000, 7),
        ] {
            let keys: Vec<u32> = (0..n).map(|_| next(buckets as u64)).collect();
            let cut = n / 3;
            let parts = [&keys[..cut], &keys[cut..cut], &keys[cut..]];
            counting_sort(
                &parts,
                buckets,
                |&k| k,
                |p, _| p as u32,
                &mut start,
                &mut out,
            );
            let mut want: Vec<u32> = (0..n as u32).collect();
            want.sort_by_key(|&p| keys[p as usize]);
            assert_eq!(out, want, "{n} items in {buckets} buckets");
            assert_eq!(start.len(), buckets + 1);
            for b in 0..buckets {
                let span = start[b] as usize..start[b + 1] as usize;
                assert!(out[span].iter().all(|&p| keys[p as usize] == b as u32));
            }
            assert_eq!(start[buckets] as usize, n);
            assert!(super::is_permutation(&out, n));
        }
    }
}
