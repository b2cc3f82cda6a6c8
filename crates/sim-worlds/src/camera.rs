//! Pinhole cameras with optional Brown–Conrady distortion (OpenCV's k1, k2, p1, p2, k3 model),
//! their per-pixel ray tables, and camera poses.
//!
//! Camera frame: OpenCV optical frame (x right, y down, z forward). Pixel (i, j) has its centre at
//! u = i, v = j (OpenCV). A pose is `world_from_camera`. Depth images hold the optical-axis depth Z
//! (not the ray length), the quantity stereo reprojection `Z = f·T/d` estimates.

use glam::{Mat3, Quat, Vec3};
use parry3d::math::Pose;

/// Camera intrinsics in pixels, plus optional distortion (k1, k2, p1, p2, k3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub distortion: Option<[f64; 5]>,
}

impl Intrinsics {
    /// Square pixels, principal point at the image centre, horizontal field of view in degrees.
    pub fn from_hfov(width: u32, height: u32, hfov_deg: f64) -> Self {
        let fx = (width as f64 / 2.0) / (hfov_deg.to_radians() / 2.0).tan();
        Intrinsics {
            width,
            height,
            fx,
            fy: fx,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
            distortion: None,
        }
    }

    pub fn with_distortion(mut self, d: [f64; 5]) -> Self {
        self.distortion = Some(d);
        self
    }

    /// Vertical field of view (degrees) of the undistorted pinhole.
    pub fn vfov_deg(&self) -> f64 {
        2.0 * ((self.height as f64 / 2.0) / self.fy).atan().to_degrees()
    }

    /// Apply the distortion to ideal normalised coordinates.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        match self.distortion {
            None => (x, y),
            Some([k1, k2, p1, p2, k3]) => {
                let r2 = x * x + y * y;
                let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
                (
                    x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                    y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
                )
            }
        }
    }

    /// Invert the distortion (Gauss–Newton from the distorted point); exact without distortion.
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        let Some([k1, k2, p1, p2, k3]) = self.distortion else {
            return (xd, yd);
        };
        let (mut x, mut y) = (xd, yd);
        for _ in 0..30 {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-14 && ey.abs() < 1e-14 {
                break;
            }
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2); // d radial / d r2
            let j00 = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x;
            let j01 = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y;
            let j10 = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y;
            let j11 = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x;
            let det = j00 * j11 - j01 * j10;
            if det.abs() < 1e-12 {
                break;
            }
            x -= (j11 * ex - j01 * ey) / det;
            y -= (-j10 * ex + j00 * ey) / det;
        }
        (x, y)
    }

    /// Project a point in the camera frame to pixel coordinates (with distortion); `None` behind.
    pub fn project(&self, p: Vec3) -> Option<(f64, f64)> {
        if p.z <= 1e-9 {
            return None;
        }
        let (x, y) = self.distort(p.x as f64 / p.z as f64, p.y as f64 / p.z as f64);
        Some((self.fx * x + self.cx, self.fy * y + self.cy))
    }

    /// Ray direction (x, y, 1) in the camera frame through pixel coordinates (u, v).
    pub fn ray(&self, u: f64, v: f64) -> Vec3 {
        let (x, y) = self.undistort((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        Vec3::new(x as f32, y as f32, 1.0)
    }

    /// The 3 × 3 camera matrix K, row-major.
    pub fn k(&self) -> [[f64; 3]; 3] {
        [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]]
    }
}

/// Rotation taking the optical frame (z forward, x right, y down) to a URDF/ROS link frame
/// (x forward, y left, z up): `link_from_optical`.
pub fn link_from_optical() -> Quat {
    Quat::from_mat3(&Mat3::from_cols(
        Vec3::new(0.0, -1.0, 0.0),
        Vec3::new(0.0, 0.0, -1.0),
        Vec3::new(1.0, 0.0, 0.0),
    ))
}

/// `world_from_camera` (optical frame) for a camera at `eye` looking at `target`, `up` roughly up.
pub fn look_at(eye: Vec3, target: Vec3, up: Vec3) -> Pose {
    let z = (target - eye).normalize();
    let x = z.cross(up).normalize();
    let y = z.cross(x);
    Pose::from_parts(eye, Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize())
}

/// A camera: intrinsics with their precomputed ray table and screen tiles (build once, reuse).
#[derive(Debug, Clone)]
pub struct CameraModel {
    pub intrinsics: Intrinsics,
    /// Per pixel (row-major) ray (x, y, 1) in the camera frame.
    pub(crate) rays: Vec<Vec3>,
    pub(crate) tile: u32,
    pub(crate) tiles_x: u32,
    pub(crate) tiles_y: u32,
    /// Per tile: bounds of x/z and y/z of its rays: [xmin, xmax, ymin, ymax].
    pub(crate) tile_rects: Vec<[f32; 4]>,
}

impl CameraModel {
    pub fn new(intrinsics: Intrinsics) -> Self {
        let (w, h) = (intrinsics.width, intrinsics.height);
        let mut rays = Vec::with_capacity((w * h) as usize);
        for j in 0..h {
            for i in 0..w {
                rays.push(intrinsics.ray(i as f64, j as f64));
            }
        }
        let tile = if w.max(h) <= 200 { 8 } else { 16 };
        let tiles_x = w.div_ceil(tile);
        let tiles_y = h.div_ceil(tile);
        let mut tile_rects = Vec::with_capacity((tiles_x * tiles_y) as usize);
        for ty in 0..tiles_y {
            for tx in 0..tiles_x {
                let mut r = [f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY];
                for j in ty * tile..((ty + 1) * tile).min(h) {
                    for i in tx * tile..((tx + 1) * tile).min(w) {
                        let d = rays[(j * w + i) as usize];
                        r[0] = r[0].min(d.x);
                        r[1] = r[1].max(d.x);
                        r[2] = r[2].min(d.y);
                        r[3] = r[3].max(d.y);
                    }
                }
                // a hair of slack against rounding
                let e = 1e-5;
                tile_rects.push([r[0] - e, r[1] + e, r[2] - e, r[3] + e]);
            }
        }
        CameraModel { intrinsics, rays, tile, tiles_x, tiles_y, tile_rects }
    }

    pub fn width(&self) -> u32 {
        self.intrinsics.width
    }
    pub fn height(&self) -> u32 {
        self.intrinsics.height
    }
    /// Ray (x, y, 1) of pixel (i, j) in the camera frame.
    pub fn ray(&self, i: u32, j: u32) -> Vec3 {
        self.rays[(j * self.intrinsics.width + i) as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undistort_inverts_distort() {
        let k = Intrinsics::from_hfov(64, 36, 90.0).with_distortion([-0.28, 0.07, 0.001, -0.0015, -0.008]);
        for &(x, y) in &[(0.0, 0.0), (0.5, -0.3), (-0.9, 0.5), (0.2, 0.55)] {
            let (xd, yd) = k.distort(x, y);
            let (xu, yu) = k.undistort(xd, yd);
            assert!((xu - x).abs() < 1e-12 && (yu - y).abs() < 1e-12, "{x},{y} -> {xu},{yu}");
        }
    }

    #[test]
    fn project_of_ray_is_the_pixel() {
        let k = Intrinsics::from_hfov(160, 90, 100.0).with_distortion([-0.2, 0.03, 0.0005, 0.0002, 0.0]);
        for &(u, v) in &[(0.0, 0.0), (159.0, 89.0), (80.0, 10.0), (3.5, 60.25)] {
            let r = k.ray(u, v);
            let (pu, pv) = k.project(r * 2.5).unwrap();
            assert!((pu - u).abs() < 1e-3 && (pv - v).abs() < 1e-3, "{u},{v} -> {pu},{pv}");
        }
    }

    #[test]
    fn look_at_points_the_optical_axis() {
        let p = look_at(Vec3::new(1.0, 2.0, 3.0), Vec3::new(4.0, 2.0, 3.0), Vec3::Z);
        let z = p.rotation * Vec3::Z;
        let y = p.rotation * Vec3::Y;
        assert!((z - Vec3::X).length() < 1e-6);
        assert!((y - Vec3::NEG_Z).length() < 1e-6, "image down is world down");
        let q = link_from_optical();
        assert!((q * Vec3::Z - Vec3::X).length() < 1e-6);
        assert!((q * Vec3::X - Vec3::NEG_Y).length() < 1e-6);
    }
}
