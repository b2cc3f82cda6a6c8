//! The MiRo model carries the published numbers and the differential-drive model integrates exactly.

use glam::DVec3;
use robots::assets::{self, miro_names as n};
use robots::drive::{DiffDrive, Pose2, integrate, wrap_angle};
use robots::{Geometry, JointKind};

#[test]
fn miro_published_numbers() {
    let r = assets::miro().unwrap();
    assert_eq!(r.name, "miro");
    assert_eq!(r.links[r.root].name, n::BASE);
    assert_eq!(r.dof_names(), vec![n::WHEEL_LEFT, n::WHEEL_RIGHT, n::LIFT, n::YAW, n::PITCH]);
    let deg = |d: f64| d.to_radians();
    for (j, lo, hi) in [(n::LIFT, 8.0, 60.0), (n::YAW, -55.0, 55.0), (n::PITCH, -22.0, 8.0)] {
        let joint = r.joint(j).unwrap();
        assert_eq!(joint.kind, JointKind::Revolute);
        assert!((joint.limits.lower - deg(lo)).abs() < 1e-15 && (joint.limits.upper - deg(hi)).abs() < 1e-15);
    }
    // Wheels: radius 0.045, track 0.164, axle at wheel radius above the floor.
    let q = r.zero_config();
    let wl = r.link_pose(&q, "wheel_left").unwrap().translation;
    let wr = r.link_pose(&q, "wheel_right").unwrap().translation;
    assert!((wl - DVec3::new(0.0, 0.082, 0.045)).length() < 1e-15);
    assert!(((wl - wr).length() - 0.164).abs() < 1e-15);
    match r.link("wheel_left").unwrap().collisions[0].geometry {
        Geometry::Cylinder { radius, .. } => assert_eq!(radius, DiffDrive::MIRO.wheel_radius),
        ref g => panic!("wheel is {g:?}"),
    }
    assert_eq!(DiffDrive::MIRO.track, 0.164);
    // Caster touches the floor.
    let caster = r.link("caster").unwrap();
    let cz = r.link_pose(&q, "caster").unwrap().translation.z;
    match caster.collisions[0].geometry {
        Geometry::Sphere { radius } => assert!((cz - radius).abs() < 1e-15),
        ref g => panic!("caster is {g:?}"),
    }
    // Body pitch -5 deg about +y.
    let body = r.link_pose(&q, n::BODY).unwrap();
    let pitch = (-body.matrix3.x_axis.z).asin();
    assert!((pitch - deg(-5.0)).abs() < 1e-12, "body pitch {pitch}");
    assert!(body.matrix3.x_axis.z > 0.0, "front raised");
}

#[test]
fn miro_cameras_in_head_frame_for_random_neck_poses() {
    let r = assets::miro().unwrap();
    let lims = r.dof_limits();
    let mut state = 12345u64;
    let mut rnd = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..50 {
        let q: Vec<f64> =
            lims.iter()
                .map(|l| {
                    if l.lower.is_finite() {
                        l.lower + (l.upper - l.lower) * rnd()
                    } else {
                        6.0 * rnd() - 3.0
                    }
                })
                .collect();
        let poses = r.forward_kinematics(&q).unwrap();
        let head = poses[r.link_index(n::HEAD).unwrap()];
        for (cam, opt, sign) in
            [(n::CAMERA_LEFT, n::CAMERA_LEFT_OPTICAL, 1.0), (n::CAMERA_RIGHT, n::CAMERA_RIGHT_OPTICAL, -1.0)]
        {
            let c = poses[r.link_index(cam).unwrap()];
            let rel = head.inverse() * c;
            assert!((rel.translation - DVec3::new(0.0377, sign * 0.0431, 0.0568)).length() < 1e-12);
            let fwd = rel.matrix3.x_axis;
            assert!((fwd.y.atan2(fwd.x) - sign * 27f64.to_radians()).abs() < 1e-12, "turned 27 deg outward");
            assert!(fwd.z.abs() < 1e-12 && (rel.matrix3.z_axis - DVec3::Z).length() < 1e-12);
            // Optical frame: z = link x, x = -link y, y = -link z.
            let o = poses[r.link_index(opt).unwrap()];
            assert!((o.matrix3.z_axis - c.matrix3.x_axis).length() < 1e-12);
            assert!((o.matrix3.x_axis + c.matrix3.y_axis).length() < 1e-12);
            assert!((o.matrix3.y_axis + c.matrix3.z_axis).length() < 1e-12);
            assert!((o.translation - c.translation).length() < 1e-15);
        }
        // Baseline between the eyes is 2 × 0.0431 m whatever the neck does.
        let l = poses[r.link_index(n::CAMERA_LEFT).unwrap()].translation;
        let rr = poses[r.link_index(n::CAMERA_RIGHT).unwrap()].translation;
        assert!(((l - rr).length() - 0.0862).abs() < 1e-12);
    }
}

#[test]
fn miro_head_is_level_relative_to_body_at_mid_lift() {
    let r = assets::miro().unwrap();
    let q = r.config_from_named(&[(n::LIFT, 34f64.to_radians())]).unwrap();
    let body = r.link_pose(&q, n::BODY).unwrap();
    let head = r.link_pose(&q, n::HEAD).unwrap();
    let rel = body.inverse() * head;
    assert!((rel.matrix3.x_axis - DVec3::X).length() < 1e-12);
    // Positive PITCH looks down, positive YAW turns left.
    let q = r.config_from_named(&[(n::LIFT, 34f64.to_radians()), (n::PITCH, 0.1), (n::YAW, 0.2)]).unwrap();
    let rel = r.link_pose(&q, n::BODY).unwrap().inverse() * r.link_pose(&q, n::HEAD).unwrap();
    assert!(rel.matrix3.x_axis.z < 0.0 && rel.matrix3.x_axis.y > 0.0);
}

#[test]
fn diff_drive_exact_arc() {
    // Straight line.
    let p = integrate(Pose2::new(1.0, 2.0, 0.5), 0.1, 0.0, 0.5);
    assert!(
        (p.x - (1.0 + 0.05 * 0.5f64.cos())).abs() < 1e-15
            && (p.y - (2.0 + 0.05 * 0.5f64.sin())).abs() < 1e-15
    );
    // Turn in place.
    let p = integrate(Pose2::new(1.0, 2.0, 0.5), 0.0, 0.79, 0.5);
    assert_eq!((p.x, p.y), (1.0, 2.0));
    assert!((p.yaw - (0.5 + 0.395)).abs() < 1e-15);
    // An arc equals the closed form on the circle of radius v/ω, and many small steps compose to one.
    let (v, w, dt) = (0.3, 0.7, 2.0);
    let start = Pose2::new(-0.4, 0.3, 2.9);
    let one = integrate(start, v, w, dt);
    let rad = v / w;
    let cx = start.x - rad * start.yaw.sin();
    let cy = start.y + rad * start.yaw.cos();
    let th = start.yaw + w * dt;
    assert!((one.x - (cx + rad * th.sin())).abs() < 1e-14);
    assert!((one.y - (cy - rad * th.cos())).abs() < 1e-14);
    assert!((one.yaw - wrap_angle(th)).abs() < 1e-14);
    let mut many = start;
    for _ in 0..1000 {
        many = integrate(many, v, w, dt / 1000.0);
    }
    assert!((many.x - one.x).abs() < 1e-12 && (many.y - one.y).abs() < 1e-12);
    // Tiny ω is continuous with ω = 0.
    let a = integrate(start, v, 1e-9, dt);
    let b = integrate(start, v, 0.0, dt);
    assert!((a.x - b.x).abs() < 1e-9 && (a.y - b.y).abs() < 1e-9);
    // Wheel speeds round-trip.
    let d = DiffDrive::MIRO;
    let (l, r) = d.wheel_speeds(0.1, 0.79);
    let (v2, w2) = d.body_speeds(l, r);
    assert!((v2 - 0.1).abs() < 1e-15 && (w2 - 0.79).abs() < 1e-14);
    assert!(((r - l) * d.wheel_radius - 0.79 * 0.164).abs() < 1e-14);
}

#[test]
fn drive_geometry_from_urdf_and_fk_json() {
    let r = assets::miro().unwrap();
    let d = DiffDrive::from_robot(&r, n::WHEEL_LEFT, n::WHEEL_RIGHT).unwrap();
    assert!(
        (d.track - DiffDrive::MIRO.track).abs() < 1e-15 && d.wheel_radius == DiffDrive::MIRO.wheel_radius
    );
    let rb = assets::robobo().unwrap();
    let d = DiffDrive::from_robot(&rb, "wheel_left_joint", "wheel_right_joint").unwrap();
    assert_eq!(d, robots::assets::robobo_names::DRIVE);
    assert!(DiffDrive::from_robot(&r, n::WHEEL_LEFT, "nope").is_err());
    // The fk example's JSON: every link, xyz and a unit quaternion.
    let q = r.config_from_named(&[(n::LIFT, 0.6)]).unwrap();
    let v = r.fk_json(&q).unwrap();
    let links = v["links"].as_object().unwrap();
    assert_eq!(links.len(), r.links.len());
    let cam = &links[n::CAMERA_LEFT];
    let p = r.link_pose(&q, n::CAMERA_LEFT).unwrap();
    let xyz: Vec<f64> = cam["xyz"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(xyz, p.translation.to_array().to_vec());
    let qx: Vec<f64> = cam["quat_xyzw"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let quat = glam::DQuat::from_xyzw(qx[0], qx[1], qx[2], qx[3]);
    assert!((quat.length() - 1.0).abs() < 1e-12);
    assert!((glam::DMat3::from_quat(quat).x_axis - p.matrix3.x_axis).length() < 1e-12);
}
