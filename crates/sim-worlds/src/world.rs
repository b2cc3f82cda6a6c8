//! Geometry and contacts on parry: the scene's primitives as parry shapes, collision queries for
//! a moving robot body (conservative advancement, so contacts are never stepped over), and the
//! parry ray-cast depth renderer kept as the correctness reference for [`crate::render`].
//!
//! Contact rule: a body collides when parry's intersection test says so or its distance to an
//! obstacle is at most [`CONTACT_TOLERANCE`] (exact touching is a collision, a 1 mm gap is not). The floor is not an
//! obstacle for ground robots; it takes part in ray casts only.

use crate::camera::CameraModel;
use crate::render::{DepthImage, NEAR, depth_image};
use crate::scene::{Scene, Shape as SceneShape};
use glam::{Quat, Vec2, Vec3};
use parry3d::bounding_volume::Aabb;
use parry3d::math::Pose;
use parry3d::query::{self, Ray, RayCast};
use parry3d::shape::{Ball, Capsule, Cuboid, Cylinder, HalfSpace, Shape, SharedShape};
use rayon::prelude::*;
use robots::Pose2;

/// Distance (m) at or below which two shapes are in contact (parry's GJK/EPA distances are good
/// to a few 1e-5 m on curved shapes, so 0.1 mm is the resolution we promise).
pub const CONTACT_TOLERANCE: f32 = 1e-4;

/// The 3-D pose of a ground robot's base at planar pose `p` with the base at height `z`
/// (`world_from_base`; parry's geometry is f32, so the pose is rounded to f32).
pub fn base_pose(p: &Pose2, z: f32) -> Pose {
    Pose::from_parts(Vec3::new(p.x as f32, p.y as f32, z), Quat::from_rotation_z(p.yaw as f32))
}

/// The pose a fraction `s` along the motion from `from` to `to`: position and yaw interpolated
/// linearly (exact for a straight drive or a turn in place). Computed in f32, the precision of the
/// sweep's geometry, so the result is the pose the sweep tested.
pub fn interpolate(from: &Pose2, to: &Pose2, s: f32) -> Pose2 {
    let lerp = |a: f64, b: f64| {
        let (a, b) = (a as f32, b as f32);
        (a + (b - a) * s) as f64
    };
    Pose2::new(lerp(from.x, to.x), lerp(from.y, to.y), lerp(from.yaw, to.yaw))
}

/// A rigid body shape carried by a robot: `shape` at `offset` in the robot's base frame.
#[derive(Clone)]
pub struct Body {
    pub shape: SharedShape,
    pub offset: Pose,
    /// Largest distance of any point of the shape from the base frame's z axis (for sweeps).
    pub reach: f32,
}

impl std::fmt::Debug for Body {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Body").field("offset", &self.offset).field("reach", &self.reach).finish()
    }
}

impl Body {
    pub fn new(shape: SharedShape, offset: Pose) -> Self {
        // reach: the farthest AABB corner (conservative) of the shape placed at the offset.
        let aabb = shape.compute_aabb(&offset);
        let mut reach = 0.0f32;
        for x in [aabb.mins.x, aabb.maxs.x] {
            for y in [aabb.mins.y, aabb.maxs.y] {
                reach = reach.max(Vec2::new(x, y).length());
            }
        }
        Body { shape, offset, reach }
    }
    /// A vertical cylinder of `radius` from `z0` to `z1` centred on the base frame's axis.
    pub fn cylinder(radius: f32, z0: f32, z1: f32) -> Self {
        let off = Pose::from_parts(
            Vec3::new(0.0, 0.0, 0.5 * (z0 + z1)),
            Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
        );
        Body::new(SharedShape::new(Cylinder::new(0.5 * (z1 - z0), radius)), off)
    }
}

/// The static world: the scene and its primitives as parry shapes.
#[derive(Clone)]
pub struct World {
    pub scene: Scene,
    shapes: Vec<(Pose, SharedShape)>,
    aabbs: Vec<Aabb>,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World").field("scene", &self.scene.name).field("shapes", &self.shapes.len()).finish()
    }
}

/// The parry shape and its pose for a scene primitive (parry's cylinders stand along y; ours along z).
pub fn parry_shape(shape: &SceneShape, position: Vec3, rotation: Quat) -> (Pose, SharedShape) {
    let up = Quat::from_rotation_x(std::f32::consts::FRAC_PI_2);
    match *shape {
        SceneShape::Cuboid { half_extents } => {
            (Pose::from_parts(position, rotation), SharedShape::new(Cuboid::new(half_extents)))
        }
        SceneShape::Sphere { radius } => {
            (Pose::from_parts(position, rotation), SharedShape::new(Ball::new(radius)))
        }
        SceneShape::Cylinder { radius, half_height } => {
            (Pose::from_parts(position, rotation * up), SharedShape::new(Cylinder::new(half_height, radius)))
        }
        SceneShape::Capsule { radius, half_height } => {
            (Pose::from_parts(position, rotation), SharedShape::new(Capsule::new_z(half_height, radius)))
        }
    }
}

impl World {
    /// The world of `scene` after its physical bounds ([`Scene::validate`]), so parry never sees a
    /// value it cannot handle; the error names the scene's file and field. Use it for a scene built
    /// or edited in code.
    pub fn try_new(scene: Scene) -> Result<Self, crate::scene::SceneError> {
        scene.validate()?;
        let shapes: Vec<(Pose, SharedShape)> =
            scene.objects.iter().map(|o| parry_shape(&o.shape, o.position, o.rotation)).collect();
        let aabbs = shapes.iter().map(|(p, s)| s.compute_aabb(p)).collect();
        Ok(World { scene, shapes, aabbs })
    }

    /// [`World::try_new`] for a scene known to be valid: one from [`Scene::load`],
    /// [`Scene::from_toml_str`] or [`Scene::builtin`] (which validate), or a subset of such a
    /// scene's objects.
    ///
    /// # Panics
    ///
    /// If the scene fails [`Scene::validate`] — a programmer error (a scene assembled or edited in
    /// code without validation); user data always reaches this through a loader, which refuses it
    /// first with a [`crate::scene::SceneError`].
    pub fn new(scene: Scene) -> Self {
        match Self::try_new(scene) {
            Ok(w) => w,
            Err(e) => panic!("World::new on a scene that fails validation (use World::try_new): {e}"),
        }
    }

    /// The obstacles, in scene order.
    pub fn shapes(&self) -> &[(Pose, SharedShape)] {
        &self.shapes
    }

    /// The axis-aligned bounding box (min, max corners) of scene object `i`, if it exists.
    pub fn bounds(&self, i: usize) -> Option<(Vec3, Vec3)> {
        self.aabbs.get(i).map(|b| (b.mins, b.maxs))
    }

    /// Smallest distance from `shape` at `pose` to any obstacle (0 when overlapping), and which.
    /// Obstacles whose bounding boxes are farther than `cutoff` are skipped (`cutoff` is returned
    /// when none is nearer).
    pub fn distance(&self, shape: &dyn Shape, pose: &Pose, cutoff: f32) -> (f32, Option<usize>) {
        let aabb = shape.compute_aabb(pose);
        let mut best = cutoff;
        let mut which = None;
        for (i, ((p, s), ob)) in self.shapes.iter().zip(&self.aabbs).enumerate() {
            if aabb_gap(&aabb, ob) >= best {
                continue;
            }
            // `contact` (SAT / GJK-EPA with a prediction distance) is exact on our primitives;
            // parry 0.31's `distance` overestimates some cuboid–cuboid gaps by millimetres.
            let d = match query::contact(pose, shape, p, s.as_ref(), best) {
                Ok(Some(c)) if c.dist > 1e-3 => c.dist,
                Ok(Some(c)) => {
                    let hit = query::intersection_test(pose, shape, p, s.as_ref());
                    if hit.map(|r| r.intersecting).unwrap_or(false) { 0.0 } else { c.dist.max(0.0) }
                }
                Ok(None) => continue,
                Err(_) => match query::distance(pose, shape, p, s.as_ref()) {
                    Ok(d) => d.distance,
                    Err(_) => {
                        let hit = query::intersection_test(pose, shape, p, s.as_ref());
                        if hit.map(|r| r.intersecting).unwrap_or(false) {
                            0.0
                        } else {
                            continue;
                        }
                    }
                },
            };
            if d < best {
                best = d;
                which = Some(i);
            }
        }
        (best, which)
    }

    /// Whether `shape` at `pose` touches or overlaps an obstacle.
    pub fn collides(&self, shape: &dyn Shape, pose: &Pose) -> bool {
        self.distance(shape, pose, 1.0).0 <= CONTACT_TOLERANCE
    }

    /// Whether a robot body at planar pose `at` (base at floor height `z`) is in contact.
    pub fn body_collides(&self, body: &Body, at: Pose2, z: f32) -> bool {
        let pose = base_pose(&at, z) * body.offset;
        self.collides(body.shape.as_ref(), &pose)
    }

    /// Clearance of a body at a planar pose (capped at `cutoff`).
    pub fn body_clearance(&self, body: &Body, at: Pose2, z: f32, cutoff: f32) -> f32 {
        let pose = base_pose(&at, z) * body.offset;
        self.distance(body.shape.as_ref(), &pose, cutoff).0
    }

    /// Sweep a body from `from` to `to` (position interpolated linearly, yaw linearly — exact for a
    /// straight drive or a turn in place) by conservative advancement. Returns the fraction of the
    /// motion at first contact and the obstacle, or `None` if the whole motion is free.
    pub fn sweep_body(&self, body: &Body, from: Pose2, to: Pose2, z: f32) -> Option<(f32, usize)> {
        // the motion's bound in f32, as the geometry
        let (fx, fy, fyaw) = (from.x as f32, from.y as f32, from.yaw as f32);
        let (tx, ty, tyaw) = (to.x as f32, to.y as f32, to.yaw as f32);
        let dxy = (Vec2::new(tx, ty) - Vec2::new(fx, fy)).length();
        let dyaw = (tyaw - fyaw).abs();
        let bound = dxy + dyaw * body.reach; // max displacement of any body point over the motion
        let at = |s: f32| interpolate(&from, &to, s);
        let mut s = 0.0f32;
        for _ in 0..10_000 {
            let pose = base_pose(&at(s), z) * body.offset;
            let (d, which) = self.distance(body.shape.as_ref(), &pose, bound + 1.0);
            if d <= CONTACT_TOLERANCE {
                return Some((s, which.unwrap_or(0)));
            }
            if bound <= 0.0 || s >= 1.0 {
                return None;
            }
            // advance so that no point moves farther than the current clearance: with distances
            // good to ~1e-4 m an overshoot is at most that deep and is caught at the next pose.
            let step = (d.max(0.5 * CONTACT_TOLERANCE) / bound).max(1e-7);
            s = (s + step).min(1.0);
        }
        None
    }

    /// First hit of a ray (origin, direction; `t` in units of |dir|) against obstacles and the
    /// floor, parry's `cast_ray` with solid shapes. Returns `(t, Some(index))`, or `(t, None)` for
    /// the floor.
    pub fn cast_ray(&self, origin: Vec3, dir: Vec3, max_t: f32) -> Option<(f32, Option<usize>)> {
        let ray = Ray::new(origin, dir);
        let mut best: Option<(f32, Option<usize>)> = None;
        let mut tmax = max_t;
        if let Some((h, _)) = self.scene.floor {
            let hs = HalfSpace::new(Vec3::Z);
            if origin.z > h
                && let Some(t) = hs.cast_ray(&Pose::translation(0.0, 0.0, h), &ray, tmax, true)
                && t >= NEAR
            {
                best = Some((t, None));
                tmax = t;
            }
        }
        for (i, (p, s)) in self.shapes.iter().enumerate() {
            if let Some(t) = s.cast_ray(p, &ray, tmax, true)
                && t >= NEAR
                && t < tmax
            {
                best = Some((t, Some(i)));
                tmax = t;
            }
        }
        best
    }

    /// The reference depth image by parry ray casts (one per pixel, every shape): optical depth Z.
    pub fn reference_depth(&self, cam: &CameraModel, pose: &Pose) -> DepthImage {
        let (w, h) = (cam.width(), cam.height());
        let mut img = depth_image(w, h);
        img.data_mut().par_chunks_mut(w).enumerate().for_each(|(j, row)| {
            for (i, v) in row.iter_mut().enumerate() {
                let d = pose.rotation * cam.ray(i, j);
                *v = self.cast_ray(pose.translation, d, 1e4).map(|(t, _)| t).unwrap_or(f32::INFINITY);
            }
        });
        img
    }
}

fn aabb_gap(a: &Aabb, b: &Aabb) -> f32 {
    let gap = (b.mins - a.maxs).max(a.mins - b.maxs).max(Vec3::ZERO);
    gap.length()
}
