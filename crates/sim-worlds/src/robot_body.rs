//! Robot bodies from URDF: collision geometry as a parry compound and link poses as parry poses,
//! both from `robots` forward kinematics.

use crate::error::SimError;
use crate::world::Body;
use glam::{DAffine3, DQuat, Quat, Vec3};
use parry3d::math::Pose;
use parry3d::shape::{Ball, Capsule, Compound, Cuboid, Cylinder, SharedShape};
use robots::{Geometry, Robot};

/// A `robots` pose (f64 affine, rigid) as a parry pose (f32).
pub fn pose_from_affine(a: &DAffine3) -> Pose {
    let q = DQuat::from_mat3(&a.matrix3).normalize();
    Pose::from_parts(a.translation.as_vec3(), Quat::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32))
}

/// Every collision element of the robot at configuration `q`, in the root link's frame, as one
/// parry compound body. Meshes are an error naming the link.
pub fn collision_body(robot: &Robot, q: &[f64]) -> Result<Body, SimError> {
    let fk = robot.forward_kinematics(q)?;
    let up = Quat::from_rotation_x(std::f32::consts::FRAC_PI_2);
    let mut parts: Vec<(Pose, SharedShape)> = Vec::new();
    for (li, link) in robot.links.iter().enumerate() {
        for c in &link.collisions {
            let pose = pose_from_affine(&(fk[li] * c.origin));
            let part = match c.geometry {
                Geometry::Box { size } => (
                    pose,
                    SharedShape::new(Cuboid::new(
                        Vec3::new(size[0] as f32, size[1] as f32, size[2] as f32) * 0.5,
                    )),
                ),
                Geometry::Cylinder { radius, length } => (
                    Pose::from_parts(pose.translation, pose.rotation * up),
                    SharedShape::new(Cylinder::new(length as f32 * 0.5, radius as f32)),
                ),
                Geometry::Sphere { radius } => (pose, SharedShape::new(Ball::new(radius as f32))),
                Geometry::Capsule { radius, length } => {
                    (pose, SharedShape::new(Capsule::new_z(length as f32 * 0.5, radius as f32)))
                }
                Geometry::Mesh { ref filename, .. } => {
                    return Err(SimError::config(
                        &format!("link `{}` collision geometry", link.name),
                        filename,
                        "a box, cylinder, sphere or capsule (meshes are not loaded)",
                    ));
                }
            };
            parts.push(part);
        }
    }
    if parts.is_empty() {
        return Err(SimError::config(
            "robot collision geometry",
            &robot.name,
            "at least one <collision> element",
        ));
    }
    Ok(Body::new(SharedShape::new(Compound::new(parts)), Pose::identity()))
}
