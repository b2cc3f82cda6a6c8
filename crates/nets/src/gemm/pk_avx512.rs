//! The AVX-512 width of the packed kernel (`pk`): 16-lane vectors, 12-row × 32-column register
//! tiles (24 accumulators), masked loads and stores at the edges, and the panel copy (a transposed
//! `B` through in-register 16 × 16 transposes).

use super::pk::{Lanes, PK_ROWS, PkRaw, drive};
use std::arch::x86_64::*;

/// The AVX-512 lanes of the packed kernel.
pub(super) struct Avx512;

/// The mask of lanes `0..w` (`w ≤ 16`).
#[inline(always)]
fn mask(w: usize) -> __mmask16 {
    if w >= 16 { 0xffff } else { (1u16 << w) - 1 }
}

impl Lanes for Avx512 {
    type V = __m512;
    const N: usize = 16;
    const ROWS: usize = PK_ROWS;
    const ALIGN: usize = 64;

    #[inline(always)]
    unsafe fn zero() -> __m512 {
        // SAFETY: register-only; the caller enables AVX-512F (the trait's contract).
        unsafe { _mm512_setzero_ps() }
    }

    #[inline(always)]
    unsafe fn load_panel(p: *const f32) -> __m512 {
        // SAFETY: the caller enables AVX-512F and passes 16 readable values.
        unsafe { _mm512_loadu_ps(p) }
    }

    #[inline(always)]
    unsafe fn splat(p: *const f32) -> __m512 {
        // SAFETY: the caller enables AVX-512F and passes a readable value.
        unsafe { _mm512_set1_ps(*p) }
    }

    #[inline(always)]
    unsafe fn fmadd(a: __m512, b: __m512, c: __m512) -> __m512 {
        // SAFETY: register-only; the caller enables AVX-512F.
        unsafe { _mm512_fmadd_ps(a, b, c) }
    }

    #[inline(always)]
    unsafe fn add(a: __m512, b: __m512) -> __m512 {
        // SAFETY: register-only; the caller enables AVX-512F.
        unsafe { _mm512_add_ps(a, b) }
    }

    #[inline(always)]
    unsafe fn load_part(p: *const f32, w: usize) -> __m512 {
        // SAFETY: the caller enables AVX-512F and passes `w` readable values; the mask keeps the
        // load from touching the lanes past them.
        unsafe { _mm512_maskz_loadu_ps(mask(w), p) }
    }

    #[inline(always)]
    unsafe fn store(p: *mut f32, v: __m512) {
        // SAFETY: the caller enables AVX-512F and passes room for 16 values.
        unsafe { _mm512_storeu_ps(p, v) }
    }

    #[inline(always)]
    unsafe fn store_part(p: *mut f32, v: __m512, w: usize) {
        // SAFETY: the caller enables AVX-512F and passes room for `w` values; the mask keeps the
        // store from touching the lanes past them.
        unsafe { _mm512_mask_storeu_ps(p, mask(w), v) }
    }

    #[inline(always)]
    unsafe fn pack(g: &PkRaw, j0: usize, w: usize) {
        // SAFETY: the trait's contract is `pack_panel`'s (AVX-512F enabled, columns and panel in
        // bounds).
        unsafe { pack_panel(g, j0, w) }
    }
}

/// In-register transpose of a 16 × 16 block: lane `j` of `r[i]` moves to lane `i` of `r[j]`.
#[inline(always)]
unsafe fn transpose16(r: &mut [__m512; 16]) {
    // SAFETY: register-only operations, run where the caller enables AVX-512F.
    unsafe {
        let mut t = [_mm512_setzero_ps(); 16];
        for i in 0..8 {
            t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
            t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
        }
        // u[4g + c]: rows 4g..4g+4, column 4l + c in 128-bit lane l.
        let mut u = [_mm512_setzero_ps(); 16];
        for g in 0..4 {
            let pd = |x: __m512| _mm512_castps_pd(x);
            let (t0, t1, t2, t3) = (t[4 * g], t[4 * g + 1], t[4 * g + 2], t[4 * g + 3]);
            u[4 * g] = _mm512_castpd_ps(_mm512_unpacklo_pd(pd(t0), pd(t2)));
            u[4 * g + 1] = _mm512_castpd_ps(_mm512_unpackhi_pd(pd(t0), pd(t2)));
            u[4 * g + 2] = _mm512_castpd_ps(_mm512_unpacklo_pd(pd(t1), pd(t3)));
            u[4 * g + 3] = _mm512_castpd_ps(_mm512_unpackhi_pd(pd(t1), pd(t3)));
        }
        for c in 0..4 {
            let v0 = _mm512_shuffle_f32x4::<0x88>(u[c], u[4 + c]);
            let v1 = _mm512_shuffle_f32x4::<0xdd>(u[c], u[4 + c]);
            let v2 = _mm512_shuffle_f32x4::<0x88>(u[8 + c], u[12 + c]);
            let v3 = _mm512_shuffle_f32x4::<0xdd>(u[8 + c], u[12 + c]);
            r[c] = _mm512_shuffle_f32x4::<0x88>(v0, v2);
            r[c + 4] = _mm512_shuffle_f32x4::<0x88>(v1, v3);
            r[c + 8] = _mm512_shuffle_f32x4::<0xdd>(v0, v2);
            r[c + 12] = _mm512_shuffle_f32x4::<0xdd>(v1, v3);
        }
    }
}

/// Copies columns `j0..j0 + w` (`w` ≤ 32) of `B` into `panel[q·32 + jj]`, zeros past `w`; panel
/// row `q` is source row `kidx[q]` (or `q`), for a transposed `B` the rows `kmap` selects.
#[inline(always)]
unsafe fn pack_panel(g: &PkRaw, j0: usize, w: usize) {
    // SAFETY: the caller enables AVX-512F and guarantees that columns `j0..j0 + w` of the rows
    // `kidx` selects (rows form), or rows `j0..j0 + w` and their `k` values (transposed form), are
    // inside B and that the panel holds `32·kk` values; the loads past `w` or `k` are masked off
    // and every store lands in panel row `q < kk` (`kmap` maps only kept indices to rows `< kk`).
    unsafe {
        let (b, ldb, panel) = (g.b, g.ldb, g.panel);
        if !g.trans {
            let left1 = w.saturating_sub(16);
            let m0: __mmask16 = if w >= 16 { 0xffff } else { (1u16 << w) - 1 };
            let m1: __mmask16 = if left1 >= 16 { 0xffff } else { (1u16 << left1) - 1 };
            for q in 0..g.kk {
                let p = if g.kidx.is_null() { q } else { *g.kidx.add(q) as usize };
                let src = b.add(p * ldb + j0);
                let d = panel.add(q * 32);
                if w == 32 {
                    let (x0, x1) = (_mm512_loadu_ps(src), _mm512_loadu_ps(src.add(16)));
                    _mm512_storeu_ps(d, x0);
                    _mm512_storeu_ps(d.add(16), x1);
                } else {
                    _mm512_storeu_ps(d, _mm512_maskz_loadu_ps(m0, src));
                    _mm512_storeu_ps(d.add(16), _mm512_maskz_loadu_ps(m1, src.wrapping_add(16)));
                }
            }
            return;
        }
        // panel[row(p)·32 + jj] = b[(j0 + jj)·ldb + p], by 16 × 16 blocks.
        for half in 0..2 {
            let rows = w.saturating_sub(16 * half).min(16);
            let mut p0 = 0;
            while p0 < g.k {
                let cols = (g.k - p0).min(16);
                let mut sel: u32 = if cols == 16 { 0xffff } else { (1u32 << cols) - 1 };
                if !g.kmap.is_null() {
                    sel = 0;
                    for q in 0..cols {
                        if *g.kmap.add(p0 + q) != u32::MAX {
                            sel |= 1 << q;
                        }
                    }
                }
                if sel != 0 {
                    let m: __mmask16 = if cols == 16 { 0xffff } else { (1u16 << cols) - 1 };
                    let mut r = [_mm512_setzero_ps(); 16];
                    for (i, ri) in r.iter_mut().enumerate().take(rows) {
                        *ri = _mm512_maskz_loadu_ps(m, b.add((j0 + 16 * half + i) * ldb + p0));
                    }
                    transpose16(&mut r);
                    for (q, rq) in r.iter().enumerate().take(cols) {
                        if sel & (1 << q) != 0 {
                            let row = if g.kmap.is_null() { p0 + q } else { *g.kmap.add(p0 + q) as usize };
                            _mm512_storeu_ps(panel.add(row * 32 + 16 * half), *rq);
                        }
                    }
                }
                p0 += 16;
            }
        }
    }
}

/// The packed product at AVX-512 width (see `pk::gemm_pk_at`).
///
/// # Safety
///
/// The CPU has AVX-512F/VL/DQ/BW; `g` describes a product whose bounds `gemm_pk_at` checked, with a
/// 64-byte aligned panel of `32·kk` values.
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw")]
pub(super) unsafe fn gemm<const TA: bool>(g: &PkRaw) {
    // SAFETY: this function enables AVX-512F/VL/DQ/BW, the features of `Avx512`'s methods; the
    // bounds and the panel are the caller's guarantee, as `drive` needs them.
    unsafe { drive::<Avx512, TA>(g) }
}
