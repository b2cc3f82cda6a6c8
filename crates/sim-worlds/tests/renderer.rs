//! The fast renderer against parry's ray casts (the reference): depth equal within 1e-4 relative
//! wherever both hit, and the same hit / miss mask up to silhouette pixels.

use glam::Vec3;
use parry3d::math::Pose;
use sim_worlds::camera::{CameraModel, look_at, pinhole};
use sim_worlds::render::{RenderSettings, Renderer};
use sim_worlds::scene::{Scene, Shape};
use sim_worlds::world::World;
use stereo_vision::Distortion;

const PRIMITIVES: &str = include_str!("scenes/primitives.toml");

/// Compares depth images. Boxes, spheres and the floor are analytic in parry too: 1e-4 relative,
/// every pixel. parry casts rays on cylinders and capsules by GJK (a support-map iteration with its
/// own tolerance), so there a pixel may differ by more; such pixels must be rare (<= 0.5 %), on a
/// support-map shape, and within 1e-3.
fn compare(world: &World, cam: &CameraModel, pose: &Pose, label: &str) -> usize {
    let fast = Renderer::new(&world.scene).render_depth(cam, pose, false);
    let reference = world.reference_depth(cam, pose);
    let w = cam.width();
    let mut both = 0;
    let mut mask_diff = 0;
    let mut loose = 0;
    for (k, (a, b)) in fast.data().iter().zip(reference.data()).enumerate() {
        match (a.is_finite(), b.is_finite()) {
            // grazing floor hits kilometres away carry f32 rounding of the plane equation
            (true, true) if b.max(*a) > 100.0 => {}
            (true, true) => {
                both += 1;
                let rel = (a - b).abs() / b.abs().max(1e-6);
                if rel > 1e-4 {
                    let d = pose.rotation * cam.ray(k % w, k / w);
                    let hit = world.cast_ray(pose.translation, d, 1e4).and_then(|h| h.1);
                    let curved = hit.is_some_and(|i| {
                        matches!(world.scene.objects[i].shape, Shape::Cylinder { .. } | Shape::Capsule { .. })
                    });
                    assert!(
                        curved && rel <= 1e-3,
                        "{label}: pixel {k}: fast {a} vs parry {b} (object {hit:?})"
                    );
                    loose += 1;
                }
            }
            (false, false) => {}
            _ => mask_diff += 1,
        }
    }
    let n = fast.data().len();
    assert!(loose * 200 <= n, "{label}: {loose} of {n} pixels beyond 1e-4");
    // hit/miss may differ only on a silhouette pixel whose ray grazes an edge in f32
    assert!(mask_diff * 1000 <= n, "{label}: {mask_diff} of {n} pixels hit in one renderer only");
    both
}

#[test]
fn every_primitive_matches_parry() {
    let world = World::new(Scene::from_toml_str(PRIMITIVES, "primitives.toml").unwrap());
    let plain = CameraModel::new(pinhole(96, 64, 90.0, Distortion::NONE).unwrap());
    let warped = CameraModel::new(
        pinhole(96, 64, 100.0, Distortion::from_array([-0.25, 0.06, 0.002, -0.001, 0.0])).unwrap(),
    );
    let views = [
        look_at(Vec3::new(0.0, 0.0, 0.6), Vec3::new(2.0, 0.0, 0.4), Vec3::Z),
        look_at(Vec3::new(0.3, 1.8, 1.5), Vec3::new(2.2, -0.2, 0.3), Vec3::Z),
        look_at(Vec3::new(4.5, 1.0, 0.25), Vec3::new(1.5, -0.2, 0.4), Vec3::Z),
    ];
    for (k, v) in views.iter().enumerate() {
        let hits = compare(&world, &plain, v, &format!("pinhole view {k}"));
        assert!(hits > 96 * 64 / 2, "view {k} should mostly hit something ({hits})");
        compare(&world, &warped, v, &format!("distorted view {k}"));
    }
}

#[test]
fn the_miro_room_matches_parry() {
    let world = World::new(Scene::builtin("miro_room").unwrap());
    let cam = CameraModel::new(
        pinhole(80, 45, 116.0, Distortion::from_array([-0.05, 0.01, 0.0, 0.0, 0.0])).unwrap(),
    );
    for (eye, target) in [
        (Vec3::new(3.5, 4.5, 0.25), Vec3::new(2.2, 4.6, 0.3)),
        (Vec3::new(1.0, 1.0, 0.25), Vec3::new(6.0, 8.0, 0.25)),
        (Vec3::new(6.0, 7.0, 1.2), Vec3::new(3.0, 2.0, 0.0)),
    ] {
        let hits = compare(&world, &cam, &look_at(eye, target, Vec3::Z), "room");
        assert_eq!(hits, 80 * 45, "inside a closed room every ray hits");
    }
}

#[test]
fn threads_and_noise_are_deterministic() {
    let scene = Scene::builtin("miro_arena").unwrap();
    let r = Renderer::new(&scene);
    let cam = CameraModel::new(pinhole(64, 48, 90.0, Distortion::NONE).unwrap());
    let pose = look_at(Vec3::new(0.4, 0.4, 0.25), Vec3::new(2.0, 2.0, 0.2), Vec3::Z);
    let s = RenderSettings { noise_sigma: 3.0, noise_seed: 42, parallel: true };
    let a = r.render_rgb(&cam, &pose, &s);
    let b = r.render_rgb(&cam, &pose, &RenderSettings { parallel: false, ..s });
    assert_eq!(a, b, "threads must not change the image");
    let c = r.render_rgb(&cam, &pose, &RenderSettings { noise_seed: 43, ..s });
    assert_ne!(a, c, "a new noise seed gives new noise");
    let clean = r.render_rgb(&cam, &pose, &RenderSettings { noise_sigma: 0.0, ..s });
    // the noise has about the asked σ
    let n = a.data().len() as f64;
    let var: f64 =
        a.data().iter().zip(clean.data()).map(|(x, y)| (*x as f64 - *y as f64).powi(2)).sum::<f64>() / n;
    assert!((var.sqrt() - 3.0).abs() < 0.3, "noise σ {}", var.sqrt());
    // textures give contrast: the clean image is not flat
    let g = clean.to_gray().into_vec();
    let mean = g.iter().map(|v| *v as f64).sum::<f64>() / g.len() as f64;
    let sd = (g.iter().map(|v| (*v as f64 - mean).powi(2)).sum::<f64>() / g.len() as f64).sqrt();
    assert!(sd > 10.0, "grey level spread {sd}");
}

#[test]
fn depth_is_optical_axis_z() {
    // a wall 2 m in front: every pixel sees Z = 2 whatever its ray angle
    let text = r#"
[[materials]]
name = "m"
kind = "noise"
color = [0.5, 0.5, 0.5]
[[objects]]
name = "wall"
shape = "box"
size = [0.1, 20.0, 20.0]
position = [2.05, 0.0, 0.0]
material = "m"
"#;
    let scene = Scene::from_toml_str(text, "wall.toml").unwrap();
    let cam = CameraModel::new(pinhole(32, 24, 100.0, Distortion::NONE).unwrap());
    let pose = look_at(Vec3::ZERO, Vec3::X, Vec3::Z);
    let d = Renderer::new(&scene).render_depth(&cam, &pose, false);
    for v in d.data() {
        assert!((v - 2.0).abs() < 1e-5, "depth {v}");
    }
}
