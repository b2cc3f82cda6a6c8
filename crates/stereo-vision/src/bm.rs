//! Block matching with the semantics of OpenCV's `StereoBM` (XSOBEL prefilter).
//!
//! The output equals OpenCV's fixed-point disparity (`CV_16S`, disparity × 16) pixel for pixel on
//! the valid region (the same prefilter, sums of absolute differences, texture and uniqueness tests,
//! parabolic subpixel step, left–right check and speckle filter). Sums are running box sums (the cost
//! per pixel does not depend on the block size), kept in `u16` lanes whenever
//! `2·preFilterCap·blockSize² < 65536`. With `u16` sums, explicit AVX-512BW (32 disparities per
//! instruction) or AVX2 (16) kernels, chosen at run time, update each column sum incrementally, fuse
//! it with the horizontal running sum and do the winner search, uniqueness test and subpixel step in
//! the same sweep; the portable code is the fallback and the reference of the equality tests.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Result, VisionError};
use crate::image::{Image, check_same_shape};
use crate::postfilter::{filter_speckles, validate_disparity_row};

/// Fixed-point scale of [`Disparity`] (OpenCV's `StereoMatcher::DISP_SCALE`).
pub const DISP_SCALE: i32 = 16;

/// A disparity map in OpenCV's fixed-point convention (disparity × 16 in `i16`); invalid pixels hold
/// `(min_disparity − 1) × 16`.
#[derive(Clone, Debug, PartialEq)]
pub struct Disparity {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// Row-major fixed-point disparities.
    pub data: Vec<i16>,
    /// The matcher's minimum disparity (defines the invalid value).
    pub min_disparity: i32,
}

impl Disparity {
    /// The invalid marker `(min_disparity − 1) × 16`.
    pub fn invalid_value(&self) -> i16 {
        ((self.min_disparity - 1) * DISP_SCALE) as i16
    }
    /// Disparity (pixels) at (x, y), `None` when invalid.
    pub fn get(&self, x: usize, y: usize) -> Option<f32> {
        let v = self.data[y * self.width + x];
        (v != self.invalid_value()).then(|| v as f32 / DISP_SCALE as f32)
    }
    /// Float disparity (pixels) with invalid pixels as `+inf` (Middlebury's PFM convention).
    pub fn to_f32(&self) -> Image<f32> {
        let inv = self.invalid_value();
        let data = self
            .data
            .iter()
            .map(|&v| if v == inv { f32::INFINITY } else { v as f32 / DISP_SCALE as f32 })
            .collect();
        Image::from_vec(self.width, self.height, 1, data).expect("consistent size")
    }
    /// Number of valid pixels.
    pub fn valid_count(&self) -> usize {
        let inv = self.invalid_value();
        self.data.iter().filter(|&&v| v != inv).count()
    }
}

/// Parameters of [`StereoBm`]; defaults are OpenCV's (`StereoBM_create()`), except `block_size`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StereoBmParams {
    /// Smallest disparity searched.
    pub min_disparity: i32,
    /// Number of disparities searched: a positive multiple of 16.
    pub num_disparities: i32,
    /// Odd block size, 5…255, smaller than the image's width and height.
    pub block_size: i32,
    /// Clamp of the x-Sobel prefilter, 1…63.
    pub pre_filter_cap: i32,
    /// Minimum sum over the block of |prefiltered − cap| in the left image; below it the pixel is invalid.
    pub texture_threshold: i32,
    /// Percentage margin by which the best cost must beat every non-neighbouring disparity.
    pub uniqueness_ratio: i32,
    /// Speckle filter: maximum region size (0 disables).
    pub speckle_window_size: i32,
    /// Speckle filter: maximum difference between neighbours, in 1/16 px (as OpenCV's StereoBM).
    pub speckle_range: i32,
    /// Left–right check tolerance in pixels; negative disables it.
    pub disp12_max_diff: i32,
    /// Worker threads (row bands); 1 runs on the calling thread.
    pub threads: usize,
}

impl Default for StereoBmParams {
    fn default() -> Self {
        Self {
            min_disparity: 0,
            num_disparities: 64,
            block_size: 15,
            pre_filter_cap: 31,
            texture_threshold: 10,
            uniqueness_ratio: 15,
            speckle_window_size: 0,
            speckle_range: 0,
            disp12_max_diff: -1,
            threads: 1,
        }
    }
}

impl StereoBmParams {
    /// Checks every parameter (independent of the image size).
    pub fn validate(&self) -> Result<()> {
        if self.num_disparities <= 0 || self.num_disparities % 16 != 0 {
            return Err(VisionError::param(
                "num_disparities",
                self.num_disparities,
                "a positive multiple of 16",
            ));
        }
        if self.block_size < 5 || self.block_size > 255 || self.block_size % 2 == 0 {
            return Err(VisionError::param("block_size", self.block_size, "odd, within 5..=255"));
        }
        if !(1..=63).contains(&self.pre_filter_cap) {
            return Err(VisionError::param("pre_filter_cap", self.pre_filter_cap, "within 1..=63"));
        }
        if self.texture_threshold < 0 {
            return Err(VisionError::param("texture_threshold", self.texture_threshold, "non-negative"));
        }
        if self.uniqueness_ratio < 0 {
            return Err(VisionError::param("uniqueness_ratio", self.uniqueness_ratio, "non-negative"));
        }
        if self.speckle_window_size < 0 {
            return Err(VisionError::param("speckle_window_size", self.speckle_window_size, "non-negative"));
        }
        if self.threads == 0 {
            return Err(VisionError::param("threads", 0, "at least 1"));
        }
        Ok(())
    }
}

/// OpenCV-compatible block matcher.
#[derive(Clone, Debug, Default)]
pub struct StereoBm {
    /// Parameters.
    pub params: StereoBmParams,
}

/// OpenCV's `getValidDisparityROI` for full-image inputs: (x0, x1, y0, y1), half-open.
pub fn valid_disparity_roi(
    width: usize,
    height: usize,
    min_disparity: i32,
    num_disparities: i32,
    block_size: i32,
) -> Option<(usize, usize, usize, usize)> {
    let sw2 = block_size / 2;
    let max_d = min_disparity + num_disparities - 1;
    let xmin = max_d.max(0) + sw2;
    let xmax = width as i32 - sw2;
    let ymin = sw2;
    let ymax = height as i32 - sw2;
    (xmax > xmin && ymax > ymin).then_some((xmin as usize, xmax as usize, ymin as usize, ymax as usize))
}

/// The image itself when it is grey, else its grey conversion.
pub(crate) fn gray(img: &Image<u8>) -> std::borrow::Cow<'_, Image<u8>> {
    if img.channels() == 1 { std::borrow::Cow::Borrowed(img) } else { std::borrow::Cow::Owned(img.to_gray()) }
}

/// OpenCV's x-Sobel prefilter: `clamp(Sobel_x, −cap, cap) + cap` (rows reflected at the top and
/// bottom, the first and last column and — for odd heights — the last row set to `cap`).
pub fn prefilter_xsobel(src: &Image<u8>, cap: i32) -> Image<u8> {
    let (w, h) = src.size();
    let cap8 = cap as u8;
    let mut dst = Image::<u8>::filled(w, h, 1, cap8);
    if w < 2 || h < 2 {
        return dst;
    }
    let d = src.data();
    let row = |y: usize| &d[y * w..(y + 1) * w];
    let mut y = 0;
    while y + 1 < h {
        let r1 = row(y);
        let r0 = if y > 0 { row(y - 1) } else { row(1) };
        let r2 = row(y + 1);
        let r3 = if y + 2 < h { row(y + 2) } else { r1 };
        for (dy, (a, b, c)) in [(0usize, (r0, r1, r2)), (1, (r1, r2, r3))] {
            let out = &mut dst.row_mut(y + dy)[1..w - 1];
            let (a0, a2) = (&a[..w - 2], &a[2..]);
            let (b0, b2) = (&b[..w - 2], &b[2..]);
            let (c0, c2) = (&c[..w - 2], &c[2..]);
            for (x, o) in out.iter_mut().enumerate() {
                let v = (a2[x] as i32 - a0[x] as i32)
                    + 2 * (b2[x] as i32 - b0[x] as i32)
                    + (c2[x] as i32 - c0[x] as i32);
                *o = (v.clamp(-cap, cap) + cap) as u8;
            }
        }
        y += 2;
    }
    dst
}

/// Accumulator lane type for the sums (u16 when the maximum sum fits, else u32).
trait Acc: Copy + Default + Send + Sync + Ord + 'static {
    const MAX: Self;
    fn from_u8(v: u8) -> Self;
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn to_u32(self) -> u32;
}
impl Acc for u16 {
    const MAX: Self = u16::MAX;
    #[inline(always)]
    fn from_u8(v: u8) -> Self {
        v as u16
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self.wrapping_add(o)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self.wrapping_sub(o)
    }
    #[inline(always)]
    fn to_u32(self) -> u32 {
        self as u32
    }
}
impl Acc for u32 {
    const MAX: Self = u32::MAX;
    #[inline(always)]
    fn from_u8(v: u8) -> Self {
        v as u32
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self.wrapping_add(o)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self.wrapping_sub(o)
    }
    #[inline(always)]
    fn to_u32(self) -> u32 {
        self
    }
}

/// Everything a band needs, shared read-only.
struct BmCtx<'a> {
    w: usize,
    h: usize,
    nd: usize,
    min_d: i32,
    sw2: usize,
    /// Prefiltered left image.
    left: &'a [u8],
    /// Prefiltered right image with every row reversed.
    right_rev: &'a [u8],
    /// First computed column (OpenCV's `lofs`) and one past the last.
    cx0: usize,
    cx1: usize,
    /// For each cost column j (image column cx0 − sw2 − 1 + j): the left column and the start in
    /// the reversed right row of the k = 0..nd run.
    lcol: Vec<usize>,
    rstart: Vec<usize>,
    /// tab[v] = |v − cap| (texture).
    tex_tab: [u8; 256],
    texture_threshold: u32,
    uniqueness: u32,
    want_cost: bool,
}

/// One band of rows `[y0, y1)`: fixed-point disparities (full width) and costs.
fn bm_band<A: Acc>(ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
    let (w, nd, sw2) = (ctx.w, ctx.nd, ctx.sw2);
    let invalid = ((ctx.min_d - 1) * DISP_SCALE) as i16;
    let mut out = vec![invalid; (y1 - y0) * w];
    let mut costs = if ctx.want_cost { vec![u32::MAX; (y1 - y0) * w] } else { Vec::new() };
    let ncols = ctx.lcol.len();
    let mut colsum = vec![A::default(); ncols * nd];
    let mut texcol = vec![0u32; ncols];
    let mut sad = vec![A::default(); nd];
    // Initial vertical sums over rows y0 - sw2 ..= y0 + sw2 - 1 (the loop adds the last row).
    for yy in (y0 - sw2)..(y0 + sw2) {
        add_row::<A>(ctx, yy, None, &mut colsum, &mut texcol);
    }
    for y in y0..y1 {
        let old = if y > y0 { Some(y - sw2 - 1) } else { None };
        add_row::<A>(ctx, y + sw2, old, &mut colsum, &mut texcol);
        let orow = &mut out[(y - y0) * w..(y - y0 + 1) * w];
        let crow = if ctx.want_cost { &mut costs[(y - y0) * w..(y - y0 + 1) * w] } else { &mut [][..] };
        match_row::<A>(ctx, &colsum, &texcol, &mut sad, orow, crow);
    }
    (out, costs)
}

/// [`bm_band`] with `u16` sums: the explicit AVX2 kernel when the CPU has it (and `simd`), else the
/// portable one.
fn bm_band_u16(ctx: &BmCtx, y0: usize, y1: usize, simd: Simd) -> (Vec<i16>, Vec<u32>) {
    #[cfg(target_arch = "x86_64")]
    {
        if simd == Simd::Best
            && ctx.nd.is_multiple_of(32)
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx2")
        {
            // SAFETY: AVX-512F/BW and AVX2 are available (checked at run time).
            return unsafe { simd_x86::bm_band_u16_avx512(ctx, y0, y1) };
        }
        if simd != Simd::None && ctx.nd.is_multiple_of(16) && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is available (checked at run time).
            return unsafe { simd_x86::bm_band_u16_avx2(ctx, y0, y1) };
        }
    }
    let _ = simd;
    bm_band::<u16>(ctx, y0, y1)
}

/// Which explicit SIMD kernels may run (tests compare them with the portable code).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Simd {
    /// Portable code only.
    None,
    /// At most AVX2.
    #[cfg_attr(not(test), allow(dead_code))]
    Avx2,
    /// The widest the CPU has (AVX-512BW, else AVX2).
    Best,
}

#[cfg(target_arch = "x86_64")]
mod simd_x86 {
    //! Explicit AVX2 kernel of the `u16` block matcher: the vertical column sums are updated
    //! incrementally for 16 disparities per instruction and fused with the horizontal running sum,
    //! winner search (largest disparity among equal costs), uniqueness test and subpixel step.

    use std::arch::x86_64::*;

    use super::{BmCtx, DISP_SCALE, add_row_impl};

    /// Bit mask (two bits per `u16` lane, as `movemask_epi8` gives) of the lanes `k − 1 ..= k + 1`
    /// inside the 16-lane chunk starting at lane `base`.
    #[inline(always)]
    fn near_mask(k: usize, base: usize) -> u32 {
        let sh = 2 * (k as i64 - 1 - base as i64);
        let m: u64 = if sh >= 0 {
            if sh < 64 { 0x3F << sh } else { 0 }
        } else if -sh < 64 {
            0x3F >> (-sh)
        } else {
            0
        };
        m as u32
    }

    /// One band of rows `[y0, y1)` (see `bm_band`); requires `ctx.nd.is_multiple_of(16)` and sums below 65536.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn bm_band_u16_avx2(ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
        let (w, nd, sw2) = (ctx.w, ctx.nd, ctx.sw2);
        let nv = nd / 16;
        let invalid = ((ctx.min_d - 1) * DISP_SCALE) as i16;
        let mut out = vec![invalid; (y1 - y0) * w];
        let mut costs = if ctx.want_cost { vec![u32::MAX; (y1 - y0) * w] } else { Vec::new() };
        let ncols = ctx.lcol.len();
        let mut colsum = vec![0u16; ncols * nd];
        let mut texcol = vec![0u32; ncols];
        let mut sad = vec![0u16; nd];
        for (&lc, &rs) in ctx.lcol.iter().zip(&ctx.rstart) {
            assert!(lc < w && rs + nd <= w, "cost column outside the row");
        }
        // Initial vertical sums over rows y0 - sw2 ..= y0 + sw2 - 1; the row loop adds the last one.
        for yy in (y0 - sw2)..(y0 + sw2) {
            add_row_impl::<u16>(ctx, yy, None, &mut colsum, &mut texcol);
        }
        let thr = ctx.texture_threshold;
        let uniq = ctx.uniqueness;
        let lut = &ctx.tex_tab;
        // SAFETY: every cost column j < ncols holds nd sums, its right-image run rs .. rs + nd lies
        // inside the row (checked above), and `sad` holds nd values.
        unsafe {
            for y in y0..y1 {
                let ynew = y + sw2;
                // The first row of the band only adds; later rows also subtract row y - sw2 - 1.
                let yold = if y > y0 { y - sw2 - 1 } else { ynew };
                let sub = y > y0;
                let ln = &ctx.left[ynew * w..(ynew + 1) * w];
                let rn = &ctx.right_rev[ynew * w..(ynew + 1) * w];
                let lo = &ctx.left[yold * w..(yold + 1) * w];
                let ro = &ctx.right_rev[yold * w..(yold + 1) * w];
                let orow = &mut out[(y - y0) * w..(y - y0 + 1) * w];
                let mut crow =
                    if ctx.want_cost { Some(&mut costs[(y - y0) * w..(y - y0 + 1) * w]) } else { None };
                let cs = colsum.as_mut_ptr();
                let sp = sad.as_mut_ptr();
                let zero = _mm_setzero_si128();
                // Updates cost column j to this row and returns a pointer to it.
                let update = |j: usize, texcol: &mut [u32]| -> *const u16 {
                    let (lc, rs) = (ctx.lcol[j], ctx.rstart[j]);
                    let (lvn, lvo) = (ln[lc], lo[lc]);
                    // SAFETY: j < ncols, and rs + nd <= w was checked above.
                    {
                        let col = cs.add(j * nd);
                        let bn = _mm_set1_epi8(lvn as i8);
                        let bo = if sub { _mm_set1_epi8(lvo as i8) } else { zero };
                        let (pn, po) = (rn.as_ptr().add(rs), ro.as_ptr().add(rs));
                        for c in 0..nv {
                            let a = _mm_loadu_si128(pn.add(16 * c) as *const __m128i);
                            let da = _mm_or_si128(_mm_subs_epu8(a, bn), _mm_subs_epu8(bn, a));
                            let v = _mm256_loadu_si256(col.add(16 * c) as *const __m256i);
                            let mut v = _mm256_add_epi16(v, _mm256_cvtepu8_epi16(da));
                            if sub {
                                let b = _mm_loadu_si128(po.add(16 * c) as *const __m128i);
                                let db = _mm_or_si128(_mm_subs_epu8(b, bo), _mm_subs_epu8(bo, b));
                                v = _mm256_sub_epi16(v, _mm256_cvtepu8_epi16(db));
                            }
                            _mm256_storeu_si256(col.add(16 * c) as *mut __m256i, v);
                        }
                        let t = &mut texcol[j];
                        *t += lut[lvn as usize] as u32;
                        if sub {
                            *t -= lut[lvo as usize] as u32;
                        }
                        col
                    }
                };
                // Window of the first output column: cost columns 0 ..= 2·sw2 (column 0 leaves first).
                for c in 0..nv {
                    _mm256_storeu_si256(sp.add(16 * c) as *mut __m256i, _mm256_setzero_si256());
                }
                let mut tsum = 0u32;
                for j in 0..=2 * sw2 {
                    let col = update(j, &mut texcol);
                    for c in 0..nv {
                        let s = _mm256_loadu_si256(sp.add(16 * c) as *const __m256i);
                        let v = _mm256_loadu_si256(col.add(16 * c) as *const __m256i);
                        _mm256_storeu_si256(sp.add(16 * c) as *mut __m256i, _mm256_add_epi16(s, v));
                    }
                    tsum += texcol[j];
                }
                for x in ctx.cx0..ctx.cx1 {
                    let jn = x - ctx.cx0 + 2 * sw2 + 1;
                    let jo = jn - 2 * sw2 - 1;
                    let cn = update(jn, &mut texcol);
                    let co = cs.add(jo * nd) as *const u16;
                    let mut vmin = _mm256_set1_epi16(-1);
                    for c in 0..nv {
                        let s = _mm256_loadu_si256(sp.add(16 * c) as *const __m256i);
                        let a = _mm256_loadu_si256(cn.add(16 * c) as *const __m256i);
                        let b = _mm256_loadu_si256(co.add(16 * c) as *const __m256i);
                        let s = _mm256_sub_epi16(_mm256_add_epi16(s, a), b);
                        _mm256_storeu_si256(sp.add(16 * c) as *mut __m256i, s);
                        vmin = _mm256_min_epu16(vmin, s);
                    }
                    tsum = tsum + texcol[jn] - texcol[jo];
                    if tsum < thr {
                        continue;
                    }
                    let m = _mm_min_epu16(_mm256_castsi256_si128(vmin), _mm256_extracti128_si256::<1>(vmin));
                    let minsad = (_mm_cvtsi128_si32(_mm_minpos_epu16(m)) & 0xFFFF) as u32;
                    let vm = _mm256_set1_epi16(minsad as u16 as i16);
                    // Largest disparity with the minimum cost (OpenCV keeps the first strict minimum
                    // scanning from the largest disparity down).
                    let mut k = 0usize;
                    for c in (0..nv).rev() {
                        let s = _mm256_loadu_si256(sp.add(16 * c) as *const __m256i);
                        let mk = _mm256_movemask_epi8(_mm256_cmpeq_epi16(s, vm)) as u32;
                        if mk != 0 {
                            k = 16 * c + (31 - mk.leading_zeros() as usize) / 2;
                            break;
                        }
                    }
                    if uniq > 0 {
                        let thresh = (minsad + minsad * uniq / 100).min(65535);
                        let vt = _mm256_set1_epi16(thresh as u16 as i16);
                        let mut reject = false;
                        for c in 0..nv {
                            let s = _mm256_loadu_si256(sp.add(16 * c) as *const __m256i);
                            let below = _mm256_cmpeq_epi16(_mm256_min_epu16(s, vt), s);
                            let mk = _mm256_movemask_epi8(below) as u32 & !near_mask(k, 16 * c);
                            if mk != 0 {
                                reject = true;
                                break;
                            }
                        }
                        if reject {
                            continue;
                        }
                    }
                    let base = ctx.min_d + k as i32;
                    let v = if k > 0 && k + 1 < nd {
                        let p = *sp.add(k - 1) as i32;
                        let n = *sp.add(k + 1) as i32;
                        let d = p + n - 2 * minsad as i32 + (p - n).abs();
                        (base * 256 + if d != 0 { (p - n) * 256 / d } else { 0 } + 15) >> 4
                    } else {
                        (base * 256 + 15) >> 4
                    };
                    orow[x] = v as i16;
                    if let Some(cr) = crow.as_deref_mut() {
                        cr[x] = minsad;
                    }
                }
            }
        }
        (out, costs)
    }

    /// Bit mask (one bit per lane) of the lanes `k − 1 ..= k + 1` inside the 32-lane chunk
    /// starting at lane `base`.
    #[inline(always)]
    fn near_mask1(k: usize, base: usize) -> u32 {
        let sh = k as i64 - 1 - base as i64;
        let m: u64 = if sh >= 0 {
            if sh < 64 { 0x7 << sh } else { 0 }
        } else if -sh < 64 {
            0x7 >> (-sh)
        } else {
            0
        };
        m as u32
    }

    /// As [`bm_band_u16_avx2`] with 32 disparities per AVX-512BW instruction; requires
    /// `ctx.nd.is_multiple_of(32)`.
    #[target_feature(enable = "avx512f,avx512bw,avx2")]
    pub(super) unsafe fn bm_band_u16_avx512(ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
        let (w, nd, sw2) = (ctx.w, ctx.nd, ctx.sw2);
        let nv = nd / 32;
        let invalid = ((ctx.min_d - 1) * DISP_SCALE) as i16;
        let mut out = vec![invalid; (y1 - y0) * w];
        let mut costs = if ctx.want_cost { vec![u32::MAX; (y1 - y0) * w] } else { Vec::new() };
        let ncols = ctx.lcol.len();
        let mut colsum = vec![0u16; ncols * nd];
        let mut texcol = vec![0u32; ncols];
        let mut sad = vec![0u16; nd];
        for (&lc, &rs) in ctx.lcol.iter().zip(&ctx.rstart) {
            assert!(lc < w && rs + nd <= w, "cost column outside the row");
        }
        // Initial vertical sums over rows y0 - sw2 ..= y0 + sw2 - 1; the row loop adds the last one.
        for yy in (y0 - sw2)..(y0 + sw2) {
            add_row_impl::<u16>(ctx, yy, None, &mut colsum, &mut texcol);
        }
        let thr = ctx.texture_threshold;
        let uniq = ctx.uniqueness;
        let lut = &ctx.tex_tab;
        // SAFETY: every cost column j < ncols holds nd sums, its right-image run rs .. rs + nd lies
        // inside the row (checked above), and `sad` holds nd values.
        unsafe {
            for y in y0..y1 {
                let ynew = y + sw2;
                // The first row of the band only adds; later rows also subtract row y - sw2 - 1.
                let yold = if y > y0 { y - sw2 - 1 } else { ynew };
                let sub = y > y0;
                let ln = &ctx.left[ynew * w..(ynew + 1) * w];
                let rn = &ctx.right_rev[ynew * w..(ynew + 1) * w];
                let lo = &ctx.left[yold * w..(yold + 1) * w];
                let ro = &ctx.right_rev[yold * w..(yold + 1) * w];
                let orow = &mut out[(y - y0) * w..(y - y0 + 1) * w];
                let mut crow =
                    if ctx.want_cost { Some(&mut costs[(y - y0) * w..(y - y0 + 1) * w]) } else { None };
                let cs = colsum.as_mut_ptr();
                let sp = sad.as_mut_ptr();
                let zero = _mm256_setzero_si256();
                // Updates cost column j to this row and returns a pointer to it.
                let update = |j: usize, texcol: &mut [u32]| -> *const u16 {
                    let (lc, rs) = (ctx.lcol[j], ctx.rstart[j]);
                    let (lvn, lvo) = (ln[lc], lo[lc]);
                    // SAFETY: j < ncols, and rs + nd <= w was checked above.
                    {
                        let col = cs.add(j * nd);
                        let bn = _mm256_set1_epi8(lvn as i8);
                        let bo = if sub { _mm256_set1_epi8(lvo as i8) } else { zero };
                        let (pn, po) = (rn.as_ptr().add(rs), ro.as_ptr().add(rs));
                        for c in 0..nv {
                            let a = _mm256_loadu_si256(pn.add(32 * c) as *const __m256i);
                            let da = _mm256_or_si256(_mm256_subs_epu8(a, bn), _mm256_subs_epu8(bn, a));
                            let v = _mm512_loadu_epi16(col.add(32 * c) as *const i16);
                            let mut v = _mm512_add_epi16(v, _mm512_cvtepu8_epi16(da));
                            if sub {
                                let b = _mm256_loadu_si256(po.add(32 * c) as *const __m256i);
                                let db = _mm256_or_si256(_mm256_subs_epu8(b, bo), _mm256_subs_epu8(bo, b));
                                v = _mm512_sub_epi16(v, _mm512_cvtepu8_epi16(db));
                            }
                            _mm512_storeu_epi16(col.add(32 * c) as *mut i16, v);
                        }
                        let t = &mut texcol[j];
                        *t += lut[lvn as usize] as u32;
                        if sub {
                            *t -= lut[lvo as usize] as u32;
                        }
                        col
                    }
                };
                // Window of the first output column: cost columns 0 ..= 2·sw2 (column 0 leaves first).
                for c in 0..nv {
                    _mm512_storeu_epi16(sp.add(32 * c) as *mut i16, _mm512_setzero_si512());
                }
                let mut tsum = 0u32;
                for j in 0..=2 * sw2 {
                    let col = update(j, &mut texcol);
                    for c in 0..nv {
                        let s = _mm512_loadu_epi16(sp.add(32 * c) as *const i16);
                        let v = _mm512_loadu_epi16(col.add(32 * c) as *const i16);
                        _mm512_storeu_epi16(sp.add(32 * c) as *mut i16, _mm512_add_epi16(s, v));
                    }
                    tsum += texcol[j];
                }
                for x in ctx.cx0..ctx.cx1 {
                    let jn = x - ctx.cx0 + 2 * sw2 + 1;
                    let jo = jn - 2 * sw2 - 1;
                    let cn = update(jn, &mut texcol);
                    let co = cs.add(jo * nd) as *const u16;
                    let mut vmin = _mm512_set1_epi16(-1);
                    for c in 0..nv {
                        let s = _mm512_loadu_epi16(sp.add(32 * c) as *const i16);
                        let a = _mm512_loadu_epi16(cn.add(32 * c) as *const i16);
                        let b = _mm512_loadu_epi16(co.add(32 * c) as *const i16);
                        let s = _mm512_sub_epi16(_mm512_add_epi16(s, a), b);
                        _mm512_storeu_epi16(sp.add(32 * c) as *mut i16, s);
                        vmin = _mm512_min_epu16(vmin, s);
                    }
                    tsum = tsum + texcol[jn] - texcol[jo];
                    if tsum < thr {
                        continue;
                    }
                    let vmin =
                        _mm256_min_epu16(_mm512_castsi512_si256(vmin), _mm512_extracti64x4_epi64::<1>(vmin));
                    let m = _mm_min_epu16(_mm256_castsi256_si128(vmin), _mm256_extracti128_si256::<1>(vmin));
                    let minsad = (_mm_cvtsi128_si32(_mm_minpos_epu16(m)) & 0xFFFF) as u32;
                    let vm = _mm512_set1_epi16(minsad as u16 as i16);
                    // Largest disparity with the minimum cost (OpenCV keeps the first strict minimum
                    // scanning from the largest disparity down).
                    let mut k = 0usize;
                    for c in (0..nv).rev() {
                        let s = _mm512_loadu_epi16(sp.add(32 * c) as *const i16);
                        let mk = _mm512_cmpeq_epi16_mask(s, vm);
                        if mk != 0 {
                            k = 32 * c + 31 - mk.leading_zeros() as usize;
                            break;
                        }
                    }
                    if uniq > 0 {
                        let thresh = (minsad + minsad * uniq / 100).min(65535);
                        let vt = _mm512_set1_epi16(thresh as u16 as i16);
                        let mut reject = false;
                        for c in 0..nv {
                            let s = _mm512_loadu_epi16(sp.add(32 * c) as *const i16);
                            let mk = _mm512_cmple_epu16_mask(s, vt) & !near_mask1(k, 32 * c);
                            if mk != 0 {
                                reject = true;
                                break;
                            }
                        }
                        if reject {
                            continue;
                        }
                    }
                    let base = ctx.min_d + k as i32;
                    let v = if k > 0 && k + 1 < nd {
                        let p = *sp.add(k - 1) as i32;
                        let n = *sp.add(k + 1) as i32;
                        let d = p + n - 2 * minsad as i32 + (p - n).abs();
                        (base * 256 + if d != 0 { (p - n) * 256 / d } else { 0 } + 15) >> 4
                    } else {
                        (base * 256 + 15) >> 4
                    };
                    orow[x] = v as i16;
                    if let Some(cr) = crow.as_deref_mut() {
                        cr[x] = minsad;
                    }
                }
            }
        }
        (out, costs)
    }
}

/// Adds the absolute differences of row `ynew` to the vertical sums and subtracts row `yold`'s.
#[inline(always)]
fn add_row<A: Acc>(ctx: &BmCtx, ynew: usize, yold: Option<usize>, colsum: &mut [A], texcol: &mut [u32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is available (checked at run time).
            unsafe { add_row_avx2::<A>(ctx, ynew, yold, colsum, texcol) };
            return;
        }
    }
    add_row_impl::<A>(ctx, ynew, yold, colsum, texcol)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn add_row_avx2<A: Acc>(
    ctx: &BmCtx,
    ynew: usize,
    yold: Option<usize>,
    colsum: &mut [A],
    texcol: &mut [u32],
) {
    add_row_impl::<A>(ctx, ynew, yold, colsum, texcol)
}

#[inline(always)]
fn add_row_impl<A: Acc>(ctx: &BmCtx, ynew: usize, yold: Option<usize>, colsum: &mut [A], texcol: &mut [u32]) {
    let (w, nd) = (ctx.w, ctx.nd);
    let ln = &ctx.left[ynew * w..(ynew + 1) * w];
    let rn = &ctx.right_rev[ynew * w..(ynew + 1) * w];
    match yold {
        None => {
            for (j, cs) in colsum.chunks_exact_mut(nd).enumerate() {
                let lv = ln[ctx.lcol[j]];
                let r = &rn[ctx.rstart[j]..ctx.rstart[j] + nd];
                for (c, &rv) in cs.iter_mut().zip(r) {
                    *c = c.add(A::from_u8(lv.abs_diff(rv)));
                }
                texcol[j] += ctx.tex_tab[lv as usize] as u32;
            }
        }
        Some(yo) => {
            let lo = &ctx.left[yo * w..(yo + 1) * w];
            let ro = &ctx.right_rev[yo * w..(yo + 1) * w];
            for (j, cs) in colsum.chunks_exact_mut(nd).enumerate() {
                let (lc, rs) = (ctx.lcol[j], ctx.rstart[j]);
                let (lvn, lvo) = (ln[lc], lo[lc]);
                let rnn = &rn[rs..rs + nd];
                let roo = &ro[rs..rs + nd];
                for ((c, &a), &b) in cs.iter_mut().zip(rnn).zip(roo) {
                    *c = c.add(A::from_u8(lvn.abs_diff(a))).sub(A::from_u8(lvo.abs_diff(b)));
                }
                texcol[j] = texcol[j] + ctx.tex_tab[lvn as usize] as u32 - ctx.tex_tab[lvo as usize] as u32;
            }
        }
    }
}

#[inline(always)]
fn match_row<A: Acc>(
    ctx: &BmCtx,
    colsum: &[A],
    texcol: &[u32],
    sad: &mut [A],
    orow: &mut [i16],
    crow: &mut [u32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is available (checked at run time).
            unsafe { match_row_avx2::<A>(ctx, colsum, texcol, sad, orow, crow) };
            return;
        }
    }
    match_row_impl::<A>(ctx, colsum, texcol, sad, orow, crow)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn match_row_avx2<A: Acc>(
    ctx: &BmCtx,
    colsum: &[A],
    texcol: &[u32],
    sad: &mut [A],
    orow: &mut [i16],
    crow: &mut [u32],
) {
    match_row_impl::<A>(ctx, colsum, texcol, sad, orow, crow)
}

/// Horizontal running sums, winner-take-all, texture, uniqueness and subpixel for one row.
#[inline(always)]
fn match_row_impl<A: Acc>(
    ctx: &BmCtx,
    colsum: &[A],
    texcol: &[u32],
    sad: &mut [A],
    orow: &mut [i16],
    crow: &mut [u32],
) {
    let (nd, sw2) = (ctx.nd, ctx.sw2);
    let invalid = ((ctx.min_d - 1) * DISP_SCALE) as i16;
    // Cost column j covers image column cx0 - sw2 - 1 + j; the window of output column x
    // (cx0 <= x < cx1) is columns x - sw2 ..= x + sw2, i.e. j = x - cx0 + 1 ..= x - cx0 + 2·sw2 + 1.
    // Start with columns j = 0 .. 2·sw2 (column j = 0 is subtracted at the first step).
    for v in sad.iter_mut() {
        *v = A::default();
    }
    let mut tsum = 0u32;
    for j in 0..=2 * sw2 {
        let cs = &colsum[j * nd..(j + 1) * nd];
        for (s, &c) in sad.iter_mut().zip(cs) {
            *s = s.add(c);
        }
        tsum += texcol[j];
    }
    for x in ctx.cx0..ctx.cx1 {
        let jn = x - ctx.cx0 + 2 * sw2 + 1;
        let jo = jn - 2 * sw2 - 1;
        let cn = &colsum[jn * nd..(jn + 1) * nd];
        let co = &colsum[jo * nd..(jo + 1) * nd];
        let mut minv = A::MAX;
        for ((s, &a), &b) in sad.iter_mut().zip(cn).zip(co) {
            *s = s.add(a).sub(b);
            minv = minv.min(*s);
        }
        tsum = tsum + texcol[jn] - texcol[jo];
        if tsum < ctx.texture_threshold {
            continue;
        }
        // OpenCV scans disparities from the largest down and keeps the first strict minimum:
        // among equal costs the largest disparity wins.
        let k = sad.iter().rposition(|&v| v == minv).unwrap_or(0);
        let minsad = minv.to_u32();
        if ctx.uniqueness > 0 {
            let thresh = minsad + minsad * ctx.uniqueness / 100;
            let mut n_below = 0u32;
            for &v in sad.iter() {
                n_below += (v.to_u32() <= thresh) as u32;
            }
            let lo = k.saturating_sub(1);
            let hi = (k + 1).min(nd - 1);
            let near = (lo..=hi).filter(|&i| sad[i].to_u32() <= thresh).count() as u32;
            if n_below > near {
                continue;
            }
        }
        let base = ctx.min_d + k as i32;
        let v = if k > 0 && k + 1 < nd {
            let p = sad[k - 1].to_u32() as i32;
            let n = sad[k + 1].to_u32() as i32;
            let d = p + n - 2 * minsad as i32 + (p - n).abs();
            (base * 256 + if d != 0 { (p - n) * 256 / d } else { 0 } + 15) >> 4
        } else {
            (base * 256 + 15) >> 4
        };
        orow[x] = v as i16;
        if !crow.is_empty() {
            crow[x] = minsad;
        }
    }
    let _ = invalid;
}

impl StereoBm {
    /// A matcher with `params` (checked when computing).
    pub fn new(params: StereoBmParams) -> Self {
        Self { params }
    }

    /// Disparity of a rectified pair (grey or RGB; RGB is converted with OpenCV's weights).
    pub fn compute(&self, left: &Image<u8>, right: &Image<u8>) -> Result<Disparity> {
        check_same_shape("StereoBm left/right images", left, right)?;
        let p = &self.params;
        p.validate()?;
        let (w, h) = left.size();
        if p.block_size as usize >= w.min(h) {
            return Err(VisionError::param(
                "block_size",
                p.block_size,
                &format!("smaller than the image's width and height ({w}x{h})"),
            ));
        }
        let lg = gray(left);
        let rg = gray(right);
        let lp = prefilter_xsobel(&lg, p.pre_filter_cap);
        let rp = prefilter_xsobel(&rg, p.pre_filter_cap);
        Ok(self.compute_prefiltered(&lp, &rp))
    }

    /// Matching on already prefiltered images (sizes checked by the caller).
    fn compute_prefiltered(&self, lp: &Image<u8>, rp: &Image<u8>) -> Disparity {
        self.compute_prefiltered_with(lp, rp, Simd::Best)
    }

    /// As [`Self::compute_prefiltered`] with a choice of kernels (tests).
    fn compute_prefiltered_with(&self, lp: &Image<u8>, rp: &Image<u8>, simd: Simd) -> Disparity {
        let p = &self.params;
        let (w, h) = lp.size();
        let nd = p.num_disparities as usize;
        let min_d = p.min_disparity;
        let invalid = ((min_d - 1) * DISP_SCALE) as i16;
        let mut disp = Disparity { width: w, height: h, data: vec![invalid; w * h], min_disparity: min_d };
        let lofs = (nd as i32 - 1 + min_d).max(0);
        let rofs = -(nd as i32 - 1 + min_d).min(0);
        let width1 = w as i32 - rofs - nd as i32 + 1;
        if lofs >= w as i32 || rofs >= w as i32 || width1 < 1 {
            return disp;
        }
        let Some((rx0, rx1, ry0, ry1)) = valid_disparity_roi(w, h, min_d, p.num_disparities, p.block_size)
        else {
            return disp;
        };
        let sw2 = (p.block_size / 2) as usize;
        let cx0 = lofs as usize;
        let cx1 = ((lofs + width1) as usize).min(w);
        // Cost columns cover image columns cx0 - sw2 - 1 ..= cx1 - 1 + sw2, clamped like OpenCV.
        let mut lcol = Vec::new();
        let mut rstart = Vec::new();
        for xi in (cx0 as i64 - sw2 as i64 - 1)..(cx1 as i64 + sw2 as i64) {
            let xr = xi - lofs as i64; // OpenCV's x relative to lptr0/rptr0
            let l = (xr.clamp(-(lofs as i64), w as i64 - 1 - lofs as i64) + lofs as i64) as usize;
            let rb = (xr.clamp(-(rofs as i64), w as i64 - nd as i64 - rofs as i64) + rofs as i64) as usize;
            // Right columns rb + (nd-1-k) for k = 0..nd; reversed row index w-1-c.
            lcol.push(l);
            rstart.push(w - 1 - (rb + nd - 1));
        }
        let right_rev: Vec<u8> = (0..h).flat_map(|y| rp.row(y).iter().rev().copied()).collect();
        let mut tex_tab = [0u8; 256];
        for (v, t) in tex_tab.iter_mut().enumerate() {
            *t = (v as i32 - p.pre_filter_cap).unsigned_abs() as u8;
        }
        let ctx = BmCtx {
            w,
            h,
            nd,
            min_d,
            sw2,
            left: lp.data(),
            right_rev: &right_rev,
            cx0,
            cx1,
            lcol,
            rstart,
            tex_tab,
            texture_threshold: p.texture_threshold as u32,
            uniqueness: p.uniqueness_ratio as u32,
            want_cost: p.disp12_max_diff >= 0,
        };
        let _ = ctx.h;
        let use_u16 = 2 * p.pre_filter_cap as u64 * (p.block_size as u64).pow(2) < 65536;
        let rows = ry1 - ry0;
        let nb = p.threads.clamp(1, rows);
        let bands: Vec<(usize, usize)> =
            (0..nb).map(|b| (ry0 + rows * b / nb, ry0 + rows * (b + 1) / nb)).collect();
        let run = |&(a, b): &(usize, usize)| {
            let (mut d, c) = if use_u16 { bm_band_u16(&ctx, a, b, simd) } else { bm_band::<u32>(&ctx, a, b) };
            if p.disp12_max_diff >= 0 {
                let mut buf = Vec::new();
                for (drow, crow) in d.chunks_exact_mut(w).zip(c.chunks_exact(w)) {
                    validate_disparity_row(drow, crow, min_d, p.num_disparities, p.disp12_max_diff, &mut buf);
                }
            }
            // Outside the valid ROI columns everything is invalid.
            for drow in d.chunks_exact_mut(w) {
                drow[..rx0].fill(invalid);
                drow[rx1..].fill(invalid);
            }
            d
        };
        let results: Vec<Vec<i16>> =
            if nb == 1 { bands.iter().map(run).collect() } else { bands.par_iter().map(run).collect() };
        for ((a, b), d) in bands.iter().zip(results) {
            disp.data[a * w..b * w].copy_from_slice(&d);
        }
        if p.speckle_window_size > 0 && p.speckle_range >= 0 {
            filter_speckles(&mut disp.data, w, h, invalid, p.speckle_window_size as usize, p.speckle_range);
        }
        disp
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A textured pair: the right image is the left one shifted by a disparity that varies by band,
    /// plus a little noise, all from one seed.
    pub(crate) fn textured_pair(w: usize, h: usize, seed: u64) -> (Image<u8>, Image<u8>) {
        let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut next = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 33) as u32
        };
        let base: Vec<u8> = (0..w * h).map(|_| (next() % 256) as u8).collect();
        let mut l = Image::<u8>::filled(w, h, 1, 0);
        let mut r = Image::<u8>::filled(w, h, 1, 0);
        for y in 0..h {
            let d = 3 + (y * 7 / h) * 5;
            for x in 0..w {
                // Smooth a little so the Sobel prefilter sees structure, not only noise.
                let v = |xx: usize| {
                    let xx = xx.min(w - 1);
                    (base[y * w + xx] as u32 + base[y * w + (xx + 1).min(w - 1)] as u32) / 2
                };
                l.row_mut(y)[x] = v(x) as u8;
                r.row_mut(y)[x] = (v(x + d) as i32 + (next() % 5) as i32 - 2).clamp(0, 255) as u8;
            }
        }
        (l, r)
    }

    #[test]
    fn simd_kernel_equals_portable_kernel() {
        let (l, r) = textured_pair(173, 61, 7);
        let lp = prefilter_xsobel(&l, 31);
        let rp = prefilter_xsobel(&r, 31);
        let cases = [
            (0, 64, 15, 10, 15, -1),
            (0, 16, 5, 0, 0, -1),
            (-5, 32, 9, 100, 15, 1),
            (7, 48, 21, 10, 5, 0),
            (-40, 32, 7, 30, 50, 2),
            (0, 16, 11, 0, 100, -1),
            (3, 96, 13, 5, 10, -1),
            (-20, 64, 5, 0, 25, 0),
        ];
        for (min_d, nd, bs, tex, uniq, d12) in cases {
            for threads in [1, 3] {
                let bm = StereoBm::new(StereoBmParams {
                    min_disparity: min_d,
                    num_disparities: nd,
                    block_size: bs,
                    texture_threshold: tex,
                    uniqueness_ratio: uniq,
                    disp12_max_diff: d12,
                    threads,
                    ..Default::default()
                });
                let a = bm.compute_prefiltered_with(&lp, &rp, Simd::None);
                assert!(a.valid_count() > 100, "case {min_d} {nd} {bs}: too few valid pixels");
                for simd in [Simd::Avx2, Simd::Best] {
                    let b = bm.compute_prefiltered_with(&lp, &rp, simd);
                    assert_eq!(
                        a, b,
                        "{simd:?}: min_d {min_d} nd {nd} block {bs} tex {tex} uniq {uniq} d12 {d12}"
                    );
                }
            }
        }
    }
}
