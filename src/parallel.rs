//! When to fan work out to rayon's threads.
//!
//! A simulation step of a small swarm does only microseconds of work per stage, and handing
//! a job from the calling thread to the pool and back costs tens of microseconds (wake-ups,
//! yields): such stages run on the calling thread. The result never depends on the choice
//! beyond each caller's own fixed summation order.

use rayon::prelude::*;

/// Below this many elementary operations a stage runs sequentially.
pub(crate) const SMALL_WORK: usize = 1 << 16;

/// `(0..n).map(f)` in index order, in parallel when `work` is large.
pub(crate) fn map_indexed<T: Send>(
    n: usize,
    work: usize,
    f: impl Fn(usize) -> T + Sync + Send,
) -> Vec<T> {
    if work < SMALL_WORK {
        (0..n).map(f).collect()
    } else {
        (0..n).into_par_iter().map(f).collect()
    }
}
