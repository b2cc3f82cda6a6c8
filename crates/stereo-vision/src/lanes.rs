//! `u16` vector lanes for the matchers' explicit kernels: one trait, [`Lanes`], implemented for
//! AVX2 (`__m256i`, 16 lanes) and AVX-512BW (`__m512i`, 32 lanes), so each kernel of `bm` and
//! `sgbm` is written once as an `#[inline(always)]` generic body and instantiated inside a
//! `#[target_feature]` function per width.
//!
//! Each method is exactly the intrinsic (sequence) the hand-written twins used, so an
//! instantiation performs the same operations in the same order as before.
//!
//! # Safety
//! Every method is `unsafe`: the caller must run on a CPU with the implementation's features
//! ([`Avx2`]: AVX2; [`Avx512`]: AVX-512F + AVX-512BW + AVX2), in practice by calling it only from a
//! function compiled with them that was entered after the matching `simd::Level::supported()`
//! check. Pointer arguments must be valid for [`Lanes::N`] `u16` (or `u8`) elements.

use std::arch::x86_64::*;

/// A vector of [`Lanes::N`] `u16` lanes, and the `u8` vector of the same lane count.
pub(crate) trait Lanes {
    /// `N` lanes of `u16`.
    type V: Copy;
    /// `N` lanes of `u8`.
    type B: Copy;
    /// Lanes per vector.
    const N: usize;
    /// Bits per lane in [`Lanes::eq_mask`] / [`Lanes::le_mask`] (AVX2's byte mask has 2).
    const MASK_BITS: usize;

    /// All lanes zero.
    unsafe fn zero() -> Self::V;
    /// All lanes `v`.
    unsafe fn splat(v: u16) -> Self::V;
    /// Unaligned load of `N` values.
    unsafe fn load(p: *const u16) -> Self::V;
    /// Unaligned store of `N` values.
    unsafe fn store(p: *mut u16, v: Self::V);
    /// Wrapping add.
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
    /// Wrapping subtract.
    unsafe fn sub(a: Self::V, b: Self::V) -> Self::V;
    /// Saturating (unsigned) add.
    unsafe fn adds(a: Self::V, b: Self::V) -> Self::V;
    /// Unsigned minimum.
    unsafe fn min(a: Self::V, b: Self::V) -> Self::V;
    /// The smallest lane.
    unsafe fn hmin(v: Self::V) -> u16;
    /// Lanes with `a == b`, [`Lanes::MASK_BITS`] bits per lane (lane 0 lowest).
    unsafe fn eq_mask(a: Self::V, b: Self::V) -> u32;
    /// Lanes with `a <= t` (unsigned), [`Lanes::MASK_BITS`] bits per lane.
    unsafe fn le_mask(a: Self::V, t: Self::V) -> u32;

    /// All `u8` lanes zero.
    unsafe fn zero_u8() -> Self::B;
    /// All `u8` lanes `v`.
    unsafe fn splat_u8(v: u8) -> Self::B;
    /// Unaligned load of `N` bytes.
    unsafe fn load_u8(p: *const u8) -> Self::B;
    /// `|a − b|` per byte.
    unsafe fn absdiff_u8(a: Self::B, b: Self::B) -> Self::B;
    /// Zero-extends the bytes to `u16` lanes.
    unsafe fn widen(b: Self::B) -> Self::V;
}

/// Bit mask, [`Lanes::MASK_BITS`] bits per lane, of the lanes `k − 1 ..= k + 1` inside the chunk of
/// lanes starting at `base` (empty when they lie outside it).
#[inline(always)]
pub(crate) fn near_mask<L: Lanes>(k: usize, base: usize) -> u32 {
    let bits = L::MASK_BITS as i64;
    let pattern: u64 = (1 << (3 * bits)) - 1;
    let sh = bits * (k as i64 - 1 - base as i64);
    let m: u64 = if sh >= 0 {
        if sh < 64 { pattern << sh } else { 0 }
    } else if -sh < 64 {
        pattern >> (-sh)
    } else {
        0
    };
    m as u32
}

/// AVX2: 16 lanes in `__m256i` (bytes in `__m128i`).
pub(crate) struct Avx2;

/// AVX-512BW: 32 lanes in `__m512i` (bytes in `__m256i`).
pub(crate) struct Avx512;

impl Lanes for Avx2 {
    type V = __m256i;
    type B = __m128i;
    const N: usize = 16;
    const MASK_BITS: usize = 2;

    #[inline(always)]
    unsafe fn zero() -> __m256i {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe { _mm256_setzero_si256() }
    }
    #[inline(always)]
    unsafe fn splat(v: u16) -> __m256i {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe { _mm256_set1_epi16(v as i16) }
    }
    #[inline(always)]
    unsafe fn load(p: *const u16) -> __m256i {
        // SAFETY: the caller has AVX2 and `p` is valid for `N` elements (trait contract).
        unsafe { _mm256_loadu_si256(p as *const __m256i) }
    }
    #[inline(always)]
    unsafe fn store(p: *mut u16, v: __m256i) {
        // SAFETY: the caller has AVX2 and `p` is valid for `N` elements (trait contract).
        unsafe { _mm256_storeu_si256(p as *mut __m256i, v) }
    }
    #[inline(always)]
    unsafe fn add(a: __m256i, b: __m256i) -> __m256i {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe { _mm256_add_epi16(a, b) }
    }
    #[inline(always)]
    unsafe fn sub(a: __m256i, b: __m256i) -> __m256i {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe { _mm256_sub_epi16(a, b) }
    }
    #[inline(always)]
    unsafe fn adds(a: __m256i, b: __m256i) -> __m256i {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe { _mm256_adds_epu16(a, b) }
    }
    #[inline(always)]
    unsafe fn min(a: __m256i, b: __m256i) -> __m256i {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe { _mm256_min_epu16(a, b) }
    }
    #[inline(always)]
    unsafe fn hmin(v: __m256i) -> u16 {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe {
            let m = _mm_min_epu16(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v));
            (_mm_cvtsi128_si32(_mm_minpos_epu16(m)) & 0xFFFF) as u16
        }
    }
    #[inline(always)]
    unsafe fn eq_mask(a: __m256i, b: __m256i) -> u32 {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe { _mm256_movemask_epi8(_mm256_cmpeq_epi16(a, b)) as u32 }
    }
    #[inline(always)]
    unsafe fn le_mask(a: __m256i, t: __m256i) -> u32 {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe { _mm256_movemask_epi8(_mm256_cmpeq_epi16(_mm256_min_epu16(a, t), a)) as u32 }
    }
    #[inline(always)]
    unsafe fn zero_u8() -> __m128i {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe { _mm_setzero_si128() }
    }
    #[inline(always)]
    unsafe fn splat_u8(v: u8) -> __m128i {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe { _mm_set1_epi8(v as i8) }
    }
    #[inline(always)]
    unsafe fn load_u8(p: *const u8) -> __m128i {
        // SAFETY: the caller has AVX2 and `p` is valid for `N` elements (trait contract).
        unsafe { _mm_loadu_si128(p as *const __m128i) }
    }
    #[inline(always)]
    unsafe fn absdiff_u8(a: __m128i, b: __m128i) -> __m128i {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe { _mm_or_si128(_mm_subs_epu8(a, b), _mm_subs_epu8(b, a)) }
    }
    #[inline(always)]
    unsafe fn widen(b: __m128i) -> __m256i {
        // SAFETY: the caller has AVX2 (trait contract); register operands only.
        unsafe { _mm256_cvtepu8_epi16(b) }
    }
}

impl Lanes for Avx512 {
    type V = __m512i;
    type B = __m256i;
    const N: usize = 32;
    const MASK_BITS: usize = 1;

    #[inline(always)]
    unsafe fn zero() -> __m512i {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe { _mm512_setzero_si512() }
    }
    #[inline(always)]
    unsafe fn splat(v: u16) -> __m512i {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe { _mm512_set1_epi16(v as i16) }
    }
    #[inline(always)]
    unsafe fn load(p: *const u16) -> __m512i {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) and `p` is valid for `N` elements (trait contract).
        unsafe { _mm512_loadu_epi16(p as *const i16) }
    }
    #[inline(always)]
    unsafe fn store(p: *mut u16, v: __m512i) {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) and `p` is valid for `N` elements (trait contract).
        unsafe { _mm512_storeu_epi16(p as *mut i16, v) }
    }
    #[inline(always)]
    unsafe fn add(a: __m512i, b: __m512i) -> __m512i {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe { _mm512_add_epi16(a, b) }
    }
    #[inline(always)]
    unsafe fn sub(a: __m512i, b: __m512i) -> __m512i {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe { _mm512_sub_epi16(a, b) }
    }
    #[inline(always)]
    unsafe fn adds(a: __m512i, b: __m512i) -> __m512i {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe { _mm512_adds_epu16(a, b) }
    }
    #[inline(always)]
    unsafe fn min(a: __m512i, b: __m512i) -> __m512i {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe { _mm512_min_epu16(a, b) }
    }
    #[inline(always)]
    unsafe fn hmin(v: __m512i) -> u16 {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe {
            let v = _mm256_min_epu16(_mm512_castsi512_si256(v), _mm512_extracti64x4_epi64::<1>(v));
            let m = _mm_min_epu16(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v));
            (_mm_cvtsi128_si32(_mm_minpos_epu16(m)) & 0xFFFF) as u16
        }
    }
    #[inline(always)]
    unsafe fn eq_mask(a: __m512i, b: __m512i) -> u32 {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe { _mm512_cmpeq_epi16_mask(a, b) }
    }
    #[inline(always)]
    unsafe fn le_mask(a: __m512i, t: __m512i) -> u32 {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe { _mm512_cmple_epu16_mask(a, t) }
    }
    #[inline(always)]
    unsafe fn zero_u8() -> __m256i {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe { _mm256_setzero_si256() }
    }
    #[inline(always)]
    unsafe fn splat_u8(v: u8) -> __m256i {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe { _mm256_set1_epi8(v as i8) }
    }
    #[inline(always)]
    unsafe fn load_u8(p: *const u8) -> __m256i {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) and `p` is valid for `N` elements (trait contract).
        unsafe { _mm256_loadu_si256(p as *const __m256i) }
    }
    #[inline(always)]
    unsafe fn absdiff_u8(a: __m256i, b: __m256i) -> __m256i {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe { _mm256_or_si256(_mm256_subs_epu8(a, b), _mm256_subs_epu8(b, a)) }
    }
    #[inline(always)]
    unsafe fn widen(b: __m256i) -> __m512i {
        // SAFETY: the caller has AVX-512F/BW (and AVX2) (trait contract); register operands only.
        unsafe { _mm512_cvtepu8_epi16(b) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The generic near-lane mask equals the two hand-written ones it replaced.
    #[test]
    fn near_mask_matches_the_width_specific_masks() {
        let avx2 = |k: usize, base: usize| {
            let sh = 2 * (k as i64 - 1 - base as i64);
            let m: u64 = if sh >= 0 {
                if sh < 64 { 0x3F << sh } else { 0 }
            } else if -sh < 64 {
                0x3F >> (-sh)
            } else {
                0
            };
            m as u32
        };
        let avx512 = |k: usize, base: usize| {
            let sh = k as i64 - 1 - base as i64;
            let m: u64 = if sh >= 0 {
                if sh < 64 { 0x7 << sh } else { 0 }
            } else if -sh < 64 {
                0x7 >> (-sh)
            } else {
                0
            };
            m as u32
        };
        for k in 0..160 {
            for base in (0..160).step_by(16) {
                assert_eq!(near_mask::<Avx2>(k, base), avx2(k, base), "avx2 k {k} base {base}");
                assert_eq!(near_mask::<Avx512>(k, base), avx512(k, base), "avx512 k {k} base {base}");
            }
        }
    }
}
