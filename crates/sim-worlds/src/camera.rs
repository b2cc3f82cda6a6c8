//! Camera frames and the renderer's camera: a [`stereo_vision::Camera`] (pinhole + Brown–Conrady,
//! OpenCV's model and conventions) with its per-pixel ray table and screen tiles, plus camera poses.
//!
//! Camera frame: OpenCV optical frame (x right, y down, z forward). Pixel (i, j) has its centre at
//! u = i, v = j (OpenCV). A pose is `world_from_camera`. Depth images hold the optical-axis depth Z
//! (not the ray length), the quantity stereo reprojection `Z = f·T/d` estimates.

use crate::error::SimError;
use glam::{DVec2, Mat3, Quat, Vec3};
use parry3d::math::Pose;
use stereo_vision::{Camera, Distortion, Intrinsics};

/// A camera of `width` × `height` pixels with square pixels, the principal point at the image
/// centre, horizontal field of view `hfov_deg` and lens distortion `dist`.
pub fn pinhole(width: usize, height: usize, hfov_deg: f64, dist: Distortion) -> Result<Camera, SimError> {
    Ok(Camera::new(Intrinsics::from_hfov(width, height, hfov_deg)?, dist, width, height)?)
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

/// A camera prepared for rendering: its ray table and screen tiles (build once, reuse).
#[derive(Debug, Clone)]
pub struct CameraModel {
    camera: Camera,
    /// Per pixel (row-major) ray (x, y, 1) in the camera frame.
    pub(crate) rays: Vec<Vec3>,
    pub(crate) tile: u32,
    pub(crate) tiles_x: u32,
    pub(crate) tiles_y: u32,
    /// Per tile: bounds of x/z and y/z of its rays: [xmin, xmax, ymin, ymax].
    pub(crate) tile_rects: Vec<[f32; 4]>,
}

impl CameraModel {
    /// The ray table of `camera`: pixel centres undistorted to convergence
    /// ([`Camera::normalize`]), stored as f32 `(x, y, 1)`.
    pub fn new(camera: Camera) -> Self {
        let (w, h) = (camera.width as u32, camera.height as u32);
        let mut rays = Vec::with_capacity((w * h) as usize);
        for j in 0..h {
            for i in 0..w {
                let n = camera.normalize(DVec2::new(i as f64, j as f64));
                rays.push(Vec3::new(n.x as f32, n.y as f32, 1.0));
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
        CameraModel { camera, rays, tile, tiles_x, tiles_y, tile_rects }
    }

    /// The camera (intrinsics, distortion, image size).
    pub fn camera(&self) -> &Camera {
        &self.camera
    }
    /// Image width (pixels).
    pub fn width(&self) -> usize {
        self.camera.width
    }
    /// Image height (pixels).
    pub fn height(&self) -> usize {
        self.camera.height
    }
    /// Ray (x, y, 1) of pixel (i, j) in the camera frame.
    pub fn ray(&self, i: usize, j: usize) -> Vec3 {
        self.rays[j * self.camera.width + i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn ray_table_projects_back_to_the_pixels() {
        let cam = pinhole(160, 90, 100.0, Distortion::from_array([-0.2, 0.03, 0.0005, 0.0002, 0.0])).unwrap();
        let m = CameraModel::new(cam);
        for &(u, v) in &[(0usize, 0usize), (159, 89), (80, 10), (3, 60)] {
            let r = m.ray(u, v).as_dvec3();
            let px = cam.project(r * 2.5).unwrap();
            assert!((px.x - u as f64).abs() < 1e-3 && (px.y - v as f64).abs() < 1e-3, "{u},{v} -> {px}");
        }
        assert!(cam.project(DVec3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn bad_cameras_are_errors_naming_the_value() {
        let e = pinhole(64, 48, 180.0, Distortion::NONE).unwrap_err().to_string();
        assert!(e.contains("hfov_deg") && e.contains("180"), "{e}");
        let e = pinhole(0, 48, 90.0, Distortion::NONE).unwrap_err().to_string();
        assert!(e.contains("0x48"), "{e}");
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
