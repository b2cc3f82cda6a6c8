//! Sensors: a [`Sensor`] turns the world seen from a robot base pose into an observation.
//!
//! Every sensor is mounted on the robot base: its `mount` is `base_from_sensor` (e.g. from
//! `robots` forward kinematics of a URDF link, via [`crate::robot_body::pose_from_affine`]), and
//! [`Sensor::sense`] takes `world_from_base`. Cameras use the OpenCV optical frame (x right, y
//! down, z forward); range beams point along the mount's +x, fanned about its +z.
//!
//! | sensor | output |
//! |---|---|
//! | [`RgbCamera`] | [`RgbImage`]: `width × height × 3` u8, linear RGB, lens distortion and pixel noise as configured |
//! | [`DepthCamera`] | [`DepthImage`]: `width × height × 1` f32, optical-axis depth Z (m), +∞ where nothing is hit |
//! | [`StereoCamera`] | `Image<f32>`: `(u1 − u0) × (v1 − v0) × 1`, Z = f·T/d (m) of the rectified left view's window `[u0, u1) × [v0, v1)`, NaN where the match is invalid |
//! | [`RangeSensor`] | `Vec<f32>`: one range (m) per beam, in `[render::NEAR, max_range]`, `max_range` when nothing is hit |
//! | [`IrSensor`] | `Vec<f32>`: one response per beam in `[0, 1]` ([`ir_response`]) |
//! | [`ColumnCells`] | `Vec<f32>`: the mean depth (m) of each column cell of a depth sensor's image under an [`InvalidPixels`] rule, clamped to `[0, max]` |
//!
//! Sensors are immutable (`&self`): the randomness of a frame (pixel noise) comes from
//! [`Surroundings::noise_seed`], so that an environment keeps its own random stream.

use crate::camera::CameraModel;
use crate::error::SimError;
use crate::render::{DepthImage, RenderSettings, Renderer, RgbImage};
use crate::world::World;
use glam::{DVec3, Quat, Vec3};
use parry3d::math::Pose;
use std::sync::Arc;
use stereo_vision::depth::CellQuantiser;
use stereo_vision::rig::RectifyScratch;
use stereo_vision::{Camera, Distortion, Image, Intrinsics, RectifiedPair, StereoBm, StereoRig};

/// What sensors see: the world's geometry (ray casts), its renderer (images) and the frame's key
/// for pixel noise.
#[derive(Clone, Copy)]
pub struct Surroundings<'a> {
    pub world: &'a World,
    pub renderer: &'a Renderer,
    /// Key of this frame's pixel noise (a new one per frame gives fresh noise).
    pub noise_seed: u64,
}

/// A sensor: the observation of the world from a robot base at `base` (`world_from_base`).
pub trait Sensor {
    /// The observation (see the module table for units and shapes).
    type Output;
    fn sense(&self, at: &Surroundings, base: &Pose) -> Result<Self::Output, SimError>;
}

impl<S: Sensor + ?Sized> Sensor for Arc<S> {
    type Output = S::Output;
    fn sense(&self, at: &Surroundings, base: &Pose) -> Result<S::Output, SimError> {
        (**self).sense(at, base)
    }
}

impl<S: Sensor + ?Sized> Sensor for Box<S> {
    type Output = S::Output;
    fn sense(&self, at: &Surroundings, base: &Pose) -> Result<S::Output, SimError> {
        (**self).sense(at, base)
    }
}

/// A colour camera: renders an 8-bit RGB image through its lens.
///
/// Output: [`RgbImage`], `width × height × 3` u8, linear RGB, with the camera's distortion and
/// Gaussian-like pixel noise of σ `noise_sigma` levels keyed by the frame's noise seed.
#[derive(Debug, Clone)]
pub struct RgbCamera {
    pub model: CameraModel,
    /// `base_from_optical`.
    pub mount: Pose,
    /// Pixel noise σ (8-bit levels, 0 = none).
    pub noise_sigma: f32,
    /// Split rendering rows over rayon threads.
    pub parallel: bool,
}

impl RgbCamera {
    pub fn new(camera: Camera, mount: Pose, noise_sigma: f32, parallel: bool) -> Self {
        RgbCamera { model: CameraModel::new(camera), mount, noise_sigma, parallel }
    }
    /// `world_from_optical` for the base at `base`.
    pub fn pose(&self, base: &Pose) -> Pose {
        *base * self.mount
    }
    /// The image with noise keyed by `noise_seed`.
    pub fn render(&self, renderer: &Renderer, base: &Pose, noise_seed: u64) -> RgbImage {
        let s = RenderSettings { noise_sigma: self.noise_sigma, noise_seed, parallel: self.parallel };
        renderer.render_rgb(&self.model, &self.pose(base), &s)
    }
    /// As [`RgbCamera::render`], but only the pixels in each row's columns `spans[row]` (see
    /// [`Renderer::render_spans`]); the others are black.
    pub fn render_spans(
        &self,
        renderer: &Renderer,
        base: &Pose,
        noise_seed: u64,
        spans: &[(u32, u32)],
    ) -> RgbImage {
        let mut img = crate::render::rgb_image(self.model.width(), self.model.height());
        self.render_spans_into(renderer, base, noise_seed, spans, &mut img);
        img
    }
    /// As [`RgbCamera::render_spans`], into `img` (replaced when it is not of the camera's size);
    /// the pixels outside the spans keep what they held.
    pub fn render_spans_into(
        &self,
        renderer: &Renderer,
        base: &Pose,
        noise_seed: u64,
        spans: &[(u32, u32)],
        img: &mut RgbImage,
    ) {
        let s = RenderSettings { noise_sigma: self.noise_sigma, noise_seed, parallel: self.parallel };
        renderer.render_spans(&self.model, &self.pose(base), &s, spans, Some(img), None);
    }
}

impl Sensor for RgbCamera {
    type Output = RgbImage;
    fn sense(&self, at: &Surroundings, base: &Pose) -> Result<RgbImage, SimError> {
        Ok(self.render(at.renderer, base, at.noise_seed))
    }
}

/// A depth camera: renders ground-truth optical-axis depth.
///
/// Output: [`DepthImage`], `width × height × 1` f32, depth Z along the optical axis (m, not the
/// ray length), +∞ where nothing is hit; no noise.
#[derive(Debug, Clone)]
pub struct DepthCamera {
    pub model: CameraModel,
    /// `base_from_optical`.
    pub mount: Pose,
    /// Split rendering rows over rayon threads.
    pub parallel: bool,
}

impl DepthCamera {
    pub fn new(camera: Camera, mount: Pose, parallel: bool) -> Self {
        DepthCamera { model: CameraModel::new(camera), mount, parallel }
    }
    /// `world_from_optical` for the base at `base`.
    pub fn pose(&self, base: &Pose) -> Pose {
        *base * self.mount
    }
}

impl Sensor for DepthCamera {
    type Output = DepthImage;
    fn sense(&self, at: &Surroundings, base: &Pose) -> Result<DepthImage, SimError> {
        Ok(at.renderer.render_depth(&self.model, &self.pose(base), self.parallel))
    }
}

/// Noise key of the right eye, derived from the frame's key.
const RIGHT_EYE_KEY: u64 = 0x9e37_79b9_7f4a_7c15;

/// A stereo rig: both eyes rendered (RGB, lens distortion, pixel noise), then stereo-vision's
/// undistort, rectify and StereoBM, then Z = f·T/d, restricted to a window `[u0, u1) × [v0, v1)`
/// of the rectified left view (e.g. the part both eyes see, without the matcher's margins).
///
/// Output: `Image<f32>`, `(u1 − u0) × (v1 − v0) × 1`, Z (m) in the rectified left frame,
/// NaN where block matching gives no valid disparity. [`StereoCamera::rectified_view`] is the
/// camera whose ground-truth depth matches it pixel for pixel.
#[derive(Debug, Clone)]
pub struct StereoCamera {
    pub left: RgbCamera,
    pub right: RgbCamera,
    rig: StereoRig,
    /// The rig whose left rectification computes only the columns the matcher reads
    /// ([`StereoBm::left_columns_read`]): what the observation runs (the same disparities).
    matched: StereoRig,
    bm: StereoBm,
    columns: (usize, usize),
    rows: (usize, usize),
    /// Per row of each eye's image, the columns `matched`'s rectification reads (left, right):
    /// the observation renders only these.
    spans: (stereo_vision::Spans, stereo_vision::Spans),
    /// The observation's images, reused from step to step.
    scratch: Scratch,
}

/// The images of one stereo observation, kept between steps so that a step allocates no large
/// image but its output. Pixels outside the spans are never read, so what they hold from an
/// earlier step does not matter.
#[derive(Default)]
struct StereoBuffers {
    eyes: (RgbImage, RgbImage),
    grey: RectifyScratch,
    rectified: RectifiedPair,
}

/// [`StereoBuffers`] behind a lock: the sensor stays `&self` and `Sync`; a call that finds them
/// in use (another thread observing with the same sensor) uses fresh ones. A clone starts empty.
#[derive(Default)]
struct Scratch(std::sync::Mutex<StereoBuffers>);

impl std::fmt::Debug for Scratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Scratch(..)") // images of the last step, not the sensor's settings
    }
}

impl Clone for Scratch {
    fn clone(&self) -> Self {
        Scratch::default()
    }
}

/// Every intermediate image of one stereo observation (for figures and debugging).
#[derive(Debug, Clone)]
pub struct StereoCapture {
    pub left: RgbImage,
    pub right: RgbImage,
    /// Rectified grey pair.
    pub rectified: RectifiedPair,
    /// Disparity in pixels (NaN invalid), rectified left frame, full width.
    pub disparity: Image<f32>,
    /// The sensor's output: depth (m) of the window `[u0, u1) × [v0, v1)`.
    pub depth: Image<f32>,
}

/// The columns `[u0, u1)` of the rectified left image whose rays both eyes see at 30, 50 and 70 %
/// of the image height; `None` when the eyes share no column.
pub fn overlap_columns(rig: &StereoRig) -> Option<(usize, usize)> {
    let p1 = rig.rect.p1;
    let (rw, rh) = rig.rect.size;
    let (rfx, rfy, rcx, rcy) = (p1[0][0], p1[1][1], p1[0][2], p1[1][2]);
    let (r1, r2) = (rig.rect.r1, rig.rect.r2); // p_rect = R1 · p_left
    let in_image = |cam: &Camera, p: DVec3| -> bool {
        cam.project(p).is_some_and(|px| {
            px.x >= 0.0 && px.y >= 0.0 && px.x <= (cam.width - 1) as f64 && px.y <= (cam.height - 1) as f64
        })
    };
    let mut u0 = None;
    let mut u1 = 0usize;
    for u in 0..rw {
        let ok = [0.3, 0.5, 0.7].iter().all(|fr| {
            let v = fr * (rh as f64 - 1.0);
            let d = DVec3::new((u as f64 - rcx) / rfx, (v - rcy) / rfy, 1.0);
            in_image(&rig.left, r1.transpose() * d) && in_image(&rig.right, r2.transpose() * d)
        });
        if ok {
            if u0.is_none() {
                u0 = Some(u);
            }
            u1 = u + 1;
        }
    }
    u0.map(|u0| (u0, u1))
}

impl StereoCamera {
    /// A stereo sensor from its two eyes (mounts `base_from_optical`), the rig built from the same
    /// cameras and mounts, a matcher, and the rectified window (columns `[u0, u1)`, rows
    /// `[v0, v1)`) it reports.
    pub fn new(
        left: RgbCamera,
        right: RgbCamera,
        rig: StereoRig,
        bm: StereoBm,
        columns: (usize, usize),
        rows: (usize, usize),
    ) -> Result<Self, SimError> {
        let (w, h) = rig.rect.size;
        if columns.0 >= columns.1 || columns.1 > w {
            return Err(SimError::config(
                "stereo columns",
                format!("[{}, {})", columns.0, columns.1),
                &format!("a non-empty column range within the rectified width {w}"),
            ));
        }
        if rows.0 >= rows.1 || rows.1 > h {
            return Err(SimError::config(
                "stereo rows",
                format!("[{}, {})", rows.0, rows.1),
                &format!("a non-empty row range within the rectified height {h}"),
            ));
        }
        bm.params.validate()?;
        let matched = rig.with_left_columns(bm.left_columns_read(w, h));
        let spans = matched.source_spans();
        if spans.0.len() != left.model.height() || spans.1.len() != right.model.height() {
            return Err(SimError::config(
                "stereo rig",
                format!("{}x{}", rig.left.width, rig.left.height),
                &format!("cameras of the eyes' size {}x{}", left.model.width(), left.model.height()),
            ));
        }
        Ok(StereoCamera { left, right, rig, matched, bm, columns, rows, spans, scratch: Scratch::default() })
    }
    /// The rig (eye cameras, rectification).
    pub fn rig(&self) -> &StereoRig {
        &self.rig
    }
    /// The matcher.
    pub fn bm(&self) -> &StereoBm {
        &self.bm
    }
    /// The reported columns `[u0, u1)` of the rectified left view.
    pub fn columns(&self) -> (usize, usize) {
        self.columns
    }
    /// The reported rows `[v0, v1)` of the rectified left view.
    pub fn rows(&self) -> (usize, usize) {
        self.rows
    }
    /// Per row of each eye's image, the columns the observation renders (left, right): what the
    /// rectification of the columns the matcher reads takes.
    pub fn source_spans(&self) -> &(stereo_vision::Spans, stereo_vision::Spans) {
        &self.spans
    }

    /// The rectified left camera restricted to the reported window (no distortion) and its mount
    /// `base_from_rectified`: a [`DepthCamera`] there sees, pixel for pixel, the ground truth of
    /// this sensor's output.
    pub fn rectified_view(&self) -> Result<(Camera, Pose), SimError> {
        let p1 = self.rig.rect.p1;
        let ((u0, u1), (v0, v1)) = (self.columns, self.rows);
        let k = Intrinsics { fx: p1[0][0], fy: p1[1][1], cx: p1[0][2] - u0 as f64, cy: p1[1][2] - v0 as f64 };
        let cam = Camera::new(k, Distortion::NONE, u1 - u0, v1 - v0)?;
        let r1 = self.rig.rect.r1.as_mat3();
        let mount = Pose::from_parts(
            self.left.mount.translation,
            (self.left.mount.rotation * Quat::from_mat3(&r1.transpose())).normalize(),
        );
        Ok((cam, mount))
    }

    /// Both eyes' images; the right eye's noise key is derived from `noise_seed`.
    pub fn render_eyes(&self, renderer: &Renderer, base: &Pose, noise_seed: u64) -> (RgbImage, RgbImage) {
        (
            self.left.render(renderer, base, noise_seed),
            self.right.render(renderer, base, noise_seed ^ RIGHT_EYE_KEY),
        )
    }

    /// The observation with the images in `b`: only the pixels the rectification reads are
    /// rendered and converted to grey, the left image is rectified only in the columns the
    /// matcher reads (the same disparities as whole images give), and only the reported window's
    /// depth is computed.
    fn sense_with(
        &self,
        at: &Surroundings,
        base: &Pose,
        b: &mut StereoBuffers,
    ) -> Result<Image<f32>, SimError> {
        let (l, r) = &mut b.eyes;
        self.left.render_spans_into(at.renderer, base, at.noise_seed, &self.spans.0, l);
        self.right.render_spans_into(at.renderer, base, at.noise_seed ^ RIGHT_EYE_KEY, &self.spans.1, r);
        self.matched.rectify_into(l, r, &mut b.grey, &mut b.rectified)?;
        let disp = b.rectified.disparity_bm(&self.bm)?;
        Ok(self.rig.depth_window(&disp, self.columns, self.rows)?)
    }

    /// One observation with every intermediate image.
    pub fn capture(&self, at: &Surroundings, base: &Pose) -> Result<StereoCapture, SimError> {
        let (left, right) = self.render_eyes(at.renderer, base, at.noise_seed);
        let rectified = self.rig.rectify(&left, &right)?;
        let disp = rectified.disparity_bm(&self.bm)?;
        let depth = self.rig.depth_window(&disp, self.columns, self.rows)?;
        Ok(StereoCapture { left, right, rectified, disparity: disp.to_f32(), depth })
    }
}

impl Sensor for StereoCamera {
    type Output = Image<f32>;
    fn sense(&self, at: &Surroundings, base: &Pose) -> Result<Image<f32>, SimError> {
        match self.scratch.0.try_lock() {
            Ok(mut b) => self.sense_with(at, base, &mut b),
            Err(_) => self.sense_with(at, base, &mut StereoBuffers::default()),
        }
    }
}

/// What a cell's mean makes of a pixel without a depth (NaN: no valid disparity). A pixel at +∞
/// (nothing hit, ground truth) is always far and counts as the largest distance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InvalidPixels {
    /// Counts as the matcher's near limit (`near_m`): block matching loses a pixel mainly when its
    /// disparity exceeds the search range (nearer than the limit) or its block lacks texture, and
    /// for obstacle avoidance "unmeasured" must not read as "open floor".
    #[default]
    Near,
    /// Left out of the mean (a cell in front of a near, unmatched obstacle then reports what
    /// lies around it); a cell with no valid pixel reads 0.
    Drop,
}

/// Reduces a depth sensor's image to the mean depth of each of `quantiser.cells` column cells
/// (integer boundaries `i·W/cells`, every row): finite positive pixels count as they are, +∞ as
/// `max_m`, NaN (and ≤ 0) by the [`InvalidPixels`] rule; the means are clamped to `[0, max_m]`.
///
/// Output: `Vec<f32>` of `quantiser.cells` means (m), left cell first.
#[derive(Debug, Clone)]
pub struct ColumnCells<S> {
    pub source: S,
    pub quantiser: CellQuantiser,
    /// Largest distance reported (m).
    pub max_m: f32,
    /// What an invalid pixel counts as.
    pub invalid: InvalidPixels,
    /// The depth an invalid pixel counts as under [`InvalidPixels::Near`] (m).
    pub near_m: f32,
}

impl<S: Sensor<Output = Image<f32>>> ColumnCells<S> {
    /// The cell means of a depth image (metres).
    pub fn means(&self, depth: &Image<f32>) -> Vec<f32> {
        let cells = self.quantiser.cells.max(1);
        let w = depth.width();
        if w < cells || depth.channels() != 1 {
            return vec![0.0; cells];
        }
        self.means_exact(depth).unwrap_or_else(|| self.means_in_order(depth))
    }

    /// What a pixel `v` adds to its cell's sum: a dropped pixel adds −0.0, which leaves every
    /// sum, ±0 included, as it was.
    #[inline(always)]
    fn term(&self, v: f32) -> f32 {
        cell_term(v, self.max_m, self.near_m, self.invalid == InvalidPixels::Near)
    }

    /// Whether pixel `v` counts in its cell's mean.
    #[inline(always)]
    fn kept(&self, v: f32) -> usize {
        ((v > 0.0) | (self.invalid == InvalidPixels::Near)) as usize // +∞ is > 0; NaN and ≤ 0 only when Near
    }

    /// [`ColumnCells::means`] with the sums in eight lanes per cell, when they are exact: every
    /// term is an f32 no smaller (when not zero) than the least non-zero one, `lo`, so a multiple
    /// of `lo`'s unit in the last place `g`, and a cell's sums (of at most `n` terms up to `hi`)
    /// stay below `g · 2⁵³`: then every partial sum in f64 is exact, in whatever order, and equal
    /// to the one [`ColumnCells::means_in_order`] reaches (neither ever holds −0: the sums start
    /// at +0). `None` when that does not hold (or `max_m`, `near_m` are not finite).
    fn means_exact(&self, depth: &Image<f32>) -> Option<Vec<f32>> {
        if !(self.max_m.is_finite() && self.near_m.is_finite()) {
            return None;
        }
        let cells = self.quantiser.cells.max(1);
        let (w, h) = depth.size();
        let mut sums = vec![[0f64; 8]; cells];
        let mut counts = vec![0usize; cells];
        let mut stats = [u32::MAX, 0u32];
        let mut terms = vec![0f32; w];
        let rule = (self.max_m, self.near_m, self.invalid == InvalidPixels::Near);
        lane_sums(depth.data(), w, rule, &mut terms, &mut sums, &mut counts, &mut stats);
        // the least non-zero |term| (its bits less one wrap 0 to the largest) and the largest
        let (lo, hi) = (f32::from_bits(stats[0].wrapping_add(1)), f32::from_bits(stats[1]));
        let lo = if stats[0] == u32::MAX { f32::INFINITY } else { lo };
        let cell = |c: usize| c * w / cells..(c + 1) * w / cells;
        if lo.is_finite() {
            // lo's ulp: 2^(exponent − 23), subnormals (exponent field 0) on the grid of 2^−149
            let e = ((lo.to_bits() >> 23) & 0xff).max(1) as i32 - 127;
            let g = 2f64.powi(e - 23);
            let n = (0..cells).map(|c| cell(c).len()).max().unwrap_or(0) * h;
            if n as f64 * hi as f64 * (1.0 + 1e-9) >= g * 2f64.powi(53) {
                return None;
            }
        }
        Some(
            sums.iter()
                .zip(counts)
                .map(|(s, n)| {
                    let s = s.iter().sum::<f64>(); // exact in any order
                    if n > 0 { ((s / n as f64) as f32).clamp(0.0, self.max_m) } else { 0.0 }
                })
                .collect(),
        )
    }

    /// [`ColumnCells::means`] with each cell's sum taken in pixel order (row by row).
    fn means_in_order(&self, depth: &Image<f32>) -> Vec<f32> {
        let cells = self.quantiser.cells.max(1);
        let (w, h) = depth.size();
        let mut sums = vec![(0f64, 0usize); cells];
        // First, per row and without branches (whether a pixel is valid is close to random), what
        // each pixel adds to its cell's sum. Then each cell's sum in its order.
        let term = |v: f32| self.term(v);
        let kept = |v: f32| self.kept(v);
        let mut terms = vec![0f32; w];
        for y in 0..h {
            let row = depth.row(y);
            for (t, &v) in terms.iter_mut().zip(row) {
                *t = term(v);
            }
            let cell = |c: usize| c * w / cells..(c + 1) * w / cells;
            for (c, s) in sums.iter_mut().enumerate() {
                s.1 += row[cell(c)].iter().map(|&v| kept(v)).sum::<usize>();
                for &v in &terms[cell(c)] {
                    s.0 += v as f64;
                }
            }
        }
        sums.into_iter()
            .map(|(s, n)| if n > 0 { ((s / n as f64) as f32).clamp(0.0, self.max_m) } else { 0.0 })
            .collect()
    }
}

/// [`ColumnCells::term`] of pixel `v` under `max_m`, `near_m` and whether an invalid pixel counts
/// as near (without branches: whether a pixel is valid is close to random).
#[inline(always)]
fn cell_term(v: f32, max_m: f32, near_m: f32, near: bool) -> f32 {
    let measured = (v > 0.0) & (v < f32::INFINITY);
    let far = v == f32::INFINITY;
    let d = if measured {
        v.min(max_m)
    } else if far {
        max_m
    } else {
        near_m
    };
    if measured | far | near { d } else { -0.0 }
}

simd::multiversion! {
    /// The pass of [`ColumnCells::means_exact`] over a depth image of width `w` (`data` row-major,
    /// `sums.len()` cells, the rule `(max_m, near_m, invalid counts as near)` of
    /// [`ColumnCells::term`]): each cell's terms added to its eight lanes (term `k` of a row's
    /// cell to lane `k % 8`), its kept pixels counted, and in `stats` the least of
    /// `bits(|term|) − 1` (wrapping: a zero term gives `u32::MAX`) and the largest `bits(|term|)`
    /// (the terms are finite, so the bits order as the values). `terms` holds one row.
    fn lane_sums / lane_sums_at(
        data: &[f32],
        w: usize,
        rule: (f32, f32, bool),
        terms: &mut [f32],
        sums: &mut [[f64; 8]],
        counts: &mut [usize],
        stats: &mut [u32; 2],
    ) {
        let (max_m, near_m, near) = rule;
        let cells = sums.len();
        let (mut lo, mut hi) = (stats[0], stats[1]);
        for row in data.chunks_exact(w) {
            for (t, &v) in terms.iter_mut().zip(row) {
                *t = cell_term(v, max_m, near_m, near);
                let b = t.to_bits() & 0x7fff_ffff;
                lo = lo.min(b.wrapping_sub(1));
                hi = hi.max(b);
            }
            for (c, (s, n)) in sums.iter_mut().zip(counts.iter_mut()).enumerate() {
                let cell = c * w / cells..(c + 1) * w / cells;
                *n += row[cell.clone()].iter().map(|&v| ((v > 0.0) | near) as usize).sum::<usize>();
                let mut lanes = terms[cell].chunks_exact(8);
                for t in &mut lanes {
                    for k in 0..8 {
                        s[k] += t[k] as f64;
                    }
                }
                for (k, &t) in lanes.remainder().iter().enumerate() {
                    s[k] += t as f64;
                }
            }
        }
        *stats = [lo, hi];
    }
}

impl<S: Sensor<Output = Image<f32>>> Sensor for ColumnCells<S> {
    type Output = Vec<f32>;
    fn sense(&self, at: &Surroundings, base: &Pose) -> Result<Vec<f32>, SimError> {
        Ok(self.means(&self.source.sense(at, base)?))
    }
}

/// A set of rays from one mount, by parry ray casts against the obstacles and the floor: a laser
/// range row (N beams in a fan) or an IR proximity beam.
///
/// Output: `Vec<f32>`, one range (m) per beam in `beams` order, the first hit of a solid obstacle
/// or the floor at least [`crate::render::NEAR`] away, `max_range` when nothing is nearer.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeSensor {
    /// `base_from_sensor`.
    pub mount: Pose,
    /// Unit beam directions in the sensor frame.
    pub beams: Vec<Vec3>,
    /// Readings beyond this are reported as `max_range` (m).
    pub max_range: f32,
}

impl RangeSensor {
    /// `n` beams spread evenly over `fov_deg` about the mount's +z (n = 1: straight ahead), from
    /// −fov/2 (right) to +fov/2 (left).
    pub fn laser_row(mount: Pose, n: usize, fov_deg: f32, max_range: f32) -> Self {
        let n = n.max(1);
        let fov = fov_deg.to_radians();
        let beams = (0..n)
            .map(|i| {
                let a = if n == 1 { 0.0 } else { -0.5 * fov + fov * i as f32 / (n - 1) as f32 };
                Quat::from_rotation_z(a) * Vec3::X
            })
            .collect();
        RangeSensor { mount, beams, max_range }
    }

    /// A single short beam along the mount's +x.
    pub fn ir(mount: Pose, max_range: f32) -> Self {
        RangeSensor { mount, beams: vec![Vec3::X], max_range }
    }

    /// Ranges (m) along each beam for the robot base at `base` (`world_from_base`).
    pub fn ranges(&self, world: &World, base: &Pose) -> Vec<f32> {
        let s = *base * self.mount;
        self.beams
            .iter()
            .map(|b| {
                let d = s.rotation * *b;
                world
                    .cast_ray(s.translation, d, self.max_range)
                    .map(|(t, _)| t.min(self.max_range))
                    .unwrap_or(self.max_range)
            })
            .collect()
    }
}

impl Sensor for RangeSensor {
    type Output = Vec<f32>;
    fn sense(&self, at: &Surroundings, base: &Pose) -> Result<Vec<f32>, SimError> {
        Ok(self.ranges(at.world, base))
    }
}

/// IR response of a range: 1 at or inside `saturation` m, falling as (saturation / d)² beyond it,
/// 0 at or beyond `max_range`.
pub fn ir_response(d: f32, saturation: f32, max_range: f32) -> f32 {
    if d.is_nan() || d >= max_range {
        0.0
    } else if d <= saturation {
        1.0
    } else {
        (saturation / d).powi(2)
    }
}

/// IR proximity sensors: the [`ir_response`] of each beam's range.
///
/// Output: `Vec<f32>`, one response in `[0, 1]` per beam (1 = saturated, 0 = nothing in range).
#[derive(Debug, Clone, PartialEq)]
pub struct IrSensor {
    pub beams: RangeSensor,
    /// Range (m) at and inside which the response saturates at 1.
    pub saturation: f32,
}

impl Sensor for IrSensor {
    type Output = Vec<f32>;
    fn sense(&self, at: &Surroundings, base: &Pose) -> Result<Vec<f32>, SimError> {
        let m = self.beams.max_range;
        Ok(self
            .beams
            .ranges(at.world, base)
            .into_iter()
            .map(|d| ir_response(d, self.saturation, m))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A depth source that is never asked (the tests call `means` directly).
    struct NoSource;

    impl Sensor for NoSource {
        type Output = Image<f32>;
        fn sense(&self, _: &Surroundings, _: &Pose) -> Result<Image<f32>, SimError> {
            unreachable!("the tests only take means")
        }
    }

    /// The cell means as first written: one cell after the other, a branch per pixel.
    fn reference_means(c: &ColumnCells<NoSource>, depth: &Image<f32>) -> Vec<f32> {
        let cells = c.quantiser.cells.max(1);
        let (w, h) = depth.size();
        if w < cells || depth.channels() != 1 {
            return vec![0.0; cells];
        }
        let mut sums = vec![(0f64, 0usize); cells];
        for y in 0..h {
            let row = depth.row(y);
            for (k, s) in sums.iter_mut().enumerate() {
                for &v in &row[k * w / cells..(k + 1) * w / cells] {
                    let d = if v.is_finite() && v > 0.0 {
                        v.min(c.max_m)
                    } else if v == f32::INFINITY {
                        c.max_m
                    } else {
                        match c.invalid {
                            InvalidPixels::Near => c.near_m,
                            InvalidPixels::Drop => continue,
                        }
                    };
                    s.0 += d as f64;
                    s.1 += 1;
                }
            }
        }
        sums.into_iter()
            .map(|(s, n)| if n > 0 { ((s / n as f64) as f32).clamp(0.0, c.max_m) } else { 0.0 })
            .collect()
    }

    /// Depths like the stereo sensor's (Z of a disparity, NaN, +∞) at the MiRo window's size: the
    /// eight-lane sums are taken (they are exact) and give the cell-by-cell loop's bits; a tiny
    /// depth beside large ones makes them inexact, and they are not taken.
    #[test]
    fn exact_lane_sums_give_the_cell_by_cell_bits() {
        let mut seed = 0x2468_ace0_1357_9bdfu64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        for (w, h) in [(517usize, 188usize), (64, 9), (23, 5)] {
            for trial in 0..4 {
                let data: Vec<f32> = (0..w * h)
                    .map(|_| {
                        let r = next();
                        match r % 9 {
                            0 => f32::NAN,
                            1 if trial != 3 => f32::INFINITY,
                            // Z = f·T/d of a disparity in 1/16 px
                            _ => 460.0 * 0.0616 / (((r >> 8) % 1024 + 1) as f32 / 16.0),
                        }
                    })
                    .collect();
                let mut depth = Image::from_vec(w, h, 1, data).unwrap();
                for cells in [1usize, 3, 5] {
                    for invalid in [InvalidPixels::Near, InvalidPixels::Drop] {
                        let c = ColumnCells {
                            source: NoSource,
                            quantiser: CellQuantiser { cells, ..CellQuantiser::default() },
                            max_m: if trial == 2 { 5.0 } else { 20.0 },
                            invalid,
                            near_m: 0.37,
                        };
                        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                        let want = reference_means(&c, &depth);
                        let fast = c.means_exact(&depth).expect("exact sums for stereo depths");
                        assert_eq!(
                            bits(&fast),
                            bits(&want),
                            "{w}x{h} trial {trial} cells {cells} {invalid:?}"
                        );
                        assert_eq!(bits(&c.means(&depth)), bits(&want));
                        // one tiny depth: the lanes would not be exact
                        let keep = depth.get(0, 0, 0);
                        depth.set(0, 0, 0, 1e-30);
                        assert!(c.means_exact(&depth).is_none(), "{w}x{h} trial {trial}");
                        assert_eq!(bits(&c.means(&depth)), bits(&reference_means(&c, &depth)));
                        depth.set(0, 0, 0, keep);
                    }
                }
            }
        }
    }

    /// Every cell count, both invalid-pixel rules,
    /// pixels of every kind (NaN, ±∞, ±0, negative, tiny, beyond the maximum): the first loop's bits.
    #[test]
    fn means_match_the_cell_by_cell_loop() {
        let mut seed = 0x1357_9bdf_0246_8aceu64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        for (w, h) in [(640usize, 9usize), (7, 3), (3, 1), (2, 4), (101, 13)] {
            for trial in 0..6 {
                let data: Vec<f32> = (0..w * h)
                    .map(|_| {
                        let r = next();
                        match r % 11 {
                            0 => f32::NAN,
                            1 => f32::INFINITY,
                            2 => f32::NEG_INFINITY,
                            3 => {
                                if r & 256 == 0 {
                                    0.0
                                } else {
                                    -0.0
                                }
                            }
                            4 => -(((r >> 20) % 100) as f32) * 0.01,
                            5 => 1e-30,
                            6 => 25.0 + (r >> 30) as f32 % 7.0,
                            _ => ((r >> 11) % 1_000_000) as f32 * 2.1e-5 + 0.05,
                        }
                    })
                    .collect();
                let depth = Image::from_vec(w, h, 1, data).unwrap();
                for cells in [1usize, 2, 3, 4, 5] {
                    for invalid in [InvalidPixels::Near, InvalidPixels::Drop] {
                        let c = ColumnCells {
                            source: NoSource,
                            quantiser: CellQuantiser { cells, ..CellQuantiser::default() },
                            max_m: if trial == 5 { -0.0 } else { 20.0 },
                            invalid,
                            near_m: if trial == 4 { -0.0 } else { 0.37 },
                        };
                        let (got, want) = (c.means(&depth), reference_means(&c, &depth));
                        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                        assert_eq!(
                            bits(&got),
                            bits(&want),
                            "{w}x{h} trial {trial} cells {cells} {invalid:?}"
                        );
                    }
                }
            }
        }
    }
}
