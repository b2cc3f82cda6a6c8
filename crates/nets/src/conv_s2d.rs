//! Strided convolutions whose kernel is a whole number of strides (`kh = r·sh`, `kw = t·sw`, e.g.
//! the CNNs' 8 × 8 first layers with stride 4) by space-to-depth, without an im2col matrix.
//!
//! The padded input `xp` (`cin` planes of `hp × wp`) is rearranged into `cin·sh·sw` planes of
//! `hs × ws`, `S[(c·sh + a)·sw + e][Y, X] = xp[c, Y·sh + a, X·sw + e]` with `hs = oh + r − 1`,
//! `ws = ow + t − 1` (so `hs·sh ≤ hp`: every value read lies in the padded input). The convolution
//! is then an `r × t`, stride-1 one over `S`:
//!
//! `y[o, oy, ox] = Σ_{p<r, q<t} Σ_{c'} W_pq[o, c'] · S[c'][oy + p, ox + q]`,
//! `W_pq[o, (c·sh + a)·sw + e] = W[o, c, p·sh + a, q·sw + e]`.
//!
//! With the batch's planes side by side (`S` is `[cin·sh·sw, batch·hs·ws + tail]`, row stride
//! `ld`, each sample's `hs × ws` grid one run of columns), a range of samples is rearranged and
//! then, while in cache, multiplied by all the split weights at once: one `faer` product
//! `z = [W_00; W_01; …] · S[:, range]` (`k = cin·sh·sw`), each output being the sum over the
//! shifts of `z_pq` read at its grid point moved by `(p, q)`. The weight gradient is one product
//! per range too, its transpose `S[:, range] · [G_00; G_01; …]ᵀ`, with `G_pq` the output gradient
//! placed on the grid moved by `(p, q)` (zero elsewhere), built by grid-point rows
//! ([`stack_shifted_rows`]) so that `faer` reads it with unit stride instead of packing `S`
//! (its rows `ld` apart) by a transposing copy. The input gradient (a first layer's, asked for in
//! tests) is `W_pqᵀ · G` added into a shifted copy of `S`'s layout and rearranged back. The sums
//! are those of the im2col path in another order (the same values up to rounding, not the same
//! bits). A non-finite input value is also multiplied by the zeros of `G_pq` outside the outputs,
//! so it can reach weight-gradient entries (as NaN) that the im2col path leaves finite.
//!
//! Taken only where the grid wastes little and the products are deep enough ([`S2dGeo::new`]):
//! the simnav CNN's first layer (64 rows of `S`, 441 grid points for 400 outputs).

use crate::gemm::{Strided, gemm_faer_strided};

/// The fewest rows of `S` (`cin·sh·sw`, the inner dimension of the forward product) for this
/// path: with the UAV CNN's 16 (one input plane, stride 4) its step was slower than by im2col
/// (`perf record` of `step_loop cnn`, ≈ 4 % more samples), with the simnav CNN's 64 faster.
pub(crate) const S2D_MIN_DEPTH: usize = 64;

/// The geometry of one space-to-depth convolution (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct S2dGeo {
    pub cin: usize,
    pub cout: usize,
    pub batch: usize,
    /// Input planes, unpadded.
    pub h: usize,
    pub w: usize,
    pub pad: [usize; 2],
    pub s: [usize; 2],
    /// Kernel in strides: `kh = r·sh`, `kw = t·sw`.
    pub r: usize,
    pub t: usize,
    pub oh: usize,
    pub ow: usize,
}

impl S2dGeo {
    /// The geometry when the layer takes this path: a stride above 1, the kernel a whole number of
    /// strides, and the `hs × ws` grid at most 1/8 larger than the `oh × ow` output (e.g. a 4 × 4
    /// kernel with stride 2 onto 9 × 9 outputs computes 100 points for 81, and stays on im2col).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        cin: usize,
        cout: usize,
        k: [usize; 2],
        s: [usize; 2],
        pad: [usize; 2],
        batch: usize,
        [h, w]: [usize; 2],
        [oh, ow]: [usize; 2],
    ) -> Option<Self> {
        if (s[0] < 2 && s[1] < 2)
            || !k[0].is_multiple_of(s[0])
            || !k[1].is_multiple_of(s[1])
            || oh == 0
            || ow == 0
            || batch == 0
        {
            return None;
        }
        let g = Self { cin, cout, batch, h, w, pad, s, r: k[0] / s[0], t: k[1] / s[1], oh, ow };
        (g.depth() >= S2D_MIN_DEPTH && g.hs() * g.ws() * 8 <= oh * ow * 9).then_some(g)
    }

    pub fn hs(&self) -> usize {
        self.oh + self.r - 1
    }

    pub fn ws(&self) -> usize {
        self.ow + self.t - 1
    }

    /// Rows of `S`: `cin·sh·sw`.
    pub fn depth(&self) -> usize {
        self.cin * self.s[0] * self.s[1]
    }

    /// Grid points of the batch: the columns of the products.
    pub fn grid(&self) -> usize {
        self.batch * self.hs() * self.ws()
    }

    /// Row stride of `S`: the grid and the largest shift's overhang.
    pub fn ld(&self) -> usize {
        self.grid() + (self.r - 1) * self.ws() + self.t - 1
    }

    fn shift(&self, p: usize, q: usize) -> usize {
        p * self.ws() + q
    }
}

/// Columns of `S` for samples `b0..b1` = the space-to-depth rearrangement of their planes in `x`
/// (`[batch, cin, h, w]`), zero where the padding is; `s` holds `depth · ld` values. Each input
/// row is dealt out to the `sw` rows of `S` it feeds, from the input itself or, when the row has
/// padding, from a copy with its padding in `prow` (`ws·sw` values).
fn space_to_depth_samples(g: &S2dGeo, x: &[f32], b0: usize, b1: usize, s: &mut [f32], prow: &mut Vec<f32>) {
    let (hs, ws, ld) = (g.hs(), g.ws(), g.ld());
    let [sh, sw] = g.s;
    let [ph, pw] = g.pad;
    let hw = hs * ws;
    prow.clear();
    prow.resize(ws * sw, 0.0);
    let inside = g.w.min(ws * sw - pw.min(ws * sw)); // input columns that land in the rows
    let wide = wide_deal(simd::level());
    for b in b0..b1 {
        for c in 0..g.cin {
            let plane = &x[(b * g.cin + c) * g.h * g.w..(b * g.cin + c + 1) * g.h * g.w];
            for yy in 0..hs {
                for a in 0..sh {
                    let iy = yy * sh + a;
                    let top = (c * sh + a) * sw * ld + b * hw + yy * ws;
                    if iy < ph || iy - ph >= g.h {
                        for e in 0..sw {
                            s[top + e * ld..top + e * ld + ws].fill(0.0); // padding
                        }
                        continue;
                    }
                    let src = if pw == 0 && inside == ws * sw {
                        // no padding in the row: dealt out as it is (input row `iy − ph`)
                        &plane[(iy - ph) * g.w..(iy - ph) * g.w + inside]
                    } else {
                        prow[pw.min(ws * sw)..pw.min(ws * sw) + inside]
                            .copy_from_slice(&plane[(iy - ph) * g.w..(iy - ph) * g.w + inside]);
                        &prow[..]
                    };
                    match sw {
                        4 => deal::<4>(wide, src, s, top, ld, ws),
                        2 => deal::<2>(wide, src, s, top, ld, ws),
                        _ => {
                            for e in 0..sw {
                                let dst = &mut s[top + e * ld..top + e * ld + ws];
                                for (d, q) in dst.iter_mut().zip(src.chunks_exact(sw)) {
                                    *d = q[e];
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Whether [`deal`] may take its AVX-512 blocks at level `lv` (checked once per rearrangement,
/// not per row: the feature check is not free).
fn wide_deal(lv: simd::Level) -> bool {
    lv >= simd::Level::Avx512 && simd::Level::Avx512.supported()
}

/// `s[top + e·ld + X] = prow[X·SW + e]` for `e < SW`, `X < ws`: one pass over `prow`, each
/// group of `SW` values dealt to the `SW` rows (a pass per row read `prow` value by value, ≈ 3 %
/// of the simnav step). With `SW == 4`, blocks of 16 groups by AVX-512 permutes when `wide`
/// ([`wide_deal`], [`deal4_avx512`]), then blocks of 4 by SSE transposes, then value by value:
/// moves only, the same bits either way.
#[inline(always)]
fn deal<const SW: usize>(wide: bool, prow: &[f32], s: &mut [f32], top: usize, ld: usize, ws: usize) {
    #[cfg(not(target_arch = "x86_64"))]
    let _ = wide;
    let mut rows: [&mut [f32]; SW] = std::array::from_fn(|_| <&mut [f32]>::default());
    let mut rest = &mut s[top..];
    for (e, row) in rows.iter_mut().enumerate() {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(if e + 1 < SW { ld } else { ws });
        *row = &mut head[..ws];
        rest = tail;
    }
    let mut full = 0;
    #[cfg(target_arch = "x86_64")]
    if SW == 4 {
        // blocks of 4 groups as 4 × 4 transposes in SSE registers (the x86-64 baseline, so no
        // level to choose; the compiler kept the scalar moves)
        use std::arch::x86_64::*;
        let [r0, r1, r2, r3] = &mut rows[..] else { unreachable!("SW == 4") };
        let wide = if wide {
            // SAFETY: `wide` comes from `wide_deal`, whose `supported()` checked that the CPU has
            // AVX-512F; `prow` holds at least `4·ws` values (the caller's row) and each row `ws`.
            unsafe { deal4_avx512(&prow[..ws * 4], [&mut **r0, &mut **r1, &mut **r2, &mut **r3]) }
        } else {
            0
        };
        full = ws / 4 * 4;
        for (xb, q) in prow[wide * 4..full * 4].chunks_exact(16).enumerate() {
            let x = wide + xb * 4;
            let (d0, d1, d2, d3) =
                (&mut r0[x..x + 4], &mut r1[x..x + 4], &mut r2[x..x + 4], &mut r3[x..x + 4]);
            // SAFETY: SSE is part of the x86-64 baseline; `q` holds 16 values, each `d*` 4.
            unsafe {
                let a = _mm_loadu_ps(q.as_ptr());
                let b = _mm_loadu_ps(q.as_ptr().add(4));
                let c = _mm_loadu_ps(q.as_ptr().add(8));
                let d = _mm_loadu_ps(q.as_ptr().add(12));
                let ab_lo = _mm_unpacklo_ps(a, b); // a0 b0 a1 b1
                let ab_hi = _mm_unpackhi_ps(a, b); // a2 b2 a3 b3
                let cd_lo = _mm_unpacklo_ps(c, d);
                let cd_hi = _mm_unpackhi_ps(c, d);
                _mm_storeu_ps(d0.as_mut_ptr(), _mm_movelh_ps(ab_lo, cd_lo)); // a0 b0 c0 d0
                _mm_storeu_ps(d1.as_mut_ptr(), _mm_movehl_ps(cd_lo, ab_lo)); // a1 b1 c1 d1
                _mm_storeu_ps(d2.as_mut_ptr(), _mm_movelh_ps(ab_hi, cd_hi));
                _mm_storeu_ps(d3.as_mut_ptr(), _mm_movehl_ps(cd_hi, ab_hi));
            }
        }
    }
    for x in full..ws {
        for e in 0..SW {
            rows[e][x] = prow[x * SW + e];
        }
    }
}

/// The blocks of 16 groups of [`deal`] with `SW == 4`: `rows[e][X] = prow[4·X + e]` for `X` below the
/// largest multiple of 16 at most `ws = prow.len() / 4`, which it returns. 64 values (16 groups)
/// per block: four loads, two rounds of four two-source permutes (pairs `e = 0, 1` and `2, 3` of
/// eight groups, then the even and odd values of two such), four stores.
///
/// # Safety
///
/// The CPU has AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn deal4_avx512(prow: &[f32], rows: [&mut [f32]; 4]) -> usize {
    use std::arch::x86_64::*;
    let ws = prow.len() / 4;
    let full = ws / 16 * 16;
    assert!(rows.iter().all(|r| r.len() >= full));
    const PAIRS_LO: [i32; 16] = [0, 1, 4, 5, 8, 9, 12, 13, 16, 17, 20, 21, 24, 25, 28, 29];
    const PAIRS_HI: [i32; 16] = [2, 3, 6, 7, 10, 11, 14, 15, 18, 19, 22, 23, 26, 27, 30, 31];
    const EVEN: [i32; 16] = [0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30];
    const ODD: [i32; 16] = [1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31];
    // SAFETY: the index arrays hold 16 i32 each (unaligned loads); `prow` holds `4·ws ≥ 4·full`
    // values, read 64 at a time below `4·full`; each row holds at least `full` values (asserted),
    // written 16 at a time below `full`.
    unsafe {
        let ld = |a: &[i32; 16]| _mm512_loadu_si512(a.as_ptr().cast());
        let (lo, hi, even, odd) = (ld(&PAIRS_LO), ld(&PAIRS_HI), ld(&EVEN), ld(&ODD));
        let p = prow.as_ptr();
        for x in (0..full).step_by(16) {
            let q = p.add(4 * x);
            let (a, b) = (_mm512_loadu_ps(q), _mm512_loadu_ps(q.add(16)));
            let (c, d) = (_mm512_loadu_ps(q.add(32)), _mm512_loadu_ps(q.add(48)));
            // (e0, e1) and (e2, e3) of groups x..x+8 and x+8..x+16
            let (ab01, ab23) = (_mm512_permutex2var_ps(a, lo, b), _mm512_permutex2var_ps(a, hi, b));
            let (cd01, cd23) = (_mm512_permutex2var_ps(c, lo, d), _mm512_permutex2var_ps(c, hi, d));
            _mm512_storeu_ps(rows[0].as_mut_ptr().add(x), _mm512_permutex2var_ps(ab01, even, cd01));
            _mm512_storeu_ps(rows[1].as_mut_ptr().add(x), _mm512_permutex2var_ps(ab01, odd, cd01));
            _mm512_storeu_ps(rows[2].as_mut_ptr().add(x), _mm512_permutex2var_ps(ab23, even, cd23));
            _mm512_storeu_ps(rows[3].as_mut_ptr().add(x), _mm512_permutex2var_ps(ab23, odd, cd23));
        }
    }
    full
}

/// `s[depth · ld]` = the space-to-depth rearrangement of `x` (`[batch, cin, h, w]`), zero where
/// the padding is and in the overhang.
#[cfg(test)]
pub(crate) fn space_to_depth(g: &S2dGeo, x: &[f32], s: &mut Vec<f32>) {
    s.clear();
    s.resize(g.depth() * g.ld(), 0.0);
    space_to_depth_samples(g, x, 0, g.batch, s, &mut Vec::new());
}

/// The transpose of [`space_to_depth`]: writes `gx` (`[batch, cin, h, w]`) from `ds`, each input
/// value from its one place in `ds` (values no output reads get zero).
pub(crate) fn depth_to_space(g: &S2dGeo, ds: &[f32], gx: &mut [f32]) {
    let (hs, ws, ld) = (g.hs(), g.ws(), g.ld());
    let [sh, sw] = g.s;
    let [ph, pw] = g.pad;
    gx.fill(0.0);
    for b in 0..g.batch {
        for c in 0..g.cin {
            let plane = &mut gx[(b * g.cin + c) * g.h * g.w..(b * g.cin + c + 1) * g.h * g.w];
            for a in 0..sh {
                for e in 0..sw {
                    let x_lo = (pw.saturating_sub(e)).div_ceil(sw);
                    let x_hi = ws.min((g.w + pw).saturating_sub(e).div_ceil(sw));
                    let row = ((c * sh + a) * sw + e) * ld + b * hs * ws;
                    for yy in 0..hs {
                        let iy = yy * sh + a;
                        if iy < ph || iy - ph >= g.h || x_lo >= x_hi {
                            continue;
                        }
                        let dst = &mut plane[(iy - ph) * g.w..(iy - ph + 1) * g.w];
                        let src = &ds[row + yy * ws..row + (yy + 1) * ws];
                        for xx in x_lo..x_hi {
                            dst[xx * sw + e - pw] = src[xx];
                        }
                    }
                }
            }
        }
    }
}

/// The weights `W [cout, cin, r·sh, t·sw]` as the `r·t` matrices `W_pq [cout, depth]`, one after
/// the other in `wpq`.
pub(crate) fn split_weights(g: &S2dGeo, wt: &[f32], wpq: &mut Vec<f32>) {
    let [sh, sw] = g.s;
    let (kh, kw, d) = (g.r * sh, g.t * sw, g.depth());
    wpq.clear();
    wpq.resize(g.r * g.t * g.cout * d, 0.0);
    for p in 0..g.r {
        for q in 0..g.t {
            let m = &mut wpq[(p * g.t + q) * g.cout * d..(p * g.t + q + 1) * g.cout * d];
            for o in 0..g.cout {
                for c in 0..g.cin {
                    for a in 0..sh {
                        for e in 0..sw {
                            m[o * d + (c * sh + a) * sw + e] =
                                wt[((o * g.cin + c) * kh + p * sh + a) * kw + q * sw + e];
                        }
                    }
                }
            }
        }
    }
}

/// The transpose of [`split_weights`] for gradients: adds the split weight gradients into `gw`
/// (`[cout, cin, kh, kw]`) from [`weight_grad`]'s transposed layout, `gpqt[c'·r·t·cout + pq·cout
/// + o] = dW_pq[o, c']`.
pub(crate) fn add_merged_weights(g: &S2dGeo, gpqt: &[f32], gw: &mut [f32]) {
    let [sh, sw] = g.s;
    let (kh, kw, rc) = (g.r * sh, g.t * sw, g.r * g.t * g.cout);
    for p in 0..g.r {
        for q in 0..g.t {
            let pq = p * g.t + q;
            for o in 0..g.cout {
                for c in 0..g.cin {
                    for a in 0..sh {
                        for e in 0..sw {
                            gw[((o * g.cin + c) * kh + p * sh + a) * kw + q * sw + e] +=
                                gpqt[((c * sh + a) * sw + e) * rc + pq * g.cout + o];
                        }
                    }
                }
            }
        }
    }
}

/// The most values of `S` (`depth` rows × the grid columns of a range of samples) that the
/// forward product of one range reads: 256 KiB, so the range stays in L2 from its rearrangement
/// through the product that packs it, with the product's output as large beside it for the
/// simnav CNN. (Its whole `S` is 3.6 MB; products over all of it at once were slower than
/// im2col.)
pub(crate) const S2D_CHUNK_VALUES: usize = 65_536;

/// The grid's column ranges, whole samples each, at most [`S2D_CHUNK_VALUES`] values of `S` (at
/// least one sample): `(first sample, end sample)`.
fn sample_ranges(g: &S2dGeo) -> impl Iterator<Item = (usize, usize)> {
    let step = (S2D_CHUNK_VALUES / (g.depth() * g.hs() * g.ws())).max(1);
    let batch = g.batch;
    (0..batch).step_by(step).map(move |b0| (b0, (b0 + step).min(batch)))
}

/// Rearranges `x` into `s` ([`S2dGeo::depth`] × [`S2dGeo::ld`], kept for the backward pass) and
/// writes `y` (`[batch, cout, oh, ow]`) = its convolution with the split weights `wpq` plus
/// `bias`. A range of samples at a time, rearranged and then multiplied while in cache, by one
/// product for all the shifts, `z [r·t·cout, m] = [W_00; W_01; …] · S[:, range]`; each output is
/// then the sum over the shifts of `z_pq` read at its grid point moved by `(p, q)`, plus the
/// bias (then `max(·, 0)` with `relu`: a following ReLU taken into the pass).
#[allow(clippy::too_many_arguments)]
pub(crate) fn forward(
    g: &S2dGeo,
    x: &[f32],
    wpq: &[f32],
    bias: &[f32],
    s: &mut Vec<f32>,
    prow: &mut Vec<f32>,
    z: &mut Vec<f32>,
    y: &mut [f32],
    relu: bool,
) {
    let (d, n, ld, hw) = (g.depth(), g.grid(), g.ld(), g.hs() * g.ws());
    let (rc, oh, ow) = (g.r * g.t * g.cout, g.oh, g.ow);
    s.resize(d * ld, 0.0);
    for row in s.chunks_exact_mut(ld) {
        row[n..].fill(0.0); // the overhang
    }
    for (b0, b1) in sample_ranges(g) {
        space_to_depth_samples(g, x, b0, b1, s, prow);
        let (j0, m) = (b0 * hw, (b1 - b0) * hw);
        z.resize(rc * m, 0.0);
        // z [r·t·cout, m] = W_stack [r·t·cout, d] · S[:, j0..j0 + m] [d, m]
        gemm_faer_strided(
            rc,
            m,
            d,
            Strided { data: wpq, ld: d },
            false,
            Strided { data: &s[j0..], ld },
            false,
            z,
            m,
            false,
        );
        for b in b0..b1 {
            for o in 0..g.cout {
                let out = &mut y[(b * g.cout + o) * oh * ow..(b * g.cout + o + 1) * oh * ow];
                let zo = o * m + (b - b0) * hw;
                shift_sums(
                    g,
                    z,
                    |p, q| ((p * g.t + q) * g.cout) * m + zo + g.shift(p, q),
                    bias[o],
                    out,
                    true,
                    relu,
                );
            }
        }
    }
}

/// One output plane `out` (`oh × ow`) = the sum over the shifts of `z` from `start(p, q)` (a run
/// of grid rows of `ws` values, the first `ow` of each read), `z_00 + z_01 + … + z_(r−1)(t−1)`
/// in that order, plus `bias`, then with `relu` `max(·, 0)`. With `fused` and a 2 × 2 kernel in
/// strides (the simnav CNN's), one pass adds all four (the same operations in the same order, so
/// the same bits as the general loop: a pass per shift, then one for the bias and the ReLU).
#[allow(clippy::too_many_arguments)]
fn shift_sums(
    g: &S2dGeo,
    z: &[f32],
    start: impl Fn(usize, usize) -> usize,
    bias: f32,
    out: &mut [f32],
    fused: bool,
    relu: bool,
) {
    let (ws, ow) = (g.ws(), g.ow);
    if fused && (g.r, g.t) == (2, 2) {
        let zr: [&[f32]; 4] = std::array::from_fn(|pq| &z[start(pq / 2, pq % 2)..]);
        sum4_plane(out, zr, ws, ow, bias, relu);
        return;
    }
    for p in 0..g.r {
        for q in 0..g.t {
            let zr = &z[start(p, q)..];
            for (oy, orow) in out.chunks_exact_mut(ow).enumerate() {
                let zrow = &zr[oy * ws..oy * ws + ow];
                if p + q == 0 {
                    orow.copy_from_slice(zrow);
                } else {
                    orow.iter_mut().zip(zrow).for_each(|(v, &t)| *v += t);
                }
            }
        }
    }
    if relu {
        out.iter_mut().for_each(|v| *v = (*v + bias).max(0.0));
    } else {
        out.iter_mut().for_each(|v| *v += bias);
    }
}

/// `v[x] = a[x] + b[x] + c[x] + d[x] + bias` (in that order), then with `relu` `max(·, 0)`, for
/// the `N` values from `x` on (unrolled, so that a run is a few vector operations).
#[inline(always)]
fn sum4_run<const N: usize>(v: &mut [f32], [a, b, c, d]: &[&[f32]; 4], x: usize, bias: f32, relu: bool) {
    let (v, a, b, c, d) = (&mut v[x..x + N], &a[x..x + N], &b[x..x + N], &c[x..x + N], &d[x..x + N]);
    for i in 0..N {
        let t = a[i] + b[i] + c[i] + d[i] + bias;
        v[i] = if relu { t.max(0.0) } else { t };
    }
}

simd::multiversion! {
    /// The fused shift sums of [`shift_sums`] over one `oh × ow` plane `out`: row `oy` from the
    /// four runs of `zr` at `oy·ws`, by runs of 16, then 4, then single values (each value's sum
    /// in the same order: the same bits at every level).
    fn sum4_plane / sum4_plane_at(out: &mut [f32], zr: [&[f32]; 4], ws: usize, ow: usize, bias: f32, relu: bool) {
        for (oy, orow) in out.chunks_exact_mut(ow).enumerate() {
            let r = oy * ws;
            let z = [&zr[0][r..r + ow], &zr[1][r..r + ow], &zr[2][r..r + ow], &zr[3][r..r + ow]];
            let mut x = 0;
            while x + 16 <= ow {
                sum4_run::<16>(orow, &z, x, bias, relu);
                x += 16;
            }
            while x + 4 <= ow {
                sum4_run::<4>(orow, &z, x, bias, relu);
                x += 4;
            }
            while x < ow {
                sum4_run::<1>(orow, &z, x, bias, relu);
                x += 1;
            }
        }
    }
}

/// Weight gradient of the split weights from the output gradient `gy` (`[batch, cout, oh, ow]`)
/// and the kept `S`, in the transposed layout `gpqt [depth, r·t·cout]` (`gpqt[c'·r·t·cout +
/// pq·cout + o] = dW_pq[o, c']`, see [`add_merged_weights`]), written (not added): `dW_pq[o, c']
/// = Σ gy[o, oy, ox] · S[c'][oy + p, ox + q]`. A range of samples at a time, one product for all
/// the shifts: `gpqt (+)= S[:, range] · Gᵀ`, with `gt` the stacked `G_pq` by grid-point rows
/// (`Gᵀ`, see [`stack_shifted_rows`]). Each value is `faer`'s sum over the range's grid points in
/// order, as the product `G · S[:, range]ᵀ` it replaced (the same bits, tested:
/// `tests::weight_grad_by_rows_matches_the_stacked_planes`). Adds each output plane's sum to the
/// bias gradient `gb` (samples in order). With `relu_y` (the output of the ReLU fused into the
/// forward pass) `gy` is masked to `relu_y > 0` first, as the ReLU's backward pass would have.
#[allow(clippy::too_many_arguments)]
pub(crate) fn weight_grad(
    g: &S2dGeo,
    gy: &[f32],
    relu_y: Option<&[f32]>,
    s: &[f32],
    gt: &mut Vec<f32>,
    planes: &mut Vec<f32>,
    gpqt: &mut Vec<f32>,
    gb: &mut [f32],
) {
    weight_grad_at(simd::level(), g, gy, relu_y, s, gt, planes, gpqt, gb)
}

/// [`weight_grad`] with the stacked gradients built at level `lv`.
#[allow(clippy::too_many_arguments)]
fn weight_grad_at(
    lv: simd::Level,
    g: &S2dGeo,
    gy: &[f32],
    relu_y: Option<&[f32]>,
    s: &[f32],
    gt: &mut Vec<f32>,
    planes: &mut Vec<f32>,
    gpqt: &mut Vec<f32>,
    gb: &mut [f32],
) {
    let (d, ld, hw) = (g.depth(), g.ld(), g.hs() * g.ws());
    let rc = g.r * g.t * g.cout;
    gpqt.resize(d * rc, 0.0); // the first range writes every value
    for (b0, b1) in sample_ranges(g) {
        let (j0, m) = (b0 * hw, (b1 - b0) * hw);
        gt.resize(m * rc, 0.0);
        stack_shifted_rows(lv, g, gy, relu_y, b0, b1, gt, planes, gb);
        // gpqt [d, r·t·cout] (+)= S[:, j0..j0 + m] [d, m] · Gᵀ [m, r·t·cout]
        let (sv, gv) = (Strided { data: &s[j0..], ld }, Strided { data: gt, ld: rc });
        gemm_faer_strided(d, rc, m, sv, false, gv, false, gpqt, rc, b0 > 0);
    }
}

/// `gt [m, r·t·cout]` = the stacked `G_pq` of samples `b0..b1` by grid-point rows (`m` = their
/// grid points; the transpose of the `[r·t·cout, m]` layout the tests' `stack_shifted` builds):
/// grid point `j = (b − b0)·hs·ws + Y·ws + X` has in block `pq·cout + o` the value of `gy[b, o]`
/// (masked to `relu_y > 0` when given) at `(Y − p, X − q)` where that is an output, else zero;
/// adds each plane's sum to `gb[o]` (samples, then planes, in order). The sample's masked planes
/// go to `planes` first; the unmoved block of each row is then written from them — at AVX2 and
/// above, for `cout` a multiple of 8 and `ow ≥ 8`, eight planes by eight columns at a time through
/// an 8 × 8 transpose in registers — and every other block of row `j` is the unmoved block of row
/// `j − (p·ws + q)`, zero before the sample's first row (where `X < q` that row's unmoved block is
/// in a zero column `ws − q + X ≥ ow`). Only values move, so every level gives the same bits.
#[allow(clippy::too_many_arguments)]
fn stack_shifted_rows(
    lv: simd::Level,
    g: &S2dGeo,
    gy: &[f32],
    relu_y: Option<&[f32]>,
    b0: usize,
    b1: usize,
    gt: &mut [f32],
    planes: &mut Vec<f32>,
    gb: &mut [f32],
) {
    let (ws, oh, ow, hw, cout) = (g.ws(), g.oh, g.ow, g.hs() * g.ws(), g.cout);
    let (rc, pl) = (g.r * g.t * cout, oh * ow);
    planes.resize(cout * pl, 0.0);
    for b in b0..b1 {
        for (o, dst) in planes.chunks_exact_mut(pl).enumerate() {
            let at = (b * cout + o) * pl..(b * cout + o + 1) * pl;
            match relu_y {
                Some(ry) => crate::elementwise::relu_back_slice(dst, &gy[at.clone()], &ry[at]),
                None => dst.copy_from_slice(&gy[at]),
            }
            gb[o] += crate::layers::plane_sum(dst);
        }
        let rows = &mut gt[(b - b0) * hw * rc..(b - b0 + 1) * hw * rc];
        #[cfg(target_arch = "x86_64")]
        if lv >= simd::Level::Avx2 && simd::Level::Avx2.supported() && cout.is_multiple_of(8) && ow >= 8 {
            // SAFETY: `supported()` checked that the CPU has AVX2; `rows` holds the sample's
            // `hs·ws` rows of `r·t·cout` values and `planes` its `cout` planes of `oh·ow`.
            unsafe { stack_rows_avx2(g, planes, rows) };
            continue;
        }
        let _ = lv;
        for (j, row) in rows.chunks_exact_mut(rc).enumerate() {
            let (yy, xx) = (j / ws, j % ws);
            for pq in 0..g.r * g.t {
                let (p, q) = (pq / g.t, pq % g.t);
                let block = &mut row[pq * cout..(pq + 1) * cout];
                if yy >= p && xx >= q && yy - p < oh && xx - q < ow {
                    let at = (yy - p) * ow + xx - q;
                    for (o, v) in block.iter_mut().enumerate() {
                        *v = planes[o * pl + at];
                    }
                } else {
                    block.fill(0.0);
                }
            }
        }
    }
}

/// The vector body of [`stack_shifted_rows`] for one sample: the unmoved block of each grid row
/// from the masked `planes` (eight planes by eight columns per 8 × 8 transpose, the column blocks
/// at `0, 8, …` and `ow − 8` for the rest, some values written twice, the same each time; zero
/// in the columns `ow..ws` and the rows `oh..hs`), then each moved block of row `j` as a copy of
/// the unmoved block of row `j − (p·ws + q)`, or zero before the first row.
///
/// # Safety
///
/// The CPU has AVX2; `rows` holds `hs·ws` rows of `r·t·cout` values, `planes` `cout` planes of
/// `oh·ow` values; `cout` is a multiple of 8 and `ow ≥ 8`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn stack_rows_avx2(g: &S2dGeo, planes: &[f32], rows: &mut [f32]) {
    use crate::gemm::pk_avx2::transpose8;
    use std::arch::x86_64::*;
    let (ws, oh, ow, hw, cout) = (g.ws(), g.oh, g.ow, g.hs() * g.ws(), g.cout);
    let (rc, pl) = (g.r * g.t * cout, oh * ow);
    assert!(rows.len() >= hw * rc && planes.len() >= cout * pl && cout.is_multiple_of(8) && ow >= 8);
    assert!(g.hs() >= oh && ws >= ow);
    let (pp, rp) = (planes.as_ptr(), rows.as_mut_ptr());
    let zero = _mm256_setzero_ps();
    for yy in 0..g.hs() {
        if yy >= oh {
            for xx in 0..ws {
                for v in 0..cout / 8 {
                    // SAFETY: row `yy·ws + xx < hw`, values `v·8..v·8 + 8` of its first block.
                    unsafe { _mm256_storeu_ps(rp.add((yy * ws + xx) * rc + v * 8), zero) };
                }
            }
            continue;
        }
        let mut x0 = 0;
        loop {
            let x = x0.min(ow - 8);
            for v in 0..cout / 8 {
                // SAFETY: planes `v·8 + i < cout`, columns `x..x + 8` (`x + 8 ≤ ow`) of row
                // `yy < oh`: inside `planes`; grid rows `yy·ws + x + k < hw`, values `v·8..v·8 + 8`
                // of their first block: inside `rows` (asserted above).
                unsafe {
                    let mut cols: [__m256; 8] =
                        std::array::from_fn(|i| _mm256_loadu_ps(pp.add((v * 8 + i) * pl + yy * ow + x)));
                    transpose8(&mut cols);
                    for (k, col) in cols.into_iter().enumerate() {
                        _mm256_storeu_ps(rp.add((yy * ws + x + k) * rc + v * 8), col);
                    }
                }
            }
            if x + 8 >= ow {
                break;
            }
            x0 += 8;
        }
        for xx in ow..ws {
            for v in 0..cout / 8 {
                // SAFETY: row `yy·ws + xx < hw`, values `v·8..v·8 + 8` of its first block.
                unsafe { _mm256_storeu_ps(rp.add((yy * ws + xx) * rc + v * 8), zero) };
            }
        }
    }
    for j in 0..hw {
        for pq in 1..g.r * g.t {
            let sh = (pq / g.t) * ws + pq % g.t;
            for v in 0..cout / 8 {
                // SAFETY: rows `j − sh < j < hw`; block `pq < r·t`, values `v·8..v·8 + 8`: inside
                // `rows`; the read (first block) and the write (block `pq ≥ 1`) do not overlap.
                unsafe {
                    let val = if j >= sh { _mm256_loadu_ps(rp.add((j - sh) * rc + v * 8)) } else { zero };
                    _mm256_storeu_ps(rp.add(j * rc + pq * cout + v * 8), val);
                }
            }
        }
    }
}

/// `gs [r·t·cout, m]` = the stacked `G_pq` of samples `b0..b1` (`m` = their grid points): block
/// `(pq, o)`, sample `b`, holds `gy[b, o]` (masked to `relu_y > 0` when given) placed on the
/// `hs × ws` grid moved by `(p, q)`, zero elsewhere; adds each plane's sum to `gb[o]`. The
/// unmoved block `G_00` is the plane with zero columns `ow..ws` and zero rows `oh..hs`; every
/// other block is `G_00` moved `p·ws + q` places along the flat grid, zeros before it: grid point
/// `(Y, X)` reads `G_00` at `(Y − p, X − q)`, and where `X < q` the flat index lands in a zero
/// column `ws − q + X ≥ ow` of the row above (or before the grid). So one pass per plane and
/// contiguous copies, not a row-by-row build of every block (small `memcpy` / `memset` calls).
/// The layout before [`stack_shifted_rows`], kept as the tests' reference.
#[cfg(test)]
#[allow(clippy::too_many_arguments)]
fn stack_shifted(
    g: &S2dGeo,
    gy: &[f32],
    relu_y: Option<&[f32]>,
    b0: usize,
    b1: usize,
    gs: &mut [f32],
    plane: &mut Vec<f32>,
    gb: &mut [f32],
) {
    let (ws, oh, ow, hw) = (g.ws(), g.oh, g.ow, g.hs() * g.ws());
    let m = (b1 - b0) * hw;
    let blk = |pq: usize, o: usize, b: usize| (pq * g.cout + o) * m + (b - b0) * hw;
    plane.resize(oh * ow, 0.0);
    for b in b0..b1 {
        for o in 0..g.cout {
            let at = (b * g.cout + o) * oh * ow..(b * g.cout + o + 1) * oh * ow;
            let src: &[f32] = match relu_y {
                Some(ry) => {
                    crate::elementwise::relu_back_slice(plane, &gy[at.clone()], &ry[at]);
                    plane
                }
                None => &gy[at],
            };
            gb[o] += crate::layers::plane_sum(src);
            let g00 = &mut gs[blk(0, o, b)..blk(0, o, b) + hw];
            for (yy, row) in g00.chunks_exact_mut(ws).enumerate() {
                if yy < oh {
                    row[..ow].copy_from_slice(&src[yy * ow..(yy + 1) * ow]);
                    row[ow..].fill(0.0);
                } else {
                    row.fill(0.0);
                }
            }
            for pq in 1..g.r * g.t {
                let sh = g.shift(pq / g.t, pq % g.t).min(hw);
                let (from, to) = (blk(0, o, b), blk(pq, o, b));
                gs.copy_within(from..from + hw - sh, to + sh);
                gs[to..to + sh].fill(0.0);
            }
        }
    }
}

/// Input gradient in `S`'s layout: `ds [depth, ld]` = `Σ_pq` (`W_pqᵀ · G`) placed at shift
/// `(p, q)`.
pub(crate) fn input_grad(g: &S2dGeo, wpq: &[f32], gg: &[f32], ds: &mut Vec<f32>) {
    let (d, n, ld) = (g.depth(), g.grid(), g.ld());
    ds.clear();
    ds.resize(d * ld, 0.0);
    for (j0, j1) in sample_ranges(g).map(|(b0, b1)| (b0 * g.hs() * g.ws(), b1 * g.hs() * g.ws())) {
        for p in 0..g.r {
            for q in 0..g.t {
                let w =
                    Strided { data: &wpq[(p * g.t + q) * g.cout * d..(p * g.t + q + 1) * g.cout * d], ld: d };
                let b = Strided { data: &gg[j0..], ld: n };
                // ds_pq[:, j0..j1] [d, m] += (W_pq [cout, d])ᵀ · G[:, j0..j1] [cout, m]
                let c = &mut ds[g.shift(p, q) + j0..];
                gemm_faer_strided(d, j1 - j0, g.cout, w, true, b, false, c, ld, true);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// The geometries of the by-rows tests: the simnav CNN's first layer (five samples: ranges of
    /// two and a short last one), a padded one with 32 outputs, one with 8 outputs onto 44 × 10
    /// (the vector blocks overlapping), one padded only in height onto 31 × 31, and two the vector
    /// body leaves to the loop (6 outputs; 3 outputs of a 3 × 2 kernel in strides).
    fn rows_geometries() -> Vec<S2dGeo> {
        let out = |h: usize, k: usize, s: usize, p: usize| (h + 2 * p - k) / s + 1;
        let geo = |cin, cout, k: [usize; 2], st: [usize; 2], pad: [usize; 2], batch, h: usize, w: usize| {
            let (oh, ow) = (out(h, k[0], st[0], pad[0]), out(w, k[1], st[1], pad[1]));
            S2dGeo::new(cin, cout, k, st, pad, batch, [h, w], [oh, ow]).expect("geometry takes the path")
        };
        vec![
            geo(4, 16, [8, 8], [4, 4], [0, 0], 5, 84, 84),
            geo(4, 32, [8, 8], [4, 4], [2, 2], 3, 81, 80),
            geo(4, 8, [8, 8], [4, 4], [2, 2], 2, 176, 40),
            geo(16, 8, [4, 4], [2, 2], [1, 0], 2, 62, 64),
            geo(11, 6, [6, 4], [3, 2], [1, 2], 2, 60, 41),
            geo(16, 3, [6, 4], [2, 2], [1, 2], 3, 60, 41),
        ]
    }

    /// An output gradient and a ReLU output for `g` (zeros, negative values and NaN among the
    /// latter, so the mask cuts).
    fn grads_and_mask(g: &S2dGeo, seed: &mut u64) -> (Vec<f32>, Vec<f32>) {
        let len = g.batch * g.cout * g.oh * g.ow;
        let gy: Vec<f32> = (0..len).map(|_| crate::gemm::lcg(seed)).collect();
        let ry: Vec<f32> = (0..len)
            .map(|i| match i % 11 {
                0 => 0.0,
                1 => -0.0,
                2 if i % 7 == 0 => f32::NAN,
                _ => crate::gemm::lcg(seed).max(0.0),
            })
            .collect();
        (gy, ry)
    }

    /// [`stack_shifted_rows`] at every level is the transpose of [`stack_shifted`] (bits, zero
    /// regions included) and adds the same bias sums, with and without the ReLU mask, for a range
    /// of samples not starting at the first, into buffers holding other values.
    #[test]
    fn stacked_rows_are_the_stacked_planes_transposed() {
        for g in rows_geometries() {
            let mut seed = 41u64;
            let (gy, ry) = grads_and_mask(&g, &mut seed);
            let (b0, b1) = (1, g.batch);
            let (m, rc) = ((b1 - b0) * g.hs() * g.ws(), g.r * g.t * g.cout);
            for relu in [false, true] {
                let mask = relu.then_some(&ry[..]);
                let (mut want, mut want_b) = (vec![1.0f32; rc * m], vec![0.5f32; g.cout]);
                stack_shifted(&g, &gy, mask, b0, b1, &mut want, &mut Vec::new(), &mut want_b);
                let want_t: Vec<f32> = (0..m * rc).map(|i| want[(i % rc) * m + i / rc]).collect();
                for lv in simd::levels() {
                    let (mut got, mut got_b, mut planes) =
                        (vec![2.0f32; m * rc], vec![0.5f32; g.cout], vec![3.0; 5]);
                    stack_shifted_rows(lv, &g, &gy, mask, b0, b1, &mut got, &mut planes, &mut got_b);
                    assert_eq!(bits(&got), bits(&want_t), "{g:?} {lv:?} relu {relu}: stacked rows");
                    assert_eq!(bits(&got_b), bits(&want_b), "{g:?} {lv:?} relu {relu}: bias sums");
                }
            }
        }
    }

    /// [`weight_grad`] (the product `S · Gᵀ` over the stacked rows) gives at every level the bits
    /// of the product `G · Sᵀ` over the stacked planes it replaced, transposed, and the same bias
    /// sums, over two passes into used buffers, with and without the ReLU mask; inputs with exact
    /// and negative zeros.
    #[test]
    fn weight_grad_by_rows_matches_the_stacked_planes() {
        for g in rows_geometries() {
            let mut seed = 43u64;
            let (d, ld, hw, rc) = (g.depth(), g.ld(), g.hs() * g.ws(), g.r * g.t * g.cout);
            for step in 0..2 {
                let x: Vec<f32> = (0..g.batch * g.cin * g.h * g.w)
                    .map(|i| match i % 17 {
                        0 => 0.0,
                        1 => -0.0,
                        _ => crate::gemm::lcg(&mut seed),
                    })
                    .collect();
                let mut s = Vec::new();
                space_to_depth(&g, &x, &mut s);
                let (gy, ry) = grads_and_mask(&g, &mut seed);
                for relu in [false, true] {
                    let mask = relu.then_some(&ry[..]);
                    // the product over the stacked planes, range by range
                    let (mut want, mut want_b) = (vec![1.5f32; rc * d], vec![0.25f32; g.cout]);
                    let (mut gs, mut plane) = (Vec::new(), Vec::new());
                    for (b0, b1) in sample_ranges(&g) {
                        let (j0, m) = (b0 * hw, (b1 - b0) * hw);
                        gs.resize(rc * m, 0.0);
                        stack_shifted(&g, &gy, mask, b0, b1, &mut gs, &mut plane, &mut want_b);
                        let (gv, sv) = (Strided { data: &gs, ld: m }, Strided { data: &s[j0..], ld });
                        gemm_faer_strided(rc, d, m, gv, false, sv, true, &mut want, d, b0 > 0);
                    }
                    let want_t: Vec<f32> = (0..d * rc).map(|i| want[(i % rc) * d + i / rc]).collect();
                    for lv in simd::levels() {
                        let (mut gt, mut planes, mut got) =
                            (vec![9.0f32; 3], vec![3.0f32; 2], vec![2.5f32; 7]);
                        let mut got_b = vec![0.25f32; g.cout];
                        weight_grad_at(lv, &g, &gy, mask, &s, &mut gt, &mut planes, &mut got, &mut got_b);
                        let what = format!("{g:?} {lv:?} step {step} relu {relu}");
                        assert_eq!(bits(&got), bits(&want_t), "{what}: weight gradients");
                        assert_eq!(bits(&got_b), bits(&want_b), "{what}: bias sums");
                    }
                }
            }
        }
    }

    /// The simnav CNN's first layer takes this path; the UAV CNN's (one input plane), the second
    /// layers (4 × 4, stride 2, onto 9 × 9 and 5 × 5) and stride-1 layers do not.
    #[test]
    fn which_geometries_take_the_path() {
        let simnav = S2dGeo::new(4, 16, [8, 8], [4, 4], [0, 0], 32, [84, 84], [20, 20]).expect("simnav");
        assert_eq!((simnav.hs(), simnav.ws(), simnav.depth()), (21, 21, 64));
        // the UAV CNN's first layer has one input plane: too shallow; with four it would qualify
        assert_eq!(S2dGeo::new(1, 32, [8, 8], [4, 4], [2, 2], 32, [81, 80], [20, 20]), None);
        let padded = S2dGeo::new(4, 32, [8, 8], [4, 4], [2, 2], 32, [81, 80], [20, 20]).expect("padded");
        assert_eq!((padded.hs(), padded.ws(), padded.depth()), (21, 21, 64));
        assert_eq!(S2dGeo::new(16, 32, [4, 4], [2, 2], [0, 0], 32, [20, 20], [9, 9]), None);
        assert_eq!(S2dGeo::new(32, 64, [4, 4], [2, 2], [1, 1], 32, [10, 10], [5, 5]), None);
        assert_eq!(S2dGeo::new(64, 64, [3, 3], [1, 1], [1, 1], 32, [5, 5], [5, 5]), None);
        assert_eq!(S2dGeo::new(4, 8, [6, 6], [4, 4], [0, 0], 32, [84, 84], [20, 20]), None);
    }

    /// `depth_to_space` is the transpose of `space_to_depth`: `⟨S(x), v⟩ = ⟨x, Sᵀ(v)⟩` on a
    /// padded, non-square geometry (each input value lands in exactly one place, or none).
    /// The one-pass `deal` gives the bits of the row-by-row copy it replaced, for both
    /// monomorphised strides, rows of `S` wider than the grid row and a source longer than needed,
    /// grid rows of one and two 16-group blocks and remainders, at every SIMD level.
    #[test]
    fn deal_matches_the_row_by_row_copy() {
        let mut seed = 11u64;
        for &(sw, ws, ld) in
            &[(4usize, 21usize, 30usize), (2, 7, 7), (4, 1, 5), (2, 13, 40), (4, 37, 40), (4, 16, 16)]
        {
            let prow: Vec<f32> = (0..ws * sw + 3).map(|_| crate::gemm::lcg(&mut seed)).collect();
            let top = 3;
            let len = top + (sw - 1) * ld + ws + 2;
            let s0: Vec<f32> = (0..len).map(|_| crate::gemm::lcg(&mut seed)).collect();
            let mut want = s0.clone();
            for e in 0..sw {
                for x in 0..ws {
                    want[top + e * ld + x] = prow[x * sw + e];
                }
            }
            for lv in simd::levels() {
                let mut got = s0.clone();
                match sw {
                    4 => deal::<4>(wide_deal(lv), &prow, &mut got, top, ld, ws),
                    _ => deal::<2>(wide_deal(lv), &prow, &mut got, top, ld, ws),
                }
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&want), "sw {sw} ws {ws} ld {ld} at {lv}");
            }
        }
    }

    /// The fused four-shift sum gives the bits of the pass-per-shift loop on the simnav geometry
    /// (random values, signed zeros, infinities and NaN among them), with and without the ReLU,
    /// at every SIMD level.
    #[test]
    fn fused_shift_sums_match_the_general_loop() {
        let g = S2dGeo::new(4, 16, [8, 8], [4, 4], [0, 0], 3, [84, 84], [20, 20]).expect("simnav");
        let (hw, m) = (g.hs() * g.ws(), 3 * g.hs() * g.ws());
        let mut seed = 3u64;
        let special = [0.0f32, -0.0, f32::INFINITY, f32::NEG_INFINITY, f32::NAN, 1e-30, -1e30];
        let z: Vec<f32> = (0..4 * g.cout * m + g.ws() + 1)
            .map(|i| {
                if i % 97 == 0 {
                    special[(i / 97) % special.len()]
                } else {
                    crate::gemm::lcg(&mut seed) * 4.0
                }
            })
            .collect();
        for (b, o, bias) in [(0usize, 0usize, 0.25f32), (1, 7, -0.0), (2, 15, 3.5)] {
            let start = |p: usize, q: usize| ((p * 2 + q) * g.cout + o) * m + b * hw + g.shift(p, q);
            for relu in [false, true] {
                let mut want = vec![0.0f32; g.oh * g.ow];
                shift_sums(&g, &z, start, bias, &mut want, false, relu);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                for lv in simd::levels() {
                    let mut got = vec![1.0f32; g.oh * g.ow];
                    let zr: [&[f32]; 4] = std::array::from_fn(|pq| &z[start(pq / 2, pq % 2)..]);
                    sum4_plane_at(lv, &mut got, zr, g.ws(), g.ow, bias, relu);
                    assert_eq!(bits(&got), bits(&want), "sample {b} output {o} relu {relu} at {lv}");
                }
            }
        }
    }

    #[test]
    fn depth_to_space_is_the_transpose() {
        let g = S2dGeo::new(11, 1, [6, 4], [3, 2], [1, 2], 2, [60, 41], [19, 21]).expect("geometry");
        let mut seed = 5u64;
        let x: Vec<f32> = (0..2 * 11 * 60 * 41).map(|_| crate::gemm::lcg(&mut seed)).collect();
        let mut s = Vec::new();
        space_to_depth(&g, &x, &mut s);
        let v: Vec<f32> = (0..s.len()).map(|_| crate::gemm::lcg(&mut seed)).collect();
        let mut back = vec![1.0; x.len()];
        depth_to_space(&g, &v, &mut back);
        let lhs: f64 = s.iter().zip(&v).map(|(&a, &b)| a as f64 * b as f64).sum();
        let rhs: f64 = x.iter().zip(&back).map(|(&a, &b)| a as f64 * b as f64).sum();
        assert!((lhs - rhs).abs() < 1e-9 * (1.0 + lhs.abs()), "{lhs} vs {rhs}");
        // every value read is a value of x or a zero of the padding
        let nonzero = s.iter().filter(|&&v| v != 0.0).count();
        assert!(nonzero <= x.len() && nonzero > x.len() / 2, "{nonzero} of {}", x.len());
    }

    /// `stack_shifted` (one masked pass per plane, the other shifts as moved copies) gives the bits
    /// of the row-by-row build of every shifted block it replaced, and the bias sums of the masked
    /// planes, on the simnav geometry and a non-square one with a 3 × 2 kernel in strides; with
    /// and without a ReLU mask (zeros, negative values and a NaN among the ReLU outputs).
    #[test]
    fn stacked_shifts_match_the_row_by_row_build() {
        let geos = [
            S2dGeo::new(4, 16, [8, 8], [4, 4], [0, 0], 3, [84, 84], [20, 20]).expect("simnav"),
            S2dGeo::new(16, 3, [6, 4], [2, 2], [1, 2], 3, [60, 41], [29, 21]).expect("geometry"),
        ];
        for g in geos {
            let (hw, ws, oh, ow) = (g.hs() * g.ws(), g.ws(), g.oh, g.ow);
            let mut seed = 7u64;
            let len = g.batch * g.cout * oh * ow;
            let gy: Vec<f32> = (0..len).map(|_| crate::gemm::lcg(&mut seed)).collect();
            let ry: Vec<f32> = (0..len)
                .map(|i| match i % 11 {
                    0 => 0.0,
                    1 => -0.0,
                    2 if i % 7 == 0 => f32::NAN,
                    _ => crate::gemm::lcg(&mut seed).max(0.0),
                })
                .collect();
            for relu in [false, true] {
                let (b0, b1) = (1, 3);
                let m = (b1 - b0) * hw;
                let rc = g.r * g.t * g.cout;
                let masked: Vec<f32> = gy
                    .iter()
                    .zip(&ry)
                    .map(|(&v, &y)| if relu && (y.is_nan() || y <= 0.0) { 0.0 } else { v })
                    .collect();
                // the row-by-row build
                let mut want = vec![1.0f32; rc * m];
                let mut want_b = vec![0.5f32; g.cout];
                for b in b0..b1 {
                    for o in 0..g.cout {
                        want_b[o] +=
                            crate::layers::plane_sum(&masked[(b * g.cout + o) * oh * ow..][..oh * ow]);
                    }
                }
                for p in 0..g.r {
                    for q in 0..g.t {
                        for o in 0..g.cout {
                            for b in b0..b1 {
                                let src = &masked[(b * g.cout + o) * oh * ow..][..oh * ow];
                                let dst = &mut want[((p * g.t + q) * g.cout + o) * m + (b - b0) * hw..][..hw];
                                for (yy, row) in dst.chunks_exact_mut(ws).enumerate() {
                                    if yy < p || yy - p >= oh {
                                        row.fill(0.0);
                                        continue;
                                    }
                                    row[..q].fill(0.0);
                                    row[q..q + ow].copy_from_slice(&src[(yy - p) * ow..(yy - p + 1) * ow]);
                                    row[q + ow..].fill(0.0);
                                }
                            }
                        }
                    }
                }
                let mut got = vec![2.0f32; rc * m];
                let mut got_b = vec![0.5f32; g.cout];
                let mask = relu.then_some(&ry[..]);
                stack_shifted(&g, &gy, mask, b0, b1, &mut got, &mut Vec::new(), &mut got_b);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&want), "relu {relu}: stacked gradients");
                assert_eq!(bits(&got_b), bits(&want_b), "relu {relu}: bias sums");
            }
        }
    }
}
