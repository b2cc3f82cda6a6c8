//! The columns of a matrix holding a value other than ±0 — the inputs (or output gradients) a
//! Linear layer's product may leave out when ReLU units are inactive for the whole batch — and the
//! copy of the others into a compact matrix. AVX-512 intrinsics (16 columns per masked load, a
//! hardware gather) or the portable scan, which [`simd::multiversion!`] also compiles for AVX2;
//! every level finds the same columns.

use simd::Level;

/// Writes to `out` the indices of the columns of `x[rows, cols]` (row stride `cols`) holding a
/// value other than ±0 (NaN counts as non-zero), at [`simd::level()`].
#[cfg(test)]
pub(crate) fn nonzero_columns(x: &[f32], rows: usize, cols: usize, out: &mut Vec<u32>) {
    nonzero_columns_at(simd::level(), x, rows, cols, out)
}

/// Writes to `out` the indices of the columns of `x[rows, cols]` (row stride `cols`) holding a
/// value other than ±0 (NaN counts as non-zero), at level `lv` (the portable scan if the CPU lacks
/// it).
pub(crate) fn nonzero_columns_at(lv: Level, x: &[f32], rows: usize, cols: usize, out: &mut Vec<u32>) {
    out.clear();
    assert!(x.len() >= rows * cols, "nonzero_columns: x too short");
    #[cfg(target_arch = "x86_64")]
    if lv == Level::Avx512 && lv.supported() {
        // SAFETY: `supported()` just checked that the CPU has AVX-512F, the feature
        // `avx512::nonzero_columns` enables; `x` holds `rows · cols` values (asserted above).
        unsafe { avx512::nonzero_columns(x, rows, cols, out) };
        return;
    }
    nonzero_columns_scan_at(lv, x, rows, cols, out);
}

/// `out[rows, cols.len()]` = the columns `cols` (each `< ld`) of `x[rows, ld]`, at level `lv` (the
/// portable loop below AVX-512 or if the CPU lacks it).
pub(crate) fn gather_columns_at(
    lv: Level,
    x: &[f32],
    rows: usize,
    ld: usize,
    cols: &[u32],
    out: &mut Vec<f32>,
) {
    assert!(x.len() >= rows * ld && cols.iter().all(|&c| (c as usize) < ld), "gather_columns: bounds");
    out.clear();
    out.reserve(rows * cols.len());
    #[cfg(target_arch = "x86_64")]
    if lv == Level::Avx512 && lv.supported() {
        let room = out.spare_capacity_mut();
        // SAFETY: `supported()` just checked that the CPU has AVX-512F, the feature
        // `avx512::gather_columns` enables; every index in `cols` is below `ld` and `x` holds
        // `rows · ld` values (asserted above), and `room` has space for the `rows · cols.len()`
        // values (reserved above), which are all written before the length is set.
        unsafe {
            avx512::gather_columns(x, rows, ld, cols, room);
            out.set_len(rows * cols.len());
        }
        return;
    }
    for r in 0..rows {
        let src = &x[r * ld..(r + 1) * ld];
        out.extend(cols.iter().map(|&c| src[c as usize]));
    }
}

simd::multiversion! {
    /// Appends to `out` the indices of the columns of `x[rows, cols]` (row stride `cols`) holding a
    /// value other than ±0 (NaN counts): the OR of the bit patterns without the sign bit, 16
    /// columns at a time over the rows.
    #[allow(dead_code)]
    pub(super) fn nonzero_columns_scan / nonzero_columns_scan_at(
        x: &[f32],
        rows: usize,
        cols: usize,
        out: &mut Vec<u32>,
    ) {
        const L: usize = 16;
        let mut j0 = 0;
        while j0 < cols {
            let w = (cols - j0).min(L);
            let mut acc = [0u32; L];
            for r in 0..rows {
                let row = &x[r * cols + j0..r * cols + j0 + w];
                for (a, &v) in acc.iter_mut().zip(row) {
                    *a |= v.to_bits() & 0x7fff_ffff;
                }
            }
            out.extend(acc[..w].iter().enumerate().filter(|(_, a)| **a != 0).map(|(j, _)| (j0 + j) as u32));
            j0 += L;
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;
    use std::mem::MaybeUninit;

    /// See [`super::nonzero_columns_at`].
    ///
    /// # Safety
    ///
    /// The CPU has AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn nonzero_columns(x: &[f32], rows: usize, cols: usize, out: &mut Vec<u32>) {
        debug_assert!(x.len() >= rows * cols);
        let x = x.as_ptr();
        // SAFETY: this function enables AVX-512F; `x` holds `rows · cols` values (the caller's
        // assert), and each load reads columns `j0..j0 + w` of row `r` (`j0 + w <= cols`), the
        // lanes past `w` masked off.
        unsafe {
            let abs = _mm512_set1_epi32(0x7fff_ffff);
            let mut j0 = 0;
            while j0 < cols {
                let w = (cols - j0).min(16);
                let m: __mmask16 = if w == 16 { 0xffff } else { (1u16 << w) - 1 };
                let mut acc = _mm512_setzero_si512();
                for r in 0..rows {
                    let v = _mm512_maskz_loadu_epi32(m, x.add(r * cols + j0) as *const i32);
                    acc = _mm512_or_si512(acc, _mm512_and_si512(v, abs));
                }
                let mut nz = _mm512_test_epi32_mask(acc, acc) as u32;
                while nz != 0 {
                    out.push(j0 as u32 + nz.trailing_zeros());
                    nz &= nz - 1;
                }
                j0 += 16;
            }
        }
    }

    /// See [`super::gather_columns_at`].
    ///
    /// # Safety
    ///
    /// The CPU has AVX-512F; every index in `cols` is below `ld`; `x` holds `rows · ld` values.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn gather_columns(
        x: &[f32],
        rows: usize,
        ld: usize,
        cols: &[u32],
        out: &mut [MaybeUninit<f32>],
    ) {
        debug_assert!(x.len() >= rows * ld && out.len() >= rows * cols.len());
        debug_assert!(cols.iter().all(|&c| (c as usize) < ld));
        let (x, out) = (x.as_ptr(), out.as_mut_ptr().cast::<f32>());
        // SAFETY: this function enables AVX-512F; every index in `cols` is below `ld` (the
        // caller's guarantee), so each masked gather reads inside row `r` of `x`, and the masked
        // loads of `cols` and stores to `out` cover `q..q + w` with `q + w <= cols.len()`, inside
        // the `rows · cols.len()` values `out` has room for.
        unsafe {
            let kk = cols.len();
            for r in 0..rows {
                let row = x.add(r * ld);
                let dst = out.add(r * kk);
                let mut q = 0;
                while q < kk {
                    let w = (kk - q).min(16);
                    let m: __mmask16 = if w == 16 { 0xffff } else { (1u16 << w) - 1 };
                    let idx = _mm512_maskz_loadu_epi32(m, cols.as_ptr().add(q) as *const i32);
                    let v = _mm512_mask_i32gather_ps::<4>(_mm512_setzero_ps(), m, idx, row);
                    _mm512_mask_storeu_ps(dst.add(q), m, v);
                    q += 16;
                }
            }
        }
    }
}
