//! Robobo frames and the quadrotor sidecar, primitives and thrust feasibility.

use glam::DVec3;
use robots::assets::{self, robobo_names as rn};
use robots::quadrotor::{
    Primitive, PrimitiveSet, QuadrotorParams, Turn, UavState, Vertical, quadrotor_params,
};

#[test]
fn robobo_frames() {
    let r = assets::robobo().unwrap();
    assert_eq!(r.dof_names(), vec!["wheel_left_joint", "wheel_right_joint", rn::PAN, rn::TILT]);
    let q = r.config_from_named(&[(rn::TILT, 90f64.to_radians())]).unwrap();
    let poses = r.forward_kinematics(&q).unwrap();
    let get = |n: &str| poses[r.link_index(n).unwrap()];
    // Five front IR frames, left to right, all pointing forward-ish and outward symmetrically.
    let yaws: Vec<f64> = rn::IR_FRONT
        .iter()
        .map(|n| {
            let x = get(n).matrix3.x_axis;
            x.y.atan2(x.x).to_degrees()
        })
        .collect();
    assert_eq!(yaws.len(), 5);
    for w in yaws.windows(2) {
        assert!(w[0] > w[1], "IR sensors ordered left to right: {yaws:?}");
    }
    assert!((yaws[0] + yaws[4]).abs() < 1e-9 && yaws[2].abs() < 1e-9);
    for n in rn::IR_FRONT {
        assert!(get(n).translation.x > 0.09, "{n} sits on the front face, outside the body box");
    }
    // Wheels match the drive geometry.
    let wl = get("wheel_left").translation;
    let wr = get("wheel_right").translation;
    assert!(((wl - wr).length() - rn::DRIVE.track).abs() < 1e-12);
    assert!((wl.z - rn::DRIVE.wheel_radius).abs() < 1e-12);
    // Tilt 90°: camera looks horizontally forward; tilt 70°: 20° down; pan turns it left.
    let cam = get(rn::CAMERA);
    assert!((cam.matrix3.x_axis - DVec3::X).length() < 1e-12);
    let q = r.config_from_named(&[(rn::TILT, 70f64.to_radians()), (rn::PAN, 0.5)]).unwrap();
    let cam = r.link_pose(&q, rn::CAMERA).unwrap();
    let f = cam.matrix3.x_axis;
    assert!(((-f.z).asin().to_degrees() - 20.0).abs() < 1e-9, "{f:?}");
    assert!((f.y.atan2(f.x) - 0.5).abs() < 1e-12);
    let opt = r.link_pose(&q, rn::CAMERA_OPTICAL).unwrap();
    assert!((opt.matrix3.z_axis - f).length() < 1e-12);
}

#[test]
fn quadrotor_sidecar_is_consistent() {
    let p = quadrotor_params().unwrap();
    let urdf = assets::quadrotor().unwrap();
    assert_eq!(p.urdf, "quadrotor.urdf");
    let q = urdf.zero_config();
    assert_eq!(urdf.num_dofs(), 0);
    let mass: f64 = urdf.links.iter().filter_map(|l| l.inertial).map(|i| i.mass).sum();
    assert!((mass - p.mass_kg).abs() < 1e-12);
    let base = urdf.link("base_link").unwrap().inertial.unwrap();
    assert_eq!([base.inertia[0], base.inertia[3], base.inertia[5]], p.inertia_kg_m2);
    for rotor in &p.rotors {
        let t = urdf.link_pose(&q, &rotor.link).unwrap().translation;
        assert!((DVec3::new(t.x, t.y, 0.0).length() - p.arm_length_m).abs() < 1e-12, "{}", rotor.link);
    }
    let twr = p.max_thrust() / p.weight();
    assert!((twr - 1.98233).abs() < 1e-4);
    assert!((4.0 * p.thrust_coefficient * p.hover_rotor_speed().powi(2) - p.weight()).abs() < 1e-9);
    // A sidecar whose stated thrust-to-weight disagrees is refused.
    let bad = robots::quadrotor::QUADROTOR_JSON
        .replace("\"thrust_to_weight\": 1.9823", "\"thrust_to_weight\": 3.0");
    let e = QuadrotorParams::from_json_str(&bad, "bad.json").unwrap_err();
    assert!(e.to_string().contains("thrust_to_weight"), "{e}");
    let e = QuadrotorParams::from_json_str("{", "broken.json").unwrap_err();
    assert!(e.to_string().contains("broken.json"));
}

#[test]
fn primitives_move_exactly_and_check_thrust() {
    let p = quadrotor_params().unwrap();
    let set = PrimitiveSet { speed: 1.0, turn_radius: 2.0, climb_rate: 0.5, duration: 0.5 };
    let checks = set.check_feasible(&p).unwrap();
    // Level straight flight needs m·g plus drag.
    let level = checks[1];
    assert_eq!(Primitive::all()[1], Primitive { turn: Turn::Straight, vertical: Vertical::Level });
    let expect = ((p.weight()).powi(2) + (p.linear_drag_n_per_m_s * 1.0f64).powi(2)).sqrt();
    assert!((level.thrust_n - expect).abs() < 1e-12);
    let s0 = UavState { position: DVec3::new(1.0, 2.0, 3.0), yaw: 0.3 };
    for (k, prim) in Primitive::all().into_iter().enumerate() {
        let s1 = set.apply(s0, prim);
        let dz = s1.position.z - s0.position.z;
        match prim.vertical {
            Vertical::Level => assert!(dz.abs() < 1e-15),
            Vertical::Climb => assert!((dz - 0.25).abs() < 1e-12),
            Vertical::Descend => assert!((dz + 0.25).abs() < 1e-12),
        }
        let dyaw = s1.yaw - s0.yaw;
        let expect_yaw = match prim.turn {
            Turn::Left => 0.25,
            Turn::Straight => 0.0,
            Turn::Right => -0.25,
        };
        assert!((dyaw - expect_yaw).abs() < 1e-12, "primitive {k}");
        // Horizontal distance travelled = chord of an arc of length v·t on radius R.
        let chord = (s1.position - s0.position).truncate().length();
        let expect_chord = if prim.turn == Turn::Straight { 0.5 } else { 2.0 * 2.0 * (0.125f64).sin() };
        assert!((chord - expect_chord).abs() < 1e-12);
        // Samples lie on the same helix.
        let samples = set.samples(s0, prim, 10);
        assert_eq!(samples.len(), 11);
        assert!((samples[10].position - s1.position).length() < 1e-12);
        // Turning needs more thrust than straight flight at the same vertical speed.
        if prim.turn != Turn::Straight {
            assert!(checks[k].thrust_n > checks[3 * (k / 3) + 1].thrust_n);
        }
    }
    // A too-tight, too-fast turn is infeasible and the error names the primitive.
    let hard = PrimitiveSet { speed: 6.0, turn_radius: 2.0, climb_rate: 0.5, duration: 0.5 };
    let c = hard.thrust_check(&p, Primitive { turn: Turn::Left, vertical: Vertical::Climb });
    assert!(!c.feasible && c.tilt_rad > p.max_tilt_rad);
    let e = hard.check_feasible(&p).unwrap_err();
    assert!(e.to_string().contains("Left"), "{e}");
    assert!(PrimitiveSet { speed: 0.0, ..set }.check_feasible(&p).is_err());
}
