//! Forward kinematics against pybullet 3.2.7 on URDFs written by others (pybullet_data: KUKA iiwa,
//! R2D2, Franka Panda with a mimic finger, Unitree A1) and on our own assets.
//! Reference values: `tests/fixtures/pybullet_fk.json`, produced by `tools/pybullet_fk.py`.

use std::collections::BTreeMap;

use glam::{DQuat, DVec3};
use robots::Robot;
use serde::Deserialize;

#[derive(Deserialize)]
struct Frame {
    xyz: [f64; 3],
    quat_xyzw: [f64; 4],
}

#[derive(Deserialize)]
struct Config {
    joints: BTreeMap<String, f64>,
    links: BTreeMap<String, Frame>,
}

#[derive(Deserialize)]
struct Case {
    urdf: String,
    configs: Vec<Config>,
}

#[derive(Deserialize)]
struct Fixture {
    generator: String,
    robots: Vec<Case>,
}

/// Tolerances of the issue (1e-6 m, 1e-6 rad). pybullet stores transforms in single precision
/// (btScalar = float in the pip wheel), so residuals of ~1e-7 m and up to ~6e-7 rad are expected;
/// the test prints the worst residual per robot.
const POS_TOL: f64 = 1e-6;
const ROT_TOL: f64 = 1e-6;

#[test]
fn fk_matches_pybullet() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(dir.join("tests/fixtures/pybullet_fk.json")).unwrap();
    let fx: Fixture = serde_json::from_str(&text).unwrap();
    assert_eq!(fx.generator, "crates/robots/tools/pybullet_fk.py");
    assert!(fx.robots.len() >= 6, "expected at least 4 pybullet_data URDFs and our assets");
    let mut worst = (0.0f64, 0.0f64);
    let mut checked = 0;
    for case in &fx.robots {
        let mut case_worst = (0.0f64, 0.0f64);
        let robot = Robot::from_urdf_file(dir.join(&case.urdf)).unwrap();
        assert!(!case.configs.is_empty());
        for cfg in &case.configs {
            let mut q = robot.zero_config();
            for (name, &v) in &cfg.joints {
                let j = robot.joint_index(name).unwrap();
                match robot.joints[j].dof {
                    Some(d) => q[d] = v,
                    None => assert!(robot.joints[j].mimic.is_some(), "{name} is neither a dof nor a mimic"),
                }
            }
            // Mimic joints: our relation must reproduce the value the generator set.
            for (name, &v) in &cfg.joints {
                let j = robot.joint_index(name).unwrap();
                assert!((robot.joint_position(&q, j).unwrap() - v).abs() < 1e-12, "{}: {name}", case.urdf);
            }
            let poses = robot.forward_kinematics(&q).unwrap();
            assert_eq!(cfg.links.len(), robot.links.len(), "{}: link count", case.urdf);
            for (name, f) in &cfg.links {
                let pose = poses[robot.link_index(name).unwrap()];
                let dp = (pose.translation - DVec3::from_array(f.xyz)).length();
                let qref = DQuat::from_array(f.quat_xyzw).normalize();
                let qours = DQuat::from_mat3(&pose.matrix3).normalize();
                let dr = qref.angle_between(qours);
                assert!(dp <= POS_TOL, "{} {name}: position off by {dp:e} m", case.urdf);
                assert!(dr <= ROT_TOL, "{} {name}: orientation off by {dr:e} rad", case.urdf);
                case_worst = (case_worst.0.max(dp), case_worst.1.max(dr));
                checked += 1;
            }
        }
        println!("{}: worst {:.2e} m, {:.2e} rad", case.urdf, case_worst.0, case_worst.1);
        worst = (worst.0.max(case_worst.0), worst.1.max(case_worst.1));
    }
    println!("pybullet fk: {checked} link frames, worst {:.2e} m, {:.2e} rad", worst.0, worst.1);
}
