//! Range sensors by parry ray casts: a laser range row (N beams in a fan) and IR proximity sensors
//! (short single beams with a saturating response). Mount poses are in the robot base frame (e.g.
//! from `robots` FK of a URDF link, via [`crate::robot_body::pose_from_affine`]); beams point along
//! the mount's +x, fanned about its +z.

use crate::world::World;
use glam::{Quat, Vec3};
use parry3d::math::Pose;

/// A set of rays from one mount.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeSensor {
    /// base_from_sensor.
    pub mount: Pose,
    /// Unit beam directions in the sensor frame.
    pub beams: Vec<Vec3>,
    /// Readings beyond this are reported as `max_range` (m).
    pub max_range: f32,
}

impl RangeSensor {
    /// `n` beams spread evenly over `fov_deg` about the mount's +z (n = 1: straight ahead).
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

    /// Ranges (m) along each beam for the robot base at `base` (world_from_base).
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
