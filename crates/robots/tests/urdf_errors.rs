//! Malformed URDFs each give a typed error naming the element at fault; well-formed ones load.

use robots::{Geometry, JointKind, Robot, RobotError};

fn urdf(body: &str) -> String {
    format!("<?xml version=\"1.0\"?>\n<robot name=\"t\">\n{body}\n</robot>\n")
}

const TWO_LINKS: &str = r#"<link name="a"/><link name="b"/>"#;

fn err(body: &str) -> RobotError {
    match Robot::from_urdf_str(&urdf(body), "test.urdf") {
        Ok(_) => panic!("expected an error for {body}"),
        Err(e) => e,
    }
}

#[test]
fn missing_parent_link_is_named() {
    let e =
        err(r#"<link name="b"/><joint name="j" type="fixed"><parent link="nope"/><child link="b"/></joint>"#);
    assert!(
        matches!(&e, RobotError::MissingLink { joint, role: "parent", link, .. } if joint == "j" && link == "nope")
    );
    let msg = e.to_string();
    assert!(msg.contains("test.urdf") && msg.contains("\"nope\"") && msg.contains("parent"), "{msg}");
}

#[test]
fn missing_child_link_is_named() {
    let e = err(
        r#"<link name="a"/><joint name="j" type="fixed"><parent link="a"/><child link="ghost"/></joint>"#,
    );
    assert!(matches!(&e, RobotError::MissingLink { role: "child", link, .. } if link == "ghost"), "{e}");
}

#[test]
fn two_roots_are_listed() {
    let e = err(&format!(
        "{TWO_LINKS}<link name=\"c\"/><joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>"
    ));
    match &e {
        RobotError::MultipleRoots { roots, .. } => assert_eq!(roots, &["a".to_string(), "c".to_string()]),
        other => panic!("wrong error {other}"),
    }
    assert!(e.to_string().contains("2 root links"), "{e}");
}

#[test]
fn a_cycle_is_reported_with_its_links() {
    let e = err(r#"<link name="r"/><link name="a"/><link name="b"/>
        <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
        <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>"#);
    match &e {
        RobotError::Cycle { links, .. } => {
            assert_eq!(links.len(), 3, "{links:?}");
            assert_eq!(links.first(), links.last());
            assert!(links.contains(&"a".to_string()) && links.contains(&"b".to_string()));
        }
        other => panic!("wrong error {other}"),
    }
    // A cycle with no root at all.
    let e = err(r#"<link name="a"/><link name="b"/>
        <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
        <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>"#);
    assert!(matches!(e, RobotError::Cycle { .. }), "{e}");
}

#[test]
fn two_parents_are_refused() {
    let e = err(r#"<link name="a"/><link name="b"/><link name="c"/>
        <joint name="j1" type="fixed"><parent link="a"/><child link="c"/></joint>
        <joint name="j2" type="fixed"><parent link="b"/><child link="c"/></joint>"#);
    assert!(
        matches!(&e, RobotError::TwoParents { link, first, second, .. } if link == "c" && first == "j1" && second == "j2"),
        "{e}"
    );
}

#[test]
fn bad_numbers_name_element_attribute_and_owner() {
    let e = err(&format!(
        "{TWO_LINKS}<joint name=\"elbow\" type=\"revolute\"><origin xyz=\"0 0.1 abc\"/><parent link=\"a\"/><child link=\"b\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>"
    ));
    match &e {
        RobotError::BadNumber(b) => {
            let robots::error::BadNumber { element, owner, attribute, value, .. } = b.as_ref();
            {
                assert_eq!(element, "origin");
                assert_eq!(owner, "joint \"elbow\"");
                assert_eq!(attribute, "xyz");
                assert_eq!(value, "0 0.1 abc");
            }
        }
        other => panic!("wrong error {other}"),
    }
    let e = err(&format!(
        "{TWO_LINKS}<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><limit lower=\"x\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>"
    ));
    assert!(matches!(&e, RobotError::BadNumber(b) if b.element == "limit" && b.attribute == "lower"), "{e}");
    let e = err(r#"<link name="a"><visual><geometry><box size="1 2"/></geometry></visual></link>"#);
    assert!(matches!(&e, RobotError::BadNumber(b) if b.element == "box" && b.owner == "link \"a\""), "{e}");
    let e =
        err(r#"<link name="a"><collision><geometry><sphere radius="nan"/></geometry></collision></link>"#);
    assert!(matches!(&e, RobotError::BadNumber(b) if b.element == "sphere"), "{e}");
}

#[test]
fn unknown_joint_type_is_named() {
    let e = err(&format!(
        "{TWO_LINKS}<joint name=\"hinge1\" type=\"hinge\"><parent link=\"a\"/><child link=\"b\"/></joint>"
    ));
    assert!(
        matches!(&e, RobotError::UnknownJointType { joint, kind, .. } if joint == "hinge1" && kind == "hinge"),
        "{e}"
    );
}

#[test]
fn floating_and_planar_are_unsupported() {
    for kind in ["floating", "planar"] {
        let e = err(&format!(
            "{TWO_LINKS}<joint name=\"free\" type=\"{kind}\"><parent link=\"a\"/><child link=\"b\"/></joint>"
        ));
        assert!(
            matches!(&e, RobotError::UnsupportedJointType { joint, kind: k, .. } if joint == "free" && k == kind),
            "{e}"
        );
        assert!(e.to_string().contains("not supported"));
    }
}

#[test]
fn missing_file_names_the_path() {
    let e = Robot::from_urdf_file("/nonexistent/dir/robot.urdf").unwrap_err();
    assert!(matches!(e, RobotError::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/dir/robot.urdf"), "{e}");
}

#[test]
fn malformed_xml_and_empty_robot() {
    let e = Robot::from_urdf_str("<robot name=\"x\"><link name=\"a\"></robot>", "bad.urdf").unwrap_err();
    assert!(matches!(e, RobotError::Parse { .. }), "{e}");
    assert!(e.to_string().contains("bad.urdf"));
    let e = err("");
    assert!(matches!(e, RobotError::Empty { .. }), "{e}");
}

#[test]
fn zero_axis_bad_limits_and_duplicates() {
    let e = err(&format!(
        "{TWO_LINKS}<joint name=\"j\" type=\"continuous\"><axis xyz=\"0 0 0\"/><parent link=\"a\"/><child link=\"b\"/></joint>"
    ));
    assert!(matches!(e, RobotError::BadAxis { .. }), "{e}");
    let e = err(&format!(
        "{TWO_LINKS}<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><limit lower=\"1\" upper=\"-1\" effort=\"1\" velocity=\"1\"/></joint>"
    ));
    assert!(matches!(e, RobotError::BadLimits { .. }), "{e}");
    let e = err(r#"<link name="a"/><link name="a"/>"#);
    assert!(matches!(&e, RobotError::Duplicate { kind: "link", name, .. } if name == "a"), "{e}");
}

#[test]
fn mimic_is_honoured_and_bad_mimic_refused() {
    let text = urdf(
        r#"<link name="a"/><link name="b"/><link name="c"/>
        <joint name="lead" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
          <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
        <joint name="follow" type="revolute"><origin xyz="1 0 0"/><parent link="b"/><child link="c"/><axis xyz="0 0 1"/>
          <limit lower="-4" upper="4" effort="1" velocity="1"/><mimic joint="lead" multiplier="2" offset="0.1"/></joint>"#,
    );
    let r = Robot::from_urdf_str(&text, "mimic.urdf").unwrap();
    assert_eq!(r.num_dofs(), 1);
    assert_eq!(r.dof_names(), vec!["lead"]);
    let q = [0.3];
    let c = r.link_pose(&q, "c").unwrap();
    let b = r.link_pose(&q, "b").unwrap();
    let yaw_c = c.matrix3.x_axis.y.atan2(c.matrix3.x_axis.x);
    assert!((yaw_c - (0.3 + 2.0 * 0.3 + 0.1)).abs() < 1e-12);
    assert!((b.translation - glam::DVec3::ZERO).length() < 1e-15);
    assert!((c.translation - glam::DVec3::new(0.3f64.cos(), 0.3f64.sin(), 0.0)).length() < 1e-12);
    // The mimic joint is not an independent degree of freedom.
    assert!(matches!(r.dof_index("follow"), Err(RobotError::UnknownJoint { .. })));
    let bad = urdf(
        r#"<link name="a"/><link name="b"/>
        <joint name="follow" type="revolute"><parent link="a"/><child link="b"/>
          <limit lower="-4" upper="4" effort="1" velocity="1"/><mimic joint="nobody"/></joint>"#,
    );
    let e = Robot::from_urdf_str(&bad, "m.urdf").unwrap_err();
    assert!(matches!(&e, RobotError::BadMimic { target, .. } if target == "nobody"), "{e}");
}

#[test]
fn geometry_descriptions_and_meshes() {
    let text = urdf(
        r#"<material name="red"><color rgba="1 0 0 1"/></material>
        <link name="a">
          <visual><origin xyz="0 0 1"/><geometry><box size="1 2 3"/></geometry><material name="red"/></visual>
          <visual><geometry><mesh filename="package://x/y.stl" scale="2 2 2"/></geometry></visual>
          <collision name="c1"><geometry><capsule radius="0.1" length="0.5"/></geometry></collision>
          <collision><geometry><cylinder radius="0.2" length="0.3"/></geometry></collision>
          <collision><geometry><sphere radius="0.4"/></geometry></collision>
        </link>"#,
    );
    let r = Robot::from_urdf_str(&text, "g.urdf").unwrap();
    let l = &r.links[0];
    assert_eq!(l.visuals[0].geometry, Geometry::Box { size: [1.0, 2.0, 3.0] });
    assert_eq!(l.visuals[0].rgba, Some([1.0, 0.0, 0.0, 1.0]));
    assert_eq!(l.visuals[0].origin.translation, glam::DVec3::new(0.0, 0.0, 1.0));
    assert_eq!(
        l.visuals[1].geometry,
        Geometry::Mesh { filename: "package://x/y.stl".into(), scale: [2.0; 3] }
    );
    let e = l.visuals[1].require_primitive("a", "visual").unwrap_err();
    assert!(matches!(e, RobotError::MeshUnsupported { .. }));
    assert!(e.to_string().contains("y.stl"));
    assert_eq!(l.collisions[0].name.as_deref(), Some("c1"));
    assert_eq!(l.collisions[0].geometry, Geometry::Capsule { radius: 0.1, length: 0.5 });
    assert_eq!(l.collisions[1].geometry, Geometry::Cylinder { radius: 0.2, length: 0.3 });
    assert_eq!(l.collisions[2].geometry, Geometry::Sphere { radius: 0.4 });
}

#[test]
fn joint_kinds_and_limits_are_read() {
    let text = urdf(
        r#"<link name="a"/><link name="b"/><link name="c"/><link name="d"/>
        <joint name="p" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="0 0 2"/>
          <limit lower="-0.5" upper="0.5" effort="10" velocity="0.3"/></joint>
        <joint name="c" type="continuous"><parent link="b"/><child link="c"/></joint>
        <joint name="f" type="fixed"><parent link="c"/><child link="d"/></joint>"#,
    );
    let r = Robot::from_urdf_str(&text, "k.urdf").unwrap();
    assert_eq!(r.num_dofs(), 2);
    let p = r.joint("p").unwrap();
    assert_eq!(p.kind, JointKind::Prismatic);
    assert_eq!((p.limits.lower, p.limits.upper, p.limits.velocity, p.limits.effort), (-0.5, 0.5, 0.3, 10.0));
    assert_eq!(p.axis, glam::DVec3::Z);
    let c = r.joint("c").unwrap();
    assert_eq!(c.kind, JointKind::Continuous);
    assert!(c.limits.lower.is_infinite() && c.limits.upper.is_infinite());
    assert_eq!(c.axis, glam::DVec3::X, "URDF default axis is x");
    let d = r.link_pose(&[0.25, 0.0], "d").unwrap();
    assert!((d.translation.z - 0.25).abs() < 1e-15);
    assert!(matches!(
        r.forward_kinematics(&[0.0]),
        Err(RobotError::ConfigLength { expected: 2, got: 1, .. })
    ));
    assert!(matches!(r.link_pose(&[0.0, 0.0], "zz"), Err(RobotError::UnknownLink { .. })));
}

#[test]
fn truncated_and_garbled_files_never_panic() {
    let text = robots::assets::MIRO_URDF;
    let mut errors = 0;
    for cut in (0..text.len()).step_by(7).filter(|&c| text.is_char_boundary(c)) {
        if Robot::from_urdf_str(&text[..cut], "cut.urdf").is_err() {
            errors += 1;
        }
    }
    assert!(errors > 0);
    for junk in
        ["<", "<robot", "<robot name='x'><link name=\"a", "<<<>>>", "<robot><joint type=", "\u{feff}<robot/>"]
    {
        let _ = Robot::from_urdf_str(junk, "junk.urdf");
    }
}
