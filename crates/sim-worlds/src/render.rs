//! The fast renderer: RGB and depth from any [`CameraModel`] by analytic ray–primitive
//! intersection, with screen-tile binning.
//!
//! Per frame, each primitive's oriented bounding box is taken into the camera frame, clipped to
//! `z >= NEAR`, and its extent on the normalised image plane (x/z, y/z) bounds the tiles it can
//! cover; each tile keeps its candidate primitives sorted by their nearest possible depth, and each
//! pixel tests candidates in that order, stopping as soon as the next one cannot be nearer than the
//! hit it has. Pixels are traced eight at a time (a packet of one tile row, in AVX2 registers when
//! the CPU has them), lane by lane with the arithmetic of one ray alone, so the bits do not depend
//! on the packets or the SIMD level. Because tiles are bounded by their actual (undistorted) rays, this is conservative
//! under lens distortion too. Intersections are exact (slabs, quadrics, caps), so depths agree with
//! parry's ray casts to float precision (see `tests/renderer.rs`). The plane floor is tested first.
//!
//! Shading: Lambertian, `albedo · (ambient + Σ intensity · max(0, n·l))`, no shadows, linear RGB
//! stored as 8-bit. Eight pixels of one primitive (or the floor), or of background, are shaded
//! together: points, normals and albedos as lanes (every shape and material; in AVX2 registers
//! when the CPU has them), lane by lane with the operations of one pixel alone, so the bits do
//! not depend on the packets or the SIMD level. The portable build lights and colours in row
//! passes; with AVX2 each packet is traced, shaded (once per primitive it holds, the others'
//! lanes masked), lit, coloured, noised and packed to 8 bits in registers, with no intermediate
//! arrays.
//! Optional pixel noise is approximately Gaussian (Irwin–Hall sum of four hashed
//! uniforms per sample, from a fixed table; each row reads a window of it at an offset hashed from
//! (seed, row)), so it is identical with or without threads.
//! Surfaces are one-sided: a camera inside a primitive does not see that primitive.

use crate::camera::CameraModel;
use crate::scene::{Light, Scene, Shape};
use crate::texture::{Lanes, TextureEval};
use glam::{Mat3, Vec3};
use parry3d::math::Pose;
use rayon::prelude::*;
use stereo_vision::Image;

/// One band of rows: its index and its slices of the outputs.
type Band<'a> = (usize, Option<&'a mut [u8]>, Option<&'a mut [f32]>);

/// Whole packets of one tile row traced together before they are shaded
/// ([`Renderer::packet_rgb_avx2`]).
const PAIR: usize = 2;

/// Nearest depth rendered (m).
pub const NEAR: f32 = 1e-3;

/// An 8-bit RGB image ([`Image<u8>`] with 3 channels): row-major, 3 bytes a pixel, linear RGB.
pub type RgbImage = Image<u8>;

/// Optical-axis depth Z in metres ([`Image<f32>`] with 1 channel), row-major;
/// `f32::INFINITY` where nothing is hit.
pub type DepthImage = Image<f32>;

/// A black `width` × `height` RGB image.
pub fn rgb_image(width: usize, height: usize) -> RgbImage {
    Image::new(width, height, 3)
}

/// A `width` × `height` depth image with nothing hit (+∞ everywhere).
pub fn depth_image(width: usize, height: usize) -> DepthImage {
    Image::filled(width, height, 1, f32::INFINITY)
}

/// Per-frame options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderSettings {
    /// Standard deviation of the pixel noise, in 8-bit levels (0 = none).
    pub noise_sigma: f32,
    /// Key of the noise pattern (use a new one per frame for fresh noise).
    pub noise_seed: u64,
    /// Split rows across rayon's threads.
    pub parallel: bool,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings { noise_sigma: 0.0, noise_seed: 0, parallel: true }
    }
}

#[derive(Debug, Clone, Copy)]
struct Prim {
    shape: Shape,
    pos: Vec3,
    /// world_from_local
    rot: Mat3,
    material: usize,
    /// 1 / half extents (cuboids: picks the face of a hit for its normal).
    inv_half: Vec3,
}

/// A primitive in the camera frame for one frame.
#[derive(Debug, Clone, Copy)]
struct FramePrim {
    shape: Shape,
    /// local_from_camera rotation.
    rot: Mat3,
    /// Camera origin in the local frame.
    origin: Vec3,
    /// Cuboids: the slab planes relative to the origin, `-h - origin` and `h - origin`.
    lo: Vec3,
    hi: Vec3,
    /// A cuboid whose local frame is the world's (`rot` = `world_from_camera`): its slab test
    /// shares the world-frame ray and its reciprocal with every other such cuboid.
    aligned: bool,
}

/// The scene prepared for rendering.
#[derive(Debug, Clone)]
pub struct Renderer {
    prims: Vec<Prim>,
    textures: Vec<TextureEval>,
    /// Per texture, a `Noise` material's baked tile as texel pairs ([`noise_quads`]): one 4-byte
    /// read at a texel gives it, the one below and their right neighbours (wrapping), for the
    /// AVX2 shading packets.
    noise_rows: Vec<Option<std::sync::Arc<[u8]>>>,
    floor: Option<(f32, usize)>,
    lights: Vec<Light>,
    ambient: f32,
    /// Colour where nothing is hit.
    pub background: Vec3,
}

struct Frame<'a> {
    cam: &'a CameraModel,
    prims: Vec<FramePrim>,
    /// candidates per tile: offsets into `cands`
    offsets: Vec<u32>,
    cands: Vec<(f32, u16)>,
    /// per tile: whether a candidate is an aligned cuboid (which needs the world ray's
    /// reciprocals)
    aligned: Vec<bool>,
    /// floor plane in camera frame: n·p = k
    floor: Option<(Vec3, f32)>,
    /// world_from_camera rotation.
    rc: Mat3,
}

#[inline(always)]
fn hash64(mut x: u64) -> u64 {
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    x ^ (x >> 33)
}

/// Approximately N(0, 1) from 64 hashed bits: Irwin–Hall of four 16-bit uniforms.
#[inline(always)]
fn gauss_from_bits(h: u64) -> f32 {
    let s = (h & 0xffff) + ((h >> 16) & 0xffff) + ((h >> 32) & 0xffff) + ((h >> 48) & 0xffff);
    ((s as f32 / 65535.0) - 2.0) * 3.0f32.sqrt()
}

/// Length of the pixel-noise table (a power of two).
const NOISE_LEN: usize = 1 << 16;

/// A fixed table of approximately N(0, 1) samples (the same on every machine). A frame's noise
/// takes, for each image row, a window of the table at an offset hashed from (noise seed, row):
/// three samples a pixel, no RNG and no hashing per pixel.
fn noise_table() -> &'static [f32; NOISE_LEN] {
    static TABLE: std::sync::OnceLock<Box<[f32; NOISE_LEN]>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = Box::new([0f32; NOISE_LEN]);
        for (k, v) in t.iter_mut().enumerate() {
            *v = gauss_from_bits(hash64(0x6e01_5e7a_b1e0_0000 ^ k as u64));
        }
        t
    })
}

impl Renderer {
    pub fn new(scene: &Scene) -> Self {
        let prims = scene
            .objects
            .iter()
            .map(|o| Prim {
                shape: o.shape,
                pos: o.position,
                rot: Mat3::from_quat(o.rotation),
                material: o.material,
                inv_half: o.shape.local_half_extents().recip(),
            })
            .collect();
        let mut textures: Vec<TextureEval> = scene.materials.iter().map(TextureEval::new).collect();
        // An object-mapped pattern (a chessboard) follows the one object wearing it.
        for o in &scene.objects {
            if let Some(t) = textures.get_mut(o.material).filter(|t| t.object_mapped()) {
                t.set_object_pose(o.position, Mat3::from_quat(o.rotation));
            }
        }
        let noise_rows =
            textures.iter().map(|t| t.baked_noise_parts().map(|(b, ..)| noise_quads(b))).collect();
        Renderer {
            prims,
            textures,
            noise_rows,
            floor: scene.floor,
            lights: scene.lights.clone(),
            ambient: scene.ambient,
            background: Vec3::new(0.55, 0.6, 0.65),
        }
    }

    /// Move primitive `index` (scene order) to `position` with `rotation`, for scenes with moving
    /// parts (a second robot, food items); `false` when there is no such primitive.
    pub fn set_pose(&mut self, index: usize, position: Vec3, rotation: glam::Quat) -> bool {
        match self.prims.get_mut(index) {
            Some(p) => {
                p.pos = position;
                p.rot = Mat3::from_quat(rotation);
                if let Some(t) = self.textures.get_mut(p.material).filter(|t| t.object_mapped()) {
                    t.set_object_pose(p.pos, p.rot);
                }
                true
            }
            None => false,
        }
    }

    /// Number of primitives (floor excluded).
    pub fn len(&self) -> usize {
        self.prims.len()
    }
    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    fn prepare<'a>(&self, cam: &'a CameraModel, pose: &Pose) -> Frame<'a> {
        let rc = Mat3::from_quat(pose.rotation); // world_from_camera
        let rc_t = rc.transpose();
        let cpos = pose.translation;
        let ntiles = cam.tile_rects.len();
        // (nearest depth, index, image-plane rect) of each primitive in front of the camera
        let mut seen: Vec<(f32, u16, [f32; 4])> = Vec::with_capacity(self.prims.len());
        let mut prims = Vec::with_capacity(self.prims.len());
        for (idx, p) in self.prims.iter().enumerate() {
            let local_from_cam = p.rot.transpose() * rc;
            let origin = p.rot.transpose() * (cpos - p.pos);
            let (lo, hi) = match p.shape {
                Shape::Cuboid { half_extents: h } => (-h - origin, h - origin),
                _ => (Vec3::ZERO, Vec3::ZERO),
            };
            let aligned = matches!(p.shape, Shape::Cuboid { .. }) && p.rot == Mat3::IDENTITY;
            prims.push(FramePrim { shape: p.shape, rot: local_from_cam, origin, lo, hi, aligned });
            // OBB corners in the camera frame
            let he = p.shape.local_half_extents();
            let cam_from_local = rc_t * p.rot;
            let centre = rc_t * (p.pos - cpos);
            let ax = cam_from_local.x_axis * he.x;
            let ay = cam_from_local.y_axis * he.y;
            let az = cam_from_local.z_axis * he.z;
            let mut corners = [Vec3::ZERO; 8];
            for (k, c) in corners.iter_mut().enumerate() {
                let sx = if k & 1 == 0 { -1.0 } else { 1.0 };
                let sy = if k & 2 == 0 { -1.0 } else { 1.0 };
                let sz = if k & 4 == 0 { -1.0 } else { 1.0 };
                *c = centre + ax * sx + ay * sy + az * sz;
            }
            let mut r = [f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY];
            let mut zmin = f32::INFINITY;
            let mut any = false;
            let mut add = |q: Vec3, r: &mut [f32; 4], zmin: &mut f32| {
                let x = q.x / q.z;
                let y = q.y / q.z;
                r[0] = r[0].min(x);
                r[1] = r[1].max(x);
                r[2] = r[2].min(y);
                r[3] = r[3].max(y);
                *zmin = zmin.min(q.z);
                any = true;
            };
            for c in &corners {
                if c.z >= NEAR {
                    add(*c, &mut r, &mut zmin);
                }
            }
            // edges crossing the near plane
            for a in 0..8usize {
                for bit in [1usize, 2, 4] {
                    let b = a | bit;
                    if b == a {
                        continue;
                    }
                    let (ca, cb) = (corners[a], corners[b]);
                    if (ca.z >= NEAR) != (cb.z >= NEAR) {
                        let t = (NEAR - ca.z) / (cb.z - ca.z);
                        let mut q = ca + (cb - ca) * t;
                        q.z = NEAR;
                        add(q, &mut r, &mut zmin);
                    }
                }
            }
            if !any {
                continue;
            }
            // the near bound of the primitive itself can be below the OBB's (never above)
            let zmin = zmin.max(0.0);
            seen.push((zmin, idx as u16, r));
        }
        // Each tile's candidates in order of nearest depth (ties in scene order): the primitives
        // sorted once (stably), then filtered tile by tile.
        seen.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut offsets = Vec::with_capacity(ntiles + 1);
        let mut cands = Vec::with_capacity(ntiles * seen.len().min(8));
        let mut aligned = Vec::with_capacity(ntiles);
        offsets.push(0);
        for tr in &cam.tile_rects {
            let mut any = false;
            for &(zmin, idx, r) in &seen {
                if tr[1] >= r[0] && tr[0] <= r[1] && tr[3] >= r[2] && tr[2] <= r[3] {
                    cands.push((zmin, idx));
                    any |= prims[idx as usize].aligned;
                }
            }
            offsets.push(cands.len() as u32);
            aligned.push(any);
        }
        let floor = self.floor.map(|(h, _)| (rc_t * Vec3::Z, h - cpos.z));
        Frame { cam, prims, offsets, cands, aligned, floor, rc }
    }

    /// Render RGB and/or depth from a camera at `pose` (`world_from_camera`, optical frame).
    pub fn render(
        &self,
        cam: &CameraModel,
        pose: &Pose,
        settings: &RenderSettings,
        rgb: Option<&mut RgbImage>,
        depth: Option<&mut DepthImage>,
    ) {
        self.render_at(simd::level(), cam, pose, settings, rgb, depth)
    }

    /// As [`Renderer::render`] with the bands compiled for `level` (AVX2 from
    /// [`simd::Level::Avx2`] up when the CPU has it, else the portable build); every level gives
    /// the same bits.
    pub fn render_at(
        &self,
        level: simd::Level,
        cam: &CameraModel,
        pose: &Pose,
        settings: &RenderSettings,
        rgb: Option<&mut RgbImage>,
        depth: Option<&mut DepthImage>,
    ) {
        self.render_spans_at(level, cam, pose, settings, None, rgb, depth)
    }

    /// As [`Renderer::render`], but only the pixels of each row `j` in the columns
    /// `spans[j].0 .. spans[j].1` (e.g. the pixels a rectification reads): those get the bits
    /// [`Renderer::render`] gives them, the others are left as they are. `spans` has one entry
    /// per image row.
    ///
    /// # Panics
    /// If `spans` does not have one entry per row of `cam`.
    pub fn render_spans(
        &self,
        cam: &CameraModel,
        pose: &Pose,
        settings: &RenderSettings,
        spans: &[(u32, u32)],
        rgb: Option<&mut RgbImage>,
        depth: Option<&mut DepthImage>,
    ) {
        assert_eq!(spans.len(), cam.height(), "Renderer::render_spans: one span per row");
        self.render_spans_at(simd::level(), cam, pose, settings, Some(spans), rgb, depth)
    }

    #[allow(clippy::too_many_arguments)]
    fn render_spans_at(
        &self,
        level: simd::Level,
        cam: &CameraModel,
        pose: &Pose,
        settings: &RenderSettings,
        spans: Option<&[(u32, u32)]>,
        mut rgb: Option<&mut RgbImage>,
        mut depth: Option<&mut DepthImage>,
    ) {
        let (w, h) = (cam.width(), cam.height());
        if let Some(img) = rgb.as_deref_mut()
            && (img.size() != (w, h) || img.channels() != 3)
        {
            *img = rgb_image(w, h);
        }
        if let Some(img) = depth.as_deref_mut()
            && (img.size() != (w, h) || img.channels() != 1)
        {
            *img = depth_image(w, h);
        }
        let frame = self.prepare(cam, pose);
        let rc = Mat3::from_quat(pose.rotation);
        let band = cam.tile as usize;
        let wu = w;
        let cpos = pose.translation;
        let job = |ty: usize, rgb_band: Option<&mut [u8]>, depth_band: Option<&mut [f32]>| {
            #[cfg(target_arch = "x86_64")]
            if level >= simd::Level::Avx2 && simd::Level::Avx2.supported() {
                // SAFETY: `supported()` checked that the CPU has AVX2 (and FMA).
                unsafe { self.band_avx2(&frame, &rc, cpos, ty, settings, spans, rgb_band, depth_band) };
                return;
            }
            self.band::<false>(&frame, &rc, cpos, ty, settings, spans, rgb_band, depth_band);
        };
        let rgb_chunks = rgb.map(|img| img.data_mut().chunks_mut(wu * band * 3));
        let depth_chunks = depth.map(|img| img.data_mut().chunks_mut(wu * band));
        let nb = cam.tiles_y as usize;
        let mut rc_v: Vec<Option<&mut [u8]>> = match rgb_chunks {
            Some(c) => c.map(Some).collect(),
            None => (0..nb).map(|_| None).collect(),
        };
        let mut dc_v: Vec<Option<&mut [f32]>> = match depth_chunks {
            Some(c) => c.map(Some).collect(),
            None => (0..nb).map(|_| None).collect(),
        };
        let work: Vec<Band> =
            rc_v.drain(..).zip(dc_v.drain(..)).enumerate().map(|(i, (a, b))| (i, a, b)).collect();
        if settings.parallel {
            work.into_par_iter().for_each(|(ty, a, b)| job(ty, a, b));
        } else {
            work.into_iter().for_each(|(ty, a, b)| job(ty, a, b));
        }
    }

    /// Convenience: a new RGB image.
    pub fn render_rgb(&self, cam: &CameraModel, pose: &Pose, settings: &RenderSettings) -> RgbImage {
        let mut img = rgb_image(cam.width(), cam.height());
        self.render(cam, pose, settings, Some(&mut img), None);
        img
    }

    /// Convenience: a new depth image (Z along the optical axis, m).
    pub fn render_depth(&self, cam: &CameraModel, pose: &Pose, parallel: bool) -> DepthImage {
        let mut img = depth_image(cam.width(), cam.height());
        let s = RenderSettings { parallel, ..Default::default() };
        self.render(cam, pose, &s, None, Some(&mut img));
        img
    }

    /// Trace and shade one band of rows (`ty`) into its slices of the outputs.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn band<const AVX2: bool>(
        &self,
        frame: &Frame,
        rc: &Mat3,
        cpos: Vec3,
        ty: usize,
        settings: &RenderSettings,
        spans: Option<&[(u32, u32)]>,
        rgb_band: Option<&mut [u8]>,
        depth_band: Option<&mut [f32]>,
    ) {
        let cam = frame.cam;
        let (wu, band) = (cam.width(), cam.tile as usize);
        let rows = band.min(cam.height() - ty * band);
        // the columns of each row of the band to render
        let span = |r: usize| match spans {
            Some(s) => {
                let (a, b) = s[ty * band + r];
                ((a as usize).min(wu), (b as usize).min(wu))
            }
            None => (0, wu),
        };
        let mut ibuf = Vec::new();
        let Some(c) = rgb_band else {
            // depth only: traced straight into the band (only the spans' pixels are written)
            if let Some(d) = depth_band {
                ibuf.resize(wu * band, u16::MAX);
                self.trace_band::<AVX2>(frame, ty, rows, &span, d, &mut ibuf);
            }
            return;
        };
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: `AVX2` is true only in `band_avx2`, whose caller checked that the CPU has
            // AVX2.
            unsafe { self.band_rgb_avx2(frame, rc, cpos, ty, rows, &span, settings, c, depth_band) };
            return;
        }
        let mut tbuf = vec![0f32; wu * band];
        ibuf.resize(wu * band, u16::MAX);
        self.trace_band::<AVX2>(frame, ty, rows, &span, &mut tbuf, &mut ibuf);
        if let Some(d) = depth_band {
            for r in 0..rows {
                let (a, b) = span(r);
                if a < b {
                    d[r * wu + a..r * wu + b].copy_from_slice(&tbuf[r * wu + a..r * wu + b]);
                }
            }
        }
        self.shade_band::<AVX2>(frame, rc, cpos, ty * band, rows, &span, &tbuf, &ibuf, settings, c);
    }

    /// [`Renderer::band`] compiled for AVX2: the same operations in the same order (no FMA
    /// contraction), so the same bits; wider vectors in the row passes, 3-operand instructions.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn band_avx2(
        &self,
        frame: &Frame,
        rc: &Mat3,
        cpos: Vec3,
        ty: usize,
        settings: &RenderSettings,
        spans: Option<&[(u32, u32)]>,
        rgb_band: Option<&mut [u8]>,
        depth_band: Option<&mut [f32]>,
    ) {
        self.band::<true>(frame, rc, cpos, ty, settings, spans, rgb_band, depth_band)
    }

    /// The RGB (and depth) of a band with AVX2, packet by packet: each packet of up to [`LANES`]
    /// pixels of one tile row is traced ([`trace_packet_avx2`]), then shaded, lit, coloured,
    /// noised and packed to 8 bits in registers ([`Renderer::shade_packet_avx2`]) and stored, with
    /// no per-band or per-row intermediate arrays. The pixels get the bits of
    /// [`Renderer::shade_band`] (the operations of one pixel, lane by lane, in the same order).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    #[inline]
    unsafe fn band_rgb_avx2(
        &self,
        frame: &Frame,
        rc: &Mat3,
        cpos: Vec3,
        ty: usize,
        rows: usize,
        span: &impl Fn(usize) -> (usize, usize),
        settings: &RenderSettings,
        out: &mut [u8],
        mut depth: Option<&mut [f32]>,
    ) {
        let cam = frame.cam;
        let (w, tile, tiles_x) = (cam.width(), cam.tile as usize, cam.tiles_x as usize);
        let noisy = settings.noise_sigma > 0.0;
        let key = hash64(settings.noise_seed ^ 0x5eed_0f00_d15e_a5e1);
        for r in 0..rows {
            let j = ty * tile + r;
            let (a, b) = span(r);
            if a >= b {
                continue;
            }
            // this row's window of the noise table (indexed from the row's start)
            let noise = noisy.then(|| {
                (hash64(key ^ (j as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)) as usize, settings.noise_sigma)
            });
            let orow = &mut out[3 * r * w..3 * (r + 1) * w];
            // the baked-noise texel words of the row's last noise packet (`noise8_avx2_regs`)
            let mut ahead = std::arch::x86_64::_mm256_setzero_si256();
            for tx in a / tile..=(b - 1) / tile {
                let t = ty * tiles_x + tx;
                let cands = &frame.cands[frame.offsets[t] as usize..frame.offsets[t + 1] as usize];
                let aligned = frame.aligned[t];
                let x0 = tx * tile;
                let (mut i, end) = (x0.max(a), (x0 + tile).min(w).min(b));
                while i < end {
                    let n = (end - i).min(LANES);
                    if n == LANES {
                        // the tile row's whole packets at once (up to `PAIR`)
                        let c = ((end - i) / LANES).min(PAIR);
                        // SAFETY: this function's contract (AVX2).
                        unsafe {
                            self.packet_rgb_avx2(
                                frame,
                                rc,
                                cpos,
                                (cands, aligned),
                                j * w + i,
                                noise,
                                i,
                                &mut ahead,
                                &mut orow[3 * i..3 * (i + c * LANES)],
                                // (a match: `Option::map` here was a call, not inlined)
                                #[allow(clippy::manual_map)]
                                match depth.as_deref_mut() {
                                    Some(d) => Some(&mut d[r * w + i..r * w + i + c * LANES]),
                                    None => None,
                                },
                            )
                        };
                        i += c * LANES;
                        continue;
                    }
                    let rays = &cam.rays[j * w + i..j * w + i + n];
                    // SAFETY: this function's contract (AVX2).
                    let (ts, ids) = unsafe { trace_packet_avx2(frame, cands, aligned, rays) };
                    if let Some(d) = depth.as_deref_mut() {
                        if n == LANES {
                            // a fixed-length copy (no library call)
                            d[r * w + i..r * w + i + LANES].copy_from_slice(&ts);
                        } else {
                            d[r * w + i..r * w + i + n].copy_from_slice(&ts[..n]);
                        }
                    }
                    // SAFETY: as above.
                    unsafe {
                        self.shade_packet_avx2(
                            frame,
                            rc,
                            cpos,
                            rays,
                            &ts,
                            &ids,
                            noise,
                            i,
                            &mut orow[3 * i..3 * (i + n)],
                        )
                    };
                    i += n;
                }
            }
        }
    }

    /// One or two ([`PAIR`]) whole packets of [`LANES`] pixels `i ..` of one tile row (rays
    /// `o ..` of the camera) in registers: all traced first ([`trace8_avx2`]; the second
    /// packet's trace then overlaps the first one's shading), the depths into `depth` (8 a
    /// packet) if given, then each shaded ([`Renderer::shade_regs_avx2`]): where its lanes hit
    /// one primitive (not a capsule) or nothing, shaded, lit, coloured, noised and packed into
    /// its 24 bytes of `out` with no arrays between the steps. Other packets take
    /// [`Renderer::shade_packet_avx2`]. The same functions on the same values as that path,
    /// so its bits.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    #[inline]
    unsafe fn packet_rgb_avx2(
        &self,
        frame: &Frame,
        rc: &Mat3,
        cpos: Vec3,
        (cands, aligned): (&[(f32, u16)], bool),
        o: usize,
        noise: Option<(usize, f32)>,
        i: usize,
        ahead: &mut std::arch::x86_64::__m256i,
        out: &mut [u8],
        depth: Option<&mut [f32]>,
    ) {
        use std::arch::x86_64::*;
        let cam = frame.cam;
        let count = out.len() / (3 * LANES);
        assert!((1..=PAIR).contains(&count) && out.len() == 3 * LANES * count);
        let (rx, ry) = (&cam.rays_x[o..o + count * LANES], &cam.rays_y[o..o + count * LANES]);
        // SAFETY: (every intrinsic below) AVX2 is available (this function's contract); loads and
        // stores are unaligned ones of eight floats at `LANES · k`, k < `count`, of slices of
        // length `count · LANES` (the ray slices above, `depth`: asserted).
        unsafe {
            let z = _mm256_setzero_ps();
            let (mut dx, mut dy) = ([z; PAIR], [z; PAIR]);
            let (mut ts, mut ids) = ([z; PAIR], [_mm256_setzero_si256(); PAIR]);
            for k in 0..count {
                dx[k] = _mm256_loadu_ps(rx.as_ptr().add(k * LANES));
                dy[k] = _mm256_loadu_ps(ry.as_ptr().add(k * LANES));
                (ts[k], ids[k]) = trace8_avx2::<0>(frame, cands, aligned, dx[k], dy[k]);
            }
            if let Some(d) = depth {
                assert_eq!(d.len(), count * LANES);
                for (k, t) in ts.iter().enumerate().take(count) {
                    _mm256_storeu_ps(d.as_mut_ptr().add(k * LANES), *t);
                }
            }
            for k in 0..count {
                self.shade_regs_avx2(
                    frame,
                    rc,
                    cpos,
                    (dx[k], dy[k]),
                    (ts[k], ids[k]),
                    o + k * LANES,
                    noise,
                    i + k * LANES,
                    ahead,
                    &mut out[3 * LANES * k..3 * LANES * (k + 1)],
                );
            }
        }
    }

    /// The shading of [`Renderer::packet_rgb_avx2`]: one traced packet (rays `dx`, `dy`, depths
    /// `t` and primitives `id`) of pixels `i ..` (rays `o ..`) into `out` (24 bytes).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    #[inline]
    unsafe fn shade_regs_avx2(
        &self,
        frame: &Frame,
        rc: &Mat3,
        cpos: Vec3,
        (dx, dy): (std::arch::x86_64::__m256, std::arch::x86_64::__m256),
        (t, id): (std::arch::x86_64::__m256, std::arch::x86_64::__m256i),
        o: usize,
        noise: Option<(usize, f32)>,
        i: usize,
        ahead: &mut std::arch::x86_64::__m256i,
        out: &mut [u8],
    ) {
        use std::arch::x86_64::*;
        let cam = frame.cam;
        assert_eq!(out.len(), 3 * LANES);
        // SAFETY: (every intrinsic below) AVX2 is available (this function's contract); stores are
        // unaligned ones of whole eight-lane arrays.
        unsafe {
            let s = _mm256_set1_ps;
            let finite = _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_andnot_ps(s(-0.0), t), s(f32::INFINITY));
            let fin = _mm256_movemask_ps(finite) as u32;
            let id0 = _mm256_cvtsi256_si32(id);
            let one_id = _mm256_movemask_epi8(_mm256_cmpeq_epi32(id, _mm256_set1_epi32(id0))) == -1;
            if fin == 0 {
                // background lanes: the background colour, zero points and normals (light 1)
                let (z, bg) = (_mm256_setzero_ps(), self.background);
                self.light_pack_avx2::<1>([z; 3], [z; 3], [s(bg.x), s(bg.y), s(bg.z)], t, 0, noise, i, out);
                return;
            }
            // a primitive's frame data and material (the floor: `u16::MAX`), and a material's
            // albedo at eight points
            let prim = |id: u16| {
                if id == u16::MAX {
                    (None, self.floor.map(|f| f.1).unwrap_or(0))
                } else {
                    let p = &self.prims[id as usize];
                    (Some((&frame.prims[id as usize], p)), p.material)
                }
            };
            let mut albedo = |mat: usize, p: [__m256; 3], n: [__m256; 3]| {
                if let Some(tex) = self.textures[mat].baked_noise_parts()
                    && let Some(wrapped) = self.noise_rows[mat].as_deref()
                {
                    noise8_avx2_regs(tex, wrapped, p, n, Some(&mut *ahead))
                } else {
                    self.textures[mat].albedo8_avx2_regs(p, n)
                }
            };
            let (fp, mat) = prim(id0 as u16);
            if fin == 0xff && one_id && !fp.is_some_and(|(f, _)| matches!(f.shape, Shape::Capsule { .. })) {
                // eight pixels on one primitive (or the floor): `shade8`'s steps in registers
                let (p, n) = geometry8_avx2_regs(rc, cpos, fp, dx, dy, t);
                let alb = albedo(mat, p, n);
                self.light_pack_avx2::<0>(p, n, alb, t, fin, noise, i, out);
                return;
            }
            let mut ids32 = [0i32; LANES];
            _mm256_storeu_si256(ids32.as_mut_ptr() as *mut __m256i, id);
            let capsule =
                |id: i32| prim(id as u16).0.is_some_and(|(f, _)| matches!(f.shape, Shape::Capsule { .. }));
            if !(0..LANES).any(|k| fin & (1 << k) != 0 && capsule(ids32[k])) {
                // edges between primitives: each primitive of the packet over all lanes (at
                // depth 1 where a lane's is not finite), kept on its own lanes, as
                // `shade_packet_avx2`'s mixed packets
                let safe = _mm256_blendv_ps(s(1.0), t, finite);
                let (z, bg) = (_mm256_setzero_ps(), self.background);
                let (mut pa, mut na, mut aa) = ([z; 3], [z; 3], [s(bg.x), s(bg.y), s(bg.z)]);
                let mut todo = fin;
                while todo != 0 {
                    let idk = ids32[todo.trailing_zeros() as usize];
                    let lanes = _mm256_and_ps(
                        _mm256_castsi256_ps(_mm256_cmpeq_epi32(id, _mm256_set1_epi32(idk))),
                        finite,
                    );
                    let (fp, mat) = prim(idk as u16);
                    let (p, n) = geometry8_avx2_regs(rc, cpos, fp, dx, dy, safe);
                    let alb = albedo(mat, p, n);
                    for c in 0..3 {
                        pa[c] = _mm256_blendv_ps(pa[c], p[c], lanes);
                        na[c] = _mm256_blendv_ps(na[c], n[c], lanes);
                        aa[c] = _mm256_blendv_ps(aa[c], alb[c], lanes);
                    }
                    todo &= !(_mm256_movemask_ps(lanes) as u32);
                }
                self.light_pack_avx2::<3>(pa, na, aa, t, fin, noise, i, out);
                return;
            }
            // capsules: through the arrays
            let mut ts = [0f32; LANES];
            _mm256_storeu_ps(ts.as_mut_ptr(), t);
            let ids = ids32.map(|v| v as u16);
            self.shade_packet_avx2(frame, rc, cpos, &cam.rays[o..o + LANES], &ts, &ids, noise, i, out);
        }
    }

    /// The 8-bit colours of a packet of up to [`LANES`] pixels `i ..` of one row (`rays`, their
    /// depths `ts` and primitives `ids` from [`trace_packet_avx2`], spare lanes repeating the
    /// last) into `out` (3 bytes a pixel): points, normals and albedos by [`Renderer::shade8`]
    /// once per primitive in the packet (lanes of other primitives or of background masked out;
    /// background lanes get the background colour), then the lights, the colour, the noise of the
    /// row's window `noise` (its offset and σ) and the rounding to 8 bits in AVX2 registers, lane
    /// by lane the operations of [`Renderer::shade_band`], so its bits.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    #[inline]
    unsafe fn shade_packet_avx2(
        &self,
        frame: &Frame,
        rc: &Mat3,
        cpos: Vec3,
        rays: &[Vec3],
        ts: &[f32; LANES],
        ids: &[u16; LANES],
        noise: Option<(usize, f32)>,
        i: usize,
        out: &mut [u8],
    ) {
        use std::arch::x86_64::*;
        let n = rays.len();
        assert!(n > 0 && n <= LANES && out.len() == 3 * n);
        let mut padded = [Vec3::ZERO; LANES];
        let rays8: &[Vec3] = if n == LANES {
            rays
        } else {
            for (k, d) in padded.iter_mut().enumerate() {
                *d = rays[k.min(n - 1)];
            }
            &padded
        };
        // SAFETY: AVX2 is available (this function's contract); the loads are unaligned ones of
        // whole eight-lane arrays (`ids`: 16 bytes).
        let (fin, one_id) = unsafe {
            let t = _mm256_loadu_ps(ts.as_ptr());
            let finite = _mm256_cmp_ps::<_CMP_LT_OQ>(
                _mm256_andnot_ps(_mm256_set1_ps(-0.0), t),
                _mm256_set1_ps(f32::INFINITY),
            );
            let id = _mm_loadu_si128(ids.as_ptr() as *const __m128i);
            let same = _mm_cmpeq_epi16(id, _mm_set1_epi16(ids[0] as i16));
            (_mm256_movemask_ps(finite) as u32, _mm_movemask_epi8(same) == 0xffff)
        };
        let bg = self.background;
        let (p, nrm, alb) = if fin == 0xff && one_id {
            // eight pixels on one primitive (or the floor)
            // SAFETY: this function's contract (AVX2).
            unsafe { self.shade8_avx2_lanes(frame, rc, cpos, ids[0], rays8, ts) }
        } else {
            // background lanes: the background colour and a zero normal (their light is 1)
            let mut acc =
                ([[0f32; LANES]; 3], [[0f32; LANES]; 3], [[bg.x; LANES], [bg.y; LANES], [bg.z; LANES]]);
            if fin != 0 {
                // each primitive of the packet over all lanes (other lanes at depth 1 where theirs
                // is not finite), kept on its own lanes
                let mut safe = *ts;
                for t in safe.iter_mut() {
                    if !t.is_finite() {
                        *t = 1.0;
                    }
                }
                let mut todo = fin;
                while todo != 0 {
                    let id = ids[todo.trailing_zeros() as usize];
                    // SAFETY: this function's contract (AVX2).
                    let (pp, nn, aa) = unsafe { self.shade8_avx2_apart(frame, rc, cpos, id, rays8, &safe) };
                    for k in 0..LANES {
                        if todo & (1 << k) != 0 && ids[k] == id {
                            todo &= !(1 << k);
                            for c in 0..3 {
                                (acc.0[c][k], acc.1[c][k], acc.2[c][k]) = (pp[c][k], nn[c][k], aa[c][k]);
                            }
                        }
                    }
                }
            }
            acc
        };
        // SAFETY: AVX2 is available (this function's contract); the loads are unaligned ones of
        // whole eight-lane arrays.
        unsafe {
            let ld = |v: &Lanes| _mm256_loadu_ps(v.as_ptr());
            self.light_pack_avx2::<2>(
                [ld(&p[0]), ld(&p[1]), ld(&p[2])],
                [ld(&nrm[0]), ld(&nrm[1]), ld(&nrm[2])],
                [ld(&alb[0]), ld(&alb[1]), ld(&alb[2])],
                _mm256_loadu_ps(ts.as_ptr()),
                fin,
                noise,
                i,
                out,
            )
        }
    }

    /// The end of [`Renderer::shade_packet_avx2`] in registers: from the world points `p`,
    /// normals `nrm` and albedos `alb` of a packet's lanes, its depths `ts` (finite where a lane
    /// hit, `fin` their mask), the lights in order, the colour, the noise of the row's window
    /// `noise` (its offset and σ) at pixel `i` and the rounding to 8 bits, stored as the packet's
    /// `out.len() / 3` pixels (3 bytes each). `SITE`: one copy per caller (so each is inlined).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    #[inline]
    unsafe fn light_pack_avx2<const SITE: u8>(
        &self,
        p: [std::arch::x86_64::__m256; 3],
        [nx, ny, nz]: [std::arch::x86_64::__m256; 3],
        alb: [std::arch::x86_64::__m256; 3],
        ts: std::arch::x86_64::__m256,
        fin: u32,
        noise: Option<(usize, f32)>,
        i: usize,
        out: &mut [u8],
    ) {
        use std::arch::x86_64::*;
        let n = out.len() / 3;
        assert!(n > 0 && n <= LANES && out.len() == 3 * n);
        // SAFETY: (every intrinsic below) AVX2 is available (this function's contract); loads and
        // stores are unaligned ones of 24 floats of the noise table inside its length (checked),
        // of 32 bytes of a 32-byte array and of 16 + 8 bytes of `out` when it has 24.
        unsafe {
            let s = _mm256_set1_ps;
            let (add, mul, div, sub) = (_mm256_add_ps, _mm256_mul_ps, _mm256_div_ps, _mm256_sub_ps);
            let (mn, mx, blend) = (_mm256_min_ps, _mm256_max_ps, _mm256_blendv_ps);
            let (zero, one) = (_mm256_setzero_ps(), s(1.0));
            let dot = |x, y, z, v: Vec3| add(add(mul(s(v.x), x), mul(s(v.y), y)), mul(s(v.z), z));
            // the lights in order: ambient + Σ intensity · max(0, n·l)
            let mut lit = s(self.ambient);
            // (no lights where no lane hits: background lanes take light 1)
            let lights = if fin == 0 { &[][..] } else { &self.lights[..] };
            for l in lights {
                match *l {
                    Light::Directional { direction, intensity } => {
                        lit = add(lit, mul(s(intensity), mx(dot(nx, ny, nz, -direction), zero)));
                    }
                    Light::Point { position, intensity } => {
                        // (position − p).normalize_or_zero() · n
                        let vx = sub(s(position.x), p[0]);
                        let vy = sub(s(position.y), p[1]);
                        let vz = sub(s(position.z), p[2]);
                        let len = _mm256_sqrt_ps(add(add(mul(vx, vx), mul(vy, vy)), mul(vz, vz)));
                        let rcp = div(one, len);
                        let abs = _mm256_andnot_ps(s(-0.0), rcp);
                        let ok = _mm256_and_ps(
                            _mm256_cmp_ps::<_CMP_LT_OQ>(abs, s(f32::INFINITY)),
                            _mm256_cmp_ps::<_CMP_GT_OQ>(rcp, zero),
                        );
                        let (ux, uy, uz) = (
                            blend(zero, mul(vx, rcp), ok),
                            blend(zero, mul(vy, rcp), ok),
                            blend(zero, mul(vz, rcp), ok),
                        );
                        let d = add(add(mul(ux, nx), mul(uy, ny)), mul(uz, nz));
                        lit = add(lit, mul(s(intensity), mx(d, zero)));
                    }
                }
            }
            let finite = _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_andnot_ps(s(-0.0), ts), s(f32::INFINITY));
            let l = mul(blend(one, lit, finite), s(255.0));
            let (cr, cg, cb) = (mul(alb[0], l), mul(alb[1], l), mul(alb[2], l));
            // interleaved: r0 g0 b0 r1 … as three vectors of eight (the pixel of each float by a
            // permute, then its channel by blends)
            let perm = |idx| {
                let idx = _mm256_loadu_si256(idx as *const [i32; LANES] as *const __m256i);
                (
                    _mm256_permutevar8x32_ps(cr, idx),
                    _mm256_permutevar8x32_ps(cg, idx),
                    _mm256_permutevar8x32_ps(cb, idx),
                )
            };
            let (r, g, b) = perm(&[0, 0, 0, 1, 1, 1, 2, 2]);
            let v0 = _mm256_blend_ps::<0x24>(_mm256_blend_ps::<0x92>(r, g), b);
            let (r, g, b) = perm(&[2, 3, 3, 3, 4, 4, 4, 5]);
            let v1 = _mm256_blend_ps::<0x49>(_mm256_blend_ps::<0x24>(r, g), b);
            let (r, g, b) = perm(&[5, 5, 6, 6, 6, 7, 7, 7]);
            let v2 = _mm256_blend_ps::<0x92>(_mm256_blend_ps::<0x49>(r, g), b);
            let mut v = [v0, v1, v2];
            if let Some((off, sigma)) = noise {
                let table = noise_table();
                let base = off.wrapping_add(3 * i) & (NOISE_LEN - 1);
                let mut wrapped = [0f32; 3 * LANES];
                let win: &[f32] = if base + 3 * LANES <= NOISE_LEN {
                    &table[base..base + 3 * LANES]
                } else {
                    for (m, x) in wrapped.iter_mut().enumerate() {
                        *x = table[(base + m) & (NOISE_LEN - 1)];
                    }
                    &wrapped
                };
                for (q, x) in v.iter_mut().enumerate() {
                    *x = add(*x, mul(s(sigma), _mm256_loadu_ps(win[8 * q..8 * q + 8].as_ptr())));
                }
            }
            // to_u8: clamped to 0..=255 (NaN to 0), + 2^23, the low byte of the bits
            let byte = |x| {
                _mm256_and_si256(
                    _mm256_castps_si256(add(mn(mx(x, zero), s(255.0)), s(8_388_608.0))),
                    _mm256_set1_epi32(0xff),
                )
            };
            let (a, b, c) = (byte(v[0]), byte(v[1]), byte(v[2]));
            // bytes per 128-bit half: a0..3 b0..3 c0..3 c0..3 | a4..7 b4..7 c4..7 c4..7
            let packed = _mm256_packus_epi16(_mm256_packus_epi32(a, b), _mm256_packus_epi32(c, c));
            let ordered = _mm256_permutevar8x32_epi32(packed, _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7));
            if n == LANES {
                // 16 + 8 bytes: `out` has 3 · LANES = 24 (asserted above)
                _mm_storeu_si128(out.as_mut_ptr() as *mut __m128i, _mm256_castsi256_si128(ordered));
                _mm_storel_epi64(
                    out.as_mut_ptr().add(16) as *mut __m128i,
                    _mm256_extracti128_si256::<1>(ordered),
                );
            } else {
                let mut bytes = [0u8; 32];
                _mm256_storeu_si256(bytes.as_mut_ptr() as *mut __m256i, ordered);
                out.copy_from_slice(&bytes[..3 * n]);
            }
        }
    }

    /// [`Renderer::shade8_avx2_lanes`] not inlined: for the mixed packets, so that the packets
    /// on one primitive have the shading inlined.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline(never)]
    #[allow(clippy::type_complexity)]
    unsafe fn shade8_avx2_apart(
        &self,
        frame: &Frame,
        rc: &Mat3,
        cpos: Vec3,
        id: u16,
        rays: &[Vec3],
        ts: &[f32],
    ) -> ([Lanes; 3], [Lanes; 3], [Lanes; 3]) {
        // SAFETY: this function's contract (AVX2).
        unsafe { self.shade8_avx2_lanes(frame, rc, cpos, id, rays, ts) }
    }

    /// [`Renderer::shade8`] with AVX2 (for [`Renderer::shade_packet_avx2`]).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    #[allow(clippy::type_complexity)]
    unsafe fn shade8_avx2_lanes(
        &self,
        frame: &Frame,
        rc: &Mat3,
        cpos: Vec3,
        id: u16,
        rays: &[Vec3],
        ts: &[f32],
    ) -> ([Lanes; 3], [Lanes; 3], [Lanes; 3]) {
        self.shade8::<true>(frame, rc, cpos, id, rays, ts)
    }

    /// Depths (optical, along rays with d.z = 1) and hit primitives (`u16::MAX` for the floor) of
    /// a band, tile by tile, each tile row in packets of up to [`LANES`] pixels.
    #[inline(always)]
    fn trace_band<const AVX2: bool>(
        &self,
        frame: &Frame,
        ty: usize,
        rows: usize,
        span: &impl Fn(usize) -> (usize, usize),
        tbuf: &mut [f32],
        ibuf: &mut [u16],
    ) {
        let cam = frame.cam;
        let w = cam.width();
        let tile = cam.tile as usize;
        for tx in 0..cam.tiles_x as usize {
            let t = ty * cam.tiles_x as usize + tx;
            let cands = &frame.cands[frame.offsets[t] as usize..frame.offsets[t + 1] as usize];
            let aligned = frame.aligned[t];
            let x0 = tx * tile;
            let x1 = (x0 + tile).min(w);
            for r in 0..rows {
                let j = ty * tile + r;
                let (a, b) = span(r);
                let (mut i, end) = (x0.max(a), x1.min(b));
                while i < end {
                    let n = (end - i).min(LANES);
                    let (o, p) = (j * w + i, r * w + i);
                    let rays = &cam.rays[o..o + n];
                    #[cfg(target_arch = "x86_64")]
                    let (t, id) = if AVX2 {
                        // SAFETY: `AVX2` is true only in `band_avx2`, whose caller checked that
                        // the CPU has AVX2.
                        unsafe { trace_packet_avx2(frame, cands, aligned, rays) }
                    } else {
                        trace_packet(frame, cands, rays)
                    };
                    #[cfg(not(target_arch = "x86_64"))]
                    let (t, id) = {
                        let _ = aligned;
                        trace_packet(frame, cands, rays)
                    };
                    if n == LANES {
                        // fixed-length copies (no library call)
                        tbuf[p..p + LANES].copy_from_slice(&t);
                        ibuf[p..p + LANES].copy_from_slice(&id);
                    } else {
                        tbuf[p..p + n].copy_from_slice(&t[..n]);
                        ibuf[p..p + n].copy_from_slice(&id[..n]);
                    }
                    i += n;
                }
            }
        }
    }

    /// Shade a band row by row in passes over per-row arrays: world points and normals with the
    /// albedo, eight pixels at a time where they hit one primitive or nothing
    /// ([`Renderer::shade8`]) and else per pixel ([`Renderer::shade1`]), then the lighting, then colour + noise → 8 bits over whole rows (those
    /// two passes are straight-line loops the compiler vectorises). Same arithmetic, in the same
    /// order, as shading one pixel at a time.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn shade_band<const AVX2: bool>(
        &self,
        frame: &Frame,
        rc: &Mat3,
        cpos: Vec3,
        j0: usize,
        rows: usize,
        span: &impl Fn(usize) -> (usize, usize),
        tbuf: &[f32],
        ibuf: &[u16],
        settings: &RenderSettings,
        out: &mut [u8],
    ) {
        let cam = frame.cam;
        let w = cam.width();
        let noisy = settings.noise_sigma > 0.0;
        let key = hash64(settings.noise_seed ^ 0x5eed_0f00_d15e_a5e1);
        let table = noise_table();
        // per-row arrays: world point, world normal, albedo (RGB), light, noise (RGB)
        let (mut px, mut py, mut pz) = (vec![0f32; w], vec![0f32; w], vec![0f32; w]);
        let (mut nx, mut ny, mut nz) = (vec![0f32; w], vec![0f32; w], vec![0f32; w]);
        let mut alb = vec![0f32; 3 * w];
        let mut lit = vec![0f32; w];
        let mut noise = vec![0f32; 3 * w];
        for r in 0..rows {
            let j = j0 + r;
            let (a0, b0) = span(r);
            if a0 >= b0 {
                continue;
            }
            let trow = &tbuf[r * w..(r + 1) * w];
            let irow = &ibuf[r * w..(r + 1) * w];
            let rays = &cam.rays[j * w..(j + 1) * w];
            let mut i = a0;
            while i < b0 {
                if i + LANES <= b0 {
                    let ts = &trow[i..i + LANES];
                    if ts.iter().all(|t| !t.is_finite()) {
                        // eight pixels of background
                        let c = self.background;
                        for o in alb[3 * i..3 * (i + LANES)].chunks_exact_mut(3) {
                            (o[0], o[1], o[2]) = (c.x, c.y, c.z);
                        }
                        nx[i..i + LANES].fill(0.0);
                        ny[i..i + LANES].fill(0.0);
                        nz[i..i + LANES].fill(0.0);
                        i += LANES;
                        continue;
                    }
                    let id = irow[i];
                    if irow[i..i + LANES].iter().all(|&k| k == id) && ts.iter().all(|t| t.is_finite()) {
                        // eight pixels on one primitive (or the floor): shaded as lanes
                        let (p, n, a) = self.shade8::<AVX2>(frame, rc, cpos, id, &rays[i..i + LANES], ts);
                        px[i..i + LANES].copy_from_slice(&p[0]);
                        py[i..i + LANES].copy_from_slice(&p[1]);
                        pz[i..i + LANES].copy_from_slice(&p[2]);
                        nx[i..i + LANES].copy_from_slice(&n[0]);
                        ny[i..i + LANES].copy_from_slice(&n[1]);
                        nz[i..i + LANES].copy_from_slice(&n[2]);
                        for (k, o) in alb[3 * i..3 * (i + LANES)].chunks_exact_mut(3).enumerate() {
                            (o[0], o[1], o[2]) = (a[0][k], a[1][k], a[2][k]);
                        }
                        i += LANES;
                        continue;
                    }
                }
                let (pw, n, a) = self.shade1(frame, rc, cpos, irow[i], rays[i], trow[i]);
                if trow[i].is_finite() {
                    px[i] = pw.x;
                    py[i] = pw.y;
                    pz[i] = pw.z;
                }
                alb[3 * i] = a.x;
                alb[3 * i + 1] = a.y;
                alb[3 * i + 2] = a.z;
                nx[i] = n.x;
                ny[i] = n.y;
                nz[i] = n.z;
                i += 1;
            }
            // lighting, light by light over the row (the same order of sums as per pixel)
            let lit = &mut lit[a0..b0];
            let (nx, ny, nz) = (&nx[a0..b0], &ny[a0..b0], &nz[a0..b0]);
            let (px, py, pz) = (&px[a0..b0], &py[a0..b0], &pz[a0..b0]);
            lit.fill(self.ambient);
            for l in &self.lights {
                match *l {
                    Light::Directional { direction, intensity } => {
                        let ld = -direction;
                        for i in 0..lit.len() {
                            let n = Vec3::new(nx[i], ny[i], nz[i]);
                            lit[i] += intensity * ld.dot(n).max(0.0);
                        }
                    }
                    Light::Point { position, intensity } => {
                        for i in 0..lit.len() {
                            let n = Vec3::new(nx[i], ny[i], nz[i]);
                            let v = position - Vec3::new(px[i], py[i], pz[i]);
                            lit[i] += intensity * v.normalize_or_zero().dot(n).max(0.0);
                        }
                    }
                }
            }
            for (l, t) in lit.iter_mut().zip(&trow[a0..b0]) {
                if !t.is_finite() {
                    *l = 1.0;
                }
            }
            // colour (+ noise), rounded to 8 bits over the row's span
            let alb = &mut alb[3 * a0..3 * b0];
            for (c, &l) in alb.chunks_exact_mut(3).zip(lit.iter()) {
                let l = l * 255.0;
                c[0] *= l;
                c[1] *= l;
                c[2] *= l;
            }
            let orow = &mut out[3 * (r * w + a0)..3 * (r * w + b0)];
            if noisy {
                // this row's window of the noise table, scaled by σ (indexed from the row's start)
                let off = hash64(key ^ (j as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)) as usize;
                let s = settings.noise_sigma;
                let noise = &mut noise[3 * a0..3 * b0];
                for (k, v) in noise.iter_mut().enumerate() {
                    *v = s * table[off.wrapping_add(3 * a0 + k) & (NOISE_LEN - 1)];
                }
                for ((o, &a), &n) in orow.iter_mut().zip(alb.iter()).zip(noise.iter()) {
                    *o = to_u8(a + n);
                }
            } else {
                for (o, &a) in orow.iter_mut().zip(alb.iter()) {
                    *o = to_u8(a);
                }
            }
        }
    }

    /// One pixel's world point, world normal and albedo: ray `d` (camera frame) hitting primitive
    /// `id` (`u16::MAX`: the floor) at depth `t`; the background colour and a zero normal (and
    /// no point) where `t` is not finite.
    #[inline(always)]
    fn shade1(&self, frame: &Frame, rc: &Mat3, cpos: Vec3, id: u16, d: Vec3, t: f32) -> (Vec3, Vec3, Vec3) {
        if !t.is_finite() {
            return (Vec3::ZERO, Vec3::ZERO, self.background);
        }
        let pc = d * t;
        let pw = cpos + *rc * pc;
        let (nw, mat) = if id == u16::MAX {
            (Vec3::Z, self.floor.map(|f| f.1).unwrap_or(0))
        } else {
            let fp = &frame.prims[id as usize];
            let p = &self.prims[id as usize];
            (normal_world(fp, p, d, t), p.material)
        };
        (pw, nw, self.textures[mat].albedo(pw, nw))
    }

    /// [`Renderer::shade1`] of eight pixels that hit one primitive `id` (or the floor) at finite
    /// depths `ts` along `rays` (camera frame, d.z = 1): world points, normals and albedos as
    /// lanes ([`geometry8`], [`TextureEval::albedo8`]; with AVX2, in AVX2 registers by
    /// [`geometry8_avx2`], [`noise8_avx2`] and [`TextureEval::albedo8_avx2`]). Lane by lane the operations of `shade1`, so its bits.
    #[inline(always)]
    #[allow(clippy::type_complexity)]
    fn shade8<const AVX2: bool>(
        &self,
        frame: &Frame,
        rc: &Mat3,
        cpos: Vec3,
        id: u16,
        rays: &[Vec3],
        ts: &[f32],
    ) -> ([Lanes; 3], [Lanes; 3], [Lanes; 3]) {
        let (fp, mat) = if id == u16::MAX {
            (None, self.floor.map(|f| f.1).unwrap_or(0))
        } else {
            let p = &self.prims[id as usize];
            (Some((&frame.prims[id as usize], p)), p.material)
        };
        #[cfg(target_arch = "x86_64")]
        let (p, n) = if AVX2 {
            // SAFETY: `AVX2` is true only in `band_avx2`, whose caller checked that the CPU has
            // AVX2.
            unsafe { geometry8_avx2(rc, cpos, fp, rays, ts) }
        } else {
            geometry8(rc, cpos, fp, rays, ts)
        };
        #[cfg(not(target_arch = "x86_64"))]
        let (p, n) = geometry8(rc, cpos, fp, rays, ts);
        #[cfg(target_arch = "x86_64")]
        if AVX2
            && let Some(tex) = self.textures[mat].baked_noise_parts()
            && let Some(wrapped) = self.noise_rows[mat].as_deref()
        {
            // SAFETY: `AVX2` is true only in `band_avx2`, whose caller checked that the CPU has
            // AVX2.
            let a = unsafe { noise8_avx2(tex, wrapped, &p, &n) };
            return (p, n, a);
        }
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: as above.
            return (p, n, unsafe { self.textures[mat].albedo8_avx2(&p, &n) });
        }
        let a = self.textures[mat].albedo8(&p, &n);
        (p, n, a)
    }
}

/// Pixels traced together: one vector of f32 at AVX2's width.
const LANES: usize = crate::texture::LANES;

/// The x and y of up to [`LANES`] camera-frame rays (d.z = 1) as lanes; spare lanes repeat the
/// last ray (their results are not stored).
#[inline(always)]
fn ray_lanes(rays: &[Vec3]) -> ([f32; LANES], [f32; LANES]) {
    let n = rays.len();
    debug_assert!(n > 0 && n <= LANES);
    let (mut dx, mut dy) = ([0f32; LANES], [0f32; LANES]);
    for k in 0..LANES {
        let d = rays[k.min(n - 1)];
        dx[k] = d.x;
        dy[k] = d.y;
    }
    (dx, dy)
}

/// Trace up to [`LANES`] rays of one tile (`rays`, camera frame, d.z = 1) against the floor and the
/// tile's candidates `cands` (sorted by nearest possible depth): per lane the depth (+∞ for none)
/// and the primitive (`u16::MAX` for the floor or none); lanes past `rays.len()` are spare. Lane by lane the same arithmetic, in
/// the same order, as tracing one ray at a time (glam's `Mat3 * Vec3`, `recip`, `min`/`max`,
/// `dot` with d.z = 1 spelled out), and a lane stops taking hits from the first candidate whose
/// nearest depth is not below its hit, as a lone ray stops its loop there; the packet stops when
/// every lane has. So the bits are those of the per-ray loop, in straight-line lane loops that
/// the compiler vectorises.
#[inline(always)]
fn trace_packet(frame: &Frame, cands: &[(f32, u16)], rays: &[Vec3]) -> ([f32; LANES], [u16; LANES]) {
    let (dx, dy) = ray_lanes(rays);
    let rc = &frame.rc;
    let (mut ix, mut iy, mut iz) = ([0f32; LANES], [0f32; LANES], [0f32; LANES]);
    for k in 0..LANES {
        // (rc * d).recip() with d.z = 1: (x_axis·dx + y_axis·dy) + z_axis
        ix[k] = 1.0 / (rc.x_axis.x * dx[k] + rc.y_axis.x * dy[k] + rc.z_axis.x);
        iy[k] = 1.0 / (rc.x_axis.y * dx[k] + rc.y_axis.y * dy[k] + rc.z_axis.y);
        iz[k] = 1.0 / (rc.x_axis.z * dx[k] + rc.y_axis.z * dy[k] + rc.z_axis.z);
    }
    let mut best = [f32::INFINITY; LANES];
    let mut id = [u16::MAX; LANES];
    if let Some((fnl, fk)) = frame.floor
        && fk < 0.0
    {
        for k in 0..LANES {
            let nd = fnl.x * dx[k] + fnl.y * dy[k] + fnl.z;
            let tt = fk / nd;
            if nd < 0.0 && tt >= NEAR {
                best[k] = tt;
            }
        }
    }
    let mut tt = [f32::INFINITY; LANES];
    for &(zmin, pi) in cands {
        let mut live = false;
        for &b in &best {
            live |= zmin < b;
        }
        if !live {
            break;
        }
        let fp = &frame.prims[pi as usize];
        if fp.aligned {
            slab_lanes(fp, &ix, &iy, &iz, &mut tt);
        } else {
            // the ray in the primitive's frame, `fp.rot * d` with d.z = 1
            let m = &fp.rot;
            let (mut lx, mut ly, mut lz) = ([0f32; LANES], [0f32; LANES], [0f32; LANES]);
            for k in 0..LANES {
                lx[k] = m.x_axis.x * dx[k] + m.y_axis.x * dy[k] + m.z_axis.x;
                ly[k] = m.x_axis.y * dx[k] + m.y_axis.y * dy[k] + m.z_axis.y;
                lz[k] = m.x_axis.z * dx[k] + m.y_axis.z * dy[k] + m.z_axis.z;
            }
            match fp.shape {
                Shape::Cuboid { .. } => {
                    for k in 0..LANES {
                        lx[k] = 1.0 / lx[k];
                        ly[k] = 1.0 / ly[k];
                        lz[k] = 1.0 / lz[k];
                    }
                    slab_lanes(fp, &lx, &ly, &lz, &mut tt);
                }
                Shape::Sphere { radius } => sphere_lanes(fp.origin, &lx, &ly, &lz, radius, &mut tt),
                Shape::Cylinder { radius, half_height } => {
                    cylinder_lanes(fp.origin, &lx, &ly, &lz, radius, half_height, &mut tt)
                }
                Shape::Capsule { .. } => {
                    for k in 0..LANES {
                        tt[k] = if zmin < best[k] {
                            intersect(fp, Vec3::new(dx[k], dy[k], 1.0))
                        } else {
                            f32::INFINITY
                        };
                    }
                }
            }
        }
        for k in 0..LANES {
            if zmin < best[k] && tt[k] < best[k] {
                best[k] = tt[k];
                id[k] = pi;
            }
        }
    }
    (best, id)
}

/// [`trace_packet`] in AVX2 registers: the same operations lane by lane in the same order
/// (`_mm256_min_ps(a, b)` is `if a < b { a } else { b }` and `_mm256_max_ps` its mirror, as the
/// portable lanes spell them; no FMA), so the same bits. `aligned`: whether a candidate is an
/// aligned cuboid (`Frame::aligned` of the tile).
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn trace_packet_avx2(
    frame: &Frame,
    cands: &[(f32, u16)],
    aligned: bool,
    rays: &[Vec3],
) -> ([f32; LANES], [u16; LANES]) {
    use std::arch::x86_64::*;
    // SAFETY: (every intrinsic below) AVX2 is available (this function's contract); loads and
    // stores are unaligned ones of whole `[f32; 8]` / `[i32; 8]` arrays, and of the 24 floats of
    // eight rays (`Vec3` is `repr(C)`: x, y, z).
    unsafe {
        let (dx, dy) = if rays.len() == LANES {
            // x and y of the eight rays from their 24 floats: blends, then permutes
            let f = rays.as_ptr() as *const f32;
            let (m0, m1, m2) = (_mm256_loadu_ps(f), _mm256_loadu_ps(f.add(8)), _mm256_loadu_ps(f.add(16)));
            let idx = |v: &[i32; LANES]| _mm256_loadu_si256(v.as_ptr() as *const __m256i);
            let x = _mm256_blend_ps::<0b0010_0100>(_mm256_blend_ps::<0b1001_0010>(m0, m1), m2);
            let y = _mm256_blend_ps::<0b0100_1001>(_mm256_blend_ps::<0b0010_0100>(m0, m1), m2);
            (
                _mm256_permutevar8x32_ps(x, idx(&[0, 3, 6, 1, 4, 7, 2, 5])),
                _mm256_permutevar8x32_ps(y, idx(&[1, 4, 7, 2, 5, 0, 3, 6])),
            )
        } else {
            let (ax, ay) = ray_lanes(rays);
            (_mm256_loadu_ps(ax.as_ptr()), _mm256_loadu_ps(ay.as_ptr()))
        };
        let (best, id) = trace8_avx2::<1>(frame, cands, aligned, dx, dy);
        let mut t = [0f32; LANES];
        let mut ids = [0i32; LANES];
        _mm256_storeu_ps(t.as_mut_ptr(), best);
        _mm256_storeu_si256(ids.as_mut_ptr() as *mut __m256i, id);
        let mut out = [0u16; LANES];
        for k in 0..LANES {
            out[k] = ids[k] as u16;
        }
        (t, out)
    }
}

/// The lanes of [`trace_packet_avx2`] in registers: the rays' x and y `dx`, `dy` (d.z = 1) in,
/// the depths (+∞ for none) and the primitives (`u16::MAX` for the floor or none, in 32-bit
/// lanes) out. The world ray's reciprocals (for aligned cuboids) are computed only where
/// `aligned` says a candidate needs them.
///
/// `SITE` makes one copy per caller, each with one call site, which the compiler inlines.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn trace8_avx2<const SITE: u8>(
    frame: &Frame,
    cands: &[(f32, u16)],
    aligned: bool,
    dx: std::arch::x86_64::__m256,
    dy: std::arch::x86_64::__m256,
) -> (std::arch::x86_64::__m256, std::arch::x86_64::__m256i) {
    use std::arch::x86_64::*;
    // SAFETY: (every intrinsic below) AVX2 is available (this function's contract); the one
    // load is of a whole `[f32; 8]` array (capsules).
    unsafe {
        let s = _mm256_set1_ps;
        let (add, mul, div, sub) = (_mm256_add_ps, _mm256_mul_ps, _mm256_div_ps, _mm256_sub_ps);
        let (mn, mx) = (_mm256_min_ps, _mm256_max_ps);
        let and = _mm256_and_ps;
        let lt = |a, b| _mm256_cmp_ps::<_CMP_LT_OQ>(a, b);
        let le = |a, b| _mm256_cmp_ps::<_CMP_LE_OQ>(a, b);
        let ge = |a, b| _mm256_cmp_ps::<_CMP_GE_OQ>(a, b);
        let gt = |a, b| _mm256_cmp_ps::<_CMP_GT_OQ>(a, b);
        let inf = s(f32::INFINITY);
        let near = s(NEAR);
        // m * (dx, dy, 1), glam's order: (x_axis·dx + y_axis·dy) + z_axis
        let rot = |m: &Mat3| {
            (
                add(add(mul(s(m.x_axis.x), dx), mul(s(m.y_axis.x), dy)), s(m.z_axis.x)),
                add(add(mul(s(m.x_axis.y), dx), mul(s(m.y_axis.y), dy)), s(m.z_axis.y)),
                add(add(mul(s(m.x_axis.z), dx), mul(s(m.y_axis.z), dy)), s(m.z_axis.z)),
            )
        };
        let one = s(1.0);
        let slab = |fp: &FramePrim, ix, iy, iz| {
            let (lo, hi) = (fp.lo, fp.hi);
            let (a_x, b_x) = (mul(s(lo.x), ix), mul(s(hi.x), ix));
            let (a_y, b_y) = (mul(s(lo.y), iy), mul(s(hi.y), iy));
            let (a_z, b_z) = (mul(s(lo.z), iz), mul(s(hi.z), iz));
            let tmin = mx(mn(a_x, b_x), mx(mn(a_y, b_y), mn(a_z, b_z)));
            let tmax = mn(mx(a_x, b_x), mn(mx(a_y, b_y), mx(a_z, b_z)));
            _mm256_blendv_ps(inf, tmin, and(le(tmin, tmax), ge(tmin, near)))
        };
        // the world ray's reciprocals, for the aligned cuboids, where the tile has one (ahead of
        // the loop: a lazy computation measured no better)
        let inv_w = if aligned {
            let (wx, wy, wz) = rot(&frame.rc);
            (div(one, wx), div(one, wy), div(one, wz))
        } else {
            (inf, inf, inf)
        };
        let mut best = inf;
        let mut id = _mm256_set1_epi32(u16::MAX as i32);
        if let Some((fnl, fk)) = frame.floor
            && fk < 0.0
        {
            let nd = add(add(mul(s(fnl.x), dx), mul(s(fnl.y), dy)), s(fnl.z));
            let down = lt(nd, _mm256_setzero_ps());
            // (no lane looking down: no lane takes the floor)
            if _mm256_movemask_ps(down) != 0 {
                let tt = div(s(fk), nd);
                best = _mm256_blendv_ps(best, tt, and(down, ge(tt, near)));
            }
        }
        let sign = s(-0.0);
        for &(zmin, pi) in cands {
            let zm = s(zmin);
            let live = lt(zm, best);
            if _mm256_movemask_ps(live) == 0 {
                break;
            }
            let fp = &frame.prims[pi as usize];
            let tt = if fp.aligned {
                debug_assert!(aligned, "an aligned cuboid in a tile not marked so");
                let (ix, iy, iz) = inv_w;
                slab(fp, ix, iy, iz)
            } else {
                let (lx, ly, lz) = rot(&fp.rot);
                let o = fp.origin;
                match fp.shape {
                    Shape::Cuboid { .. } => slab(fp, div(one, lx), div(one, ly), div(one, lz)),
                    Shape::Sphere { radius } => {
                        let c = o.length_squared() - radius * radius;
                        if c <= 0.0 {
                            continue;
                        }
                        let a = add(add(mul(lx, lx), mul(ly, ly)), mul(lz, lz));
                        let b = add(add(mul(s(o.x), lx), mul(s(o.y), ly)), mul(s(o.z), lz));
                        let disc = sub(mul(b, b), mul(a, s(c)));
                        let meets = and(lt(b, _mm256_setzero_ps()), ge(disc, _mm256_setzero_ps()));
                        if _mm256_movemask_ps(meets) == 0 {
                            // no lane meets the sphere: no lane takes it
                            continue;
                        }
                        let t = div(
                            s(c),
                            add(_mm256_xor_ps(b, sign), _mm256_sqrt_ps(mx(disc, _mm256_setzero_ps()))),
                        );
                        _mm256_blendv_ps(inf, t, and(meets, ge(t, near)))
                    }
                    Shape::Cylinder { radius, half_height } => {
                        let c = o.x * o.x + o.y * o.y - radius * radius;
                        let rr = radius * radius;
                        let zero = _mm256_setzero_ps();
                        let mut bc = inf;
                        if c > 0.0 {
                            let a = add(mul(lx, lx), mul(ly, ly));
                            let b = add(mul(s(o.x), lx), mul(s(o.y), ly));
                            let disc = sub(mul(b, b), mul(a, s(c)));
                            let meets = and(and(gt(a, zero), ge(disc, zero)), lt(b, zero));
                            // (no lane meets the side: none takes it)
                            if _mm256_movemask_ps(meets) != 0 {
                                let t =
                                    div(s(c), add(_mm256_xor_ps(b, sign), _mm256_sqrt_ps(mx(disc, zero))));
                                let z = add(s(o.z), mul(t, lz));
                                let absz = _mm256_andnot_ps(sign, z);
                                let ok = and(and(meets, ge(t, near)), le(absz, s(half_height)));
                                bc = _mm256_blendv_ps(inf, t, ok);
                            }
                        }
                        let cap = if o.z > half_height {
                            Some((half_height, true))
                        } else if o.z < -half_height {
                            Some((-half_height, false))
                        } else {
                            None
                        };
                        if let Some((zc, down)) = cap
                            && let facing = if down { lt(lz, zero) } else { gt(lz, zero) }
                            // (no lane facing the cap: none takes it)
                            && _mm256_movemask_ps(facing) != 0
                        {
                            let t = div(s(zc - o.z), lz);
                            let x = add(s(o.x), mul(t, lx));
                            let y = add(s(o.y), mul(t, ly));
                            let ok = and(
                                and(facing, ge(t, near)),
                                and(le(add(mul(x, x), mul(y, y)), s(rr)), lt(t, bc)),
                            );
                            bc = _mm256_blendv_ps(bc, t, ok);
                        }
                        bc
                    }
                    Shape::Capsule { .. } => {
                        let (mut ax, mut ay) = ([0f32; LANES], [0f32; LANES]);
                        _mm256_storeu_ps(ax.as_mut_ptr(), dx);
                        _mm256_storeu_ps(ay.as_mut_ptr(), dy);
                        let mut v = [f32::INFINITY; LANES];
                        for (k, v) in v.iter_mut().enumerate() {
                            *v = intersect(fp, Vec3::new(ax[k], ay[k], 1.0));
                        }
                        _mm256_loadu_ps(v.as_ptr())
                    }
                }
            };
            let take = and(live, lt(tt, best));
            best = _mm256_blendv_ps(best, tt, take);
            id = _mm256_castps_si256(_mm256_blendv_ps(
                _mm256_castsi256_ps(id),
                _mm256_castsi256_ps(_mm256_set1_epi32(pi as i32)),
                take,
            ));
        }
        (best, id)
    }
}

/// `v.normalize_or(fallback)` lane by lane (glam's: `1 / length`, kept when finite and positive).
#[inline(always)]
fn normalize_or8(v: [Lanes; 3], fallback: Vec3) -> [Lanes; 3] {
    let mut o = [[0f32; LANES]; 3];
    for k in 0..LANES {
        let (x, y, z) = (v[0][k], v[1][k], v[2][k]);
        let rcp = 1.0 / (x * x + y * y + z * z).sqrt();
        let ok = rcp.is_finite() && rcp > 0.0;
        o[0][k] = if ok { x * rcp } else { fallback.x };
        o[1][k] = if ok { y * rcp } else { fallback.y };
        o[2][k] = if ok { z * rcp } else { fallback.z };
    }
    o
}

/// `m * v` lane by lane, glam's order: `(x_axis·v.x + y_axis·v.y) + z_axis·v.z`.
#[inline(always)]
fn mat_lanes(m: &Mat3, v: &[Lanes; 3]) -> [Lanes; 3] {
    let mut o = [[0f32; LANES]; 3];
    for k in 0..LANES {
        let (x, y, z) = (v[0][k], v[1][k], v[2][k]);
        o[0][k] = m.x_axis.x * x + m.y_axis.x * y + m.z_axis.x * z;
        o[1][k] = m.x_axis.y * x + m.y_axis.y * y + m.z_axis.y * z;
        o[2][k] = m.x_axis.z * x + m.y_axis.z * y + m.z_axis.z * z;
    }
    o
}

/// World points and world normals of eight pixels whose rays `rays` (camera frame, d.z = 1) hit
/// one primitive `fp` (`None`: the floor) at finite depths `ts`: the operations of
/// [`Renderer::shade1`] and [`normal_world`] lane by lane, in the same order (`d · t`,
/// `cpos + rc · pc`, the local hit `origin + (rot · d) · t`, each shape's normal with its
/// branches as per-lane selects), in straight-line lane loops the compiler vectorises.
#[inline(always)]
fn geometry8(
    rc: &Mat3,
    cpos: Vec3,
    fp: Option<(&FramePrim, &Prim)>,
    rays: &[Vec3],
    ts: &[f32],
) -> ([Lanes; 3], [Lanes; 3]) {
    assert!(rays.len() == LANES && ts.len() == LANES);
    let (mut dx, mut dy, mut t) = ([0f32; LANES], [0f32; LANES], [0f32; LANES]);
    for k in 0..LANES {
        (dx[k], dy[k], t[k]) = (rays[k].x, rays[k].y, ts[k]);
    }
    // pc = d · t (d.z = 1, so pc.z = t), pw = cpos + rc · pc
    let mut pc = [[0f32; LANES]; 3];
    for k in 0..LANES {
        (pc[0][k], pc[1][k], pc[2][k]) = (dx[k] * t[k], dy[k] * t[k], t[k]);
    }
    let mut pw = mat_lanes(rc, &pc);
    for (v, c) in pw.iter_mut().zip([cpos.x, cpos.y, cpos.z]) {
        for x in v.iter_mut() {
            *x += c;
        }
    }
    let Some((fp, p)) = fp else {
        return (pw, [[0.0; LANES], [0.0; LANES], [1.0; LANES]]);
    };
    // the local hit: origin + (rot · d) · t, with rot · d = (x_axis·dx + y_axis·dy) + z_axis
    let (m, o) = (&fp.rot, fp.origin);
    let mut l = [[0f32; LANES]; 3];
    for k in 0..LANES {
        let lx = m.x_axis.x * dx[k] + m.y_axis.x * dy[k] + m.z_axis.x;
        let ly = m.x_axis.y * dx[k] + m.y_axis.y * dy[k] + m.z_axis.y;
        let lz = m.x_axis.z * dx[k] + m.y_axis.z * dy[k] + m.z_axis.z;
        (l[0][k], l[1][k], l[2][k]) = (o.x + lx * t[k], o.y + ly * t[k], o.z + lz * t[k]);
    }
    let n = match fp.shape {
        Shape::Cuboid { .. } => {
            // the face's axis (world frame), signed as the local hit
            let (r, ih) = (&p.rot, p.inv_half);
            let mut n = [[0f32; LANES]; 3];
            for k in 0..LANES {
                let (qx, qy, qz) = ((l[0][k] * ih.x).abs(), (l[1][k] * ih.y).abs(), (l[2][k] * ih.z).abs());
                let (axis, c) = if qx >= qy && qx >= qz {
                    (r.x_axis, l[0][k])
                } else if qy >= qz {
                    (r.y_axis, l[1][k])
                } else {
                    (r.z_axis, l[2][k])
                };
                let sg = c.signum();
                (n[0][k], n[1][k], n[2][k]) = (axis.x * sg, axis.y * sg, axis.z * sg);
            }
            return (pw, n);
        }
        Shape::Sphere { .. } => normalize_or8(l, Vec3::Z),
        Shape::Cylinder { radius, half_height } => {
            let side = normalize_or8([l[0], l[1], [0.0; LANES]], Vec3::X);
            let mut n = side;
            for k in 0..LANES {
                let (x, y, z) = (l[0][k], l[1][k], l[2][k]);
                let rr = (x * x + y * y).sqrt();
                if (z.abs() - half_height).abs() < (rr - radius).abs() {
                    (n[0][k], n[1][k], n[2][k]) = (0.0, 0.0, z.signum());
                }
            }
            n
        }
        Shape::Capsule { half_height, .. } => {
            let mut v = l;
            for k in 0..LANES {
                let z = l[2][k].clamp(-half_height, half_height);
                (v[0][k], v[1][k], v[2][k]) = (l[0][k] - 0.0, l[1][k] - 0.0, l[2][k] - z);
            }
            normalize_or8(v, Vec3::Z)
        }
    };
    (pw, mat_lanes(&p.rot, &n))
}

/// [`geometry8`] in AVX2 registers: the same operations lane by lane in the same order (no FMA;
/// `signum` of the finite local hit as its sign on 1; the branches of the normals as blends),
/// so the same bits. Capsules take the portable lanes.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn geometry8_avx2(
    rc: &Mat3,
    cpos: Vec3,
    fp: Option<(&FramePrim, &Prim)>,
    rays: &[Vec3],
    ts: &[f32],
) -> ([Lanes; 3], [Lanes; 3]) {
    use std::arch::x86_64::*;
    if let Some((f, _)) = fp
        && matches!(f.shape, Shape::Capsule { .. })
    {
        return geometry8(rc, cpos, fp, rays, ts);
    }
    assert!(rays.len() == LANES && ts.len() == LANES);
    let (mut ax, mut ay) = ([0f32; LANES], [0f32; LANES]);
    for k in 0..LANES {
        ax[k] = rays[k].x;
        ay[k] = rays[k].y;
    }
    // SAFETY: (every intrinsic below) AVX2 is available (this function's contract); loads and
    // stores are unaligned ones of whole eight-lane arrays (`ts`: length asserted above).
    unsafe {
        let dx = _mm256_loadu_ps(ax.as_ptr());
        let dy = _mm256_loadu_ps(ay.as_ptr());
        let t = _mm256_loadu_ps(ts.as_ptr());
        let ([px, py, pz], [nx, ny, nz]) = geometry8_avx2_regs(rc, cpos, fp, dx, dy, t);
        let mut o = ([[0f32; LANES]; 3], [[0f32; LANES]; 3]);
        _mm256_storeu_ps(o.0[0].as_mut_ptr(), px);
        _mm256_storeu_ps(o.0[1].as_mut_ptr(), py);
        _mm256_storeu_ps(o.0[2].as_mut_ptr(), pz);
        _mm256_storeu_ps(o.1[0].as_mut_ptr(), nx);
        _mm256_storeu_ps(o.1[1].as_mut_ptr(), ny);
        _mm256_storeu_ps(o.1[2].as_mut_ptr(), nz);
        o
    }
}

/// The registers of [`geometry8_avx2`]: the rays' x and y `dx`, `dy` and the depths `t` in,
/// the world points and normals out. Not for capsules.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn geometry8_avx2_regs(
    rc: &Mat3,
    cpos: Vec3,
    fp: Option<(&FramePrim, &Prim)>,
    dx: std::arch::x86_64::__m256,
    dy: std::arch::x86_64::__m256,
    t: std::arch::x86_64::__m256,
) -> ([std::arch::x86_64::__m256; 3], [std::arch::x86_64::__m256; 3]) {
    use std::arch::x86_64::*;
    // (register arithmetic only: the intrinsics are safe with AVX2 enabled)
    {
        let s = _mm256_set1_ps;
        let (add, mul, div, sub) = (_mm256_add_ps, _mm256_mul_ps, _mm256_div_ps, _mm256_sub_ps);
        let (and, or, blend) = (_mm256_and_ps, _mm256_or_ps, _mm256_blendv_ps);
        let ge = |a, b| _mm256_cmp_ps::<_CMP_GE_OQ>(a, b);
        let lt = |a, b| _mm256_cmp_ps::<_CMP_LT_OQ>(a, b);
        let sign = s(-0.0);
        let abs = |v| _mm256_andnot_ps(sign, v);
        let (zero, one) = (_mm256_setzero_ps(), s(1.0));
        let m3 = |m: &Mat3, x, y, z| {
            (
                add(add(mul(s(m.x_axis.x), x), mul(s(m.y_axis.x), y)), mul(s(m.z_axis.x), z)),
                add(add(mul(s(m.x_axis.y), x), mul(s(m.y_axis.y), y)), mul(s(m.z_axis.y), z)),
                add(add(mul(s(m.x_axis.z), x), mul(s(m.y_axis.z), y)), mul(s(m.z_axis.z), z)),
            )
        };
        // pc = d · t (d.z = 1), pw = cpos + rc · pc
        let (wx, wy, wz) = m3(rc, mul(dx, t), mul(dy, t), t);
        let (px, py, pz) = (add(s(cpos.x), wx), add(s(cpos.y), wy), add(s(cpos.z), wz));
        // signum of a finite value: its sign on 1
        let signum = |v| or(and(v, sign), one);
        // v.normalize_or(fallback)
        let normalize_or = |x, y, z, fb: Vec3| {
            let len = _mm256_sqrt_ps(add(add(mul(x, x), mul(y, y)), mul(z, z)));
            let rcp = div(one, len);
            let ok = and(lt(abs(rcp), s(f32::INFINITY)), _mm256_cmp_ps::<_CMP_GT_OQ>(rcp, zero));
            (
                blend(s(fb.x), mul(x, rcp), ok),
                blend(s(fb.y), mul(y, rcp), ok),
                blend(s(fb.z), mul(z, rcp), ok),
            )
        };
        let (nx, ny, nz) = match fp {
            None => (zero, zero, one),
            Some((fp, p)) => {
                // the local hit: origin + (rot · d) · t
                let (lx, ly, lz) = m3(&fp.rot, dx, dy, one);
                let o = fp.origin;
                let (qx, qy, qz) =
                    (add(s(o.x), mul(lx, t)), add(s(o.y), mul(ly, t)), add(s(o.z), mul(lz, t)));
                match fp.shape {
                    Shape::Cuboid { .. } => {
                        let ih = p.inv_half;
                        let (bx, by, bz) =
                            (abs(mul(qx, s(ih.x))), abs(mul(qy, s(ih.y))), abs(mul(qz, s(ih.z))));
                        let xs = and(ge(bx, by), ge(bx, bz));
                        let ys = ge(by, bz);
                        let (sx, sy, sz) = (signum(qx), signum(qy), signum(qz));
                        let r = &p.rot;
                        // x face where xs, else y face where ys, else z face
                        let pick = |a: f32, b: f32, c: f32| {
                            blend(blend(mul(s(c), sz), mul(s(b), sy), ys), mul(s(a), sx), xs)
                        };
                        (
                            pick(r.x_axis.x, r.y_axis.x, r.z_axis.x),
                            pick(r.x_axis.y, r.y_axis.y, r.z_axis.y),
                            pick(r.x_axis.z, r.y_axis.z, r.z_axis.z),
                        )
                    }
                    Shape::Sphere { .. } => {
                        let (ux, uy, uz) = normalize_or(qx, qy, qz, Vec3::Z);
                        m3(&p.rot, ux, uy, uz)
                    }
                    Shape::Cylinder { radius, half_height } => {
                        let rr = _mm256_sqrt_ps(add(mul(qx, qx), mul(qy, qy)));
                        let cap = lt(abs(sub(abs(qz), s(half_height))), abs(sub(rr, s(radius))));
                        let (ux, uy, uz) = normalize_or(qx, qy, zero, Vec3::X);
                        let (ux, uy, uz) =
                            (blend(ux, zero, cap), blend(uy, zero, cap), blend(uz, signum(qz), cap));
                        m3(&p.rot, ux, uy, uz)
                    }
                    Shape::Capsule { .. } => unreachable!("capsules take the portable lanes"),
                }
            }
        };
        ([px, py, pz], [nx, ny, nz])
    }
}

/// The albedos of [`TextureEval::albedo8`] for a `Noise` material (`tex`:
/// [`TextureEval::baked_noise_parts`]; `wrapped`: its tile as texel pairs, [`noise_quads`]) at
/// eight points `p` with normals `n`, in AVX2 registers: the solid projection, the baked bilinear
/// lookup (one gather of a texel's four-texel square) and `lerp`, lane by lane in the same
/// order, so the same bits.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn noise8_avx2(
    tex: (&[u8], f32, Vec3, Vec3),
    wrapped: &[u8],
    p: &[Lanes; 3],
    n: &[Lanes; 3],
) -> [Lanes; 3] {
    use std::arch::x86_64::*;
    // SAFETY: (every intrinsic below) AVX2 is available (this function's contract); loads and
    // stores are unaligned ones of whole eight-lane arrays.
    unsafe {
        let ld = |v: &Lanes| _mm256_loadu_ps(v.as_ptr());
        let [r, g, b] = noise8_avx2_regs(
            tex,
            wrapped,
            [ld(&p[0]), ld(&p[1]), ld(&p[2])],
            [ld(&n[0]), ld(&n[1]), ld(&n[2])],
            None,
        );
        let mut o = [[0f32; LANES]; 3];
        _mm256_storeu_ps(o[0].as_mut_ptr(), r);
        _mm256_storeu_ps(o[1].as_mut_ptr(), g);
        _mm256_storeu_ps(o[2].as_mut_ptr(), b);
        o
    }
}

/// Bytes per row of [`noise_quads`]: `BAKE + 1` texel pairs.
const QUAD_ROW: usize = 2 * (crate::texture::BAKE + 1);

/// A baked noise tile (`BAKE` × `BAKE`, row-major) as rows of texel pairs: row `y` holds, for
/// `x` in `0..=BAKE`, the texel (x, y) and the one below it, (x, y + 1), both wrapping, so that
/// the 4 bytes at `y · QUAD_ROW + 2 · x` are the bilinear lookup's four texels (x, y),
/// (x, y + 1), (x + 1, y), (x + 1, y + 1).
fn noise_quads(baked: &[u8]) -> std::sync::Arc<[u8]> {
    use crate::texture::BAKE;
    assert_eq!(baked.len(), BAKE * BAKE);
    let mut v = Vec::with_capacity(QUAD_ROW * BAKE);
    for y in 0..BAKE {
        for x in 0..=BAKE {
            v.push(baked[y * BAKE + x % BAKE]);
            v.push(baked[((y + 1) % BAKE) * BAKE + x % BAKE]);
        }
    }
    std::sync::Arc::from(v)
}

/// The registers of [`noise8_avx2`]: points and normals in, red, green and blue out.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn noise8_avx2_regs(
    tex: (&[u8], f32, Vec3, Vec3),
    wrapped: &[u8],
    [px, py, pz]: [std::arch::x86_64::__m256; 3],
    [nx, ny, nz]: [std::arch::x86_64::__m256; 3],
    ahead: Option<&mut std::arch::x86_64::__m256i>,
) -> [std::arch::x86_64::__m256; 3] {
    use crate::texture::{BAKE, BAKE_RES};
    use std::arch::x86_64::*;
    let (baked, inv_scale, c1, c2) = tex;
    assert_eq!(baked.len(), BAKE * BAKE);
    assert_eq!(wrapped.len(), QUAD_ROW * BAKE);
    // SAFETY: (every intrinsic below) AVX2 is available (this function's contract); the reads
    // take 4 bytes of `wrapped` at byte offsets 2·(y·(BAKE + 1) + x) = y·QUAD_ROW + 2·x with
    // x, y < BAKE (masked below), so at most (BAKE − 1)·QUAD_ROW + 2·BAKE + 2 = BAKE·QUAD_ROW
    // bytes in: inside its length (asserted above).
    unsafe {
        let s = _mm256_set1_ps;
        let (add, mul, sub) = (_mm256_add_ps, _mm256_mul_ps, _mm256_sub_ps);
        // solid projection: the two world axes across the normal's dominant axis
        let abs = |v| _mm256_andnot_ps(s(-0.0), v);
        let (bx, by, bz) = (abs(nx), abs(ny), abs(nz));
        let ge = |a, b| _mm256_cmp_ps::<_CMP_GE_OQ>(a, b);
        let zdom = _mm256_and_ps(ge(bz, bx), ge(bz, by));
        let xdom = ge(bx, by);
        // z dominant: (x, y); else x dominant: (y, z); else (x, z)
        let u = _mm256_blendv_ps(_mm256_blendv_ps(px, py, xdom), px, zdom);
        let v = _mm256_blendv_ps(pz, py, zdom);
        let (qx, qy) =
            (mul(mul(u, s(inv_scale)), s(BAKE_RES as f32)), mul(mul(v, s(inv_scale)), s(BAKE_RES as f32)));
        // floor_i: the floor of the clamped value (NaN kept; −0.0 stays −0.0, only subtracted
        // from the value: the same bits) and its conversion (exact)
        let floor_i = |x| {
            let f = _mm256_floor_ps(_mm256_min_ps(s(1_073_741_824.0), _mm256_max_ps(s(-1_073_741_824.0), x)));
            (_mm256_cvttps_epi32(f), f)
        };
        let (ix, fx) = floor_i(qx);
        let (iy, fy) = floor_i(qy);
        let (tx, ty) = (sub(qx, fx), sub(qy, fy));
        let mask = _mm256_set1_epi32(BAKE as i32 - 1);
        let x0 = _mm256_and_si256(ix, mask);
        let y0 = _mm256_and_si256(iy, mask);
        const { assert!(BAKE == 1 << 9) };
        // texels (x0, y0), (x0, y1), (x1, y0), (x1, y1) (wrapping) in the bytes of one word at
        // y0·QUAD_ROW + 2·x0
        let idx = _mm256_add_epi32(_mm256_add_epi32(_mm256_slli_epi32::<9>(y0), y0), x0);
        let g = _mm256_i32gather_epi32::<2>(wrapped.as_ptr() as *const i32, idx);
        if let Some(prev) = ahead {
            // Prefetch the words the next packet along the row is likely to read (each lane one
            // more step like its step since the row's last noise packet, clamped into the
            // table): the texels of far surfaces are apart and not in L1. Values unchanged.
            let last = (BAKE as i32 - 1) * (BAKE as i32 + 1) + BAKE as i32 - 1;
            let next = _mm256_sub_epi32(_mm256_add_epi32(idx, idx), *prev);
            let next =
                _mm256_min_epi32(_mm256_max_epi32(next, _mm256_setzero_si256()), _mm256_set1_epi32(last));
            *prev = idx;
            let mut at = [0i32; LANES];
            _mm256_storeu_si256(at.as_mut_ptr() as *mut __m256i, next);
            for k in at {
                // (0 ≤ k ≤ last: 2·k + 4 bytes inside the table, as the reads above)
                _mm_prefetch::<_MM_HINT_T0>(wrapped.as_ptr().add(2 * k as usize) as *const i8);
            }
        }
        let ff = _mm256_set1_epi32(0xff);
        let byte = |g| _mm256_cvtepi32_ps(_mm256_and_si256(g, ff));
        let (a, c) = (byte(g), byte(_mm256_srli_epi32::<8>(g)));
        let (b, d) = (byte(_mm256_srli_epi32::<16>(g)), _mm256_cvtepi32_ps(_mm256_srli_epi32::<24>(g)));
        let ab = add(a, mul(sub(b, a), tx));
        let cd = add(c, mul(sub(d, c), tx));
        let tt = mul(add(ab, mul(sub(cd, ab), ty)), s(1.0 / 255.0));
        // colour.lerp(colour2, t) = colour · (1 − t) + colour2 · t
        let omt = sub(s(1.0), tt);
        [
            add(mul(s(c1.x), omt), mul(s(c2.x), tt)),
            add(mul(s(c1.y), omt), mul(s(c2.y), tt)),
            add(mul(s(c1.z), omt), mul(s(c2.z), tt)),
        ]
    }
}

/// [`slab_t`] lane by lane, with the ray reciprocals `ix`, `iy`, `iz` in the cuboid's frame.
#[inline(always)]
fn slab_lanes(
    fp: &FramePrim,
    ix: &[f32; LANES],
    iy: &[f32; LANES],
    iz: &[f32; LANES],
    tt: &mut [f32; LANES],
) {
    let (lo, hi) = (fp.lo, fp.hi);
    // glam's min / max / max_element / min_element, spelled out
    let mn = |a: f32, b: f32| if a < b { a } else { b };
    let mx = |a: f32, b: f32| if a > b { a } else { b };
    for k in 0..LANES {
        let (ax, bx) = (lo.x * ix[k], hi.x * ix[k]);
        let (ay, by) = (lo.y * iy[k], hi.y * iy[k]);
        let (az, bz) = (lo.z * iz[k], hi.z * iz[k]);
        let tmin = mx(mn(ax, bx), mx(mn(ay, by), mn(az, bz)));
        let tmax = mn(mx(ax, bx), mn(mx(ay, by), mx(az, bz)));
        tt[k] = if tmin <= tmax && tmin >= NEAR { tmin } else { f32::INFINITY };
    }
}

/// [`sphere_t`] lane by lane: the rays `(lx, ly, lz)` in the sphere's frame from `o`.
#[inline(always)]
fn sphere_lanes(
    o: Vec3,
    lx: &[f32; LANES],
    ly: &[f32; LANES],
    lz: &[f32; LANES],
    r: f32,
    tt: &mut [f32; LANES],
) {
    let c = o.length_squared() - r * r;
    if c <= 0.0 {
        *tt = [f32::INFINITY; LANES];
        return;
    }
    for k in 0..LANES {
        let a = lx[k] * lx[k] + ly[k] * ly[k] + lz[k] * lz[k];
        let b = o.x * lx[k] + o.y * ly[k] + o.z * lz[k];
        let disc = b * b - a * c;
        let t = c / (-b + disc.max(0.0).sqrt());
        tt[k] = if b < 0.0 && disc >= 0.0 && t >= NEAR { t } else { f32::INFINITY };
    }
}

/// The cylinder of [`intersect`] lane by lane (side, then the cap facing the origin `o`), the rays
/// `(lx, ly, lz)` in its frame.
#[inline(always)]
fn cylinder_lanes(
    o: Vec3,
    lx: &[f32; LANES],
    ly: &[f32; LANES],
    lz: &[f32; LANES],
    radius: f32,
    half_height: f32,
    tt: &mut [f32; LANES],
) {
    let c = o.x * o.x + o.y * o.y - radius * radius;
    let rr = radius * radius;
    // the cap the origin is beyond, if any, and the sign of lz that reaches it
    let (cap, zc, down) = if o.z > half_height {
        (true, half_height, true)
    } else if o.z < -half_height {
        (true, -half_height, false)
    } else {
        (false, 0.0, false)
    };
    for k in 0..LANES {
        let mut best = f32::INFINITY;
        if c > 0.0 {
            let a = lx[k] * lx[k] + ly[k] * ly[k];
            let b = o.x * lx[k] + o.y * ly[k];
            let disc = b * b - a * c;
            let t = c / (-b + disc.max(0.0).sqrt());
            let z = o.z + t * lz[k];
            if a > 0.0 && disc >= 0.0 && b < 0.0 && t >= NEAR && z.abs() <= half_height {
                best = t;
            }
        }
        if cap {
            let t = (zc - o.z) / lz[k];
            let x = o.x + t * lx[k];
            let y = o.y + t * ly[k];
            let facing = if down { lz[k] < 0.0 } else { lz[k] > 0.0 };
            if facing && t >= NEAR && x * x + y * y <= rr && t < best {
                best = t;
            }
        }
        tt[k] = best;
    }
}

/// `v` rounded to the nearest integer in 0..=255 (ties to even; NaN → 0), branch-free so that
/// row loops vectorise: 2^23 + v has the rounded value in its low mantissa bits.
#[inline(always)]
#[allow(clippy::manual_clamp)] // max/min, unlike clamp, map NaN to 0
fn to_u8(v: f32) -> u8 {
    (v.max(0.0).min(255.0) + 8_388_608.0).to_bits() as u8
}

/// The slab test of a cuboid with the reciprocal `inv` of the ray in its local frame.
#[inline(always)]
fn slab_t(fp: &FramePrim, inv: Vec3) -> f32 {
    let t1 = fp.lo * inv;
    let t2 = fp.hi * inv;
    let tmin = t1.min(t2).max_element();
    let tmax = t1.max(t2).min_element();
    if tmin <= tmax && tmin >= NEAR { tmin } else { f32::INFINITY }
}

/// Smallest t >= NEAR with the ray (camera origin, direction d in the camera frame) entering the
/// primitive from outside; infinity if none.
#[inline(always)]
fn intersect(fp: &FramePrim, d: Vec3) -> f32 {
    let o = fp.origin;
    let dl = fp.rot * d;
    match fp.shape {
        Shape::Cuboid { .. } => slab_t(fp, dl.recip()),
        Shape::Sphere { radius } => sphere_t(o, dl, radius),
        Shape::Cylinder { radius, half_height } => {
            let mut best = f32::INFINITY;
            // side
            let a = dl.x * dl.x + dl.y * dl.y;
            let c = o.x * o.x + o.y * o.y - radius * radius;
            if a > 0.0 && c > 0.0 {
                let b = o.x * dl.x + o.y * dl.y;
                let disc = b * b - a * c;
                if disc >= 0.0 && b < 0.0 {
                    let t = c / (-b + disc.sqrt());
                    let z = o.z + t * dl.z;
                    if t >= NEAR && z.abs() <= half_height {
                        best = t;
                    }
                }
            }
            // caps
            if o.z > half_height && dl.z < 0.0 || o.z < -half_height && dl.z > 0.0 {
                let zc = if o.z > 0.0 { half_height } else { -half_height };
                let t = (zc - o.z) / dl.z;
                let x = o.x + t * dl.x;
                let y = o.y + t * dl.y;
                if t >= NEAR && x * x + y * y <= radius * radius && t < best {
                    best = t;
                }
            }
            best
        }
        Shape::Capsule { radius, half_height } => {
            let mut best = f32::INFINITY;
            let a = dl.x * dl.x + dl.y * dl.y;
            let c = o.x * o.x + o.y * o.y - radius * radius;
            if a > 0.0 && c > 0.0 {
                let b = o.x * dl.x + o.y * dl.y;
                let disc = b * b - a * c;
                if disc >= 0.0 && b < 0.0 {
                    let t = c / (-b + disc.sqrt());
                    let z = o.z + t * dl.z;
                    if t >= NEAR && z.abs() <= half_height {
                        best = t;
                    }
                }
            }
            for zc in [half_height, -half_height] {
                let t = sphere_t(o - Vec3::new(0.0, 0.0, zc), dl, radius);
                if t < best {
                    best = t;
                }
            }
            best
        }
    }
}

#[inline(always)]
fn sphere_t(o: Vec3, d: Vec3, r: f32) -> f32 {
    // |o + t d|^2 = r^2, entry root, numerically stable form
    let a = d.length_squared();
    let b = o.dot(d);
    let c = o.length_squared() - r * r;
    if c <= 0.0 || b >= 0.0 {
        return f32::INFINITY;
    }
    let disc = b * b - a * c;
    if disc < 0.0 {
        return f32::INFINITY;
    }
    let t = c / (-b + disc.sqrt());
    if t >= NEAR { t } else { f32::INFINITY }
}

/// Outward unit normal (world frame) at the hit of ray `d` at `t`: a cuboid's is its face's axis.
#[inline(always)]
fn normal_world(fp: &FramePrim, p: &Prim, d: Vec3, t: f32) -> Vec3 {
    if let Shape::Cuboid { .. } = fp.shape {
        let l = fp.origin + (fp.rot * d) * t;
        let q = (l * p.inv_half).abs();
        if q.x >= q.y && q.x >= q.z {
            p.rot.x_axis * l.x.signum()
        } else if q.y >= q.z {
            p.rot.y_axis * l.y.signum()
        } else {
            p.rot.z_axis * l.z.signum()
        }
    } else {
        p.rot * normal_local(fp, d, t)
    }
}

/// Outward unit normal (local frame) at the hit of ray `d` at `t`.
#[inline(always)]
fn normal_local(fp: &FramePrim, d: Vec3, t: f32) -> Vec3 {
    let p = fp.origin + (fp.rot * d) * t;
    match fp.shape {
        Shape::Cuboid { half_extents: h } => {
            let q = (p / h).abs();
            if q.x >= q.y && q.x >= q.z {
                Vec3::new(p.x.signum(), 0.0, 0.0)
            } else if q.y >= q.z {
                Vec3::new(0.0, p.y.signum(), 0.0)
            } else {
                Vec3::new(0.0, 0.0, p.z.signum())
            }
        }
        Shape::Sphere { .. } => p.normalize_or(Vec3::Z),
        Shape::Cylinder { radius, half_height } => {
            let rr = (p.x * p.x + p.y * p.y).sqrt();
            if (p.z.abs() - half_height).abs() < (rr - radius).abs() {
                Vec3::new(0.0, 0.0, p.z.signum())
            } else {
                Vec3::new(p.x, p.y, 0.0).normalize_or(Vec3::X)
            }
        }
        Shape::Capsule { half_height, .. } => {
            let z = p.z.clamp(-half_height, half_height);
            (p - Vec3::new(0.0, 0.0, z)).normalize_or(Vec3::Z)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{look_at, pinhole};
    use stereo_vision::Distortion;

    #[test]
    fn noise_quads_hold_each_texel_with_its_neighbours() {
        use crate::texture::BAKE;
        let baked: Vec<u8> = (0..BAKE * BAKE).map(|k| (hash64(k as u64) >> 7) as u8).collect();
        let q = noise_quads(&baked);
        assert_eq!(q.len(), QUAD_ROW * BAKE);
        let t = |x: usize, y: usize| baked[(y % BAKE) * BAKE + x % BAKE];
        for y in 0..BAKE {
            for x in 0..BAKE {
                let o = y * QUAD_ROW + 2 * x;
                assert_eq!(q[o..o + 4], [t(x, y), t(x, y + 1), t(x + 1, y), t(x + 1, y + 1)], "({x}, {y})");
            }
        }
    }

    /// The AVX2 baked-noise packets (with and without the prefetch of the next packet's words)
    /// against the scalar bilinear lookup, lane by lane, at random points and at the texels of the
    /// tile's edges and wrap (negative, 0, BAKE − 1, BAKE, multiples), fractions 0 and near 1,
    /// all three projections; on a tile of random bytes (neighbours differ: one texel read
    /// wrong changes the colour) and on the real tiles of the MiRo room. (The AVX2 kernel is
    /// one function whatever the level above AVX2; the portable level is the scalar lookup.)
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn baked_noise_packets_give_the_bits_of_the_scalar_lookup() {
        use crate::texture::{BAKE, BAKE_RES, baked_bilinear, solid_uv};
        use rand::{Rng, SeedableRng};
        if !simd::Level::Avx2.supported() {
            eprintln!("no AVX2 on this CPU: the AVX2 noise kernel is not run");
            return;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let random: Vec<u8> = (0..BAKE * BAKE).map(|_| rng.random::<u8>()).collect();
        let mut tiles: Vec<(Vec<u8>, f32, Vec3, Vec3)> =
            vec![(random, 1.0 / 0.05, Vec3::new(0.9, 0.5, 0.1), Vec3::new(0.1, 0.4, 0.8))];
        let room = Renderer::new(&Scene::builtin("miro_room").unwrap());
        for t in &room.textures {
            if let Some((b, inv, c1, c2)) = t.baked_noise_parts() {
                tiles.push((b.to_vec(), inv, c1, c2));
            }
        }
        assert!(tiles.len() >= 3);
        let b = BAKE as i32;
        let edges = [-2 * b - 1, -b, -1, 0, 1, b - 1, b, 3 * b - 1];
        let mut checked = 0usize;
        for (baked, inv, c1, c2) in &tiles {
            let tile: &[u8; BAKE * BAKE] = baked.as_slice().try_into().unwrap();
            let quads = noise_quads(baked);
            // a texture coordinate whose texel is `i` and fraction `f` (world units)
            let at = |i: i32, f: f32| (i as f32 + f) / (BAKE_RES as f32 * inv);
            for round in 0..600 {
                let (mut p, mut n) = ([[0f32; LANES]; 3], [[0f32; LANES]; 3]);
                for k in 0..LANES {
                    let mut coord = || {
                        let i = if rng.random::<f32>() < 0.5 {
                            edges[rng.random_range(0..edges.len())]
                        } else {
                            rng.random_range(-3 * BAKE as i32..3 * BAKE as i32)
                        };
                        let f = match rng.random_range(0..4) {
                            0 => 0.0,
                            1 => 0.999_9,
                            _ => rng.random::<f32>(),
                        };
                        at(i, f)
                    };
                    (p[0][k], p[1][k], p[2][k]) = (coord(), coord(), coord());
                    // dominant axis by lane and round; random signs and small other components
                    let mut v = [rng.random::<f32>() * 0.5 - 0.25, rng.random::<f32>() * 0.5 - 0.25, 0.0];
                    v[2] = if rng.random::<bool>() { 1.0 } else { -1.0 };
                    let axis = (k + round) % 3;
                    v.swap(2, axis);
                    (n[0][k], n[1][k], n[2][k]) = (v[0], v[1], v[2]);
                }
                let want: Vec<Vec3> = (0..LANES)
                    .map(|k| {
                        let (pk, nk) =
                            (Vec3::new(p[0][k], p[1][k], p[2][k]), Vec3::new(n[0][k], n[1][k], n[2][k]));
                        c1.lerp(*c2, baked_bilinear(tile, solid_uv(pk, nk) * *inv))
                    })
                    .collect();
                let tex = (&baked[..], *inv, *c1, *c2);
                // SAFETY: the CPU has AVX2 (checked at the start).
                let (plain, ahead) = unsafe {
                    use std::arch::x86_64::*;
                    let ld = |v: &Lanes| _mm256_loadu_ps(v.as_ptr());
                    let mut prev = _mm256_set1_epi32(round as i32 * 977 - 200_000);
                    let c = noise8_avx2_regs(
                        tex,
                        &quads,
                        [ld(&p[0]), ld(&p[1]), ld(&p[2])],
                        [ld(&n[0]), ld(&n[1]), ld(&n[2])],
                        Some(&mut prev),
                    );
                    let mut o = [[0f32; LANES]; 3];
                    for (o, c) in o.iter_mut().zip(c) {
                        _mm256_storeu_ps(o.as_mut_ptr(), c);
                    }
                    (noise8_avx2(tex, &quads, &p, &n), o)
                };
                for k in 0..LANES {
                    for (c, w) in [want[k].x, want[k].y, want[k].z].into_iter().enumerate() {
                        assert_eq!(plain[c][k].to_bits(), w.to_bits(), "lane {k} {p:?} {n:?}");
                        assert_eq!(ahead[c][k].to_bits(), w.to_bits(), "lane {k} (prefetching)");
                    }
                }
                checked += 1;
            }
        }
        assert_eq!(checked, 600 * tiles.len());
    }

    #[test]
    fn every_level_gives_the_portable_images() {
        let scene = Scene::builtin("miro_room").unwrap();
        let r = Renderer::new(&scene);
        let cam = CameraModel::new(
            pinhole(96, 54, 116.0, Distortion::from_array([-0.05, 0.01, 0.0, 0.0, 0.0])).unwrap(),
        );
        let mut out = Vec::new();
        let levels: Vec<_> = std::iter::once(simd::Level::Portable).chain(simd::levels()).collect();
        for &level in &levels {
            let mut v = Vec::new();
            for (eye, target) in [((3.5, 6.5, 0.25), (2.0, 4.0, 0.3)), ((1.0, 1.0, 1.2), (6.0, 8.0, 0.2))] {
                // with and without pixel noise
                for noise_sigma in [2.0, 0.0] {
                    let s = RenderSettings { noise_sigma, noise_seed: 5, parallel: false };
                    let pose = look_at(Vec3::from(eye), Vec3::from(target), Vec3::Z);
                    let mut rgb = rgb_image(96, 54);
                    let mut depth = depth_image(96, 54);
                    r.render_at(level, &cam, &pose, &s, Some(&mut rgb), Some(&mut depth));
                    v.push((rgb, depth.data().iter().map(|d| d.to_bits()).collect::<Vec<_>>()));
                }
            }
            out.push(v);
        }
        assert!(out[0].iter().any(|(rgb, _)| rgb.data().iter().any(|&c| c > 0)), "blank images");
        for (level, o) in levels.iter().zip(&out).skip(1) {
            assert!(*o == out[0], "level {level} differs from the portable build");
        }
    }

    #[test]
    fn the_uav_course_in_colour_is_the_same_at_every_level() {
        // spheres and the floor wearing Noise materials (the AVX2 shading packets), bricks, wood
        let r = Renderer::new(&crate::uav::Course::builtin("uav_train").unwrap().scene);
        let cams = [
            CameraModel::new(pinhole(256, 256, 60.0, Distortion::NONE).unwrap()),
            CameraModel::new(
                pinhole(101, 67, 100.0, Distortion::from_array([-0.25, 0.06, 0.002, -0.001, 0.0])).unwrap(),
            ),
        ];
        let views = [
            ((0.0, 0.0, 2.0), (40.0, 0.0, 2.0)),
            ((5.0, 2.0, 3.5), (8.0, -0.5, 0.0)),
            ((14.0, -4.0, 1.0), (16.5, 0.5, 3.0)),
        ];
        let levels: Vec<_> = std::iter::once(simd::Level::Portable).chain(simd::levels()).collect();
        let s = RenderSettings { noise_sigma: 2.0, noise_seed: 9, parallel: false };
        for cam in &cams {
            for (eye, target) in views {
                let pose = look_at(Vec3::from(eye), Vec3::from(target), Vec3::Z);
                let imgs: Vec<RgbImage> = levels
                    .iter()
                    .map(|&level| {
                        let mut rgb = rgb_image(cam.width(), cam.height());
                        r.render_at(level, cam, &pose, &s, Some(&mut rgb), None);
                        rgb
                    })
                    .collect();
                assert!(imgs[0].data().iter().any(|&c| c > 0), "blank image");
                for (level, img) in levels.iter().zip(&imgs).skip(1) {
                    assert!(*img == imgs[0], "level {level} differs from the portable build at {eye:?}");
                }
            }
        }
    }

    /// The whole-size workloads of `perf --only render` and more: both MiRo eyes at 640 × 360
    /// (pixel noise, depth too) at poses in the open, facing a wall from 0.4 m, in a corner and
    /// next to the table, and the UAV camera at 256 × 256 at its start and along the course; every
    /// level the CPU has gives the portable build's bits (the register packets against the
    /// row passes).
    #[test]
    fn the_full_size_workloads_give_the_portable_bits_at_every_level() {
        use crate::miro::{MiroConfig, MiroEnv, ObsMode};
        let scene = Scene::builtin("miro_room").unwrap();
        let r = Renderer::new(&scene);
        let cfg = MiroConfig { width: 640, height: 360, ..MiroConfig::room(ObsMode::Stereo) };
        let env = MiroEnv::new(cfg.clone(), 1).unwrap();
        let eye = CameraModel::new(crate::miro::eye_camera(&cfg).unwrap());
        let mut views = Vec::new();
        for (x, y, th) in
            [(3.5, 6.5, -2.0), (0.4, 4.5, 3.1), (0.45, 0.45, -2.4), (6.6, 8.6, 0.8), (2.2, 5.2, -1.6)]
        {
            let (left, right) = env.eye_poses(crate::Pose2::new(x, y, th));
            views.push((&r, &eye, left, 2.0));
            views.push((&r, &eye, right, 2.0));
        }
        let ucfg = crate::uav::UavConfig { parallel_render: false, ..Default::default() };
        let mut uenv = crate::uav::UavEnv::new(ucfg, 1).unwrap();
        rl_core::Env::reset(&mut uenv, Some(1)).unwrap();
        let ur = Renderer::new(&uenv.course().scene);
        let ucam = uenv.observer().camera.model.clone();
        views.push((&ur, &ucam, uenv.observer().camera.pose(&uenv.flight().pose()), 0.0));
        for (e, t) in [
            ((3.0, 0.0, 2.0), (8.0, -0.5, 1.0)),
            ((13.0, 0.5, 2.0), (16.0, 0.5, 2.5)),
            ((21.0, 1.5, 2.0), (24.0, 1.5, 2.0)),
            ((29.0, 0.0, 3.0), (32.0, -3.5, 0.5)),
        ] {
            views.push((&ur, &ucam, look_at(Vec3::from(e), Vec3::from(t), Vec3::Z), 0.0));
        }
        for (k, (r, cam, pose, noise_sigma)) in views.iter().enumerate() {
            let s = RenderSettings { noise_sigma: *noise_sigma, noise_seed: 7 + k as u64, parallel: false };
            let render = |level| {
                let mut rgb = rgb_image(cam.width(), cam.height());
                let mut depth = depth_image(cam.width(), cam.height());
                r.render_at(level, cam, pose, &s, Some(&mut rgb), Some(&mut depth));
                let mut rgb_only = rgb_image(cam.width(), cam.height());
                r.render_at(level, cam, pose, &s, Some(&mut rgb_only), None);
                assert!(rgb_only == rgb, "view {k}: the colour depends on the depth output");
                (rgb, depth.data().iter().map(|d| d.to_bits()).collect::<Vec<_>>())
            };
            let want = render(simd::Level::Portable);
            assert!(want.0.data().iter().any(|&c| c > 0), "view {k}: blank image");
            for level in simd::levels() {
                let got = render(level);
                assert!(got.1 == want.1, "view {k}: level {level} depth differs from the portable build");
                assert!(got.0 == want.0, "view {k}: level {level} colour differs from the portable build");
            }
        }
    }

    /// One ray at a time, as the renderer traced before packets: the floor, then the tile's
    /// candidates in order until the next cannot be nearer than the hit.
    fn trace_one(frame: &Frame, cands: &[(f32, u16)], d: Vec3) -> (f32, u16) {
        let inv_w = (frame.rc * d).recip();
        let mut best = f32::INFINITY;
        let mut id = u16::MAX;
        if let Some((n, k)) = frame.floor {
            let nd = n.dot(d);
            if nd < 0.0 && k < 0.0 {
                let tt = k / nd;
                if tt >= NEAR {
                    best = tt;
                }
            }
        }
        for &(zmin, pi) in cands {
            if zmin >= best {
                break;
            }
            let fp = &frame.prims[pi as usize];
            let tt = if fp.aligned { slab_t(fp, inv_w) } else { intersect(fp, d) };
            if tt < best {
                best = tt;
                id = pi;
            }
        }
        (best, id)
    }

    /// Every primitive kind (the integration tests' scene).
    const PRIMITIVES: &str = include_str!("../tests/scenes/primitives.toml");

    #[test]
    fn packets_trace_the_bits_of_one_ray_at_a_time() {
        let course = crate::uav::Course::builtin("uav_train").unwrap().scene;
        let scenes = [
            (Scene::from_toml_str(PRIMITIVES, "primitives.toml").unwrap(), Vec3::new(2.0, 0.0, 0.4)),
            (Scene::builtin("miro_room").unwrap(), Vec3::new(2.0, 4.0, 0.3)),
            (course, Vec3::new(20.0, 0.5, 2.0)),
        ];
        let cams = [
            CameraModel::new(pinhole(93, 61, 90.0, Distortion::NONE).unwrap()),
            CameraModel::new(
                pinhole(96, 64, 100.0, Distortion::from_array([-0.25, 0.06, 0.002, -0.001, 0.0])).unwrap(),
            ),
            CameraModel::new(pinhole(256, 256, 60.0, Distortion::NONE).unwrap()),
        ];
        let levels: Vec<_> = std::iter::once(simd::Level::Portable).chain(simd::levels()).collect();
        let mut hits = [0usize; 5];
        for (scene, target) in &scenes {
            let r = Renderer::new(scene);
            // views from around, from above (cylinder caps), from low down and from inside the ball
            let eyes = [
                Vec3::new(0.0, 0.0, 0.6),
                Vec3::new(0.3, 1.8, 1.5),
                Vec3::new(4.5, 1.0, 0.25),
                Vec3::new(1.6, -0.9, 2.5),
                Vec3::new(2.5, -0.6, 0.45),
                Vec3::new(0.0, 0.0, 2.0),
            ];
            for eye in eyes {
                let pose = look_at(eye, *target + Vec3::new(0.01, 0.0, 0.0), Vec3::Z);
                for cam in &cams {
                    let (w, h) = (cam.width(), cam.height());
                    let frame = r.prepare(cam, &pose);
                    let tile = cam.tile as usize;
                    let mut want = vec![(0f32, 0u16); w * h];
                    for j in 0..h {
                        for i in 0..w {
                            let t = (j / tile) * cam.tiles_x as usize + i / tile;
                            let c = &frame.cands[frame.offsets[t] as usize..frame.offsets[t + 1] as usize];
                            want[j * w + i] = trace_one(&frame, c, cam.rays[j * w + i]);
                        }
                    }
                    for (t, id) in &want {
                        if t.is_finite() {
                            let k = match r.prims.get(*id as usize).map(|p| p.shape) {
                                Some(Shape::Cuboid { .. }) => 0,
                                Some(Shape::Cylinder { .. }) => 1,
                                Some(Shape::Sphere { .. }) => 2,
                                Some(Shape::Capsule { .. }) => 3,
                                None => 4,
                            };
                            hits[k] += 1;
                        }
                    }
                    // the primitive ids of the packets (portable build), band by band
                    for ty in 0..cam.tiles_y as usize {
                        let rows = tile.min(h - ty * tile);
                        let (mut tb, mut ib) = (vec![0f32; w * tile], vec![0u16; w * tile]);
                        r.trace_band::<false>(&frame, ty, rows, &|_| (0, w), &mut tb, &mut ib);
                        for k in 0..rows * w {
                            let (t, id) = want[ty * tile * w + k];
                            assert_eq!((tb[k].to_bits(), ib[k]), (t.to_bits(), id), "pixel {k} of band {ty}");
                        }
                    }
                    // the depth images of every level
                    for &level in &levels {
                        let mut depth = depth_image(w, h);
                        let s = RenderSettings { parallel: false, ..Default::default() };
                        r.render_at(level, cam, &pose, &s, None, Some(&mut depth));
                        for (k, (d, (t, _))) in depth.data().iter().zip(&want).enumerate() {
                            assert_eq!(d.to_bits(), t.to_bits(), "pixel {k} level {level} eye {eye}");
                        }
                    }
                }
            }
        }
        // every kind of primitive (cuboid, cylinder, sphere, capsule) and the floor was hit
        assert!(hits.iter().all(|&n| n > 100), "hits per kind {hits:?}");
    }

    /// The primitives scene with its objects and floor wearing, in turn, each of a flat, checker,
    /// noise, wood, brick and chessboard material (every material on every primitive and the
    /// floor), with a directional and a point light.
    fn material_scenes() -> Vec<Scene> {
        use crate::scene::{Material, Pattern};
        let base = Scene::from_toml_str(PRIMITIVES, "primitives.toml").unwrap();
        let m = |name: &str, color: Vec3, color2: Vec3, pattern| Material {
            name: name.into(),
            color,
            color2,
            pattern,
        };
        let mats = vec![
            m("flat", Vec3::new(0.6, 0.3, 0.2), Vec3::ZERO, Pattern::Flat),
            m(
                "checker",
                Vec3::new(0.9, 0.9, 0.86),
                Vec3::new(0.2, 0.22, 0.25),
                Pattern::Checker { scale: 0.07 },
            ),
            m(
                "noise",
                Vec3::new(0.88, 0.86, 0.78),
                Vec3::new(0.1, 0.2, 0.6),
                Pattern::Noise { scale: 0.05, seed: 3 },
            ),
            m(
                "wood",
                Vec3::new(0.8, 0.62, 0.4),
                Vec3::new(0.5, 0.33, 0.18),
                Pattern::Wood { scale: 0.04, seed: 4 },
            ),
            m(
                "brick",
                Vec3::new(0.9, 0.36, 0.26),
                Vec3::new(0.85, 0.82, 0.76),
                Pattern::Brick { brick_size: [0.12, 0.05], mortar: 0.01, seed: 5 },
            ),
            m("board", Vec3::ONE, Vec3::splat(0.05), Pattern::Chessboard { square: 0.04, corners: [7, 5] }),
        ];
        (0..mats.len())
            .map(|r| {
                let mut sc = base.clone();
                sc.materials = mats.clone();
                for (k, o) in sc.objects.iter_mut().enumerate() {
                    o.material = (k + r) % mats.len();
                }
                sc.floor = sc.floor.map(|(h, _)| (h, r));
                sc.lights.push(Light::Point { position: Vec3::new(1.0, -1.0, 2.0), intensity: 0.4 });
                sc
            })
            .collect()
    }

    /// [`Renderer::shade8`] compiled for AVX2, for the tests.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::type_complexity)]
    unsafe fn shade8_avx2(
        r: &Renderer,
        frame: &Frame,
        rc: &Mat3,
        cpos: Vec3,
        id: u16,
        rays: &[Vec3],
        ts: &[f32],
    ) -> ([Lanes; 3], [Lanes; 3], [Lanes; 3]) {
        r.shade8::<true>(frame, rc, cpos, id, rays, ts)
    }

    /// One pixel's colour as the renderer shaded before packets and row passes: `shade1`, the
    /// lights in order, the colour and the noise of its row's window of the table.
    #[allow(clippy::too_many_arguments)]
    fn colour_one(
        r: &Renderer,
        frame: &Frame,
        rc: &Mat3,
        cpos: Vec3,
        s: &RenderSettings,
        (i, j): (usize, usize),
        d: Vec3,
        (t, id): (f32, u16),
    ) -> [u8; 3] {
        let (pw, n, a) = r.shade1(frame, rc, cpos, id, d, t);
        let mut lit = r.ambient;
        for l in &r.lights {
            match *l {
                Light::Directional { direction, intensity } => {
                    lit += intensity * (-direction).dot(n).max(0.0)
                }
                Light::Point { position, intensity } => {
                    lit += intensity * (position - pw).normalize_or_zero().dot(n).max(0.0)
                }
            }
        }
        if !t.is_finite() {
            lit = 1.0;
        }
        let c = a * (lit * 255.0);
        let key = hash64(s.noise_seed ^ 0x5eed_0f00_d15e_a5e1);
        let off = hash64(key ^ (j as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)) as usize;
        let mut o = [0u8; 3];
        for (k, (o, c)) in o.iter_mut().zip([c.x, c.y, c.z]).enumerate() {
            *o = if s.noise_sigma > 0.0 {
                to_u8(c + s.noise_sigma * noise_table()[off.wrapping_add(3 * i + k) & (NOISE_LEN - 1)])
            } else {
                to_u8(c)
            };
        }
        o
    }

    #[test]
    fn paired_packets_give_the_portable_bits_at_every_level() {
        // 16-pixel tiles (images wider than 200): each tile row's two whole packets are traced
        // together, then shaded; spans that start and end inside tiles leave single and partial
        // packets beside them
        let mut scenes = material_scenes();
        scenes.push(Scene::builtin("miro_room").unwrap());
        let (w, h) = (250usize, 72usize);
        let cam = CameraModel::new(
            pinhole(w, h, 110.0, Distortion::from_array([-0.2, 0.05, 0.001, -0.001, 0.0])).unwrap(),
        );
        assert_eq!(cam.tile, 16);
        let spans: Vec<(u32, u32)> = (0..h as u32)
            .map(|j| match j % 4 {
                0 => (0, w as u32),
                1 => (j % 17, w as u32 - j % 23),
                2 => (8, 24 + j % 9),
                _ => (3 + j % 13, 40 + (j * 7) % 200),
            })
            .collect();
        let eyes = [
            (Vec3::new(0.0, 0.0, 0.6), Vec3::new(2.0, 0.0, 0.4)),
            (Vec3::new(0.3, 1.8, 1.5), Vec3::new(2.0, 0.0, 0.4)),
            (Vec3::new(4.5, 1.0, 0.25), Vec3::new(2.0, 0.0, 0.4)),
            (Vec3::new(3.5, 6.5, 0.25), Vec3::new(2.0, 4.0, 0.3)),
            (Vec3::new(1.0, 1.0, 1.2), Vec3::new(6.0, 8.0, 0.2)),
        ];
        let levels: Vec<_> = simd::levels();
        let mut pixels = 0usize;
        for (si, scene) in scenes.iter().enumerate() {
            let r = Renderer::new(scene);
            for (ei, (eye, target)) in eyes.iter().enumerate() {
                let pose = look_at(*eye, *target + Vec3::new(0.01, 0.0, 0.0), Vec3::Z);
                let s = RenderSettings { noise_sigma: 2.0, noise_seed: 3 + ei as u64, parallel: false };
                let mut want = rgb_image(w, h);
                let mut want_d = depth_image(w, h);
                r.render_at(simd::Level::Portable, &cam, &pose, &s, Some(&mut want), Some(&mut want_d));
                pixels += want.data().chunks(3).filter(|c| c.iter().any(|&v| v > 0)).count();
                for &level in &levels {
                    let what = format!("scene {si}, eye {ei}, level {level}");
                    let mut rgb = rgb_image(w, h);
                    let mut depth = depth_image(w, h);
                    r.render_at(level, &cam, &pose, &s, Some(&mut rgb), Some(&mut depth));
                    assert!(rgb == want, "{what}: colour differs from the portable build");
                    let bits = |d: &DepthImage| d.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                    assert!(bits(&depth) == bits(&want_d), "{what}: depth differs from the portable build");
                    let mut rgb_only = rgb_image(w, h);
                    r.render_at(level, &cam, &pose, &s, Some(&mut rgb_only), None);
                    assert!(rgb_only == want, "{what}: colour without depth differs");
                    let mut srgb = Image::filled(w, h, 3, 7u8);
                    let mut sdepth = Image::filled(w, h, 1, -1.0f32);
                    r.render_spans_at(
                        level,
                        &cam,
                        &pose,
                        &s,
                        Some(&spans),
                        Some(&mut srgb),
                        Some(&mut sdepth),
                    );
                    for (j, &(a, b)) in spans.iter().enumerate() {
                        for i in 0..w {
                            let inside = (a as usize..b as usize).contains(&i);
                            for c in 0..3 {
                                let v = if inside { want.get(i, j, c) } else { 7 };
                                assert_eq!(srgb.get(i, j, c), v, "{what}: span rgb ({i}, {j})");
                            }
                            let v = if inside { want_d.get(i, j, 0).to_bits() } else { (-1.0f32).to_bits() };
                            assert_eq!(sdepth.get(i, j, 0).to_bits(), v, "{what}: span depth ({i}, {j})");
                        }
                    }
                }
            }
        }
        assert!(pixels > scenes.len() * eyes.len() * w * h / 2, "mostly blank images");
    }

    #[test]
    fn shading_packets_give_the_bits_of_one_pixel_at_a_time() {
        let mut scenes = material_scenes();
        scenes.push(Scene::builtin("miro_room").unwrap());
        scenes.push(crate::uav::Course::builtin("uav_train").unwrap().scene);
        let cams = [
            CameraModel::new(pinhole(93, 61, 90.0, Distortion::NONE).unwrap()),
            CameraModel::new(
                pinhole(96, 64, 100.0, Distortion::from_array([-0.25, 0.06, 0.002, -0.001, 0.0])).unwrap(),
            ),
        ];
        let levels: Vec<_> = std::iter::once(simd::Level::Portable).chain(simd::levels()).collect();
        // eight-pixel packets shaded, per (primitive kind or floor, material kind)
        let mut packets = std::collections::HashMap::<(usize, String), usize>::new();
        let mut sky = 0usize;
        for (si, scene) in scenes.iter().enumerate() {
            let r = Renderer::new(scene);
            let eyes = [
                (Vec3::new(0.0, 0.0, 0.6), Vec3::new(2.0, 0.0, 0.4)),
                (Vec3::new(0.3, 1.8, 1.5), Vec3::new(2.0, 0.0, 0.4)),
                (Vec3::new(4.5, 1.0, 0.25), Vec3::new(2.0, 0.0, 0.4)),
                (Vec3::new(1.6, -0.9, 2.5), Vec3::new(2.0, 0.0, 0.4)),
                (Vec3::new(3.5, 6.5, 0.25), Vec3::new(2.0, 4.0, 0.3)),
                (Vec3::new(0.0, 0.0, 2.0), Vec3::new(20.0, 0.5, 2.0)),
                (Vec3::new(5.0, 2.0, 3.5), Vec3::new(8.0, -0.5, 0.0)),
            ];
            for (eye, target) in eyes {
                let pose = look_at(eye, target + Vec3::new(0.01, 0.0, 0.0), Vec3::Z);
                let rc = Mat3::from_quat(pose.rotation);
                let cpos = pose.translation;
                for cam in &cams {
                    let (w, h) = (cam.width(), cam.height());
                    let frame = r.prepare(cam, &pose);
                    let tile = cam.tile as usize;
                    let (mut tb, mut ib) = (vec![0f32; w * h], vec![0u16; w * h]);
                    for ty in 0..cam.tiles_y as usize {
                        let rows = tile.min(h - ty * tile);
                        let k = ty * tile * w;
                        r.trace_band::<false>(&frame, ty, rows, &|_| (0, w), &mut tb[k..], &mut ib[k..]);
                    }
                    // every window of eight pixels on one primitive, at every level
                    for j in 0..h {
                        for i in 0..w - LANES + 1 {
                            let o = j * w + i;
                            let (ts, ids) = (&tb[o..o + LANES], &ib[o..o + LANES]);
                            if ts.iter().all(|t| !t.is_finite()) {
                                sky += 1;
                            }
                            if !(ids.iter().all(|&k| k == ids[0]) && ts.iter().all(|t| t.is_finite())) {
                                continue;
                            }
                            let rays = &cam.rays[o..o + LANES];
                            let id = ids[0];
                            let (shape, mat) = match r.prims.get(id as usize) {
                                Some(p) => (p.shape as Shape, p.material),
                                None => (Shape::Sphere { radius: 0.0 }, r.floor.unwrap().1),
                            };
                            let kind = match (id == u16::MAX, shape) {
                                (true, _) => 0,
                                (_, Shape::Cuboid { .. }) => 1,
                                (_, Shape::Sphere { .. }) => 2,
                                (_, Shape::Cylinder { .. }) => 3,
                                (_, Shape::Capsule { .. }) => 4,
                            };
                            *packets.entry((kind, scene.materials[mat].name.clone())).or_default() += 1;
                            for &level in &levels {
                                let got = match level {
                                    #[cfg(target_arch = "x86_64")]
                                    l if l >= simd::Level::Avx2 && simd::Level::Avx2.supported() => {
                                        // SAFETY: the CPU has AVX2 (checked above).
                                        unsafe { shade8_avx2(&r, &frame, &rc, cpos, id, rays, ts) }
                                    }
                                    _ => r.shade8::<false>(&frame, &rc, cpos, id, rays, ts),
                                };
                                for k in 0..LANES {
                                    let (p, n, a) = r.shade1(&frame, &rc, cpos, id, rays[k], ts[k]);
                                    let lane = |v: &[Lanes; 3]| Vec3::new(v[0][k], v[1][k], v[2][k]);
                                    for (g, want, what) in [
                                        (lane(&got.0), p, "point"),
                                        (lane(&got.1), n, "normal"),
                                        (lane(&got.2), a, "albedo"),
                                    ] {
                                        assert_eq!(
                                            g.to_array().map(f32::to_bits),
                                            want.to_array().map(f32::to_bits),
                                            "{what} of pixel ({}, {j}), scene {si}, level {level}, eye {eye}",
                                            i + k
                                        );
                                    }
                                }
                            }
                        }
                    }
                    // whole images at every level: the colours of one pixel at a time
                    let s = RenderSettings { noise_sigma: 2.0, noise_seed: si as u64, parallel: false };
                    for &level in &levels {
                        let mut rgb = rgb_image(w, h);
                        r.render_at(level, cam, &pose, &s, Some(&mut rgb), None);
                        for j in 0..h {
                            for i in 0..w {
                                let o = j * w + i;
                                let want = colour_one(
                                    &r,
                                    &frame,
                                    &rc,
                                    cpos,
                                    &s,
                                    (i, j),
                                    cam.rays[o],
                                    (tb[o], ib[o]),
                                );
                                let got = [rgb.get(i, j, 0), rgb.get(i, j, 1), rgb.get(i, j, 2)];
                                assert_eq!(
                                    got, want,
                                    "pixel ({i}, {j}), scene {si}, level {level}, eye {eye}"
                                );
                            }
                        }
                    }
                }
            }
        }
        // every material on every primitive kind and the floor, in packets (and the sky)
        for kind in 0..5 {
            for m in ["flat", "checker", "noise", "wood", "brick", "board"] {
                let n = packets.get(&(kind, m.to_string())).copied().unwrap_or(0);
                assert!(n >= 20, "{n} packets of {m} on primitive kind {kind}: {packets:?}");
            }
        }
        assert!(sky > 1000, "{sky} packets of sky");
    }

    #[test]
    fn spans_render_the_same_bits_as_whole_images_and_leave_the_rest() {
        let scene = Scene::builtin("miro_room").unwrap();
        let r = Renderer::new(&scene);
        let (w, h) = (96usize, 54usize);
        let cam = CameraModel::new(
            pinhole(w, h, 116.0, Distortion::from_array([-0.05, 0.01, 0.0, 0.0, 0.0])).unwrap(),
        );
        // spans of every kind: empty, whole rows, one pixel, ranges crossing tile borders
        let spans: Vec<(u32, u32)> = (0..h as u32)
            .map(|j| match j % 5 {
                0 => (0, 0),
                1 => (0, w as u32),
                2 => (j, j + 1),
                _ => (j / 2, (j / 2 + 37).min(w as u32)),
            })
            .collect();
        let pose = look_at(Vec3::new(3.5, 6.5, 0.25), Vec3::new(2.0, 4.0, 0.3), Vec3::Z);
        let levels: Vec<_> = std::iter::once(simd::Level::Portable).chain(simd::levels()).collect();
        for parallel in [false, true] {
            let s = RenderSettings { noise_sigma: 2.0, noise_seed: 5, parallel };
            for &level in &levels {
                let mut rgb = rgb_image(w, h);
                let mut depth = depth_image(w, h);
                r.render_at(level, &cam, &pose, &s, Some(&mut rgb), Some(&mut depth));
                let mut srgb = Image::filled(w, h, 3, 7u8);
                let mut sdepth = Image::filled(w, h, 1, -1.0f32);
                r.render_spans_at(level, &cam, &pose, &s, Some(&spans), Some(&mut srgb), Some(&mut sdepth));
                for (j, &(a, b)) in spans.iter().enumerate() {
                    for i in 0..w {
                        let inside = (a as usize..b as usize).contains(&i);
                        for c in 0..3 {
                            let want = if inside { rgb.get(i, j, c) } else { 7 };
                            assert_eq!(srgb.get(i, j, c), want, "rgb ({i}, {j}) level {level}");
                        }
                        let want = if inside { depth.get(i, j, 0).to_bits() } else { (-1.0f32).to_bits() };
                        assert_eq!(sdepth.get(i, j, 0).to_bits(), want, "depth ({i}, {j}) level {level}");
                    }
                }
            }
        }
    }
}
