//! The AVX2 + FMA width of the packed kernel (`pk`): 8-lane vectors, 6-row × 16-column register
//! tiles (12 accumulators), the edges through a small buffer, and the panel copy (a transposed `B`
//! through in-register 8 × 8 transposes, the edges element by element).

use super::pk::{Lanes, PkRaw, drive};
use std::arch::x86_64::*;

/// Panel width (columns of `B` per panel).
const PW: usize = 16;

/// The AVX2 + FMA lanes of the packed kernel.
pub(super) struct Avx2;

impl Lanes for Avx2 {
    type V = __m256;
    const N: usize = 8;
    const ROWS: usize = 6;
    const ALIGN: usize = 32;

    #[inline(always)]
    unsafe fn zero() -> __m256 {
        // SAFETY: register-only; the caller enables AVX (the trait's contract).
        unsafe { _mm256_setzero_ps() }
    }

    #[inline(always)]
    unsafe fn load_panel(p: *const f32) -> __m256 {
        // SAFETY: the caller enables AVX and passes 8 readable values at a 32-byte boundary (the
        // panel is aligned to `ALIGN` and its rows are whole vectors).
        unsafe { _mm256_load_ps(p) }
    }

    #[inline(always)]
    unsafe fn splat(p: *const f32) -> __m256 {
        // SAFETY: the caller enables AVX and passes a readable value.
        unsafe { _mm256_broadcast_ss(&*p) }
    }

    #[inline(always)]
    unsafe fn fmadd(a: __m256, b: __m256, c: __m256) -> __m256 {
        // SAFETY: register-only; the caller enables FMA.
        unsafe { _mm256_fmadd_ps(a, b, c) }
    }

    #[inline(always)]
    unsafe fn add(a: __m256, b: __m256) -> __m256 {
        // SAFETY: register-only; the caller enables AVX.
        unsafe { _mm256_add_ps(a, b) }
    }

    #[inline(always)]
    unsafe fn load_part(p: *const f32, w: usize) -> __m256 {
        debug_assert!(w <= 8);
        if w == 8 {
            // SAFETY: the caller enables AVX and passes 8 readable values.
            return unsafe { _mm256_loadu_ps(p) };
        }
        let mut tmp = [0.0f32; 8];
        // SAFETY: the caller passes `w < 8` readable values (a non-null pointer even for `w == 0`)
        // and enables AVX; `tmp` has room for 8.
        unsafe {
            std::ptr::copy_nonoverlapping(p, tmp.as_mut_ptr(), w);
            _mm256_loadu_ps(tmp.as_ptr())
        }
    }

    #[inline(always)]
    unsafe fn store(p: *mut f32, v: __m256) {
        // SAFETY: the caller enables AVX and passes room for 8 values.
        unsafe { _mm256_storeu_ps(p, v) }
    }

    #[inline(always)]
    unsafe fn store_part(p: *mut f32, v: __m256, w: usize) {
        debug_assert!(w <= 8);
        let mut tmp = [0.0f32; 8];
        // SAFETY: the caller enables AVX and passes room for `w ≤ 8` values (a non-null pointer
        // even for `w == 0`); `tmp` holds 8.
        unsafe {
            _mm256_storeu_ps(tmp.as_mut_ptr(), v);
            std::ptr::copy_nonoverlapping(tmp.as_ptr(), p, w);
        }
    }

    #[inline(always)]
    unsafe fn pack(g: &PkRaw, j0: usize, w: usize) {
        // SAFETY: the trait's contract is `pack_panel`'s (AVX2 enabled, columns and panel in
        // bounds, the panel 32-byte aligned).
        unsafe { pack_panel(g, j0, w) }
    }
}

/// In-register transpose of an 8 × 8 block: lane `j` of `r[i]` moves to lane `i` of `r[j]`.
#[inline(always)]
pub(crate) unsafe fn transpose8(r: &mut [__m256; 8]) {
    // SAFETY: register-only operations, run where the caller enables AVX (with AVX2).
    unsafe {
        let t0 = _mm256_unpacklo_ps(r[0], r[1]);
        let t1 = _mm256_unpackhi_ps(r[0], r[1]);
        let t2 = _mm256_unpacklo_ps(r[2], r[3]);
        let t3 = _mm256_unpackhi_ps(r[2], r[3]);
        let t4 = _mm256_unpacklo_ps(r[4], r[5]);
        let t5 = _mm256_unpackhi_ps(r[4], r[5]);
        let t6 = _mm256_unpacklo_ps(r[6], r[7]);
        let t7 = _mm256_unpackhi_ps(r[6], r[7]);
        let s0 = _mm256_shuffle_ps::<0x44>(t0, t2);
        let s1 = _mm256_shuffle_ps::<0xee>(t0, t2);
        let s2 = _mm256_shuffle_ps::<0x44>(t1, t3);
        let s3 = _mm256_shuffle_ps::<0xee>(t1, t3);
        let s4 = _mm256_shuffle_ps::<0x44>(t4, t6);
        let s5 = _mm256_shuffle_ps::<0xee>(t4, t6);
        let s6 = _mm256_shuffle_ps::<0x44>(t5, t7);
        let s7 = _mm256_shuffle_ps::<0xee>(t5, t7);
        r[0] = _mm256_permute2f128_ps::<0x20>(s0, s4);
        r[1] = _mm256_permute2f128_ps::<0x20>(s1, s5);
        r[2] = _mm256_permute2f128_ps::<0x20>(s2, s6);
        r[3] = _mm256_permute2f128_ps::<0x20>(s3, s7);
        r[4] = _mm256_permute2f128_ps::<0x31>(s0, s4);
        r[5] = _mm256_permute2f128_ps::<0x31>(s1, s5);
        r[6] = _mm256_permute2f128_ps::<0x31>(s2, s6);
        r[7] = _mm256_permute2f128_ps::<0x31>(s3, s7);
    }
}

/// Copies columns `j0..j0 + w` (`w` ≤ 16) of `B` into `panel[q·16 + jj]`, zeros past `w`; panel
/// row `q` is source row `kidx[q]` (or `q`), for a transposed `B` the rows `kmap` selects.
#[inline(always)]
unsafe fn pack_panel(g: &PkRaw, j0: usize, w: usize) {
    // SAFETY: the caller enables AVX2 and guarantees that columns `j0..j0 + w` of the rows `kidx`
    // selects (rows form), or rows `j0..j0 + w` and their `k` values (transposed form), are inside
    // B and that the panel holds `16·kk` values, 32-byte aligned (for the aligned stores); whole
    // 8-value loads are taken only where 8 columns (rows form: `w == 16`) or an 8 × 8 block is in
    // bounds, and every store lands in panel row `q < kk`.
    unsafe {
        let (b, ldb, panel) = (g.b, g.ldb, g.panel);
        if !g.trans {
            for q in 0..g.kk {
                let p = if g.kidx.is_null() { q } else { *g.kidx.add(q) as usize };
                let src = b.add(p * ldb + j0);
                let d = panel.add(q * PW);
                if w == PW {
                    _mm256_store_ps(d, _mm256_loadu_ps(src));
                    _mm256_store_ps(d.add(8), _mm256_loadu_ps(src.add(8)));
                } else {
                    for jj in 0..PW {
                        *d.add(jj) = if jj < w { *src.add(jj) } else { 0.0 };
                    }
                }
            }
            return;
        }
        // panel[row(p)·16 + jj] = b[(j0 + jj)·ldb + p]: whole 8 × 8 blocks in registers, the
        // edges element by element.
        let row_of = |p: usize| if g.kmap.is_null() { p } else { *g.kmap.add(p) as usize };
        if w < PW {
            for q in 0..g.kk {
                let d = panel.add(q * PW);
                for jj in w..PW {
                    *d.add(jj) = 0.0;
                }
            }
        }
        for half in 0..2 {
            let rows = w.saturating_sub(8 * half).min(8);
            if rows == 0 {
                continue;
            }
            let mut p0 = 0;
            while p0 < g.k {
                let cols = (g.k - p0).min(8);
                let mut sel: u32 = (1u32 << cols) - 1;
                if !g.kmap.is_null() {
                    sel = 0;
                    for q in 0..cols {
                        if *g.kmap.add(p0 + q) != u32::MAX {
                            sel |= 1 << q;
                        }
                    }
                }
                if sel != 0 {
                    if rows == 8 && cols == 8 {
                        let mut r = [_mm256_setzero_ps(); 8];
                        for (i, ri) in r.iter_mut().enumerate() {
                            *ri = _mm256_loadu_ps(b.add((j0 + 8 * half + i) * ldb + p0));
                        }
                        transpose8(&mut r);
                        for (q, rq) in r.iter().enumerate() {
                            if sel & (1 << q) != 0 {
                                _mm256_store_ps(panel.add(row_of(p0 + q) * PW + 8 * half), *rq);
                            }
                        }
                    } else {
                        for q in 0..cols {
                            if sel & (1 << q) != 0 {
                                let d = panel.add(row_of(p0 + q) * PW + 8 * half);
                                for i in 0..8 {
                                    *d.add(i) = if i < rows {
                                        *b.add((j0 + 8 * half + i) * ldb + p0 + q)
                                    } else {
                                        0.0
                                    };
                                }
                            }
                        }
                    }
                }
                p0 += 8;
            }
        }
    }
}

/// The packed product at AVX2 width (see `pk::gemm_pk_at`).
///
/// # Safety
///
/// The CPU has AVX2 and FMA; `g` describes a product whose bounds `gemm_pk_at` checked, with a
/// 32-byte aligned panel of `16·kk` values.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn gemm<const TA: bool>(g: &PkRaw) {
    // SAFETY: this function enables AVX2 and FMA, the features of `Avx2`'s methods; the bounds and
    // the panel are the caller's guarantee, as `drive` needs them.
    unsafe { drive::<Avx2, TA>(g) }
}
