//! Agents sorted into square buckets in two cache-sized passes: by bucket row, then, within
//! each row, by bucket column.
//!
//! Inputs: positions (m, input order), the bucket grid's size (`nbx` columns by `nby` rows)
//! and the [`BucketMap`] giving each position its `(column, row)`. Outputs, in the kept
//! [`BucketBuffers`]: `start` (`nbx * nby + 1` offsets: bucket `b = row * nbx + column` holds
//! sorted slots `start[b]..start[b + 1]`), and per sorted slot the position (`xs`, `ys`, the
//! same bits) and input index (`index`). Invariant: the sort is stable (a bucket's agents
//! keep their input order), so the result is that of one stable counting sort by bucket, for
//! any thread count.
//!
//! Why two passes: a single counting sort by bucket (there are about 260 000 buckets at
//! 1024^2 x 10^6) scatters every agent to one of that many places and then gathers every
//! position from a random one; both miss the caches once per agent, and with the key pass
//! they were a quarter of the step. Here the first pass writes each agent's position and
//! index, in input order, to the part of a staging buffer of its bucket *row* (a few hundred
//! rows: their write fronts fit the L1 cache), and the second sorts each row's agents by
//! column where the row's records and outputs lie in L1 or L2. Every pass reads and writes
//! memory in order, at the price of a 24-byte record per agent staged between them. The
//! second pass sorts a row into a thread's scratch and streams it to the outputs with
//! non-temporal stores ([`crate::simd::stream_copy`]): scattered straight into the outputs,
//! each of their lines was first read from memory only to be overwritten (session 14,
//! 1024^2 x 10^6 on two threads: 0.92x the step, alternated A/B of 8 rounds).

use super::bucket_map::BucketMap;
use glam::DVec2;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::Mutex;

/// Below this many agents the sort runs on the calling thread.
const PARALLEL_AGENTS: usize = 1 << 15;

/// How many records ahead of a row's write front the first pass asks for the front's cache
/// line. Each piece writes to a few hundred fronts at once, more streams than the hardware
/// prefetcher follows, so without the hint every third record's store waited for its line
/// from memory: the pass took 1.1 ms instead of 2.0 ms at 1024^2 x 10^6 (two threads,
/// session 17, alternated; 4 to 11 ahead read alike).
const FRONT_AHEAD: usize = 8;

/// One agent on its way through the sort: its position, input index and bucket column.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C)]
pub(super) struct Record {
    x: f64,
    y: f64,
    index: u32,
    column: u32,
}

/// The sort's outputs and its staging buffer, kept between steps (so that a step reuses the
/// last one's memory).
#[derive(Debug, Default)]
pub(super) struct BucketBuffers {
    pub start: Vec<u32>,
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
    pub index: Vec<u32>,
    /// With [`BucketMap::quarters`], the sorted slots of quarter `q` of bucket `b`:
    /// `quarters[4 b + q]..quarters[4 b + q + 1]` (empty otherwise).
    pub quarters: Vec<u32>,
    records: Vec<Record>,
    /// Each thread's [`RowScratch`] (by rayon thread index; the last for a caller outside
    /// the pool), kept between steps: a scratch made afresh for every piece of rayon's split
    /// grew by reallocation, and the allocator's trimming made the pages fault in again
    /// each step (most of about 170 page faults a step at 1024^2 x 10^6, session 16).
    scratch: Vec<Mutex<RowScratch>>,
}

/// Where the first pass writes its records: shared between threads only as a base pointer.
struct Staging(*mut Record);
// SAFETY: the first pass's pieces write through the pointer to disjoint elements only (each
// piece has its own range of slots within every row: see `sort_into_buckets`).
unsafe impl Sync for Staging {}

/// Sorts `positions` into the `nbx x nby` buckets `map.of(p) = (column, row)` (`map`'s last
/// column and row `nbx - 1`, `nby - 1`), into `out` (resized; see the module docs). Returns
/// the largest absolute coordinate of any position (0 for none), which the caller's rounding
/// slack needs. Each agent's key is computed twice (to count, then to place), the same both
/// times: the parallel placement's disjoint writes rest on it.
pub(super) fn sort_into_buckets(
    positions: &[DVec2],
    nbx: usize,
    nby: usize,
    map: &BucketMap,
    out: &mut BucketBuffers,
) -> f64 {
    let n = positions.len();
    assert!(n < u32::MAX as usize, "sort_into_buckets: too many agents");
    assert!(map.last == DVec2::new((nbx - 1) as f64, (nby - 1) as f64));
    let threads = super::sort_threads(n, PARALLEL_AGENTS);
    let pieces = super::even_ranges(n, threads);
    // Pass 1a: each piece of the input counts its agents per bucket row.
    let count = |r: &Range<usize>| {
        let mut rows = vec![0u32; nby];
        let largest = map.count_rows(&positions[r.clone()], &mut rows);
        (rows, largest)
    };
    let counts: Vec<(Vec<u32>, f64)> = if threads == 1 {
        pieces.iter().map(count).collect()
    } else {
        pieces.par_iter().map(count).collect()
    };
    let largest = counts.iter().fold(0.0f64, |m, c| m.max(c.1));
    // Each row's slots, and within them each piece's, in piece (so input) order.
    let mut row_start = Vec::with_capacity(nby + 1);
    let mut fronts: Vec<Vec<u32>> = vec![Vec::with_capacity(nby); counts.len()];
    let mut at = 0u32;
    for row in 0..nby {
        row_start.push(at);
        for (front, (rows, _)) in fronts.iter_mut().zip(&counts) {
            front.push(at);
            at += rows[row];
        }
    }
    row_start.push(at);
    debug_assert_eq!(at as usize, n);
    // Pass 1b: each piece writes its records to its own slots of every row.
    let BucketBuffers {
        start,
        xs,
        ys,
        index,
        quarters,
        records,
        scratch,
    } = out;
    for v in [&mut *xs, &mut *ys] {
        crate::huge_pages::reserve(v, n);
    }
    crate::huge_pages::reserve(index, n);
    crate::huge_pages::reserve(records, n);
    // Not cleared: pass 1b writes every record and pass 2 every output (the pieces' slots
    // cover `0..n`), so only a new length is filled.
    records.resize(n, Record::default());
    xs.resize(n, 0.0);
    ys.resize(n, 0.0);
    index.resize(n, 0);
    start.resize(nbx * nby + 1, 0);
    let staging = Staging(records.as_mut_ptr());
    let stage = |(r, mut front): (&Range<usize>, Vec<u32>)| {
        let staging = &staging;
        map.each(&positions[r.clone()], |k, p, column, row| {
            let k = r.start + k;
            let slot = &mut front[row as usize];
            let record = Record {
                x: p.x,
                y: p.y,
                index: k as u32,
                column,
            };
            assert!((*slot as usize) < n);
            // SAFETY: `*slot < n = records.len()`; the pieces' slots of a row are the disjoint
            // ranges counted in pass 1a (`map` gives the same row as it did there), so every slot is written once, by one piece, while
            // nothing reads `records`; `Record` is `Copy` (nothing is dropped).
            unsafe { *staging.0.add(*slot as usize) = record };
            // Past the end (a row's last records) the address is not dereferenced: a
            // prefetch of any address is harmless.
            crate::simd::prefetch_write(staging.0.wrapping_add(*slot as usize + FRONT_AHEAD));
            *slot += 1;
        });
    };
    if threads == 1 {
        pieces.iter().zip(fronts).for_each(stage);
    } else {
        pieces.par_iter().zip(fronts).for_each(stage);
    }
    // Pass 2: each row sorts its records by column, into its own part of the outputs.
    let rows: Vec<Range<usize>> = row_start
        .windows(2)
        .map(|w| w[0] as usize..w[1] as usize)
        .collect();
    let records = &records[..];
    let xs = super::split_by(xs, &rows);
    let ys = super::split_by(ys, &rows);
    let index = super::split_by(index, &rows);
    let split = if map.quarters { 4 } else { 1 };
    quarters.resize(if map.quarters { 4 * nbx * nby + 1 } else { 0 }, 0);
    let starts = start[..nbx * nby].chunks_mut(nbx);
    let mut quartered: Vec<&mut [u32]> = quarters.chunks_mut(4 * nbx).take(nby).collect();
    quartered.resize_with(nby, Default::default);
    let outs: Vec<RowOut<'_>> = xs
        .into_iter()
        .zip(ys)
        .zip(index)
        .zip(starts.zip(quartered))
        .map(|(((xs, ys), index), (starts, quarters))| RowOut {
            xs,
            ys,
            index,
            starts,
            quarters,
            split,
        })
        .collect();
    let by_column = |scratch: &mut RowScratch, (r, out): (&Range<usize>, RowOut<'_>)| {
        sort_row(&records[r.clone()], r.start as u32, out, scratch)
    };
    let pool = rayon::current_num_threads();
    scratch.resize_with(pool + 1, Default::default);
    let scratch = &scratch[..];
    let mine = || {
        let at = rayon::current_thread_index().map_or(pool, |t| t.min(pool));
        // A poisoned lock only means a panic mid-row: the scratch is overwritten anyway.
        scratch[at].lock().unwrap_or_else(|e| e.into_inner())
    };
    if threads == 1 {
        let mut scratch = mine();
        rows.iter()
            .zip(outs)
            .for_each(|row| by_column(&mut scratch, row));
    } else {
        rows.par_iter()
            .zip(outs)
            .for_each(|row| by_column(&mut mine(), row));
    }
    start[nbx * nby] = n as u32;
    if let Some(end) = quarters.last_mut() {
        *end = n as u32;
    }
    largest
}

/// One bucket row's part of the outputs: its sorted slots' positions and input indices,
/// its buckets' starts and, where the keys split buckets in quarters (`split` 4, else 1),
/// the quarters' starts.
struct RowOut<'r> {
    xs: &'r mut [f64],
    ys: &'r mut [f64],
    index: &'r mut [u32],
    starts: &'r mut [u32],
    quarters: &'r mut [u32],
    split: usize,
}

/// A row's sorted outputs before they are streamed to [`RowOut`], kept by a thread from row
/// to row (a row of a few thousand agents: tens of KB, in L1 or L2).
#[derive(Debug, Default)]
struct RowScratch {
    xs: Vec<f64>,
    ys: Vec<f64>,
    index: Vec<u32>,
    /// Each key's start within the row.
    keys: Vec<u32>,
}

/// Sorts one bucket row's `records` (in input order) by key (column, or column and quarter)
/// into `out`, stably; `out.starts[c]` gets bucket column `c`'s first sorted slot (`first`
/// plus its offset in the row), and `out.quarters[4 c + q]` quarter `q`'s where split. The row is sorted into `scratch`, in cache, and then streamed to `out` in order
/// (non-temporal stores: the outputs, 20 MB at 10^6 agents, are not read into the cache
/// before they are overwritten, as the scattered stores into them did).
fn sort_row(records: &[Record], first: u32, out: RowOut<'_>, scratch: &mut RowScratch) {
    let RowOut {
        xs: xs_out,
        ys: ys_out,
        index: index_out,
        starts: bucket_starts,
        quarters,
        split,
    } = out;
    let n = records.len();
    let RowScratch {
        xs,
        ys,
        index,
        keys,
    } = scratch;
    xs.resize(n, 0.0);
    ys.resize(n, 0.0);
    index.resize(n, 0);
    keys.resize(bucket_starts.len() * split, 0);
    let (xs, ys, index) = (&mut xs[..n], &mut ys[..n], &mut index[..n]);
    let starts = &mut keys[..];
    starts.fill(0);
    for r in records {
        starts[r.column as usize] += 1;
    }
    let mut at = 0u32;
    for s in starts.iter_mut() {
        let c = *s;
        *s = at;
        at += c;
    }
    for r in records {
        let slot = &mut starts[r.column as usize];
        let k = *slot as usize;
        (xs[k], ys[k], index[k]) = (r.x, r.y, r.index);
        *slot += 1;
    }
    // Each start now holds its bucket's end, the next bucket's start: shift back by one.
    let mut prev = 0;
    for s in starts.iter_mut() {
        (*s, prev) = (prev + first, *s);
    }
    for (b, q) in bucket_starts.iter_mut().zip(starts.chunks_exact(split)) {
        *b = q[0];
    }
    if split > 1 {
        quarters.copy_from_slice(starts);
    }
    crate::simd::stream_copy(xs_out, xs);
    crate::simd::stream_copy(ys_out, ys);
    crate::simd::stream_copy(index_out, index);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stable sort by bucket (and quarter, where the map splits them), the plain way: the
    /// reference the two passes must equal.
    fn reference(positions: &[DVec2], nbx: usize, nby: usize, map: &BucketMap) -> BucketBuffers {
        let split = if map.quarters { 4 } else { 1 };
        let key = |p: &DVec2| {
            let (k, r) = map.key(p);
            r as usize * nbx * split + k as usize
        };
        let mut order: Vec<u32> = (0..positions.len() as u32).collect();
        order.sort_by_key(|&k| key(&positions[k as usize]));
        let mut keys = vec![0u32; nbx * nby * split + 1];
        for p in positions {
            keys[key(p) + 1] += 1;
        }
        for b in 0..nbx * nby * split {
            keys[b + 1] += keys[b];
        }
        BucketBuffers {
            start: keys.iter().step_by(split).copied().collect(),
            xs: order.iter().map(|&k| positions[k as usize].x).collect(),
            ys: order.iter().map(|&k| positions[k as usize].y).collect(),
            index: order,
            quarters: if map.quarters { keys } else { Vec::new() },
            records: Vec::new(),
            scratch: Vec::new(),
        }
    }

    fn xorshift(state: &mut u64) -> f64 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Random agents (some outside the grid, some duplicated, some in few buckets) in pools
    /// of 1, 2 and 3 threads: the two passes equal the stable sort bit for bit, kept buffers
    /// reused between sizes.
    #[test]
    fn the_two_passes_equal_a_stable_sort() {
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        let mut kept = BucketBuffers::default();
        for (n, nbx, nby) in [
            (0, 3, 2),
            (7, 1, 1),
            (1000, 17, 5),
            (70_000, 40, 60),
            (40_000, 300, 2),
        ] {
            let mut positions: Vec<DVec2> = (0..n)
                .map(|_| DVec2::new(xorshift(&mut s) * 12.0 - 1.0, xorshift(&mut s) * 12.0 - 1.0))
                .collect();
            // Duplicates and a cluster in one bucket.
            for k in (0..n).step_by(5) {
                positions[k] = positions[k / 2];
            }
            for k in (3..n).step_by(11) {
                positions[k] = DVec2::new(5.0 + 1e-3 * xorshift(&mut s), 5.0);
            }
            // Buckets of 10 / nbx by 10 / nby m from the origin, clamped at the edges.
            let plain = BucketMap {
                origin: DVec2::ZERO,
                per: DVec2::new(nbx as f64 / 10.0, nby as f64 / 10.0),
                last: DVec2::new((nbx - 1) as f64, (nby - 1) as f64),
                quarters: false,
            };
            let quartered = BucketMap {
                quarters: true,
                ..plain
            };
            let largest = positions
                .iter()
                .fold(0.0f64, |m, p| m.max(p.x.abs()).max(p.y.abs()));
            for (map, threads) in [
                (plain, 1),
                (plain, 2),
                (plain, 3),
                (quartered, 1),
                (quartered, 3),
            ] {
                let want = reference(&positions, nbx, nby, &map);
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let got = pool.install(|| sort_into_buckets(&positions, nbx, nby, &map, &mut kept));
                assert_eq!(got, largest);
                let what = format!("n {n}, {threads} threads, quarters {}", map.quarters);
                assert_eq!(kept.start, want.start, "{what}");
                assert_eq!(kept.quarters, want.quarters, "{what}");
                assert_eq!(kept.index, want.index, "{what}");
                assert_eq!(kept.xs, want.xs);
                assert_eq!(kept.ys, want.ys);
            }
        }
    }
}
