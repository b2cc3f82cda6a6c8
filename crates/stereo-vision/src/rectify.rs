//! Bouguet stereo rectification with the semantics of OpenCV's `stereoRectify`, undistort-rectify
//! maps like `initUndistortRectifyMap`, and bilinear `remap`.
//!
//! Conventions (OpenCV's): `r`, `t` take a point from camera 1's frame to camera 2's frame,
//! `x2 = r·x1 + t`. Each camera is rotated half of the relative rotation so that both optical axes
//! become parallel, then both are turned together so the baseline lies along the rectified x axis
//! (or y for vertical pairs). This also works for toed-out (divergent) pairs such as MiRo's eyes,
//! whose optical axes diverge by 54°: the rectified images then share less of the field of view, and
//! `alpha` decides how much of each source image is kept (see [`RectifyOptions::alpha`]).

use glam::{DMat3, DVec2, DVec3};
use serde::{Deserialize, Serialize};

use crate::camera::{Camera, rodrigues, rodrigues_inv};
use crate::error::{Result, VisionError};
use crate::image::Image;
use simd::Level;

/// Options of [`stereo_rectify`] (OpenCV's `flags`, `alpha`, `newImageSize`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RectifyOptions {
    /// `CALIB_ZERO_DISPARITY` (OpenCV's default in Python): both rectified principal points equal,
    /// so points at infinity have zero disparity.
    pub zero_disparity: bool,
    /// Free scaling. Negative (default −1): no extra scaling — the rectified focal length is the
    /// mean of the two vertical focal lengths (horizontal pairs; horizontal ones for vertical pairs),
    /// scaled to `new_size`, and each principal point centres its image's corners. 0: zoom so only valid pixels are
    /// visible (no black borders in either image). 1: shrink so every source pixel is kept. Values in
    /// between interpolate the scale linearly; values above 1 are treated as 1. For strongly toed-out
    /// pairs the "all valid" rectangle (alpha = 0) can be very small; alpha = −1 or a small positive
    /// value is usually the right choice there.
    pub alpha: f64,
    /// Output image size; `None` keeps the input size.
    pub new_size: Option<(usize, usize)>,
}

impl Default for RectifyOptions {
    fn default() -> Self {
        Self { zero_disparity: true, alpha: -1.0, new_size: None }
    }
}

/// An axis-aligned pixel rectangle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rect {
    /// Left column.
    pub x: i64,
    /// Top row.
    pub y: i64,
    /// Width.
    pub width: i64,
    /// Height.
    pub height: i64,
}

/// The outputs of [`stereo_rectify`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rectification {
    /// Rotation from camera 1's frame to rectified camera 1's frame.
    pub r1: DMat3,
    /// Rotation from camera 2's frame to rectified camera 2's frame.
    pub r2: DMat3,
    /// Projection matrix of rectified camera 1 (rows).
    pub p1: [[f64; 4]; 3],
    /// Projection matrix of rectified camera 2 (rows); `p2[0][3] = f·Tx` (horizontal pairs).
    pub p2: [[f64; 4]; 3],
    /// Disparity-to-depth matrix (rows): `[X Y Z W]ᵀ = Q·[x y d 1]ᵀ`.
    pub q: [[f64; 4]; 4],
    /// Rectangle of rectified image 1 where all pixels are valid.
    pub roi1: Rect,
    /// Rectangle of rectified image 2 where all pixels are valid.
    pub roi2: Rect,
    /// True for horizontal pairs (baseline mostly along x).
    pub horizontal: bool,
    /// Rectified image size.
    pub size: (usize, usize),
}

impl Rectification {
    /// The rectified focal length (pixels).
    pub fn focal(&self) -> f64 {
        self.p1[0][0]
    }
    /// Signed baseline along the rectified axis (metres or whatever unit `t` used); OpenCV's `Tx`,
    /// negative when camera 2 is to the right of camera 1.
    pub fn tx(&self) -> f64 {
        let idx = if self.horizontal { 0 } else { 1 };
        self.p2[idx][3] / self.p2[0][0]
    }
    /// The 3×3 part of P1.
    pub fn p1_3x3(&self) -> DMat3 {
        p33(&self.p1)
    }
    /// The 3×3 part of P2.
    pub fn p2_3x3(&self) -> DMat3 {
        p33(&self.p2)
    }

    /// The same rectifying rotations with both rectified cameras replaced by one pinhole of focal
    /// length `f` (pixels), principal point (`cx`, `cy`) and image `size`: P1, P2 and Q are rebuilt
    /// (zero disparity at infinity, the baseline kept). Use it to choose which part of the common
    /// view the rectified images show, e.g. only the field both cameras see. `roi1`/`roi2` become
    /// the whole image (they are not recomputed).
    pub fn reframed(&self, f: f64, cx: f64, cy: f64, size: (usize, usize)) -> Result<Rectification> {
        if !(f.is_finite() && f > 0.0) {
            return Err(VisionError::param("rectified focal length", f, "positive and finite"));
        }
        if !(cx.is_finite() && cy.is_finite()) {
            return Err(VisionError::param("rectified principal point", format!("{cx}/{cy}"), "finite"));
        }
        if size.0 == 0 || size.1 == 0 {
            return Err(VisionError::param("rectified size", format!("{}x{}", size.0, size.1), "non-zero"));
        }
        let tn = self.tx();
        let idx = if self.horizontal { 0 } else { 1 };
        let p1 = [[f, 0.0, cx, 0.0], [0.0, f, cy, 0.0], [0.0, 0.0, 1.0, 0.0]];
        let mut p2 = p1;
        p2[idx][3] = tn * f;
        let q = [[1.0, 0.0, 0.0, -cx], [0.0, 1.0, 0.0, -cy], [0.0, 0.0, 0.0, f], [0.0, 0.0, -1.0 / tn, 0.0]];
        let full = Rect { x: 0, y: 0, width: size.0 as i64, height: size.1 as i64 };
        Ok(Rectification { p1, p2, q, roi1: full, roi2: full, size, ..*self })
    }
}

fn p33(p: &[[f64; 4]; 3]) -> DMat3 {
    crate::camera::mat3_rows([
        [p[0][0], p[0][1], p[0][2]],
        [p[1][0], p[1][1], p[1][2]],
        [p[2][0], p[2][1], p[2][2]],
    ])
}

/// Inner and outer rectangles of the rectified image (OpenCV's `icvGetRectangles`): a 9×9 grid
/// over the source image is undistorted and rectified; outer is its bounding box, inner is bounded
/// by the innermost border samples.
fn get_rectangles(cam: &Camera, r: DMat3, newp: DMat3) -> Result<([f64; 4], [f64; 4])> {
    const N: usize = 9;
    let mut pts = Vec::with_capacity(N * N);
    for y in 0..N {
        for x in 0..N {
            pts.push(DVec2::new(
                x as f64 * (cam.width as f64 - 1.0) / (N - 1) as f64,
                y as f64 * (cam.height as f64 - 1.0) / (N - 1) as f64,
            ));
        }
    }
    let out = cam.undistort_points(&pts, Some(r), Some(newp), 5);
    let (mut ix0, mut ix1, mut iy0, mut iy1) = (f64::MIN, f64::MAX, f64::MIN, f64::MAX);
    let (mut ox0, mut ox1, mut oy0, mut oy1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for y in 0..N {
        for x in 0..N {
            let p = out[y * N + x];
            if !(p.x.is_finite() && p.y.is_finite()) {
                return Err(VisionError::Degenerate(
                    "a source pixel maps to infinity in the rectified image (field of view too wide \
                     for the relative rotation)"
                        .into(),
                ));
            }
            ox0 = ox0.min(p.x);
            ox1 = ox1.max(p.x);
            oy0 = oy0.min(p.y);
            oy1 = oy1.max(p.y);
            if x == 0 {
                ix0 = ix0.max(p.x);
            }
            if x == N - 1 {
                ix1 = ix1.min(p.x);
            }
            if y == 0 {
                iy0 = iy0.max(p.y);
            }
            if y == N - 1 {
                iy1 = iy1.min(p.y);
            }
        }
    }
    Ok(([ix0, iy0, ix1 - ix0, iy1 - iy0], [ox0, oy0, ox1 - ox0, oy1 - oy0]))
}

/// Bouguet rectification of a calibrated pair, as OpenCV's `stereoRectify` (5-coefficient model).
/// Both cameras must have the same image size.
pub fn stereo_rectify(
    cam1: &Camera,
    cam2: &Camera,
    r: DMat3,
    t: DVec3,
    opts: &RectifyOptions,
) -> Result<Rectification> {
    if cam1.width != cam2.width || cam1.height != cam2.height {
        return Err(VisionError::SizeMismatch {
            what: "stereo_rectify camera image sizes".into(),
            left_w: cam1.width,
            left_h: cam1.height,
            left_c: 1,
            right_w: cam2.width,
            right_h: cam2.height,
            right_c: 1,
        });
    }
    if !(t.is_finite() && t.length() > 0.0) {
        return Err(VisionError::param("t", format!("{t:?}"), "a finite, non-zero baseline"));
    }
    let det = r.determinant();
    if !(r.is_finite() && (det - 1.0).abs() < 1e-6) {
        return Err(VisionError::param("r", format!("{r:?}"), "a rotation matrix (det = 1)"));
    }
    let (nx, ny) = (cam1.width as f64, cam1.height as f64);
    // Split the rotation in two halves.
    let om = rodrigues_inv(&r);
    let r_r = rodrigues(om * -0.5);
    let tt = r_r * t;
    let idx = if tt.x.abs() > tt.y.abs() { 0 } else { 1 };
    let c = tt[idx];
    let nt = tt.length();
    let mut uu = DVec3::ZERO;
    uu[idx] = if c > 0.0 { 1.0 } else { -1.0 };
    // Turn so that the baseline lies along the chosen axis.
    let mut ww = tt.cross(uu);
    let nw = ww.length();
    if nw > 0.0 {
        ww *= (c.abs() / nt).clamp(-1.0, 1.0).acos() / nw;
    }
    let w_r = rodrigues(ww);
    let r1 = w_r * r_r.transpose();
    let r2 = w_r * r_r;
    let t_new = r2 * t;

    // Common focal length: the mean of the two vertical (horizontal pairs) or horizontal (vertical
    // pairs) focal lengths, scaled to the output size (OpenCV 4.x/5.x).
    let (nw_, nh_) = opts.new_size.unwrap_or((cam1.width, cam1.height));
    let ratio = if idx == 1 { nw_ as f64 / nx / 2.0 } else { nh_ as f64 / ny / 2.0 };
    let fc_new = if idx == 0 { cam1.k.fy + cam2.k.fy } else { cam1.k.fx + cam2.k.fx } * ratio;
    if !(fc_new.is_finite() && fc_new > 0.0) {
        return Err(VisionError::Degenerate(format!("rectified focal length {fc_new} is not positive")));
    }

    // Principal points: centre the rectified image corners.
    let mut cc = [DVec2::ZERO; 2];
    for (k, cam) in [cam1, cam2].into_iter().enumerate() {
        let corners = [
            DVec2::new(0.0, 0.0),
            DVec2::new(nx - 1.0, 0.0),
            DVec2::new(0.0, ny - 1.0),
            DVec2::new(nx - 1.0, ny - 1.0),
        ];
        let rk = if k == 0 { r1 } else { r2 };
        let a = crate::camera::mat3_rows([[fc_new, 0.0, 0.0], [0.0, fc_new, 0.0], [0.0, 0.0, 1.0]]);
        let proj = cam.undistort_points(&corners, Some(rk), Some(a), 5);
        let mut avg = DVec2::ZERO;
        for p in &proj {
            avg += *p;
        }
        avg /= 4.0;
        cc[k] = DVec2::new((nx - 1.0) / 2.0 - avg.x, (ny - 1.0) / 2.0 - avg.y);
    }
    if opts.zero_disparity {
        let m = (cc[0] + cc[1]) * 0.5;
        cc = [m, m];
    } else if idx == 0 {
        let m = (cc[0].y + cc[1].y) * 0.5;
        cc[0].y = m;
        cc[1].y = m;
    } else {
        let m = (cc[0].x + cc[1].x) * 0.5;
        cc[0].x = m;
        cc[1].x = m;
    }

    let mk = |f: f64, c: DVec2| crate::camera::mat3_rows([[f, 0.0, c.x], [0.0, f, c.y], [0.0, 0.0, 1.0]]);
    let (inner1, outer1) = get_rectangles(cam1, r1, mk(fc_new, cc[0]))?;
    let (inner2, outer2) = get_rectangles(cam2, r2, mk(fc_new, cc[1]))?;

    let (nwf, nhf) = (nw_ as f64, nh_ as f64);
    let (cx1_0, cy1_0, cx2_0, cy2_0) = (cc[0].x, cc[0].y, cc[1].x, cc[1].y);
    let cx1 = nwf * cx1_0 / nx;
    let cy1 = nhf * cy1_0 / ny;
    let cx2 = nwf * cx2_0 / nx;
    let cy2 = nhf * cy2_0 / ny;
    let mut s = 1.0;
    let alpha = opts.alpha.min(1.0);
    if alpha >= 0.0 {
        let fmax = |a: f64, b: f64| a.max(b);
        let fmin = |a: f64, b: f64| a.min(b);
        let ratio = |r: &[f64; 4], cx: f64, cy: f64, cx0: f64, cy0: f64, f: &dyn Fn(f64, f64) -> f64| {
            f(
                f(f(cx / (cx0 - r[0]), cy / (cy0 - r[1])), (nwf - 1.0 - cx) / (r[0] + r[2] - cx0)),
                (nhf - 1.0 - cy) / (r[1] + r[3] - cy0),
            )
        };
        let s0 = fmax(
            ratio(&inner1, cx1, cy1, cx1_0, cy1_0, &fmax),
            ratio(&inner2, cx2, cy2, cx2_0, cy2_0, &fmax),
        );
        let s1 = fmin(
            ratio(&outer1, cx1, cy1, cx1_0, cy1_0, &fmin),
            ratio(&outer2, cx2, cy2, cx2_0, cy2_0, &fmin),
        );
        s = s0 * (1.0 - alpha) + s1 * alpha;
        if !(s.is_finite() && s > 0.0) {
            return Err(VisionError::Degenerate(format!(
                "alpha scaling {s} is not positive (the rectified images do not overlap the source)"
            )));
        }
    }
    let f = fc_new * s;
    let mut p1 = [[f, 0.0, cx1, 0.0], [0.0, f, cy1, 0.0], [0.0, 0.0, 1.0, 0.0]];
    let mut p2 = [[f, 0.0, cx2, 0.0], [0.0, f, cy2, 0.0], [0.0, 0.0, 1.0, 0.0]];
    p2[idx][3] = t_new[idx] * fc_new * s;
    // OpenCV keeps p1 untouched in its last column.
    p1[0][3] = 0.0;

    let roi = |inner: &[f64; 4], cx: f64, cy: f64, cx0: f64, cy0: f64| {
        let x = ((inner[0] - cx0) * s + cx).ceil() as i64;
        let y = ((inner[1] - cy0) * s + cy).ceil() as i64;
        let w = (inner[2] * s).floor() as i64;
        let h = (inner[3] * s).floor() as i64;
        // Intersect with the image.
        let x0 = x.max(0);
        let y0 = y.max(0);
        let x1 = (x + w).min(nw_ as i64);
        let y1 = (y + h).min(nh_ as i64);
        if x1 > x0 && y1 > y0 {
            Rect { x: x0, y: y0, width: x1 - x0, height: y1 - y0 }
        } else {
            Rect::default()
        }
    };
    let roi1 = roi(&inner1, cx1, cy1, cx1_0, cy1_0);
    let roi2 = roi(&inner2, cx2, cy2, cx2_0, cy2_0);

    let tn = t_new[idx];
    let dcc = if idx == 0 { cx1 - cx2 } else { cy1 - cy2 };
    let q =
        [[1.0, 0.0, 0.0, -cx1], [0.0, 1.0, 0.0, -cy1], [0.0, 0.0, 0.0, f], [0.0, 0.0, -1.0 / tn, dcc / tn]];
    Ok(Rectification { r1, r2, p1, p2, q, roi1, roi2, horizontal: idx == 0, size: (nw_, nh_) })
}

/// Per-pixel source coordinates for [`remap`], as OpenCV's `initUndistortRectifyMap` (`CV_32FC1`).
#[derive(Clone, Debug, PartialEq)]
pub struct RemapTable {
    /// Output width.
    pub width: usize,
    /// Output height.
    pub height: usize,
    /// Source x for every output pixel (row-major).
    pub map_x: Vec<f32>,
    /// Source y for every output pixel (row-major).
    pub map_y: Vec<f32>,
}

/// The undistort-rectify map of `cam` for rotation `r` and new camera matrix `new_k` (3×3, usually
/// the left 3×3 of P1 or P2), output `size` — OpenCV's `initUndistortRectifyMap`.
pub fn init_undistort_rectify_map(
    cam: &Camera,
    r: DMat3,
    new_k: DMat3,
    size: (usize, usize),
) -> Result<RemapTable> {
    let m = new_k * r;
    if m.determinant().abs() < 1e-300 || !m.is_finite() {
        return Err(VisionError::Degenerate("new_k · r is singular".into()));
    }
    let ir = m.inverse();
    let (w, h) = size;
    let mut map_x = vec![0f32; w * h];
    let mut map_y = vec![0f32; w * h];
    let (fx, fy, u0, v0) = (cam.k.fx, cam.k.fy, cam.k.cx, cam.k.cy);
    let d = cam.dist;
    for i in 0..h {
        for j in 0..w {
            let v = ir * DVec3::new(j as f64, i as f64, 1.0);
            let iw = 1.0 / v.z;
            let (x, y) = (v.x * iw, v.y * iw);
            let (xd, yd) = d.distort(x, y);
            map_x[i * w + j] = (fx * xd + u0) as f32;
            map_y[i * w + j] = (fy * yd + v0) as f32;
        }
    }
    Ok(RemapTable { width: w, height: h, map_x, map_y })
}

/// Bilinear remap with a constant border (OpenCV's `remap(…, INTER_LINEAR, BORDER_CONSTANT)`):
/// `out(x, y) = src(map_x(x, y), map_y(x, y))`; neighbours outside the source take `border`.
/// Works for any channel count; results are rounded to nearest.
pub fn remap(src: &Image<u8>, map: &RemapTable, border: u8) -> Image<u8> {
    RemapPlan::new(map, src.width(), src.height()).apply(src, border)
}

/// Round half away from zero, then clamp to 0..=255 (the same as `v.round().clamp(0.0, 255.0)`
/// for every finite `v`) without a libm call: truncation plus a comparison of the exact fraction.
#[inline(always)]
fn round_u8(v: f32) -> u8 {
    let v = v.clamp(-1.0, 256.0);
    let t = v as i32;
    let f = v - t as f32; // exact: |v| < 2^23
    // comparisons as integers, not branches: the fraction is random from pixel to pixel
    let r = t + (f >= 0.5) as i32 - (f <= -0.5) as i32;
    r.clamp(0, 255) as u8
}

/// Per image row, a column range `[x0, x1)` (`x0 == x1`: none).
pub type Spans = Vec<(u32, u32)>;

/// How one output pixel of a [`RemapPlan`] is filled.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Tap {
    /// All four bilinear neighbours inside the source, and the 4 bytes from each neighbour row's
    /// left tap (what the vector code gathers) too: pixel index of the top-left neighbour and the
    /// fractions (x, y).
    Inside { base: u32, fx: f32, fy: f32 },
    /// Some neighbours outside (they take the border value), or at the source's last bytes: the
    /// top-left neighbour's coordinates and the fractions.
    Edge { x0: i32, y0: i32, fx: f32, fy: f32 },
    /// Outside the source or a non-finite map entry: the border value.
    Border,
}

/// The tap of one map entry for a `sw` × `sh` source.
fn classify(mx: f32, my: f32, sw: i64, sh: i64) -> Tap {
    if !(mx.is_finite() && my.is_finite()) || mx < -1.0 || my < -1.0 || mx > sw as f32 || my > sh as f32 {
        return Tap::Border;
    }
    let x0 = mx.floor();
    let y0 = my.floor();
    let (fx, fy) = (mx - x0, my - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    // 4 bytes read from the lower row's left tap stay inside a grey source
    let gather_ok = (y0 + 1) * sw + x0 + 3 < sw * sh;
    if x0 >= 0 && y0 >= 0 && x0 + 1 < sw && y0 + 1 < sh && gather_ok {
        Tap::Inside { base: (y0 * sw + x0) as u32, fx, fy }
    } else {
        Tap::Edge { x0: x0 as i32, y0: y0 as i32, fx, fy }
    }
}

/// A run of consecutive output pixels whose taps are all [`Tap::Inside`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct Run {
    /// First output pixel.
    out: u32,
    /// Pixels.
    len: u32,
    /// Index of the first pixel's entry in [`RemapPlan`]'s `base`, `fx`, `fy`.
    at: u32,
}

/// 16 consecutive inside taps of a run (output pixels `out ..< out + 16`, entries `at ..< at + 16`
/// of [`RemapPlan`]'s `base`, `fx`, `fy`). When their top-left neighbours lie within 15 columns
/// and two rows of the source (`src` is the index of the leftmost column in the upper row), the
/// vector code reads the neighbours with three 16-byte loads and byte shuffles instead of gathers:
/// lane `k`'s top-left neighbour is byte `idx[k]` of row `src` (`sel[k] == 0`) or of row
/// `src + 1` (`sel[k] == 0xff`). Otherwise `src` is [`Chunk::GATHER`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct Chunk {
    out: u32,
    at: u32,
    src: u32,
    /// Whether the taps use two upper rows (three source rows are read, else two).
    two_rows: bool,
    idx: [u8; 16],
    sel: [u8; 16],
}

impl Chunk {
    /// `src` of a chunk whose neighbours the vector code gathers.
    const GATHER: u32 = u32::MAX;

    /// The chunk of taps `at ..< at + 16` of `base` (a `sw` × `sh` source) at output `out`.
    fn new(out: u32, at: u32, base: &[u32], sw: usize, sh: usize) -> Self {
        let taps = &base[at as usize..at as usize + 16];
        let xy = |b: u32| ((b as usize) % sw, (b as usize) / sw);
        let x0 = taps.iter().map(|&b| xy(b).0).min().unwrap_or(0);
        let x1 = taps.iter().map(|&b| xy(b).0).max().unwrap_or(0);
        let y0 = taps.iter().map(|&b| xy(b).1).min().unwrap_or(0);
        let y1 = taps.iter().map(|&b| xy(b).1).max().unwrap_or(0);
        let two_rows = y1 > y0;
        let src = y0 * sw + x0;
        // the right neighbour of the rightmost tap is byte 15 at most; the loads stay in the source
        let rows_read = if two_rows { 3 } else { 2 };
        let fits = x1 - x0 <= 14 && y1 - y0 <= 1 && src + (rows_read - 1) * sw + 16 <= sw * sh;
        let mut c = Chunk { out, at, src: Self::GATHER, two_rows, idx: [0; 16], sel: [0; 16] };
        if fits {
            c.src = src as u32;
            for (k, &b) in taps.iter().enumerate() {
                let (x, y) = xy(b);
                c.idx[k] = (x - x0) as u8;
                c.sel[k] = if y > y0 { 0xff } else { 0 };
            }
        }
        c
    }
}

/// The chunks of a run of `len` inside taps (`len ≥ 16`): every 16 taps, and when `len` is not a
/// multiple of 16, a last one ending at the run's end (overlapping the one before it: those
/// pixels are written twice with the same values).
fn run_chunks(r: &Run, base: &[u32], sw: usize, sh: usize, chunks: &mut Vec<Chunk>) {
    let len = r.len as usize;
    let mut starts: Vec<usize> = (0..len / 16).map(|k| 16 * k).collect();
    if !len.is_multiple_of(16) {
        starts.push(len - 16);
    }
    for i in starts {
        chunks.push(Chunk::new(r.out + i as u32, r.at + i as u32, base, sw, sh));
    }
}

/// An output pixel with a [`Tap::Edge`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct EdgeTap {
    out: u32,
    x0: i32,
    y0: i32,
    fx: f32,
    fy: f32,
}

/// A [`RemapTable`] resolved once for one source size: per output pixel the source index and the
/// bilinear fractions (the floor of the map taken once, not per frame), stored planar — the pixels
/// whose four neighbours lie inside the source as runs over `base`/`fx`/`fy` (what the vector code
/// gathers), the few others beside them; every other output pixel is the border value.
/// [`RemapPlan::apply`] gives the same bits as [`remap`] computed from the table, with the same
/// arithmetic per pixel, at every [`Level`].
#[derive(Clone, Debug, PartialEq)]
pub struct RemapPlan {
    width: usize,
    height: usize,
    src: (usize, usize),
    runs: Vec<Run>,
    base: Vec<u32>,
    fx: Vec<f32>,
    fy: Vec<f32>,
    edges: Vec<EdgeTap>,
    /// The chunks of the runs of at least 16 taps, in run order (what the vector code runs).
    chunks: Vec<Chunk>,
}

impl RemapPlan {
    /// Resolves `map` for sources of `src_width` × `src_height`.
    ///
    /// # Panics
    /// If the output has `u32::MAX` pixels or more, or the source `i32::MAX`.
    pub fn new(map: &RemapTable, src_width: usize, src_height: usize) -> Self {
        let (sw, sh) = (src_width as i64, src_height as i64);
        assert!(
            map.width * map.height < u32::MAX as usize && src_width * src_height < i32::MAX as usize,
            "RemapPlan::new: image too large"
        );
        let mut plan = RemapPlan {
            width: map.width,
            height: map.height,
            src: (src_width, src_height),
            runs: Vec::new(),
            base: Vec::new(),
            fx: Vec::new(),
            fy: Vec::new(),
            edges: Vec::new(),
            chunks: Vec::new(),
        };
        for (i, (&mx, &my)) in map.map_x.iter().zip(&map.map_y).enumerate() {
            let i = i as u32;
            match classify(mx, my, sw, sh) {
                Tap::Inside { base, fx, fy } => {
                    match plan.runs.last_mut() {
                        Some(r) if r.out + r.len == i => r.len += 1,
                        _ => plan.runs.push(Run { out: i, len: 1, at: plan.base.len() as u32 }),
                    }
                    plan.base.push(base);
                    plan.fx.push(fx);
                    plan.fy.push(fy);
                }
                Tap::Edge { x0, y0, fx, fy } => plan.edges.push(EdgeTap { out: i, x0, y0, fx, fy }),
                Tap::Border => {}
            }
        }
        let mut chunks = Vec::new();
        for r in plan.runs.iter().filter(|r| r.len >= 16) {
            run_chunks(r, &plan.base, src_width, src_height, &mut chunks);
        }
        plan.chunks = chunks;
        plan
    }

    /// Output size (width, height).
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Per source row, the columns `[x0, x1)` that [`RemapPlan::apply`] reads (`x0 == x1`: none):
    /// a source whose other pixels are never read needs only these.
    pub fn source_spans(&self) -> Spans {
        let (sw, sh) = (self.src.0 as i64, self.src.1 as i64);
        let mut spans = vec![(u32::MAX, 0u32); self.src.1];
        let mut mark = |x: i64, y: i64| {
            if x >= 0 && y >= 0 && x < sw && y < sh {
                let s = &mut spans[y as usize];
                s.0 = s.0.min(x as u32);
                s.1 = s.1.max(x as u32 + 1);
            }
        };
        let inside = self.base.iter().map(|&b| ((b as i64) % sw, (b as i64) / sw));
        let edges = self.edges.iter().map(|e| (e.x0 as i64, e.y0 as i64));
        for (x0, y0) in inside.chain(edges) {
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                mark(x0 + dx, y0 + dy);
            }
        }
        spans.into_iter().map(|(a, b)| if a >= b { (0, 0) } else { (a, b) }).collect()
    }

    /// The remapped image of `src` (which must have the plan's source size); `border` fills what
    /// lies outside.
    ///
    /// # Panics
    /// If `src` is not of the plan's source size.
    pub fn apply(&self, src: &Image<u8>, border: u8) -> Image<u8> {
        let mut out = Image::new(0, 0, src.channels());
        self.apply_into(src, border, &mut out);
        out
    }

    /// As [`RemapPlan::apply`], into `out` (reshaped when it is not of the output size and the
    /// source's channels; its old contents do not matter).
    ///
    /// # Panics
    /// If `src` is not of the plan's source size.
    pub fn apply_into(&self, src: &Image<u8>, border: u8, out: &mut Image<u8>) {
        self.apply_into_at(simd::level(), src, border, out)
    }

    /// As [`RemapPlan::apply_into`] with the kernels of `level` (the widest the CPU supports up to
    /// it); every level gives the same bits.
    ///
    /// # Panics
    /// If `src` is not of the plan's source size.
    pub fn apply_into_at(&self, level: Level, src: &Image<u8>, border: u8, out: &mut Image<u8>) {
        assert_eq!(src.size(), self.src, "RemapPlan::apply: source size");
        let c = src.channels();
        if out.size() != (self.width, self.height) || out.channels() != c {
            *out = Image::new(self.width, self.height, c);
        }
        let (sw, sh) = (self.src.0 as i64, self.src.1 as i64);
        let data = src.data();
        let o = out.data_mut();
        // the border where no run writes (the edge taps are written last)
        let mut end = 0;
        for r in &self.runs {
            o[end * c..r.out as usize * c].fill(border);
            end = (r.out + r.len) as usize;
        }
        o[end * c..].fill(border);
        let row = self.src.0;
        #[cfg(target_arch = "x86_64")]
        if c == 1 && level >= Level::Avx2 && Level::Avx2.supported() {
            // SAFETY: AVX2 is supported (checked above); `src` has the plan's source size (asserted
            // above) and `o` the output size, which is what the chunks were built for.
            unsafe { simd_x86::chunks_avx2(data, row, &self.base, &self.fx, &self.fy, &self.chunks, o) };
        }
        for r in &self.runs {
            let (at, len) = (r.at as usize, r.len as usize);
            let (base, fx, fy) = (&self.base[at..at + len], &self.fx[at..at + len], &self.fy[at..at + len]);
            if c == 1 {
                #[cfg(target_arch = "x86_64")]
                if len >= 16 && level >= Level::Avx2 && Level::Avx2.supported() {
                    continue; // done by the chunks
                }
                inside_run_at(level, data, row, base, fx, fy, &mut o[r.out as usize..r.out as usize + len]);
                continue;
            }
            for (j, ((&b, &fx), &fy)) in base.iter().zip(fx).zip(fy).enumerate() {
                let i = r.out as usize + j;
                for k in 0..c {
                    let b = b as usize * c + k;
                    let below = b + row * c;
                    o[i * c + k] = lerp(
                        data[b] as f32,
                        data[b + c] as f32,
                        data[below] as f32,
                        data[below + c] as f32,
                        fx,
                        fy,
                    );
                }
            }
        }
        let fetch = |x: i64, y: i64, k: usize| -> f32 {
            if x >= 0 && y >= 0 && x < sw && y < sh {
                data[((y * sw + x) as usize) * c + k] as f32
            } else {
                border as f32
            }
        };
        for e in &self.edges {
            let (x0, y0) = (e.x0 as i64, e.y0 as i64);
            for k in 0..c {
                let (a, b) = (fetch(x0, y0, k), fetch(x0 + 1, y0, k));
                let (cc, dd) = (fetch(x0, y0 + 1, k), fetch(x0 + 1, y0 + 1, k));
                o[e.out as usize * c + k] = lerp(a, b, cc, dd, e.fx, e.fy);
            }
        }
    }
}

/// The bilinear blend of the four neighbours `a b / c d`, rounded.
#[inline(always)]
fn lerp(a: f32, b: f32, c: f32, d: f32, fx: f32, fy: f32) -> u8 {
    let top = a + (b - a) * fx;
    let bot = c + (d - c) * fx;
    round_u8(top + (bot - top) * fy)
}

/// One run of inside taps of a grey source (row stride `row`) into `out`, at `level`.
fn inside_run_at(
    level: Level,
    data: &[u8],
    row: usize,
    base: &[u32],
    fx: &[f32],
    fy: &[f32],
    out: &mut [u8],
) {
    #[cfg(target_arch = "x86_64")]
    if level >= Level::Avx2 && Level::Avx2.supported() {
        // SAFETY: AVX2 is supported (checked above); the plan's inside taps read 4 bytes at
        // `base` and at `base + row`, all inside `data` (`classify`), and the slices have one
        // entry per output pixel.
        unsafe { simd_x86::inside_run_avx2(data, row, base, fx, fy, out) };
        return;
    }
    let _ = level;
    inside_run_portable(data, row, base, fx, fy, out);
}

/// The portable body of [`inside_run_at`].
fn inside_run_portable(data: &[u8], row: usize, base: &[u32], fx: &[f32], fy: &[f32], out: &mut [u8]) {
    for (((o, &b), &fx), &fy) in out.iter_mut().zip(base).zip(fx).zip(fy) {
        let b = b as usize;
        let (a, bb) = (data[b] as f32, data[b + 1] as f32);
        let (cc, dd) = (data[b + row] as f32, data[b + row + 1] as f32);
        *o = lerp(a, bb, cc, dd, fx, fy);
    }
}

#[cfg(target_arch = "x86_64")]
mod simd_x86 {
    //! The AVX2 body of the grey remap's inside runs: 8 pixels per vector, the two bytes of each
    //! neighbour row fetched by one 32-bit gather, the arithmetic of [`super::lerp`] lane by lane.
    use std::arch::x86_64::*;

    /// 8 output values (0..=255 in i32 lanes, before the caller's packs) of the taps at
    /// `i ..< i + 8`.
    ///
    /// # Safety
    /// AVX2; `i + 8 <= base.len()` (and `fx`, `fy`); 4 bytes at `data + base[k]` and at
    /// `data + base[k] + row` readable for every lane.
    #[inline(always)]
    unsafe fn eight(data: *const u8, row: usize, base: &[u32], fx: &[f32], fy: &[f32], i: usize) -> __m256i {
        // SAFETY: the caller's contract (AVX2, `i + 8` entries, 4 readable bytes per gather).
        unsafe {
            let b = _mm256_loadu_si256(base.as_ptr().add(i) as *const __m256i);
            let top = _mm256_i32gather_epi32::<1>(data as *const i32, b);
            let bot = _mm256_i32gather_epi32::<1>(data.add(row) as *const i32, b);
            let m = _mm256_set1_epi32(0xff);
            let a = _mm256_cvtepi32_ps(_mm256_and_si256(top, m));
            let bb = _mm256_cvtepi32_ps(_mm256_and_si256(_mm256_srli_epi32::<8>(top), m));
            let c = _mm256_cvtepi32_ps(_mm256_and_si256(bot, m));
            let d = _mm256_cvtepi32_ps(_mm256_and_si256(_mm256_srli_epi32::<8>(bot), m));
            blend(a, bb, c, d, fx, fy, i)
        }
    }

    /// [`super::lerp`] of 8 lanes of neighbours `a b / c d` with the fractions at `i ..< i + 8`:
    /// the values 0..=255 in i32 lanes, before the caller's packs.
    ///
    /// # Safety
    /// AVX2; `i + 8 <= fx.len()` and `fy.len()`.
    #[inline(always)]
    unsafe fn blend(
        a: __m256,
        bb: __m256,
        c: __m256,
        d: __m256,
        fx: &[f32],
        fy: &[f32],
        i: usize,
    ) -> __m256i {
        // SAFETY: the caller's contract (AVX2, `i + 8` entries).
        unsafe {
            let fx = _mm256_loadu_ps(fx.as_ptr().add(i));
            let fy = _mm256_loadu_ps(fy.as_ptr().add(i));
            let t = _mm256_add_ps(a, _mm256_mul_ps(_mm256_sub_ps(bb, a), fx));
            let u = _mm256_add_ps(c, _mm256_mul_ps(_mm256_sub_ps(d, c), fx));
            let v = _mm256_add_ps(t, _mm256_mul_ps(_mm256_sub_ps(u, t), fy));
            // round_u8 without its clamp and its test for −0.5: neighbours in 0..=255 and fractions
            // in [0, 1] keep t and u in [0, 255] (|round((b − a)·fx)| ≤ |b − a|, the sums stay
            // between the neighbours) and v within 2⁻²³·255 of [0, 255], where the clamp changes
            // nothing and the fraction v − trunc(v) is never ≤ −0.5; truncate, compare the exact
            // fraction (the pack saturates to 0..=255)
            let ti = _mm256_cvttps_epi32(v);
            let f = _mm256_sub_ps(v, _mm256_cvtepi32_ps(ti));
            let up = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GE_OQ>(f, _mm256_set1_ps(0.5)));
            // the mask is −1 where true
            _mm256_sub_epi32(ti, up)
        }
    }

    /// Bytes 0..8 (`HI` false) or 8..16 (`HI` true) of `v` as 8 f32 lanes.
    #[inline(always)]
    unsafe fn widen<const HI: bool>(v: __m128i) -> __m256 {
        // SAFETY: register operations only; the caller runs with AVX2.
        unsafe {
            let v = if HI { _mm_unpackhi_epi64(v, v) } else { v };
            _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(v))
        }
    }

    /// Bytes `i` of `u` where `sel` is 0, of `v` where it is 0xff.
    #[inline(always)]
    unsafe fn pick(u: __m128i, v: __m128i, i: __m128i, sel: __m128i) -> __m128i {
        // SAFETY: register operations only; the caller runs with AVX2.
        unsafe { _mm_blendv_epi8(_mm_shuffle_epi8(u, i), _mm_shuffle_epi8(v, i), sel) }
    }

    /// Two 8-lane results of [`eight`] or [`blend`] as 16 bytes at `out`.
    ///
    /// # Safety
    /// AVX2; 16 bytes writable at `out`.
    #[inline(always)]
    unsafe fn store16(r0: __m256i, r1: __m256i, out: *mut u8) {
        // SAFETY: the caller's contract.
        unsafe {
            // u16 lanes r0[0..4] r1[0..4] | r0[4..8] r1[4..8] → in order, then to bytes
            let w = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packus_epi32(r0, r1));
            let b = _mm_packus_epi16(_mm256_castsi256_si128(w), _mm256_extracti128_si256::<1>(w));
            _mm_storeu_si128(out as *mut __m128i, b);
        }
    }

    /// The plan's chunks (see [`super::Chunk`]) into `out`: a shuffle chunk from three (or two)
    /// 16-byte row loads, a gather chunk as [`inside_run_avx2`] does; the same arithmetic per pixel
    /// as [`super::inside_run_portable`].
    ///
    /// # Safety
    /// AVX2; `data` a grey source of row stride `row` and `out` the output that the plan holding
    /// `base`, `fx`, `fy` and `chunks` was built for (every chunk's entries, its output pixels and
    /// its loads, or its gathers' 4 bytes, lie inside them).
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn chunks_avx2(
        data: &[u8],
        row: usize,
        base: &[u32],
        fx: &[f32],
        fy: &[f32],
        chunks: &[super::Chunk],
        out: &mut [u8],
    ) {
        let p = data.as_ptr();
        let one = _mm_set1_epi8(1);
        for ch in chunks {
            let (at, o) = (ch.at as usize, ch.out as usize);
            debug_assert!(at + 16 <= base.len() && o + 16 <= out.len());
            // SAFETY: AVX2 (target feature); the chunk's entries `at ..< at + 16`, output pixels
            // `o ..< o + 16` and source bytes (16 from `src` in each row read, or 4 per gather)
            // lie inside the slices (the caller's contract, `Chunk::new`).
            unsafe {
                let (r0, r1) = if ch.src == super::Chunk::GATHER {
                    (eight(p, row, base, fx, fy, at), eight(p, row, base, fx, fy, at + 8))
                } else {
                    let s = p.add(ch.src as usize);
                    let idx = _mm_loadu_si128(ch.idx.as_ptr() as *const __m128i);
                    let idx1 = _mm_add_epi8(idx, one);
                    let l0 = _mm_loadu_si128(s as *const __m128i);
                    let l1 = _mm_loadu_si128(s.add(row) as *const __m128i);
                    let (a, b, c, d) = if ch.two_rows {
                        let sel = _mm_loadu_si128(ch.sel.as_ptr() as *const __m128i);
                        let l2 = _mm_loadu_si128(s.add(2 * row) as *const __m128i);
                        (
                            pick(l0, l1, idx, sel),
                            pick(l0, l1, idx1, sel),
                            pick(l1, l2, idx, sel),
                            pick(l1, l2, idx1, sel),
                        )
                    } else {
                        (
                            _mm_shuffle_epi8(l0, idx),
                            _mm_shuffle_epi8(l0, idx1),
                            _mm_shuffle_epi8(l1, idx),
                            _mm_shuffle_epi8(l1, idx1),
                        )
                    };
                    (
                        blend(
                            widen::<false>(a),
                            widen::<false>(b),
                            widen::<false>(c),
                            widen::<false>(d),
                            fx,
                            fy,
                            at,
                        ),
                        blend(
                            widen::<true>(a),
                            widen::<true>(b),
                            widen::<true>(c),
                            widen::<true>(d),
                            fx,
                            fy,
                            at + 8,
                        ),
                    )
                };
                store16(r0, r1, out.as_mut_ptr().add(o));
            }
        }
    }

    /// [`super::inside_run_portable`] with AVX2.
    ///
    /// # Safety
    /// AVX2; `base`, `fx`, `fy` and `out` of one length; 4 bytes at `base[k]` and `base[k] + row`
    /// inside `data` for every `k`.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn inside_run_avx2(
        data: &[u8],
        row: usize,
        base: &[u32],
        fx: &[f32],
        fy: &[f32],
        out: &mut [u8],
    ) {
        let n = out.len();
        debug_assert!(base.len() == n && fx.len() == n && fy.len() == n);
        let p = data.as_ptr();
        let mut i = 0;
        while i + 16 <= n {
            // SAFETY: AVX2 (target feature); `i + 16 <= n` entries; the gathers' bytes are inside
            // `data` (the caller's contract); the store writes `out[i .. i + 16]`.
            unsafe {
                let r0 = eight(p, row, base, fx, fy, i);
                let r1 = eight(p, row, base, fx, fy, i + 8);
                store16(r0, r1, out.as_mut_ptr().add(i));
            }
            i += 16;
        }
        super::inside_run_portable(data, row, &base[i..], &fx[i..], &fy[i..], &mut out[i..]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_u8_is_round_then_clamp() {
        let mut v = -3.0f32;
        while v < 260.0 {
            for x in [v, v.next_up(), v.next_down(), v + 0.5, (v + 0.5).next_down(), (v + 0.5).next_up()] {
                assert_eq!(round_u8(x), x.round().clamp(0.0, 255.0) as u8, "{x}");
            }
            v += 0.123;
        }
        for x in [0.49999997f32, 254.5, 255.49998, 1e9, -1e9, -0.0] {
            assert_eq!(round_u8(x), x.round().clamp(0.0, 255.0) as u8, "{x}");
        }
    }

    /// The remap as it was computed per frame before plans (floor and libm rounding per pixel).
    fn reference_remap(src: &Image<u8>, map: &RemapTable, border: u8) -> Image<u8> {
        let c = src.channels();
        let (sw, sh) = (src.width() as i64, src.height() as i64);
        let mut out = Image::<u8>::new(map.width, map.height, c);
        let data = src.data();
        let o = out.data_mut();
        let fetch = |x: i64, y: i64, k: usize| -> f32 {
            if x >= 0 && y >= 0 && x < sw && y < sh {
                data[((y * sw + x) as usize) * c + k] as f32
            } else {
                border as f32
            }
        };
        for i in 0..map.width * map.height {
            let (mx, my) = (map.map_x[i], map.map_y[i]);
            if !(mx.is_finite() && my.is_finite())
                || mx < -1.0
                || my < -1.0
                || mx > sw as f32
                || my > sh as f32
            {
                for k in 0..c {
                    o[i * c + k] = border;
                }
                continue;
            }
            let x0 = mx.floor();
            let y0 = my.floor();
            let (fx, fy) = (mx - x0, my - y0);
            let (x0, y0) = (x0 as i64, y0 as i64);
            let inside = x0 >= 0 && y0 >= 0 && x0 + 1 < sw && y0 + 1 < sh;
            for k in 0..c {
                let (a, b, cc, dd) = if inside {
                    let base = ((y0 * sw + x0) as usize) * c + k;
                    let below = base + (sw as usize) * c;
                    (data[base] as f32, data[base + c] as f32, data[below] as f32, data[below + c] as f32)
                } else {
                    (fetch(x0, y0, k), fetch(x0 + 1, y0, k), fetch(x0, y0 + 1, k), fetch(x0 + 1, y0 + 1, k))
                };
                let top = a + (b - a) * fx;
                let bot = cc + (dd - cc) * fx;
                let v = top + (bot - top) * fy;
                o[i * c + k] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
        out
    }

    #[test]
    fn plans_give_the_per_frame_remap_bits() {
        let mut next = crate::test_rng::xorshift(0x1234_5678_9abc_def0u64);
        for (c, (sw, sh), (w, h)) in
            [(1usize, (37usize, 23usize), (41usize, 29usize)), (3, (16, 9), (20, 12))]
        {
            let src = Image::from_vec(sw, sh, c, (0..sw * sh * c).map(|_| next() as u8).collect()).unwrap();
            let n = w * h;
            // source coordinates over and beyond the image, some exactly on pixels, some not finite
            let coord = |r: u64, size: usize| -> f32 {
                match r % 13 {
                    0 => f32::NAN,
                    1 => (r % (size as u64 + 3)) as f32 - 1.5,
                    2 => (r % (size as u64 + 1)) as f32,
                    _ => (r % 100_000) as f32 / 100_000.0 * (size as f32 + 3.0) - 1.5,
                }
            };
            let map = RemapTable {
                width: w,
                height: h,
                map_x: (0..n).map(|_| coord(next(), sw)).collect(),
                map_y: (0..n).map(|_| coord(next(), sh)).collect(),
            };
            let plan = RemapPlan::new(&map, sw, sh);
            for border in [0u8, 77] {
                let want = reference_remap(&src, &map, border);
                assert_eq!(plan.apply(&src, border), want, "c {c} border {border}");
                for level in simd::levels() {
                    // a reused output of another shape and stale contents
                    let mut out = Image::filled(3, 2, 1, 9u8);
                    plan.apply_into_at(level, &src, border, &mut out);
                    assert_eq!(out, want, "c {c} border {border} level {level}");
                    plan.apply_into_at(level, &src, border, &mut out);
                    assert_eq!(out, want, "c {c} border {border} level {level}, reused");
                }
            }
            // the spans hold every pixel the plan reads: anything outside them does not matter
            let spans = plan.source_spans();
            let mut scrambled = src.clone();
            assert_eq!(spans.len(), sh);
            for (y, &(a, b)) in spans.iter().enumerate() {
                for x in 0..sw {
                    if !(a as usize..b as usize).contains(&x) {
                        for k in 0..c {
                            scrambled.set(x, y, k, 255 - src.get(x, y, k));
                        }
                    }
                }
            }
            assert_eq!(
                plan.apply(&scrambled, 5),
                plan.apply(&src, 5),
                "c {c}: a pixel outside the spans was read"
            );
        }
    }

    /// Smooth maps (long runs of inside taps, what the vector code takes 16 at a time) over the
    /// whole source and past its edges, the last rows and columns included: every level gives the
    /// per-frame remap's bits.
    #[test]
    fn long_runs_give_the_per_frame_remap_bits_at_every_level() {
        let mut next = crate::test_rng::xorshift(0x0bad_cafe_f00d_1234u64);
        for ((sw, sh), (w, h)) in
            [((64usize, 40usize), (83usize, 47usize)), ((17, 5), (40, 9)), ((4, 2), (33, 3))]
        {
            let src = Image::from_vec(sw, sh, 1, (0..sw * sh).map(|_| next() as u8).collect()).unwrap();
            for trial in 0..6 {
                // a scaled, rotated, shifted grid with a little jitter; some trials exactly on pixels
                let (s, a) = (0.6 + 0.15 * trial as f32, 0.03 * trial as f32 - 0.07);
                let jitter = if trial % 3 == 0 { 0.0 } else { 0.2 };
                let (mut map_x, mut map_y) = (Vec::new(), Vec::new());
                for y in 0..h {
                    for x in 0..w {
                        let (u, v) = (x as f32 - 4.0, y as f32 - 2.0);
                        let jx = jitter * ((next() % 1000) as f32 / 1000.0 - 0.5);
                        let jy = jitter * ((next() % 1000) as f32 / 1000.0 - 0.5);
                        map_x.push(s * (u * a.cos() - v * a.sin()) + jx);
                        map_y.push(s * (u * a.sin() + v * a.cos()) * sh as f32 / sw as f32 * 2.0 + jy);
                    }
                }
                let map = RemapTable { width: w, height: h, map_x, map_y };
                let plan = RemapPlan::new(&map, sw, sh);
                let longest = plan.runs.iter().map(|r| r.len).max().unwrap_or(0);
                assert!(sw < 64 || longest >= 16, "{sw}x{sh} trial {trial}: no long run ({longest})");
                for border in [0u8, 200] {
                    let want = reference_remap(&src, &map, border);
                    for level in simd::levels() {
                        let mut out = Image::new(0, 0, 1);
                        plan.apply_into_at(level, &src, border, &mut out);
                        assert_eq!(out, want, "{sw}x{sh} trial {trial} border {border} level {level}");
                    }
                }
            }
        }
    }

    /// Smooth, slanted and curved maps like a rectification's (rows crossing source rows within a
    /// chunk, runs of every length, up to the source's last rows): the chunks take every kind
    /// (one row, two rows, gathered, overlapping the run's end) and every level gives the
    /// per-frame remap's bits.
    #[test]
    fn shuffle_chunks_give_the_per_frame_remap_bits() {
        let mut next = crate::test_rng::xorshift(0x5eed_1e55_c0de_0042u64);
        let (mut one, mut two, mut gathered, mut overlapping) = (0, 0, 0, 0);
        for ((sw, sh), (w, h)) in
            [((96usize, 48usize), (101usize, 50usize)), ((40, 17), (53, 19)), ((16, 3), (37, 4))]
        {
            let noise = Image::from_vec(sw, sh, 1, (0..sw * sh).map(|_| next() as u8).collect()).unwrap();
            // only 0 and 255: the blends' extremes
            let stark =
                Image::from_vec(sw, sh, 1, (0..sw * sh).map(|_| (next() & 1) as u8 * 255).collect()).unwrap();
            for (trial, src) in (0..16).map(|t| (t % 8, if t < 8 { &noise } else { &stark })) {
                let (scale, slope, bend) =
                    (0.7 + 0.1 * trial as f32, 0.04 * trial as f32 - 0.12, 0.002 * trial as f32);
                let (mut map_x, mut map_y) = (Vec::new(), Vec::new());
                for y in 0..h {
                    for x in 0..w {
                        let u = x as f32 * scale - 3.0 + if trial == 7 { 1.9 * (x % 5) as f32 } else { 0.0 };
                        let c = x as f32 - w as f32 / 2.0;
                        map_x.push(u);
                        map_y.push(y as f32 * sh as f32 / h as f32 + slope * c + bend * c * c - 1.0);
                    }
                }
                let map = RemapTable { width: w, height: h, map_x, map_y };
                let plan = RemapPlan::new(&map, sw, sh);
                for ch in &plan.chunks {
                    match (ch.src == Chunk::GATHER, ch.two_rows) {
                        (true, _) => gathered += 1,
                        (false, false) => one += 1,
                        (false, true) => two += 1,
                    }
                }
                overlapping += plan.runs.iter().filter(|r| r.len > 16 && r.len % 16 != 0).count();
                for border in [0u8, 131] {
                    let want = reference_remap(src, &map, border);
                    for level in simd::levels() {
                        let mut out = Image::filled(w, h, 1, 3u8);
                        plan.apply_into_at(level, src, border, &mut out);
                        assert_eq!(out, want, "{sw}x{sh} trial {trial} border {border} level {level}");
                    }
                }
            }
        }
        assert!(
            one > 0 && two > 0 && gathered > 0 && overlapping > 0,
            "{one} {two} {gathered} {overlapping}"
        );
    }

    /// The plan's taps: the inside ones end where the lower row's 4-byte read would pass the
    /// source's last byte (those are edge taps, same bits), and nothing else changes kind.
    #[test]
    fn inside_taps_never_read_past_the_source() {
        let (sw, sh) = (10i64, 6i64);
        for (mx, my, inside) in [
            (5.5f32, 4.5f32, true),
            (6.0, 4.0, true),
            (6.5, 4.2, true),
            (7.2, 4.5, false),
            (8.2, 4.9, false),
            (7.0, 3.0, true),
            (6.9, 3.9, true),
            (0.0, 0.0, true),
        ] {
            let t = classify(mx, my, sw, sh);
            assert_eq!(matches!(t, Tap::Inside { .. }), inside, "{mx} {my}: {t:?}");
            if let Tap::Inside { base, .. } = t {
                assert!(base as i64 + sw + 3 < sw * sh);
            }
        }
    }
}
