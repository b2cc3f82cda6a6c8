//! Row-major single-precision GEMM, `C (+)= op(A) · op(B)`, and the choice of kernel per product.
//!
//! - [`gemm_checked`] / `gemm` (this file): `faer` (or, as the measured alternative, the
//!   register-blocked plain loops of `loops`) on dense row-major operands with optional transposes.
//!   `op(A)` is `[m, k]`: with `ta == false`, `a` holds `[m, k]`; with `ta == true`, `a` holds
//!   `[k, m]` and is used transposed. Likewise `op(B)` is `[k, n]`, stored `[k, n]` (`tb == false`)
//!   or `[n, k]` (`tb == true`). `c` holds `[m, n]`. Used by Conv2d, Dueling and the dense Linear
//!   products.
//! - `bc`: strided `C (+)= op(A) · B` with `B`'s rows contiguous, no packing — AVX-512 intrinsics
//!   (6 rows × 64 columns in registers) or portable code; used by the LSTM steps and the Linear
//!   backward pass.
//! - `nt`: strided dot-product form `C (+)= A · Bᵀ` (both rows along `k`), for the LSTM weight
//!   gradients.
//! - `pk`: packed panels of `B` (AVX-512 or AVX2, one body for both widths, `pk_avx512` /
//!   `pk_avx2` holding what differs), with index lists to leave out known zeros.
//! - `columns`: the non-zero columns of a matrix and their gather (the zeros `pk` leaves out).
//! - `choose`: which of these a Linear layer's products take (thresholds measured once).
//!
//! Every kernel runs at [`simd::level()`] or, through its `_at(level, ..)` entry, at a given level;
//! a level the CPU lacks runs the portable code. `VISION_AVOID_SIMD=avx2` (or `portable`) caps
//! [`simd::level()`] for the whole process, e.g. to compare the AVX-512 and AVX2 paths. The strided kernels give bit-identical results at
//! every level (tested against the portable level). The crossovers were measured with
//! `cargo bench -p nets --bench train_step` (group `gemm`); see [`FAER_MIN_WORK`].

#![allow(clippy::needless_range_loop)] // index loops over several parallel buffers read best here

mod bc;
pub(crate) mod choose;
mod columns;
mod loops;
mod nt;
mod pk;
#[cfg(target_arch = "x86_64")]
pub(crate) mod pk_avx2;
#[cfg(target_arch = "x86_64")]
mod pk_avx512;

pub(crate) use bc::gemm_bc;
pub(crate) use nt::gemm_nt;
pub(crate) use pk::gemm_pk;

use crate::NetError;
use std::cell::RefCell;

/// One operand of the strided kernels: a row-major matrix inside a slice, with its row stride.
#[derive(Clone, Copy)]
pub(crate) struct Strided<'a> {
    pub data: &'a [f32],
    /// Distance between consecutive rows.
    pub ld: usize,
}

/// Operand `B` of `gemm_pk`: `B[k, n]` stored by rows (`b[p·ld + j]`), or stored transposed
/// (`[n, k]`, `b[j·ld + p]`, e.g. a Linear weight `[out, in]` in `x · Wᵀ`).
#[derive(Clone, Copy)]
pub(crate) enum BOp<'a> {
    Rows(Strided<'a>),
    Trans(Strided<'a>),
}

/// Products with `m·n·k` at or above this use `faer`; smaller ones use the plain loops. Measured
/// (thread CPU time, `NETS_BENCH_CPU=1 cargo bench -p nets --bench train_step -- gemm`): `faer` was
/// faster at every size tried, from 32×10×3 (0.14 µs vs 0.78 µs) to 128³ (36 µs vs 65 µs), so every
/// product goes to `faer`; the loops stay as the measured alternative and as a cross-check in tests.
pub const FAER_MIN_WORK: usize = 1;

/// Which implementation [`gemm_checked`] uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// Plain loops below [`FAER_MIN_WORK`], `faer` at and above.
    Auto,
    /// Always the plain loops.
    Loops,
    /// Always `faer` (sequential).
    Faer,
    /// The unpacked broadcast kernel (AVX-512 when available); a transposed `B` is packed first.
    Broadcast,
    /// The dot-product kernel for `A · Bᵀ` (`ta == false`, `tb == true`); other cases as `Auto`.
    DotNt,
    /// The packed-panel kernel (AVX-512 or AVX2; the broadcast kernel at the portable level).
    Packed,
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

/// `C (+)= op(A) · op(B)`, backend chosen by size. Slices must be long enough (internal use; the
/// lengths are checked by the slicing).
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
        Backend::DotNt if !ta && tb => {
            gemm_nt(m, n, k, Strided { data: a, ld: k }, Strided { data: b, ld: k }, c, n, accumulate);
            return;
        }
        Backend::DotNt => m * n * k >= FAER_MIN_WORK,
        Backend::Packed => {
            let sa = Strided { data: a, ld: if ta { m } else { k } };
            let sb = if tb {
                BOp::Trans(Strided { data: b, ld: k })
            } else {
                BOp::Rows(Strided { data: b, ld: n })
            };
            gemm_pk(m, n, k, sa, ta, sb, c, n, accumulate);
            return;
        }
        Backend::Broadcast => {
            let lda = if ta { m } else { k };
            let run = |b: &[f32], c: &mut [f32]| {
                gemm_bc(
                    m,
                    n,
                    k,
                    Strided { data: a, ld: lda },
                    ta,
                    Strided { data: b, ld: n },
                    c,
                    n,
                    accumulate,
                )
            };
            if tb {
                PACK.with(|cell| {
                    let mut pack = cell.borrow_mut();
                    pack.clear();
                    pack.resize(k * n, 0.0);
                    for j in 0..n {
                        for (p, &v) in b[j * k..(j + 1) * k].iter().enumerate() {
                            pack[p * n + j] = v;
                        }
                    }
                    run(&pack, c);
                });
            } else {
                run(&b[..k * n], c);
            }
            return;
        }
    };
    if use_faer {
        faer_gemm(m, n, k, a, ta, b, tb, c, accumulate);
    } else {
        loops::gemm(m, n, k, a, ta, b, tb, c, accumulate);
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

/// `C (+)= op(A) · op(B)` through `faer` on strided row-major operands: `op(A)` is `[m, k]`
/// (`a` holds `[m, k]` rows of stride `a.ld`, or `[k, m]` with `ta`), `op(B)` is `[k, n]` (`b` holds
/// `[k, n]`, or `[n, k]` with `tb`), `C` is `[m, n]` with row stride `ldc`. The strided kernels'
/// counterpart for products too large for their registers-only blocking (the LSTM's).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_faer_strided(
    m: usize,
    n: usize,
    k: usize,
    a: Strided<'_>,
    ta: bool,
    b: Strided<'_>,
    tb: bool,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    use faer::{Accum, MatMut, MatRef, Par};
    if m == 0 || n == 0 {
        return;
    }
    // The last row of a strided matrix ends at `(rows − 1)·ld + cols`.
    let span = |rows: usize, cols: usize, ld: usize| if rows == 0 { 0 } else { (rows - 1) * ld + cols };
    // faer is handed the transposed product Cᵀ = op(B)ᵀ · op(A)ᵀ on column-major views (a
    // row-major matrix of row stride `ld` is its transpose, column-major with column stride `ld`).
    // faer 0.24.4's small-product path wrote past the end of a row-major strided destination
    // (valgrind, 3 × 10 × 16 with `ta`); the column-major form is the layout it is built around.
    let at: MatRef<'_, f32> = if ta {
        // a holds op(A)ᵀ = [k, m] by rows: its column-major view is [m, k], transposed back
        MatRef::from_column_major_slice_with_stride(&a.data[..span(k, m, a.ld)], m, k, a.ld).transpose()
    } else {
        // a holds [m, k] rows: op(A)ᵀ [k, m] column-major
        MatRef::from_column_major_slice_with_stride(&a.data[..span(m, k, a.ld)], k, m, a.ld)
    };
    let bt: MatRef<'_, f32> = if tb {
        MatRef::from_column_major_slice_with_stride(&b.data[..span(n, k, b.ld)], k, n, b.ld).transpose()
    } else {
        MatRef::from_column_major_slice_with_stride(&b.data[..span(k, n, b.ld)], n, k, b.ld)
    };
    let c_len = span(m, n, ldc);
    let mut ct = MatMut::from_column_major_slice_with_stride_mut(&mut c[..c_len], n, m, ldc);
    if k == 0 {
        if !accumulate {
            ct.fill(0.0);
        }
        return;
    }
    let beta = if accumulate { Accum::Add } else { Accum::Replace };
    faer::linalg::matmul::matmul(ct, beta, bt, at, 1.0f32, Par::Seq);
}

/// `C (+)= op(A) · op(B)` as [`gemm_faer_strided`], in blocks of at most `width` columns of `C`
/// (and of `op(B)`), one `faer` product each: the same bits as the whole product. `faer`'s
/// packed kernels sum each value over `k` alone — in runs of 512 from the start, each a chain
/// of FMAs from zero, then added to the destination — whatever the columns, and every block
/// here is past its small-product (`m·n·k` ≤ 16³) and matrix-vector paths (at least 2 rows,
/// columns and `k`); where a block would not be, the whole product is taken (tested:
/// `column_blocks_give_the_whole_products_bits`). Some products in `faer`'s cache-blocked
/// path (a side of 512 or more) ran faster inside a train step as blocks that stay on its
/// single-panel path (e.g. the FC input gradient `32 × 2592 × 256` of the simnav CNN).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_column_blocks(
    width: usize,
    m: usize,
    n: usize,
    k: usize,
    a: Strided<'_>,
    ta: bool,
    b: Strided<'_>,
    tb: bool,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    let width = width.max(1);
    let last = match n % width {
        0 => width.min(n),
        r => r,
    };
    let blocks_ok = n > width && m >= 2 && k >= 2 && last >= 2 && m * last * k > 4096;
    if !blocks_ok {
        gemm_faer_strided(m, n, k, a, ta, b, tb, c, ldc, accumulate);
        return;
    }
    for j0 in (0..n).step_by(width) {
        let nb = width.min(n - j0);
        // op(B)'s columns j0.. : stored [k, n] they start at column j0, stored [n, k] at row j0
        let bj = if tb { &b.data[j0 * b.ld..] } else { &b.data[j0..] };
        gemm_faer_strided(m, nb, k, a, ta, Strided { data: bj, ld: b.ld }, tb, &mut c[j0..], ldc, accumulate);
    }
}

thread_local! {
    /// `B` transposed into rows, for the backends that need it (`Broadcast`, the plain loops).
    static PACK: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// A pseudo-random value in `[-1, 1)` (tests).
#[cfg(test)]
pub(crate) fn lcg(seed: &mut u64) -> f32 {
    *seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
    ((*seed >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
}

#[cfg(test)]
mod strided_faer_tests {
    use super::*;

    /// `gemm_column_blocks` gives the bits of the whole product (`gemm_faer_strided` and the
    /// dense `gemm` the layers called before) on the shapes and block widths the layers use —
    /// the simnav and UAV CNNs' FC input gradients (192-column blocks) and forward products
    /// (`yᵀ`, the batch in halves), their convolutions' weight gradients (quarters of the
    /// columns) — and on odd shapes, every transpose, written and accumulated, with exact
    /// zeros, negative zeros and large values among the operands; and on shapes where blocks
    /// would reach `faer`'s small-product paths (then it takes the whole product).
    #[test]
    fn column_blocks_give_the_whole_products_bits() {
        let mut seed = 11u64;
        // (m, n, k, ta, tb, width)
        let shapes = [
            (32, 2592, 256, false, false, 192), // simnav FC dx
            (32, 1600, 512, false, false, 192), // UAV FC dx
            (256, 32, 2592, false, true, 16),   // simnav FC forward yᵀ
            (512, 32, 1600, false, true, 16),   // UAV FC forward yᵀ
            (32, 256, 729, false, false, 64),   // simnav conv 2 dW
            (32, 256, 405, false, false, 64),
            (64, 512, 375, false, false, 128), // UAV conv 2 and 3 dW
            (64, 576, 325, false, false, 144),
            (32, 64, 2800, false, false, 16), // UAV conv 1 dW
            (7, 1000, 600, true, true, 130),
            (5, 333, 17, true, false, 100),
            (3, 50, 9, false, true, 16), // blocks of small products: whole
            (2, 40, 2, false, false, 3),
            (1, 300, 64, false, false, 64),  // one row: whole
            (9, 301, 1, false, false, 100),  // k = 1: whole
            (16, 257, 64, false, true, 128), // last block of 1 column: whole
        ];
        for &(m, n, k, ta, tb, width) in &shapes {
            let val = |seed: &mut u64, i: usize| match i % 29 {
                0 => 0.0,
                1 => -0.0,
                2 => 1e30 * lcg(seed),
                _ => lcg(seed),
            };
            let a: Vec<f32> = (0..m * k).map(|i| val(&mut seed, i)).collect();
            let b: Vec<f32> = (0..k * n).map(|i| val(&mut seed, i)).collect();
            let sa = Strided { data: &a, ld: if ta { m } else { k } };
            let sb = Strided { data: &b, ld: if tb { k } else { n } };
            for accumulate in [false, true] {
                let c0: Vec<f32> = (0..m * n).map(|i| val(&mut seed, i)).collect();
                let mut dense = c0.clone();
                gemm(m, n, k, &a, ta, &b, tb, &mut dense, accumulate);
                let mut whole = c0.clone();
                gemm_faer_strided(m, n, k, sa, ta, sb, tb, &mut whole, n, accumulate);
                let mut blocks = c0.clone();
                gemm_column_blocks(width, m, n, k, sa, ta, sb, tb, &mut blocks, n, accumulate);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                let what = format!("{m}x{n}x{k} ta {ta} tb {tb} width {width} accumulate {accumulate}");
                assert_eq!(bits(&whole), bits(&dense), "{what}: strided vs dense");
                assert_eq!(bits(&blocks), bits(&whole), "{what}: blocks vs whole");
            }
        }
    }

    /// `gemm_faer_strided` against the plain loops on operands inside larger buffers (row strides
    /// wider than the rows, a destination with a stride and untouched padding), every transpose
    /// combination, shapes from 1 × 1 × 1 through faer's small-product path to its packed one.
    #[test]
    fn strided_faer_products_equal_the_loops_and_leave_the_padding_alone() {
        let mut seed = 7u64;
        for &(m, n, k) in &[(1, 1, 1), (3, 10, 16), (16, 10, 3), (5, 7, 9), (33, 17, 65), (64, 32, 128)] {
            for &(ta, tb) in &[(false, false), (true, false), (false, true), (true, true)] {
                let (ar, ac) = if ta { (k, m) } else { (m, k) };
                let (br, bc) = if tb { (n, k) } else { (k, n) };
                let (lda, ldb, ldc) = (ac + 3, bc + 2, n + 5);
                let a: Vec<f32> = (0..ar * lda).map(|_| lcg(&mut seed)).collect();
                let b: Vec<f32> = (0..br * ldb).map(|_| lcg(&mut seed)).collect();
                // dense copies for the reference
                let ad: Vec<f32> = (0..ar).flat_map(|r| a[r * lda..r * lda + ac].to_vec()).collect();
                let bd: Vec<f32> = (0..br).flat_map(|r| b[r * ldb..r * ldb + bc].to_vec()).collect();
                for accumulate in [false, true] {
                    let c0: Vec<f32> = (0..m * ldc).map(|_| lcg(&mut seed)).collect();
                    let mut want: Vec<f32> = (0..m).flat_map(|r| c0[r * ldc..r * ldc + n].to_vec()).collect();
                    loops::gemm(m, n, k, &ad, ta, &bd, tb, &mut want, accumulate);
                    let mut c = c0.clone();
                    let sa = Strided { data: &a, ld: lda };
                    let sb = Strided { data: &b, ld: ldb };
                    gemm_faer_strided(m, n, k, sa, ta, sb, tb, &mut c, ldc, accumulate);
                    for r in 0..m {
                        for j in 0..ldc {
                            let got = c[r * ldc + j];
                            if j < n {
                                let w = want[r * n + j];
                                let tol = 1e-5 * (k as f32).sqrt() * (1.0 + w.abs());
                                assert!(
                                    (got - w).abs() <= tol,
                                    "{m}x{n}x{k} ta {ta} tb {tb}: C[{r},{j}] {got} vs {w}"
                                );
                            } else {
                                assert_eq!(
                                    got.to_bits(),
                                    c0[r * ldc + j].to_bits(),
                                    "padding C[{r},{j}] written"
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}
