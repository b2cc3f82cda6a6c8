//! Semi-global block matching with the semantics of OpenCV's `StereoSGBM`.
//!
//! Cost: Birchfield–Tomasi sampling-insensitive differences of the x-derivative image (clipped at
//! `max(preFilterCap, 15) | 1`) plus a quarter of those of the raw intensities, summed over a
//! `block_size`² window with replicated borders. Aggregation: `L_r(p,d) = C(p,d) + min(L_r(p−r,d),
//! L_r(p−r,d±1) + P1, min_k L_r(p−r,k) + P2) − min_k L_r(p−r,k)` along
//! - [`SgbmMode::Sgbm`]: 5 paths in one top-to-bottom pass (left, upper-left, up, upper-right, and a
//!   right-to-left sweep of each row), keeping only two rows of path costs — OpenCV's `MODE_SGBM`;
//! - [`SgbmMode::Hh`]: 8 paths in two passes over a full cost volume — OpenCV's `MODE_HH`;
//! - [`SgbmMode::ThreeWay`]: 3 paths (left, right, up) in one pass with row memory only. (OpenCV's
//!   `MODE_SGBM_3WAY` also uses these three directions but processes fixed stripes with overlaps,
//!   so its output differs slightly near stripe borders.)
//!
//! The one-pass modes run explicit AVX-512BW or AVX2 kernels (one body over `crate::lanes`, `u16`
//! lanes over the disparities): per pixel the four forward paths are updated together and their sum
//! stored once; the backward sweep adds the fifth path and picks the winner. The block cost is
//! computed in one vectorisable pass per row, its horizontal box sum fused with the vertical update.
//! Every kernel choice follows a [`simd::Level`]: [`StereoSgbm::compute`] uses [`simd::level()`],
//! [`StereoSgbm::compute_at`] a given one; at [`Level::Portable`] only functions without target
//! features run. The portable code is the reference of the equality tests, and is itself tested
//! against a direct implementation (full volume, one path at a time).
//!
//! Then winner-take-all (ties: smallest disparity), uniqueness, parabolic subpixel, the left–right
//! check (tolerance `max(disp12_max_diff, 1)`, always on as in OpenCV), a 3×3 median and the
//! speckle filter (`speckle_range` in pixels).

use serde::{Deserialize, Serialize};

use simd::Level;

use crate::bm::{DISP_SCALE, Disparity};
use crate::error::{Result, VisionError};
use crate::image::{Image, check_same_shape};
use crate::postfilter::filter_speckles;

/// Aggregation mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SgbmMode {
    /// 5 paths, one pass, two rows of memory (OpenCV `MODE_SGBM`).
    Sgbm,
    /// 8 paths, two passes, full volume (OpenCV `MODE_HH`).
    Hh,
    /// 3 paths (left, right, up), one pass.
    ThreeWay,
}

/// Parameters of [`StereoSgbm`]; OpenCV's names and defaults (`StereoSGBM_create()`), except
/// `num_disparities` 64 and `block_size` 5.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StereoSgbmParams {
    /// Smallest disparity.
    pub min_disparity: i32,
    /// Number of disparities: a positive multiple of 16.
    pub num_disparities: i32,
    /// Odd block size ≥ 1.
    pub block_size: i32,
    /// Penalty for a disparity change of 1 (0 → OpenCV's 2).
    pub p1: i32,
    /// Penalty for larger changes (raised to at least P1 + 1; 0 → 5).
    pub p2: i32,
    /// Left–right tolerance in pixels (values below 1 mean 1, as in OpenCV).
    pub disp12_max_diff: i32,
    /// Clip of the derivative image (effective value `max(cap, 15) | 1`).
    pub pre_filter_cap: i32,
    /// Uniqueness margin in percent (0 disables).
    pub uniqueness_ratio: i32,
    /// Speckle filter: maximum region size (0 disables).
    pub speckle_window_size: i32,
    /// Speckle filter: maximum neighbour difference in pixels.
    pub speckle_range: i32,
    /// Aggregation mode.
    pub mode: SgbmMode,
}

impl Default for StereoSgbmParams {
    fn default() -> Self {
        Self {
            min_disparity: 0,
            num_disparities: 64,
            block_size: 5,
            p1: 8 * 25,
            p2: 32 * 25,
            disp12_max_diff: 0,
            pre_filter_cap: 0,
            uniqueness_ratio: 0,
            speckle_window_size: 0,
            speckle_range: 0,
            mode: SgbmMode::Sgbm,
        }
    }
}

impl StereoSgbmParams {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<()> {
        if self.num_disparities <= 0 || self.num_disparities % 16 != 0 {
            return Err(VisionError::param(
                "num_disparities",
                self.num_disparities,
                "a positive multiple of 16",
            ));
        }
        if self.block_size < 1 || self.block_size % 2 == 0 || self.block_size > 51 {
            return Err(VisionError::param("block_size", self.block_size, "odd, within 1..=51"));
        }
        if self.p1 < 0 || self.p2 < 0 || self.p1 > 16000 || self.p2 > 16000 {
            return Err(VisionError::param("p1/p2", format!("{}/{}", self.p1, self.p2), "within 0..=16000"));
        }
        if self.uniqueness_ratio < 0 || self.uniqueness_ratio >= 100 {
            return Err(VisionError::param("uniqueness_ratio", self.uniqueness_ratio, "within 0..100"));
        }
        if self.pre_filter_cap < 0 || self.pre_filter_cap > 63 {
            return Err(VisionError::param("pre_filter_cap", self.pre_filter_cap, "within 0..=63"));
        }
        if self.speckle_window_size < 0 {
            return Err(VisionError::param("speckle_window_size", self.speckle_window_size, "non-negative"));
        }
        Ok(())
    }
}

/// OpenCV-compatible semi-global matcher.
#[derive(Clone, Debug, Default)]
pub struct StereoSgbm {
    /// Parameters.
    pub params: StereoSgbmParams,
}

/// Geometry shared by all rows.
struct Geo {
    w: usize,
    h: usize,
    nd: usize,
    min_d: i32,
    /// Cost columns: image columns min_x1 .. max_x1.
    min_x1: usize,
    width1: usize,
    sw2: usize,
    sh2: usize,
}

/// Per-row pixel cost (width1 × nd) of row `y` (OpenCV's `calcPixelCostBT`, grey images).
struct PixelCost<'a> {
    left: &'a Image<u8>,
    right: &'a Image<u8>,
    tab: Vec<u8>,
    tab_ofs: i32,
    ftzero: u8,
    // scratch
    p1: Vec<u8>,
    r1: Vec<u8>,
    p2: Vec<u8>,
    r2: Vec<u8>,
    v0: [Vec<u8>; 2],
    v1: [Vec<u8>; 2],
}

impl<'a> PixelCost<'a> {
    fn new(left: &'a Image<u8>, right: &'a Image<u8>, cap: i32) -> Self {
        let ftzero = cap.max(15) | 1;
        let tab_ofs = 256 * 4;
        let tab: Vec<u8> =
            (0..(256 + 2 * tab_ofs)).map(|i| ((i - tab_ofs).clamp(-ftzero, ftzero) + ftzero) as u8).collect();
        let w = left.width();
        Self {
            left,
            right,
            tab,
            tab_ofs,
            ftzero: ftzero as u8,
            p1: vec![0; w],
            r1: vec![0; w],
            p2: vec![0; w],
            r2: vec![0; w],
            v0: [vec![0; w], vec![0; w]],
            v1: [vec![0; w], vec![0; w]],
        }
    }

    #[inline(always)]
    fn row(&mut self, g: &Geo, y: usize, cost: &mut [u16]) {
        let w = g.w;
        let (l, r) = (self.left, self.right);
        let yn = if y > 0 { y - 1 } else { y };
        let ys = if y + 1 < g.h { y + 1 } else { y };
        let z = self.ftzero;
        let zi = z as i32;
        debug_assert_eq!(self.tab[self.tab_ofs as usize], z);
        // Derivative (prefiltered) and raw rows; columns 0 and w-1 hold the clip's zero level in
        // both planes, as in OpenCV. The right rows are stored reversed. (`clamp(v, −z, z) + z` is
        // the clip table's value for every |v| ≤ 4·255.)
        let deriv = |img: &Image<u8>, out: &mut [u8]| {
            let (a, b, c) = (img.row(y), img.row(yn), img.row(ys));
            out[0] = z;
            out[w - 1] = z;
            for (x, o) in out[1..w - 1].iter_mut().enumerate() {
                let v = (a[x + 2] as i32 - a[x] as i32) * 2 + b[x + 2] as i32 - b[x] as i32 + c[x + 2] as i32
                    - c[x] as i32;
                *o = (v.clamp(-zi, zi) + zi) as u8;
            }
        };
        deriv(l, &mut self.p1);
        deriv(r, &mut self.v0[0]);
        for (o, &v) in self.p2.iter_mut().zip(self.v0[0].iter().rev()) {
            *o = v;
        }
        let (lrow, rrow) = (l.row(y), r.row(y));
        self.r1.copy_from_slice(lrow);
        for (o, &v) in self.r2.iter_mut().zip(rrow.iter().rev()) {
            *o = v;
        }
        self.r1[0] = z;
        self.r1[w - 1] = z;
        self.r2[0] = z;
        self.r2[w - 1] = z;
        // Half-sample min/max of the right rows (reversed index space).
        let mm = |v: i32, vl: i32, vr: i32| {
            let (vl, vr) = ((v + vl) / 2, (v + vr) / 2);
            (vl.min(vr).min(v) as u8, vl.max(vr).max(v) as u8)
        };
        for (c, src) in [&self.p2, &self.r2].into_iter().enumerate() {
            let (v0, v1) = (&mut self.v0[c], &mut self.v1[c]);
            (v0[0], v1[0]) = mm(src[0] as i32, src[0] as i32, src[1] as i32);
            (v0[w - 1], v1[w - 1]) = mm(src[w - 1] as i32, src[w - 2] as i32, src[w - 1] as i32);
            for ((o0, o1), t) in v0[1..w - 1].iter_mut().zip(&mut v1[1..w - 1]).zip(src.windows(3)) {
                (*o0, *o1) = mm(t[1] as i32, t[0] as i32, t[2] as i32);
            }
        }
        let nd = g.nd;
        let (v0d, v1d, v0r, v1r) = (&self.v0[0], &self.v1[0], &self.v0[1], &self.v1[1]);
        let half = |src: &[u8], x: usize| {
            let u = src[x] as i32;
            let ul = if x > 0 { (u + src[x - 1] as i32) / 2 } else { u };
            let ur = if x + 1 < w { (u + src[x + 1] as i32) / 2 } else { u };
            (u as u8, ul.min(ur).min(u) as u8, ul.max(ur).max(u) as u8)
        };
        for j in 0..g.width1 {
            let x = g.min_x1 + j;
            let (ud, ud0, ud1) = half(&self.p1, x);
            let (ur, ur0, ur1) = half(&self.r1, x);
            // Right pixel x - d for d = min_d + k  →  reversed index w-1-x+min_d+k.
            let base = (w as i64 - 1 - x as i64 + g.min_d as i64) as usize;
            let out = &mut cost[j * nd..(j + 1) * nd];
            bt_kernel2(
                [ud, ud0, ud1, ur, ur0, ur1],
                [&self.p2[base..base + nd], &v0d[base..base + nd], &v1d[base..base + nd]],
                [&self.r2[base..base + nd], &v0r[base..base + nd], &v1r[base..base + nd]],
                out,
            );
        }
    }
}

/// Birchfield–Tomasi cost of both planes for one left pixel: derivative + raw / 4.
#[inline(always)]
fn bt_kernel2(u: [u8; 6], d: [&[u8]; 3], r: [&[u8]; 3], out: &mut [u16]) {
    let bt = |u: u8, u0: u8, u1: u8, v: u8, v0: u8, v1: u8| {
        let c0 = u.saturating_sub(v1).max(v0.saturating_sub(u));
        let c1 = v.saturating_sub(u1).max(u0.saturating_sub(v));
        c0.min(c1)
    };
    let n = out.len();
    let (dv, d0, d1) = (&d[0][..n], &d[1][..n], &d[2][..n]);
    let (rv, r0, r1) = (&r[0][..n], &r[1][..n], &r[2][..n]);
    for i in 0..n {
        let a = bt(u[0], u[1], u[2], dv[i], d0[i], d1[i]) as u16;
        let b = (bt(u[3], u[4], u[5], rv[i], r0[i], r1[i]) >> 2) as u16;
        out[i] = a + b;
    }
}

/// Block-summed cost rows C(y) = Σ_{|k|≤sh2} hsum(clamp(y+k)), hsum = horizontal box of the pixel
/// cost with replicated borders inside the cost columns.
struct BlockCost<'a> {
    pc: PixelCost<'a>,
    pix: Vec<u16>,
    /// Ring of horizontal sums, indexed by row % ring.
    hsum: Vec<Vec<u16>>,
    ring: usize,
    /// Running vertical sum for the current row.
    c: Vec<u16>,
    next_y: usize,
}

impl<'a> BlockCost<'a> {
    fn new(g: &Geo, pc: PixelCost<'a>) -> Self {
        let ring = 2 * g.sh2 + 2;
        let n = g.width1 * g.nd;
        Self { pc, pix: vec![0; n], hsum: vec![vec![0; n]; ring], ring, c: vec![0; n], next_y: 0 }
    }

    /// Horizontal sums of row `y` into its ring slot; with `vsub = Some(slot)` also
    /// `c += hsum(y) − hsum[slot]` in the same sweep.
    #[inline(always)]
    fn compute_hsum(&mut self, g: &Geo, y: usize, vsub: Option<usize>) {
        let nd = g.nd;
        self.pc.row(g, y, &mut self.pix);
        let slot = y % self.ring;
        let mut hs_v = std::mem::take(&mut self.hsum[slot]);
        let hs = &mut hs_v[..];
        let w1 = g.width1 as i64;
        let pix = &self.pix;
        let cl = |i: i64| i.clamp(0, w1 - 1) as usize;
        let old = vsub.map(|v| &self.hsum[v][..]);
        let cv = &mut self.c;
        // Vertical update of cost column j right after its horizontal sum (still in L1).
        let vert = |cv: &mut [u16], hs: &[u16], j: usize| {
            if let Some(old) = old {
                let r = j * nd..(j + 1) * nd;
                for ((c, &a), &s) in cv[r.clone()].iter_mut().zip(&hs[r.clone()]).zip(&old[r]) {
                    *c = c.wrapping_add(a).wrapping_sub(s);
                }
            }
        };
        // First column.
        {
            let out = &mut hs[0..nd];
            out.fill(0);
            for i in -(g.sw2 as i64)..=(g.sw2 as i64) {
                let s = cl(i);
                for (o, &p) in out.iter_mut().zip(&pix[s * nd..(s + 1) * nd]) {
                    *o = o.wrapping_add(p);
                }
            }
        }
        vert(cv, hs, 0);
        for j in 1..g.width1 {
            let add = cl(j as i64 + g.sw2 as i64);
            let sub = cl(j as i64 - g.sw2 as i64 - 1);
            let (prev, cur) = hs.split_at_mut(j * nd);
            let prev = &prev[(j - 1) * nd..];
            let cur = &mut cur[..nd];
            for (((o, &p), &a), &s) in cur
                .iter_mut()
                .zip(prev)
                .zip(&pix[add * nd..(add + 1) * nd])
                .zip(&pix[sub * nd..(sub + 1) * nd])
            {
                *o = p.wrapping_add(a).wrapping_sub(s);
            }
            vert(cv, hs, j);
        }
        self.hsum[slot] = hs_v;
    }

    /// Advances to row `y` (must be called for y = 0, 1, 2, … in order) and returns C(y); the
    /// loops are compiled for AVX2 from [`Level::Avx2`] up (the baseline build at
    /// [`Level::Portable`]).
    fn next(&mut self, g: &Geo, level: Level) -> &[u16] {
        #[cfg(target_arch = "x86_64")]
        if level >= Level::Avx2 && Level::Avx2.supported() {
            // SAFETY: `supported()` checked AVX2.
            unsafe { self.next_avx2(g) };
            return &self.c;
        }
        let _ = level;
        self.next_impl(g);
        &self.c
    }

    /// [`Self::next_impl`] compiled for AVX2.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn next_avx2(&mut self, g: &Geo) {
        self.next_impl(g)
    }

    #[inline(always)]
    fn next_impl(&mut self, g: &Geo) {
        let y = self.next_y;
        self.next_y += 1;
        let h = g.h;
        if y == 0 {
            self.c.fill(0);
            for k in 0..=g.sh2 {
                let kk = k.min(h - 1);
                if k < h {
                    self.compute_hsum(g, kk, None);
                }
                let scale = if k == 0 { g.sh2 as u16 + 1 } else { 1 };
                let hs = &self.hsum[kk % self.ring];
                for (c, &v) in self.c.iter_mut().zip(hs) {
                    *c = c.wrapping_add(v.wrapping_mul(scale));
                }
            }
        } else {
            let k = y + g.sh2;
            let add = k.min(h - 1) % self.ring;
            let sub = (y as i64 - g.sh2 as i64 - 1).max(0) as usize % self.ring;
            if k < h {
                self.compute_hsum(g, k, Some(sub));
                return;
            }
            let (ha, hsb) = (&self.hsum[add], &self.hsum[sub]);
            for ((c, &a), &s) in self.c.iter_mut().zip(ha).zip(hsb) {
                *c = c.wrapping_add(a).wrapping_sub(s);
            }
        }
    }
}

/// One path step for one pixel: `out[1..=nd]` = new L, `s += L`; returns min L. `prev` has a
/// `u16::MAX` pad at index 0 and nd + 1.
#[inline(always)]
fn path_step(
    c: &[u16],
    prev: &[u16],
    prev_min: u16,
    p1: u16,
    p2: u16,
    out: &mut [u16],
    s: &mut [u16],
) -> u16 {
    let delta = prev_min.saturating_add(p2);
    let nd = c.len();
    let mut m = u16::MAX;
    let (pm, p0, pp) = (&prev[0..nd], &prev[1..nd + 1], &prev[2..nd + 2]);
    for (((((o, sv), &cv), &a), &b), &e) in
        out[1..nd + 1].iter_mut().zip(s.iter_mut()).zip(c).zip(pm).zip(p0).zip(pp)
    {
        let v = b.min(a.saturating_add(p1)).min(e.saturating_add(p1)).min(delta);
        let l = cv.wrapping_add(v - prev_min);
        *o = l;
        m = m.min(l);
        *sv = sv.saturating_add(l);
    }
    m
}

/// [`path_step`] at `level`: compiled for AVX2 from [`Level::Avx2`] up (the compiler vectorises
/// the loop), the baseline build at [`Level::Portable`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn path_step_at(
    level: Level,
    c: &[u16],
    prev: &[u16],
    prev_min: u16,
    p1: u16,
    p2: u16,
    out: &mut [u16],
    s: &mut [u16],
) -> u16 {
    #[cfg(target_arch = "x86_64")]
    if level >= Level::Avx2 && Level::Avx2.supported() {
        // SAFETY: `supported()` checked AVX2.
        return unsafe { path_step_avx2(c, prev, prev_min, p1, p2, out, s) };
    }
    let _ = level;
    path_step(c, prev, prev_min, p1, p2, out, s)
}

/// [`path_step`] compiled for AVX2.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn path_step_avx2(
    c: &[u16],
    prev: &[u16],
    prev_min: u16,
    p1: u16,
    p2: u16,
    out: &mut [u16],
    s: &mut [u16],
) -> u16 {
    path_step(c, prev, prev_min, p1, p2, out, s)
}

#[cfg(target_arch = "x86_64")]
mod simd_x86 {
    //! Explicit kernel of the one-pass modes, one body for AVX2 (16 disparities per instruction)
    //! and AVX-512BW (32): for each pixel the horizontal path and the paths from the row above are
    //! updated together, their sum written once; the right-to-left sweep adds the fifth path and
    //! picks the winner.

    use super::{DISP_SCALE, Geo, PathRow, Selector};
    use crate::lanes::{Avx2, Avx512, Lanes};

    /// One path step for `L::N` disparities: `L = C + min(prev[d], prev[d∓1] + P1, delta) −
    /// prev_min` with `prev` pointing at the pad before the cell's `d`.
    ///
    /// # Safety
    /// `L`'s features; `prev` valid for `L::N + 2` values.
    #[inline(always)]
    unsafe fn step<L: Lanes>(cv: L::V, prev: *const u16, vp1: L::V, delta: L::V, pm: L::V) -> L::V {
        // SAFETY: the caller's contract (features, and `prev .. prev + N + 2` readable).
        unsafe {
            let a = L::load(prev);
            let b = L::load(prev.add(1));
            let e = L::load(prev.add(2));
            let v = L::min(L::min(b, L::adds(a, vp1)), L::min(L::adds(e, vp1), delta));
            L::add(cv, L::sub(v, pm))
        }
    }

    /// Both sweeps of one row: path costs into `cur` (and `hrow`), the sums into `s` and the picks.
    /// `DIAG` selects the 5-path mode (else the 3-path one: left, up, right).
    ///
    /// # Safety
    /// `L`'s features; `g.nd` a multiple of `L::N`. (The slice sizes are checked here.)
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn row_lanes<L: Lanes, const DIAG: bool>(
        g: &Geo,
        c: &[u16],
        prev: &[PathRow],
        cur: &mut [PathRow],
        hrow: &mut PathRow,
        s: &mut [u16],
        p1: u16,
        p2: u16,
        sel: &Selector,
        picks: &mut [(i32, u16, i32)],
    ) {
        let (nd, w1) = (g.nd, g.width1);
        let nl = L::N;
        let nv = nd / nl;
        debug_assert!(nd.is_multiple_of(nl) && nv > 0, "nd {nd} not a multiple of {nl}");
        let stride = nd + 2;
        assert!(c.len() >= w1 * nd && s.len() >= w1 * nd && picks.len() >= w1);
        assert!(prev.len() == 3 && cur.len() == 3);
        for r in prev.iter().chain(cur.iter()).chain(std::iter::once(&*hrow)) {
            assert!(r.stride == stride && r.data.len() >= (w1 + 2) * stride && r.mins.len() >= w1 + 2);
        }
        // SAFETY: the caller guarantees `L`'s features; these only fill registers.
        let (vp1, ones) = unsafe { (L::splat(p1), L::splat(u16::MAX)) };
        let cp = c.as_ptr();
        let sp = s.as_mut_ptr();
        let hp = hrow.data.as_mut_ptr();
        let pp: [*const u16; 3] = [prev[0].data.as_ptr(), prev[1].data.as_ptr(), prev[2].data.as_ptr()];
        let (c0, rest) = cur.split_at_mut(1);
        let (c1, c2) = rest.split_at_mut(1);
        let cp_out: [*mut u16; 3] =
            [c0[0].data.as_mut_ptr(), c1[0].data.as_mut_ptr(), c2[0].data.as_mut_ptr()];
        let mut hmin_prev = 0u16;
        for j in 0..w1 {
            // SAFETY: `L`'s features (the caller's contract). Cells i = 0 ..= w1 + 1 of every path
            // row hold stride = nd + 2 values (checked above), so the reads at cells j, j + 1,
            // j + 2 (N + 2 values from offset o ≤ nd − N) and the writes of N values at offset
            // 1 + o of cell j + 1 stay inside; cost and sum cells j < w1 hold nd = nv·N values.
            unsafe {
                let cj = cp.add(j * nd);
                let sj = sp.add(j * nd);
                // Previous cells: horizontal j − 1, up-left j − 1, up j, up-right j + 1 (cell i = j + 1
                // holds column j).
                let ph = hp.add(j * stride) as *const u16;
                let pm0 = hmin_prev;
                let (m1, m2, m3) = (prev[0].mins[j], prev[1].mins[j + 1], prev[2].mins[j + 2]);
                let (pa, pb, pc) =
                    (pp[0].add(j * stride), pp[1].add((j + 1) * stride), pp[2].add((j + 2) * stride));
                let oh = hp.add((j + 1) * stride + 1);
                let (oa, ob, oc) = (
                    cp_out[0].add((j + 1) * stride + 1),
                    cp_out[1].add((j + 1) * stride + 1),
                    cp_out[2].add((j + 1) * stride + 1),
                );
                let (d0, d1, d2, d3) = (
                    L::splat(pm0.saturating_add(p2)),
                    L::splat(m1.saturating_add(p2)),
                    L::splat(m2.saturating_add(p2)),
                    L::splat(m3.saturating_add(p2)),
                );
                let (q0, q1, q2, q3) = (L::splat(pm0), L::splat(m1), L::splat(m2), L::splat(m3));
                let (mut n0, mut n1, mut n2, mut n3) = (ones, ones, ones, ones);
                for k in 0..nv {
                    let o = nl * k;
                    let cv = L::load(cj.add(o));
                    let l0 = step::<L>(cv, ph.add(o), vp1, d0, q0);
                    L::store(oh.add(o), l0);
                    n0 = L::min(n0, l0);
                    let l2 = step::<L>(cv, pb.add(o), vp1, d2, q2);
                    L::store(ob.add(o), l2);
                    n2 = L::min(n2, l2);
                    let mut sum = L::adds(l0, l2);
                    if DIAG {
                        let l1 = step::<L>(cv, pa.add(o), vp1, d1, q1);
                        L::store(oa.add(o), l1);
                        n1 = L::min(n1, l1);
                        let l3 = step::<L>(cv, pc.add(o), vp1, d3, q3);
                        L::store(oc.add(o), l3);
                        n3 = L::min(n3, l3);
                        sum = L::adds(sum, L::adds(l1, l3));
                    }
                    L::store(sj.add(o), sum);
                }
                hmin_prev = L::hmin(n0);
                c1[0].mins[j + 1] = L::hmin(n2);
                if DIAG {
                    c0[0].mins[j + 1] = L::hmin(n1);
                    c2[0].mins[j + 1] = L::hmin(n3);
                }
            }
        }
        // Right-to-left sweep: the horizontal path from the right reuses `hrow` (cell w1 + 1 is the
        // zero border; cell j + 2 was written one step earlier).
        hmin_prev = 0;
        for j in (0..w1).rev() {
            // SAFETY: as in the first sweep (cells j + 1, j + 2 ≤ w1 + 1; cost and sum cell j < w1).
            unsafe {
                let cj = cp.add(j * nd);
                let sj = sp.add(j * nd);
                let ph = hp.add((j + 2) * stride) as *const u16;
                let oh = hp.add((j + 1) * stride + 1);
                let d0 = L::splat(hmin_prev.saturating_add(p2));
                let q0 = L::splat(hmin_prev);
                let mut n0 = ones;
                let mut ns = n0;
                for k in 0..nv {
                    let o = nl * k;
                    let cv = L::load(cj.add(o));
                    let l = step::<L>(cv, ph.add(o), vp1, d0, q0);
                    L::store(oh.add(o), l);
                    n0 = L::min(n0, l);
                    let sv = L::adds(L::load(sj.add(o)), l);
                    L::store(sj.add(o), sv);
                    ns = L::min(ns, sv);
                }
                hmin_prev = L::hmin(n0);
                let sl = std::slice::from_raw_parts(sj as *const u16, nd);
                if sel.uniqueness > 0 {
                    picks[j] = sel.pick(sl);
                    continue;
                }
                // Winner: the smallest disparity with the minimum sum.
                let min_s = L::hmin(ns);
                let vm = L::splat(min_s);
                let mut best = 0usize;
                for k in 0..nv {
                    let v = L::load(sj.add(nl * k));
                    let mk = L::eq_mask(v, vm);
                    if mk != 0 {
                        best = nl * k + mk.trailing_zeros() as usize / L::MASK_BITS;
                        break;
                    }
                }
                let d = best as i32;
                let v = if best > 0 && best + 1 < nd {
                    let (a, b, c) = (sl[best - 1] as i32, sl[best] as i32, sl[best + 1] as i32);
                    let denom2 = (a + c - 2 * b).max(1);
                    d * DISP_SCALE + ((a - c) * DISP_SCALE + denom2) / (denom2 * 2)
                } else {
                    d * DISP_SCALE
                };
                picks[j] = (v, min_s, d);
            }
        }
    }

    /// [`row_lanes`] with AVX2 (16 disparities per instruction).
    ///
    /// # Safety
    /// The CPU must support AVX2; `g.nd % 16 == 0`.
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn row_avx2<const DIAG: bool>(
        g: &Geo,
        c: &[u16],
        prev: &[PathRow],
        cur: &mut [PathRow],
        hrow: &mut PathRow,
        s: &mut [u16],
        p1: u16,
        p2: u16,
        sel: &Selector,
        picks: &mut [(i32, u16, i32)],
    ) {
        // SAFETY: AVX2 is enabled here; the caller guarantees nd % 16 == 0.
        unsafe { row_lanes::<Avx2, DIAG>(g, c, prev, cur, hrow, s, p1, p2, sel, picks) }
    }

    /// [`row_lanes`] with AVX-512BW (32 disparities per instruction).
    ///
    /// # Safety
    /// The CPU must support AVX-512F/BW and AVX2; `g.nd % 32 == 0`.
    #[target_feature(enable = "avx512f,avx512bw,avx2")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn row_avx512<const DIAG: bool>(
        g: &Geo,
        c: &[u16],
        prev: &[PathRow],
        cur: &mut [PathRow],
        hrow: &mut PathRow,
        s: &mut [u16],
        p1: u16,
        p2: u16,
        sel: &Selector,
        picks: &mut [(i32, u16, i32)],
    ) {
        // SAFETY: AVX-512F/BW and AVX2 are enabled here; the caller guarantees nd % 32 == 0.
        unsafe { row_lanes::<Avx512, DIAG>(g, c, prev, cur, hrow, s, p1, p2, sel, picks) }
    }
}

/// Rows of path costs with padding: `rows[x]` is `[MAX, L(0..nd), MAX]`; one extra zero row on each
/// side serves as the image border (L = 0, min 0).
struct PathRow {
    data: Vec<u16>,
    mins: Vec<u16>,
    stride: usize,
}

impl PathRow {
    fn new(width1: usize, nd: usize) -> Self {
        let stride = nd + 2;
        let mut r = Self { data: vec![0; (width1 + 2) * stride], mins: vec![0; width1 + 2], stride };
        r.clear();
        r
    }
    fn clear(&mut self) {
        self.data.fill(0);
        self.mins.fill(0);
        for cell in self.data.chunks_exact_mut(self.stride) {
            cell[0] = u16::MAX;
            let n = cell.len();
            cell[n - 1] = u16::MAX;
        }
    }
    /// Cell of cost column `j` (−1 ..= width1).
    #[inline(always)]
    fn cell(&self, j: i64) -> &[u16] {
        let i = (j + 1) as usize;
        &self.data[i * self.stride..(i + 1) * self.stride]
    }
    #[inline(always)]
    fn min(&self, j: i64) -> u16 {
        self.mins[(j + 1) as usize]
    }
}

impl StereoSgbm {
    /// A matcher with `params`.
    pub fn new(params: StereoSgbmParams) -> Self {
        Self { params }
    }

    /// Disparity of a rectified pair (grey or RGB; RGB is converted to grey with OpenCV's weights).
    pub fn compute(&self, left: &Image<u8>, right: &Image<u8>) -> Result<Disparity> {
        self.compute_at(simd::level(), left, right)
    }

    /// As [`Self::compute`] with the kernels of `level` (the widest the CPU supports up to it):
    /// [`Level::Portable`] runs no vector code. Every level gives the same bits.
    pub fn compute_at(&self, level: Level, left: &Image<u8>, right: &Image<u8>) -> Result<Disparity> {
        check_same_shape("StereoSgbm left/right images", left, right)?;
        let p = &self.params;
        p.validate()?;
        let (w, h) = left.size();
        if w < 3 || h < 1 {
            return Err(VisionError::param("image size", format!("{w}x{h}"), "at least 3 pixels wide"));
        }
        let lg = crate::bm::gray(left);
        let rg = crate::bm::gray(right);
        let min_d = p.min_disparity;
        let max_d = min_d + p.num_disparities;
        let invalid = ((min_d - 1) * DISP_SCALE) as i16;
        let mut disp = Disparity { width: w, height: h, data: vec![invalid; w * h], min_disparity: min_d };
        let min_x1 = max_d.max(0) as i64;
        let max_x1 = w as i64 + min_d.min(0) as i64;
        if min_x1 >= max_x1 {
            return Ok(disp);
        }
        let g = Geo {
            w,
            h,
            nd: p.num_disparities as usize,
            min_d,
            min_x1: min_x1 as usize,
            width1: (max_x1 - min_x1) as usize,
            sw2: (p.block_size / 2) as usize,
            sh2: (p.block_size / 2) as usize,
        };
        let p1 = if p.p1 > 0 { p.p1 } else { 2 };
        let p2 = (if p.p2 > 0 { p.p2 } else { 5 }).max(p1 + 1);
        let pc = PixelCost::new(&lg, &rg, p.pre_filter_cap);
        let mut bc = BlockCost::new(&g, pc);
        let sel = Selector {
            uniqueness: p.uniqueness_ratio,
            disp12: p.disp12_max_diff.max(1),
            invalid: invalid as i32,
            scratch: Default::default(),
        };
        match p.mode {
            SgbmMode::Sgbm | SgbmMode::ThreeWay => self.one_pass(
                &g,
                &mut bc,
                p1 as u16,
                p2 as u16,
                &sel,
                &mut disp.data,
                p.mode == SgbmMode::Sgbm,
                level,
            ),
            SgbmMode::Hh => self.two_pass(&g, &mut bc, p1 as u16, p2 as u16, &sel, &mut disp.data, level),
        }
        let mut med = median3x3_i16(&disp.data, w, h);
        if p.speckle_window_size > 0 {
            filter_speckles(
                &mut med,
                w,
                h,
                invalid,
                p.speckle_window_size as usize,
                DISP_SCALE * p.speckle_range,
            );
        }
        disp.data = med;
        Ok(disp)
    }

    #[allow(clippy::too_many_arguments)]
    fn one_pass(
        &self,
        g: &Geo,
        bc: &mut BlockCost,
        p1: u16,
        p2: u16,
        sel: &Selector,
        out: &mut [i16],
        diag: bool,
        level: Level,
    ) {
        let (nd, w1) = (g.nd, g.width1);
        // Paths from the previous row: up-left (1), up (2), up-right (3); `prev`/`cur` swap per row.
        let mut prev: Vec<PathRow> = (0..3).map(|_| PathRow::new(w1, nd)).collect();
        let mut cur: Vec<PathRow> = (0..3).map(|_| PathRow::new(w1, nd)).collect();
        #[cfg(target_arch = "x86_64")]
        {
            let avx512 = level >= Level::Avx512 && Level::Avx512.supported() && nd.is_multiple_of(32);
            if level >= Level::Avx2 && Level::Avx2.supported() && nd.is_multiple_of(16) {
                let mut hrow = PathRow::new(w1, nd);
                let mut s = vec![0u16; w1 * nd];
                let mut picks = vec![(i32::MAX, 0u16, 0i32); w1];
                for y in 0..g.h {
                    let c = bc.next(g, level);
                    // SAFETY: `supported()` checked AVX2 (and for `avx512` AVX-512F/BW); nd % 16 == 0
                    // (nd % 32 == 0 for `avx512`).
                    unsafe {
                        if avx512 && diag {
                            simd_x86::row_avx512::<true>(
                                g, c, &prev, &mut cur, &mut hrow, &mut s, p1, p2, sel, &mut picks,
                            )
                        } else if avx512 {
                            simd_x86::row_avx512::<false>(
                                g, c, &prev, &mut cur, &mut hrow, &mut s, p1, p2, sel, &mut picks,
                            )
                        } else if diag {
                            simd_x86::row_avx2::<true>(
                                g, c, &prev, &mut cur, &mut hrow, &mut s, p1, p2, sel, &mut picks,
                            )
                        } else {
                            simd_x86::row_avx2::<false>(
                                g, c, &prev, &mut cur, &mut hrow, &mut s, p1, p2, sel, &mut picks,
                            )
                        }
                    }
                    sel.finish_row(g, &picks, &mut out[y * g.w..(y + 1) * g.w]);
                    std::mem::swap(&mut prev, &mut cur);
                }
                return;
            }
        }
        let stride = nd + 2;
        let mut horiz = vec![u16::MAX; stride];
        let mut horiz_next = vec![u16::MAX; stride];
        let mut s = vec![0u16; w1 * nd];
        let mut scratch = Vec::new();
        for y in 0..g.h {
            let c = bc.next(g, level);
            s.fill(0);
            // Left-to-right sweep: horizontal path 0 and the paths from the row above.
            reset_cell(&mut horiz);
            let mut hmin = 0u16;
            for j in 0..w1 {
                let cj = &c[j * nd..(j + 1) * nd];
                let sj = &mut s[j * nd..(j + 1) * nd];
                horiz_next[0] = u16::MAX;
                horiz_next[stride - 1] = u16::MAX;
                let m0 = path_step_at(level, cj, &horiz, hmin, p1, p2, &mut horiz_next, sj);
                std::mem::swap(&mut horiz, &mut horiz_next);
                hmin = m0;
                let ji = j as i64;
                let dirs: &[(usize, i64)] = if diag { &[(0, -1), (1, 0), (2, 1)] } else { &[(1, 0)] };
                for &(k, dx) in dirs {
                    let (pr, cr) = (&prev[k], &mut cur[k]);
                    let i = j + 1;
                    let cell = &mut cr.data[i * stride..(i + 1) * stride];
                    let m = path_step_at(level, cj, pr.cell(ji + dx), pr.min(ji + dx), p1, p2, cell, sj);
                    cr.mins[i] = m;
                }
            }
            // Right-to-left sweep (path 4), then selection.
            reset_cell(&mut horiz);
            hmin = 0;
            let row = &mut out[y * g.w..(y + 1) * g.w];
            let mut picks = std::mem::take(&mut scratch);
            picks.clear();
            picks.resize(w1, (i32::MAX, 0u16, 0i32));
            for j in (0..w1).rev() {
                let cj = &c[j * nd..(j + 1) * nd];
                let sj = &mut s[j * nd..(j + 1) * nd];
                horiz_next[0] = u16::MAX;
                horiz_next[stride - 1] = u16::MAX;
                let m4 = path_step_at(level, cj, &horiz, hmin, p1, p2, &mut horiz_next, sj);
                std::mem::swap(&mut horiz, &mut horiz_next);
                hmin = m4;
                picks[j] = sel.pick(sj);
            }
            sel.finish_row(g, &picks, row);
            scratch = picks;
            std::mem::swap(&mut prev, &mut cur);
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn two_pass(
        &self,
        g: &Geo,
        bc: &mut BlockCost,
        p1: u16,
        p2: u16,
        sel: &Selector,
        out: &mut [i16],
        level: Level,
    ) {
        let (nd, w1, h) = (g.nd, g.width1, g.h);
        let n = w1 * nd;
        let mut cvol = vec![0u16; n * h];
        for y in 0..h {
            let c = bc.next(g, level);
            cvol[y * n..(y + 1) * n].copy_from_slice(c);
        }
        let svol = aggregate_hh_at(level, g, &cvol, p1, p2);
        let mut picks = vec![(i32::MAX, 0u16, 0i32); w1];
        for y in 0..h {
            let s = &svol[y * n..(y + 1) * n];
            for j in (0..w1).rev() {
                picks[j] = sel.pick(&s[j * nd..(j + 1) * nd]);
            }
            sel.finish_row(g, &picks, &mut out[y * g.w..(y + 1) * g.w]);
        }
    }
}

/// The 8-path sums of the whole cost volume `cvol` (rows of `width1 · nd`): a top-to-bottom pass
/// (left, up-left, up, up-right) and a bottom-to-top one (right and the three from below).
#[inline(always)]
fn aggregate_hh(g: &Geo, cvol: &[u16], p1: u16, p2: u16) -> Vec<u16> {
    let (nd, w1, h) = (g.nd, g.width1, g.h);
    let n = w1 * nd;
    let mut svol = vec![0u16; n * h];
    let stride = nd + 2;
    for pass in 0..2 {
        let mut prev: Vec<PathRow> = (0..3).map(|_| PathRow::new(w1, nd)).collect();
        let mut cur: Vec<PathRow> = (0..3).map(|_| PathRow::new(w1, nd)).collect();
        let mut horiz = vec![u16::MAX; stride];
        let mut horiz_next = vec![u16::MAX; stride];
        let ys: Vec<usize> = if pass == 0 { (0..h).collect() } else { (0..h).rev().collect() };
        for &y in &ys {
            let c = &cvol[y * n..(y + 1) * n];
            let s = &mut svol[y * n..(y + 1) * n];
            reset_cell(&mut horiz);
            let mut hmin = 0u16;
            let js: Vec<usize> = if pass == 0 { (0..w1).collect() } else { (0..w1).rev().collect() };
            for &j in &js {
                let cj = &c[j * nd..(j + 1) * nd];
                let sj = &mut s[j * nd..(j + 1) * nd];
                horiz_next[0] = u16::MAX;
                horiz_next[stride - 1] = u16::MAX;
                let m0 = path_step(cj, &horiz, hmin, p1, p2, &mut horiz_next, sj);
                std::mem::swap(&mut horiz, &mut horiz_next);
                hmin = m0;
                let ji = j as i64;
                for (k, dx) in [(0usize, -1i64), (1, 0), (2, 1)] {
                    let (pr, cr) = (&prev[k], &mut cur[k]);
                    let i = j + 1;
                    let cell = &mut cr.data[i * stride..(i + 1) * stride];
                    let m = path_step(cj, pr.cell(ji + dx), pr.min(ji + dx), p1, p2, cell, sj);
                    cr.mins[i] = m;
                }
            }
            std::mem::swap(&mut prev, &mut cur);
        }
    }
    svol
}

/// [`aggregate_hh`] compiled for the baseline target: what [`Level::Portable`] runs.
fn aggregate_hh_portable(g: &Geo, cvol: &[u16], p1: u16, p2: u16) -> Vec<u16> {
    aggregate_hh(g, cvol, p1, p2)
}

/// [`aggregate_hh`] compiled for AVX2 (the compiler vectorises the path steps).
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn aggregate_hh_avx2(g: &Geo, cvol: &[u16], p1: u16, p2: u16) -> Vec<u16> {
    aggregate_hh(g, cvol, p1, p2)
}

/// [`aggregate_hh`] at `level`: the AVX2 build from [`Level::Avx2`] up, else the portable one.
fn aggregate_hh_at(level: Level, g: &Geo, cvol: &[u16], p1: u16, p2: u16) -> Vec<u16> {
    #[cfg(target_arch = "x86_64")]
    if level >= Level::Avx2 && Level::Avx2.supported() {
        // SAFETY: `supported()` checked AVX2.
        return unsafe { aggregate_hh_avx2(g, cvol, p1, p2) };
    }
    let _ = level;
    aggregate_hh_portable(g, cvol, p1, p2)
}

fn reset_cell(cell: &mut [u16]) {
    cell.fill(0);
    cell[0] = u16::MAX;
    let n = cell.len();
    cell[n - 1] = u16::MAX;
}

/// Winner selection, uniqueness, subpixel and the left–right check.
struct Selector {
    uniqueness: i32,
    disp12: i32,
    invalid: i32,
    /// Per-row buffers of the left–right check (disp2, its cost), reused across rows.
    scratch: std::cell::RefCell<(Vec<i32>, Vec<u16>)>,
}

impl Selector {
    /// (fixed-point disparity or i32::MAX when rejected, min cost, best index).
    #[inline]
    fn pick(&self, s: &[u16]) -> (i32, u16, i32) {
        let nd = s.len();
        let min_s = *s.iter().min().unwrap_or(&u16::MAX);
        let best = s.iter().position(|&v| v == min_s).unwrap_or(0);
        if self.uniqueness > 0 {
            let lim = min_s as i64 * 100;
            let r = (100 - self.uniqueness) as i64;
            for (d, &v) in s.iter().enumerate() {
                if (v as i64) * r < lim && (best as i64 - d as i64).abs() > 1 {
                    return (i32::MAX, min_s, best as i32);
                }
            }
        }
        let d = best as i32;
        let v = if best > 0 && best + 1 < nd {
            let (a, b, c) = (s[best - 1] as i32, s[best] as i32, s[best + 1] as i32);
            let denom2 = (a + c - 2 * b).max(1);
            d * DISP_SCALE + ((a - c) * DISP_SCALE + denom2) / (denom2 * 2)
        } else {
            d * DISP_SCALE
        };
        (v, min_s, best as i32)
    }

    fn finish_row(&self, g: &Geo, picks: &[(i32, u16, i32)], row: &mut [i16]) {
        let w = g.w;
        let mut scratch = self.scratch.borrow_mut();
        let (disp2, disp2cost) = &mut *scratch;
        disp2.clear();
        disp2.resize(w, self.invalid);
        disp2cost.clear();
        disp2cost.resize(w, u16::MAX);
        // OpenCV fills disp2 while scanning x from right to left.
        for j in (0..g.width1).rev() {
            let (v, c, best) = picks[j];
            if v == i32::MAX {
                continue;
            }
            let x = g.min_x1 + j;
            let x2 = x as i64 - best as i64 - g.min_d as i64;
            if x2 >= 0 && (x2 as usize) < w {
                let x2 = x2 as usize;
                if disp2cost[x2] > c {
                    disp2cost[x2] = c;
                    disp2[x2] = best + g.min_d;
                }
            }
            row[x] = (v + g.min_d * DISP_SCALE) as i16;
        }
        let inv = self.invalid;
        for (x, r) in row.iter_mut().enumerate().skip(g.min_x1).take(g.width1) {
            let d1 = *r as i32;
            if d1 == inv {
                continue;
            }
            let d_lo = d1 >> 4;
            let d_hi = (d1 + DISP_SCALE - 1) >> 4;
            let (xa, xb) = (x as i64 - d_lo as i64, x as i64 - d_hi as i64);
            let bad = |xx: i64, dd: i32| {
                xx >= 0
                    && (xx as usize) < w
                    && disp2[xx as usize] >= g.min_d
                    && (disp2[xx as usize] - dd).abs() > self.disp12
            };
            if bad(xa, d_lo) && bad(xb, d_hi) {
                *r = inv as i16;
            }
        }
    }
}

/// 3×3 median of an i16 image with replicated borders (OpenCV's `medianBlur(…, 3)`): each column
/// triple is sorted, then the median is `med(max of the minima, med of the medians, min of the maxima)`.
pub fn median3x3_i16(src: &[i16], w: usize, h: usize) -> Vec<i16> {
    let mut out = vec![0i16; w * h];
    if w == 0 || h == 0 {
        return out;
    }
    let (mut lo, mut mid, mut hi) = (vec![0i16; w + 2], vec![0i16; w + 2], vec![0i16; w + 2]);
    for y in 0..h {
        let r0 = &src[y.saturating_sub(1) * w..][..w];
        let r1 = &src[y * w..][..w];
        let r2 = &src[(y + 1).min(h - 1) * w..][..w];
        // Sorted column triples, with replicated columns at both ends (index x + 1 is column x).
        for x in 0..w {
            let (a, b, c) = (r0[x], r1[x], r2[x]);
            let (mn, mx) = (a.min(b), a.max(b));
            lo[x + 1] = mn.min(c);
            hi[x + 1] = mx.max(c);
            mid[x + 1] = mn.max(mx.min(c));
        }
        for v in [&mut lo, &mut mid, &mut hi] {
            v[0] = v[1];
            v[w + 1] = v[w];
        }
        let orow = &mut out[y * w..(y + 1) * w];
        for x in 0..w {
            let a = lo[x].max(lo[x + 1]).max(lo[x + 2]);
            let c = hi[x].min(hi[x + 1]).min(hi[x + 2]);
            let (m0, m1, m2) = (mid[x], mid[x + 1], mid[x + 2]);
            let b = m0.min(m1).max(m0.max(m1).min(m2));
            orow[x] = a.min(b).max(a.max(b).min(c));
        }
    }
    out
}

/// Reference 3×3 median (sorting the nine values), for tests.
#[cfg(test)]
fn median3x3_i16_sort(src: &[i16], w: usize, h: usize) -> Vec<i16> {
    let mut out = vec![0i16; w * h];
    for y in 0..h {
        let rows = [y.saturating_sub(1), y, (y + 1).min(h - 1)];
        for x in 0..w {
            let cols = [x.saturating_sub(1), x, (x + 1).min(w - 1)];
            let mut v = [0i16; 9];
            let mut k = 0;
            for &r in &rows {
                for &c in &cols {
                    v[k] = src[r * w + c];
                    k += 1;
                }
            }
            v.sort_unstable();
            out[y * w + x] = v[4];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bm::tests::textured_pair;

    #[test]
    fn median_equals_sorting_median() {
        let mut s = 12345u64;
        for (w, h) in [(1, 1), (1, 7), (9, 1), (2, 2), (37, 23)] {
            let src: Vec<i16> = (0..w * h)
                .map(|_| {
                    s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    ((s >> 40) % 41) as i16 - 20
                })
                .collect();
            assert_eq!(median3x3_i16(&src, w, h), median3x3_i16_sort(&src, w, h), "{w}x{h}");
        }
    }

    /// (min_d, nd, block, P1, P2, uniqueness, speckle window, speckle range, mode).
    type Case = (i32, i32, i32, i32, i32, i32, i32, i32, SgbmMode);

    /// Every mode, nd multiples of 16 and of 32, uniqueness on and off, the speckle filter, and
    /// sums that saturate `u16` (large penalties and a big block).
    const CASES: [Case; 14] = [
        (0, 64, 5, 600, 2400, 0, 0, 0, SgbmMode::Sgbm),
        (0, 16, 3, 0, 0, 10, 0, 0, SgbmMode::Sgbm),
        (-7, 32, 1, 8, 32, 0, 0, 0, SgbmMode::Sgbm),
        (5, 48, 7, 100, 1000, 5, 0, 0, SgbmMode::Sgbm),
        (0, 32, 5, 200, 800, 0, 0, 0, SgbmMode::ThreeWay),
        (-3, 16, 3, 50, 60, 15, 0, 0, SgbmMode::ThreeWay),
        (0, 32, 5, 200, 800, 0, 0, 0, SgbmMode::Hh),
        (2, 16, 3, 40, 400, 10, 0, 0, SgbmMode::Hh),
        (0, 16, 11, 16000, 16000, 0, 0, 0, SgbmMode::Sgbm),
        (0, 32, 11, 16000, 16000, 0, 0, 0, SgbmMode::Sgbm),
        (0, 32, 11, 16000, 16000, 0, 0, 0, SgbmMode::Hh),
        (0, 32, 11, 16000, 16000, 5, 0, 0, SgbmMode::ThreeWay),
        (-2, 64, 3, 10, 300, 0, 0, 0, SgbmMode::ThreeWay),
        (0, 64, 5, 200, 800, 5, 30, 2, SgbmMode::Sgbm),
    ];

    fn matcher(c: Case) -> StereoSgbm {
        let (min_d, nd, bs, p1, p2, uniq, sws, sr, mode) = c;
        StereoSgbm::new(StereoSgbmParams {
            min_disparity: min_d,
            num_disparities: nd,
            block_size: bs,
            p1,
            p2,
            uniqueness_ratio: uniq,
            speckle_window_size: sws,
            speckle_range: sr,
            mode,
            ..Default::default()
        })
    }

    #[test]
    fn every_level_equals_the_portable_code() {
        let (l, r) = textured_pair(131, 37, 3);
        for case in CASES {
            let sg = matcher(case);
            let a = sg.compute_at(Level::Portable, &l, &r).expect("portable");
            assert!(a.valid_count() > 100, "{case:?}: too few valid pixels ({})", a.valid_count());
            for lv in simd::levels() {
                let b = sg.compute_at(lv, &l, &r).expect("level");
                assert_eq!(a, b, "level {lv}: {case:?}");
            }
            assert_eq!(sg.compute(&l, &r).expect("default level"), a, "{case:?}");
        }
    }

    /// A direct SGBM: the block cost summed explicitly over each window (replicated borders) into a
    /// full volume, then each path direction aggregated over the whole volume on its own and the
    /// paths summed with `u16` saturation. It shares with the matcher only the pixel cost (BT), the
    /// selection and the post-filters.
    fn reference_sgbm(sg: &StereoSgbm, l: &Image<u8>, r: &Image<u8>) -> Disparity {
        let p = &sg.params;
        let (w, h) = l.size();
        let min_d = p.min_disparity;
        let invalid = ((min_d - 1) * DISP_SCALE) as i16;
        let min_x1 = (min_d + p.num_disparities).max(0) as usize;
        let max_x1 = (w as i64 + min_d.min(0) as i64) as usize;
        let nd = p.num_disparities as usize;
        let sw = (p.block_size / 2) as i64;
        let g = Geo { w, h, nd, min_d, min_x1, width1: max_x1 - min_x1, sw2: sw as usize, sh2: sw as usize };
        let w1 = g.width1;
        let p1 = if p.p1 > 0 { p.p1 } else { 2 } as u16;
        let p2 = (if p.p2 > 0 { p.p2 } else { 5 }).max(p1 as i32 + 1) as u16;
        let mut pc = PixelCost::new(l, r, p.pre_filter_cap);
        let mut pix = vec![0u16; h * w1 * nd];
        for y in 0..h {
            pc.row(&g, y, &mut pix[y * w1 * nd..(y + 1) * w1 * nd]);
        }
        let at = |y: usize, j: usize, d: usize| (y * w1 + j) * nd + d;
        let mut cost = vec![0u16; h * w1 * nd];
        for y in 0..h {
            for j in 0..w1 {
                for d in 0..nd {
                    let mut c = 0u16;
                    for yy in y as i64 - sw..=y as i64 + sw {
                        for jj in j as i64 - sw..=j as i64 + sw {
                            let (yy, jj) =
                                (yy.clamp(0, h as i64 - 1) as usize, jj.clamp(0, w1 as i64 - 1) as usize);
                            c = c.wrapping_add(pix[at(yy, jj, d)]);
                        }
                    }
                    cost[at(y, j, d)] = c;
                }
            }
        }
        // Offsets of the previous pixel of each path.
        let dirs: &[(i64, i64)] = match p.mode {
            SgbmMode::Sgbm => &[(-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0)],
            SgbmMode::ThreeWay => &[(-1, 0), (0, -1), (1, 0)],
            SgbmMode::Hh => &[(-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (-1, 1), (0, 1), (1, 1)],
        };
        let mut sum = vec![0u16; h * w1 * nd];
        let mut lr = vec![0u16; h * w1 * nd];
        let mut lmin = vec![0u16; h * w1];
        for &(dx, dy) in dirs {
            let ys: Vec<usize> = if dy <= 0 { (0..h).collect() } else { (0..h).rev().collect() };
            let js: Vec<usize> = if dx <= 0 { (0..w1).collect() } else { (0..w1).rev().collect() };
            for &y in &ys {
                for &j in &js {
                    let (py, pj) = (y as i64 + dy, j as i64 + dx);
                    let inside = (0..h as i64).contains(&py) && (0..w1 as i64).contains(&pj);
                    // Outside the image: L = 0 for every disparity, min 0.
                    let prev = |d: i64| -> u16 {
                        if d < 0 || d >= nd as i64 {
                            u16::MAX
                        } else if inside {
                            lr[at(py as usize, pj as usize, d as usize)]
                        } else {
                            0
                        }
                    };
                    let pmin = if inside { lmin[py as usize * w1 + pj as usize] } else { 0 };
                    let mut m = u16::MAX;
                    let mut cell = vec![0u16; nd];
                    for (d, o) in cell.iter_mut().enumerate() {
                        let di = d as i64;
                        let v = prev(di)
                            .min(prev(di - 1).saturating_add(p1))
                            .min(prev(di + 1).saturating_add(p1))
                            .min(pmin.saturating_add(p2));
                        *o = cost[at(y, j, d)].wrapping_add(v - pmin);
                        m = m.min(*o);
                    }
                    for (d, &v) in cell.iter().enumerate() {
                        lr[at(y, j, d)] = v;
                        sum[at(y, j, d)] = sum[at(y, j, d)].saturating_add(v);
                    }
                    lmin[y * w1 + j] = m;
                }
            }
        }
        let sel = Selector {
            uniqueness: p.uniqueness_ratio,
            disp12: p.disp12_max_diff.max(1),
            invalid: invalid as i32,
            scratch: Default::default(),
        };
        let mut data = vec![invalid; w * h];
        for y in 0..h {
            let picks: Vec<_> = (0..w1).map(|j| sel.pick(&sum[at(y, j, 0)..at(y, j, 0) + nd])).collect();
            sel.finish_row(&g, &picks, &mut data[y * w..(y + 1) * w]);
        }
        let mut med = median3x3_i16(&data, w, h);
        if p.speckle_window_size > 0 {
            filter_speckles(
                &mut med,
                w,
                h,
                invalid,
                p.speckle_window_size as usize,
                DISP_SCALE * p.speckle_range,
            );
        }
        Disparity { width: w, height: h, data: med, min_disparity: min_d }
    }

    #[test]
    fn portable_code_equals_a_direct_reference() {
        let (l, r) = textured_pair(97, 29, 5);
        for case in CASES {
            let sg = matcher(case);
            let want = reference_sgbm(&sg, &l, &r);
            assert!(want.valid_count() > 50, "{case:?}: too few valid pixels ({})", want.valid_count());
            let got = sg.compute_at(Level::Portable, &l, &r).expect("portable");
            assert_eq!(got, want, "{case:?}");
        }
    }
}
