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

/// Copies `src` into `dst` (the same length) with non-temporal stores where it can: whole
/// 16-byte pieces aligned to 16 bytes go straight to memory, without first reading the
/// lines they overwrite into the cache (a normal store of a line not in cache reads it
/// first: half the traffic of writing a large buffer that is read only much later); the
/// unaligned head and the tail are copied plainly. Ends with a store fence, so that the
/// data is ordered before anything the caller later publishes. Plain `copy_from_slice` off
/// x86-64.
pub(crate) fn stream_copy<T: bytemuck::Pod>(dst: &mut [T], src: &[T]) {
    assert_eq!(dst.len(), src.len(), "stream_copy: lengths differ");
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{__m128i, _mm_loadu_si128, _mm_sfence, _mm_stream_si128};
        let (d, s) = (
            bytemuck::cast_slice_mut::<T, u8>(dst),
            bytemuck::cast_slice::<T, u8>(src),
        );
        let size = std::mem::size_of::<T>().max(1);
        // The head, in whole elements, up to the first 16-byte boundary of `dst` (none where
        // an element's size does not divide 16: then everything is copied plainly).
        let misaligned = d.as_ptr().align_offset(16);
        let head = if 16 % size == 0 && misaligned % size == 0 {
            misaligned.min(d.len())
        } else {
            d.len()
        };
        let body = (d.len() - head) / 16 * 16;
        d[..head].copy_from_slice(&s[..head]);
        for (to, from) in d[head..head + body]
            .chunks_exact_mut(16)
            .zip(s[head..head + body].chunks_exact(16))
        {
            // SAFETY: `to` is 16 bytes at a 16-byte boundary of `dst` (`head` put it there)
            // and `from` 16 readable bytes; SSE2 is part of the x86-64 baseline.
            unsafe {
                let v = _mm_loadu_si128(from.as_ptr().cast::<__m128i>());
                _mm_stream_si128(to.as_mut_ptr().cast::<__m128i>(), v);
            }
        }
        d[head + body..].copy_from_slice(&s[head + body..]);
        // SAFETY: a fence has no preconditions (SSE is baseline).
        unsafe { _mm_sfence() };
    }
    #[cfg(not(target_arch = "x86_64"))]
    dst.copy_from_slice(src);
}

#[cfg(test)]
mod tests {
    use super::stream_copy;

    /// Every start offset (so every alignment of the head) and length from 0 to a few
    /// hundred bytes, for 8-, 4- and 2-byte elements and a 24-byte one (which 16 does not
    /// divide: copied plainly): the copy equals its source and nothing past its end moves.
    #[test]
    fn stream_copy_equals_its_source_at_every_alignment() {
        fn check<T: bytemuck::Pod + PartialEq + std::fmt::Debug>(make: impl Fn(usize) -> T) {
            let src: Vec<T> = (0..300).map(&make).collect();
            for start in 0..9 {
                for len in (0..80).chain([127, 128, 129, 255]) {
                    let mut dst: Vec<T> = (0..start + len + 3).map(|k| make(k + 1000)).collect();
                    let before = dst.clone();
                    stream_copy(&mut dst[start..start + len], &src[..len]);
                    assert_eq!(
                        &dst[start..start + len],
                        &src[..len],
                        "start {start} len {len}"
                    );
                    assert_eq!(dst[..start], before[..start]);
                    assert_eq!(dst[start + len..], before[start + len..]);
                }
            }
        }
        check(|k| k as f64 * 1.5 - 7.0);
        check(|k| k as u32 * 2_654_435_761);
        check(|k| k as u16 ^ 0x5a5a);
        check(|k| [k as u64, !(k as u64), k as u64 * 3]);
    }
}
