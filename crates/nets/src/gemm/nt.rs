//! The dot-product kernel `gemm_nt`: `C (+)= A · Bᵀ` with both operands' rows running along `k`
//! and no packing, for the LSTM weight gradients. Sixteen partial sums per output, added pairwise:
//! AVX-512 intrinsics (4 × 4 outputs per tile) or the portable code, which
//! [`simd::multiversion!`] also compiles for AVX2 + FMA; every level gives the same bits.

#![allow(clippy::needless_range_loop)] // index loops over several parallel buffers read best here

use super::Strided;
use simd::Level;

/// `C[m, n] (+)= A[m, k] · B[n, k]ᵀ` with `A` = `a[i·lda + p]`, `B` = `b[j·ldb + p]`, `C` =
/// `c[i·ldc + j]`. Each output is summed in sixteen lanes (lane `l` takes `p ≡ l mod 16`, in order,
/// with fused multiply-adds from zero; lanes past `k` add `0·0`), the lanes are added pairwise
/// (`l + 8`, `l + 4`, `l + 2`, `l + 1`), and the sum is stored or added to `C`; every [`Level`] gives
/// bit-identical results. For `k` of a few dozen and more (Linear forward, LSTM weight gradients).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_nt(
    m: usize,
    n: usize,
    k: usize,
    a: Strided<'_>,
    b: Strided<'_>,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    gemm_nt_at(simd::level(), m, n, k, a, b, c, ldc, accumulate)
}

/// [`gemm_nt`] at a given [`Level`] (the portable code if the CPU lacks it).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_nt_at(
    lv: Level,
    m: usize,
    n: usize,
    k: usize,
    a: Strided<'_>,
    b: Strided<'_>,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(a.ld >= k && b.ld >= k && ldc >= n, "gemm_nt: strides");
    assert!(a.data.len() >= (m - 1) * a.ld + k, "gemm_nt: a too short");
    assert!(b.data.len() >= (n - 1) * b.ld + k, "gemm_nt: b too short");
    assert!(c.len() >= (m - 1) * ldc + n, "gemm_nt: c too short");
    #[cfg(target_arch = "x86_64")]
    if lv == Level::Avx512 && lv.supported() {
        // SAFETY: `supported()` just checked that the CPU has AVX-512F and DQ (with VL, BW), the
        // features `avx512::gemm_nt` enables; the asserts above bound every index of `a`, `b` and
        // `c` it touches (`m` rows of A, `n` rows of B, `k` values each, `m × n` outputs).
        unsafe { avx512::gemm_nt(m, n, k, a.data, a.ld, b.data, b.ld, c, ldc, accumulate) };
        return;
    }
    portable_at(lv, m, n, k, a, b, c, ldc, accumulate)
}

simd::multiversion! {
    /// The portable form of [`gemm_nt`] (bounds checked by the slicing; see [`gemm_nt_at`]).
    #[allow(dead_code)]
    fn portable / portable_at(
        m: usize,
        n: usize,
        k: usize,
        a: Strided<'_>,
        b: Strided<'_>,
        c: &mut [f32],
        ldc: usize,
        accumulate: bool,
    ) {
        let full = k / 16 * 16;
        for i in 0..m {
            let arow = &a.data[i * a.ld..i * a.ld + k];
            for j in 0..n {
                let brow = &b.data[j * b.ld..j * b.ld + k];
                let mut lanes = [0.0f32; 16];
                for (ach, bch) in arow[..full].chunks_exact(16).zip(brow[..full].chunks_exact(16)) {
                    for l in 0..16 {
                        lanes[l] = ach[l].mul_add(bch[l], lanes[l]);
                    }
                }
                if full < k {
                    for l in 0..16 {
                        let (av, bv) = if full + l < k { (arow[full + l], brow[full + l]) } else { (0.0, 0.0) };
                        lanes[l] = av.mul_add(bv, lanes[l]);
                    }
                }
                let mut w = 8;
                while w > 0 {
                    for l in 0..w {
                        lanes[l] += lanes[l + w];
                    }
                    w /= 2;
                }
                let cv = &mut c[i * ldc + j];
                if accumulate {
                    *cv += lanes[0];
                } else {
                    *cv = lanes[0];
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    /// Sum of the sixteen lanes: `l + 8`, `l + 4`, `l + 2`, `l + 1` (as the portable code).
    #[inline(always)]
    unsafe fn hsum(v: __m512) -> f32 {
        // SAFETY: register-only operations, run where the caller enables AVX-512F and DQ.
        unsafe {
            let s8 = _mm256_add_ps(_mm512_castps512_ps256(v), _mm512_extractf32x8_ps::<1>(v));
            let s4 = _mm_add_ps(_mm256_castps256_ps128(s8), _mm256_extractf128_ps::<1>(s8));
            let s2 = _mm_add_ps(s4, _mm_movehl_ps(s4, s4));
            _mm_cvtss_f32(_mm_add_ss(s2, _mm_shuffle_ps::<1>(s2, s2)))
        }
    }

    /// `R × S` outputs of [`super::gemm_nt`].
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn nt_tile<const R: usize, const S: usize>(
        k: usize,
        a: *const f32,
        lda: usize,
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        accumulate: bool,
    ) {
        // SAFETY: the caller enables AVX-512F/DQ and guarantees that rows `0..R` of A and C, rows
        // `0..S` of B and their first `k` values are in bounds; whole vectors are read only below
        // `k / 16 · 16`, the tail with a mask of the `k − full` remaining lanes.
        unsafe {
            let mut acc = [[_mm512_setzero_ps(); S]; R];
            let full = k / 16 * 16;
            let mut p = 0;
            while p < full {
                let mut bv = [_mm512_setzero_ps(); S];
                for s in 0..S {
                    bv[s] = _mm512_loadu_ps(b.add(s * ldb + p));
                }
                for r in 0..R {
                    let av = _mm512_loadu_ps(a.add(r * lda + p));
                    for s in 0..S {
                        acc[r][s] = _mm512_fmadd_ps(av, bv[s], acc[r][s]);
                    }
                }
                p += 16;
            }
            if full < k {
                let mask: __mmask16 = (1u16 << (k - full)) - 1;
                let mut bv = [_mm512_setzero_ps(); S];
                for s in 0..S {
                    bv[s] = _mm512_maskz_loadu_ps(mask, b.add(s * ldb + p));
                }
                for r in 0..R {
                    let av = _mm512_maskz_loadu_ps(mask, a.add(r * lda + p));
                    for s in 0..S {
                        acc[r][s] = _mm512_fmadd_ps(av, bv[s], acc[r][s]);
                    }
                }
            }
            for r in 0..R {
                for s in 0..S {
                    let v = hsum(acc[r][s]);
                    let cp = c.add(r * ldc + s);
                    *cp = if accumulate { *cp + v } else { v };
                }
            }
        }
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn nt_rows<const R: usize>(
        n: usize,
        k: usize,
        a: *const f32,
        lda: usize,
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        accumulate: bool,
    ) {
        // SAFETY: AVX-512F/DQ are enabled by the caller; each block of `s = min(n − j0, 4)` rows
        // of B starts at `j0 < n`, so `nt_tile`'s bounds follow from the caller's (`R` rows of A and
        // C, `n` rows of B, `k` values each).
        unsafe {
            let mut j0 = 0;
            while j0 < n {
                let s = (n - j0).min(4);
                let (bj, cj) = (b.add(j0 * ldb), c.add(j0));
                match s {
                    4 => nt_tile::<R, 4>(k, a, lda, bj, ldb, cj, ldc, accumulate),
                    3 => nt_tile::<R, 3>(k, a, lda, bj, ldb, cj, ldc, accumulate),
                    2 => nt_tile::<R, 2>(k, a, lda, bj, ldb, cj, ldc, accumulate),
                    _ => nt_tile::<R, 1>(k, a, lda, bj, ldb, cj, ldc, accumulate),
                }
                j0 += s;
            }
        }
    }

    /// See [`super::gemm_nt`].
    ///
    /// # Safety
    ///
    /// The CPU has AVX-512F and DQ; `a`, `b` and `c` hold every index of the product (as
    /// `gemm_nt_at` asserts).
    #[target_feature(enable = "avx512f,avx512dq,avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn gemm_nt(
        m: usize,
        n: usize,
        k: usize,
        a: &[f32],
        lda: usize,
        b: &[f32],
        ldb: usize,
        c: &mut [f32],
        ldc: usize,
        accumulate: bool,
    ) {
        debug_assert!(m > 0 && n > 0 && lda >= k && ldb >= k && ldc >= n);
        debug_assert!(a.len() >= (m - 1) * lda + k && b.len() >= (n - 1) * ldb + k);
        debug_assert!(c.len() >= (m - 1) * ldc + n);
        let (a, b, c) = (a.as_ptr(), b.as_ptr(), c.as_mut_ptr());
        // SAFETY: this function enables AVX-512F/DQ; each stripe starts at row `i0 < m` with
        // `r = min(m − i0, 4)` rows, so with the slice lengths the caller guarantees every value
        // `nt_rows` reads or writes is inside `a`, `b` and `c`.
        unsafe {
            let mut i0 = 0;
            while i0 < m {
                let r = (m - i0).min(4);
                let (ai, ci) = (a.add(i0 * lda), c.add(i0 * ldc));
                match r {
                    4 => nt_rows::<4>(n, k, ai, lda, b, ldb, ci, ldc, accumulate),
                    3 => nt_rows::<3>(n, k, ai, lda, b, ldb, ci, ldc, accumulate),
                    2 => nt_rows::<2>(n, k, ai, lda, b, ldb, ci, ldc, accumulate),
                    _ => nt_rows::<1>(n, k, ai, lda, b, ldb, ci, ldc, accumulate),
                }
                i0 += r;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gemm::lcg;

    /// The portable level, then every level of this CPU (best first): the first result is the
    /// reference the others must match bit for bit.
    fn portable_first() -> Vec<Level> {
        std::iter::once(Level::Portable).chain(simd::levels()).collect()
    }

    #[test]
    fn gemm_nt_levels_agree_bitwise_and_match_f64() {
        let mut seed = 9u64;
        for &(m, n, k) in
            &[(1, 1, 1), (3, 5, 7), (4, 4, 16), (7, 6, 40), (96, 25, 64), (9, 13, 257), (5, 3, 0)]
        {
            for accumulate in [false, true] {
                let (lda, ldb, ldc) = (k + 3, k + 1, n + 2);
                let a: Vec<f32> = (0..m * lda).map(|_| lcg(&mut seed)).collect();
                let b: Vec<f32> = (0..n * ldb).map(|_| lcg(&mut seed)).collect();
                let c0: Vec<f32> = (0..m * ldc).map(|_| lcg(&mut seed)).collect();
                let mut first: Option<Vec<f32>> = None;
                for lv in portable_first() {
                    let mut c = c0.clone();
                    let (sa, sb) = (Strided { data: &a, ld: lda }, Strided { data: &b, ld: ldb });
                    gemm_nt_at(lv, m, n, k, sa, sb, &mut c, ldc, accumulate);
                    for i in 0..m {
                        for j in 0..n {
                            let s: f64 = (0..k).map(|p| a[i * lda + p] as f64 * b[j * ldb + p] as f64).sum();
                            let want = s + if accumulate { c0[i * ldc + j] as f64 } else { 0.0 };
                            let got = c[i * ldc + j] as f64;
                            assert!((got - want).abs() <= 1e-5 * (1.0 + want.abs()), "{lv:?} {m}x{n}x{k}");
                        }
                    }
                    match &first {
                        None => first = Some(c),
                        Some(f) => assert!(
                            f.iter().zip(&c).all(|(x, y)| x.to_bits() == y.to_bits()),
                            "{lv:?} differs from the portable level at {m}x{n}x{k}"
                        ),
                    }
                }
            }
        }
    }
}
