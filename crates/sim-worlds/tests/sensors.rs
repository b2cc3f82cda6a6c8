//! The sensors against their references: range rows and IR beams against parry's own ray casts
//! and the analytic distances of a wall, and the cameras against the renderer they wrap.

use glam::{Quat, Vec3};
use parry3d::math::Pose;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::HalfSpace;
use sim_worlds::camera::{CameraModel, look_at, pinhole};
use sim_worlds::render::{RenderSettings, Renderer};
use sim_worlds::scene::Scene;
use sim_worlds::sensors::{DepthCamera, IrSensor, RangeSensor, RgbCamera, Sensor, Surroundings, ir_response};
use sim_worlds::world::World;
use stereo_vision::Distortion;

/// A wall whose face is the plane x = 2, a post in front of it, a floor at z = 0.
const ROOM: &str = r#"
[floor]
z = 0.0
material = "m"
[[materials]]
name = "m"
kind = "noise"
color = [0.5, 0.5, 0.5]
[[objects]]
name = "wall"
shape = "box"
size = [0.2, 20.0, 2.0]
position = [2.1, 0.0, 1.0]
material = "m"
[[objects]]
name = "post"
shape = "cylinder"
radius = 0.1
height = 1.0
position = [1.0, -0.6, 0.5]
material = "m"
"#;

fn world() -> World {
    World::new(Scene::from_toml_str(ROOM, "sensor_room.toml").unwrap())
}

/// The first hit of a ray by parry's `RayCast` on every shape and the floor half-space, capped.
fn parry_range(world: &World, origin: Vec3, dir: Vec3, max: f32) -> f32 {
    let ray = Ray::new(origin, dir);
    let mut best = max;
    for (pose, shape) in world.shapes() {
        if let Some(t) = shape.cast_ray(pose, &ray, best, true) {
            best = best.min(t);
        }
    }
    let floor = HalfSpace::new(Vec3::Z);
    if let Some(t) = floor.cast_ray(&Pose::identity(), &ray, best, true) {
        best = best.min(t);
    }
    best
}

#[test]
fn laser_row_matches_parry_ray_casts_and_the_wall() {
    let w = world();
    let r = Renderer::new(&w.scene);
    let at = Surroundings { world: &w, renderer: &r, noise_seed: 0 };
    // mounted 0.3 m up and 0.1 m ahead of the base, level
    let mount = Pose::translation(0.1, 0.0, 0.3);
    let laser = RangeSensor::laser_row(mount, 31, 120.0, 8.0);
    for (base, label) in [
        (Pose::identity(), "base at the origin"),
        (Pose::from_parts(Vec3::new(0.2, 0.3, 0.0), Quat::from_rotation_z(0.25)), "base turned 0.25 rad"),
    ] {
        let ranges = laser.sense(&at, &base).unwrap();
        assert_eq!(ranges.len(), 31);
        let s = base * mount;
        for (k, (b, got)) in laser.beams.iter().zip(&ranges).enumerate() {
            let d = s.rotation * *b;
            let want = parry_range(&w, s.translation, d, 8.0);
            assert!((got - want).abs() <= 1e-5, "{label}, beam {k}: {got} vs parry {want}");
            assert!(*got > 0.0 && *got <= 8.0, "{label}, beam {k}: {got} outside (0, 8]");
        }
    }
    // level beams that miss the post reach the wall face x = 2 at (2 − x0) / cos(angle)
    let ranges = laser.ranges(&w, &Pose::identity());
    let mut on_wall = 0;
    for (b, got) in laser.beams.iter().zip(&ranges) {
        let expect = (2.0 - 0.1) / b.x;
        let hits_post = parry_range(&w, Vec3::new(0.1, 0.0, 0.3), *b, 8.0) < expect - 1e-3;
        if expect <= 8.0 && !hits_post {
            assert!((got - expect).abs() < 1e-4, "beam {b}: {got} vs wall {expect}");
            on_wall += 1;
        }
    }
    assert!(on_wall > 20, "most beams see the wall ({on_wall})");
    // the post is in the row: some beam reads less than the wall would
    assert!(
        laser.beams.iter().zip(&ranges).any(|(b, r)| *r < (2.0 - 0.1) / b.x - 0.5),
        "a beam should see the post"
    );
}

#[test]
fn beams_report_max_range_when_nothing_is_hit() {
    let w = world();
    // facing away from the wall, level, above the floor: nothing within 5 m
    let away = Pose::from_parts(Vec3::new(0.0, 0.0, 0.3), Quat::from_rotation_z(std::f32::consts::PI));
    let laser = RangeSensor::laser_row(away, 5, 40.0, 5.0);
    assert!(laser.ranges(&w, &Pose::identity()).iter().all(|r| *r == 5.0));
    // a single beam (n = 1) points straight ahead
    let one = RangeSensor::laser_row(Pose::translation(0.0, 0.0, 0.3), 1, 90.0, 5.0);
    assert_eq!(one.beams, vec![Vec3::X]);
    // pitched down 45°: the floor at 0.3 m height is hit at 0.3·√2
    let down = Pose::from_parts(Vec3::new(0.0, 0.0, 0.3), Quat::from_rotation_y(std::f32::consts::FRAC_PI_4));
    let r = RangeSensor::ir(down, 2.0).ranges(&w, &Pose::identity())[0];
    assert!((r - 0.3 * 2f32.sqrt()).abs() < 1e-5, "floor at {r}");
}

#[test]
fn ir_sensor_saturates_near_and_reads_zero_far() {
    let w = world();
    let r = Renderer::new(&w.scene);
    let at = Surroundings { world: &w, renderer: &r, noise_seed: 0 };
    let ir =
        |x: f32| IrSensor { beams: RangeSensor::ir(Pose::translation(x, 0.0, 1.5), 0.5), saturation: 0.05 };
    // 0.03 m from the wall: saturated; 0.2 m: (0.05 / 0.2)²; 1.9 m: beyond max range
    assert_eq!(ir(1.97).sense(&at, &Pose::identity()).unwrap(), vec![1.0]);
    let v = ir(1.8).sense(&at, &Pose::identity()).unwrap()[0];
    assert!((v - ir_response(0.2, 0.05, 0.5)).abs() < 1e-5 && (v - 0.0625).abs() < 1e-4, "{v}");
    assert_eq!(ir(0.1).sense(&at, &Pose::identity()).unwrap(), vec![0.0]);
    assert_eq!(ir_response(f32::NAN, 0.05, 0.5), 0.0);
}

#[test]
fn cameras_see_what_the_renderer_renders_from_their_mount() {
    let w = world();
    let r = Renderer::new(&w.scene);
    let cam = pinhole(48, 32, 90.0, Distortion::from_array([-0.05, 0.01, 0.0, 0.0, 0.0])).unwrap();
    // optical frame looking along the base's +x from 0.3 m up
    let mount = look_at(Vec3::new(0.0, 0.0, 0.3), Vec3::new(1.0, 0.0, 0.3), Vec3::Z);
    let base = Pose::from_parts(Vec3::new(0.2, 0.1, 0.0), Quat::from_rotation_z(0.1));
    let at = Surroundings { world: &w, renderer: &r, noise_seed: 9 };
    let depth = DepthCamera::new(cam, mount, false).sense(&at, &base).unwrap();
    let model = CameraModel::new(cam);
    assert_eq!(depth, r.render_depth(&model, &(base * mount), false));
    assert_eq!(depth.size(), (48, 32));
    // the centre pixel sees the wall face x = 2 along the turned optical axis
    let axis = (base * mount).rotation * Vec3::Z;
    let want = (2.0 - (base * mount).translation.x) / axis.x;
    let got = depth.get(24, 16, 0);
    assert!((got - want).abs() < 0.05, "centre depth {got} vs ~{want}");
    let rgb = RgbCamera::new(cam, mount, 2.0, false).sense(&at, &base).unwrap();
    let s = RenderSettings { noise_sigma: 2.0, noise_seed: 9, parallel: false };
    assert_eq!(rgb, r.render_rgb(&model, &(base * mount), &s));
    assert_eq!((rgb.size(), rgb.channels()), ((48, 32), 3));
}
