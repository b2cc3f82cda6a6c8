//! Block matching with the semantics of OpenCV's `StereoBM` (XSOBEL prefilter).
//!
//! The output equals OpenCV's fixed-point disparity (`CV_16S`, disparity × 16) pixel for pixel on
//! the valid region (the same prefilter, sums of absolute differences, texture and uniqueness tests,
//! parabolic subpixel step, left–right check and speckle filter). Sums are running box sums (the cost
//! per pixel does not depend on the block size), kept in `u16` lanes whenever
//! `2·preFilterCap·blockSize² < 65536`. With `u16` sums, explicit AVX-512BW (32 disparities per
//! instruction) or AVX2 (16) kernels — one body over `crate::lanes` — update each column sum
//! incrementally, fuse it with the horizontal running sum and do the winner search, uniqueness test
//! and subpixel step in the same sweep. For 32, 64, 96 or 128 disparities the AVX2 level runs a
//! kernel that keeps the window sums of all disparities in registers across a row and defers the
//! winner search of the textured pixels to batches without data-dependent branches
//! (`simd_avx2_regs`). The kernels follow a [`simd::Level`]:
//! [`StereoBm::compute`] uses [`simd::level()`], [`StereoBm::compute_at`] a given one; at
//! [`Level::Portable`] only functions without target features run. The portable code is the
//! reference of the equality tests, and is itself tested against a direct implementation.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Result, VisionError};
use crate::image::{Image, check_same_shape};
use crate::postfilter::{filter_speckles_within, validate_disparity_row};
use simd::Level;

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
    let mut dst = Image::new(0, 0, 1);
    prefilter_xsobel_into(simd::level(), src, cap, &mut dst);
    dst
}

/// As [`prefilter_xsobel`], into `dst` (reshaped when it is not of `src`'s size, one channel; its
/// old contents do not matter), with the row kernel of `level` (every level gives the same bits).
fn prefilter_xsobel_into(level: Level, src: &Image<u8>, cap: i32, dst: &mut Image<u8>) {
    let (w, h) = src.size();
    let cap8 = cap as u8;
    if dst.size() != (w, h) || dst.channels() != 1 {
        *dst = Image::<u8>::filled(w, h, 1, cap8);
    } else if w < 2 || h < 2 {
        dst.data_mut().fill(cap8);
    } else {
        // what the loop below does not write: the first and last columns, an odd height's last row
        for r in dst.data_mut().chunks_exact_mut(w) {
            r[0] = cap8;
            r[w - 1] = cap8;
        }
        if h % 2 == 1 {
            dst.row_mut(h - 1).fill(cap8);
        }
    }
    if w < 2 || h < 2 {
        return;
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
            sobel_row_at(level, a, b, c, cap as i16, &mut dst.row_mut(y + dy)[1..w - 1]);
        }
        y += 2;
    }
}

simd::multiversion! {
    /// One output row of the prefilter: columns 1 ..< w − 1 (`out`) from the rows above (`a`),
    /// at (`b`) and below (`c`), each `w` wide. In `i16` (|v| ≤ 4·255), so the loop vectorises on
    /// 16-bit lanes; integer arithmetic, the same bits at every level.
    fn sobel_row / sobel_row_at(a: &[u8], b: &[u8], c: &[u8], cap16: i16, out: &mut [u8]) {
        let w = out.len() + 2;
        let (a0, a2) = (&a[..w - 2], &a[2..w]);
        let (b0, b2) = (&b[..w - 2], &b[2..w]);
        let (c0, c2) = (&c[..w - 2], &c[2..w]);
        for (x, o) in out.iter_mut().enumerate() {
            let v = (a2[x] as i16 - a0[x] as i16) + 2 * (b2[x] as i16 - b0[x] as i16) + (c2[x] as i16 - c0[x] as i16);
            *o = (v.clamp(-cap16, cap16) + cap16) as u8;
        }
    }
}

/// The images [`StereoBm::compute_at`] reuses from call to call on one thread (the prefiltered
/// pair and the reversed right image): a frame's match then allocates none of them, and the
/// memory is not handed back to the system and faulted in again every frame.
#[derive(Default)]
struct BmBuffers {
    left: Image<u8>,
    right: Image<u8>,
    right_rev: Vec<u8>,
}

thread_local! {
    static BUFFERS: std::cell::RefCell<BmBuffers> = std::cell::RefCell::new(BmBuffers::default());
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
    /// A single band, whose outputs hold the whole image (no copy into it afterwards).
    whole_image: bool,
}

/// The texture test of a band's rows, a row at a time ahead of the matching: per image column
/// the vertical window sum of |prefiltered − cap| (at most 255·255, so `u16`), and per output
/// column x in `cx0..cx1` whether the block's sum (over the cost columns of `x`'s window,
/// `lcol`'s clamped columns included) is at least the threshold. Without a threshold every pixel
/// passes and nothing is summed. Plain loops over whole rows, which the compiler vectorises
/// (apart from the running sum over the cost columns).
struct TextureRows {
    /// Vertical sums per image column.
    col: Vec<u16>,
    /// Running sums over the cost columns: `pre[j]` is the sum of columns `0..j`.
    pre: Vec<u32>,
    /// 1 where output column `cx0 + i` passes the test, else 0.
    pass: Vec<u8>,
    /// Cost columns `run.0..run.1` read consecutive image columns from `lcol[run.0]` on (the
    /// others are clamped at the edges).
    run: (usize, usize),
}

impl TextureRows {
    fn new(ctx: &BmCtx) -> Self {
        let on = ctx.texture_threshold > 0;
        TextureRows {
            col: if on { vec![0; ctx.w] } else { Vec::new() },
            pre: if on { vec![0; ctx.lcol.len() + 1] } else { Vec::new() },
            pass: vec![u8::from(!on); ctx.cx1 - ctx.cx0],
            run: Self::run(&ctx.lcol),
        }
    }

    /// The longest stretch of cost columns reading consecutive image columns, the first found.
    fn run(lcol: &[usize]) -> (usize, usize) {
        let (mut best, mut start) = ((0, 0), 0);
        for j in 0..lcol.len() {
            if j > start && lcol[j] != lcol[j - 1] + 1 {
                start = j;
            }
            if j + 1 - start > best.1 - best.0 {
                best = (start, j + 1);
            }
        }
        best
    }

    /// Adds row `ynew`'s values to the vertical sums and subtracts row `yold`'s.
    #[inline(always)]
    fn add_row(&mut self, ctx: &BmCtx, ynew: usize, yold: Option<usize>) {
        if ctx.texture_threshold == 0 {
            return;
        }
        let w = ctx.w;
        // |v − cap| for every byte v, as `tex_tab` holds it (its entry 0 is cap).
        let cap = ctx.tex_tab[0];
        let rn = &ctx.left[ynew * w..(ynew + 1) * w];
        match yold {
            Some(yo) => {
                let ro = &ctx.left[yo * w..(yo + 1) * w];
                for ((c, &a), &b) in self.col.iter_mut().zip(rn).zip(ro) {
                    *c = c.wrapping_add(a.abs_diff(cap) as u16).wrapping_sub(b.abs_diff(cap) as u16);
                }
            }
            None => {
                for (c, &a) in self.col.iter_mut().zip(rn) {
                    *c = c.wrapping_add(a.abs_diff(cap) as u16);
                }
            }
        }
    }

    /// The current row's pass flags (see `pass`).
    #[inline(always)]
    fn textured(&mut self, ctx: &BmCtx) -> &[u8] {
        if ctx.texture_threshold > 0 {
            let mut acc = 0u32;
            self.pre[0] = 0;
            let (j0, j1) = self.run;
            let pre = &mut self.pre[1..];
            for (p, &lc) in pre[..j0].iter_mut().zip(&ctx.lcol) {
                acc += self.col[lc] as u32;
                *p = acc;
            }
            if j1 > j0 {
                let c0 = ctx.lcol[j0];
                for (p, &c) in pre[j0..j1].iter_mut().zip(&self.col[c0..c0 + (j1 - j0)]) {
                    acc += c as u32;
                    *p = acc;
                }
            }
            for (p, &lc) in pre[j1..].iter_mut().zip(&ctx.lcol[j1..]) {
                acc += self.col[lc] as u32;
                *p = acc;
            }
            // Output column cx0 + i: cost columns i + 1 ..= i + 2·sw2 + 1.
            let bs = 2 * ctx.sw2 + 1;
            let thr = ctx.texture_threshold;
            let n = self.pass.len();
            let (lo, hi) = (&self.pre[1..1 + n], &self.pre[1 + bs..1 + bs + n]);
            for ((f, &a), &b) in self.pass.iter_mut().zip(lo).zip(hi) {
                *f = u8::from(b - a >= thr);
            }
        }
        &self.pass
    }
}

/// A band's outputs before matching: rows `y0..y1` of disparities, all invalid, and (when the
/// left–right check needs them) of best costs, all `u32::MAX`; with `ctx.whole_image`, every row
/// of the image (the band's at their own rows, the others left so): see [`out_row0`].
fn band_outputs(ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
    let n = if ctx.whole_image { ctx.h * ctx.w } else { (y1 - y0) * ctx.w };
    let invalid = ((ctx.min_d - 1) * DISP_SCALE) as i16;
    (vec![invalid; n], if ctx.want_cost { vec![u32::MAX; n] } else { Vec::new() })
}

/// The image row that a band's outputs from [`band_outputs`] start at: row `y` of the band is
/// output row `y − out_row0`.
#[inline(always)]
fn out_row0(ctx: &BmCtx, y0: usize) -> usize {
    if ctx.whole_image { 0 } else { y0 }
}

/// One band of rows `[y0, y1)`: fixed-point disparities (full width) and costs. Portable code;
/// [`bm_band_at`] also runs it compiled for AVX2.
#[inline(always)]
fn bm_band<A: Acc>(ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
    let (w, nd, sw2) = (ctx.w, ctx.nd, ctx.sw2);
    let (mut out, mut costs) = band_outputs(ctx, y0, y1);
    let r0 = out_row0(ctx, y0);
    let ncols = ctx.lcol.len();
    let mut colsum = vec![A::default(); ncols * nd];
    let mut texcol = vec![0u32; ncols];
    let mut sad = vec![A::default(); nd];
    // Initial vertical sums over rows y0 - sw2 ..= y0 + sw2 - 1 (the loop adds the last row).
    for yy in (y0 - sw2)..(y0 + sw2) {
        add_row_impl::<A>(ctx, yy, None, &mut colsum, &mut texcol);
    }
    for y in y0..y1 {
        let old = if y > y0 { Some(y - sw2 - 1) } else { None };
        add_row_impl::<A>(ctx, y + sw2, old, &mut colsum, &mut texcol);
        let orow = &mut out[(y - r0) * w..(y - r0 + 1) * w];
        let crow = if ctx.want_cost { &mut costs[(y - r0) * w..(y - r0 + 1) * w] } else { &mut [][..] };
        match_row_impl::<A>(ctx, &colsum, &texcol, &mut sad, orow, crow);
    }
    (out, costs)
}

/// [`bm_band`] compiled for the baseline target: what [`simd::Level::Portable`] runs.
fn bm_band_portable<A: Acc>(ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
    bm_band::<A>(ctx, y0, y1)
}

/// [`bm_band`] compiled for AVX2 (the same operations; the compiler vectorises the loops).
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn bm_band_avx2<A: Acc>(ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
    bm_band::<A>(ctx, y0, y1)
}

/// One band at `level` (capped by what the CPU supports): [`bm_band`] compiled for AVX2 from
/// [`simd::Level::Avx2`] up, else [`bm_band_portable`], which has no target features.
fn bm_band_at<A: Acc>(level: Level, ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
    #[cfg(target_arch = "x86_64")]
    if level >= Level::Avx2 && Level::Avx2.supported() {
        // SAFETY: `supported()` checked AVX2.
        return unsafe { bm_band_avx2::<A>(ctx, y0, y1) };
    }
    let _ = level;
    bm_band_portable::<A>(ctx, y0, y1)
}

/// One band with `u16` sums (the caller checked that every sum stays below 65536) at `level`:
/// for `nd` ∈ {32, 64, 96, 128} at AVX2 and up the AVX2 register kernel (it keeps every window
/// sum of a row in registers; on a Zen 5 EPYC, the one AVX-512 machine it was compared on, it took
/// 0.47 of the 32-lane AVX-512BW kernel's time: docs/PERFORMANCE.md), for other `nd % 32 == 0` at
/// AVX-512 the AVX-512BW kernel (32 disparities per instruction), for `nd % 16 == 0` at AVX2 the
/// 16-lane one, else [`bm_band_at`]. Every kernel gives the same bits.
fn bm_band_u16_at(level: Level, ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = level >= Level::Avx2 && Level::Avx2.supported();
        if avx2 && ctx.nd <= 128 && ctx.nd.is_multiple_of(32) {
            // SAFETY: `supported()` checked AVX2; nd is one of 32, 64, 96, 128; sums below
            // 65536 (the caller's contract).
            return unsafe { simd_avx2_regs::bm_band_u16_avx2_regs(ctx, y0, y1) };
        }
        if level >= Level::Avx512 && Level::Avx512.supported() && ctx.nd.is_multiple_of(32) {
            // SAFETY: `supported()` checked AVX-512F/BW and AVX2; nd % 32 == 0; sums below 65536
            // (as above).
            return unsafe { simd_x86::bm_band_u16_avx512(ctx, y0, y1) };
        }
        if avx2 && ctx.nd.is_multiple_of(16) {
            // SAFETY: `supported()` checked AVX2; nd % 16 == 0; sums below 65536 (as above).
            return unsafe { simd_x86::bm_band_u16_avx2(ctx, y0, y1) };
        }
    }
    bm_band_at::<u16>(level, ctx, y0, y1)
}

#[cfg(target_arch = "x86_64")]
mod simd_x86 {
    //! Explicit kernels of the `u16` block matcher, one body for AVX2 (16 disparities per
    //! instruction) and AVX-512BW (32): the vertical column sums are updated incrementally and
    //! fused with the horizontal running sum, winner search (largest disparity among equal costs),
    //! uniqueness test and subpixel step.

    use super::{BmCtx, add_row_impl};
    use crate::lanes::{Avx2, Avx512, Lanes, near_mask};

    /// The rows one output row of a band reads: the entering row `n` and (with `sub`) the leaving
    /// row `o` of the left and the reversed right image.
    struct Rows<'r> {
        ln: &'r [u8],
        lo: &'r [u8],
        rn: &'r [u8],
        ro: &'r [u8],
        sub: bool,
    }

    /// Updates cost column `j` to the current row (adds the entering row's absolute differences,
    /// subtracts the leaving row's) and returns a pointer to its `nd` sums.
    ///
    /// # Safety
    /// `L`'s features; `cs` points at `ctx.lcol.len() · nd` sums, `nd` is a multiple of `L::N`,
    /// and `ctx.rstart[j] + nd` is at most the row length (`j` itself is bounds-checked).
    #[inline(always)]
    unsafe fn update_col<L: Lanes>(
        ctx: &BmCtx,
        rows: &Rows,
        cs: *mut u16,
        j: usize,
        texcol: &mut [u32],
    ) -> *const u16 {
        let (nd, nl) = (ctx.nd, L::N);
        let nv = nd / nl;
        let (lc, rs) = (ctx.lcol[j], ctx.rstart[j]);
        let (lvn, lvo) = (rows.ln[lc], rows.lo[lc]);
        let sub = rows.sub;
        debug_assert!(rs + nd <= rows.rn.len() && rs + nd <= rows.ro.len());
        // SAFETY: the caller's contract: `L`'s features; column j < ncols (indexing `ctx.lcol`
        // checked it) holds nd = nv·N sums at `cs + j·nd`, and both right-row runs rs .. rs + nd
        // are inside their rows.
        let col = unsafe {
            let col = cs.add(j * nd);
            let zero = L::zero_u8();
            let bn = L::splat_u8(lvn);
            let bo = if sub { L::splat_u8(lvo) } else { zero };
            let (pn, po) = (rows.rn.as_ptr().add(rs), rows.ro.as_ptr().add(rs));
            for c in 0..nv {
                let a = L::load_u8(pn.add(nl * c));
                let da = L::absdiff_u8(a, bn);
                let v = L::load(col.add(nl * c));
                let mut v = L::add(v, L::widen(da));
                if sub {
                    let b = L::load_u8(po.add(nl * c));
                    let db = L::absdiff_u8(b, bo);
                    v = L::sub(v, L::widen(db));
                }
                L::store(col.add(nl * c), v);
            }
            col
        };
        let lut = &ctx.tex_tab;
        let t = &mut texcol[j];
        *t += lut[lvn as usize] as u32;
        if sub {
            *t -= lut[lvo as usize] as u32;
        }
        col
    }

    /// One band of rows `[y0, y1)` (see `bm_band`) with `L::N` disparities per instruction.
    ///
    /// # Safety
    /// The CPU must have `L`'s features; `ctx.nd` must be a multiple of `L::N` and every sum below
    /// 65536.
    #[inline(always)]
    unsafe fn bm_band_u16_lanes<L: Lanes>(ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
        let (w, nd, sw2) = (ctx.w, ctx.nd, ctx.sw2);
        let nl = L::N;
        let nv = nd / nl;
        debug_assert!(nd.is_multiple_of(nl) && nv > 0, "nd {nd} not a multiple of {nl}");
        debug_assert!(y0 >= sw2 && y1 + sw2 <= ctx.h && y0 <= y1, "band {y0}..{y1} outside the image");
        debug_assert_eq!(ctx.lcol.len(), ctx.rstart.len());
        let (mut out, mut costs) = super::band_outputs(ctx, y0, y1);
        let r0 = super::out_row0(ctx, y0);
        let ncols = ctx.lcol.len();
        let mut colsum = vec![0u16; ncols * nd];
        let mut texcol = vec![0u32; ncols];
        let mut sad = vec![0u16; nd];
        for (&lc, &rs) in ctx.lcol.iter().zip(&ctx.rstart) {
            assert!(lc < w && rs + nd <= w, "cost column outside the row");
        }
        debug_assert!(ctx.cx1 + 2 * sw2 < ncols + ctx.cx0, "window outside the cost columns");
        // Initial vertical sums over rows y0 - sw2 ..= y0 + sw2 - 1; the row loop adds the last one.
        for yy in (y0 - sw2)..(y0 + sw2) {
            add_row_impl::<u16>(ctx, yy, None, &mut colsum, &mut texcol);
        }
        let thr = ctx.texture_threshold;
        let uniq = ctx.uniqueness;
        // SAFETY: the CPU has `L`'s features (the caller's contract). Every cost column j < ncols
        // holds nd = nv·N sums and its right-image run rs .. rs + nd lies inside the row (both
        // checked above), `sad` holds nd values, and the columns jn, jo of output column x are
        // below ncols (checked above); so every N-lane load and store is in bounds.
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
                let orow = &mut out[(y - r0) * w..(y - r0 + 1) * w];
                let mut crow =
                    if ctx.want_cost { Some(&mut costs[(y - r0) * w..(y - r0 + 1) * w]) } else { None };
                let cs = colsum.as_mut_ptr();
                let sp = sad.as_mut_ptr();
                let rows = Rows { ln, lo, rn, ro, sub };
                // Window of the first output column: cost columns 0 ..= 2·sw2 (column 0 leaves first).
                for c in 0..nv {
                    L::store(sp.add(nl * c), L::zero());
                }
                let mut tsum = 0u32;
                for j in 0..=2 * sw2 {
                    let col = update_col::<L>(ctx, &rows, cs, j, &mut texcol);
                    for c in 0..nv {
                        let s = L::load(sp.add(nl * c));
                        let v = L::load(col.add(nl * c));
                        L::store(sp.add(nl * c), L::add(s, v));
                    }
                    tsum += texcol[j];
                }
                for x in ctx.cx0..ctx.cx1 {
                    let jn = x - ctx.cx0 + 2 * sw2 + 1;
                    let jo = jn - 2 * sw2 - 1;
                    let cn = update_col::<L>(ctx, &rows, cs, jn, &mut texcol);
                    let co = cs.add(jo * nd) as *const u16;
                    let mut vmin = L::splat(u16::MAX);
                    for c in 0..nv {
                        let s = L::load(sp.add(nl * c));
                        let a = L::load(cn.add(nl * c));
                        let b = L::load(co.add(nl * c));
                        let s = L::sub(L::add(s, a), b);
                        L::store(sp.add(nl * c), s);
                        vmin = L::min(vmin, s);
                    }
                    tsum = tsum + texcol[jn] - texcol[jo];
                    if tsum < thr {
                        continue;
                    }
                    let minsad = L::hmin(vmin) as u32;
                    let vm = L::splat(minsad as u16);
                    // Largest disparity with the minimum cost (OpenCV keeps the first strict minimum
                    // scanning from the largest disparity down).
                    let mut k = 0usize;
                    for c in (0..nv).rev() {
                        let s = L::load(sp.add(nl * c));
                        let mk = L::eq_mask(s, vm);
                        if mk != 0 {
                            k = nl * c + (31 - mk.leading_zeros() as usize) / L::MASK_BITS;
                            break;
                        }
                    }
                    if uniq > 0 {
                        let thresh = (minsad + minsad * uniq / 100).min(65535);
                        let vt = L::splat(thresh as u16);
                        let mut reject = false;
                        for c in 0..nv {
                            let s = L::load(sp.add(nl * c));
                            let mk = L::le_mask(s, vt) & !near_mask::<L>(k, nl * c);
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

    /// [`bm_band_u16_lanes`] with AVX2 (16 disparities per instruction).
    ///
    /// # Safety
    /// The CPU must support AVX2; `ctx.nd.is_multiple_of(16)` and every sum below 65536.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn bm_band_u16_avx2(ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
        // SAFETY: AVX2 is enabled here and the caller guarantees the rest.
        unsafe { bm_band_u16_lanes::<Avx2>(ctx, y0, y1) }
    }

    /// [`bm_band_u16_lanes`] with AVX-512BW (32 disparities per instruction).
    ///
    /// # Safety
    /// The CPU must support AVX-512F/BW and AVX2; `ctx.nd.is_multiple_of(32)` and every sum
    /// below 65536.
    #[target_feature(enable = "avx512f,avx512bw,avx2")]
    pub(super) unsafe fn bm_band_u16_avx512(ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
        // SAFETY: AVX-512F/BW and AVX2 are enabled here and the caller guarantees the rest.
        unsafe { bm_band_u16_lanes::<Avx512>(ctx, y0, y1) }
    }
}

#[cfg(target_arch = "x86_64")]
mod simd_avx2_regs {
    //! The AVX2 `u16` kernel for 32, 64, 96 or 128 disparities (`nd = 16·NV`, `NV` even): the
    //! window sums of all disparities stay in `NV` registers while a row is swept; each cost
    //! column is updated once per row and added to the window in the same step, which also takes
    //! the minimum; batches of textured pixels then get one bit mask of all disparities each
    //! (those at or below the uniqueness threshold), and the winner, uniqueness test and subpixel
    //! step run 8 pixels at a time in vector lanes, without data-dependent branches.
    //!
    //! Lane order: the absolute differences of 32 disparities are taken on bytes and widened by
    //! interleaving, so a pair of vectors `(2p, 2p + 1)` holds disparities `32p + [0..8, 16..24]`
    //! and `32p + [8..16, 24..32]`; packing the pair's comparison masks back to bytes restores the
    //! natural order. Sums sit in memory in the same order: position `32p + q` holds disparity
    //! `32p + q` with bits 3 and 4 of `q` swapped ([`pos`]).
    //!
    //! The window sums are kept biased by 2¹⁵ (they start at `0x8000` and are only added to and
    //! subtracted from, wrapping): as `i16` a biased sum's signed order is the sum's unsigned
    //! order, so the threshold mask is one signed comparison a vector. Every sum is at most
    //! 2·cap·block² ≤ 65534 ([`band`] checks it).

    use std::arch::x86_64::*;

    use super::{BmCtx, DISP_SCALE};

    /// The rows one output row reads: the entering row `n` and the leaving row `o` of the left and
    /// the reversed right image (the leaving ones are unused without `SUB`).
    struct Rows {
        ln: *const u8,
        lo: *const u8,
        rn: *const u8,
        ro: *const u8,
    }

    /// Storage position of disparity index `d` (bits 3 and 4 swapped).
    #[inline(always)]
    pub(super) const fn pos(d: usize) -> usize {
        (d & !24) | ((d & 8) << 1) | ((d & 16) >> 1)
    }

    /// `|a − b|` per byte, for bytes of at most 127 (prefiltered values: at most 2·63 = 126, as
    /// [`band`] checks): the wrapping difference is then the signed one, and its absolute value
    /// (two instructions, not the three of max − min).
    ///
    /// # Safety
    /// AVX2.
    #[inline(always)]
    unsafe fn absdiff(a: __m256i, b: __m256i) -> __m256i {
        // SAFETY: AVX2 (the caller's contract); register operands only.
        unsafe { _mm256_abs_epi8(_mm256_sub_epi8(a, b)) }
    }

    /// The entering (and, with `SUB`, leaving) row's pixels of one cost column: what
    /// [`ColStep::pair`] adds to the column's sums.
    struct ColStep {
        bn: __m256i,
        bo: __m256i,
        pn: *const u8,
        po: *const u8,
        col: *mut u16,
    }

    impl ColStep {
        /// The step of cost column `j`.
        ///
        /// # Safety
        /// AVX2; [`update_col`]'s contract.
        #[inline(always)]
        unsafe fn new<const NV: usize, const SUB: bool>(
            ctx: &BmCtx,
            rows: &Rows,
            cs: *mut u16,
            j: usize,
        ) -> Self {
            // SAFETY: the caller's contract bounds every index and pointer offset below.
            unsafe {
                let lc = *ctx.lcol.get_unchecked(j);
                let rs = *ctx.rstart.get_unchecked(j);
                let lvn = *rows.ln.add(lc);
                let lvo = if SUB { *rows.lo.add(lc) } else { 0 };
                ColStep {
                    bn: _mm256_set1_epi8(lvn as i8),
                    bo: _mm256_set1_epi8(lvo as i8),
                    pn: rows.rn.add(rs),
                    po: rows.ro.add(rs),
                    col: cs.add(j * 16 * NV),
                }
            }
        }

        /// Vectors `p` and `p + 1` of the column's sums updated to the current row (stored, and
        /// returned).
        ///
        /// # Safety
        /// AVX2; `p + 1 < NV` of the `new` call.
        #[inline(always)]
        unsafe fn pair<const SUB: bool>(&self, p: usize) -> (__m256i, __m256i) {
            // SAFETY: the caller's contract bounds every pointer offset below.
            unsafe {
                let dn = absdiff(_mm256_loadu_si256(self.pn.add(16 * p) as *const __m256i), self.bn);
                let (lo, hi) = if SUB {
                    // Byte pairs (new, old) · (1, −1): new − old in 16 bits.
                    let pm = _mm256_set1_epi16(0xFF01u16 as i16);
                    let d_o = absdiff(_mm256_loadu_si256(self.po.add(16 * p) as *const __m256i), self.bo);
                    (
                        _mm256_maddubs_epi16(_mm256_unpacklo_epi8(dn, d_o), pm),
                        _mm256_maddubs_epi16(_mm256_unpackhi_epi8(dn, d_o), pm),
                    )
                } else {
                    let zero = _mm256_setzero_si256();
                    (_mm256_unpacklo_epi8(dn, zero), _mm256_unpackhi_epi8(dn, zero))
                };
                let c0 = self.col.add(16 * p) as *mut __m256i;
                let c1 = self.col.add(16 * p + 16) as *mut __m256i;
                let v0 = _mm256_add_epi16(_mm256_loadu_si256(c0), lo);
                let v1 = _mm256_add_epi16(_mm256_loadu_si256(c1), hi);
                _mm256_storeu_si256(c0, v0);
                _mm256_storeu_si256(c1, v1);
                (v0, v1)
            }
        }
    }

    /// Updates cost column `j` to the current row (adds the entering row's absolute differences
    /// and, with `SUB`, subtracts the leaving row's) and returns its `NV` vectors of sums.
    ///
    /// # Safety
    /// AVX2; `j < ctx.lcol.len()`, `cs` points at `ctx.lcol.len() · 16·NV` sums, the row
    /// pointers at rows of `ctx.w` bytes, and every
    /// `ctx.lcol[j] < w`, `ctx.rstart[j] + 16·NV <= w`.
    #[inline(always)]
    unsafe fn update_col<const NV: usize, const SUB: bool>(
        ctx: &BmCtx,
        rows: &Rows,
        cs: *mut u16,
        j: usize,
    ) -> [__m256i; NV] {
        // SAFETY: the caller's contract (the same as `ColStep`'s).
        unsafe {
            let step = ColStep::new::<NV, SUB>(ctx, rows, cs, j);
            let mut out = [_mm256_setzero_si256(); NV];
            let mut p = 0;
            while p < NV {
                (out[p], out[p + 1]) = step.pair::<SUB>(p);
                p += 2;
            }
            out
        }
    }

    /// Pixels whose winner search is deferred to [`resolve`], at most this many at a time (a
    /// multiple of 8).
    const BATCH: usize = 32;

    /// Offset in a batch slot (`u16` units; a slot is 16 pad lanes, the `16·NV` sums in storage
    /// order, 16 pad lanes) of disparity index `i − 2`: disparities −2, −1 and `nd` fall on pads.
    const SLOT_POS: [u8; 131] = {
        let mut t = [0u8; 131];
        let mut i = 0;
        while i < 131 {
            t[i] = if i < 2 { 14 + i as u8 } else { 16 + pos(i - 2) as u8 };
            i += 1;
        }
        t
    };

    /// [`resolve`]'s per-batch working arrays, allocated once per band (so no batch initialises
    /// them), padded to whole groups of 8 pixels: each pixel's threshold mask as 32-bit words
    /// (word `c` holds disparities `32c .. 32c + 32`, one array per word, so that a group's
    /// words load as one vector), then (as `i32` lanes) the best cost, the uniqueness threshold
    /// and the results.
    struct Scratch {
        words: [[u32; BATCH]; 4],
        mins: [i32; BATCH],
        thresh: [i32; BATCH],
        los: [i32; BATCH],
        his: [i32; BATCH],
        near: [[i32; BATCH]; 4],
        disp: [i32; BATCH],
        cost: [i32; BATCH],
    }

    impl Scratch {
        fn new() -> Self {
            let z = [0i32; BATCH];
            Self {
                words: [[0; BATCH]; 4],
                mins: z,
                thresh: z,
                los: z,
                his: z,
                near: [z; 4],
                disp: z,
                cost: z,
            }
        }
    }

    /// Per lane: `off` plus the index of the lowest and of the highest set bit of `w`, where `w`
    /// is not zero; where it is, the first is above 2³¹ as `u32` and the second below 0 as `i32`
    /// (for `off` in 0 ..= 126), so that neither wins an unsigned minimum or a signed maximum.
    ///
    /// The lowest set bit `w & −w` is a power of two, so its `f32` conversion is exact and its
    /// exponent is the index (bit 31 converts to −2³¹, whose exponent is 31 as well). For the
    /// highest, `w & !(w >> 1)` keeps the top bit and has no two adjacent set bits, so it is below
    /// 4/3 of the top bit and its rounded conversion keeps the top bit's exponent; a negative `w`
    /// (bit 31 set) gives 31 directly. Zero converts to 0.0, exponent field 0: `off − 127`.
    ///
    /// # Safety
    /// AVX2.
    #[inline(always)]
    pub(super) unsafe fn bit_ends8(w: __m256i, off: i32) -> (__m256i, __m256i) {
        // SAFETY: AVX2 (the caller's contract); register operands only.
        unsafe {
            let bias = _mm256_set1_epi32(off - 127);
            // (a macro, not a closure: a closure would not inherit the target features, and its
            // intrinsics would become calls)
            macro_rules! field {
                ($v:expr) => {
                    _mm256_castps_si256(_mm256_cvtepi32_ps($v))
                };
            }
            let low = _mm256_and_si256(w, _mm256_sub_epi32(_mm256_setzero_si256(), w));
            let lo = _mm256_and_si256(_mm256_srli_epi32::<23>(field!(low)), _mm256_set1_epi32(0xFF));
            // (the top bit's conversion is non-negative unless bit 31 is set, replaced below)
            let top = _mm256_andnot_si256(_mm256_srli_epi32::<1>(w), w);
            let hi = _mm256_add_epi32(_mm256_srli_epi32::<23>(field!(top)), bias);
            let hi = _mm256_blendv_epi8(hi, _mm256_set1_epi32(31 + off), _mm256_srai_epi32::<31>(w));
            (_mm256_add_epi32(lo, bias), hi)
        }
    }

    /// Winner, uniqueness test and subpixel step of 8 pixels (lanes) from their best cost `mn`,
    /// lowest and highest lane `lo`, `hi` at or below the threshold (`any` is all ones without
    /// the test) and the costs `a2`, `a1`, `a0`, `b1` at hi − 2, hi − 1, hi, hi + 1: the
    /// fixed-point disparity (or `invalid`) and the cost (or `u32::MAX`) of each pixel.
    ///
    /// The winner is the largest disparity with the minimum cost (OpenCV keeps the first strict
    /// minimum scanning from the largest disparity down): hi when its cost is the minimum, else
    /// hi − 1 for every pixel the test accepts. The test accepts only when every lane at or below
    /// the threshold is within one of the winner: when the span hi − lo of those lanes is at most
    /// 1 (the winner is then hi or lo = hi − 1), or 2 with the winner hi − 1 (its cost the
    /// minimum, hi's not). Without the test the lanes are the minimum's and the winner is hi.
    ///
    /// # Safety
    /// AVX2.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn finish8(
        mn: __m256i,
        lo: __m256i,
        hi: __m256i,
        [a2, a1, a0, b1]: [__m256i; 4],
        any: __m256i,
        min_d: i32,
        nd: i32,
        invalid: i32,
    ) -> (__m256i, __m256i) {
        // SAFETY: AVX2 (the caller's contract); register operands only.
        unsafe {
            let one = _mm256_set1_epi32(1);
            let two = _mm256_set1_epi32(2);
            // All ones where hi is the winner.
            let top = _mm256_cmpeq_epi32(a0, mn);
            let k = _mm256_sub_epi32(_mm256_sub_epi32(hi, one), top);
            let span = _mm256_sub_epi32(hi, lo);
            let mid = _mm256_andnot_si256(top, _mm256_cmpeq_epi32(a1, mn));
            let accept = _mm256_or_si256(
                _mm256_or_si256(_mm256_cmpgt_epi32(two, span), any),
                _mm256_and_si256(_mm256_cmpeq_epi32(span, two), mid),
            );
            // The neighbours k − 1 and k + 1 (pads at the edges, where `edge` is taken).
            let p = _mm256_blendv_epi8(a2, a1, top);
            let n = _mm256_blendv_epi8(a0, b1, top);
            let pn = _mm256_sub_epi32(p, n);
            let d = _mm256_add_epi32(
                _mm256_sub_epi32(_mm256_add_epi32(p, n), _mm256_add_epi32(mn, mn)),
                _mm256_abs_epi32(pn),
            );
            // d = 0 only when p = n: the quotient is then 0. The quotient truncated toward zero,
            // in `f32`: |(p − n)·256| < 2²⁴ and 0 < d < 2¹⁷ are exact; for an accepted pixel
            // (p, n ≥ the minimum) |q| ≤ 128, so a non-integer quotient is at least 1/d > 2⁻¹⁷
            // from an integer while the division's rounding error is at most half an ulp of 128,
            // 2⁻¹⁸: truncating the rounded quotient gives the exact integer quotient.
            let num = _mm256_cvtepi32_ps(_mm256_slli_epi32::<8>(pn));
            let den = _mm256_cvtepi32_ps(_mm256_max_epi32(d, one));
            let q = _mm256_cvttps_epi32(_mm256_div_ps(num, den));
            let b256 = _mm256_slli_epi32::<8>(_mm256_add_epi32(_mm256_set1_epi32(min_d), k));
            let c15 = _mm256_set1_epi32(15);
            let inner = _mm256_srai_epi32::<4>(_mm256_add_epi32(_mm256_add_epi32(b256, q), c15));
            let edge = _mm256_srai_epi32::<4>(_mm256_add_epi32(b256, c15));
            let interior = _mm256_and_si256(
                _mm256_cmpgt_epi32(k, _mm256_setzero_si256()),
                _mm256_cmpgt_epi32(_mm256_set1_epi32(nd - 1), k),
            );
            let v = _mm256_blendv_epi8(edge, inner, interior);
            let v = _mm256_blendv_epi8(_mm256_set1_epi32(invalid), v, accept);
            let c = _mm256_blendv_epi8(_mm256_set1_epi32(-1), mn, accept);
            (v, c)
        }
    }

    /// The best cost of a pixel's biased window sums `sad` (the sum itself, not biased).
    ///
    /// # Safety
    /// AVX2.
    #[inline(always)]
    unsafe fn min_cost<const NV: usize>(sad: &[__m256i; NV]) -> u32 {
        // SAFETY: AVX2 (the caller's contract); register operands only.
        unsafe {
            let mut mv = sad[0];
            for s in &sad[1..] {
                mv = _mm256_min_epi16(mv, *s);
            }
            let mv = _mm_min_epi16(_mm256_castsi256_si128(mv), _mm256_extracti128_si256::<1>(mv));
            let mv = _mm_xor_si128(mv, _mm_set1_epi16(i16::MIN));
            (_mm_cvtsi128_si32(_mm_minpos_epu16(mv)) & 0xFFFF) as u32
        }
    }

    /// The mask of the disparities (natural order) whose window sum, biased at `sad`, is at most
    /// `t`, as `NV / 2` words of 32 disparities each, stored at `words[c][i]`; `t1b` is
    /// `min(t, 65534) + 1` biased (`^ 0x8000`, as `i16`). As every sum is at most 65534, s ≤ t
    /// exactly where s < min(t, 65534) + 1, which is where `t1b` is greater than the biased sum.
    ///
    /// # Safety
    /// AVX2; `NV` even, at most 8; `sad` points at `NV` readable vectors; `i < BATCH`.
    #[inline(always)]
    unsafe fn mask_at_most<const NV: usize>(
        sad: *const __m256i,
        t1b: i16,
        words: &mut [[u32; BATCH]; 4],
        i: usize,
    ) {
        // SAFETY: AVX2 (the caller's contract); loads of the caller's NV vectors, and stores at
        // word p / 2 < 4 and pixel i < BATCH.
        unsafe {
            let vt = _mm256_set1_epi16(t1b);
            let mut p = 0;
            while p < NV {
                // All ones where the sum is at most t; packing the pair (signed saturation keeps
                // 0 and −1) restores the natural disparity order.
                let a = _mm256_cmpgt_epi16(vt, _mm256_load_si256(sad.add(p)));
                let b = _mm256_cmpgt_epi16(vt, _mm256_load_si256(sad.add(p + 1)));
                let z = _mm256_packs_epi16(a, b);
                *words.get_unchecked_mut(p / 2).get_unchecked_mut(i) = _mm256_movemask_epi8(z) as u32;
                p += 2;
            }
        }
    }

    /// Winner search, uniqueness test and subpixel step of the `n` pixels (columns `xs`) whose
    /// window sums sit in slots `0..n` of `slots` (each `NV + 2` vectors: pad, sums, pad):
    /// writes the fixed-point disparity (and, with a non-empty `crow`, the best cost) of each
    /// accepted pixel, the invalid value (and `u32::MAX`) of the others.
    ///
    /// # Safety
    /// AVX2; `NV` even, at most 8; `slots` holds `n` slots with pads of 0x8000, a biased 0 (and,
    /// for the results to be right, `sc.mins[i]` the minimum of slot i); every
    /// `xs[i] < orow.len()` and, when `crow` is not empty, `< crow.len()`.
    // (`inline(never)` with `target_feature` rather than `inline(always)`: rustc emits no
    // `noinline` for a target-feature function, so LLVM inlines or calls it by its own costs,
    // which measured ≈ 3 % faster than forcing it inline)
    #[inline(never)]
    #[target_feature(enable = "avx2")]
    unsafe fn resolve<const NV: usize>(
        slots: *const __m256i,
        xs: &[usize],
        min_d: i32,
        uniq: u32,
        sc: &mut Scratch,
        orow: &mut [i16],
        crow: &mut [u32],
    ) {
        let nd = 16 * NV;
        let invalid = ((min_d - 1) * DISP_SCALE) as i16;
        // Passes over the batch (whose best costs [`row`] stored), each with a short dependency
        // chain per pixel, so that the out-of-order core overlaps many pixels: the thresholds 8
        // pixels at a time, the threshold mask a pixel at a time, the mask's ends 8 pixels at a
        // time in vector lanes, the costs near the top one a pixel at a time, the winner, test
        // and subpixel step 8 pixels at a time, the stores.
        // SAFETY: AVX2 (the caller's contract); slot i's NV vectors are at slots + i·(NV + 2) + 1;
        // xs.len() ≤ BATCH, a multiple of 8, so the groups of 8 read and write inside the
        // scratch arrays; hi is clamped to 0 ..= nd − 1 ≤ 127, so the lookups read SLOT_POS[hi ..
        // hi + 4] (131 entries) and slot offsets SLOT_POS[d + 2] ≤ 16 + nd < 32 + nd for d in
        // −2 ..= hi + 1; the outputs are indexed by the caller's checked columns.
        unsafe {
            // The uniqueness thresholds, 8 pixels at a time: m + m·uniq / 100; the product wraps
            // to 32 bits (as `u32` does), the quotient is the product's high part with
            // 0x51EB851F / 2³⁷ (exact for every 32-bit dividend), the sum is below 2³² as
            // m < 2¹⁶. Without the test (uniq = 0) the threshold is the minimum itself. Stored
            // as [`mask_at_most`] takes it: min(t, 65534) + 1, biased.
            let vu = _mm256_set1_epi32(uniq as i32);
            let magic = _mm256_set1_epi32(0x51EB851F);
            for g in (0..xs.len()).step_by(8) {
                let m = _mm256_loadu_si256(sc.mins.as_ptr().add(g) as *const __m256i);
                let prod = _mm256_mullo_epi32(m, vu);
                let qe = _mm256_srli_epi64::<37>(_mm256_mul_epu32(prod, magic));
                let qo = _mm256_srli_epi64::<37>(_mm256_mul_epu32(_mm256_srli_epi64::<32>(prod), magic));
                let q = _mm256_or_si256(qe, _mm256_slli_epi64::<32>(qo));
                let t = _mm256_min_epu32(_mm256_add_epi32(m, q), _mm256_set1_epi32(65534));
                let t1b =
                    _mm256_xor_si256(_mm256_add_epi32(t, _mm256_set1_epi32(1)), _mm256_set1_epi32(0x8000));
                _mm256_storeu_si256(sc.thresh.as_mut_ptr().add(g) as *mut __m256i, t1b);
            }
            for i in 0..xs.len() {
                // Lanes at or below the uniqueness threshold (without the test: the minimum's).
                let t1b = *sc.thresh.get_unchecked(i) as i16;
                mask_at_most::<NV>(slots.add(i * (NV + 2) + 1), t1b, &mut sc.words, i);
            }
            let any = _mm256_set1_epi32(-((uniq == 0) as i32));
            let ld = |a: &[i32; BATCH], g: usize| _mm256_loadu_si256(a.as_ptr().add(g) as *const __m256i);
            for g in (0..xs.len()).step_by(8) {
                // The lowest and highest disparity at or below the threshold, over the words
                // (an empty mask, which does not occur, would give lo = 128 and hi = 0, as
                // `u128::trailing_zeros` and `127 − leading_zeros(le | 1)`).
                let mut lo = _mm256_set1_epi32(128);
                let mut hi = _mm256_setzero_si256();
                for c in 0..NV / 2 {
                    let w = _mm256_loadu_si256(sc.words.get_unchecked(c).as_ptr().add(g) as *const __m256i);
                    let (l, h) = bit_ends8(w, 32 * c as i32);
                    lo = _mm256_min_epu32(lo, l);
                    hi = _mm256_max_epi32(hi, h);
                }
                // (hi ≤ nd − 1 already: no word bit at or above nd is ever set; the clamp bounds
                // the reads below whatever the words hold)
                let hi = _mm256_min_epi32(hi, _mm256_set1_epi32(nd as i32 - 1));
                _mm256_storeu_si256(sc.los.as_mut_ptr().add(g) as *mut __m256i, lo);
                _mm256_storeu_si256(sc.his.as_mut_ptr().add(g) as *mut __m256i, hi);
            }
            // The costs at hi − 2, hi − 1, hi, hi + 1 of every pixel, by scalar loads (faster
            // than gathers here; the disparities −2, −1 and nd fall on the slot's pads, which
            // hold 0x8000: 0 once unbiased).
            for i in 0..xs.len() {
                let su = slots.add(i * (NV + 2)) as *const u16;
                let sp = SLOT_POS.as_ptr().add(*sc.his.get_unchecked(i) as usize);
                for o in 0..4 {
                    *sc.near.get_unchecked_mut(o).get_unchecked_mut(i) =
                        (*su.add(*sp.add(o) as usize) ^ 0x8000) as i32;
                }
            }
            for g in (0..xs.len()).step_by(8) {
                let near = [ld(&sc.near[0], g), ld(&sc.near[1], g), ld(&sc.near[2], g), ld(&sc.near[3], g)];
                let (v, c) = finish8(
                    ld(&sc.mins, g),
                    ld(&sc.los, g),
                    ld(&sc.his, g),
                    near,
                    any,
                    min_d,
                    nd as i32,
                    invalid as i32,
                );
                _mm256_storeu_si256(sc.disp.as_mut_ptr().add(g) as *mut __m256i, v);
                _mm256_storeu_si256(sc.cost.as_mut_ptr().add(g) as *mut __m256i, c);
            }
            for (i, &x) in xs.iter().enumerate() {
                *orow.get_unchecked_mut(x) = *sc.disp.get_unchecked(i) as i16;
            }
            if !crow.is_empty() {
                for (i, &x) in xs.iter().enumerate() {
                    *crow.get_unchecked_mut(x) = *sc.cost.get_unchecked(i) as u32;
                }
            }
        }
    }

    /// One output row: every cost column updated to it, the window swept across it; the sums of
    /// the textured pixels (`textured[x − cx0]` is 1, else 0) go to `slots` for [`resolve`].
    ///
    /// # Safety
    /// AVX2; `NV` even; `update_col`'s contract for every column; `orow` (and a non-empty `crow`)
    /// of `ctx.w` values, holding their initial values; `slots` holds `BATCH` slots with pads of
    /// 0x8000; `textured` holds `cx1 − cx0` values.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn row<const NV: usize, const SUB: bool>(
        ctx: &BmCtx,
        rows: &Rows,
        cs: *mut u16,
        textured: *const u8,
        slots: *mut __m256i,
        sc: &mut Scratch,
        orow: &mut [i16],
        crow: &mut [u32],
    ) {
        let sw2 = ctx.sw2;
        let mut xs = [0usize; BATCH];
        // SAFETY: the caller's contract, which is `sweep`'s; resolve reads the n ≤ BATCH slots
        // and columns the sweep filled.
        unsafe {
            // (biased: see the module's notes)
            let mut sad = [_mm256_set1_epi16(i16::MIN); NV];
            // Window of the first output column: cost columns 0 ..= 2·sw2 (column 0 leaves first).
            for j in 0..=2 * sw2 {
                let v = update_col::<NV, SUB>(ctx, rows, cs, j);
                for (s, v) in sad.iter_mut().zip(v) {
                    *s = _mm256_add_epi16(*s, v);
                }
            }
            let mut x = ctx.cx0;
            loop {
                let n;
                (x, n) = sweep::<NV, SUB>(ctx, rows, cs, textured, slots, sc, &mut sad, x, &mut xs);
                if n < BATCH {
                    // (the row's end: x = cx1)
                    resolve::<NV>(slots, &xs[..n], ctx.min_d, ctx.uniqueness, sc, orow, crow);
                    break;
                }
                resolve::<NV>(slots, &xs, ctx.min_d, ctx.uniqueness, sc, orow, crow);
            }
        }
    }

    /// The window swept from output column `x` on (its sums `sad` are the window of column
    /// `x − 1`'s step, and are left at the last column swept) until `BATCH` textured pixels fill
    /// the slots or the row ends: returns the next column and the number of pixels in the slots
    /// (with their columns in `xs` and their best costs in `sc.mins`). The winner pass is called
    /// after this loop, not inside it: with the call inside, two of the sums and the `(1, −1)`
    /// constant were kept on the stack through the whole row (5 more vector loads and stores a
    /// pixel).
    ///
    /// # Safety
    /// AVX2; [`row`]'s contract; `ctx.cx0 <= x <= ctx.cx1`.
    // (LLVM inlines it into the band all the same, see `resolve`; `inline(always)` measured no
    // faster)
    #[inline(never)]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn sweep<const NV: usize, const SUB: bool>(
        ctx: &BmCtx,
        rows: &Rows,
        cs: *mut u16,
        textured: *const u8,
        slots: *mut __m256i,
        sc: &mut Scratch,
        sad_io: &mut [__m256i; NV],
        mut x: usize,
        xs: &mut [usize; BATCH],
    ) -> (usize, usize) {
        let sw2 = ctx.sw2;
        let nd = 16 * NV;
        let mut n = 0;
        let mut sad = *sad_io;
        // SAFETY: the caller's contract; the columns jn, jo of output column x are below
        // `ctx.lcol.len()` and x below w (checked by the caller); n < BATCH before each store.
        unsafe {
            while x < ctx.cx1 {
                let jn = x - ctx.cx0 + 2 * sw2 + 1;
                let jo = jn - 2 * sw2 - 1;
                // `update_col` of column jn fused with the window step, one pair of vectors at a
                // time (fewer live registers: nothing spills).
                let step = ColStep::new::<NV, SUB>(ctx, rows, cs, jn);
                let co = cs.add(jo * nd);
                let slot = slots.add(n * (NV + 2) + 1);
                let mut p = 0;
                while p < NV {
                    let (v0, v1) = step.pair::<SUB>(p);
                    let o0 = _mm256_loadu_si256(co.add(16 * p) as *const __m256i);
                    let o1 = _mm256_loadu_si256(co.add(16 * p + 16) as *const __m256i);
                    let s0 = _mm256_sub_epi16(_mm256_add_epi16(*sad.get_unchecked(p), v0), o0);
                    let s1 = _mm256_sub_epi16(_mm256_add_epi16(*sad.get_unchecked(p + 1), v1), o1);
                    *sad.get_unchecked_mut(p) = s0;
                    *sad.get_unchecked_mut(p + 1) = s1;
                    // Every pixel is written to the next slot, which only a textured one keeps: no
                    // branch on the texture.
                    _mm256_store_si256(slot.add(p), s0);
                    _mm256_store_si256(slot.add(p + 1), s1);
                    p += 2;
                }
                *sc.mins.get_unchecked_mut(n) = min_cost::<NV>(&sad) as i32;
                *xs.get_unchecked_mut(n) = x;
                n += *textured.add(x - ctx.cx0) as usize;
                x += 1;
                if n == BATCH {
                    break;
                }
            }
        }
        *sad_io = sad;
        (x, n)
    }

    /// One band of rows `[y0, y1)` (see `bm_band`) with `nd = 16·NV`, `NV` even.
    ///
    /// # Safety
    /// AVX2; every sum below 65536.
    #[inline(always)]
    unsafe fn band<const NV: usize>(ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
        let (w, nd, sw2) = (ctx.w, ctx.nd, ctx.sw2);
        assert!(nd == 16 * NV && NV.is_multiple_of(2), "disparity count");
        assert!(y0 >= sw2 && y1 + sw2 <= ctx.h && y0 <= y1, "band {y0}..{y1} outside the image");
        assert_eq!(ctx.lcol.len(), ctx.rstart.len());
        let (mut out, mut costs) = super::band_outputs(ctx, y0, y1);
        let r0 = super::out_row0(ctx, y0);
        let ncols = ctx.lcol.len();
        let mut colsum = vec![0u16; ncols * nd];
        let mut tex = super::TextureRows::new(ctx);
        for (&lc, &rs) in ctx.lcol.iter().zip(&ctx.rstart) {
            assert!(lc < w && rs + nd <= w, "cost column outside the row");
        }
        assert!(ctx.cx0 <= ctx.cx1 && ctx.cx1 + 2 * sw2 < ncols + ctx.cx0, "window outside the cost columns");
        assert!(ctx.cx1 <= w, "output columns outside the row");
        // Prefiltered values are at most 2·cap ≤ 126 (`absdiff` relies on it); tex_tab[0] is cap.
        assert!(ctx.tex_tab[0] <= 63, "prefilter cap above 63");
        assert!(ctx.left.len() >= ctx.h * w && ctx.right_rev.len() >= ctx.h * w, "image size");
        // Every window sum is at most 2·cap·block², an even number: below 65536 means at most
        // 65534, as `mask_at_most` needs.
        let bs = 2 * sw2 + 1;
        assert!(2 * ctx.tex_tab[0] as usize * bs * bs < 65536, "window sums above 65534");
        // Biased zeros (the pads are read as 0 once unbiased).
        // SAFETY: AVX2 (the caller's contract); register operands only.
        let mut slots = vec![unsafe { _mm256_set1_epi16(i16::MIN) }; BATCH * (NV + 2)];
        let slots = slots.as_mut_ptr();
        let mut sc = Scratch::new();
        let cs = colsum.as_mut_ptr();
        let rows_at = |ynew: usize, yold: usize| Rows {
            ln: ctx.left[ynew * w..].as_ptr(),
            lo: ctx.left[yold * w..].as_ptr(),
            rn: ctx.right_rev[ynew * w..].as_ptr(),
            ro: ctx.right_rev[yold * w..].as_ptr(),
        };
        // Initial vertical sums over rows y0 - sw2 ..= y0 + sw2 - 1; the first row adds the last one.
        for yy in (y0 - sw2)..(y0 + sw2) {
            let rows = rows_at(yy, yy);
            for j in 0..ncols {
                // SAFETY: AVX2 (the caller's contract); row yy < h holds w bytes, j < ncols, and
                // every cost column's left column and right run lie inside the row (checked above).
                unsafe { update_col::<NV, false>(ctx, &rows, cs, j) };
            }
            tex.add_row(ctx, yy, None);
        }
        for y in y0..y1 {
            let ynew = y + sw2;
            let yold = if y > y0 { y - sw2 - 1 } else { ynew };
            let rows = rows_at(ynew, yold);
            let orow = &mut out[(y - r0) * w..(y - r0 + 1) * w];
            let crow = if ctx.want_cost { &mut costs[(y - r0) * w..(y - r0 + 1) * w] } else { &mut [][..] };
            tex.add_row(ctx, ynew, (y > y0).then_some(yold));
            let textured = tex.textured(ctx).as_ptr();
            // SAFETY: AVX2 (the caller's contract); rows ynew, yold < h hold w bytes each, every
            // cost column's left column and right run lie inside the row, `colsum` holds
            // ncols·nd sums, the last window column cx1 − 1 − cx0 + 2·sw2 + 1 is below ncols,
            // cx1 <= w, `orow`, `crow` hold w values (all checked above), `textured` holds
            // cx1 − cx0 values, and `slots` holds BATCH slots whose pads (0x8000) are never written.
            unsafe {
                if y > y0 {
                    row::<NV, true>(ctx, &rows, cs, textured, slots, &mut sc, orow, crow);
                } else {
                    row::<NV, false>(ctx, &rows, cs, textured, slots, &mut sc, orow, crow);
                }
            }
        }
        (out, costs)
    }

    /// One band with `u16` sums and 32, 64, 96 or 128 disparities in registers.
    ///
    /// # Safety
    /// The CPU must support AVX2; `ctx.nd` must be 32, 64, 96 or 128 and every sum below 65536.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn bm_band_u16_avx2_regs(ctx: &BmCtx, y0: usize, y1: usize) -> (Vec<i16>, Vec<u32>) {
        // SAFETY: AVX2 is enabled here; `nd` selects the matching instantiation and the caller
        // guarantees the sums' bound.
        unsafe {
            match ctx.nd {
                32 => band::<2>(ctx, y0, y1),
                64 => band::<4>(ctx, y0, y1),
                96 => band::<6>(ctx, y0, y1),
                128 => band::<8>(ctx, y0, y1),
                nd => panic!("{nd} disparities: not 32, 64, 96 or 128"),
            }
        }
    }
}

/// Adds the absolute differences of row `ynew` to the vertical sums and subtracts row `yold`'s.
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

    /// The columns `[c0, c1)` of a `width` × `height` left image on which the disparities
    /// depend: pixels of the left image outside them may hold anything without changing a bit
    /// of [`StereoBm::compute`]'s output (the right image is read across its whole width).
    /// Without the left–right check these are the valid ROI's windows and the prefilter's
    /// neighbours; with it, every column.
    pub fn left_columns_read(&self, width: usize, height: usize) -> (usize, usize) {
        let p = &self.params;
        let roi = valid_disparity_roi(width, height, p.min_disparity, p.num_disparities, p.block_size);
        match roi {
            Some((rx0, rx1, _, _)) if p.disp12_max_diff < 0 => {
                // The cost columns of the ROI's windows (`compute_prefiltered_at`): image columns
                // rx0 − sw2 − 1 ..< rx1 + sw2; the prefilter reads one more on each side.
                let sw2 = (p.block_size / 2) as usize;
                (rx0.saturating_sub(sw2 + 2), (rx1 + sw2 + 1).min(width))
            }
            _ => (0, width),
        }
    }

    /// Disparity of a rectified pair (grey or RGB; RGB is converted with OpenCV's weights).
    pub fn compute(&self, left: &Image<u8>, right: &Image<u8>) -> Result<Disparity> {
        self.compute_at(simd::level(), left, right)
    }

    /// As [`Self::compute`] with the kernels of `level` (the widest the CPU supports up to it):
    /// [`Level::Portable`] runs no vector code. Every level gives the same bits.
    pub fn compute_at(&self, level: Level, left: &Image<u8>, right: &Image<u8>) -> Result<Disparity> {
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
        let run = |b: &mut BmBuffers| {
            prefilter_xsobel_into(level, &lg, p.pre_filter_cap, &mut b.left);
            prefilter_xsobel_into(level, &rg, p.pre_filter_cap, &mut b.right);
            self.compute_prefiltered_at(level, &b.left, &b.right, &mut b.right_rev)
        };
        // the thread's buffers, or fresh ones when they are in use (not expected: nothing here
        // calls back into the matcher)
        Ok(BUFFERS.with(|b| match b.try_borrow_mut() {
            Ok(mut b) => run(&mut b),
            Err(_) => run(&mut BmBuffers::default()),
        }))
    }

    /// Matching on already prefiltered images (sizes checked by the caller) at `level`, with the
    /// reversed right image in `right_rev` (its old contents do not matter).
    fn compute_prefiltered_at(
        &self,
        level: Level,
        lp: &Image<u8>,
        rp: &Image<u8>,
        right_rev: &mut Vec<u8>,
    ) -> Disparity {
        let p = &self.params;
        let (w, h) = lp.size();
        let nd = p.num_disparities as usize;
        let min_d = p.min_disparity;
        let invalid = ((min_d - 1) * DISP_SCALE) as i16;
        // (all invalid; its pixels are filled in below, or by the matcher's own image)
        let blank = || Disparity { width: w, height: h, data: vec![invalid; w * h], min_disparity: min_d };
        let lofs = (nd as i32 - 1 + min_d).max(0);
        let rofs = -(nd as i32 - 1 + min_d).min(0);
        let width1 = w as i32 - rofs - nd as i32 + 1;
        if lofs >= w as i32 || rofs >= w as i32 || width1 < 1 {
            return blank();
        }
        let Some((rx0, rx1, ry0, ry1)) = valid_disparity_roi(w, h, min_d, p.num_disparities, p.block_size)
        else {
            return blank();
        };
        let sw2 = (p.block_size / 2) as usize;
        // Without the left–right check a pixel's disparity depends only on its own window, and
        // the columns outside the valid ROI are made invalid below: match only the ROI's columns.
        // (With the check, the disparities outside it take part in the check of those inside.)
        let (cx0, cx1) = if p.disp12_max_diff < 0 {
            let x0 = rx0.max(lofs as usize);
            (x0, rx1.min((lofs + width1) as usize).min(w).max(x0))
        } else {
            (lofs as usize, ((lofs + width1) as usize).min(w))
        };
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
        // Each row reversed in one pass (no copy first).
        right_rev.resize(w * h, 0);
        for (r, s) in right_rev.chunks_exact_mut(w).zip(rp.data()[..w * h].chunks_exact(w)) {
            for (d, &v) in r.iter_mut().zip(s.iter().rev()) {
                *d = v;
            }
        }
        let rows = ry1 - ry0;
        let nb = p.threads.clamp(1, rows);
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
            right_rev,
            cx0,
            cx1,
            lcol,
            rstart,
            tex_tab,
            texture_threshold: p.texture_threshold as u32,
            uniqueness: p.uniqueness_ratio as u32,
            want_cost: p.disp12_max_diff >= 0,
            whole_image: nb == 1,
        };
        let _ = ctx.h;
        let use_u16 = 2 * p.pre_filter_cap as u64 * (p.block_size as u64).pow(2) < 65536;
        let bands: Vec<(usize, usize)> =
            (0..nb).map(|b| (ry0 + rows * b / nb, ry0 + rows * (b + 1) / nb)).collect();
        let run = |&(a, b): &(usize, usize)| {
            let (mut d, c) = if use_u16 {
                bm_band_u16_at(level, &ctx, a, b)
            } else {
                bm_band_at::<u32>(level, &ctx, a, b)
            };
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
        let mut disp;
        if nb == 1 {
            // the one band's outputs are the whole image (its other rows invalid)
            disp = Disparity { width: w, height: h, data: run(&bands[0]), min_disparity: min_d };
        } else {
            disp = blank();
            let results: Vec<Vec<i16>> = bands.par_iter().map(run).collect();
            for ((a, b), d) in bands.iter().zip(results) {
                disp.data[a * w..b * w].copy_from_slice(&d);
            }
        }
        if p.speckle_window_size > 0 && p.speckle_range >= 0 {
            // Everything outside the valid ROI is invalid (above): only the ROI is scanned.
            let roi = (rx0, rx1, ry0, ry1);
            let size = p.speckle_window_size as usize;
            filter_speckles_within(&mut disp.data, w, h, roi, invalid, size, p.speckle_range);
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

    /// A pair of unrelated noise images: every cost is large (sums near the `u16` limit).
    fn unrelated_pair(w: usize, h: usize) -> (Image<u8>, Image<u8>) {
        let (l, _) = textured_pair(w, h, 101);
        let (r, _) = textured_pair(w, h, 202);
        (l, r)
    }

    /// (min_d, nd, block, texture, uniqueness, disp12, speckle window, speckle range, cap).
    type Case = (i32, i32, i32, i32, i32, i32, i32, i32, i32);

    fn params(c: Case, threads: usize) -> StereoBmParams {
        let (min_d, nd, bs, tex, uniq, d12, sws, sr, cap) = c;
        StereoBmParams {
            min_disparity: min_d,
            num_disparities: nd,
            block_size: bs,
            pre_filter_cap: cap,
            texture_threshold: tex,
            uniqueness_ratio: uniq,
            speckle_window_size: sws,
            speckle_range: sr,
            disp12_max_diff: d12,
            threads,
        }
    }

    /// Cases on the textured pair: u16 sums at every width (nd multiple of 16 and of 32), the
    /// `u32` sums (2·63·23² ≥ 65536), and the post-filters (left–right check, speckles).
    const TEXTURED: [Case; 11] = [
        (0, 64, 15, 10, 15, -1, 0, 0, 31),
        (0, 16, 5, 0, 0, -1, 0, 0, 31),
        (-5, 32, 9, 100, 15, 1, 0, 0, 31),
        (7, 48, 21, 10, 5, 0, 0, 0, 31),
        (-40, 32, 7, 30, 50, 2, 0, 0, 31),
        (0, 16, 11, 0, 100, -1, 0, 0, 31),
        (3, 96, 13, 5, 10, -1, 0, 0, 31),
        (-20, 64, 5, 0, 25, 0, 0, 0, 31),
        (0, 32, 23, 10, 15, 1, 0, 0, 63),
        (0, 64, 9, 10, 15, 1, 40, 16, 31),
        (-8, 32, 7, 0, 0, -1, 100, 32, 40),
    ];

    /// Cases on the unrelated pair, with sums close to 65535 (2·31·31² = 59582). The last one's
    /// uniqueness thresholds exceed 65535 (the kernels clamp them); it rejects nearly every pixel,
    /// so it is exempt from the valid-pixel count.
    const UNRELATED: [Case; 4] = [
        (0, 32, 31, 0, 0, -1, 0, 0, 31),
        (0, 64, 31, 0, 0, 0, 0, 0, 31),
        (-4, 16, 29, 0, 0, 1, 50, 16, 31),
        (0, 32, 31, 0, 30, -1, 0, 0, 31),
    ];

    /// Whether a case must leave many valid pixels (all but the high-uniqueness unrelated one).
    fn expect_valid(case: &Case) -> bool {
        *case != UNRELATED[3]
    }

    #[test]
    fn every_level_equals_the_portable_code() {
        let textured = textured_pair(173, 61, 7);
        let unrelated = unrelated_pair(117, 47);
        let all = TEXTURED.iter().map(|c| (c, &textured)).chain(UNRELATED.iter().map(|c| (c, &unrelated)));
        for (&case, (l, r)) in all {
            for threads in [1, 3] {
                let bm = StereoBm::new(params(case, threads));
                let a = bm.compute_at(Level::Portable, l, r).expect("portable");
                if expect_valid(&case) {
                    assert!(
                        a.valid_count() > 50,
                        "case {case:?}: too few valid pixels ({})",
                        a.valid_count()
                    );
                }
                for lv in simd::levels() {
                    let b = bm.compute_at(lv, l, r).expect("level");
                    assert_eq!(a, b, "level {lv}: case {case:?}, {threads} threads");
                }
                assert_eq!(bm.compute(l, r).expect("default level"), a, "case {case:?}");
            }
        }
    }

    /// Random noise images blurred a little, the right one the left shifted by `shift` plus noise,
    /// with flat (textureless) patches so the texture test both passes and fails.
    fn random_pair(w: usize, h: usize, shift: usize, seed: u64) -> (Image<u8>, Image<u8>) {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        let base: Vec<u8> = (0..w * h).map(|_| (next() % 256) as u8).collect();
        let mut l = Image::<u8>::filled(w, h, 1, 0);
        let mut r = Image::<u8>::filled(w, h, 1, 0);
        for y in 0..h {
            for x in 0..w {
                let flat = (x / 23 + y / 17) % 5 == 0;
                let v = |xx: usize| {
                    let xx = xx.min(w - 1);
                    if flat {
                        120
                    } else {
                        (base[y * w + xx] as u32 + base[y * w + (xx + 1).min(w - 1)] as u32) / 2
                    }
                };
                l.row_mut(y)[x] = v(x) as u8;
                r.row_mut(y)[x] = (v(x + shift) as i32 + (next() % 7) as i32 - 3).clamp(0, 255) as u8;
            }
        }
        (l, r)
    }

    /// The register kernel (32, 64, 96, 128 disparities) and the memory kernels (other counts)
    /// equal the portable code on random images: odd widths, several block sizes, disparity
    /// offsets, uniqueness ratios (0, small, large), texture thresholds (off, default, high, one
    /// that rejects whole regions) and the left–right check (costs).
    #[test]
    fn avx2_kernels_equal_the_portable_code_on_random_images() {
        // (min_d, nd, block, texture, uniqueness, disp12)
        let cases: [(i32, i32, i32, i32, i32, i32); 14] = [
            (0, 128, 17, 10, 15, -1),
            (0, 128, 17, 10, 15, 1),
            (-3, 128, 5, 0, 0, -1),
            (5, 128, 21, 300, 40, 0),
            (0, 96, 9, 10, 15, -1),
            (-20, 96, 13, 0, 5, 2),
            (0, 64, 15, 10, 15, -1),
            (2, 64, 7, 500, 15, 1),
            (0, 32, 5, 10, 100, -1),
            (-8, 32, 11, 0, 0, 0),
            (0, 48, 9, 10, 15, -1),
            (0, 112, 17, 10, 15, -1),
            (0, 160, 17, 10, 15, 1),
            (-4, 144, 7, 0, 25, -1),
        ];
        for (i, &(min_d, nd, bs, tex, uniq, d12)) in cases.iter().enumerate() {
            let w = 181 + 2 * (nd as usize) + 2 * i + 1;
            let h = 29 + bs as usize + i;
            let (l, r) = random_pair(w, h, 3 + 7 * i, 40 + i as u64);
            for threads in [1, 2] {
                let p = StereoBmParams {
                    min_disparity: min_d,
                    num_disparities: nd,
                    block_size: bs,
                    texture_threshold: tex,
                    uniqueness_ratio: uniq,
                    disp12_max_diff: d12,
                    threads,
                    ..StereoBmParams::default()
                };
                let bm = StereoBm::new(p);
                let a = bm.compute_at(Level::Portable, &l, &r).expect("portable");
                let n = w * h;
                assert!(
                    a.valid_count() > n / 100,
                    "case {i}: too few valid pixels ({} of {n})",
                    a.valid_count()
                );
                for lv in simd::levels() {
                    let b = bm.compute_at(lv, &l, &r).expect("level");
                    assert_eq!(a, b, "level {lv}: case {i} {:?}, {threads} threads", cases[i]);
                }
            }
        }
    }

    /// The prefilter equals its formula evaluated directly in `i32` (rows reflected at the top and
    /// bottom, border columns and — for odd heights — the last row at `cap`), on random images of
    /// even and odd sizes with the smallest, default and largest caps.
    /// The texture test taken a row at a time ahead of the register kernel (`TextureRows`)
    /// gives the bits of the portable code's per-pixel test (and of the direct reference): block
    /// sizes 5..=31, every register disparity count, disparity offsets that clamp the cost
    /// columns at the left edge and ranges reaching the right edge, with and without the
    /// left–right check, thresholds off, 1 (flat patches fail), in between, exactly a block's
    /// sum (the test is `>=`), and above every sum (nothing passes).
    #[test]
    fn texture_rows_equal_the_per_pixel_test() {
        let mut case = 0usize;
        for bs in (5..=31).step_by(2) {
            for (k, nd) in [32usize, 64, 96, 128].into_iter().enumerate() {
                case += 1;
                let min_d = [0, 2 - nd as i32, 3, -5][(k + bs as usize / 2) % 4];
                let cap = [31, 15, 63, 31][(k + case) % 4];
                let w = 2 * nd + 37 + case % 7;
                let h = bs as usize + 9 + case % 3;
                let (l, r) = random_pair(w, h, 2 + case % 11, 900 + case as u64);
                // A block's texture sum, centred mid-image, as the test computes it.
                let lp = prefilter_xsobel(&l, cap);
                let half = bs as usize / 2;
                let (cx, cy) = (w / 2 + case % 5, h / 2);
                let mut exact = 0i32;
                for y in cy - half..=cy + half {
                    for x in cx - half..=cx + half {
                        exact += (lp.row(y)[x] as i32 - cap).abs();
                    }
                }
                for tex in [0, 1, exact / 3 + 1, exact, exact + 1, 255 * 255 * 31 + 1] {
                    let p = StereoBmParams {
                        min_disparity: min_d,
                        num_disparities: nd as i32,
                        block_size: bs,
                        pre_filter_cap: cap,
                        texture_threshold: tex,
                        uniqueness_ratio: [0, 15][case % 2],
                        disp12_max_diff: [-1, 1][(case / 2) % 2],
                        speckle_window_size: 0,
                        threads: 1 + case % 2,
                        ..StereoBmParams::default()
                    };
                    let bm = StereoBm::new(p);
                    let a = bm.compute_at(Level::Portable, &l, &r).expect("portable");
                    for lv in simd::levels() {
                        let b = bm.compute_at(lv, &l, &r).expect("level");
                        assert_eq!(a, b, "level {lv}: bs {bs} nd {nd} min_d {min_d} cap {cap} tex {tex}");
                    }
                    if tex == exact || tex == exact + 1 {
                        assert_eq!(a, reference_bm(&p, &l, &r), "reference: bs {bs} nd {nd} tex {tex}");
                    }
                }
            }
        }
    }

    #[test]
    fn prefilter_equals_the_direct_formula() {
        for (w, h, seed) in [(37usize, 20usize, 1u64), (64, 33, 2), (5, 3, 3)] {
            let (img, _) = random_pair(w, h, 0, seed);
            let d = img.data();
            let px = |x: usize, y: usize| d[y * w + x] as i32;
            for cap in [1, 31, 63] {
                let got = prefilter_xsobel(&img, cap);
                for y in 0..h {
                    for x in 0..w {
                        let want = if x == 0 || x == w - 1 || (h % 2 == 1 && y == h - 1) {
                            cap
                        } else {
                            let ym = if y == 0 { 1 } else { y - 1 };
                            let yp = if y + 1 < h { y + 1 } else { y - 1 };
                            let g = |yy: usize| px(x + 1, yy) - px(x - 1, yy);
                            (g(ym) + 2 * g(y) + g(yp)).clamp(-cap, cap) + cap
                        };
                        assert_eq!(got.row(y)[x] as i32, want, "{w}x{h} cap {cap} at ({x}, {y})");
                    }
                }
            }
        }
    }

    /// The thread's reused buffers (prefiltered pair, reversed right image) change nothing:
    /// matches of pairs of other sizes and contents in between, and a match on a fresh thread,
    /// give a pair's first bits, at every level; the prefilter into a used image gives its bits.
    #[test]
    fn reused_buffers_give_the_bits_of_fresh_ones() {
        let bm = StereoBm::new(StereoBmParams { num_disparities: 32, block_size: 9, ..Default::default() });
        let (a, b) = (textured_pair(97, 41, 7), textured_pair(64, 30, 8));
        for level in simd::levels() {
            let first = bm.compute_at(level, &a.0, &a.1).unwrap().data;
            let other = bm.compute_at(level, &b.0, &b.1).unwrap().data;
            assert_eq!(bm.compute_at(level, &a.0, &a.1).unwrap().data, first, "{level}");
            assert_eq!(bm.compute_at(level, &b.0, &b.1).unwrap().data, other, "{level}");
            let (bm2, a2) = (bm.clone(), a.clone());
            let fresh = std::thread::spawn(move || bm2.compute_at(level, &a2.0, &a2.1).unwrap().data);
            assert_eq!(fresh.join().unwrap(), first, "{level}");
        }
        for level in simd::levels() {
            let mut used = Image::filled(97, 41, 1, 200u8);
            for (img, cap) in [(&a.0, 31), (&a.1, 63), (&b.1, 63), (&b.0, 1), (&a.1, 1)] {
                prefilter_xsobel_into(level, img, cap, &mut used);
                assert_eq!(used, prefilter_xsobel(img, cap), "{level}");
            }
        }
    }

    /// The storage order of the register kernel's sums is a permutation of 0..128 that maps every
    /// block of 32 onto itself.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn register_kernel_storage_order_is_a_blockwise_permutation() {
        let mut seen = [false; 128];
        for d in 0..128 {
            let p = simd_avx2_regs::pos(d);
            assert_eq!(p / 32, d / 32, "disparity {d}");
            assert!(!seen[p], "position {p} twice");
            seen[p] = true;
        }
        assert_eq!(simd_avx2_regs::pos(9), 17);
        assert_eq!(simd_avx2_regs::pos(17), 9);
    }

    /// The register kernel's vector bit scan gives, for every word, `trailing_zeros` and
    /// `31 − leading_zeros` plus the offset (the `f32` exponent tricks: powers of two, words
    /// whose plain conversion would round up to the next power of two, bit 31 set), and values
    /// that lose every minimum and maximum for zero.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn register_kernel_bit_scans_equal_the_scalar_ones() {
        use std::arch::x86_64::*;
        if !Level::Avx2.supported() {
            return;
        }
        let mut words = vec![0u32, 1, 2, 3, u32::MAX, 1 << 31, (1 << 31) | 1, 0x7FFF_FFFF, 0x00FF_FFFF];
        words.extend([0x01FF_FFFF, 0x0100_0001, 0x0180_0000, 0xFFFF_FF80, 0x00FF_FFFF << 7, 0x1FFF_FFFF]);
        for b in 0..32 {
            words.push(1 << b);
            words.push(((1u64 << (b + 1)) - 1) as u32);
            words.push(u32::MAX << b);
            words.push((1u32 << b) | 1);
            words.push(((1u64 << (b + 1)) - 1) as u32 & !1);
        }
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        for i in 0..4000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            // dense, sparse and short runs of bits
            let w = match i % 3 {
                0 => x as u32,
                1 => (x as u32) & ((x >> 32) as u32) & ((x >> 16) as u32),
                _ => (((1u64 << (x % 7 + 1)) - 1) << ((x >> 8) % 26)) as u32,
            };
            words.push(w);
        }
        while words.len() % 8 != 0 {
            words.push(0);
        }
        for off in [0i32, 32, 96] {
            for chunk in words.chunks_exact(8) {
                let (mut lo, mut hi) = ([0i32; 8], [0i32; 8]);
                // SAFETY: AVX2 checked above; the loads and stores are of 8-lane arrays.
                unsafe {
                    let w = _mm256_loadu_si256(chunk.as_ptr() as *const __m256i);
                    let (l, h) = simd_avx2_regs::bit_ends8(w, off);
                    _mm256_storeu_si256(lo.as_mut_ptr() as *mut __m256i, l);
                    _mm256_storeu_si256(hi.as_mut_ptr() as *mut __m256i, h);
                }
                for (k, &w) in chunk.iter().enumerate() {
                    if w == 0 {
                        assert!(
                            lo[k] as u32 > 1 << 31 && hi[k] < 0,
                            "zero word at {off}: {} {}",
                            lo[k],
                            hi[k]
                        );
                    } else {
                        let want = (w.trailing_zeros() as i32 + off, 31 - w.leading_zeros() as i32 + off);
                        assert_eq!((lo[k], hi[k]), want, "word {w:#010x} at {off}");
                    }
                }
            }
        }
    }

    /// A pair with exactly periodic rows (period `period`, random values per period and row; the
    /// right image the left one shifted by `shift`, no noise), so that costs tie exactly between
    /// disparities a period apart, and flat bands where every disparity ties.
    fn periodic_pair(w: usize, h: usize, period: usize, shift: usize, seed: u64) -> (Image<u8>, Image<u8>) {
        let (noise, _) = random_pair(period.max(1), h, 0, seed);
        let mut l = Image::<u8>::filled(w, h, 1, 0);
        let mut r = Image::<u8>::filled(w, h, 1, 0);
        for y in 0..h {
            let flat = (y / 9) % 4 == 3;
            let v = |x: usize| if flat { 77 } else { noise.row(y)[x % period] };
            for x in 0..w {
                l.row_mut(y)[x] = v(x);
                r.row_mut(y)[x] = v(x + shift);
            }
        }
        (l, r)
    }

    /// The register kernel (32, 64, 96, 128 disparities) against the portable code on random,
    /// structured (banded shifts), exactly periodic (ties a period apart, flat rows where all
    /// disparities tie) and real (the slanted scene) pairs, across block sizes 5 … 21, uniqueness
    /// ratios 0 and above, texture thresholds 0, 10 and high, with and without the speckle filter
    /// and the left–right check, minimum disparities 0 and ≠ 0, 1 and 2 threads; on the small
    /// pairs also against `reference_bm`. A change of the tie-break (largest disparity among equal
    /// costs) or of the subpixel rounding makes it fail.
    #[test]
    fn register_kernel_equals_the_portable_code_across_parameters() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/scenes");
        let scene = (
            crate::image::read_png_u8(format!("{dir}/slanted_left.png")).expect("scene"),
            crate::image::read_png_u8(format!("{dir}/slanted_right.png")).expect("scene"),
        );
        let (mut checked, mut ties) = (0usize, 0usize);
        for (ci, &nd) in [32i32, 64, 96, 128].iter().enumerate() {
            for (bi, &bs) in [5i32, 9, 15, 17, 21].iter().enumerate() {
                let w = nd as usize + bs as usize + 41 + 7 * bi;
                let h = bs as usize + 14;
                let seed = (ci * 16 + bi) as u64;
                let pairs = [
                    random_pair(w, h, (7 * ci + 3 * bi) % nd as usize, 300 + seed),
                    textured_pair(w, h, 400 + seed),
                    periodic_pair(w, h, [6, 8, 11, 16][ci], 5 + bi, 500 + seed),
                ];
                for (pi, (l, r)) in pairs.iter().enumerate() {
                    for k in 0..4 {
                        let j = ci + bi + pi + k;
                        let p = StereoBmParams {
                            min_disparity: [0, 0, -3, 4][j % 4],
                            num_disparities: nd,
                            block_size: bs,
                            texture_threshold: [0, 10, 0, 600][(j / 2) % 4],
                            uniqueness_ratio: [0, 15, 0, 5, 40][j % 5],
                            speckle_window_size: [0, 0, 30][j % 3],
                            speckle_range: 16,
                            disp12_max_diff: [-1, -1, 1, 0][(j / 3) % 4],
                            threads: 1 + k % 2,
                            ..StereoBmParams::default()
                        };
                        let bm = StereoBm::new(p);
                        let a = bm.compute_at(Level::Portable, l, r).expect("portable");
                        for lv in simd::levels() {
                            let b = bm.compute_at(lv, l, r).expect("level");
                            assert_eq!(a, b, "level {lv}: pair {pi}, {w}x{h}, {p:?}");
                        }
                        if k == 0 && (nd <= 64 || bs <= 9) {
                            assert_eq!(a, reference_bm(&p, l, r), "reference: pair {pi}, {p:?}");
                        }
                        checked += a.valid_count();
                        if pi == 2 && p.uniqueness_ratio == 0 {
                            ties += a.valid_count();
                        }
                    }
                }
            }
            // the real scene, cropped to keep the test short
            let p = StereoBmParams {
                num_disparities: nd,
                block_size: [9, 15, 17, 21][ci],
                uniqueness_ratio: [15, 0, 10, 15][ci],
                speckle_window_size: [0, 40, 0, 100][ci],
                speckle_range: 16,
                disp12_max_diff: [-1, -1, 1, -1][ci],
                ..StereoBmParams::default()
            };
            let bm = StereoBm::new(p);
            let a = bm.compute_at(Level::Portable, &scene.0, &scene.1).expect("portable");
            assert!(a.valid_count() > 1000, "scene: {} valid", a.valid_count());
            for lv in simd::levels() {
                assert_eq!(
                    a,
                    bm.compute_at(lv, &scene.0, &scene.1).expect("level"),
                    "scene, level {lv}: {p:?}"
                );
            }
            checked += a.valid_count();
        }
        assert!(checked > 100_000 && ties > 2000, "{checked} valid, {ties} on periodic pairs");
    }

    /// [`StereoBm::left_columns_read`] bounds what the match reads: left images scrambled
    /// outside those columns give the same disparities at every level (with and without the
    /// speckle filter, negative and positive minimum disparities, 1 and 2 threads), and with the
    /// left–right check every column counts.
    #[test]
    fn left_pixels_outside_the_columns_read_change_nothing() {
        let mut checked = 0;
        for (i, &(min_d, nd, bs, d12, speckle)) in [
            (0, 128, 17, -1, 100),
            (0, 64, 15, -1, 0),
            (-5, 32, 9, -1, 30),
            (3, 48, 7, -1, 0),
            (0, 64, 9, 1, 0),
        ]
        .iter()
        .enumerate()
        {
            let w = 120 + nd as usize + 13 * i;
            let h = 30 + bs as usize;
            let (l, r) = random_pair(w, h, 4 + 3 * i, 500 + i as u64);
            let p = StereoBmParams {
                min_disparity: min_d,
                num_disparities: nd,
                block_size: bs,
                disp12_max_diff: d12,
                speckle_window_size: speckle,
                speckle_range: 16,
                threads: 1 + i % 2,
                ..StereoBmParams::default()
            };
            let bm = StereoBm::new(p);
            let (c0, c1) = bm.left_columns_read(w, h);
            if d12 >= 0 {
                assert_eq!((c0, c1), (0, w), "{p:?}");
            } else {
                assert!(c0 > 0 && c1 == w, "{p:?}: columns {c0}..{c1}");
            }
            let mut scrambled = l.clone();
            for y in 0..h {
                for x in (0..c0).chain(c1..w) {
                    scrambled.row_mut(y)[x] = ((x * 37 + y * 101) % 251) as u8;
                }
            }
            let want = bm.compute_at(Level::Portable, &l, &r).expect("portable");
            assert!(want.valid_count() > w * h / 10, "case {i}: {} valid", want.valid_count());
            checked += want.valid_count();
            for lv in simd::levels() {
                assert_eq!(bm.compute_at(lv, &scrambled, &r).expect("level"), want, "level {lv}: {p:?}");
            }
            // The bound is tight up to one column (the cost column that only leaves the first
            // window): the one after it counts.
            if c0 > 0 {
                let mut inner = l.clone();
                for y in 0..h {
                    inner.row_mut(y)[c0 + 1] = inner.row(y)[c0 + 1].wrapping_add(97);
                }
                let changed = bm.compute_at(Level::Portable, &inner, &r).expect("portable") != want;
                assert!(changed, "{p:?}: column {} does not count", c0 + 1);
            }
        }
        assert!(checked > 10_000, "{checked}");
    }

    /// The register kernel's batched winner pass (groups of 8 pixels, batches of 32, the span
    /// rule of the uniqueness test, the `f32` quotient) equals the portable code where it is
    /// easiest to get wrong: images with 1 to 41 output columns (partial groups and batches),
    /// shifts that put the winner at disparity 0 or at the largest one (the edge rule), shifts
    /// beyond the range, uniqueness ratios 0, 1, 15 and 60, with and without the texture test and
    /// the left–right check, on 1 and 2 threads; and sums near the `u16` limit (block 31, the
    /// uniqueness threshold clamped) with 128 disparities.
    #[test]
    fn register_kernel_winner_pass_equals_the_portable_code_at_the_edges() {
        let mut checked = 0;
        for (ci, &nd) in [32i32, 64, 96, 128].iter().enumerate() {
            for (wi, &extra) in [1usize, 2, 7, 8, 9, 17, 33, 41].iter().enumerate() {
                let bs = [5i32, 9, 15, 17][(ci + wi) % 4];
                // Output columns: w − (nd − 1) − (the block's right half) ≈ `extra`.
                let w = nd as usize + bs as usize / 2 + extra;
                let h = bs as usize + 3 + wi;
                for (si, shift) in [0usize, nd as usize - 1, nd as usize + 3, 5].into_iter().enumerate() {
                    let (l, r) = random_pair(w, h, shift, 1000 + (ci * 64 + wi * 8 + si) as u64);
                    for (k, &uniq) in [0i32, 1, 15, 60].iter().enumerate() {
                        let threads = 1 + (k + si) % 2;
                        let p = StereoBmParams {
                            min_disparity: [0, -3, 5, 0][k],
                            num_disparities: nd,
                            block_size: bs,
                            texture_threshold: [0, 10][(k + wi) % 2],
                            uniqueness_ratio: uniq,
                            disp12_max_diff: [-1, 0, 1][(si + k) % 3],
                            threads,
                            ..StereoBmParams::default()
                        };
                        let bm = StereoBm::new(p);
                        let a = bm.compute_at(Level::Portable, &l, &r).expect("portable");
                        for lv in simd::levels() {
                            let b = bm.compute_at(lv, &l, &r).expect("level");
                            assert_eq!(a, b, "level {lv}: nd {nd}, {w}x{h}, shift {shift}, {p:?}");
                        }
                        checked += a.valid_count();
                    }
                }
            }
        }
        assert!(checked > 1000, "too few valid pixels overall ({checked})");
        // Unrelated noise with block 31: sums near 65535, thresholds above it.
        let (l, _) = random_pair(181 + 128, 44, 0, 7);
        let (r, _) = random_pair(181 + 128, 44, 0, 8);
        for uniq in [0, 5, 30] {
            for threads in [1, 2] {
                let p = StereoBmParams {
                    num_disparities: 128,
                    block_size: 31,
                    texture_threshold: 0,
                    uniqueness_ratio: uniq,
                    threads,
                    ..StereoBmParams::default()
                };
                let bm = StereoBm::new(p);
                let a = bm.compute_at(Level::Portable, &l, &r).expect("portable");
                for lv in simd::levels() {
                    assert_eq!(a, bm.compute_at(lv, &l, &r).expect("level"), "level {lv}: {p:?}");
                }
            }
        }
    }

    /// The register kernel's sweep hands the winner pass batches of `BATCH` (32) textured
    /// pixels and the rest at a row's end: rows of 31 … 97 output columns (a batch filled
    /// exactly at the row's end, one pixel short of it or past it, several batches a row), with
    /// untextured patches so that batches end at varying columns (and some rows hold none),
    /// every disparity count, minimum disparities −2 … 3, uniqueness 0 and 15, 1 and 2 threads;
    /// every level against the portable code, the smaller cases also against `reference_bm`.
    #[test]
    fn register_kernel_batches_equal_the_portable_code_at_every_row_end() {
        let (mut checked, mut partial) = (0, 0);
        for (ci, &nd) in [32i32, 64, 96, 128].iter().enumerate() {
            for (wi, &extra) in [31usize, 32, 33, 63, 64, 65, 97].iter().enumerate() {
                let bs = [5i32, 7, 9, 17][(ci + wi) % 4];
                let w = nd as usize + bs as usize / 2 + extra;
                let h = bs as usize + 4 + wi % 3;
                let (l, r) = random_pair(w, h, (ci * 7 + wi) % 9, 5000 + (ci * 16 + wi) as u64);
                for k in 0..3 {
                    let p = StereoBmParams {
                        min_disparity: [0, -2, 3][k],
                        num_disparities: nd,
                        block_size: bs,
                        texture_threshold: [0, 10, 300][(k + wi) % 3],
                        uniqueness_ratio: [0, 15][(k + ci) % 2],
                        threads: 1 + (k + wi) % 2,
                        ..StereoBmParams::default()
                    };
                    let bm = StereoBm::new(p);
                    let a = bm.compute_at(Level::Portable, &l, &r).expect("portable");
                    for lv in simd::levels() {
                        let b = bm.compute_at(lv, &l, &r).expect("level");
                        assert_eq!(a, b, "level {lv}: nd {nd}, {w}x{h}, {p:?}");
                    }
                    if nd <= 64 && k == 0 {
                        assert_eq!(a, reference_bm(&p, &l, &r), "reference: nd {nd}, {w}x{h}, {p:?}");
                    }
                    checked += a.valid_count();
                    // Rows whose valid pixels do not fill whole batches (textured pixels skipped).
                    partial += (0..h)
                        .filter(|&y| (0..w).filter(|&x| a.get(x, y).is_some()).count() % 32 != 0)
                        .count();
                }
            }
        }
        assert!(
            checked > 5000 && partial > 100,
            "too few valid pixels ({checked}) or partial rows ({partial})"
        );
    }

    /// A direct implementation of OpenCV's StereoBM (the sum of absolute differences of every
    /// block recomputed per pixel and disparity in `u32`, no running sums, no vectors), sharing
    /// only the prefilter and the post-filters with the matcher.
    fn reference_bm(p: &StereoBmParams, l: &Image<u8>, r: &Image<u8>) -> Disparity {
        let lp = prefilter_xsobel(l, p.pre_filter_cap);
        let rp = prefilter_xsobel(r, p.pre_filter_cap);
        let (w, h) = l.size();
        let (wi, nd, min_d) = (w as i64, p.num_disparities as i64, p.min_disparity);
        let invalid = ((min_d - 1) * DISP_SCALE) as i16;
        let mut data = vec![invalid; w * h];
        let mut cost = vec![u32::MAX; w * h];
        let lofs = (nd - 1 + min_d as i64).max(0);
        let rofs = -(nd - 1 + min_d as i64).min(0);
        let width1 = wi - rofs - nd + 1;
        let roi = valid_disparity_roi(w, h, min_d, p.num_disparities, p.block_size);
        let Some((rx0, rx1, ry0, ry1)) = roi.filter(|_| lofs < wi && rofs < wi && width1 >= 1) else {
            return Disparity { width: w, height: h, data, min_disparity: min_d };
        };
        let sw2 = (p.block_size / 2) as i64;
        let cap = p.pre_filter_cap as i64;
        // OpenCV clamps the columns: left x → clamp(x, 0, w − 1); right for disparity index k →
        // clamp(x − lofs, −rofs, w − nd − rofs) + rofs + nd − 1 − k.
        let lcol = |x: i64| x.clamp(0, wi - 1) as usize;
        let rcol = |x: i64, k: i64| ((x - lofs).clamp(-rofs, wi - nd - rofs) + rofs + nd - 1 - k) as usize;
        for y in ry0..ry1 {
            for x in lofs..(lofs + width1).min(wi) {
                let mut sad = vec![0u32; nd as usize];
                let mut tex = 0u32;
                for yy in y - sw2 as usize..=y + sw2 as usize {
                    for xx in x - sw2..=x + sw2 {
                        let lv = lp.row(yy)[lcol(xx)] as i64;
                        tex += (lv - cap).unsigned_abs() as u32;
                        for (k, s) in sad.iter_mut().enumerate() {
                            *s += (lv - rp.row(yy)[rcol(xx, k as i64)] as i64).unsigned_abs() as u32;
                        }
                    }
                }
                if tex < p.texture_threshold as u32 {
                    continue;
                }
                let minsad = *sad.iter().min().unwrap();
                // Ties: the largest disparity.
                let k = sad.iter().rposition(|&v| v == minsad).unwrap();
                let thresh = minsad as u64 + minsad as u64 * p.uniqueness_ratio as u64 / 100;
                if p.uniqueness_ratio > 0
                    && sad.iter().enumerate().any(|(d, &v)| v as u64 <= thresh && d.abs_diff(k) > 1)
                {
                    continue;
                }
                let base = min_d + k as i32;
                let v = if k > 0 && k + 1 < nd as usize {
                    let (a, b) = (sad[k - 1] as i32, sad[k + 1] as i32);
                    let d = a + b - 2 * minsad as i32 + (a - b).abs();
                    (base * 256 + if d != 0 { (a - b) * 256 / d } else { 0 } + 15) >> 4
                } else {
                    (base * 256 + 15) >> 4
                };
                data[y * w + x as usize] = v as i16;
                cost[y * w + x as usize] = minsad;
            }
        }
        if p.disp12_max_diff >= 0 {
            let mut buf = Vec::new();
            for (drow, crow) in data.chunks_exact_mut(w).zip(cost.chunks_exact(w)).take(ry1).skip(ry0) {
                validate_disparity_row(drow, crow, min_d, p.num_disparities, p.disp12_max_diff, &mut buf);
            }
        }
        for drow in data.chunks_exact_mut(w).take(ry1).skip(ry0) {
            drow[..rx0].fill(invalid);
            drow[rx1..].fill(invalid);
        }
        if p.speckle_window_size > 0 && p.speckle_range >= 0 {
            crate::postfilter::filter_speckles(
                &mut data,
                w,
                h,
                invalid,
                p.speckle_window_size as usize,
                p.speckle_range,
            );
        }
        Disparity { width: w, height: h, data, min_disparity: min_d }
    }

    #[test]
    fn portable_code_equals_a_direct_reference() {
        let textured = textured_pair(131, 37, 11);
        let unrelated = unrelated_pair(120, 41);
        let picks = [0, 2, 4, 8, 9, 10];
        let all =
            picks.iter().map(|&i| (TEXTURED[i], &textured)).chain(UNRELATED.iter().map(|&c| (c, &unrelated)));
        for (case, (l, r)) in all {
            let p = params(case, 1);
            if p.block_size as usize >= l.width().min(l.height()) {
                continue;
            }
            let got = StereoBm::new(p).compute_at(Level::Portable, l, r).expect("portable");
            let want = reference_bm(&p, l, r);
            if expect_valid(&case) {
                assert!(want.valid_count() > 20, "case {case:?}: too few valid ({})", want.valid_count());
            }
            assert_eq!(got, want, "case {case:?}");
        }
    }
}
