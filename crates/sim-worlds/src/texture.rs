//! Procedural materials evaluated at a surface point: flat, checker, value noise, wood, brick, and a
//! printed calibration chessboard.
//!
//! Textures are solid-projected: the 2-D texture coordinates are the two world axes across the
//! dominant axis of the surface normal (floor: x, y; walls: the horizontal axis and z), so bricks
//! lie horizontally on walls and no UV mapping is needed. Noise uses a seeded 64 × 64 lattice
//! (ChaCha8), so the same seed gives the same texture on every machine. The 3-octave `Noise`
//! pattern is periodic over the lattice and baked once per seed into a 512 × 512 tile (8 texels a
//! cell), looked up bilinearly; wood and brick are evaluated per point. The renderer evaluates
//! eight points at once (`TextureEval::albedo8`: lanes, in AVX2 registers for wood and brick;
//! wood reads its lattice by windows of three rows or columns where the eight points' cells
//! allow, else by gathers) with the bits of one point at a time.
//!
//! The chessboard is the one object-mapped material: its squares lie in the local x–y plane of the
//! one object that wears it (the renderer hands the texture that object's pose, also after
//! [`crate::render::Renderer::set_pose`]), centred on the object, so a board keeps its pattern
//! whatever its pose. See [`crate::chessboard`].

use crate::scene::{Material, Pattern};
use glam::{Vec2, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

const N: usize = 64;
/// Values repeated after each row of the padded lattice (one AVX2 load's worth).
const PAD: usize = 8;
/// Baked noise texels per lattice cell, and the side of a baked tile (the lattice period).
pub(crate) const BAKE_RES: usize = 8;
pub(crate) const BAKE: usize = N * BAKE_RES;

type Baked = Arc<[u8; BAKE * BAKE]>;

/// A material prepared for fast evaluation.
#[derive(Debug, Clone)]
pub struct TextureEval {
    color: Vec3,
    color2: Vec3,
    kind: Kind,
    /// 1 / scale.
    inv_scale: f32,
    lattice: Box<[f32; N * N]>,
    /// `Wood`: the lattice with each row followed by its first `PAD` values (rows of `N + PAD`),
    /// then the same of its transpose (`[x][y]`): eight values of a row (or column) from any
    /// start in one load, for the AVX2 lanes; empty for other patterns.
    padded: Vec<f32>,
    /// `Noise`: the periodic 3-octave noise baked once per seed (contrast applied, 0..=255).
    baked: Option<Baked>,
    brick: [f32; 3],
    seed_hash: u32,
    /// Chessboard: (1 / square, inner corners per row, inner corners per column).
    board: [f32; 3],
    /// Chessboard: `local_from_world` of the object wearing it (rotation, then the object's
    /// position, subtracted first).
    frame: (glam::Mat3, Vec3),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Flat,
    Checker,
    Noise,
    Wood,
    Brick,
    Chessboard,
}

/// `floor(x)` as an integer and as a float, without a libm call or a branch (the default x86-64
/// target has no SSE4.1 `roundss`): truncation, corrected for negative non-integers. Exact for
/// |x| < 2^30 (beyond, `x` is clamped: texture coordinates are never that large).
#[inline(always)]
fn floor_i(x: f32) -> (i32, f32) {
    let x = x.clamp(-1_073_741_824.0, 1_073_741_824.0);
    let t = x as i32;
    let tf = t as f32;
    let m = tf > x;
    (t - m as i32, if m { tf - 1.0 } else { tf })
}

/// `x.fract()` (`x - trunc(x)`) without a libm call or a branch; exact for |x| < 2^30.
#[inline(always)]
fn fract(x: f32) -> f32 {
    x - (x.clamp(-1_073_741_824.0, 1_073_741_824.0) as i32 as f32)
}

/// `sin(2π r)` for |r| < 2^22 by a degree-7 polynomial on [-π/2, π/2] (error below 2e-4, far
/// under one 8-bit level in the wood rings), no libm call.
#[inline(always)]
fn sin_turns(r: f32) -> f32 {
    // s in [-0.5, 0.5], then folded into [-0.25, 0.25] (sin(π - x) = sin x).
    let mut s = r - (r + 12_582_912.0 - 12_582_912.0);
    if s > 0.25 {
        s = 0.5 - s;
    } else if s < -0.25 {
        s = -0.5 - s;
    }
    let x = s * std::f32::consts::TAU;
    let x2 = x * x;
    x * (1.0 + x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0))))
}

#[inline]
fn hash2(x: i32, y: i32, s: u32) -> u32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ s.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5bd1_e995);
    h ^ (h >> 15)
}

impl TextureEval {
    pub fn new(m: &Material) -> Self {
        let (kind, scale, seed) = match m.pattern {
            Pattern::Flat => (Kind::Flat, 1.0, 0),
            Pattern::Checker { scale } => (Kind::Checker, scale, 0),
            Pattern::Noise { scale, seed } => (Kind::Noise, scale, seed),
            Pattern::Wood { scale, seed } => (Kind::Wood, scale, seed),
            Pattern::Brick { brick_size, seed, .. } => (Kind::Brick, brick_size[0], seed),
            Pattern::Chessboard { square, .. } => (Kind::Chessboard, square, 0),
        };
        let mut lattice = Box::new([0.0f32; N * N]);
        if matches!(kind, Kind::Noise | Kind::Wood) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            lattice.iter_mut().for_each(|v| *v = rng.random::<f32>());
        }
        let brick = match m.pattern {
            Pattern::Brick { brick_size, mortar, .. } => [brick_size[0], brick_size[1], mortar],
            _ => [0.0; 3],
        };
        let board = match m.pattern {
            Pattern::Chessboard { square, corners } => [1.0 / square, corners[0] as f32, corners[1] as f32],
            _ => [0.0; 3],
        };
        let baked = (kind == Kind::Noise).then(|| bake_noise(seed, &lattice));
        let mut padded = Vec::new();
        if kind == Kind::Wood {
            padded.reserve(2 * N * (N + PAD));
            for transposed in [false, true] {
                for r in 0..N {
                    for c in 0..N + PAD {
                        let (y, x) = if transposed { (c % N, r) } else { (r, c % N) };
                        padded.push(lattice[y * N + x]);
                    }
                }
            }
        }
        TextureEval {
            color: m.color,
            color2: m.color2,
            kind,
            inv_scale: 1.0 / scale,
            lattice,
            padded,
            baked,
            brick,
            seed_hash: (seed as u32) ^ ((seed >> 32) as u32).wrapping_mul(0x9e37_79b9),
            board,
            frame: (glam::Mat3::IDENTITY, Vec3::ZERO),
        }
    }

    /// Whether the pattern follows the pose of the object wearing it (the chessboard) rather than
    /// the world axes.
    pub fn object_mapped(&self) -> bool {
        self.kind == Kind::Chessboard
    }

    /// Puts an object-mapped pattern on the object at `position` with `world_from_local`
    /// rotation `rotation`.
    pub fn set_object_pose(&mut self, position: Vec3, rotation: glam::Mat3) {
        self.frame = (rotation.transpose(), position);
    }

    /// The chessboard's colour at local (x, y): `color` (light) or `color2` (dark). Inner corner
    /// (c, r) sits at ((c − (cols − 1)/2)·square, (r − (rows − 1)/2)·square); the square whose
    /// upper-left corner is (c, r) is light when c + r is odd, so the four corner squares of a
    /// board with both corner counts odd are dark; beyond the outer squares is the light margin.
    #[inline]
    fn chessboard(&self, x: f32, y: f32) -> Vec3 {
        let [inv, cols, rows] = self.board;
        let u = x * inv + 0.5 * (cols - 1.0);
        let v = y * inv + 0.5 * (rows - 1.0);
        if u < -1.0 || v < -1.0 || u >= cols || v >= rows {
            return self.color;
        }
        let (a, _) = floor_i(u);
        let (b, _) = floor_i(v);
        if (a + b) & 1 != 0 { self.color } else { self.color2 }
    }

    #[inline(always)]
    fn value_noise(&self, p: Vec2) -> f32 {
        let (ix, fx) = floor_i(p.x);
        let (iy, fy) = floor_i(p.y);
        let tx = p.x - fx;
        let ty = p.y - fy;
        let m = N as i32 - 1;
        let (x0, x1) = ((ix & m) as usize, ((ix & m) as usize + 1) & (N - 1));
        let (y0, y1) = ((iy & m) as usize * N, (((iy & m) as usize + 1) & (N - 1)) * N);
        let l = &*self.lattice;
        let a = l[y0 + x0];
        let b = l[y0 + x1];
        let c = l[y1 + x0];
        let d = l[y1 + x1];
        let sx = tx * tx * (3.0 - 2.0 * tx);
        let sy = ty * ty * (3.0 - 2.0 * ty);
        let ab = a + (b - a) * sx;
        let cd = c + (d - c) * sx;
        ab + (cd - ab) * sy
    }

    /// The baked noise at lattice coordinates `p` (bilinear between texels), in [0, 1].
    #[inline(always)]
    fn baked_noise(&self, baked: &[u8; BAKE * BAKE], p: Vec2) -> f32 {
        baked_bilinear(baked, p)
    }

    /// A `Noise` material's baked tile (`BAKE` × `BAKE` texels, row-major), `1 / scale` and its
    /// two colours, for vector evaluation of [`TextureEval::albedo`] (the same operations);
    /// `None` for other patterns.
    pub(crate) fn baked_noise_parts(&self) -> Option<(&[u8], f32, Vec3, Vec3)> {
        match (&self.kind, &self.baked) {
            (Kind::Noise, Some(b)) => Some((&b[..], self.inv_scale, self.color, self.color2)),
            _ => None,
        }
    }

    /// Albedo at world point `p` with unit normal `n`.
    #[inline(always)]
    pub fn albedo(&self, p: Vec3, n: Vec3) -> Vec3 {
        if self.kind == Kind::Flat {
            return self.color;
        }
        if self.kind == Kind::Chessboard {
            let q = self.frame.0 * (p - self.frame.1);
            return self.chessboard(q.x, q.y);
        }
        let uv = solid_uv(p, n);
        match self.kind {
            Kind::Flat | Kind::Chessboard => self.color,
            Kind::Checker => {
                let q = uv * self.inv_scale;
                let s = (floor_i(q.x).0 as i64 + floor_i(q.y).0 as i64) & 1;
                if s == 0 { self.color } else { self.color2 }
            }
            Kind::Noise => {
                let t = match &self.baked {
                    Some(b) => self.baked_noise(b, uv * self.inv_scale),
                    None => 0.5,
                };
                self.color.lerp(self.color2, t)
            }
            Kind::Wood => {
                // rings along the u axis, distorted by noise; fine grain from a stretched noise.
                let q = uv * self.inv_scale;
                let warp = self.value_noise(Vec2::new(q.x * 0.15, q.y * 0.6)) * 2.5;
                let r = fract(q.y + warp);
                let ring = sin_turns(r) * 0.5 + 0.5;
                let grain = self.value_noise(Vec2::new(q.x * 0.8 + 31.0, q.y * 12.0));
                let t = (0.65 * ring + 0.35 * grain).clamp(0.0, 1.0);
                self.color.lerp(self.color2, t)
            }
            Kind::Brick => {
                let [bl, bh, mortar] = self.brick;
                let (row_i, row) = floor_i(uv.y / bh);
                let shift = if row_i & 1 == 1 { 0.5 * bl } else { 0.0 };
                let x = uv.x + shift;
                let (col_i, col) = floor_i(x / bl);
                let fx = x - col * bl;
                let fy = uv.y - row * bh;
                if fx < mortar || fy < mortar {
                    self.color2
                } else {
                    let h = hash2(col_i, row_i, self.seed_hash);
                    let v = 0.75 + 0.5 * ((h & 0xffff) as f32 / 65535.0);
                    (self.color * v).min(Vec3::ONE)
                }
            }
        }
    }
}

/// The solid projection of the world point `p` with normal `n` onto texture coordinates: the
/// plane across the normal's dominant axis (z first, then x, then y on ties).
#[inline(always)]
pub(crate) fn solid_uv(p: Vec3, n: Vec3) -> Vec2 {
    let a = n.abs();
    if a.z >= a.x && a.z >= a.y {
        Vec2::new(p.x, p.y)
    } else if a.x >= a.y {
        Vec2::new(p.y, p.z)
    } else {
        Vec2::new(p.x, p.z)
    }
}

/// The bilinear lookup of a baked tile (`BAKE` × `BAKE` texels, row-major, wrapping) at lattice
/// coordinates `p`, in [0, 1]: the `Noise` pattern's value ([`TextureEval::albedo`]).
#[inline(always)]
pub(crate) fn baked_bilinear(baked: &[u8; BAKE * BAKE], p: Vec2) -> f32 {
    let q = p * BAKE_RES as f32;
    let (ix, fx) = floor_i(q.x);
    let (iy, fy) = floor_i(q.y);
    let tx = q.x - fx;
    let ty = q.y - fy;
    let m = BAKE as i32 - 1;
    let (x0, x1) = ((ix & m) as usize, ((ix & m) as usize + 1) & (BAKE - 1));
    let (y0, y1) = ((iy & m) as usize * BAKE, (((iy & m) as usize + 1) & (BAKE - 1)) * BAKE);
    let a = baked[y0 + x0] as f32;
    let b = baked[y0 + x1] as f32;
    let c = baked[y1 + x0] as f32;
    let d = baked[y1 + x1] as f32;
    let ab = a + (b - a) * tx;
    let cd = c + (d - c) * tx;
    (ab + (cd - ab) * ty) * (1.0 / 255.0)
}

/// Pixels of one shading packet ([`TextureEval::albedo8`]).
pub(crate) const LANES: usize = 8;

/// Eight lanes of f32.
pub(crate) type Lanes = [f32; LANES];

impl TextureEval {
    /// [`TextureEval::value_noise`] of eight points `(x, y)`, stage by stage over the lanes (the
    /// same operations lane by lane, in straight-line loops the compiler vectorises).
    #[inline(always)]
    fn value_noise8(&self, x: &Lanes, y: &Lanes) -> Lanes {
        let (mut i00, mut i01, mut i10, mut i11) =
            ([0usize; LANES], [0usize; LANES], [0usize; LANES], [0usize; LANES]);
        let (mut tx, mut ty) = ([0f32; LANES], [0f32; LANES]);
        let m = N as i32 - 1;
        for k in 0..LANES {
            let (ix, fx) = floor_i(x[k]);
            let (iy, fy) = floor_i(y[k]);
            tx[k] = x[k] - fx;
            ty[k] = y[k] - fy;
            let (x0, x1) = ((ix & m) as usize, ((ix & m) as usize + 1) & (N - 1));
            let (y0, y1) = ((iy & m) as usize * N, (((iy & m) as usize + 1) & (N - 1)) * N);
            (i00[k], i01[k], i10[k], i11[k]) = (y0 + x0, y0 + x1, y1 + x0, y1 + x1);
        }
        let l = &*self.lattice;
        let (mut a, mut b, mut c, mut d) = ([0f32; LANES], [0f32; LANES], [0f32; LANES], [0f32; LANES]);
        for k in 0..LANES {
            // indices below N · N by the masks above
            (a[k], b[k], c[k], d[k]) = (
                l[i00[k] & (N * N - 1)],
                l[i01[k] & (N * N - 1)],
                l[i10[k] & (N * N - 1)],
                l[i11[k] & (N * N - 1)],
            );
        }
        let mut out = [0f32; LANES];
        for k in 0..LANES {
            let (tx, ty) = (tx[k], ty[k]);
            let sx = tx * tx * (3.0 - 2.0 * tx);
            let sy = ty * ty * (3.0 - 2.0 * ty);
            let ab = a[k] + (b[k] - a[k]) * sx;
            let cd = c[k] + (d[k] - c[k]) * sx;
            out[k] = ab + (cd - ab) * sy;
        }
        out
    }

    /// The solid projection of [`TextureEval::albedo`] over the lanes: the two world axes across
    /// the dominant axis of the normal `n` at the point `p`.
    #[inline(always)]
    fn uv8(p: &[Lanes; 3], n: &[Lanes; 3]) -> (Lanes, Lanes) {
        let (mut u, mut v) = ([0f32; LANES], [0f32; LANES]);
        for k in 0..LANES {
            let (ax, ay, az) = (n[0][k].abs(), n[1][k].abs(), n[2][k].abs());
            let zdom = az >= ax && az >= ay;
            let xdom = ax >= ay;
            u[k] = if zdom || !xdom { p[0][k] } else { p[1][k] };
            v[k] = if zdom { p[1][k] } else { p[2][k] };
        }
        (u, v)
    }

    /// [`TextureEval::albedo`] of eight points `p` (lanes of x, y, z) with unit normals `n`: the
    /// same operations lane by lane, in the same order (the pattern chosen once for the eight),
    /// in straight-line lane loops the compiler vectorises, so the same bits. Returns the lanes
    /// of red, green and blue.
    #[inline(always)]
    pub(crate) fn albedo8(&self, p: &[Lanes; 3], n: &[Lanes; 3]) -> [Lanes; 3] {
        // colour `c2` where `pick`, else `c1`, lane by lane
        let select = |pick: &[bool; LANES], c1: Vec3, c2: Vec3| {
            let mut o = [[0f32; LANES]; 3];
            for k in 0..LANES {
                let c = if pick[k] { c2 } else { c1 };
                (o[0][k], o[1][k], o[2][k]) = (c.x, c.y, c.z);
            }
            o
        };
        // colour.lerp(colour2, t) = colour · (1 − t) + colour2 · t
        let lerp = |t: &Lanes| {
            let (c1, c2) = (self.color, self.color2);
            let mut o = [[0f32; LANES]; 3];
            for k in 0..LANES {
                let s = 1.0 - t[k];
                o[0][k] = c1.x * s + c2.x * t[k];
                o[1][k] = c1.y * s + c2.y * t[k];
                o[2][k] = c1.z * s + c2.z * t[k];
            }
            o
        };
        match self.kind {
            Kind::Flat => select(&[false; LANES], self.color, self.color2),
            Kind::Chessboard => {
                let (m, o) = self.frame;
                let [inv, cols, rows] = self.board;
                let mut dark = [false; LANES];
                for k in 0..LANES {
                    // frame.0 · (p − frame.1), glam's order; x and y only
                    let (dx, dy, dz) = (p[0][k] - o.x, p[1][k] - o.y, p[2][k] - o.z);
                    let qx = m.x_axis.x * dx + m.y_axis.x * dy + m.z_axis.x * dz;
                    let qy = m.x_axis.y * dx + m.y_axis.y * dy + m.z_axis.y * dz;
                    let u = qx * inv + 0.5 * (cols - 1.0);
                    let v = qy * inv + 0.5 * (rows - 1.0);
                    let inside = !(u < -1.0 || v < -1.0 || u >= cols || v >= rows);
                    let (a, _) = floor_i(u);
                    let (b, _) = floor_i(v);
                    dark[k] = inside && (a.wrapping_add(b)) & 1 == 0;
                }
                select(&dark, self.color, self.color2)
            }
            Kind::Checker => {
                let (u, v) = Self::uv8(p, n);
                let mut odd = [false; LANES];
                for k in 0..LANES {
                    // the parity of the i64 sum is that of the wrapping i32 one
                    let (a, _) = floor_i(u[k] * self.inv_scale);
                    let (b, _) = floor_i(v[k] * self.inv_scale);
                    odd[k] = a.wrapping_add(b) & 1 != 0;
                }
                select(&odd, self.color, self.color2)
            }
            Kind::Noise => {
                let (u, v) = Self::uv8(p, n);
                let mut t = [0.5f32; LANES];
                if let Some(b) = &self.baked {
                    for k in 0..LANES {
                        t[k] = self.baked_noise(b, Vec2::new(u[k], v[k]) * self.inv_scale);
                    }
                }
                lerp(&t)
            }
            Kind::Wood => {
                let (u, v) = Self::uv8(p, n);
                let (mut wx, mut wy, mut gx, mut gy) =
                    ([0f32; LANES], [0f32; LANES], [0f32; LANES], [0f32; LANES]);
                let (mut qy, mut t) = ([0f32; LANES], [0f32; LANES]);
                for k in 0..LANES {
                    let (x, y) = (u[k] * self.inv_scale, v[k] * self.inv_scale);
                    (wx[k], wy[k], gx[k], gy[k]) = (x * 0.15, y * 0.6, x * 0.8 + 31.0, y * 12.0);
                    qy[k] = y;
                }
                let warp = self.value_noise8(&wx, &wy);
                let grain = self.value_noise8(&gx, &gy);
                for k in 0..LANES {
                    let r = fract(qy[k] + warp[k] * 2.5);
                    let ring = sin_turns(r) * 0.5 + 0.5;
                    t[k] = (0.65 * ring + 0.35 * grain[k]).clamp(0.0, 1.0);
                }
                lerp(&t)
            }
            Kind::Brick => {
                let (u, v) = Self::uv8(p, n);
                let [bl, bh, mortar] = self.brick;
                let mut o = [[0f32; LANES]; 3];
                let (c1, c2) = (self.color, self.color2);
                for k in 0..LANES {
                    let (row_i, row) = floor_i(v[k] / bh);
                    let shift = if row_i & 1 == 1 { 0.5 * bl } else { 0.0 };
                    let x = u[k] + shift;
                    let (col_i, col) = floor_i(x / bl);
                    let fx = x - col * bl;
                    let fy = v[k] - row * bh;
                    let h = hash2(col_i, row_i, self.seed_hash);
                    let s = 0.75 + 0.5 * ((h & 0xffff) as f32 / 65535.0);
                    let min1 = |a: f32| if a < 1.0 { a } else { 1.0 };
                    let c = Vec3::new(min1(c1.x * s), min1(c1.y * s), min1(c1.z * s));
                    let c = if fx < mortar || fy < mortar { c2 } else { c };
                    (o[0][k], o[1][k], o[2][k]) = (c.x, c.y, c.z);
                }
                o
            }
        }
    }
}

impl TextureEval {
    /// [`TextureEval::albedo8`] with the `Wood` and `Brick` patterns in AVX2 registers: the same
    /// operations lane by lane in the same order (no FMA; `floor_i` and `fract` as `vroundps`
    /// (floor, truncation) of the clamped value, the lattice read by gathers, `clamp` and `min` as `_mm256_max_ps` /
    /// `_mm256_min_ps` with the bound first, which keep the value's bits as `f32::clamp` does),
    /// so the same bits; the other patterns take the portable lanes.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(crate) unsafe fn albedo8_avx2(&self, p: &[Lanes; 3], n: &[Lanes; 3]) -> [Lanes; 3] {
        use std::arch::x86_64::*;
        if !matches!(self.kind, Kind::Wood | Kind::Brick) {
            return self.albedo8(p, n);
        }
        // SAFETY: AVX2 is available (this function's contract); the loads and stores are
        // unaligned ones of whole eight-lane arrays.
        unsafe {
            let ld = |v: &Lanes| _mm256_loadu_ps(v.as_ptr());
            let c =
                self.albedo8_avx2_regs([ld(&p[0]), ld(&p[1]), ld(&p[2])], [ld(&n[0]), ld(&n[1]), ld(&n[2])]);
            let mut o = [[0f32; LANES]; 3];
            for (o, c) in o.iter_mut().zip(c) {
                _mm256_storeu_ps(o.as_mut_ptr(), c);
            }
            o
        }
    }

    /// [`TextureEval::albedo8_avx2`] in registers: points `p` and normals `n` in, red, green
    /// and blue out (the patterns other than `Wood` and `Brick` through the portable lanes).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(crate) unsafe fn albedo8_avx2_regs(
        &self,
        p: [std::arch::x86_64::__m256; 3],
        n: [std::arch::x86_64::__m256; 3],
    ) -> [std::arch::x86_64::__m256; 3] {
        use std::arch::x86_64::*;
        // SAFETY: (every intrinsic below) AVX2 is available (this function's contract); loads and
        // stores are unaligned ones of whole eight-lane arrays; the padded lattice (its length
        // asserted below) is read at row r < N, columns c0 .. c0 + 8 with c0 < N, of a table of
        // rows of N + PAD (windows), and by gathers at y · (N + PAD) + x with x, y < N (masked).
        unsafe {
            if !matches!(self.kind, Kind::Wood | Kind::Brick) {
                let mut pa = [[0f32; LANES]; 3];
                let mut na = [[0f32; LANES]; 3];
                for k in 0..3 {
                    _mm256_storeu_ps(pa[k].as_mut_ptr(), p[k]);
                    _mm256_storeu_ps(na[k].as_mut_ptr(), n[k]);
                }
                let a = self.albedo8(&pa, &na);
                return [
                    _mm256_loadu_ps(a[0].as_ptr()),
                    _mm256_loadu_ps(a[1].as_ptr()),
                    _mm256_loadu_ps(a[2].as_ptr()),
                ];
            }
            let s = _mm256_set1_ps;
            let si = _mm256_set1_epi32;
            let (add, mul, div, sub) = (_mm256_add_ps, _mm256_mul_ps, _mm256_div_ps, _mm256_sub_ps);
            let (mn, mx, blend) = (_mm256_min_ps, _mm256_max_ps, _mm256_blendv_ps);
            let (u, v) = uv8_avx2(p, n);
            let one = s(1.0);
            let clamp30 = |x| mn(s(1_073_741_824.0), mx(s(-1_073_741_824.0), x));
            // floor_i: the floor of the clamped value (`vroundps`; its bits but for −0.0, which
            // stays −0.0 where `floor_i` gives +0.0: only ever subtracted from the value or
            // compared, where the two give the same bits) and its conversion (exact)
            let floor_i = |x| {
                let f = _mm256_floor_ps(clamp30(x));
                (_mm256_cvttps_epi32(f), f)
            };
            let (c1, c2) = (self.color, self.color2);
            let out = |r, g, b| [r, g, b];
            if self.kind == Kind::Brick {
                let [bl, bh, mortar] = self.brick;
                let (row_i, row) = floor_i(div(v, s(bh)));
                let odd = _mm256_cmpeq_epi32(_mm256_and_si256(row_i, si(1)), si(1));
                let shift = blend(s(0.0), s(0.5 * bl), _mm256_castsi256_ps(odd));
                let x = add(u, shift);
                let (col_i, col) = floor_i(div(x, s(bl)));
                let fx = sub(x, mul(col, s(bl)));
                let fy = sub(v, mul(row, s(bh)));
                let lt = |a, b| _mm256_cmp_ps::<_CMP_LT_OQ>(a, b);
                let in_mortar = _mm256_or_ps(lt(fx, s(mortar)), lt(fy, s(mortar)));
                // hash2(col, row, seed_hash)
                let mul32 = _mm256_mullo_epi32;
                let mut h = _mm256_xor_si256(
                    _mm256_xor_si256(
                        mul32(col_i, si(0x8da6_b343_u32 as i32)),
                        mul32(row_i, si(0xd816_3841_u32 as i32)),
                    ),
                    si(self.seed_hash.wrapping_mul(0xcb1a_b31f) as i32),
                );
                h = _mm256_xor_si256(h, _mm256_srli_epi32::<13>(h));
                h = mul32(h, si(0x5bd1_e995_u32 as i32));
                h = _mm256_xor_si256(h, _mm256_srli_epi32::<15>(h));
                let shade = add(
                    s(0.75),
                    mul(s(0.5), div(_mm256_cvtepi32_ps(_mm256_and_si256(h, si(0xffff))), s(65535.0))),
                );
                // (colour · shade).min(1), `if a < 1 { a } else { 1 }`; mortar colour2
                let c = |a: f32, m: f32| blend(mn(mul(s(a), shade), one), s(m), in_mortar);
                return out(c(c1.x, c2.x), c(c1.y, c2.y), c(c1.z, c2.z));
            }
            // Wood
            assert_eq!(self.padded.len(), 2 * N * (N + PAD));
            let rows = self.padded.as_ptr();
            let cols = rows.add(N * (N + PAD));
            const STRIDE: i32 = (N + PAD) as i32;
            // the minimum of the lanes, in every lane
            let hmin = |v| {
                let m = _mm256_min_epi32(v, _mm256_permute2x128_si256::<1>(v, v));
                let m = _mm256_min_epi32(m, _mm256_shuffle_epi32::<0b01_00_11_10>(m));
                _mm256_min_epi32(m, _mm256_shuffle_epi32::<0b10_11_00_01>(m))
            };
            // lanes at most `k` above the minimum `m` (unsigned: no wrapping past it)
            let within = |v, m, k: i32| {
                let d = _mm256_sub_epi32(v, m);
                (_mm256_movemask_epi8(_mm256_cmpeq_epi32(_mm256_max_epu32(d, si(k)), si(k))) == -1, d)
            };
            // The lattice values (a, b, c, d) at (x0, y0), (x1, y0), (x0, y1), (x1, y1) of the
            // cells with corners `ix`, `iy` (floors, not yet wrapped) from one of the padded
            // tables whose rows are indexed by `major` and run along `minor`, when every lane's
            // `major` is the lanes' least or one above and its `minor` at most 6 above theirs:
            // three rows' eight values from the least `minor` on, each lane's picked by a
            // permute. The same values as the gathers, so the same bits.
            let window = |table: *const f32, major, minor| {
                let (mj, mi) = (hmin(major), hmin(minor));
                let (ok_j, dj) = within(major, mj, 1);
                let (ok_i, di) = within(minor, mi, 6);
                if !(ok_j && ok_i) {
                    return None;
                }
                let m = N as i32 - 1;
                let (r0, c0) = (_mm256_cvtsi256_si32(mj) & m, _mm256_cvtsi256_si32(mi) & m);
                let row = |r: i32| _mm256_loadu_ps(table.add((((r0 + r) & m) * STRIDE + c0) as usize));
                let (w0, w1, w2) = (row(0), row(1), row(2));
                let sel = _mm256_castsi256_ps(_mm256_cmpeq_epi32(dj, si(1)));
                let di1 = _mm256_add_epi32(di, si(1));
                let p = _mm256_permutevar8x32_ps;
                // (lower major, lower minor), (upper, lower), (lower, upper), (upper, upper)
                let ll = blend(p(w0, di), p(w1, di), sel);
                let ul = blend(p(w1, di), p(w2, di), sel);
                let lu = blend(p(w0, di1), p(w1, di1), sel);
                let uu = blend(p(w1, di1), p(w2, di1), sel);
                Some((ll, ul, lu, uu))
            };
            // Every lane in one cell (the warp's wide cells, most packets): its four corners (a, b,
            // c, d) broadcast from the rows table, the values the gathers read.
            let one_cell = |ix, iy| {
                let same = |v| {
                    let v0 = _mm256_broadcastd_epi32(_mm256_castsi256_si128(v));
                    _mm256_movemask_epi8(_mm256_cmpeq_epi32(v, v0)) == -1
                };
                if !(same(ix) && same(iy)) {
                    return None;
                }
                let m = N as i32 - 1;
                let (x0, y0) = (_mm256_cvtsi256_si32(ix) & m, _mm256_cvtsi256_si32(iy) & m);
                let (x1, y1) = ((x0 + 1) & m, (y0 + 1) & m);
                let at = |x: i32, y: i32| s(*rows.add((y * STRIDE + x) as usize));
                Some((at(x0, y0), at(x1, y0), at(x0, y1), at(x1, y1)))
            };
            // (a macro, not a closure: inlined at both lookups, with `warp` known at each)
            macro_rules! value_noise {
                ($x:expr, $y:expr, $warp:literal) => {{
                    let (x, y) = ($x, $y);
                    let (ix, fx) = floor_i(x);
                    let (iy, fy) = floor_i(y);
                    let (tx, ty) = (sub(x, fx), sub(y, fy));
                    let by_rows = || window(rows, iy, ix).map(|(ll, ul, lu, uu)| ((ll, lu, ul, uu), 1));
                    let by_cols = || window(cols, ix, iy).map(|(ll, ul, lu, uu)| ((ll, ul, lu, uu), 2));
                    let found = if $warp {
                        one_cell(ix, iy).map(|v| (v, 3)).or_else(by_rows).or_else(by_cols)
                    } else {
                        by_cols().or_else(by_rows)
                    };
                    #[cfg(test)]
                    WOOD_WINDOWS[found.map_or(0, |f| f.1)].fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let found = found.map(|f| f.0);
                    let (a, b, c, d) = match found {
                        Some(v) => v,
                        None => {
                            let m = si(N as i32 - 1);
                            let x0 = _mm256_and_si256(ix, m);
                            let x1 = _mm256_and_si256(_mm256_add_epi32(x0, si(1)), m);
                            let y0 = _mm256_and_si256(iy, m);
                            let y1 = _mm256_and_si256(_mm256_add_epi32(y0, si(1)), m);
                            let (y0, y1) =
                                (_mm256_mullo_epi32(y0, si(STRIDE)), _mm256_mullo_epi32(y1, si(STRIDE)));
                            let g = |i| _mm256_i32gather_ps::<4>(rows, i);
                            (
                                g(_mm256_add_epi32(y0, x0)),
                                g(_mm256_add_epi32(y0, x1)),
                                g(_mm256_add_epi32(y1, x0)),
                                g(_mm256_add_epi32(y1, x1)),
                            )
                        }
                    };
                    let (two, three) = (s(2.0), s(3.0));
                    let sx = mul(mul(tx, tx), sub(three, mul(two, tx)));
                    let sy = mul(mul(ty, ty), sub(three, mul(two, ty)));
                    let ab = add(a, mul(sub(b, a), sx));
                    let cd = add(c, mul(sub(d, c), sx));
                    add(ab, mul(sub(cd, ab), sy))
                }};
            }
            let (x, y) = (mul(u, s(self.inv_scale)), mul(v, s(self.inv_scale)));
            // the warp's cells are wide (most packets in one or two), the grain's narrow across v
            let warp = value_noise!(mul(x, s(0.15)), mul(y, s(0.6)), true);
            let grain = value_noise!(add(mul(x, s(0.8)), s(31.0)), mul(y, s(12.0)), false);
            // fract(y + warp · 2.5)
            let q = add(y, mul(warp, s(2.5)));
            let r = sub(q, _mm256_round_ps::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(clamp30(q)));
            // sin_turns(r)
            let big = s(12_582_912.0);
            let mut st = sub(r, sub(add(r, big), big));
            let gt = |a, b| _mm256_cmp_ps::<_CMP_GT_OQ>(a, b);
            let lt = |a, b| _mm256_cmp_ps::<_CMP_LT_OQ>(a, b);
            st = blend(blend(st, sub(s(-0.5), st), lt(st, s(-0.25))), sub(s(0.5), st), gt(st, s(0.25)));
            let xs = mul(st, s(std::f32::consts::TAU));
            let x2 = mul(xs, xs);
            let poly = add(
                one,
                mul(x2, add(s(-1.0 / 6.0), mul(x2, add(s(1.0 / 120.0), mul(x2, s(-1.0 / 5040.0)))))),
            );
            let sin = mul(xs, poly);
            let ring = add(mul(sin, s(0.5)), s(0.5));
            let t = mn(one, mx(_mm256_setzero_ps(), add(mul(s(0.65), ring), mul(s(0.35), grain))));
            // colour.lerp(colour2, t)
            let omt = sub(one, t);
            let c = |a: f32, b: f32| add(mul(s(a), omt), mul(s(b), t));
            out(c(c1.x, c2.x), c(c1.y, c2.y), c(c1.z, c2.z))
        }
    }
}

/// [`TextureEval::uv8`] in AVX2 registers: the same comparisons of the normal's magnitudes and
/// the same picks, as blends.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn uv8_avx2(
    [px, py, pz]: [std::arch::x86_64::__m256; 3],
    n: [std::arch::x86_64::__m256; 3],
) -> (std::arch::x86_64::__m256, std::arch::x86_64::__m256) {
    use std::arch::x86_64::*;
    // (register arithmetic only: the intrinsics are safe with AVX2 enabled)
    {
        let abs = |v| _mm256_andnot_ps(_mm256_set1_ps(-0.0), v);
        let (ax, ay, az) = (abs(n[0]), abs(n[1]), abs(n[2]));
        let ge = |a, b| _mm256_cmp_ps::<_CMP_GE_OQ>(a, b);
        let zdom = _mm256_and_ps(ge(az, ax), ge(az, ay));
        let xdom = ge(ax, ay);
        // z dominant: (x, y); else x dominant: (y, z); else (x, z)
        let u = _mm256_blendv_ps(_mm256_blendv_ps(px, py, xdom), px, zdom);
        let v = _mm256_blendv_ps(pz, py, zdom);
        (u, v)
    }
}

/// Value-noise lookups of the AVX2 `Wood` lanes by gathers, row windows, column windows and one cell
/// (tests).
#[cfg(test)]
static WOOD_WINDOWS: [std::sync::atomic::AtomicUsize; 4] =
    [const { std::sync::atomic::AtomicUsize::new(0) }; 4];

/// Value noise on the periodic lattice (`N`-cell torus) at lattice coordinates `p`.
fn lattice_noise(l: &[f32; N * N], p: Vec2) -> f32 {
    let (ix, fx) = floor_i(p.x);
    let (iy, fy) = floor_i(p.y);
    let (tx, ty) = (p.x - fx, p.y - fy);
    let m = N as i32 - 1;
    let (x0, x1) = ((ix & m) as usize, ((ix & m) as usize + 1) & (N - 1));
    let (y0, y1) = ((iy & m) as usize * N, (((iy & m) as usize + 1) & (N - 1)) * N);
    let sx = tx * tx * (3.0 - 2.0 * tx);
    let sy = ty * ty * (3.0 - 2.0 * ty);
    let ab = l[y0 + x0] + (l[y0 + x1] - l[y0 + x0]) * sx;
    let cd = l[y1 + x0] + (l[y1 + x1] - l[y1 + x0]) * sx;
    ab + (cd - ab) * sy
}

/// Three octaves of value noise (weights 0.5, 0.3, 0.2) at lattice coordinates `p`, with the
/// contrast stretch of the `Noise` pattern, in [0, 1]. The octaves are rotated by integer
/// matrices (scales √5 and √17, 27° and 14°) so the sum keeps the lattice's period of `N` cells
/// and can be baked into one tile.
fn periodic_fbm(l: &[f32; N * N], p: Vec2) -> f32 {
    let n1 = lattice_noise(l, p);
    let p2 = Vec2::new(2.0 * p.x - p.y, p.x + 2.0 * p.y) + Vec2::new(17.3, 5.1);
    let n2 = lattice_noise(l, p2);
    let p3 = Vec2::new(4.0 * p.x - p.y, p.x + 4.0 * p.y) + Vec2::new(3.7, 29.9);
    let n3 = lattice_noise(l, p3);
    let t = 0.5 * n1 + 0.3 * n2 + 0.2 * n3;
    ((t - 0.5) * 2.2 + 0.5).clamp(0.0, 1.0)
}

/// The baked tile of [`periodic_fbm`] for a lattice seed: `BAKE_RES` texels a cell, shared by
/// every material (and renderer) with that seed.
fn bake_noise(seed: u64, l: &[f32; N * N]) -> Baked {
    static CACHE: Mutex<Option<HashMap<u64, Baked>>> = Mutex::new(None);
    let lock = || CACHE.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(b) = lock().as_ref().and_then(|c| c.get(&seed)) {
        return b.clone();
    }
    // Baked without holding the lock (a rayon worker waiting in the bake may run another task
    // that wants it); two threads baking the same seed at once get the same texels.
    let inv = 1.0 / BAKE_RES as f32;
    let mut v = vec![0u8; BAKE * BAKE];
    v.par_chunks_mut(BAKE).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            let p = Vec2::new(x as f32 * inv, y as f32 * inv);
            *o = (periodic_fbm(l, p) * 255.0 + 0.5) as u8;
        }
    });
    let b: Box<[u8; BAKE * BAKE]> = v.into_boxed_slice().try_into().expect("BAKE * BAKE texels");
    lock().get_or_insert_with(HashMap::new).entry(seed).or_insert_with(|| Arc::from(b)).clone()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_floor_fract_and_sine_match_the_library() {
        let mut x = -70_000.0f32;
        while x < 70_000.0 {
            for v in [x, x + 0.5, -x, x.next_up(), x.next_down(), x * 1e-3, x * 1e-4 + 0.999_999] {
                let (i, f) = floor_i(v);
                assert_eq!(f, v.floor(), "{v}");
                assert_eq!(i, v.floor() as i32, "{v}");
                assert_eq!(fract(v), v.fract(), "{v}");
                let r = v * 1e-3;
                let e = (sin_turns(r) - (r * std::f32::consts::TAU).sin()).abs();
                assert!(e < 2e-4 + r.abs() * 1e-6, "sin {r}: {e}");
            }
            x += 0.731;
        }
        for v in [1e9f32, -1e9, 8_388_608.0, -8_388_607.5, 0.0, -0.0, 1e-30, -1e-30] {
            assert_eq!(floor_i(v).1, v.floor());
            assert_eq!(fract(v), v.fract());
        }
    }

    #[test]
    fn albedo_lanes_give_the_bits_of_one_point_at_a_time() {
        let pats = [
            Pattern::Flat,
            Pattern::Checker { scale: 0.1 },
            Pattern::Noise { scale: 0.05, seed: 7 },
            Pattern::Wood { scale: 0.04, seed: 3 },
            Pattern::Brick { brick_size: [0.24, 0.075], mortar: 0.012, seed: 21 },
            Pattern::Chessboard { square: 0.03, corners: [9, 6] },
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for pattern in pats {
            let what = format!("{pattern:?}");
            let m = Material {
                name: "m".into(),
                color: Vec3::new(0.9, 0.5, 0.3),
                color2: Vec3::new(0.1, 0.2, 0.7),
                pattern,
            };
            let mut t = TextureEval::new(&m);
            t.set_object_pose(Vec3::new(0.2, -0.1, 0.5), glam::Mat3::from_rotation_z(0.4));
            for round in 0..2000 {
                // points near the origin (the chessboard) and far out, in every direction
                let r = if round % 2 == 0 { 0.3 } else { 60.0 };
                let (mut p, mut n) = ([[0f32; LANES]; 3], [[0f32; LANES]; 3]);
                for k in 0..LANES {
                    for c in 0..3 {
                        p[c][k] = rng.random_range(-r..r);
                        n[c][k] = rng.random_range(-1.0f32..1.0);
                    }
                }
                let want: Vec<[u32; 3]> = (0..LANES)
                    .map(|k| {
                        let a = t.albedo(
                            Vec3::new(p[0][k], p[1][k], p[2][k]),
                            Vec3::new(n[0][k], n[1][k], n[2][k]),
                        );
                        a.to_array().map(f32::to_bits)
                    })
                    .collect();
                let lanes = |a: [Lanes; 3]| -> Vec<[u32; 3]> {
                    (0..LANES).map(|k| [a[0][k], a[1][k], a[2][k]].map(f32::to_bits)).collect()
                };
                assert_eq!(lanes(t.albedo8(&p, &n)), want, "{what} portable");
                #[cfg(target_arch = "x86_64")]
                if simd::Level::Avx2.supported() {
                    // SAFETY: the CPU has AVX2 (checked).
                    let a = unsafe { t.albedo8_avx2(&p, &n) };
                    assert_eq!(lanes(a), want, "{what} avx2");
                }
            }
        }
    }

    #[test]
    fn wood_lanes_along_rows_of_pixels_give_the_bits_of_one_point_at_a_time() {
        // eight points a short step apart (a packet of one surface): the AVX2 lanes read the
        // lattice by windows of rows or columns where the cells allow, else by gathers
        #[cfg(target_arch = "x86_64")]
        if simd::Level::Avx2.supported() {
            use std::sync::atomic::Ordering::Relaxed;
            let m = Material {
                name: "w".into(),
                color: Vec3::new(0.8, 0.62, 0.4),
                color2: Vec3::new(0.5, 0.33, 0.18),
                pattern: Pattern::Wood { scale: 0.05, seed: 9 },
            };
            let t = TextureEval::new(&m);
            let mut rng = ChaCha8Rng::seed_from_u64(11);
            let before = WOOD_WINDOWS.each_ref().map(|c| c.load(Relaxed));
            for round in 0..20_000 {
                // around the origin and far out (the lattice wraps many times, negative too)
                let r = [0.5f32, 8.0, 300.0][round % 3];
                let p0 = Vec3::new(rng.random_range(-r..r), rng.random_range(-r..r), rng.random_range(-r..r));
                let len = [1e-4f32, 3e-3, 2e-2, 0.2][round % 4];
                let step = Vec3::new(
                    rng.random_range(-len..len),
                    rng.random_range(-len..len),
                    rng.random_range(-len..len),
                );
                let nrm = [Vec3::Z, Vec3::X, -Vec3::Y, Vec3::new(0.3, -0.5, 0.8)][(round / 4) % 4];
                let (mut p, mut n) = ([[0f32; LANES]; 3], [[0f32; LANES]; 3]);
                for k in 0..LANES {
                    let q = p0 + step * k as f32;
                    for c in 0..3 {
                        p[c][k] = q[c];
                        n[c][k] = nrm[c];
                    }
                }
                // SAFETY: the CPU has AVX2 (checked).
                let a = unsafe { t.albedo8_avx2(&p, &n) };
                for k in 0..LANES {
                    let want = t.albedo(Vec3::new(p[0][k], p[1][k], p[2][k]), nrm);
                    let got = Vec3::new(a[0][k], a[1][k], a[2][k]);
                    assert_eq!(
                        got.to_array().map(f32::to_bits),
                        want.to_array().map(f32::to_bits),
                        "{p0} {step}"
                    );
                }
            }
            let by = |k: usize| WOOD_WINDOWS[k].load(Relaxed) - before[k];
            // both ways taken often (the counters are shared with other tests: at least these)
            assert!(
                by(0) > 2000 && by(1) > 2000 && by(2) > 2000 && by(3) > 2000,
                "gathers, rows, columns, one cell {:?}",
                [by(0), by(1), by(2), by(3)]
            );
        }
    }

    #[test]
    fn baked_noise_is_periodic_and_follows_the_3_octave_sum() {
        let m = Material {
            name: "n".into(),
            color: Vec3::ONE,
            color2: Vec3::ZERO,
            pattern: Pattern::Noise { scale: 0.05, seed: 7 },
        };
        let t = TextureEval::new(&m);
        let b = t.baked.as_ref().unwrap();
        let (mut err, mut n, mut lo, mut hi) = (0.0f64, 0, 1.0f32, 0.0f32);
        for k in 0..4000 {
            let p = Vec2::new((k as f32 * 0.6180339).fract() * 64.0, (k as f32 * 0.4142135).fract() * 64.0);
            // the sum is periodic over the lattice
            let d =
                (periodic_fbm(&t.lattice, p) - periodic_fbm(&t.lattice, p + Vec2::new(64.0, -128.0))).abs();
            assert!(d < 2e-4, "period at {p}: {d}");
            // texel centres are exact, and in between the bilinear lookup stays near the sum
            let c = Vec2::new((p.x * 8.0).floor() / 8.0, (p.y * 8.0).floor() / 8.0);
            assert!((t.baked_noise(b, c) - periodic_fbm(&t.lattice, c)).abs() <= 0.5 / 255.0 + 1e-6);
            let v = t.baked_noise(b, p);
            err += (v - periodic_fbm(&t.lattice, p)).abs() as f64;
            n += 1;
            lo = lo.min(v);
            hi = hi.max(v);
        }
        assert!(err / (n as f64) < 0.02, "mean |baked - direct| {}", err / n as f64);
        assert!(lo < 0.1 && hi > 0.9, "contrast {lo}..{hi}");
    }
}
