//! The plain-loop GEMM (`Backend::Loops`): `C (+)= op(A) · B` in 4 × 16 register tiles, a
//! transposed `B` packed into rows first. The measured alternative to `faer` and a cross-check in
//! tests; no product of the networks takes it (see `FAER_MIN_WORK`).

#![allow(clippy::needless_range_loop)] // index loops over several parallel buffers read best here

use super::PACK;
#[cfg(target_arch = "x86_64")]
use simd::Level;

/// `C (+)= op(A) · op(B)` (see the module `gemm`), slices long enough.
#[allow(clippy::too_many_arguments)]
pub(super) fn gemm(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    ta: bool,
    b: &[f32],
    tb: bool,
    c: &mut [f32],
    accumulate: bool,
) {
    if !accumulate {
        c.fill(0.0);
    }
    if tb {
        // Pack B^T ([n, k] stored) into [k, n] so the kernel streams contiguous rows of B.
        PACK.with(|cell| {
            let mut pack = cell.borrow_mut();
            pack.clear();
            pack.resize(k * n, 0.0);
            for j in 0..n {
                let src = &b[j * k..(j + 1) * k];
                for (p, &v) in src.iter().enumerate() {
                    pack[p * n + j] = v;
                }
            }
            dispatch(m, n, k, a, ta, &pack, c);
        });
    } else {
        dispatch(m, n, k, a, ta, &b[..k * n], c);
    }
}

/// The kernel at [`simd::level()`]: fused multiply-adds from AVX2 up, separate ones below (so the
/// loops, unlike the strided kernels, round differently at the portable level).
fn dispatch(m: usize, n: usize, k: usize, a: &[f32], ta: bool, b: &[f32], c: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if simd::level() >= Level::Avx2 && Level::Avx2.supported() {
            // SAFETY: `Level::Avx2.supported()` just checked that the CPU has AVX2 and FMA, the
            // features `kernel_avx2` enables; the kernel itself indexes through bounds-checked slices.
            unsafe {
                if ta {
                    kernel_avx2::<true>(m, n, k, a, b, c)
                } else {
                    kernel_avx2::<false>(m, n, k, a, b, c)
                }
            };
            return;
        }
    }
    if ta { kernel::<true, false>(m, n, k, a, b, c) } else { kernel::<false, false>(m, n, k, a, b, c) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn kernel_avx2<const TA: bool>(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    kernel::<TA, true>(m, n, k, a, b, c)
}

#[inline(always)]
fn madd<const FMA: bool>(acc: f32, x: f32, y: f32) -> f32 {
    if FMA { x.mul_add(y, acc) } else { acc + x * y }
}

/// `C += op(A) · B` with `B` stored `[k, n]`; tiles of 4 rows × 16 columns held in registers.
#[inline(always)]
fn kernel<const TA: bool, const FMA: bool>(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    b: &[f32],
    c: &mut [f32],
) {
    const R: usize = 4;
    const W: usize = 16;
    let at = |i: usize, p: usize| if TA { a[p * m + i] } else { a[i * k + p] };
    let n_full = n / W * W;
    let mut i = 0;
    while i < m {
        let rows = R.min(m - i);
        if rows == R {
            let mut j = 0;
            while j < n_full {
                let mut acc = [[0.0f32; W]; R];
                for p in 0..k {
                    let brow: &[f32; W] = b[p * n + j..p * n + j + W].try_into().unwrap_or(&[0.0; W]);
                    for (r, accr) in acc.iter_mut().enumerate() {
                        let av = at(i + r, p);
                        for q in 0..W {
                            accr[q] = madd::<FMA>(accr[q], av, brow[q]);
                        }
                    }
                }
                for (r, accr) in acc.iter().enumerate() {
                    let crow = &mut c[(i + r) * n + j..(i + r) * n + j + W];
                    for q in 0..W {
                        crow[q] += accr[q];
                    }
                }
                j += W;
            }
        } else {
            for r in 0..rows {
                let mut j = 0;
                while j < n_full {
                    let mut acc = [0.0f32; W];
                    for p in 0..k {
                        let brow = &b[p * n + j..p * n + j + W];
                        let av = at(i + r, p);
                        for q in 0..W {
                            acc[q] = madd::<FMA>(acc[q], av, brow[q]);
                        }
                    }
                    let crow = &mut c[(i + r) * n + j..(i + r) * n + j + W];
                    for q in 0..W {
                        crow[q] += acc[q];
                    }
                    j += W;
                }
            }
        }
        if n_full < n {
            // Leftover columns: broadcast-and-stream, row by row.
            for r in 0..rows {
                let crow = &mut c[(i + r) * n + n_full..(i + r) * n + n];
                for p in 0..k {
                    let av = at(i + r, p);
                    let brow = &b[p * n + n_full..p * n + n];
                    for (cv, &bv) in crow.iter_mut().zip(brow) {
                        *cv = madd::<FMA>(*cv, av, bv);
                    }
                }
            }
        }
        i += rows;
    }
}
