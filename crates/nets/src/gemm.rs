//! Row-major single-precision GEMM, `C (+)= op(A) · op(B)`: register-blocked plain loops (AVX2/FMA when
//! the CPU has it) for small products, `faer` for large ones.
//!
//! All matrices are row-major and dense. `op(A)` is `[m, k]`: with `ta == false`, `a` holds `[m, k]`;
//! with `ta == true`, `a` holds `[k, m]` and is used transposed. Likewise `op(B)` is `[k, n]`, stored
//! `[k, n]` (`tb == false`) or `[n, k]` (`tb == true`). `c` holds `[m, n]`.
//! The crossover between the two backends was measured with `cargo bench -p nets --bench train_step`
//! (group `gemm`); see [`FAER_MIN_WORK`].

#![allow(clippy::needless_range_loop)] // index loops over several parallel buffers read best here

use crate::NetError;
use std::cell::RefCell;

/// Products with `m·n·k` at or above this use `faer`; smaller ones use the plain loops. Measured
/// (thread CPU time, `NETS_BENCH_CPU=1 cargo bench -p nets --bench train_step -- gemm`): `faer` was
/// faster at every size tried, from 32×10×3 (0.14 µs vs 0.78 µs) to 128³ (36 µs vs 65 µs), so every
/// product goes to `faer`; the loops stay as the measured alternative and as a cross-check in tests.
pub const FAER_MIN_WORK: usize = 1;

/// Which implementation [`gemm_with`] uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// Plain loops below [`FAER_MIN_WORK`], `faer` at and above.
    Auto,
    /// Always the plain loops.
    Loops,
    /// Always `faer` (sequential).
    Faer,
}

/// `C (+)= op(A) · op(B)` with the backend chosen by size; checks the slice lengths.
#[allow(clippy::too_many_arguments)]
pub fn gemm_checked(
    backend: Backend,
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    ta: bool,
    b: &[f32],
    tb: bool,
    c: &mut [f32],
    accumulate: bool,
) -> Result<(), NetError> {
    let check = |what: &str, got: usize, want: usize| {
        if got < want {
            Err(NetError::InvalidArgument(format!("gemm: {what} has {got} values, needs {want}")))
        } else {
            Ok(())
        }
    };
    check("a", a.len(), m * k)?;
    check("b", b.len(), k * n)?;
    check("c", c.len(), m * n)?;
    gemm_with(backend, m, n, k, a, ta, b, tb, c, accumulate);
    Ok(())
}

/// `C (+)= op(A) · op(B)`, backend chosen by size. Slices must be long enough (internal use).
#[allow(clippy::too_many_arguments)]
#[inline]
pub(crate) fn gemm(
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
    gemm_with(Backend::Auto, m, n, k, a, ta, b, tb, c, accumulate)
}

#[allow(clippy::too_many_arguments)]
fn gemm_with(
    backend: Backend,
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
    let c = &mut c[..m * n];
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c.fill(0.0);
        }
        return;
    }
    let use_faer = match backend {
        Backend::Auto => m * n * k >= FAER_MIN_WORK,
        Backend::Loops => false,
        Backend::Faer => true,
    };
    if use_faer {
        faer_gemm(m, n, k, a, ta, b, tb, c, accumulate);
    } else {
        loops_gemm(m, n, k, a, ta, b, tb, c, accumulate);
    }
}

#[allow(clippy::too_many_arguments)]
fn faer_gemm(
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
    use faer::{Accum, MatMut, MatRef, Par};
    let a_ref: MatRef<'_, f32> = if ta {
        MatRef::from_row_major_slice(&a[..m * k], k, m).transpose()
    } else {
        MatRef::from_row_major_slice(&a[..m * k], m, k)
    };
    let b_ref: MatRef<'_, f32> = if tb {
        MatRef::from_row_major_slice(&b[..k * n], n, k).transpose()
    } else {
        MatRef::from_row_major_slice(&b[..k * n], k, n)
    };
    let c_mut = MatMut::from_row_major_slice_mut(c, m, n);
    let beta = if accumulate { Accum::Add } else { Accum::Replace };
    faer::linalg::matmul::matmul(c_mut, beta, a_ref, b_ref, 1.0f32, Par::Seq);
}

thread_local! {
    static PACK: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

#[allow(clippy::too_many_arguments)]
fn loops_gemm(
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

fn dispatch(m: usize, n: usize, k: usize, a: &[f32], ta: bool, b: &[f32], c: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above).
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
