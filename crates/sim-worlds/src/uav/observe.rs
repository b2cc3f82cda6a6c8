//! The UAV's state: the forward colour camera → grey → bilinear resize, with the laser range row
//! appended as one more row.
//!
//! Layout of the state (`Vec<f32>`, row-major, `(size + 1) × size`, default 81 × 80):
//! - rows `0..size`: the grey image (OpenCV `COLOR_RGB2GRAY` weights, then bilinear resize with
//!   OpenCV `INTER_LINEAR` sample positions, `src = (dst + ½)·scale − ½`, edge-clamped, in f32),
//!   divided by 255 → [0, 1], row 0 at the top of the image;
//! - row `size`: the laser ranges divided by the laser's `max_range` → [0, 1], beam `b` repeated
//!   over `size / beams` columns, ordered as the image columns (the leftmost beam, +fov/2, first).
//!   `size` must be a multiple of the number of beams (80 = 5 × 16).
//!
//! The camera and the laser are mounted as in the URDF (`camera_optical`, `laser` links), rigidly
//! on the body: the image rolls and pitches with the vehicle.

use crate::camera::pinhole;
use crate::error::SimError;
use crate::render::{Renderer, RgbImage};
use crate::robot_body::pose_from_affine;
use crate::sensors::{RangeSensor, RgbCamera, Sensor, Surroundings};
use parry3d::math::Pose;
use stereo_vision::{Distortion, Image};

/// Camera and laser of the UAV and the state they make.
#[derive(Debug, Clone)]
pub struct UavObserver {
    pub camera: RgbCamera,
    pub laser: RangeSensor,
    /// Side of the resized image (80).
    pub size: usize,
}

/// Everything one observation is made of (for figures and tests).
#[derive(Debug, Clone)]
pub struct Observation {
    pub rgb: RgbImage,
    pub grey: Image<u8>,
    /// The resized grey image, 0..255.
    pub small: Image<f32>,
    /// Laser ranges (m), in [`RangeSensor`] beam order (right to left).
    pub ranges: Vec<f32>,
    /// The state (see the module docs).
    pub state: Vec<f32>,
}

impl UavObserver {
    /// A square `image_px` camera of `hfov_deg`, a `beams`-beam laser row over `laser_fov_deg`
    /// reading up to `max_range` m, both at their URDF mounts, and the `size`-pixel state image.
    pub fn new(
        image_px: usize,
        hfov_deg: f64,
        beams: usize,
        laser_fov_deg: f32,
        max_range: f32,
        size: usize,
        parallel: bool,
    ) -> Result<Self, SimError> {
        if beams == 0 || size == 0 || !size.is_multiple_of(beams) {
            return Err(SimError::config(
                "state size / laser beams",
                format!("{size} / {beams}"),
                "a state size that is a positive multiple of the number of beams",
            ));
        }
        if image_px < size {
            return Err(SimError::config("image_px", image_px, &format!("at least the state size {size}")));
        }
        if !(max_range.is_finite() && max_range > 0.0) {
            return Err(SimError::config("laser max_range", max_range, "a positive number of metres"));
        }
        if !(laser_fov_deg.is_finite() && laser_fov_deg > 0.0 && laser_fov_deg < 360.0) {
            return Err(SimError::config("laser_fov_deg", laser_fov_deg, "an angle in (0, 360)"));
        }
        let robot = robots::assets::quadrotor()?;
        let fk = robot.forward_kinematics(&robot.zero_config())?;
        let cam_mount = pose_from_affine(&fk[robot.link_index("camera_optical")?]);
        let laser_mount = pose_from_affine(&fk[robot.link_index("laser")?]);
        let cam = pinhole(image_px, image_px, hfov_deg, Distortion::NONE)?;
        Ok(UavObserver {
            camera: RgbCamera::new(cam, cam_mount, 0.0, parallel),
            laser: RangeSensor::laser_row(laser_mount, beams, laser_fov_deg, max_range),
            size,
        })
    }

    /// Number of state values, `(size + 1) · size`.
    pub fn state_len(&self) -> usize {
        (self.size + 1) * self.size
    }

    /// The state from a rendered image and laser ranges (beam order of [`RangeSensor`]).
    pub fn state(&self, small: &Image<f32>, ranges: &[f32]) -> Vec<f32> {
        let n = self.size;
        let mut out = Vec::with_capacity(self.state_len());
        out.extend(small.data().iter().map(|v| v / 255.0));
        let beams = ranges.len().max(1);
        let per = n / beams;
        let m = self.laser.max_range;
        for col in 0..n {
            let b = beams - 1 - (col / per).min(beams - 1); // image columns left→right = beams left→right
            out.push((ranges[b] / m).clamp(0.0, 1.0));
        }
        out
    }

    /// One observation with its intermediate images.
    pub fn observe(&self, at: &Surroundings, base: &Pose) -> Result<Observation, SimError> {
        let rgb = self.camera.sense(at, base)?;
        let ranges = self.laser.sense(at, base)?;
        let grey = rgb.to_gray();
        let small = resize_bilinear(&grey, self.size, self.size);
        let state = self.state(&small, &ranges);
        Ok(Observation { rgb, grey, small, ranges, state })
    }

    /// The state only.
    pub fn sense_state(
        &self,
        renderer: &Renderer,
        world: &crate::world::World,
        base: &Pose,
    ) -> Result<Vec<f32>, SimError> {
        let at = Surroundings { world, renderer, noise_seed: 0 };
        Ok(self.observe(&at, base)?.state)
    }
}

/// Bilinear resize of a one-channel u8 image to `w × h` with OpenCV's `INTER_LINEAR` sample
/// positions (`src = (dst + ½)·scale − ½`, clamped to the edge), in f32 (no 8-bit rounding).
pub fn resize_bilinear(img: &Image<u8>, w: usize, h: usize) -> Image<f32> {
    let (sw, sh) = (img.width(), img.height());
    let sx = sw as f32 / w as f32;
    let sy = sh as f32 / h as f32;
    let taps = |dst: usize, scale: f32, n: usize| -> (usize, usize, f32) {
        let s = ((dst as f32 + 0.5) * scale - 0.5).max(0.0);
        let i0 = (s.floor() as usize).min(n - 1);
        let i1 = (i0 + 1).min(n - 1);
        (i0, i1, s - i0 as f32)
    };
    // the taps of every column and row once (the same values as per pixel), and each column's
    // weights `1 − fx`, `fx` (what the per-pixel formula computes)
    let cols: Vec<(usize, usize, f32)> = (0..w).map(|x| taps(x, sx, sw)).collect();
    let rows: Vec<(usize, usize, f32)> = (0..h).map(|y| taps(y, sy, sh)).collect();
    let (data, c) = (img.data(), img.channels());
    let (left, right): (Vec<usize>, Vec<usize>) = cols.iter().map(|&(x0, x1, _)| (x0 * c, x1 * c)).unzip();
    let (wl, wr): (Vec<f32>, Vec<f32>) = cols.iter().map(|&(_, _, fx)| (1.0 - fx, fx)).unzip();
    // one source row blended along x at every output column
    let along_x = |r: &[u8], dst: &mut [f32]| {
        for ((((d, &l), &rr), &a), &b) in dst.iter_mut().zip(&left).zip(&right).zip(&wl).zip(&wr) {
            *d = r[l] as f32 * a + r[rr] as f32 * b;
        }
    };
    let mut out = vec![0f32; w * h];
    let (mut top, mut bot) = (vec![0f32; w], vec![0f32; w]);
    for (&(y0, y1, fy), o) in rows.iter().zip(out.chunks_exact_mut(w)) {
        along_x(&data[y0 * sw * c..(y0 + 1) * sw * c], &mut top);
        along_x(&data[y1 * sw * c..(y1 + 1) * sw * c], &mut bot);
        let (a, b) = (1.0 - fy, fy);
        for ((o, &t), &u) in o.iter_mut().zip(&top).zip(&bot) {
            *o = t * a + u * b;
        }
    }
    Image::from_vec(w, h, 1, out).expect("w · h values")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resize_gives_the_bits_of_the_per_pixel_formula() {
        // the formula as written per pixel before the taps were computed once per column and row
        let per_pixel = |img: &Image<u8>, w: usize, h: usize| {
            let (sw, sh) = (img.width(), img.height());
            let (sx, sy) = (sw as f32 / w as f32, sh as f32 / h as f32);
            let taps = |dst: usize, scale: f32, n: usize| -> (usize, usize, f32) {
                let s = ((dst as f32 + 0.5) * scale - 0.5).max(0.0);
                let i0 = (s.floor() as usize).min(n - 1);
                (i0, (i0 + 1).min(n - 1), s - i0 as f32)
            };
            Image::from_fn(w, h, |x, y| {
                let (x0, x1, fx) = taps(x, sx, sw);
                let (y0, y1, fy) = taps(y, sy, sh);
                let g = |xx: usize, yy: usize| img.get(xx, yy, 0) as f32;
                let top = g(x0, y0) * (1.0 - fx) + g(x1, y0) * fx;
                let bot = g(x0, y1) * (1.0 - fx) + g(x1, y1) * fx;
                top * (1.0 - fy) + bot * fy
            })
        };
        for (sw, sh, w, h) in [(256, 256, 80, 80), (97, 61, 80, 13), (33, 200, 7, 80), (80, 80, 80, 80)] {
            let img = Image::from_fn(sw, sh, |x, y| ((x * 37 + y * 101 + x * y) % 251) as u8);
            let (a, b) = (resize_bilinear(&img, w, h), per_pixel(&img, w, h));
            assert_eq!(a.size(), (w, h));
            let bits = |i: &Image<f32>| i.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "{sw}x{sh} -> {w}x{h}");
        }
    }
}
