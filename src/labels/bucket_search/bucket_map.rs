//! Which bucket a position falls in: the key of the bucket sort, four agents at a time.
//!
//! Input: positions (m) and the bucket grid (origin, buckets per metre, last column and
//! row). Output: each position's `(column, row)`, `floor((p - origin) * per)` clamped to
//! `0..=last` per axis (NaN to 0, infinities to an edge), its sort key within the row (the
//! column, or with [`BucketMap::quarters`] the column and the bucket's quarter), and, for
//! the sort's first pass, the count per row and the largest absolute coordinate.
//!
//! Invariant: the AVX2 loops give the same keys as [`BucketMap::of`] bit for bit (the same
//! subtraction and product, no fused multiply-add; `max`/`min` with the constant second
//! return it for NaN as the compares do; truncation of a value in `0..=last`). Why vectors:
//! the two key passes over a million agents were a third of the bucket sort's instructions
//! (10^6 agents, session 14), the per-agent work being a few flops and a clamp.

use glam::DVec2;

/// The bucket grid's map from metres to bucket `(column, row)`.
#[derive(Clone, Copy, Debug)]
pub(super) struct BucketMap {
    /// The grid's lower-left corner (m).
    pub origin: DVec2,
    /// Buckets per metre along x and y (a product, not a quotient, per coordinate: its
    /// rounding lies within the caller's slack).
    pub per: DVec2,
    /// The last column and row, as f64.
    pub last: DVec2,
    /// Whether the sort key splits each bucket in quarters: then [`BucketMap::each`]'s key
    /// is `4 * column + 2 * upper + right` (`upper`, `right`: whether the position lies in
    /// the bucket's upper or right half), else the column.
    pub quarters: bool,
}

/// `floor(v)` clamped to `0..=last` (NaN to 0): by two plain compares and one conversion
/// rather than `f64::max`'s NaN handling and a saturating cast.
#[inline(always)]
fn index(v: f64, last: f64) -> u32 {
    // `>` and `<` are false for NaN, which so becomes 0.
    let v = if v > 0.0 { v } else { 0.0 };
    let v = if v < last { v } else { last };
    debug_assert!((0.0..=last).contains(&v) && last < u32::MAX as f64);
    // SAFETY: `v` is finite and within `0..=last`, and `last` (a bucket count less one)
    // fits u32, so the truncation is representable.
    unsafe { v.to_int_unchecked::<u32>() }
}

impl BucketMap {
    /// Position `p`'s bucket `(column, row)`.
    #[inline(always)]
    pub fn of(&self, p: &DVec2) -> (u32, u32) {
        (
            index((p.x - self.origin.x) * self.per.x, self.last.x),
            index((p.y - self.origin.y) * self.per.y, self.last.y),
        )
    }

    /// Position `p`'s sort key within its bucket row (see [`BucketMap::quarters`]) and row.
    #[inline(always)]
    pub fn key(&self, p: &DVec2) -> (u32, u32) {
        let (column, row) = self.of(p);
        if !self.quarters {
            return (column, row);
        }
        // `floor(2 v)` clamped to `0..=2 last + 1`, less twice the bucket: 0 or 1 for any
        // `v` (doubling is exact; past the last bucket `2 last + 1`, the outer half).
        let half = |v: f64, last: f64, at: u32| index(v * 2.0, 2.0 * last + 1.0) - 2 * at;
        let right = half((p.x - self.origin.x) * self.per.x, self.last.x, column);
        let upper = half((p.y - self.origin.y) * self.per.y, self.last.y, row);
        (4 * column + 2 * upper + right, row)
    }

    /// Whether the AVX2 loops can run (the CPU has AVX2, and the last column and row fit the
    /// i32 of its truncation).
    fn vectors(&self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            // The keys, up to `4 last + 3`, fit the vectors' i32.
            self.last.max_element() < (i32::MAX / 4 - 1) as f64
                && std::arch::is_x86_feature_detected!("avx2")
        }
        #[cfg(not(target_arch = "x86_64"))]
        false
    }

    /// Adds one to `rows[row]` for each position, and returns the largest absolute
    /// coordinate (0 for none; NaN skipped).
    pub fn count_rows(&self, positions: &[DVec2], rows: &mut [u32]) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if self.vectors() {
            // SAFETY: the CPU has AVX2 (`vectors`).
            return unsafe { self.count_rows_avx2(positions, rows) };
        }
        count_rows_plain(self, positions, rows, 0.0)
    }

    /// Calls `visit(k, p, key, row)` for each position `p` of `positions`, `k` its index
    /// there, in order, with its [`BucketMap::key`].
    pub fn each(&self, positions: &[DVec2], visit: impl FnMut(usize, &DVec2, u32, u32)) {
        #[cfg(target_arch = "x86_64")]
        if self.vectors() {
            // SAFETY: the CPU has AVX2 (`vectors`).
            return unsafe {
                if self.quarters {
                    self.each_avx2::<true>(positions, visit)
                } else {
                    self.each_avx2::<false>(positions, visit)
                }
            };
        }
        each_plain(self, positions, 0, visit);
    }

    /// [`BucketMap::count_rows`] four positions a step.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn count_rows_avx2(&self, positions: &[DVec2], rows: &mut [u32]) -> f64 {
        use std::arch::x86_64::*;
        let quads = positions.len() / 4;
        let at = positions.as_ptr().cast::<f64>();
        let sign = _mm256_set1_pd(-0.0);
        let mut largest = _mm256_setzero_pd();
        let mut r = [0i32; 4];
        for q in 0..quads {
            // SAFETY: positions `4q..4q + 4` are within the slice (`q < quads`), eight f64
            // (`DVec2` is two f64, unpadded); `r` is four i32.
            unsafe {
                let a = _mm256_loadu_pd(at.add(8 * q));
                let b = _mm256_loadu_pd(at.add(8 * q + 4));
                // `max` returns its second operand for NaN: the plain loop's skip.
                largest = _mm256_max_pd(_mm256_andnot_pd(sign, a), largest);
                largest = _mm256_max_pd(_mm256_andnot_pd(sign, b), largest);
                // The y of positions 0, 2, 1, 3: the order does not matter to a count.
                let y = _mm256_unpackhi_pd(a, b);
                let row = keys(y, self.origin.y, self.per.y, self.last.y);
                _mm_storeu_si128(r.as_mut_ptr().cast::<__m128i>(), row);
            }
            for &row in &r {
                rows[row as usize] += 1;
            }
        }
        let mut lanes = [0.0f64; 4];
        // SAFETY: four f64.
        unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), largest) };
        let top = lanes.iter().fold(0.0f64, |m, &v| if v > m { v } else { m });
        count_rows_plain(self, &positions[4 * quads..], rows, top)
    }

    /// [`BucketMap::each`] with the keys four positions a step.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn each_avx2<const QUARTERS: bool>(
        &self,
        positions: &[DVec2],
        mut visit: impl FnMut(usize, &DVec2, u32, u32),
    ) {
        use std::arch::x86_64::*;
        let quads = positions.len() / 4;
        let at = positions.as_ptr().cast::<f64>();
        let (mut c, mut r) = ([0i32; 4], [0i32; 4]);
        for q in 0..quads {
            // SAFETY: as in `count_rows_avx2`.
            unsafe {
                let a = _mm256_loadu_pd(at.add(8 * q));
                let b = _mm256_loadu_pd(at.add(8 * q + 4));
                // Positions 0, 2, 1, 3 of the four, in lanes 0 to 3.
                let x = _mm256_unpacklo_pd(a, b);
                let y = _mm256_unpackhi_pd(a, b);
                let col = keys(x, self.origin.x, self.per.x, self.last.x);
                let row = keys(y, self.origin.y, self.per.y, self.last.y);
                let col = if QUARTERS {
                    // As `key`: the halves from `floor(2 v)` (`v` times two is `(p - o)`
                    // times `2 per`, bit for bit), less twice the bucket.
                    let (px, py) = (2.0 * self.per.x, 2.0 * self.per.y);
                    let (lx, ly) = (2.0 * self.last.x + 1.0, 2.0 * self.last.y + 1.0);
                    let right =
                        _mm_sub_epi32(keys(x, self.origin.x, px, lx), _mm_slli_epi32::<1>(col));
                    let upper =
                        _mm_sub_epi32(keys(y, self.origin.y, py, ly), _mm_slli_epi32::<1>(row));
                    let quarter = _mm_add_epi32(_mm_slli_epi32::<1>(upper), right);
                    _mm_add_epi32(_mm_slli_epi32::<2>(col), quarter)
                } else {
                    col
                };
                _mm_storeu_si128(c.as_mut_ptr().cast::<__m128i>(), col);
                _mm_storeu_si128(r.as_mut_ptr().cast::<__m128i>(), row);
            }
            for (k, lane) in [0, 2, 1, 3].into_iter().enumerate() {
                let i = 4 * q + k;
                visit(i, &positions[i], c[lane] as u32, r[lane] as u32);
            }
        }
        each_plain(self, &positions[4 * quads..], 4 * quads, visit);
    }
}

/// Four coordinates' keys, [`index`]`((v - origin) * per, last)` each, as i32.
///
/// # Safety
/// The CPU must support AVX2; `last` must be below `i32::MAX`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn keys(
    v: std::arch::x86_64::__m256d,
    origin: f64,
    per: f64,
    last: f64,
) -> std::arch::x86_64::__m128i {
    use std::arch::x86_64::*;
    let v = _mm256_mul_pd(
        _mm256_sub_pd(v, _mm256_set1_pd(origin)),
        _mm256_set1_pd(per),
    );
    // `max(v, 0)` is 0 for NaN (the second operand) and for -0, as `v > 0.0` decides;
    // `min(v, last)` is `last` unless `v < last`.
    let v = _mm256_min_pd(_mm256_max_pd(v, _mm256_setzero_pd()), _mm256_set1_pd(last));
    _mm256_cvttpd_epi32(v)
}

/// [`BucketMap::count_rows`] one position at a time, from the largest `top` so far.
fn count_rows_plain(map: &BucketMap, positions: &[DVec2], rows: &mut [u32], top: f64) -> f64 {
    let mut largest = top;
    for p in positions {
        rows[index((p.y - map.origin.y) * map.per.y, map.last.y) as usize] += 1;
        // Plain compares (`maxsd`), not `f64::max`'s NaN handling: both skip NaN.
        let (x, y) = (p.x.abs(), p.y.abs());
        largest = if x > largest { x } else { largest };
        largest = if y > largest { y } else { largest };
    }
    largest
}

/// [`BucketMap::each`] one position at a time, `first` the index of `positions[0]`.
fn each_plain(
    map: &BucketMap,
    positions: &[DVec2],
    first: usize,
    mut visit: impl FnMut(usize, &DVec2, u32, u32),
) {
    for (k, p) in positions.iter().enumerate() {
        let (key, row) = map.key(p);
        visit(first + k, p, key, row);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Coordinates on and around bucket edges, outside the grid, NaN, infinite and -0, in
    /// every position of a group of four and a tail: the vector loops give the plain keys,
    /// row counts and largest coordinate.
    #[test]
    fn vector_keys_equal_the_plain_ones() {
        let plain = BucketMap {
            origin: DVec2::new(-1.5, 2.0),
            per: DVec2::new(1.0 / 0.7, 3.0),
            last: DVec2::new(19.0, 40.0),
            quarters: false,
        };
        let mut values = vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -0.0,
            0.0,
            -1.5,
            2.0,
            1e300,
            -1e300,
        ];
        for k in -30..80 {
            let edge = k as f64 * 0.7 - 1.5;
            values.extend([edge, edge.next_up(), edge.next_down(), 2.0 + k as f64 / 3.0]);
        }
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            values[(s % values.len() as u64) as usize]
        };
        for (n, map) in [0, 1, 3, 4, 5, 8, 1001].into_iter().flat_map(|n| {
            let quartered = BucketMap {
                quarters: true,
                ..plain
            };
            [(n, plain), (n, quartered)]
        }) {
            let positions: Vec<DVec2> = (0..n).map(|_| DVec2::new(next(), next())).collect();
            let mut want = Vec::new();
            each_plain(&map, &positions, 0, |k, p, c, r| want.push((k, *p, c, r)));
            let mut got = Vec::new();
            map.each(&positions, |k, p, c, r| got.push((k, *p, c, r)));
            assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(&want) {
                assert_eq!((g.0, g.2, g.3), (w.0, w.2, w.3), "n {n}: {:?}", w.1);
                let bits = |p: DVec2| (p.x.to_bits(), p.y.to_bits());
                assert_eq!(
                    bits(g.1),
                    bits(positions[g.0]),
                    "n {n}: the position visited"
                );
            }
            for (_, p, key, row) in &got {
                // The key is the column (times four, plus the quarter) of `of`.
                let (column, r) = map.of(p);
                assert_eq!(*row, r);
                let split = if map.quarters { 4 } else { 1 };
                assert_eq!(key / split, column, "{p}");
                if map.quarters {
                    // The quarter by the halves' own compares, where `p` is clearly inside.
                    let v = (*p - map.origin) * map.per;
                    if v.is_finite() && v.cmpge(DVec2::ZERO).all() && v.cmplt(map.last).all() {
                        let half = |v: f64| (v.fract() >= 0.5) as u32;
                        assert_eq!(key % 4, 2 * half(v.y) + half(v.x), "{p}");
                    }
                }
            }
            let (mut a, mut b) = (vec![0u32; 41], vec![0u32; 41]);
            let top = count_rows_plain(&map, &positions, &mut a, 0.0);
            assert_eq!(map.count_rows(&positions, &mut b).to_bits(), top.to_bits());
            assert_eq!(a, b, "n {n}: row counts");
        }
    }
}
