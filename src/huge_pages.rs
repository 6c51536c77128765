//! Transparent huge pages for the per-agent buffers of a step at a large N.
//!
//! At a million agents a spread step reads and writes several 4 to 40 MB buffers in an order
//! that jumps (the results stored at input indices while the agents are summed in spatial
//! order, the bucket sort's staging by bucket row): with 4 KiB pages almost every such access also misses the TLB
//! (its 1.5k entries cover 6 MB), and a fresh buffer costs one page fault per 4 KiB. Linux
//! backs memory marked `MADV_HUGEPAGE` with 2 MiB pages where the system allows it
//! (`/sys/kernel/mm/transparent_hugepage/enabled` set to `madvise` or `always`): 512 times
//! fewer faults and TLB entries. The advice changes no byte of the buffer and is only a hint:
//! where it is refused or unsupported (another OS, THP off) nothing changes but the speed.
//!
//! The cost is paid once, where a buffer is first touched: with the usual `defrag = madvise`
//! the kernel may compact memory to find free 2 MiB pages. Measured at 1024^2 x 10^6 on the
//! 2-core VM (one engine's first step, `bench` warm-up): 0.5 to 1.7 s more with 3 GB of 24
//! free (the rest page cache), none with 10 GB free. Only buffers an engine keeps between
//! steps are advised (its own, and the results handed back to
//! [`crate::Engine::integrate_into`]), never a step's fresh output.
//!
//! Input: a vector and the length it is about to be given. Output: the vector with at least
//! that capacity; when the capacity had to grow and spans at least [`MIN_BYTES`], its
//! whole 2 MiB-aligned pages are advised before anything is written to them.

/// Buffers smaller than this are left alone (a huge page for a small buffer wastes memory).
pub(crate) const MIN_BYTES: usize = 4 << 20;

/// The size of a transparent huge page on x86-64 and arm64 Linux.
#[cfg_attr(not(target_os = "linux"), allow(dead_code))]
const HUGE_PAGE: usize = 2 << 20;

/// Makes room for `len` elements in `v` (its length unchanged), advising huge pages when the
/// vector has to grow to at least [`MIN_BYTES`]. Reused vectors that are already large
/// enough cost nothing here.
pub(crate) fn reserve<T>(v: &mut Vec<T>, len: usize) {
    if v.capacity() >= len {
        return;
    }
    v.reserve_exact(len - v.len());
    let bytes = v.capacity() * std::mem::size_of::<T>();
    if bytes >= MIN_BYTES {
        advise(v.as_mut_ptr() as usize, bytes);
    }
}

/// Advises huge pages for the whole 2 MiB pages within `[start, start + bytes)`.
#[cfg(target_os = "linux")]
fn advise(start: usize, bytes: usize) {
    let from = start.next_multiple_of(HUGE_PAGE);
    let to = (start + bytes) / HUGE_PAGE * HUGE_PAGE;
    if to > from {
        // SAFETY: `[from, to)` lies within the vector's own allocation (its capacity, just
        // reserved and not yet written past its length), and MADV_HUGEPAGE only changes how
        // the kernel backs those pages, never their contents; a refusal is harmless.
        unsafe {
            libc::madvise(from as *mut libc::c_void, to - from, libc::MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise(_start: usize, _bytes: usize) {}

#[cfg(test)]
mod tests {
    use super::{reserve, MIN_BYTES};

    #[test]
    fn reserve_grows_only_when_needed_and_keeps_the_contents() {
        let mut v: Vec<u64> = (0..10).collect();
        reserve(&mut v, 5);
        assert_eq!(v, (0..10).collect::<Vec<_>>());
        let n = 2 * MIN_BYTES / 8;
        reserve(&mut v, n);
        assert!(v.capacity() >= n);
        assert_eq!(
            v,
            (0..10).collect::<Vec<_>>(),
            "the advice changes no element"
        );
        let at = v.as_ptr();
        v.resize(n, 7);
        assert_eq!(v.as_ptr(), at, "the reserved capacity was used");
        assert!(v[10..].iter().all(|&x| x == 7));
        reserve(&mut v, n);
        assert_eq!(v.as_ptr(), at, "a large enough vector is left alone");
    }
}
