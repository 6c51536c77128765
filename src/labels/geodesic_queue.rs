//! The geodesic propagation's priority queue (`labels/geodesic.rs`): entries
//! `(distance, owner, cell)` popped in exactly the lexicographic order a binary heap of the
//! whole front gives, at a fraction of its cost.
//!
//! Inputs: pushes of `(distance >= 0 (m), owner, cell < 2^32)`. Output: pops, each the least
//! entry held (distance by value, then owner, then cell; duplicates pop once each).
//!
//! How: entries are packed into one `u128` whose integer order is that lexicographic order
//! (a non-negative distance's bits order as it does), and kept in buckets of distance
//! ranges `[b w, (b + 1) w)` (the last bucket open-ended). The entries of buckets up to the
//! current one `cur` sit in a binary heap (`near`), the rest in plain vectors; a pop takes
//! the heap's least, and when the heap is empty, `cur` moves to the next non-empty bucket,
//! whose vector becomes the heap. Why the order is exact: every entry outside the heap lies
//! in a bucket above `cur`, so its distance is at least `(cur + 1) w`, above every distance
//! in the heap (all in buckets up to `cur`); so the heap's least is the least of all. A push
//! into a bucket at or below `cur` (the propagation is not monotone: a neighbour can be
//! nearer than the cell that reached it) joins the heap. Why faster: the heap holds one
//! bucket's entries (the front within `w` of the least distance) instead of the whole
//! front, so its sift-downs are shorter and stay in cache.

use std::collections::BinaryHeap;

/// The queue (see the module docs). Entries are stored bitwise inverted, so that the
/// standard max-heap yields the least.
#[derive(Debug, Default)]
pub(super) struct BucketQueue {
    /// Buckets per metre (the inverse of the bucket width).
    per_metre: f64,
    /// Entries of each bucket above `cur`; the last one also holds every farther entry.
    buckets: Vec<Vec<u128>>,
    /// The current bucket.
    cur: usize,
    /// Entries of the buckets up to `cur`.
    near: BinaryHeap<u128>,
    /// Entries in `buckets`.
    far: usize,
}

impl BucketQueue {
    /// An empty queue of `count` buckets (at least 1) of `width` metres each.
    pub fn new(width: f64, count: usize) -> BucketQueue {
        let mut q = BucketQueue::default();
        q.reset(width, count);
        q
    }

    /// Adds `(dist, owner, c)`.
    #[inline]
    pub fn push(&mut self, dist: f64, owner: u32, c: usize) {
        let e = !((dist.to_bits() as u128) << 64 | (owner as u128) << 32 | c as u128);
        // `as` saturates (and a NaN, which the propagation never pushes, goes to bucket 0).
        let b = ((dist * self.per_metre) as usize).min(self.buckets.len() - 1);
        if b <= self.cur {
            self.near.push(e);
        } else {
            self.buckets[b].push(e);
            self.far += 1;
        }
    }

    /// Makes the queue empty, as [`BucketQueue::new`]`(width, count)` would make it, keeping
    /// its memory (the buckets' vectors, which a step otherwise allocates and grows anew).
    pub fn reset(&mut self, width: f64, count: usize) {
        if self.far > 0 {
            self.buckets.iter_mut().for_each(Vec::clear);
            self.far = 0;
        }
        self.buckets.resize_with(count.max(1), Vec::new);
        self.near.clear();
        self.per_metre = 1.0 / width;
        self.cur = 0;
    }

    /// Makes an emptied queue (every entry popped) start again from the first bucket, as a
    /// new one would, keeping its memory.
    pub fn rewind(&mut self) {
        debug_assert!(self.near.is_empty() && self.far == 0);
        self.cur = 0;
    }

    /// Removes and returns the least entry as `(distance bits, owner, cell)`.
    #[inline]
    pub fn pop(&mut self) -> Option<(u64, u32, usize)> {
        loop {
            if let Some(e) = self.near.pop() {
                let e = !e;
                return Some(((e >> 64) as u64, (e >> 32) as u32, e as u32 as usize));
            }
            if self.far == 0 {
                return None;
            }
            self.cur += 1;
            while self.buckets[self.cur].is_empty() {
                self.cur += 1;
            }
            // The emptied heap's memory takes the bucket's entries, so it is reused.
            let mut v = std::mem::take(&mut self.near).into_vec();
            v.append(&mut self.buckets[self.cur]);
            self.far -= v.len();
            self.near = BinaryHeap::from(v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use std::cmp::Reverse;

    /// Pops equal a binary heap of `(distance bits, owner, cell)` over random interleaved
    /// pushes and pops: ties in distance and owner, duplicates, pushes below the current
    /// bucket, distances beyond the last bucket and zero.
    #[test]
    fn pops_in_the_order_of_one_heap() {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut below = 0;
        for case in 0..200 {
            let (width, count) = ([0.01, 0.3, 1.0][case % 3], r.random_range(1..40));
            let mut q = BucketQueue::new(width, count);
            let mut heap = BinaryHeap::new();
            let mut last = 0.0f64;
            for _ in 0..r.random_range(1..400) {
                if r.random_bool(0.6) {
                    // Near the last popped distance (some below it), some far, some tied.
                    let d = match r.random_range(0..4) {
                        0 => (last - r.random_range(0.0..0.5)).max(0.0),
                        1 => last + r.random_range(0.0..1.0),
                        2 => last,
                        _ => r.random_range(0.0..50.0),
                    };
                    let d = (d * 8.0).round() / 8.0;
                    let (owner, c) = (r.random_range(0..3u32), r.random_range(0..5usize));
                    below += usize::from(d < last);
                    q.push(d, owner, c);
                    heap.push(Reverse((d.to_bits(), owner, c)));
                } else {
                    let (a, b) = (q.pop(), heap.pop().map(|Reverse(e)| e));
                    assert_eq!(a, b, "case {case}");
                    if let Some((bits, _, _)) = a {
                        last = f64::from_bits(bits);
                    }
                }
            }
            while let Some(Reverse(e)) = heap.pop() {
                assert_eq!(q.pop(), Some(e), "case {case}");
            }
            assert_eq!(q.pop(), None);
        }
        assert!(below > 1000, "{below}");
    }

    /// A reset queue pops like a new one: after a run left entries in it (in the heap and
    /// in buckets above the current one), and with another width and bucket count.
    #[test]
    fn a_reset_queue_is_a_new_one() {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let mut q = BucketQueue::new(0.5, 10);
        let mut left = 0;
        for case in 0..50 {
            let (width, count) = ([0.01, 0.3, 1.0][case % 3], r.random_range(1..40));
            q.reset(width, count);
            let mut fresh = BucketQueue::new(width, count);
            for _ in 0..r.random_range(1..200) {
                let (d, owner, c) = (r.random_range(0.0..30.0), r.random_range(0..3), case);
                q.push(d, owner, c);
                fresh.push(d, owner, c);
            }
            // Leave some entries behind for the next reset.
            for _ in 0..r.random_range(0..100) {
                assert_eq!(q.pop(), fresh.pop(), "case {case}");
            }
            left += usize::from(q.far > 0 && !q.near.is_empty());
        }
        assert!(left > 10, "{left}");
    }
}
