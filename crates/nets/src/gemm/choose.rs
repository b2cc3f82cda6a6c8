//! Which kernel each product of a Linear layer takes, and the product itself: `faer`, the
//! broadcast kernel (`gemm_bc`) or the packed kernel (`gemm_pk`), the latter leaving out the
//! inputs (forward) or outputs (backward) that are zero in every row of the batch — ReLU units
//! inactive for the whole batch. Every path gives the same bits (tested), so the choice is speed
//! only; the thresholds were measured with `cargo bench -p nets --bench train_step`.
//!
//! - Forward `y = x · Wᵀ + b`: the packed kernel where [`pk_forward_ok_at`] allows it — at AVX-512
//!   always, skipping the zero inputs once a sixteenth of them are zero; at AVX2 only when it skips
//!   (at least 30 % of the inputs zero), as `faer` is faster on the dense product there.
//! - Backward: for weights up to 256 KiB ([`L2_WEIGHTS`]) with at least 32 inputs, the packed
//!   kernel (AVX-512 always; AVX2 only with at least an eighth of the output gradients zero, else
//!   `faer`); other weights up to 256 KiB at AVX-512 the broadcast kernel; the rest `faer`.
//! - The LSTM's strided products ([`strided_product`], [`strided_product_nt`]): the broadcast or
//!   dot-product kernel where a Linear's backward product takes the broadcast kernel
//!   ([`unpacked_at`]), else `faer` on the same strided views. Unlike the Linear paths these two
//!   give the same values up to rounding, not the same bits.
//!
//! `NETS_NO_SKIP` set in the environment at the first call turns the skipping off (to compare).

use super::bc::gemm_bc_at;
use super::columns::{gather_columns_at, nonzero_columns_at};
use super::nt::gemm_nt_at;
use super::pk::{PkIndex, gemm_pk_at, pk_fast_at, pk_forward_ok_at};
use super::{BOp, Strided, gemm, gemm_column_blocks, gemm_faer_strided};
use simd::Level;

/// The largest weight matrix (in values: 256 KiB of `f32`, e.g. 256 × 256) whose backward products
/// take the vector kernels: the unpacked AVX-512 kernel beats `faer` while the weights stay in L2;
/// for larger ones (the CNN's 576 → 512) and without AVX-512 `faer`'s packed kernels win. The
/// packed-panel kernel beats `faer` once a row of the result fills a panel (at least 32 inputs).
pub(crate) const L2_WEIGHTS: usize = 65_536;

/// The kernel a product took (reported for tests).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Path {
    /// `faer` on the dense operands.
    Faer,
    /// The broadcast kernel `gemm_bc` on the dense operands.
    Broadcast,
    /// The packed kernel on the dense operands.
    Packed,
    /// The packed kernel leaving out the columns that are zero in every row.
    PackedSkipping,
}

/// `y[rows, o] = x[rows, i] · w[o, i]ᵀ + bias[o]` at [`simd::level()`]; see [`linear_forward_at`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn linear_forward(
    rows: usize,
    i: usize,
    o: usize,
    x: &[f32],
    w: &[f32],
    bias: &[f32],
    y: &mut [f32],
) -> Path {
    linear_forward_at(simd::level(), rows, i, o, x, w, bias, y)
}

/// `y[rows, o] = x[rows, i] · w[o, i]ᵀ + bias[o]` (all row-major) at level `lv`: through the packed
/// kernel where [`pk_forward_ok_at`] allows it and it pays (see the module), leaving out the inputs
/// that are zero in every row when enough are; else `faer` on `y` filled with the bias. Every path
/// gives the same bits.
#[allow(clippy::too_many_arguments)]
pub(crate) fn linear_forward_at(
    lv: Level,
    rows: usize,
    i: usize,
    o: usize,
    x: &[f32],
    w: &[f32],
    bias: &[f32],
    y: &mut [f32],
) -> Path {
    let (x, w, bias, y) = (&x[..rows * i], &w[..o * i], &bias[..o], &mut y[..rows * o]);
    let ws = BOp::Trans(Strided { data: w, ld: i });
    let packed = pk_forward_ok_at(lv, rows, o, i).then(|| {
        SPARSE.with(|cell| {
            let (kx, xc) = &mut *cell.borrow_mut();
            nonzero_columns_at(lv, x, rows, i, kx);
            let mut ix = PkIndex { b_k: None, c_rows: None, bias: Some(bias) };
            if worth_skipping(lv, kx.len(), i, true) {
                // x's non-zero columns, compacted
                let kk = kx.len();
                gather_columns_at(lv, x, rows, i, kx, xc);
                ix.b_k = Some(kx);
                let xs = Strided { data: xc, ld: kk.max(1) };
                gemm_pk_at(lv, rows, o, i, xs, false, ws, y, o, false, ix);
                return Some(Path::PackedSkipping);
            }
            if lv == Level::Avx512 {
                let xs = Strided { data: x, ld: i };
                gemm_pk_at(lv, rows, o, i, xs, false, ws, y, o, false, ix);
                return Some(Path::Packed);
            }
            None // dense at AVX2: faer's kernels are faster there, with the same bits
        })
    });
    if let Some(Some(path)) = packed {
        return path;
    }
    if rows <= FWD_T_ROWS && o * i >= FWD_T_WEIGHTS {
        return FWD_T.with(|cell| {
            // yᵀ [o, rows] = bias + W [o, i] · xᵀ, then put back
            let yt = &mut *cell.borrow_mut();
            yt.clear();
            yt.resize(o * rows, 0.0);
            for (row, &b) in yt.chunks_exact_mut(rows).zip(bias) {
                row.fill(b);
            }
            // the batch in two halves of columns (the same bits; ≈ 1.5 % of the simnav CNN's
            // step, a tenth of this product alone)
            let (ws, xs) = (Strided { data: w, ld: i }, Strided { data: x, ld: i });
            gemm_column_blocks(rows.div_ceil(2), o, rows, i, ws, false, xs, true, yt, rows, true);
            for (r, yr) in y.chunks_exact_mut(o).enumerate() {
                for (j, v) in yr.iter_mut().enumerate() {
                    *v = yt[j * rows + r];
                }
            }
            Path::Faer
        });
    }
    for r in 0..rows {
        y[r * o..(r + 1) * o].copy_from_slice(bias);
    }
    gemm(rows, o, i, x, false, w, true, y, true);
    Path::Faer
}

/// The weight columns per block of a large Linear layer's input-gradient product `gy · W`
/// (more than [`L2_WEIGHTS`] weights, through `faer`; see [`gemm_column_blocks`]): the simnav
/// CNN's `32 × 2592 × 256` ran ≈ 2 % of its train step faster as 192-column blocks (96–432 all
/// within noise of it) than whole.
const DX_BLOCK_COLUMNS: usize = 192;

/// The most rows (batch) and the fewest weights for which [`linear_forward_at`]'s `faer` path
/// computes `yᵀ = W · xᵀ` and transposes it back: on the CNNs' FC layers (2592 → 256, 1600 → 512,
/// batch 32) ≈ 10 % faster than `y = x · Wᵀ` (`faer` packs the small `x` rather than the large
/// `W`), with the same bits (tested).
const FWD_T_ROWS: usize = 64;
const FWD_T_WEIGHTS: usize = 1 << 18;

thread_local! {
    /// `yᵀ` of [`linear_forward_at`]'s transposed path.
    static FWD_T: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The products of the backward pass of [`linear_forward`] at [`simd::level()`]; see
/// [`linear_backward_at`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn linear_backward(
    rows: usize,
    i: usize,
    o: usize,
    x: &[f32],
    w: &[f32],
    gy: &[f32],
    gw: &mut [f32],
    gx: Option<&mut [f32]>,
    store: bool,
) -> Path {
    linear_backward_at(simd::level(), rows, i, o, x, w, gy, gw, gx, store)
}

/// The products of the backward pass of `y[rows, o] = x[rows, i] · w[o, i]ᵀ + b` at level `lv`,
/// from the output gradient `gy[rows, o]`: the weight gradient `gw[o, i] (+)= gyᵀ · x` (written
/// when `store` — the same values as adding to zero: a sum started from +0 is never −0 — else
/// added) and, when `gx` is given, the input gradient `gx[rows, i] = gy · w`. On the packed path
/// the outputs whose gradient is zero in every row are left out when enough are: their
/// weight-gradient rows are +0 (or unchanged when accumulating) and they drop out of the input
/// gradient's sums — the same values. The bias gradient is the caller's (a sum over rows).
#[allow(clippy::too_many_arguments)]
pub(crate) fn linear_backward_at(
    lv: Level,
    rows: usize,
    i: usize,
    o: usize,
    x: &[f32],
    w: &[f32],
    gy: &[f32],
    gw: &mut [f32],
    gx: Option<&mut [f32]>,
    store: bool,
) -> Path {
    let (x, w, gy, gw) = (&x[..rows * i], &w[..o * i], &gy[..rows * o], &mut gw[..o * i]);
    let small = o * i <= L2_WEIGHTS;
    if small && i >= 32 && pk_fast_at(lv) {
        return SPARSE.with(|cell| {
            let (ox, gyc) = &mut *cell.borrow_mut();
            backward_packed(lv, rows, i, o, x, w, gy, gw, gx, store, ox, gyc)
        });
    }
    let unpacked = unpacked_at(lv, o * i);
    // dW [o, i] += gyᵀ [o, rows] · x [rows, i]
    let gys = Strided { data: gy, ld: o };
    let xs = Strided { data: x, ld: i };
    if unpacked {
        gemm_bc_at(lv, o, i, rows, gys, true, xs, gw, i, !store);
    } else {
        gemm(o, i, rows, gy, true, x, false, gw, !store);
    }
    if let Some(gx) = gx {
        // dx [rows, i] = gy [rows, o] · W [o, i]
        if unpacked {
            gemm_bc_at(lv, rows, i, o, gys, false, Strided { data: w, ld: i }, gx, i, false);
        } else if o * i > L2_WEIGHTS {
            // in blocks of weight columns (the same bits; ≈ 2 % of the simnav CNN's step)
            let ws = Strided { data: w, ld: i };
            gemm_column_blocks(DX_BLOCK_COLUMNS, rows, i, o, gys, false, ws, false, gx, i, false);
        } else {
            gemm(rows, i, o, gy, false, w, false, gx, false);
        }
    }
    if unpacked { Path::Broadcast } else { Path::Faer }
}

/// Whether a product whose weight matrix has `weights` values takes the unpacked strided kernels
/// (`gemm_bc`, `gemm_nt`) at level `lv` rather than `faer`: at AVX-512 while the weights stay in
/// L2 ([`L2_WEIGHTS`]). Without AVX-512 those kernels run their auto-vectorised portable body,
/// which `faer`'s packed kernels beat (65 % of a DRQN update on the UAV study's 1600 → 512 LSTM
/// on an AVX2 machine before the LSTM took this rule; docs/PERFORMANCE.md).
pub(crate) fn unpacked_at(lv: Level, weights: usize) -> bool {
    lv == Level::Avx512 && weights <= L2_WEIGHTS
}

/// `C (+)= op(A) · B` on strided operands (`B`'s rows contiguous; see `gemm_bc`) for a product
/// whose weight matrix has `weights` values: `gemm_bc` where [`unpacked_at`], else `faer`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn strided_product(
    weights: usize,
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
    let lv = simd::level();
    if unpacked_at(lv, weights) {
        gemm_bc_at(lv, m, n, k, a, ta, b, c, ldc, accumulate);
    } else {
        gemm_faer_strided(m, n, k, a, ta, b, false, c, ldc, accumulate);
    }
}

/// `C (+)= A · Bᵀ` on strided operands (both with rows along `k`; see `gemm_nt`) for a product
/// whose weight matrix has `weights` values: `gemm_nt` where [`unpacked_at`], else `faer`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn strided_product_nt(
    weights: usize,
    m: usize,
    n: usize,
    k: usize,
    a: Strided<'_>,
    b: Strided<'_>,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    let lv = simd::level();
    if unpacked_at(lv, weights) {
        gemm_nt_at(lv, m, n, k, a, b, c, ldc, accumulate);
    } else {
        gemm_faer_strided(m, n, k, a, false, b, true, c, ldc, accumulate);
    }
}

/// [`linear_backward_at`] through the packed kernel (`pk_fast_at(lv)`), leaving out the outputs
/// with zero gradient when [`worth_skipping`]; `ox`, `gyc` are reused buffers.
#[allow(clippy::too_many_arguments)]
fn backward_packed(
    lv: Level,
    rows: usize,
    i: usize,
    o: usize,
    x: &[f32],
    w: &[f32],
    gy: &[f32],
    gw: &mut [f32],
    gx: Option<&mut [f32]>,
    store: bool,
    ox: &mut Vec<u32>,
    gyc: &mut Vec<f32>,
) -> Path {
    let gys = Strided { data: gy, ld: o };
    let xs = Strided { data: x, ld: i };
    nonzero_columns_at(lv, gy, rows, o, ox);
    let sparse = worth_skipping(lv, ox.len(), o, false);
    let path = if sparse {
        let kk = ox.len();
        if store {
            let mut next = 0;
            for &r in ox.iter() {
                gw[next * i..r as usize * i].fill(0.0);
                next = r as usize + 1;
            }
            gw[next * i..].fill(0.0);
        }
        // gyc [rows, kk]: the gradient's non-zero columns
        gather_columns_at(lv, gy, rows, o, ox, gyc);
        // dW[ox[q], :] (+)= Σ_r gyc[r, q] · x[r, :]
        let gs = Strided { data: gyc, ld: kk.max(1) };
        let ix = PkIndex { b_k: None, c_rows: Some(ox), bias: None };
        gemm_pk_at(lv, kk, i, rows, gs, true, BOp::Rows(xs), gw, i, !store, ix);
        Path::PackedSkipping
    } else if lv == Level::Avx512 {
        gemm_pk_at(lv, o, i, rows, gys, true, BOp::Rows(xs), gw, i, !store, PkIndex::default());
        Path::Packed
    } else {
        // dense at AVX2: faer, the same bits
        gemm(o, i, rows, gy, true, x, false, gw, !store);
        Path::Faer
    };
    if let Some(gx) = gx {
        // dx [rows, i] = gy [rows, o] · W [o, i], over the outputs with non-zero gradient
        let ws = BOp::Rows(Strided { data: w, ld: i });
        if sparse {
            let gs = Strided { data: gyc, ld: ox.len().max(1) };
            let ix = PkIndex { b_k: Some(ox), c_rows: None, bias: None };
            gemm_pk_at(lv, rows, i, o, gs, false, ws, gx, i, false, ix);
        } else if lv == Level::Avx512 {
            gemm_pk_at(lv, rows, i, o, gys, false, ws, gx, i, false, PkIndex::default());
        } else {
            gemm(rows, i, o, gy, false, w, false, gx, false);
        }
    }
    path
}

/// Whether leaving out the zero columns pays at level `lv`. At AVX-512 the packed kernel is at
/// least as fast as the dense path, so a sixteenth or more of them zero is enough. At AVX2 the dense
/// products go to faer, ~10–20 % faster per multiply-add there than the packed kernel (64 × 256 ×
/// 256, AMD Zen 3): the forward product (`x · Wᵀ`) breaks even with about a quarter of its inputs
/// zero, the backward ones with about an eighth of the outputs, so those are the thresholds (≥ 30 %
/// of the forward inputs, ≥ 1/8 of the backward outputs; `forward` says which).
/// `NETS_NO_SKIP` set in the environment at the first call turns the skipping off (to compare).
fn worth_skipping(lv: Level, kept: usize, total: usize, forward: bool) -> bool {
    #[cfg(test)]
    if NO_SKIP.get() {
        return false;
    }
    static OFF: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let pays = match (lv, forward) {
        (Level::Avx512, _) => kept * 16 <= total * 15,
        (_, true) => kept * 10 <= total * 7,
        (_, false) => kept * 8 <= total * 7,
    };
    pays && !*OFF.get_or_init(|| std::env::var_os("NETS_NO_SKIP").is_some())
}

#[cfg(test)]
thread_local! {
    /// Tests: take the dense paths.
    pub(crate) static NO_SKIP: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

thread_local! {
    /// Index list and compacted operand of the Linear products' sparse paths.
    static SPARSE: std::cell::RefCell<(Vec<u32>, Vec<f32>)> = const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gemm::columns::nonzero_columns_scan_at;
    use crate::gemm::lcg;
    use crate::{LayerSpec, Mode, Sequential, Tensor};

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// `[rows, cols]` values in `[-1, 1)` with the columns `dead` selects zero in every row.
    fn with_dead_columns(seed: &mut u64, rows: usize, cols: usize, dead: impl Fn(usize) -> bool) -> Vec<f32> {
        let mut v: Vec<f32> = (0..rows * cols).map(|_| lcg(seed)).collect();
        for r in 0..rows {
            for c in (0..cols).filter(|&c| dead(c)) {
                v[r * cols + c] = 0.0;
            }
        }
        v
    }

    /// The Linear products at every level of this CPU give the bits of the portable level —
    /// forward, weight gradients stored and accumulated, input gradients — whichever kernels each
    /// level chooses; at the portable level (what `VISION_AVOID_SIMD=portable` caps to) they are
    /// `faer`'s, and the AVX levels leave out the zero columns where the thresholds say so.
    #[test]
    fn linear_products_give_the_portable_bits_at_every_level() {
        let mut seed = 41u64;
        // (rows, inputs, outputs, dead input, dead output gradient)
        type Dead = fn(usize) -> bool;
        let cases: [(usize, usize, usize, Dead, Dead); 4] = [
            (64, 64, 48, |c| c % 5 < 2, |c| c % 2 == 0),
            (20, 40, 33, |_| false, |_| false),
            (13, 256, 64, |c| c % 3 != 0, |c| c % 4 == 0),
            (16, 33, 300, |c| c == 7, |c| c % 9 == 1),
        ];
        for (rows, i, o, dead_x, dead_gy) in cases {
            let x = with_dead_columns(&mut seed, rows, i, dead_x);
            let gy = with_dead_columns(&mut seed, rows, o, dead_gy);
            let w: Vec<f32> = (0..o * i).map(|_| lcg(&mut seed)).collect();
            let bias: Vec<f32> = (0..o).map(|_| lcg(&mut seed)).collect();
            let gw0: Vec<f32> = (0..o * i).map(|_| lcg(&mut seed)).collect();
            let run = |lv: Level| {
                let mut y = vec![f32::NAN; rows * o];
                let pf = linear_forward_at(lv, rows, i, o, &x, &w, &bias, &mut y);
                let (mut gw1, mut gx) = (vec![f32::NAN; o * i], vec![f32::NAN; rows * i]);
                let pb = linear_backward_at(lv, rows, i, o, &x, &w, &gy, &mut gw1, Some(&mut gx), true);
                let mut gw2 = gw0.clone();
                linear_backward_at(lv, rows, i, o, &x, &w, &gy, &mut gw2, None, false);
                ((pf, pb), [bits(&y), bits(&gw1), bits(&gw2), bits(&gx)])
            };
            let (paths, want) = run(Level::Portable);
            assert_eq!(paths, (Path::Faer, Path::Faer), "{rows}x{i}x{o}: the portable level takes faer");
            for lv in simd::levels() {
                let (paths, got) = run(lv);
                for (what, (g, w)) in
                    ["y", "stored dW", "accumulated dW", "dx"].iter().zip(got.iter().zip(&want))
                {
                    assert!(g == w, "{lv} {rows}x{i}x{o} {what}: paths {paths:?}");
                }
                if lv == Level::Avx2 && (rows, i) == (64, 64) && std::env::var_os("NETS_NO_SKIP").is_none() {
                    // 40 % of the inputs, half the output gradients zero: both past AVX2's thresholds
                    assert_eq!(paths, (Path::PackedSkipping, Path::PackedSkipping), "{rows}x{i}x{o}");
                }
            }
        }
    }

    /// The forward pass of the CNNs' FC layers (and other large, short products) as `yᵀ = W ·
    /// xᵀ` gives the bits of `y = bias + x · Wᵀ` through `faer`, at every level (the AVX levels
    /// leave out the zero inputs where a third of them are zero, with the same bits).
    #[test]
    fn transposed_forward_gives_the_direct_bits() {
        let mut seed = 47u64;
        for (rows, i, o, dead) in [
            (32usize, 2592usize, 256usize, false),
            (32, 1600, 512, false),
            (32, 1600, 512, true),
            (7, 1600, 512, false),
            (1, 2592, 256, false),
            (64, 4096, 64, false),
        ] {
            assert!(rows <= FWD_T_ROWS && o * i >= FWD_T_WEIGHTS);
            let x = with_dead_columns(&mut seed, rows, i, |c| dead && c % 5 < 2);
            let w: Vec<f32> = (0..o * i).map(|_| lcg(&mut seed)).collect();
            let bias: Vec<f32> = (0..o).map(|_| lcg(&mut seed)).collect();
            let mut want = vec![0.0f32; rows * o];
            for r in 0..rows {
                want[r * o..(r + 1) * o].copy_from_slice(&bias);
            }
            gemm(rows, o, i, &x, false, &w, true, &mut want, true);
            for lv in std::iter::once(Level::Portable).chain(simd::levels()) {
                let mut y = vec![f32::NAN; rows * o];
                let path = linear_forward_at(lv, rows, i, o, &x, &w, &bias, &mut y);
                assert!(bits(&y) == bits(&want), "{lv} {rows}x{i}x{o} dead {dead}: path {path:?}");
            }
        }
    }

    /// A large Linear layer's backward products (its input gradient in column blocks, see
    /// [`DX_BLOCK_COLUMNS`]) give, at every level, the bits of the whole `faer` products they
    /// were before: the CNNs' FC layers at their batch, other batches and odd widths, weight
    /// gradients written and accumulated, output gradients with rows and columns of zeros.
    #[test]
    fn large_linear_backward_gives_the_whole_products_bits() {
        let mut seed = 53u64;
        for (rows, i, o) in
            [(32usize, 2592usize, 256usize), (32, 1600, 512), (3, 1000, 300), (1, 2592, 256), (64, 700, 128)]
        {
            assert!(o * i > L2_WEIGHTS);
            let x: Vec<f32> = (0..rows * i).map(|_| lcg(&mut seed)).collect();
            let w: Vec<f32> = (0..o * i).map(|_| lcg(&mut seed)).collect();
            let gy = with_dead_columns(&mut seed, rows, o, |c| c % 7 == 3);
            let gw0: Vec<f32> = (0..o * i).map(|_| lcg(&mut seed)).collect();
            for store in [true, false] {
                let (mut want_gw, mut want_gx) = (gw0.clone(), vec![0.0f32; rows * i]);
                gemm(o, i, rows, &gy, true, &x, false, &mut want_gw, !store);
                gemm(rows, i, o, &gy, false, &w, false, &mut want_gx, false);
                for lv in std::iter::once(Level::Portable).chain(simd::levels()) {
                    let (mut gw, mut gx) = (gw0.clone(), vec![f32::NAN; rows * i]);
                    let path = linear_backward_at(lv, rows, i, o, &x, &w, &gy, &mut gw, Some(&mut gx), store);
                    let what = format!("{lv} {rows}x{i}x{o} store {store}: path {path:?}");
                    assert!(bits(&gw) == bits(&want_gw), "{what}: weight gradient");
                    assert!(bits(&gx) == bits(&want_gx), "{what}: input gradient");
                }
            }
        }
    }

    /// Capping the level (as `VISION_AVOID_SIMD` does for [`simd::level()`]) is honoured by the
    /// `_at` entries of the kernels that used to run only at the detected level: at the portable
    /// level no packed kernel is chosen, and the column scan and gather give the portable results,
    /// which every level matches.
    #[test]
    fn a_capped_level_takes_the_portable_paths() {
        assert!(!pk_fast_at(Level::Portable));
        assert!(!pk_forward_ok_at(Level::Portable, 64, 256, 64));
        let mut seed = 43u64;
        let (rows, cols) = (13, 70);
        let x = with_dead_columns(&mut seed, rows, cols, |c| c % 3 == 0 || c > 60);
        let mut scan = Vec::new();
        nonzero_columns_scan_at(Level::Portable, &x, rows, cols, &mut scan);
        let want_cols: Vec<u32> = (0..cols as u32).filter(|&c| c % 3 != 0 && c <= 60).collect();
        assert_eq!(scan, want_cols);
        let mut want_gather = Vec::new();
        for r in 0..rows {
            want_gather.extend(want_cols.iter().map(|&c| x[r * cols + c as usize]));
        }
        for lv in simd::levels() {
            let mut found = vec![99];
            nonzero_columns_at(lv, &x, rows, cols, &mut found);
            assert_eq!(found, want_cols, "{lv}");
            let mut gathered = vec![1.0];
            gather_columns_at(lv, &x, rows, cols, &found, &mut gathered);
            assert_eq!(bits(&gathered), bits(&want_gather), "{lv}");
        }
        // a shape every vector level sends to the packed kernel, capped
        let (rows, i, o) = (64, 64, 48);
        let xs = with_dead_columns(&mut seed, rows, i, |c| c % 2 == 0);
        let w: Vec<f32> = (0..o * i).map(|_| lcg(&mut seed)).collect();
        let (mut y, mut gw) = (vec![0.0; rows * o], vec![0.0; o * i]);
        assert_eq!(linear_forward_at(Level::Portable, rows, i, o, &xs, &w, &[0.5; 48], &mut y), Path::Faer);
        let gy = y.clone();
        assert_eq!(
            linear_backward_at(Level::Portable, rows, i, o, &xs, &w, &gy, &mut gw, None, true),
            Path::Faer
        );
    }

    /// The Linear paths that leave out inactive units give the bits of the dense paths: outputs,
    /// gradients (stored and accumulated) and input gradients, with many units inactive for the
    /// whole batch in both hidden layers.
    #[test]
    fn skipping_inactive_units_changes_no_bits() {
        let specs = LayerSpec::mlp(&[4, 256, 256, 2]);
        let mut net = Sequential::new(&specs, 7).expect("spec");
        // switch off units: layer 0 every third, layer 2 two of every three (both past the skipping
        // thresholds of every level)
        let mut params = net.params().to_vec();
        for info in net.param_infos().to_vec() {
            let dead: Box<dyn Fn(usize) -> bool> = match info.name.as_str() {
                "0.bias" => Box::new(|u| u % 3 == 1),
                "2.bias" => Box::new(|u| u % 3 != 0),
                _ => continue,
            };
            for u in 0..info.len {
                if dead(u) {
                    params[info.offset + u] = -50.0;
                }
            }
        }
        net.params_mut().copy_from_slice(&params);
        let x = Tensor::new(vec![64, 4], (0..256).map(|v| ((v * 37 % 101) as f32 / 50.0) - 1.0).collect())
            .expect("x");
        let gy = Tensor::new(vec![64, 2], (0..128).map(|v| ((v * 53 % 97) as f32 / 48.0) - 1.0).collect())
            .expect("gy");
        let mut runs = Vec::new();
        for no_skip in [false, true] {
            NO_SKIP.set(no_skip);
            let mut n = net.clone();
            let y = n.forward(&x, Mode::Train).expect("forward").data;
            n.backward_params_replace(&gy).expect("backward");
            let g1 = n.grads().to_vec();
            n.backward_params(&gy).expect("backward");
            let g2 = n.grads().to_vec();
            let gx = n.backward(&gy).expect("backward").data;
            runs.push((y, g1, g2, gx));
        }
        NO_SKIP.set(false);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (a, b) = (&runs[0], &runs[1]);
        assert_eq!(bits(&a.0), bits(&b.0), "outputs");
        assert_eq!(bits(&a.1), bits(&b.1), "stored gradients");
        assert_eq!(bits(&a.2), bits(&b.2), "accumulated gradients");
        assert_eq!(bits(&a.3), bits(&b.3), "input gradients");
        assert!(a.1.iter().filter(|&&g| g != 0.0).count() > 10_000, "the test has live units");
    }
}
