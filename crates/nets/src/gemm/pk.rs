//! The packed-panel kernel `gemm_pk`: `C (+)= op(A) · op(B)` through panels of `B` copied (and,
//! for a transposed `B`, transposed) into a contiguous, aligned buffer that stays in L1 while
//! `op(A)` passes over it in register tiles. Index lists leave out inner steps known to be zero,
//! send output rows elsewhere and fuse a bias ([`PkIndex`]).
//!
//! One body for both vector widths: the register tile and the loop over panels and stripes are
//! written once over the [`Lanes`] trait — AVX-512 (`pk_avx512`: 16 lanes, 12 × 32 tiles) and
//! AVX2 + FMA (`pk_avx2`: 8 lanes, 6 × 16 tiles) implement its loads, stores and fused
//! multiply-add, and their own panel copy. At the portable level the product goes to the broadcast
//! kernel on a compacted copy of `B`: the same sums in the same order, so every level gives the
//! same bits.

#![allow(clippy::needless_range_loop)] // index loops over several parallel buffers read best here

use super::bc::gemm_bc_at;
use super::{BOp, Strided};
use simd::Level;
use std::cell::RefCell;

/// Rows of an AVX-512 register tile of [`gemm_pk`] (× 32 columns: 24 accumulators), and the fewest
/// rows for which [`pk_forward_ok_at`] takes the kernel.
pub(crate) const PK_ROWS: usize = 12;

/// Whether `Linear::forward` (`x[rows, k] · W[n, k]ᵀ`) may take [`gemm_pk`] rather than `faer` at
/// level `lv` (always at AVX-512; at AVX2 only when it leaves out inactive inputs): on AVX-512 or
/// AVX2, with at least 12 rows and 32 outputs (below that the packing does not pay), and
/// `2 ≤ k ≤ 256`, where `faer`'s results are the same bits (tested; for larger `k` it splits the
/// sum into blocks, for `k == 1` it rounds a rank-1 update its own way).
pub(crate) fn pk_forward_ok_at(lv: Level, rows: usize, n: usize, k: usize) -> bool {
    pk_fast_at(lv) && rows >= PK_ROWS && n >= 32 && (2..=256).contains(&k)
}

/// Whether [`gemm_pk`] has a vector form at level `lv` on this CPU (AVX-512 or AVX2 + FMA, and the
/// CPU has it).
pub(crate) fn pk_fast_at(lv: Level) -> bool {
    matches!(lv, Level::Avx512 | Level::Avx2) && lv.supported()
}

/// `C[m, n] (+)= op(A) · op(B)` with `op(A)` as in `gemm_bc`. Each output is summed over
/// `p = 0..k` in order with fused multiply-adds from zero, then stored or added to `C` — the same
/// bits as `gemm_bc` (and as `faer` where its products are one chain, see [`pk_forward_ok_at`]). `B` is
/// copied 32 columns at a time into a contiguous panel (transposed when [`BOp::Trans`]) that stays in
/// L1 while `op(A)` passes over it in 12-row stripes (AVX2: 16 columns, 6-row stripes). Needs
/// AVX-512 or AVX2 to be fast: at the portable level it falls back to `gemm_bc`.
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
    gemm_pk_at(simd::level(), m, n, k, a, ta, b, c, ldc, accumulate, PkIndex::default())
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

/// [`gemm_pk`] at a given [`Level`] (the portable code if the CPU lacks it), with optional index
/// lists.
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
    if pk_fast_at(lv) {
        use super::{pk_avx2::Avx2, pk_avx512::Avx512};
        // Panel width: 32 columns (two 16-lane vectors) at AVX-512, 16 (two 8-lane) at AVX2; the
        // panel starts at a vector-width boundary so every row is whole aligned vectors.
        let (pw, align) =
            if lv == Level::Avx512 { (2 * Avx512::N, Avx512::ALIGN) } else { (2 * Avx2::N, Avx2::ALIGN) };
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
                a_len: a.data.len(),
                lda: a.ld,
                trans: tr,
                b: bs.data.as_ptr(),
                b_len: bs.data.len(),
                ldb: bs.ld,
                c: c.as_mut_ptr(),
                c_len: c.len(),
                ldc,
                accumulate,
                kidx: ix.b_k.map_or(std::ptr::null(), |x| x.as_ptr()),
                kk,
                kmap: kmap.map_or(std::ptr::null(), |x| x.as_ptr()),
                c_rows: ix.c_rows.map_or(std::ptr::null(), |x| x.as_ptr()),
                c_rows_needed,
                bias: ix.bias.map_or(std::ptr::null(), |x| x.as_ptr()),
                panel: panel.as_mut_ptr(),
                panel_len: panel.len(),
            };
            // SAFETY: `pk_fast_at` checked that the CPU has `lv`'s features (AVX-512F/VL/DQ/BW, or
            // AVX2 + FMA), the ones the entry of that level enables; the asserts above bound every
            // index of A, B, C, the index lists and the bias, and the panel holds `kk · pw` values
            // starting at an `align`-byte boundary, as the kernels load them.
            unsafe {
                match (lv, ta) {
                    (Level::Avx512, true) => super::pk_avx512::gemm::<true>(&g),
                    (Level::Avx512, false) => super::pk_avx512::gemm::<false>(&g),
                    (_, true) => super::pk_avx2::gemm::<true>(&g),
                    (_, false) => super::pk_avx2::gemm::<false>(&g),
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

/// One product of [`gemm_pk_at`], as raw parts for the vector kernels (bounds checked by
/// `gemm_pk_at`; the lengths are kept for the kernels' debug assertions).
#[cfg(target_arch = "x86_64")]
pub(super) struct PkRaw {
    pub m: usize,
    pub n: usize,
    pub k: usize,
    pub a: *const f32,
    pub a_len: usize,
    pub lda: usize,
    pub trans: bool,
    pub b: *const f32,
    pub b_len: usize,
    pub ldb: usize,
    pub c: *mut f32,
    pub c_len: usize,
    pub ldc: usize,
    pub accumulate: bool,
    /// `kk` inner indices, or null for `0..k` (then `kk == k`).
    pub kidx: *const u32,
    pub kk: usize,
    /// For a transposed `B` with `kidx`: source index → panel row (`u32::MAX`: skipped).
    pub kmap: *const u32,
    /// Output row → row of `C`, or null for the identity.
    pub c_rows: *const u32,
    /// One more than the largest row of `C` written.
    pub c_rows_needed: usize,
    /// `n` values added to every output row instead of `C`, or null.
    pub bias: *const f32,
    /// `kk` rows of one panel's width.
    pub panel: *mut f32,
    pub panel_len: usize,
}

thread_local! {
    /// The panel of `gemm_pk` and its index map.
    static PANEL: RefCell<(Vec<f32>, Vec<u32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// One vector width of the packed kernel: what differs between AVX-512 and AVX2. The tile and the
/// loops of [`drive`] call only these, in the same order at both widths.
///
/// # Safety
///
/// Every method runs vector instructions of its level: callers run where those features are
/// enabled (inside a function with the level's `#[target_feature]`, on a CPU that has them) and
/// pass pointers valid for the lanes the method reads or writes.
#[cfg(target_arch = "x86_64")]
pub(super) trait Lanes {
    /// A vector of [`Lanes::N`] `f32`.
    type V: Copy;
    /// `f32` lanes per vector; a panel is two vectors wide.
    const N: usize;
    /// Rows of a register tile (`2·ROWS` accumulators and two panel vectors in registers).
    const ROWS: usize;
    /// Alignment of the panel, in bytes (one vector).
    const ALIGN: usize;
    /// All lanes zero.
    unsafe fn zero() -> Self::V;
    /// `N` values of a panel row (aligned to [`Lanes::ALIGN`]).
    unsafe fn load_panel(p: *const f32) -> Self::V;
    /// `*p` in every lane.
    unsafe fn splat(p: *const f32) -> Self::V;
    /// `a · b + c`, rounded once.
    unsafe fn fmadd(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// `a + b`.
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
    /// Lanes `0..w` (`w ≤ N`) from `p`, the others zero; nothing past `p + w` is read.
    unsafe fn load_part(p: *const f32, w: usize) -> Self::V;
    /// `N` lanes to `p` (unaligned).
    unsafe fn store(p: *mut f32, v: Self::V);
    /// Lanes `0..w` (`w ≤ N`) to `p`; nothing past `p + w` is written.
    unsafe fn store_part(p: *mut f32, v: Self::V, w: usize);
    /// Copies columns `j0..j0 + w` (`w ≤ 2N`) of `B` into the panel (`g.panel[q·2N + jj]`), zeros
    /// past `w`; panel row `q` is source row `kidx[q]` (or `q`), for a transposed `B` the rows
    /// `kmap` selects. Needs columns `j0..j0 + w` of `B` in bounds and `2N·kk` panel values.
    unsafe fn pack(g: &PkRaw, j0: usize, w: usize);
}

/// `R` rows × `2N` columns over a packed panel (`kk` rows of `2N` values); `w` (≤ `2N`) columns are
/// stored. `crow` (null: rows `0..R` of `c`) gives each output row's row of `c`; `bias` (null:
/// none) the `w` values added instead of `C`. Each output: `kk` fused multiply-adds from zero in
/// order, then `bias + sum` or `C + sum`.
///
/// # Safety
///
/// `L`'s features are enabled; rows `0..R` and `kk` inner steps of A, the panel's `2N·kk` values,
/// `w` values of `bias` (if not null), `R` entries of `crow` (if not null) and columns `0..w` of
/// the selected rows of C are in bounds.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn tile<L: Lanes, const TA: bool, const R: usize>(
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
    // Columns of the first and the second vector; the second half's address is formed with
    // `wrapping_add`, as it may lie past the end of C or the bias when `w1 == 0`.
    let (w0, w1) = (w.min(L::N), w.saturating_sub(L::N));
    // SAFETY: the caller enables `L`'s features and guarantees the bounds above: A is read at
    // rows `0..R` for `kk` steps, the panel in `kk` rows of `2N`, the bias and each selected row
    // of C only in their first `w` columns (`w0` in the first vector, `w1` in the second).
    unsafe {
        let mut acc0 = [L::zero(); R];
        let mut acc1 = [L::zero(); R];
        let mut bp = panel;
        let mut ap = a;
        for _ in 0..kk {
            let b0 = L::load_panel(bp);
            let b1 = L::load_panel(bp.add(L::N));
            for r in 0..R {
                let av = L::splat(if TA { ap.add(r) } else { ap.add(r * lda) });
                acc0[r] = L::fmadd(av, b0, acc0[r]);
                acc1[r] = L::fmadd(av, b1, acc1[r]);
            }
            bp = bp.add(2 * L::N);
            ap = if TA { ap.add(lda) } else { ap.add(1) };
        }
        let (bias0, bias1) = if bias.is_null() {
            (L::zero(), L::zero())
        } else {
            (L::load_part(bias, w0), L::load_part(bias.wrapping_add(L::N), w1))
        };
        for r in 0..R {
            let cr = if crow.is_null() { c.add(r * ldc) } else { c.add(*crow.add(r) as usize * ldc) };
            let (mut s0, mut s1) = (acc0[r], acc1[r]);
            if !bias.is_null() {
                s0 = L::add(bias0, s0);
                s1 = L::add(bias1, s1);
            } else if accumulate {
                s0 = L::add(L::load_part(cr, w0), s0);
                s1 = L::add(L::load_part(cr.wrapping_add(L::N), w1), s1);
            }
            if w == 2 * L::N {
                L::store(cr, s0);
                L::store(cr.add(L::N), s1);
            } else {
                L::store_part(cr, s0, w0);
                L::store_part(cr.wrapping_add(L::N), s1, w1);
            }
        }
    }
}

/// The packed product at `L`'s width: for each panel of `2N` columns, pack it, then pass over it in
/// stripes of `L::ROWS` rows of `op(A)`.
///
/// # Safety
///
/// `L`'s features are enabled; `g` describes a product whose bounds `gemm_pk_at` checked, with a
/// panel of `2N·kk` values aligned to `L::ALIGN`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn drive<L: Lanes, const TA: bool>(g: &PkRaw) {
    let pw = 2 * L::N;
    debug_assert!(g.m > 0 && g.n > 0 && L::ROWS <= PK_ROWS);
    debug_assert!(g.panel_len >= g.kk * pw && (g.panel as usize).is_multiple_of(L::ALIGN));
    debug_assert!(
        g.kk == 0 || g.a_len >= if TA { (g.kk - 1) * g.lda + g.m } else { (g.m - 1) * g.lda + g.kk }
    );
    debug_assert!(
        g.k == 0 || g.b_len >= if g.trans { (g.n - 1) * g.ldb + g.k } else { (g.k - 1) * g.ldb + g.n }
    );
    debug_assert!(g.ldc >= g.n && g.c_len >= (g.c_rows_needed - 1) * g.ldc + g.n);
    debug_assert!(g.kidx.is_null() || g.kk <= g.k);
    debug_assert!(!g.kidx.is_null() || g.kk == g.k);
    // SAFETY: the caller enables `L`'s features. Each panel covers columns `j0..j0 + w` with
    // `j0 < n`, `w = min(n − j0, 2N)`; each stripe rows `i0..i0 + r` with `i0 < m`,
    // `r = min(m − i0, L::ROWS)`; so every tile's A rows, C rows (through `c_rows` when given) and
    // columns are inside the bounds `gemm_pk_at` checked, and `pack` fills `kk` panel rows of `2N`.
    unsafe {
        let mut j0 = 0;
        while j0 < g.n {
            let w = (g.n - j0).min(pw);
            L::pack(g, j0, w);
            let bias = if g.bias.is_null() { g.bias } else { g.bias.add(j0) };
            let mut i0 = 0;
            while i0 < g.m {
                let r = (g.m - i0).min(L::ROWS);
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
                            $($rr => tile::<L, TA, $rr>(kk, ai, lda, pp, ci, ldc, crow, bias, w, acc),)*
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gemm::columns::{nonzero_columns, nonzero_columns_at, nonzero_columns_scan_at};
    use crate::gemm::{faer_gemm, lcg};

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
                            Level::Portable,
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
                        for lv in simd::levels() {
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
                            Level::Portable,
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
                        for lv in simd::levels() {
                            let mut at = Vec::new();
                            nonzero_columns_at(lv, &opa, m, k, &mut at);
                            assert_eq!(at, kx, "{lv:?}: nonzero_columns");
                            let mut scan = Vec::new();
                            nonzero_columns_scan_at(lv, &opa, m, k, &mut scan);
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
                        for lv in simd::levels() {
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
    /// [`pk_forward_ok_at`]), `faer`'s product is one chain per output too: the same bits, so switching
    /// kernels changes no training run. (`faer` treats `k == 1` as a rank-1 update with its own
    /// rounding, which is why `k == 1` stays with it.)
    #[test]
    fn gemm_pk_equals_faer_on_linear_forward_shapes() {
        // the switch is only made at the AVX-512 and AVX2 levels: each of them this CPU has (faer
        // runs fused multiply-adds there too)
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
            let a: Vec<f32> = (0..m * k).map(|_| lcg(&mut seed)).collect();
            let w: Vec<f32> = (0..n * k).map(|_| lcg(&mut seed)).collect();
            let bias: Vec<f32> = (0..m * n).map(|_| lcg(&mut seed)).collect();
            let mut f = bias.clone();
            faer_gemm(m, n, k, &a, false, &w, true, &mut f, true);
            for lv in simd::levels() {
                assert_eq!(pk_forward_ok_at(lv, m, n, k), pk_fast_at(lv), "{lv} {m}x{n}x{k}");
                if !pk_fast_at(lv) {
                    continue;
                }
                let mut c = bias.clone();
                let (sa, sb) = (Strided { data: &a, ld: k }, BOp::Trans(Strided { data: &w, ld: k }));
                gemm_pk_at(lv, m, n, k, sa, false, sb, &mut c, n, true, PkIndex::default());
                let differ = c.iter().zip(&f).filter(|(x, y)| x.to_bits() != y.to_bits()).count();
                assert_eq!(differ, 0, "{lv} {m}x{n}x{k}: {differ} of {} outputs differ from faer", m * n);
            }
        }
        for lv in simd::levels() {
            assert!(
                !pk_forward_ok_at(lv, 64, 256, 1)
                    && !pk_forward_ok_at(lv, 64, 256, 257)
                    && !pk_forward_ok_at(lv, 1, 256, 256)
            );
        }
        assert!(!pk_fast_at(Level::Portable));
    }
}
