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

/// A wide-angle eye of `width` × `height` square pixels (principal point at the centre) whose
/// image spans `hfov_deg` horizontally and `vfov_deg` vertically through a radial Brown–Conrady lens
/// (k1, k2; k3 = 0) plus the tangential terms `p1`, `p2`. A pinhole spans at most
/// 2·atan(tan(hfov/2)·h/w) vertically (88.5° for 120° at 16:9); a smaller `vfov_deg` needs barrel
/// distortion. Of the (f, k1, k2) that put the rays at hfov/2 and vfov/2 on the image edges, the one
/// whose radial map r ↦ r·(1 + k1 r² + k2 r⁴) is steepest at its flattest point up to the image
/// corner (and increasing for every r, so that no ray folds back into the image) is chosen.
/// `vfov_deg` equal to the pinhole's gives the distortion-free pinhole.
pub fn wide_angle(
    width: usize,
    height: usize,
    hfov_deg: f64,
    vfov_deg: f64,
    tangential: (f64, f64),
) -> Result<Camera, SimError> {
    if width < 2 || height < 2 {
        return Err(SimError::config("width/height", format!("{width}x{height}"), "at least 2x2"));
    }
    if !(hfov_deg > 1.0 && hfov_deg < 170.0) {
        return Err(SimError::config("hfov_deg", hfov_deg, "in (1, 170)"));
    }
    if !(vfov_deg > 1.0 && vfov_deg < 170.0) {
        return Err(SimError::config("vfov_deg", vfov_deg, "in (1, 170)"));
    }
    let (hw, hh) = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
    let (rx, ry) = ((hfov_deg / 2.0).to_radians().tan(), (vfov_deg / 2.0).to_radians().tan());
    let a = hw / hh;
    let pinhole_vfov = 2.0 * (rx / a).atan().to_degrees();
    let (f, k1, k2) = if (pinhole_vfov - vfov_deg).abs() < 1e-9 {
        (hw / rx, 0.0, 0.0)
    } else {
        // g(r) = r (1 + k1 r² + k2 r⁴); g(rx) / g(ry) = a is linear in k1 for a given k2.
        let g = |k1: f64, k2: f64, r: f64| r * (1.0 + k1 * r * r + k2 * r.powi(4));
        let slope = |k1: f64, k2: f64, s: f64| 1.0 + 3.0 * k1 * s + 5.0 * k2 * s * s; // g'(r), s = r²
        let mut best: Option<(f64, f64, f64, f64)> = None; // (min slope, f, k1, k2)
        for i in 0..=4000 {
            let k2 = -0.5 + i as f64 * (1.0 / 4000.0);
            let den = rx.powi(3) - a * ry.powi(3);
            if den.abs() < 1e-12 {
                continue;
            }
            let k1 = -(rx * (1.0 + k2 * rx.powi(4)) - a * ry * (1.0 + k2 * ry.powi(4))) / den;
            let gx = g(k1, k2, rx);
            if gx.is_nan() || gx <= 0.0 {
                continue;
            }
            let f = hw / gx;
            // increasing everywhere: g'(r) > 0 for all s = r² ≥ 0 (a quadratic in s)
            let s_min = if k2 > 0.0 { (-3.0 * k1 / (10.0 * k2)).max(0.0) } else { f64::INFINITY };
            if k2 < 0.0 || (k2 == 0.0 && k1 < 0.0) || slope(k1, k2, s_min) <= 0.0 {
                continue;
            }
            // flattest point up to the ray of the image corner
            let rc_px = (hw * hw + hh * hh).sqrt() / f;
            let (mut r, mut flat) = (0.0, f64::INFINITY);
            while g(k1, k2, r) < rc_px && r < 20.0 {
                flat = flat.min(slope(k1, k2, r * r));
                r += 1e-3;
            }
            if r < 20.0 && best.is_none_or(|b| flat > b.0) {
                best = Some((flat, f, k1, k2));
            }
        }
        let Some((_, f, k1, k2)) = best else {
            return Err(SimError::config(
                "hfov_deg/vfov_deg",
                format!("{hfov_deg}/{vfov_deg} at {width}x{height}"),
                "fields a radial lens (k1, k2) can map onto the image without folding",
            ));
        };
        (f, k1, k2)
    };
    let k = Intrinsics { fx: f, fy: f, cx: hw, cy: hh };
    let dist = Distortion { k1, k2, p1: tangential.0, p2: tangential.1, k3: 0.0 };
    Ok(Camera::new(k, dist, width, height)?)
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
    /// The same rays' x and y as two arrays (row-major), for loading a packet's lanes at once.
    pub(crate) rays_x: Vec<f32>,
    pub(crate) rays_y: Vec<f32>,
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
        let rays_x = rays.iter().map(|d| d.x).collect();
        let rays_y = rays.iter().map(|d| d.y).collect();
        CameraModel { camera, rays, rays_x, rays_y, tile, tiles_x, tiles_y, tile_rects }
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

    /// The field of view of a camera measured from its own projection: the angle between the rays
    /// of the left and right (top and bottom) edge centres.
    fn measured_fov(cam: &Camera) -> (f64, f64) {
        let (w, h) = (cam.width as f64 - 1.0, cam.height as f64 - 1.0);
        let ang = |a: DVec2, b: DVec2| cam.unproject(a).angle_between(cam.unproject(b)).to_degrees();
        (
            ang(DVec2::new(0.0, h / 2.0), DVec2::new(w, h / 2.0)),
            ang(DVec2::new(w / 2.0, 0.0), DVec2::new(w / 2.0, h)),
        )
    }

    #[test]
    fn wide_angle_eye_spans_the_stated_field() {
        for (w, h) in [(640, 360), (160, 90), (320, 180)] {
            let cam = wide_angle(w, h, 120.0, 62.0, (5e-4, -3e-4)).unwrap();
            let (hf, vf) = measured_fov(&cam);
            assert!((hf - 120.0).abs() < 0.05 && (vf - 62.0).abs() < 0.05, "{w}x{h}: {hf} x {vf}");
            assert_eq!(cam.k.fx, cam.k.fy, "square pixels");
            // every border pixel's ray projects back onto itself (no fold, undistortion converges)
            let m = CameraModel::new(cam);
            for (u, v) in
                (0..w).flat_map(|u| [(u, 0), (u, h - 1)]).chain((0..h).flat_map(|v| [(0, v), (w - 1, v)]))
            {
                let px = cam.project(m.ray(u, v).as_dvec3()).unwrap();
                assert!((px.x - u as f64).abs() < 1e-3 && (px.y - v as f64).abs() < 1e-3, "{u},{v} -> {px}");
            }
        }
        // the pinhole's own vertical field needs no distortion
        let vf = 2.0 * (60f64.to_radians().tan() * 179.5 / 319.5).atan().to_degrees();
        let cam = wide_angle(640, 360, 120.0, vf, (0.0, 0.0)).unwrap();
        assert!(cam.dist.is_zero());
        let e = wide_angle(640, 360, 120.0, 0.5, (0.0, 0.0)).unwrap_err().to_string();
        assert!(e.contains("vfov_deg") && e.contains("0.5"), "{e}");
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
