//! The strided broadcast kernel `gemm_bc`: `C (+)= op(A) · B` with `B`'s rows contiguous and no
//! packing, for the small and medium products of the LSTM and the Linear backward pass. AVX-512
//! intrinsics (tiles of up to 6 rows × 64 columns in registers) or the portable code (4 × 16 tiles),
//! which [`simd::multiversion!`] also compiles for AVX2 + FMA; every level gives the same bits.

#![allow(clippy::needless_range_loop)] // index loops over several parallel buffers read best here

use super::Strided;
use simd::Level;

/// `C[m, n] (+)= op(A) · B[k, n]`: `op(A)` is `A[m, k]` (`ta == false`, `a[i·lda + p]`) or `A[k, m]ᵀ`
/// (`ta == true`, `a[p·lda + i]`); `B` is `b[p·ldb + j]`, `C` is `c[i·ldc + j]`. Each output is summed
/// over `p = 0..k` in order with fused multiply-adds from zero, then stored (`accumulate == false`)
/// or added to `C`; every [`Level`] gives bit-identical results. No packing: meant for the small and
/// medium products of the LSTM and the Linear backward pass, where `B`'s rows are already contiguous.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_bc(
    m: usize,
    n: usize,
    k: usize,
    a: Strided<'_>,
    ta: bool,
    b: Strided<'_>,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    gemm_bc_at(simd::level(), m, n, k, a, ta, b, c, ldc, accumulate)
}

/// [`gemm_bc`] at a given [`Level`] (the portable code if the CPU lacks it).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_bc_at(
    lv: Level,
    m: usize,
    n: usize,
    k: usize,
    a: Strided<'_>,
    ta: bool,
    b: Strided<'_>,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    // Bounds, once: every index the kernels touch is below these.
    let a_need = if ta { (k.max(1) - 1) * a.ld + m } else { (m - 1) * a.ld + k };
    assert!(k == 0 || a.data.len() >= a_need, "gemm_bc: a too short");
    assert!(k == 0 || b.data.len() >= (k - 1) * b.ld + n, "gemm_bc: b too short");
    assert!(c.len() >= (m - 1) * ldc + n, "gemm_bc: c too short");
    assert!(ta || a.ld >= k);
    assert!(!ta || a.ld >= m);
    assert!(b.ld >= n && ldc >= n);
    #[cfg(target_arch = "x86_64")]
    if lv == Level::Avx512 && lv.supported() {
        // SAFETY: `supported()` just checked that the CPU has AVX-512F (with VL, DQ, BW), the
        // feature `avx512::gemm` enables; the asserts above bound every index of `a`, `b` and `c`
        // it touches (`m` rows, `n` columns, `k` inner steps at the given strides).
        unsafe {
            if ta {
                avx512::gemm::<true>(m, n, k, a.data, a.ld, b.data, b.ld, c, ldc, accumulate)
            } else {
                avx512::gemm::<false>(m, n, k, a.data, a.ld, b.data, b.ld, c, ldc, accumulate)
            }
        }
        return;
    }
    portable_at(lv, m, n, k, a, ta, b, c, ldc, accumulate)
}

simd::multiversion! {
    /// The portable form of [`gemm_bc`] (bounds checked by the slicing; see [`gemm_bc_at`]).
    #[allow(dead_code)]
    fn portable / portable_at(
        m: usize,
        n: usize,
        k: usize,
        a: Strided<'_>,
        ta: bool,
        b: Strided<'_>,
        c: &mut [f32],
        ldc: usize,
        accumulate: bool,
    ) {
        if ta {
            portable_t::<true>(m, n, k, a, b, c, ldc, accumulate)
        } else {
            portable_t::<false>(m, n, k, a, b, c, ldc, accumulate)
        }
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn portable_t<const TA: bool>(
    m: usize,
    n: usize,
    k: usize,
    a: Strided<'_>,
    b: Strided<'_>,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    const R: usize = 4;
    const W: usize = 16;
    let (ad, lda, bd, ldb) = (a.data, a.ld, b.data, b.ld);
    let at = |i: usize, p: usize| if TA { ad[p * lda + i] } else { ad[i * lda + p] };
    let mut i0 = 0;
    while i0 < m {
        let rows = R.min(m - i0);
        let mut j0 = 0;
        while j0 < n {
            let cols = W.min(n - j0);
            if rows == R && cols == W {
                // Full tile: fixed-size accumulators the compiler keeps in vector registers.
                let mut acc = [[0.0f32; W]; R];
                for p in 0..k {
                    let brow: &[f32; W] = bd[p * ldb + j0..p * ldb + j0 + W].try_into().unwrap_or(&[0.0; W]);
                    for (r, accr) in acc.iter_mut().enumerate() {
                        let av = at(i0 + r, p);
                        for q in 0..W {
                            accr[q] = av.mul_add(brow[q], accr[q]);
                        }
                    }
                }
                for (r, accr) in acc.iter().enumerate() {
                    let crow: &mut [f32; W] =
                        (&mut c[(i0 + r) * ldc + j0..(i0 + r) * ldc + j0 + W]).try_into().expect("W columns");
                    if accumulate {
                        for q in 0..W {
                            crow[q] += accr[q];
                        }
                    } else {
                        *crow = *accr;
                    }
                }
            } else {
                for r in 0..rows {
                    let mut acc = [0.0f32; W];
                    for p in 0..k {
                        let brow = &bd[p * ldb + j0..p * ldb + j0 + cols];
                        let av = at(i0 + r, p);
                        for (q, &bv) in brow.iter().enumerate() {
                            acc[q] = av.mul_add(bv, acc[q]);
                        }
                    }
                    let crow = &mut c[(i0 + r) * ldc + j0..(i0 + r) * ldc + j0 + cols];
                    if accumulate {
                        for (cv, &s) in crow.iter_mut().zip(&acc) {
                            *cv += s;
                        }
                    } else {
                        crow.copy_from_slice(&acc[..cols]);
                    }
                }
            }
            j0 += cols;
        }
        i0 += rows;
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    /// Register tile of `R` rows × `V` vectors of 16 columns; the last vector is masked by `mask`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn tile<const TA: bool, const R: usize, const V: usize>(
        k: usize,
        a: *const f32,
        lda: usize,
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        mask: __mmask16,
        accumulate: bool,
    ) {
        // SAFETY: the caller runs with AVX-512F enabled and guarantees that rows `0..R` of A and C,
        // `k` inner steps of A and B and columns `0..16·(V−1) + popcount(mask)` of B and C are in
        // bounds; the masked loads and stores never touch the lanes past them.
        unsafe {
            let mut acc = [[_mm512_setzero_ps(); V]; R];
            for p in 0..k {
                let brow = b.add(p * ldb);
                let mut bv = [_mm512_setzero_ps(); V];
                for v in 0..V {
                    bv[v] = if v + 1 == V {
                        _mm512_maskz_loadu_ps(mask, brow.add(16 * v))
                    } else {
                        _mm512_loadu_ps(brow.add(16 * v))
                    };
                }
                for r in 0..R {
                    let av = _mm512_set1_ps(if TA { *a.add(p * lda + r) } else { *a.add(r * lda + p) });
                    for v in 0..V {
                        acc[r][v] = _mm512_fmadd_ps(av, bv[v], acc[r][v]);
                    }
                }
            }
            for r in 0..R {
                let crow = c.add(r * ldc);
                for v in 0..V {
                    let m = if v + 1 == V { mask } else { 0xffff };
                    let mut s = acc[r][v];
                    if accumulate {
                        s = _mm512_add_ps(_mm512_maskz_loadu_ps(m, crow.add(16 * v)), s);
                    }
                    _mm512_mask_storeu_ps(crow.add(16 * v), m, s);
                }
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    unsafe fn rows<const TA: bool, const R: usize>(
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
        // SAFETY: AVX-512F is enabled by the caller; each block starts at `j0 < n` and covers
        // `width = min(n − j0, 64)` columns (its mask covers the last `width − 16·(nv − 1)`), so the
        // bounds `tile` needs follow from the caller's (`R` rows, `n` columns, `k` steps in bounds).
        unsafe {
            let mut j0 = 0;
            while j0 < n {
                let width = (n - j0).min(64);
                let nv = width.div_ceil(16);
                let last = width - 16 * (nv - 1);
                let mask: __mmask16 = if last == 16 { 0xffff } else { (1u16 << last) - 1 };
                let (bj, cj) = (b.add(j0), c.add(j0));
                match nv {
                    4 => tile::<TA, R, 4>(k, a, lda, bj, ldb, cj, ldc, mask, accumulate),
                    3 => tile::<TA, R, 3>(k, a, lda, bj, ldb, cj, ldc, mask, accumulate),
                    2 => tile::<TA, R, 2>(k, a, lda, bj, ldb, cj, ldc, mask, accumulate),
                    _ => tile::<TA, R, 1>(k, a, lda, bj, ldb, cj, ldc, mask, accumulate),
                }
                j0 += width;
            }
        }
    }

    /// See [`super::gemm_bc`].
    ///
    /// # Safety
    ///
    /// The CPU has AVX-512F; `a`, `b` and `c` hold every index of the product (as `gemm_bc_at`
    /// asserts).
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn gemm<const TA: bool>(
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
        debug_assert!(m > 0 && n > 0 && lda >= if TA { m } else { k } && ldb >= n && ldc >= n);
        debug_assert!(k == 0 || a.len() >= if TA { (k - 1) * lda + m } else { (m - 1) * lda + k });
        debug_assert!(k == 0 || b.len() >= (k - 1) * ldb + n);
        debug_assert!(c.len() >= (m - 1) * ldc + n);
        let (a, b, c) = (a.as_ptr(), b.as_ptr(), c.as_mut_ptr());
        let mut i0 = 0;
        // SAFETY: this function enables AVX-512F; each stripe starts at row `i0 < m` and has
        // `r = min(m − i0, 6)` rows, so with the slice lengths the caller guarantees every row,
        // column and inner step `rows` touches is inside `a`, `b` and `c`.
        unsafe {
            while i0 < m {
                let r = (m - i0).min(6);
                let ai = if TA { a.add(i0) } else { a.add(i0 * lda) };
                let ci = c.add(i0 * ldc);
                match r {
                    6 => rows::<TA, 6>(n, k, ai, lda, b, ldb, ci, ldc, accumulate),
                    5 => rows::<TA, 5>(n, k, ai, lda, b, ldb, ci, ldc, accumulate),
                    4 => rows::<TA, 4>(n, k, ai, lda, b, ldb, ci, ldc, accumulate),
                    3 => rows::<TA, 3>(n, k, ai, lda, b, ldb, ci, ldc, accumulate),
                    2 => rows::<TA, 2>(n, k, ai, lda, b, ldb, ci, ldc, accumulate),
                    _ => rows::<TA, 1>(n, k, ai, lda, b, ldb, ci, ldc, accumulate),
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
    fn gemm_bc_levels_agree_bitwise_and_match_f64() {
        let mut seed = 5u64;
        for &(m, n, k) in
            &[(1, 1, 1), (3, 5, 7), (4, 16, 3), (7, 64, 24), (96, 64, 24), (9, 130, 33), (5, 17, 0)]
        {
            for ta in [false, true] {
                for accumulate in [false, true] {
                    let (lda, ldb, ldc) = (if ta { m + 2 } else { k + 3 }, n + 5, n + 1);
                    let a: Vec<f32> =
                        (0..(if ta { k.max(1) * lda } else { m * lda })).map(|_| lcg(&mut seed)).collect();
                    let b: Vec<f32> = (0..k.max(1) * ldb).map(|_| lcg(&mut seed)).collect();
                    let c0: Vec<f32> = (0..m * ldc).map(|_| lcg(&mut seed)).collect();
                    let mut want = c0.clone();
                    for i in 0..m {
                        for j in 0..n {
                            let mut s = 0.0f64;
                            for p in 0..k {
                                let av = if ta { a[p * lda + i] } else { a[i * lda + p] };
                                s += av as f64 * b[p * ldb + j] as f64;
                            }
                            let base = if accumulate { c0[i * ldc + j] as f64 } else { 0.0 };
                            want[i * ldc + j] = (base + s) as f32;
                        }
                    }
                    let mut first: Option<Vec<f32>> = None;
                    for lv in portable_first() {
                        let mut c = c0.clone();
                        gemm_bc_at(
                            lv,
                            m,
                            n,
                            k,
                            Strided { data: &a, ld: lda },
                            ta,
                            Strided { data: &b, ld: ldb },
                            &mut c,
                            ldc,
                            accumulate,
                        );
                        for (x, y) in c.iter().zip(&want) {
                            assert!(
                                (x - y).abs() <= 1e-5 * (1.0 + y.abs()),
                                "{lv:?} {m}x{n}x{k}: {x} vs {y}"
                            );
                        }
                        match &first {
                            None => first = Some(c),
                            Some(f) => assert!(
                                f.iter().zip(&c).all(|(x, y)| x.to_bits() == y.to_bits()),
                                "{lv:?} differs from the portable level at {m}x{n}x{k} ta={ta}"
                            ),
                        }
                    }
                }
            }
        }
    }
}
