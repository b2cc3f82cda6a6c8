//! TAL BRABO from DH table A1: committed URDF, home pose (eq. A3), DH-vs-URDF FK, Jacobian against
//! finite differences, and inverse kinematics (reach rate, limits, failure leaves q unchanged).

use glam::{DAffine3, DVec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::dh::{DhChain, DhJointKind, DhRow, tal_brabo, tal_brabo_eq_a3_rotation};
use robots::{IkOptions, IkTarget, JointLimits, Robot, RobotError, rotation_error};

fn random_config(r: &Robot, rng: &mut ChaCha8Rng) -> Vec<f64> {
    r.dof_limits()
        .iter()
        .map(|l| {
            if l.lower.is_finite() && l.upper > l.lower {
                rng.random_range(l.lower..=l.upper)
            } else {
                rng.random_range(-3.0..3.0)
            }
        })
        .collect()
}

fn brabo() -> Robot {
    robots::assets::tal_brabo().unwrap()
}

#[test]
fn committed_tal_brabo_urdf_is_generated_from_the_dh_table() {
    let generated = tal_brabo().to_urdf().unwrap();
    // the committed file in this source tree (the library itself embeds it: `robots::assets`)
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/tal_brabo.urdf");
    if std::env::var_os("ROBOTS_BLESS").is_some() {
        let tmp = path.with_extension("urdf.tmp");
        std::fs::write(&tmp, &generated).unwrap();
        std::fs::rename(&tmp, &path).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap();
    assert_eq!(committed, generated, "regenerate with ROBOTS_BLESS=1 cargo test -p robots --test arm");
    assert_eq!(robots::assets::TAL_BRABO_URDF, generated);
}

#[test]
fn tal_brabo_home_pose_matches_eq_a3() {
    let r = brabo();
    assert_eq!(r.num_dofs(), 5);
    let q = r.zero_config();
    let p = r.link_pose(&q, "link_5").unwrap();
    assert!((p.translation - DVec3::new(0.420, 0.0, 0.840)).length() < 1e-12, "{:?}", p.translation);
    // Farthest link: no other link is farther from the base.
    let poses = r.forward_kinematics(&q).unwrap();
    let far = poses.iter().map(|p| p.translation.length()).fold(0.0, f64::max);
    assert!((far - p.translation.length()).abs() < 1e-15);
    // The DH table alone (base at the origin) gives 0.463 + 0.376 = 0.839 m.
    let mut chain = tal_brabo();
    chain.base = DAffine3::IDENTITY;
    let f = chain.frames(&[0.0; 5]).unwrap();
    assert!((f[5].translation - DVec3::new(0.420, 0.0, 0.839)).length() < 1e-12);
    // Eq. A3's rotation has 1° about the last joint's axis (its 4-digit entries are sin/cos 1°).
    let q1 = [0.0, 0.0, 0.0, 0.0, 1f64.to_radians()];
    let p1 = r.link_pose(&q1, "link_5").unwrap();
    let m = p1.matrix3;
    let a3 = tal_brabo_eq_a3_rotation();
    for (c, ca) in [(m.x_axis, a3.x_axis), (m.y_axis, a3.y_axis), (m.z_axis, a3.z_axis)] {
        assert!((c - ca).abs().max_element() < 1e-4, "{c:?} vs {ca:?}");
    }
}

fn check_dh_against_urdf(chain: &DhChain, rng: &mut ChaCha8Rng, n: usize) {
    let urdf = chain.to_urdf().unwrap();
    let r = Robot::from_urdf_str(&urdf, &chain.name).unwrap();
    assert_eq!(r.num_dofs(), chain.rows.len());
    let names: Vec<String> = (0..=chain.rows.len()).map(|i| format!("link_{i}")).collect();
    let ids: Vec<usize> = names.iter().map(|n| r.link_index(n).unwrap()).collect();
    for _ in 0..n {
        let q = random_config(&r, rng);
        let dh = chain.frames(&q).unwrap();
        let fk = r.forward_kinematics(&q).unwrap();
        for (i, &id) in ids.iter().enumerate() {
            let (a, b) = (dh[i], fk[id]);
            assert!((a.translation - b.translation).length() < 1e-12, "frame {i}");
            assert!(rotation_error(a.matrix3, b.matrix3).length() < 1e-12, "frame {i}");
        }
    }
}

#[test]
fn dh_chain_fk_equals_generated_urdf_fk() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    check_dh_against_urdf(&tal_brabo(), &mut rng, 200);
    // A random table with prismatic rows, offsets and a rotated base.
    for _ in 0..5 {
        let rows = (0..6)
            .map(|_| DhRow {
                a: rng.random_range(-0.5..0.5),
                alpha: rng.random_range(-3.1..3.1),
                d: rng.random_range(-0.5..0.5),
                theta_offset: rng.random_range(-3.1..3.1),
                kind: if rng.random_bool(0.3) { DhJointKind::Prismatic } else { DhJointKind::Revolute },
                limits: JointLimits { lower: -1.5, upper: 1.5, velocity: 1.0, effort: 1.0 },
            })
            .collect();
        let base = DAffine3::from_rotation_translation(
            glam::DQuat::from_euler(glam::EulerRot::ZYX, 0.3, -0.7, 1.1),
            DVec3::new(0.1, -0.2, 0.3),
        );
        check_dh_against_urdf(&DhChain { name: "random".into(), base, rows }, &mut rng, 40);
    }
}

fn check_jacobian(r: &Robot, link: &str, rng: &mut ChaCha8Rng, n: usize) {
    let h = 1e-6;
    let id = r.link_index(link).unwrap();
    let point = DVec3::new(0.05, -0.02, 0.03);
    for _ in 0..n {
        let q = random_config(r, rng);
        let jac = r.jacobian_by_index(&q, id, point).unwrap();
        for c in 0..r.num_dofs() {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[c] += h;
            qm[c] -= h;
            let pp = r.link_pose_by_index(&qp, id).unwrap();
            let pm = r.link_pose_by_index(&qm, id).unwrap();
            let v = (pp.transform_point3(point) - pm.transform_point3(point)) / (2.0 * h);
            let w = rotation_error(pp.matrix3, pm.matrix3) / (2.0 * h);
            for k in 0..3 {
                assert!(
                    (jac.get(k, c) - v[k]).abs() < 1e-7,
                    "{link} col {c} lin {k}: {} vs {}",
                    jac.get(k, c),
                    v[k]
                );
                assert!((jac.get(k + 3, c) - w[k]).abs() < 1e-7, "{link} col {c} ang {k}");
            }
        }
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    check_jacobian(&brabo(), "link_5", &mut rng, 30);
    let miro = robots::assets::miro().unwrap();
    check_jacobian(&miro, "camera_left", &mut rng, 20);
    check_jacobian(&miro, "wheel_right", &mut rng, 5);
    // Mimic and prismatic joints.
    let text = r#"<robot name="m"><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
      <joint name="p" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="1 1 0"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="r1" type="revolute"><origin xyz="0 0.2 0.1" rpy="0.3 0 0"/><parent link="b"/><child link="c"/>
        <axis xyz="0 1 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
      <joint name="r2" type="revolute"><origin xyz="0.3 0 0"/><parent link="c"/><child link="d"/><axis xyz="0 0 1"/>
        <limit lower="-4" upper="4" effort="1" velocity="1"/><mimic joint="r1" multiplier="-1.5" offset="0.2"/></joint>
      </robot>"#;
    let m = Robot::from_urdf_str(text, "mimic").unwrap();
    check_jacobian(&m, "d", &mut rng, 20);
}

#[test]
fn ik_reaches_random_reachable_targets_within_limits() {
    let r = brabo();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let opts = IkOptions { seed: 5, ..IkOptions::default() };
    let n = 500;
    for full_pose in [false, true] {
        let mut ok = 0;
        let mut attempts = 0;
        let mut iterations = 0;
        for _ in 0..n {
            let goal_q = random_config(&r, &mut rng);
            let goal = r.link_pose(&goal_q, "link_5").unwrap();
            let target = if full_pose { IkTarget::Pose(goal) } else { IkTarget::Position(goal.translation) };
            let mut q = r.zero_config();
            if let Ok(sol) = r.inverse_kinematics("link_5", &target, &mut q, &opts) {
                assert!(r.within_limits(&q), "IK left the joint limits: {q:?}");
                let p = r.link_pose(&q, "link_5").unwrap();
                let pos_err = (p.translation - goal.translation).length();
                assert!(pos_err <= 1e-4 && (pos_err - sol.position_error).abs() < 1e-12);
                if full_pose {
                    assert!(rotation_error(goal.matrix3, p.matrix3).length() <= 1e-4);
                }
                ok += 1;
                attempts += sol.attempts;
                iterations += sol.iterations;
            } else {
                assert_eq!(q, r.zero_config(), "failure must leave q unchanged");
            }
        }
        println!(
            "ik full_pose={full_pose}: reached {ok}/{n}, mean attempts {:.2}, mean iterations {:.1}",
            attempts as f64 / ok.max(1) as f64,
            iterations as f64 / ok.max(1) as f64
        );
        assert!(ok * 100 >= 99 * n, "full_pose={full_pose}: reached {ok}/{n}");
    }
}

#[test]
fn ik_failure_is_typed_and_leaves_q_unchanged() {
    let r = brabo();
    let mut q = vec![0.1, 0.2, -0.3, 0.4, 0.5];
    let before = q.clone();
    let opts = IkOptions { restarts: 3, ..IkOptions::default() };
    let e = r
        .inverse_kinematics("link_5", &IkTarget::Position(DVec3::new(3.0, 0.0, 0.5)), &mut q, &opts)
        .unwrap_err();
    assert!(matches!(e, RobotError::IkNoConvergence { .. }), "{e}");
    assert_eq!(q, before);
    assert!(e.to_string().contains("link_5"));
    let e = r.inverse_kinematics("base_link", &IkTarget::Position(DVec3::ZERO), &mut q, &opts).unwrap_err();
    assert!(matches!(e, RobotError::NoDof { .. }));
    let e = r.inverse_kinematics("nope", &IkTarget::Position(DVec3::ZERO), &mut q, &opts).unwrap_err();
    assert!(matches!(e, RobotError::UnknownLink { .. }));
}

#[test]
fn ik_on_a_redundant_arm_written_by_others() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let r = Robot::from_urdf_file(dir.join("tests/fixtures/pybullet_data/kuka_iiwa_model.urdf")).unwrap();
    assert_eq!(r.num_dofs(), 7);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let opts = IkOptions { seed: 1, ..IkOptions::default() };
    let n = 100;
    let mut ok = 0;
    for _ in 0..n {
        let goal = r.link_pose(&random_config(&r, &mut rng), "lbr_iiwa_link_7").unwrap();
        let mut q = r.zero_config();
        if r.inverse_kinematics("lbr_iiwa_link_7", &IkTarget::Pose(goal), &mut q, &opts).is_ok() {
            assert!(r.within_limits(&q));
            let p = r.link_pose(&q, "lbr_iiwa_link_7").unwrap();
            assert!((p.translation - goal.translation).length() <= 1e-4);
            ok += 1;
        }
    }
    println!("ik kuka full pose: reached {ok}/{n}");
    assert!(ok * 100 >= 99 * n, "reached {ok}/{n}");
}
