//! Collision detection against hand-placed cases: touching, grazing, inside, and sweeps whose
//! first contact is known in closed form.

use glam::Vec3;
use parry3d::math::Pose;
use parry3d::shape::{Cuboid, SharedShape};
use sim_worlds::Pose2;
use sim_worlds::scene::Scene;
use sim_worlds::world::{Body, World};

/// One 1 × 1 × 1 m box centred at (2, 0, 0.5), one vertical cylinder (r = 0.25) at (0, 3).
fn world() -> World {
    let text = r#"
[[materials]]
name = "m"
kind = "flat"
color = [0.5, 0.5, 0.5]
[[objects]]
name = "box"
shape = "box"
size = [1.0, 1.0, 1.0]
position = [2.0, 0.0, 0.5]
material = "m"
[[objects]]
name = "post"
shape = "cylinder"
radius = 0.25
height = 1.0
position = [0.0, 3.0, 0.5]
material = "m"
"#;
    World::new(Scene::from_toml_str(text, "collision.toml").unwrap())
}

fn disc(r: f32) -> Body {
    Body::cylinder(r, 0.01, 0.3)
}

#[test]
fn touching_grazing_inside_against_a_box() {
    let w = world();
    let b = disc(0.1);
    // box face at x = 1.5; a disc of radius 0.1 touches with its centre at x = 1.4
    assert!(w.body_collides(&b, Pose2::new(1.4, 0.0, 0.0), 0.0), "touching");
    assert!(!w.body_collides(&b, Pose2::new(1.399, 0.0, 0.0), 0.0), "1 mm gap");
    assert!(w.body_collides(&b, Pose2::new(1.45, 0.2, 1.0), 0.0), "overlapping");
    assert!(w.body_collides(&b, Pose2::new(2.0, 0.0, 0.0), 0.0), "fully inside");
    // grazing the corner (1.5, 0.5): centre 0.1 + 1 mm away diagonally
    let d = (0.1f64 + 0.001) / 2f64.sqrt();
    assert!(!w.body_collides(&b, Pose2::new(1.5 - d, 0.5 + d, 0.0), 0.0), "grazing a corner");
    let d = 0.1f64 / 2f64.sqrt() - 0.001;
    assert!(w.body_collides(&b, Pose2::new(1.5 - d, 0.5 + d, 0.0), 0.0), "clipping a corner");
    // clearance is the gap
    let c = w.body_clearance(&b, Pose2::new(1.2, 0.0, 0.0), 0.0, 5.0);
    assert!((c - 0.2).abs() < 1e-5, "clearance {c}");
}

#[test]
fn touching_and_grazing_a_cylinder() {
    let w = world();
    let b = disc(0.1);
    assert!(w.body_collides(&b, Pose2::new(0.35, 3.0, 0.0), 0.0), "touching the post");
    assert!(!w.body_collides(&b, Pose2::new(0.351, 3.0, 0.0), 0.0), "1 mm from the post");
    assert!(w.body_collides(&b, Pose2::new(0.0, 3.0, 0.0), 0.0), "inside the post");
}

#[test]
fn a_straight_drive_stops_at_the_face() {
    let w = world();
    let b = disc(0.1);
    // drive from x = 0.4 to x = 1.9 along +x: contact when the centre reaches 1.4, fraction 2/3
    let (s, which) = w.sweep_body(&b, Pose2::new(0.4, 0.0, 0.0), Pose2::new(1.9, 0.0, 0.0), 0.0).unwrap();
    assert_eq!(which, 0);
    assert!((s - 2.0 / 3.0).abs() < 1e-4, "fraction {s}");
    // a thin wall cannot be jumped over in one long step
    let (s, _) = w.sweep_body(&b, Pose2::new(0.4, 0.0, 0.0), Pose2::new(4.0, 0.0, 0.0), 0.0).unwrap();
    assert!((s - 1.0 / 3.6).abs() < 1e-4, "fraction {s}");
}

#[test]
fn a_grazing_drive_is_free() {
    let w = world();
    let b = disc(0.1);
    // pass the box's side y = 0.5 at a 1 mm gap
    assert!(w.sweep_body(&b, Pose2::new(1.0, 0.601, 0.0), Pose2::new(3.0, 0.601, 0.0), 0.0).is_none());
    // and at 1 mm overlap it is not
    assert!(w.sweep_body(&b, Pose2::new(1.0, 0.599, 0.0), Pose2::new(3.0, 0.599, 0.0), 0.0).is_some());
}

#[test]
fn turning_in_place_hits_at_the_analytic_angle() {
    let w = world();
    // a 0.4 × 0.1 m plank centred on the turning axis, 5 mm from the face x = 1.5 at yaw 0
    let body = Body::new(
        SharedShape::new(Cuboid::new(Vec3::new(0.2, 0.05, 0.1))),
        Pose::translation(0.0, 0.0, 0.15),
    );
    let cx = 1.5 - 0.205;
    // x-extent 0.2 cos θ + 0.05 sin θ reaches 0.205 at θ = φ − acos(0.205 / R), R = √(0.2² + 0.05²), φ = atan(0.05/0.2)
    let r = (0.2f64.powi(2) + 0.05f64.powi(2)).sqrt();
    let theta = (0.05f64 / 0.2).atan() - (0.205 / r).acos();
    let hit = w.sweep_body(&body, Pose2::new(cx, 0.0, 0.0), Pose2::new(cx, 0.0, 0.5), 0.0).unwrap();
    let got = hit.0 as f64 * 0.5;
    // the sweep stops once the gap is at most the contact tolerance (0.1 mm): between these angles
    let tol = sim_worlds::world::CONTACT_TOLERANCE as f64;
    let theta_tol = (0.05f64 / 0.2).atan() - ((0.205 - tol) / r).acos();
    assert!(
        got >= theta_tol - 1e-4 && got <= theta + 1e-4,
        "contact at {got} rad, expected in [{theta_tol}, {theta}]"
    );
    // turning the other way also hits (symmetric), a small turn that stops short does not
    assert!(w.sweep_body(&body, Pose2::new(cx, 0.0, 0.0), Pose2::new(cx, 0.0, -0.5), 0.0).is_some());
    assert!(w.sweep_body(&body, Pose2::new(cx, 0.0, 0.0), Pose2::new(cx, 0.0, 0.9 * theta), 0.0).is_none());
}
