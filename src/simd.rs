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
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let first = at.cast::<i8>();
        let last = first.wrapping_add(std::mem::size_of::<X>().max(1) - 1);
        // SAFETY: a prefetch does not access memory (an invalid address is ignored); SSE is
        // part of the x86-64 baseline.
        unsafe {
            _mm_prefetch::<_MM_HINT_T0>(first);
            _mm_prefetch::<_MM_HINT_T0>(last);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = at;
}
