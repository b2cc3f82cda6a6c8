//! Procedural materials evaluated at a surface point: flat, checker, value noise, wood, brick.
//!
//! Textures are solid-projected: the 2-D texture coordinates are the two world axes across the
//! dominant axis of the surface normal (floor: x, y; walls: the horizontal axis and z), so bricks
//! lie horizontally on walls and no UV mapping is needed. Noise uses a seeded 64 × 64 lattice
//! (ChaCha8), so the same seed gives the same texture on every machine.

use crate::scene::{Material, Pattern};
use glam::{Vec2, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N: usize = 64;

/// A material prepared for fast evaluation.
#[derive(Debug, Clone)]
pub struct TextureEval {
    color: Vec3,
    color2: Vec3,
    kind: Kind,
    /// 1 / scale.
    inv_scale: f32,
    lattice: Vec<f32>,
    brick: [f32; 3],
    seed_hash: u32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Flat,
    Checker,
    Noise,
    Wood,
    Brick,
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
        };
        let lattice = if matches!(kind, Kind::Noise | Kind::Wood) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            (0..N * N).map(|_| rng.random::<f32>()).collect()
        } else {
            Vec::new()
        };
        let brick = match m.pattern {
            Pattern::Brick { brick_size, mortar, .. } => [brick_size[0], brick_size[1], mortar],
            _ => [0.0; 3],
        };
        TextureEval {
            color: m.color,
            color2: m.color2,
            kind,
            inv_scale: 1.0 / scale,
            lattice,
            brick,
            seed_hash: (seed as u32) ^ ((seed >> 32) as u32).wrapping_mul(0x9e37_79b9),
        }
    }

    #[inline]
    fn value_noise(&self, p: Vec2) -> f32 {
        let fx = p.x.floor();
        let fy = p.y.floor();
        let tx = p.x - fx;
        let ty = p.y - fy;
        let ix = (fx as i64).rem_euclid(N as i64) as usize;
        let iy = (fy as i64).rem_euclid(N as i64) as usize;
        let ix1 = (ix + 1) % N;
        let iy1 = (iy + 1) % N;
        let l = &self.lattice;
        let a = l[iy * N + ix];
        let b = l[iy * N + ix1];
        let c = l[iy1 * N + ix];
        let d = l[iy1 * N + ix1];
        let sx = tx * tx * (3.0 - 2.0 * tx);
        let sy = ty * ty * (3.0 - 2.0 * ty);
        let ab = a + (b - a) * sx;
        let cd = c + (d - c) * sx;
        ab + (cd - ab) * sy
    }

    #[inline]
    fn fbm(&self, p: Vec2) -> f32 {
        // three octaves, weights 0.5, 0.3, 0.2; rotated lattice per octave to hide the grid.
        let n1 = self.value_noise(p);
        let p2 = Vec2::new(p.x * 1.6 - p.y * 1.2, p.x * 1.2 + p.y * 1.6) + Vec2::new(17.3, 5.1);
        let n2 = self.value_noise(p2);
        let p3 = Vec2::new(p2.x * 1.6 - p2.y * 1.2, p2.x * 1.2 + p2.y * 1.6) + Vec2::new(3.7, 29.9);
        let n3 = self.value_noise(p3);
        0.5 * n1 + 0.3 * n2 + 0.2 * n3
    }

    /// Albedo at world point `p` with unit normal `n`.
    #[inline]
    pub fn albedo(&self, p: Vec3, n: Vec3) -> Vec3 {
        if self.kind == Kind::Flat {
            return self.color;
        }
        let a = n.abs();
        let uv = if a.z >= a.x && a.z >= a.y {
            Vec2::new(p.x, p.y)
        } else if a.x >= a.y {
            Vec2::new(p.y, p.z)
        } else {
            Vec2::new(p.x, p.z)
        };
        match self.kind {
            Kind::Flat => self.color,
            Kind::Checker => {
                let q = uv * self.inv_scale;
                let s = (q.x.floor() as i64 + q.y.floor() as i64) & 1;
                if s == 0 { self.color } else { self.color2 }
            }
            Kind::Noise => {
                let t = self.fbm(uv * self.inv_scale);
                let t = ((t - 0.5) * 2.2 + 0.5).clamp(0.0, 1.0);
                self.color.lerp(self.color2, t)
            }
            Kind::Wood => {
                // rings along the u axis, distorted by noise; fine grain from a stretched noise.
                let q = uv * self.inv_scale;
                let warp = self.value_noise(Vec2::new(q.x * 0.15, q.y * 0.6)) * 2.5;
                let r = (q.y + warp).fract();
                let ring = (r * std::f32::consts::TAU).sin() * 0.5 + 0.5;
                let grain = self.value_noise(Vec2::new(q.x * 0.8 + 31.0, q.y * 12.0));
                let t = (0.65 * ring + 0.35 * grain).clamp(0.0, 1.0);
                self.color.lerp(self.color2, t)
            }
            Kind::Brick => {
                let [bl, bh, mortar] = self.brick;
                let row = (uv.y / bh).floor();
                let shift = if (row as i64) & 1 == 1 { 0.5 * bl } else { 0.0 };
                let x = uv.x + shift;
                let col = (x / bl).floor();
                let fx = x - col * bl;
                let fy = uv.y - row * bh;
                if fx < mortar || fy < mortar {
                    self.color2
                } else {
                    let h = hash2(col as i32, row as i32, self.seed_hash);
                    let v = 0.75 + 0.5 * ((h & 0xffff) as f32 / 65535.0);
                    (self.color * v).min(Vec3::ONE)
                }
            }
        }
    }
}
