//! Wider vectors for the hot loops, chosen at run time.
//!
//! The crate builds for baseline x86-64 (SSE2: two f64 lanes). Where the CPU has AVX2, the
//! loops that sample the density and sum it run compiled for four lanes instead. Only the
//! vector width changes: fused multiply-adds are not enabled, so every operation and its
//! rounding are the same and the results are bit-identical on every x86-64 machine.

/// Runs `f`, compiled for AVX2 when the CPU has it. `f` and what it calls must be inlined
/// into it for the wider code to apply (`#[inline(always)]` on the loop bodies).
#[inline(always)]
pub(crate) fn vectorised<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { avx2(f) };
    }
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// Asks for the cache lines of `*at` (both, where it straddles two) in the cache for
/// reading, without waiting for them. Only a hint: any address is allowed, nothing is read
/// or written. Does nothing off x86-64.
#[inline(always)]
pub(crate) fn prefetch_read<X>(at: *const X) {
    #[cfg(target_arch = "x86_64")]
    prefetch_lines::<X, { std::arch::x86_64::_MM_HINT_T0 }>(at);
    #[cfg(not(target_arch = "x86_64"))]
    let _ = at;
}

/// [`prefetch_read`], asking for the lines in the state for writing (`prefetchw`): a store
/// to a line another core does not hold then needs no second trip.
#[inline(always)]
pub(crate) fn prefetch_write<X>(at: *const X) {
    #[cfg(target_arch = "x86_64")]
    prefetch_lines::<X, { std::arch::x86_64::_MM_HINT_ET0 }>(at);
    #[cfg(not(target_arch = "x86_64"))]
    let _ = at;
}

/// The first and last byte's cache lines of `*at`, with prefetch hint `HINT`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn prefetch_lines<X, const HINT: i32>(at: *const X) {
    use std::arch::x86_64::_mm_prefetch;
    let first = at.cast::<i8>();
    let last = first.wrapping_add(std::mem::size_of::<X>().max(1) - 1);
    // SAFETY: a prefetch does not access memory (an invalid address is ignored); SSE is part
    // of the x86-64 baseline.
    unsafe {
        _mm_prefetch::<HINT>(first);
        _mm_prefetch::<HINT>(last);
    }
}
