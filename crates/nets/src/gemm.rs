//! Row-major single-precision GEMM, `C (+)= op(A) · op(B)`, three ways:
//!
//! - [`gemm_checked`] / `gemm`: `faer` (or, as the measured alternative, register-blocked plain loops)
//!   on dense row-major operands with optional transposes. `op(A)` is `[m, k]`: with `ta == false`,
//!   `a` holds `[m, k]`; with `ta == true`, `a` holds `[k, m]` and is used transposed. Likewise
//!   `op(B)` is `[k, n]`, stored `[k, n]` (`tb == false`) or `[n, k]` (`tb == true`). `c` holds
//!   `[m, n]`. Used by Linear forward and Conv2d.
//! - `gemm_bc`: strided `C (+)= op(A) · B` with `B`'s rows contiguous, no packing — AVX-512 intrinsics
//!   (6 rows × 64 columns in registers) or portable code; used by the LSTM steps and the Linear
//!   backward pass.
//! - `gemm_nt`: strided dot-product form `C (+)= A · Bᵀ` (both rows along `k`), for the LSTM weight
//!   gradients.
//!
//! The strided kernels give bit-identical results at every instruction-set `Level` (tested), so
//! the AVX-512 path is checked against the portable one. The crossovers were measured with
//! `cargo bench -p nets --bench train_step` (group `gemm`); see [`FAER_MIN_WORK`].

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
    /// The unpacked broadcast kernel (AVX-512 when available); a transposed `B` is packed first.
    Broadcast,
    /// The dot-product kernel for `A · Bᵀ` (`ta == false`, `tb == true`); other cases as `Auto`.
    DotNt,
    /// The packed-panel kernel (AVX-512; the broadcast kernel at other levels).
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

// ---------------------------------------------------------------------------------------------
// Strided broadcast kernel: `C (+)= op(A) · B` with `B` rows contiguous (no packing).

/// Which instruction set a kernel runs with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Level {
    /// AVX-512F intrinsics (x86-64 only).
    Avx512,
    /// The portable code compiled for AVX2 + FMA (x86-64 only).
    Avx2,
    /// The portable code for the baseline target.
    Base,
}

#[cfg(target_arch = "x86_64")]
#[inline]
fn has_avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512dq")
        && std::arch::is_x86_feature_detected!("avx512bw")
        && std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
}

/// The best [`Level`] this CPU supports (AVX-512 needs F, VL, DQ and BW; `NETS_NO_AVX512` set in the
/// environment at the first call caps it at AVX2, e.g. to compare the paths).
#[inline]
pub(crate) fn level() -> Level {
    use std::sync::atomic::{AtomicU8, Ordering};
    // 0 = not yet detected, else 1 + the level's index; detection runs once (races are harmless).
    static LEVEL: AtomicU8 = AtomicU8::new(0);
    const ALL: [Level; 3] = [Level::Avx512, Level::Avx2, Level::Base];
    match LEVEL.load(Ordering::Relaxed) {
        0 => {
            let lv = detect_level();
            LEVEL.store(1 + ALL.iter().position(|&l| l == lv).unwrap_or(2) as u8, Ordering::Relaxed);
            lv
        }
        i => ALL[(i - 1).min(2) as usize],
    }
}

fn detect_level() -> Level {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx512() && std::env::var_os("NETS_NO_AVX512").is_none() {
            return Level::Avx512;
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            return Level::Avx2;
        }
    }
    Level::Base
}

/// The levels this CPU can run, best first (for tests comparing them).
#[cfg(test)]
pub(crate) fn levels() -> Vec<Level> {
    let mut v = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx512() {
            v.push(Level::Avx512);
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            v.push(Level::Avx2);
        }
    }
    v.push(Level::Base);
    v
}

/// One operand of [`gemm_bc`]: a row-major matrix inside a slice, with its row stride.
#[derive(Clone, Copy)]
pub(crate) struct Strided<'a> {
    pub data: &'a [f32],
    /// Distance between consecutive rows.
    pub ld: usize,
}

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
    gemm_bc_at(level(), m, n, k, a, ta, b, c, ldc, accumulate)
}

/// [`gemm_bc`] at a given [`Level`] (which the CPU must support).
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
    match lv {
        #[cfg(target_arch = "x86_64")]
        Level::Avx512 => {
            // SAFETY: the caller only passes Avx512 when the CPU has AVX-512F (see `level`); the
            // bounds were checked above.
            unsafe {
                if ta {
                    avx512::gemm::<true>(m, n, k, a.data, a.ld, b.data, b.ld, c, ldc, accumulate)
                } else {
                    avx512::gemm::<false>(m, n, k, a.data, a.ld, b.data, b.ld, c, ldc, accumulate)
                }
            }
        }
        #[cfg(target_arch = "x86_64")]
        Level::Avx2 => {
            // SAFETY: the caller only passes Avx2 when the CPU has AVX2 and FMA.
            unsafe { portable_avx2(m, n, k, a, ta, b, c, ldc, accumulate) }
        }
        _ => portable(m, n, k, a, ta, b, c, ldc, accumulate),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
fn portable_avx2(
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
    portable(m, n, k, a, ta, b, c, ldc, accumulate)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn portable(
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
        // SAFETY (whole function): the caller guarantees that rows `0..R` of A / C and columns
        // `0..16·(V−1) + popcount(mask)` of B / C are in bounds; masked lanes are never touched.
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
        // SAFETY: as `tile`; `j0 + width <= n` for every block.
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

    /// Sum of the sixteen lanes: `l + 8`, `l + 4`, `l + 2`, `l + 1` (as the portable code).
    #[inline(always)]
    unsafe fn hsum(v: __m512) -> f32 {
        // SAFETY: register-only operations; the caller enables AVX-512F/DQ.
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
        // SAFETY: the caller guarantees rows `0..R` of A / C, rows `0..S` of B and columns `0..k`
        // are in bounds; the tail is read with a mask.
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
        // SAFETY: as `nt_tile`; `j0 + s <= n`.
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

    /// See [`super::gemm_nt`]; bounds are checked by the caller.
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
        let (a, b, c) = (a.as_ptr(), b.as_ptr(), c.as_mut_ptr());
        // SAFETY: row offsets stay below `m`; `super::gemm_nt_at` checked the slice lengths.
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

    /// See [`super::gemm_bc`]; bounds are checked by the caller.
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
        let (a, b, c) = (a.as_ptr(), b.as_ptr(), c.as_mut_ptr());
        let mut i0 = 0;
        // SAFETY: row offsets stay below `m`; `super::gemm_bc_at` checked the slice lengths.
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

// ---------------------------------------------------------------------------------------------
// Packed-panel kernel (AVX-512): `C (+)= op(A) · op(B)` through 32-column panels of `B`.

/// Operand `B` of [`gemm_pk`]: `B[k, n]` stored by rows (`b[p·ld + j]`), or stored transposed
/// (`[n, k]`, `b[j·ld + p]`, e.g. a Linear weight `[out, in]` in `x · Wᵀ`).
#[derive(Clone, Copy)]
pub(crate) enum BOp<'a> {
    Rows(Strided<'a>),
    Trans(Strided<'a>),
}

/// Rows of a register tile of [`gemm_pk`] (× 32 columns: 24 accumulators).
pub(crate) const PK_ROWS: usize = 12;

/// Whether `Linear::forward` (`x[rows, k] · W[n, k]ᵀ`) may take [`gemm_pk`] rather than `faer`
/// (always at AVX-512; at AVX2 only when it leaves out inactive inputs): on AVX-512 or AVX2, with
/// at least 12 rows and 32 outputs (below that the packing does not pay), and `2 ≤ k ≤ 256`, where
/// `faer`'s results are the same bits (tested; for larger `k` it splits the sum into blocks, for
/// `k == 1` it rounds a rank-1 update its own way).
pub(crate) fn pk_forward_ok(rows: usize, n: usize, k: usize) -> bool {
    pk_fast() && rows >= PK_ROWS && n >= 32 && (2..=256).contains(&k)
}

/// Whether [`gemm_pk`] has a vector form at this CPU's [`Level`] (AVX-512 or AVX2 + FMA).
pub(crate) fn pk_fast() -> bool {
    matches!(level(), Level::Avx512 | Level::Avx2)
}

/// `C[m, n] (+)= op(A) · op(B)` with `op(A)` as in [`gemm_bc`]. Each output is summed over
/// `p = 0..k` in order with fused multiply-adds from zero, then stored or added to `C` — the same
/// bits as [`gemm_bc`] (and as `faer` where its products are one chain, see [`pk_forward_ok`]). `B` is
/// copied 32 columns at a time into a contiguous panel (transposed when [`BOp::Trans`]) that stays in
/// L1 while `op(A)` passes over it in 12-row stripes (AVX2: 16 columns, 6-row stripes). Needs
/// AVX-512 or AVX2 to be fast: at the base level it falls back to [`gemm_bc`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_pk(
    m: usize,
    n: usize,
    k: usize,
    a: Strided<'_>,
    ta: bool,
    b: BOp<'_>,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    gemm_pk_at(level(), m, n, k, a, ta, b, c, ldc, accumulate, PkIndex::default())
}

/// Options of [`gemm_pk_at`] for products with known zeros and fused bias.
///
/// - `b_k`: inner indices of `op(B)` (increasing, each `< k`): step `q` of every sum multiplies
///   `op(A)[i, q]` by `op(B)[b_k[q], j]`, so `op(A)` has `b_k.len()` inner columns — the other
///   inner indices are left out, as if they were zero. Leaving out exact-zero terms gives the same
///   values: `acc + 0·b == acc` for finite `b` (only the sign of a zero result can differ, and a
///   non-finite `b` facing a zero is not propagated as NaN).
/// - `c_rows`: output row `i` of the product goes to row `c_rows[i]` of `C` (other rows untouched).
/// - `bias`: `C[i, j] = bias[j] + sum` (with `accumulate == false`): the bits of filling `C` with
///   the bias and accumulating, without the pass over `C`.
#[derive(Clone, Copy, Default)]
pub(crate) struct PkIndex<'a> {
    pub b_k: Option<&'a [u32]>,
    pub c_rows: Option<&'a [u32]>,
    pub bias: Option<&'a [f32]>,
}

/// [`gemm_pk`] at a given [`Level`] (which the CPU must support), with optional index lists.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_pk_at(
    lv: Level,
    m: usize,
    n: usize,
    k: usize,
    a: Strided<'_>,
    ta: bool,
    b: BOp<'_>,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
    ix: PkIndex<'_>,
) {
    if m == 0 || n == 0 {
        return;
    }
    // inner steps: op(A)'s inner dimension
    let kk = ix.b_k.map_or(k, |x| x.len());
    let a_need = if ta { (kk.max(1) - 1) * a.ld + m } else { (m - 1) * a.ld + kk };
    assert!(kk == 0 || a.data.len() >= a_need, "gemm_pk: a too short");
    assert!(ta || a.ld >= kk);
    assert!(!ta || a.ld >= m);
    if let Some(bias) = ix.bias {
        assert!(bias.len() >= n && !accumulate, "gemm_pk: bias");
    }
    match b {
        BOp::Rows(bs) => {
            assert!(bs.ld >= n && (k == 0 || bs.data.len() >= (k - 1) * bs.ld + n), "gemm_pk: b too short")
        }
        BOp::Trans(bs) => {
            assert!(bs.ld >= k && (k == 0 || bs.data.len() >= (n - 1) * bs.ld + k), "gemm_pk: b too short")
        }
    }
    if let Some(kx) = ix.b_k {
        assert!(
            kx.windows(2).all(|w| w[0] < w[1]) && kx.last().is_none_or(|&l| (l as usize) < k),
            "gemm_pk: k index"
        );
    }
    let c_rows_needed = match ix.c_rows {
        Some(cr) => {
            assert!(cr.len() >= m, "gemm_pk: c_rows too short");
            cr[..m].iter().map(|&r| r as usize + 1).max().unwrap_or(0)
        }
        None => m,
    };
    assert!(ldc >= n && c.len() >= (c_rows_needed - 1) * ldc + n, "gemm_pk: c too short");
    #[cfg(target_arch = "x86_64")]
    if matches!(lv, Level::Avx512 | Level::Avx2) {
        // Panel width: 32 columns (two 16-lane vectors) at AVX-512, 16 (two 8-lane) at AVX2; the
        // panel starts at a vector-width boundary so every row is whole aligned vectors.
        let (pw, align) = if lv == Level::Avx512 { (32, 64) } else { (16, 32) };
        PANEL.with(|cell| {
            let mut bufs = cell.borrow_mut();
            let (buf, map) = &mut *bufs;
            let need = kk * pw + align / 4;
            if buf.len() < need {
                buf.resize(need, 0.0);
            }
            let off = buf.as_ptr().align_offset(align).min(align / 4 - 1);
            let panel = &mut buf[off..off + kk * pw];
            // For a transposed B with a k index: each source index's panel row (or u32::MAX).
            let kmap: Option<&[u32]> = match (b, ix.b_k) {
                (BOp::Trans(_), Some(kx)) => {
                    map.clear();
                    map.resize(k, u32::MAX);
                    for (q, &p) in kx.iter().enumerate() {
                        map[p as usize] = q as u32;
                    }
                    Some(&map[..])
                }
                _ => None,
            };
            let (tr, bs) = match b {
                BOp::Rows(bs) => (false, bs),
                BOp::Trans(bs) => (true, bs),
            };
            let g = PkRaw {
                m,
                n,
                k,
                a: a.data.as_ptr(),
                lda: a.ld,
                trans: tr,
                b: bs.data.as_ptr(),
                ldb: bs.ld,
                c: c.as_mut_ptr(),
                ldc,
                accumulate,
                kidx: ix.b_k.map_or(std::ptr::null(), |x| x.as_ptr()),
                kk,
                kmap: kmap.map_or(std::ptr::null(), |x| x.as_ptr()),
                c_rows: ix.c_rows.map_or(std::ptr::null(), |x| x.as_ptr()),
                bias: ix.bias.map_or(std::ptr::null(), |x| x.as_ptr()),
                panel: panel.as_mut_ptr(),
            };
            // SAFETY: the CPU has the level's features (`lv`: AVX-512F/BW/DQ/VL, or AVX2 + FMA);
            // the bounds and index lists were checked above and the panel holds `kk · pw` values,
            // aligned as the kernel loads them.
            unsafe {
                match (lv, ta) {
                    (Level::Avx512, true) => pk512::gemm::<true>(&g),
                    (Level::Avx512, false) => pk512::gemm::<false>(&g),
                    (_, true) => pk256::gemm::<true>(&g),
                    (_, false) => pk256::gemm::<false>(&g),
                }
            }
        });
        return;
    }
    // Other levels: the broadcast kernel on a compacted copy of B (the same sums in the same order).
    let kx: Vec<usize> = ix.b_k.map_or_else(|| (0..k).collect(), |x| x.iter().map(|&p| p as usize).collect());
    let mut bc = vec![0.0f32; kk * n];
    for (q, &p) in kx.iter().enumerate() {
        for j in 0..n {
            bc[q * n + j] = match b {
                BOp::Rows(bs) => bs.data[p * bs.ld + j],
                BOp::Trans(bs) => bs.data[j * bs.ld + p],
            };
        }
    }
    let mut out = vec![0.0f32; m * n];
    gemm_bc_at(lv, m, n, kk, a, ta, Strided { data: &bc, ld: n }, &mut out, n, false);
    for i in 0..m {
        let row = ix.c_rows.map_or(i, |cr| cr[i] as usize);
        for j in 0..n {
            let cv = &mut c[row * ldc + j];
            let v = out[i * n + j];
            *cv = match ix.bias {
                Some(bias) => bias[j] + v,
                None if accumulate => *cv + v,
                None => v,
            };
        }
    }
}

/// One product of [`gemm_pk_at`], as raw parts for the vector kernels (bounds checked by the caller).
#[cfg(target_arch = "x86_64")]
struct PkRaw {
    m: usize,
    n: usize,
    k: usize,
    a: *const f32,
    lda: usize,
    trans: bool,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
    accumulate: bool,
    /// `kk` inner indices, or null for `0..k` (then `kk == k`).
    kidx: *const u32,
    kk: usize,
    /// For a transposed `B` with `kidx`: source index → panel row (`u32::MAX`: skipped).
    kmap: *const u32,
    /// Output row → row of `C`, or null for the identity.
    c_rows: *const u32,
    /// `n` values added to every output row instead of `C`, or null.
    bias: *const f32,
    /// `kk` rows of one panel's width.
    panel: *mut f32,
}

thread_local! {
    /// The panel of `gemm_pk` and its index map.
    static PANEL: RefCell<(Vec<f32>, Vec<u32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// Writes to `out` the indices of the columns of `x[rows, cols]` (row stride `cols`) holding a
/// value other than ±0 (NaN counts as non-zero).
pub(crate) fn nonzero_columns(x: &[f32], rows: usize, cols: usize, out: &mut Vec<u32>) {
    out.clear();
    assert!(x.len() >= rows * cols, "nonzero_columns: x too short");
    #[cfg(target_arch = "x86_64")]
    if level() == Level::Avx512 {
        // SAFETY: the CPU has AVX-512F (`level`); `x` holds `rows · cols` values (checked).
        unsafe { pk512::nonzero_columns(x.as_ptr(), rows, cols, out) };
        return;
    }
    crate::simd::nonzero_columns_scan(x, rows, cols, out);
}

/// `out[rows, cols.len()]` = the columns `cols` (each `< ld`) of `x[rows, ld]`.
pub(crate) fn gather_columns(x: &[f32], rows: usize, ld: usize, cols: &[u32], out: &mut Vec<f32>) {
    assert!(x.len() >= rows * ld && cols.iter().all(|&c| (c as usize) < ld), "gather_columns: bounds");
    out.clear();
    #[cfg(target_arch = "x86_64")]
    if level() == Level::Avx512 {
        out.reserve(rows * cols.len());
        // SAFETY: the CPU has AVX-512F; every index is inside `x` (checked) and `out` has room for
        // `rows · cols.len()` values, which are all written before the length is set.
        unsafe {
            pk512::gather_columns(x.as_ptr(), rows, ld, cols, out.as_mut_ptr());
            out.set_len(rows * cols.len());
        }
        return;
    }
    out.reserve(rows * cols.len());
    for r in 0..rows {
        let src = &x[r * ld..(r + 1) * ld];
        out.extend(cols.iter().map(|&c| src[c as usize]));
    }
}

#[cfg(target_arch = "x86_64")]
mod pk512 {
    use std::arch::x86_64::*;

    /// See [`super::nonzero_columns`]; `x` holds `rows · cols` values.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn nonzero_columns(x: *const f32, rows: usize, cols: usize, out: &mut Vec<u32>) {
        // SAFETY: every load stays inside row `r` of `x` (masked at the end of a row).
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

    /// See [`super::gather_columns`]; bounds are checked by the caller.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn gather_columns(x: *const f32, rows: usize, ld: usize, cols: &[u32], out: *mut f32) {
        // SAFETY: every index in `cols` is below `ld`, so each gather reads inside row `r`; `out`
        // holds `rows · cols.len()` values.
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

    use super::PkRaw as Gemm;

    /// `R` rows × 32 columns over a packed panel (`kk` rows of 32 values); `m0`, `m1` mask the
    /// stores of the two 16-column halves. `crow` (null: rows `0..R` of `c`) gives each output
    /// row's row of `c`; `bias` (null: none) the 32 values added instead of `C`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn tile<const TA: bool, const R: usize>(
        kk: usize,
        a: *const f32,
        lda: usize,
        panel: *const f32,
        c: *mut f32,
        ldc: usize,
        crow: *const u32,
        bias: *const f32,
        m0: __mmask16,
        m1: __mmask16,
        accumulate: bool,
    ) {
        // SAFETY (whole function): rows `0..R` and `kk` inner steps of A are in bounds, the panel
        // holds `32·kk` values, `bias` (if not null) 32 masked values, and only the columns of C
        // selected by `m0`/`m1` are touched.
        unsafe {
            let mut acc0 = [_mm512_setzero_ps(); R];
            let mut acc1 = [_mm512_setzero_ps(); R];
            let mut bp = panel;
            let mut ap = a;
            for _ in 0..kk {
                let b0 = _mm512_loadu_ps(bp);
                let b1 = _mm512_loadu_ps(bp.add(16));
                for r in 0..R {
                    let av = _mm512_set1_ps(if TA { *ap.add(r) } else { *ap.add(r * lda) });
                    acc0[r] = _mm512_fmadd_ps(av, b0, acc0[r]);
                    acc1[r] = _mm512_fmadd_ps(av, b1, acc1[r]);
                }
                bp = bp.add(32);
                ap = if TA { ap.add(lda) } else { ap.add(1) };
            }
            let (bias0, bias1) = if bias.is_null() {
                (_mm512_setzero_ps(), _mm512_setzero_ps())
            } else {
                (_mm512_maskz_loadu_ps(m0, bias), _mm512_maskz_loadu_ps(m1, bias.add(16)))
            };
            for r in 0..R {
                let cr = if crow.is_null() { c.add(r * ldc) } else { c.add(*crow.add(r) as usize * ldc) };
                let (mut s0, mut s1) = (acc0[r], acc1[r]);
                if !bias.is_null() {
                    s0 = _mm512_add_ps(bias0, s0);
                    s1 = _mm512_add_ps(bias1, s1);
                } else if accumulate {
                    s0 = _mm512_add_ps(_mm512_maskz_loadu_ps(m0, cr), s0);
                    s1 = _mm512_add_ps(_mm512_maskz_loadu_ps(m1, cr.add(16)), s1);
                }
                if m0 == 0xffff && m1 == 0xffff {
                    _mm512_storeu_ps(cr, s0);
                    _mm512_storeu_ps(cr.add(16), s1);
                } else {
                    _mm512_mask_storeu_ps(cr, m0, s0);
                    _mm512_mask_storeu_ps(cr.add(16), m1, s1);
                }
            }
        }
    }

    /// In-register transpose of a 16 × 16 block: lane `j` of `r[i]` moves to lane `i` of `r[j]`.
    #[inline(always)]
    unsafe fn transpose16(r: &mut [__m512; 16]) {
        // SAFETY: register-only operations; the caller enables AVX-512F.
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
    unsafe fn pack(g: &Gemm, j0: usize, w: usize) {
        // SAFETY: the caller guarantees columns `j0..j0 + w` and the selected rows of B are in
        // bounds and the panel holds `32·kk` values.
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
                        _mm512_storeu_ps(d.add(16), _mm512_maskz_loadu_ps(m1, src.add(16)));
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
                                let row =
                                    if g.kmap.is_null() { p0 + q } else { *g.kmap.add(p0 + q) as usize };
                                _mm512_storeu_ps(panel.add(row * 32 + 16 * half), *rq);
                            }
                        }
                    }
                    p0 += 16;
                }
            }
        }
    }

    /// See [`super::gemm_pk_at`]; bounds are checked by the caller.
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw")]
    pub(super) unsafe fn gemm<const TA: bool>(g: &Gemm) {
        // SAFETY: every tile lies inside `m × n` (rows mapped through `c_rows`); the caller checked
        // the slice lengths, the index lists and the panel's size.
        unsafe {
            let mut j0 = 0;
            while j0 < g.n {
                let w = (g.n - j0).min(32);
                pack(g, j0, w);
                let m0: __mmask16 = if w >= 16 { 0xffff } else { (1u16 << w) - 1 };
                let m1: __mmask16 = if w >= 32 { 0xffff } else { (1u16 << w.saturating_sub(16)) - 1 };
                let bias = if g.bias.is_null() { g.bias } else { g.bias.add(j0) };
                let mut i0 = 0;
                while i0 < g.m {
                    let r = (g.m - i0).min(super::PK_ROWS);
                    let ai = if TA { g.a.add(i0) } else { g.a.add(i0 * g.lda) };
                    let (ci, crow) = if g.c_rows.is_null() {
                        (g.c.add(i0 * g.ldc + j0), std::ptr::null())
                    } else {
                        (g.c.add(j0), g.c_rows.add(i0))
                    };
                    let (kk, lda, pp, ldc, acc) = (g.kk, g.lda, g.panel, g.ldc, g.accumulate);
                    macro_rules! go {
                        ($($rr:literal)*) => {
                            match r {
                                $($rr => tile::<TA, $rr>(kk, ai, lda, pp, ci, ldc, crow, bias, m0, m1, acc),)*
                                _ => unreachable!(),
                            }
                        };
                    }
                    go!(12 11 10 9 8 7 6 5 4 3 2 1);
                    i0 += r;
                }
                j0 += w;
            }
        }
    }
}

/// The AVX2 + FMA form of the packed kernel: 6 × 16 register tiles (12 accumulators of 8 lanes)
/// over 16-column panels, each output the same chain as at the other levels.
#[cfg(target_arch = "x86_64")]
mod pk256 {
    use std::arch::x86_64::*;

    /// Panel width (columns of `B` per panel).
    const PW: usize = 16;
    /// Rows of a register tile.
    const TR: usize = 6;

    use super::PkRaw as Gemm;

    /// `R` rows × `w` (≤ 16) columns over a packed panel (`kk` rows of 16 values, zero past `w`).
    /// `crow` (null: rows `0..R` of `c`) gives each output row's row of `c`; `bias` (null: none)
    /// the `w` values added instead of `C`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn tile<const TA: bool, const R: usize>(
        kk: usize,
        a: *const f32,
        lda: usize,
        panel: *const f32,
        c: *mut f32,
        ldc: usize,
        crow: *const u32,
        bias: *const f32,
        w: usize,
        accumulate: bool,
    ) {
        // SAFETY (whole function): rows `0..R` and `kk` inner steps of A are in bounds, the panel
        // holds `16·kk` values, `bias` (if not null) `w` values, and only columns `0..w` of C are
        // touched.
        unsafe {
            let mut acc0 = [_mm256_setzero_ps(); R];
            let mut acc1 = [_mm256_setzero_ps(); R];
            let mut bp = panel;
            let mut ap = a;
            for _ in 0..kk {
                let b0 = _mm256_load_ps(bp);
                let b1 = _mm256_load_ps(bp.add(8));
                for r in 0..R {
                    let av = _mm256_broadcast_ss(&*(if TA { ap.add(r) } else { ap.add(r * lda) }));
                    acc0[r] = _mm256_fmadd_ps(av, b0, acc0[r]);
                    acc1[r] = _mm256_fmadd_ps(av, b1, acc1[r]);
                }
                bp = bp.add(PW);
                ap = if TA { ap.add(lda) } else { ap.add(1) };
            }
            let full = w == PW;
            let mut tmp = [0.0f32; PW];
            let (bias0, bias1) = if bias.is_null() {
                (_mm256_setzero_ps(), _mm256_setzero_ps())
            } else if full {
                (_mm256_loadu_ps(bias), _mm256_loadu_ps(bias.add(8)))
            } else {
                std::ptr::copy_nonoverlapping(bias, tmp.as_mut_ptr(), w);
                (_mm256_loadu_ps(tmp.as_ptr()), _mm256_loadu_ps(tmp.as_ptr().add(8)))
            };
            for r in 0..R {
                let cr = if crow.is_null() { c.add(r * ldc) } else { c.add(*crow.add(r) as usize * ldc) };
                let (mut s0, mut s1) = (acc0[r], acc1[r]);
                if !bias.is_null() {
                    s0 = _mm256_add_ps(bias0, s0);
                    s1 = _mm256_add_ps(bias1, s1);
                } else if accumulate {
                    if full {
                        s0 = _mm256_add_ps(_mm256_loadu_ps(cr), s0);
                        s1 = _mm256_add_ps(_mm256_loadu_ps(cr.add(8)), s1);
                    } else {
                        std::ptr::copy_nonoverlapping(cr, tmp.as_mut_ptr(), w);
                        s0 = _mm256_add_ps(_mm256_loadu_ps(tmp.as_ptr()), s0);
                        s1 = _mm256_add_ps(_mm256_loadu_ps(tmp.as_ptr().add(8)), s1);
                    }
                }
                if full {
                    _mm256_storeu_ps(cr, s0);
                    _mm256_storeu_ps(cr.add(8), s1);
                } else {
                    _mm256_storeu_ps(tmp.as_mut_ptr(), s0);
                    _mm256_storeu_ps(tmp.as_mut_ptr().add(8), s1);
                    std::ptr::copy_nonoverlapping(tmp.as_ptr(), cr, w);
                }
            }
        }
    }

    /// In-register transpose of an 8 × 8 block: lane `j` of `r[i]` moves to lane `i` of `r[j]`.
    #[inline(always)]
    unsafe fn transpose8(r: &mut [__m256; 8]) {
        // SAFETY: register-only operations; the caller enables AVX2.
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
    unsafe fn pack(g: &Gemm, j0: usize, w: usize) {
        // SAFETY: the caller guarantees columns `j0..j0 + w` and the selected rows of B are in
        // bounds and the panel holds `16·kk` values.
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

    /// See [`super::gemm_pk_at`]; bounds are checked by the caller.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn gemm<const TA: bool>(g: &Gemm) {
        // SAFETY: every tile lies inside `m × n` (rows mapped through `c_rows`); the caller checked
        // the slice lengths, the index lists and the panel's size (32-byte aligned).
        unsafe {
            let mut j0 = 0;
            while j0 < g.n {
                let w = (g.n - j0).min(PW);
                pack(g, j0, w);
                let bias = if g.bias.is_null() { g.bias } else { g.bias.add(j0) };
                let mut i0 = 0;
                while i0 < g.m {
                    let r = (g.m - i0).min(TR);
                    let ai = if TA { g.a.add(i0) } else { g.a.add(i0 * g.lda) };
                    let (ci, crow) = if g.c_rows.is_null() {
                        (g.c.add(i0 * g.ldc + j0), std::ptr::null())
                    } else {
                        (g.c.add(j0), g.c_rows.add(i0))
                    };
                    let (kk, lda, pp, ldc, acc) = (g.kk, g.lda, g.panel, g.ldc, g.accumulate);
                    macro_rules! go {
                        ($($rr:literal)*) => {
                            match r {
                                $($rr => tile::<TA, $rr>(kk, ai, lda, pp, ci, ldc, crow, bias, w, acc),)*
                                _ => unreachable!(),
                            }
                        };
                    }
                    go!(6 5 4 3 2 1);
                    i0 += r;
                }
                j0 += w;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Dot-product kernel: `C (+)= A · Bᵀ` with both operands' rows running along `k` (no packing).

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
    gemm_nt_at(level(), m, n, k, a, b, c, ldc, accumulate)
}

/// [`gemm_nt`] at a given [`Level`] (which the CPU must support).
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
    match lv {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: Avx512 is only passed when the CPU has AVX-512F/DQ (see `level`); bounds checked above.
        Level::Avx512 => unsafe { avx512::gemm_nt(m, n, k, a.data, a.ld, b.data, b.ld, c, ldc, accumulate) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: Avx2 is only passed when the CPU has AVX2 and FMA.
        Level::Avx2 => unsafe { nt_portable_avx2(m, n, k, a, b, c, ldc, accumulate) },
        _ => nt_portable(m, n, k, a, b, c, ldc, accumulate),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
fn nt_portable_avx2(
    m: usize,
    n: usize,
    k: usize,
    a: Strided<'_>,
    b: Strided<'_>,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    nt_portable(m, n, k, a, b, c, ldc, accumulate)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn nt_portable(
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

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f32 {
        *seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        ((*seed >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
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
                for lv in levels() {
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
                            "{lv:?} differs from the best level at {m}x{n}x{k}"
                        ),
                    }
                }
            }
        }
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
                    for lv in levels() {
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
                                "{lv:?} differs from the best level at {m}x{n}x{k} ta={ta}"
                            ),
                        }
                    }
                }
            }
        }
    }

    /// The packed kernel gives the bits of the portable broadcast kernel (the same chain per output),
    /// for both forms of `B`, every remainder of the 12 × 32 tiles, strides and accumulation.
    #[test]
    fn gemm_pk_equals_gemm_bc_bitwise() {
        let mut seed = 17u64;
        for &(m, n, k) in &[
            (1, 1, 1),
            (3, 5, 7),
            (12, 32, 16),
            (13, 33, 17),
            (11, 31, 15),
            (25, 64, 40),
            (64, 256, 4),
            (2, 256, 64),
            (64, 47, 33),
            (5, 17, 0),
        ] {
            for ta in [false, true] {
                for trans in [false, true] {
                    for accumulate in [false, true] {
                        let lda = if ta { m + 2 } else { k + 3 };
                        let a: Vec<f32> = (0..(if ta { k.max(1) * lda } else { m * lda }))
                            .map(|_| lcg(&mut seed))
                            .collect();
                        let ldb = if trans { k + 1 } else { n + 5 };
                        let b: Vec<f32> = (0..(if trans { n * ldb } else { k.max(1) * ldb }))
                            .map(|_| lcg(&mut seed))
                            .collect();
                        // B in rows form for the reference
                        let mut rows = vec![0.0f32; k.max(1) * n];
                        for p in 0..k {
                            for j in 0..n {
                                rows[p * n + j] = if trans { b[j * ldb + p] } else { b[p * ldb + j] };
                            }
                        }
                        let ldc = n + 1;
                        let c0: Vec<f32> = (0..m * ldc).map(|_| lcg(&mut seed)).collect();
                        let sa = Strided { data: &a, ld: lda };
                        let mut want = c0.clone();
                        gemm_bc_at(
                            Level::Base,
                            m,
                            n,
                            k,
                            sa,
                            ta,
                            Strided { data: &rows, ld: n },
                            &mut want,
                            ldc,
                            accumulate,
                        );
                        for lv in levels() {
                            let sb = Strided { data: &b, ld: ldb };
                            let bop = if trans { BOp::Trans(sb) } else { BOp::Rows(sb) };
                            let mut c = c0.clone();
                            gemm_pk_at(lv, m, n, k, sa, ta, bop, &mut c, ldc, accumulate, PkIndex::default());
                            assert!(
                                c.iter().zip(&want).all(|(x, y)| x.to_bits() == y.to_bits()),
                                "{lv:?} {m}x{n}x{k} ta={ta} trans={trans} acc={accumulate}"
                            );
                        }
                    }
                }
            }
        }
    }

    /// With a k index over data whose skipped terms are zero, and with mapped output rows, the
    /// packed kernel gives the bits of the dense broadcast kernel; `nonzero_columns` finds the
    /// columns to keep.
    #[test]
    fn gemm_pk_index_lists_equal_dense_bitwise() {
        let mut seed = 31u64;
        for &(m, n, k) in &[(12, 32, 16), (13, 33, 40), (64, 256, 64), (7, 50, 33), (25, 64, 1)] {
            for ta in [false, true] {
                for trans in [false, true] {
                    for accumulate in [false, true] {
                        // every third inner index (and index 1) is zero in op(A)
                        let dead = |p: usize| p.is_multiple_of(3) || p == 1;
                        let lda = if ta { m + 2 } else { k + 3 };
                        let mut a: Vec<f32> =
                            (0..(if ta { k * lda } else { m * lda })).map(|_| lcg(&mut seed)).collect();
                        for i in 0..m {
                            for p in (0..k).filter(|&p| dead(p)) {
                                a[if ta { p * lda + i } else { i * lda + p }] = 0.0;
                            }
                        }
                        let ldb = if trans { k + 1 } else { n + 5 };
                        let b: Vec<f32> =
                            (0..(if trans { n * ldb } else { k * ldb })).map(|_| lcg(&mut seed)).collect();
                        let mut rows = vec![0.0f32; k * n];
                        for p in 0..k {
                            for j in 0..n {
                                rows[p * n + j] = if trans { b[j * ldb + p] } else { b[p * ldb + j] };
                            }
                        }
                        // output row i goes to C row 2i + 1
                        let c_rows: Vec<u32> = (0..m as u32).map(|i| 2 * i + 1).collect();
                        let ldc = n + 1;
                        let c0: Vec<f32> = (0..(2 * m + 1) * ldc).map(|_| lcg(&mut seed)).collect();
                        let sa = Strided { data: &a, ld: lda };
                        let mut dense = vec![0.0f32; m * n];
                        gemm_bc_at(
                            Level::Base,
                            m,
                            n,
                            k,
                            sa,
                            ta,
                            Strided { data: &rows, ld: n },
                            &mut dense,
                            n,
                            false,
                        );
                        let mut want = c0.clone();
                        for i in 0..m {
                            for j in 0..n {
                                let cv = &mut want[(2 * i + 1) * ldc + j];
                                *cv = if accumulate { *cv + dense[i * n + j] } else { dense[i * n + j] };
                            }
                        }
                        // the kept indices, as nonzero_columns finds them in op(A) laid out [m, k]
                        let mut opa = vec![0.0f32; m * k];
                        for i in 0..m {
                            for p in 0..k {
                                opa[i * k + p] = if ta { a[p * lda + i] } else { a[i * lda + p] };
                            }
                        }
                        let mut kx = Vec::new();
                        nonzero_columns(&opa, m, k, &mut kx);
                        assert_eq!(kx, (0..k as u32).filter(|&p| !dead(p as usize)).collect::<Vec<_>>());
                        for lv in levels() {
                            let mut scan = Vec::new();
                            crate::simd::nonzero_columns_scan_at(lv, &opa, m, k, &mut scan);
                            assert_eq!(scan, kx, "{lv:?}: portable scan");
                        }
                        // op(A) compacted to the kept inner indices, stored as `ta` says
                        let kk = kx.len();
                        let ldac = if ta { m } else { kk.max(1) };
                        let mut ac = vec![0.0f32; (if ta { kk } else { m }) * ldac + 1];
                        for i in 0..m {
                            for (q, &p) in kx.iter().enumerate() {
                                ac[if ta { q * ldac + i } else { i * ldac + q }] = opa[i * k + p as usize];
                            }
                        }
                        for lv in levels() {
                            let sb = Strided { data: &b, ld: ldb };
                            let bop = if trans { BOp::Trans(sb) } else { BOp::Rows(sb) };
                            let mut c = c0.clone();
                            let ix = PkIndex { b_k: Some(&kx), c_rows: Some(&c_rows), bias: None };
                            let sac = Strided { data: &ac, ld: ldac };
                            gemm_pk_at(lv, m, n, k, sac, ta, bop, &mut c, ldc, accumulate, ix);
                            assert!(
                                c.iter().zip(&want).all(|(x, y)| x.to_bits() == y.to_bits()),
                                "{lv:?} {m}x{n}x{k} ta={ta} trans={trans} acc={accumulate}"
                            );
                            if !accumulate {
                                // a fused bias gives the bits of bias-filled C plus the product
                                let bias: Vec<f32> = (0..n).map(|j| j as f32 * 0.25 - 3.0).collect();
                                let mut c2 = c0.clone();
                                let ix = PkIndex { b_k: Some(&kx), c_rows: None, bias: Some(&bias) };
                                gemm_pk_at(lv, m, n, k, sac, ta, bop, &mut c2, ldc, false, ix);
                                for i in 0..m {
                                    for j in 0..n {
                                        let w = bias[j] + dense[i * n + j];
                                        assert_eq!(c2[i * ldc + j].to_bits(), w.to_bits(), "{lv:?} bias");
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    /// Where `Linear::forward` uses the packed kernel instead of `faer` (AVX-512 or AVX2, see
    /// [`pk_forward_ok`]), `faer`'s product is one chain per output too: the same bits, so switching
    /// kernels changes no training run. (`faer` treats `k == 1` as a rank-1 update with its own
    /// rounding, which is why `k == 1` stays with it.)
    #[test]
    fn gemm_pk_equals_faer_on_linear_forward_shapes() {
        if !pk_fast() {
            return; // the switch is only made at the AVX-512 and AVX2 levels
        }
        let mut seed = 23u64;
        for &(m, n, k) in &[
            (64, 256, 4),
            (64, 256, 256),
            (256, 256, 256),
            (12, 32, 2),
            (13, 33, 3),
            (50, 100, 200),
            (64, 64, 5),
            (300, 40, 255),
        ] {
            assert!(pk_forward_ok(m, n, k));
            let a: Vec<f32> = (0..m * k).map(|_| lcg(&mut seed)).collect();
            let w: Vec<f32> = (0..n * k).map(|_| lcg(&mut seed)).collect();
            let bias: Vec<f32> = (0..m * n).map(|_| lcg(&mut seed)).collect();
            let mut f = bias.clone();
            faer_gemm(m, n, k, &a, false, &w, true, &mut f, true);
            let mut c = bias.clone();
            gemm_pk(
                m,
                n,
                k,
                Strided { data: &a, ld: k },
                false,
                BOp::Trans(Strided { data: &w, ld: k }),
                &mut c,
                n,
                true,
            );
            let differ = c.iter().zip(&f).filter(|(x, y)| x.to_bits() != y.to_bits()).count();
            assert_eq!(differ, 0, "{m}x{n}x{k}: {differ} of {} outputs differ from faer", m * n);
        }
        assert!(!pk_forward_ok(64, 256, 1) && !pk_forward_ok(64, 256, 257) && !pk_forward_ok(1, 256, 256));
    }
}
