//! Named configurations refuse a joint beyond its limits, a non-finite value and the same joint
//! twice; a property test that arbitrary and mutated URDF text gives a clear error or a robot
//! whose forward kinematics is finite, never a panic.
//!
//! The property tests run `PROPTEST_CASES` cases (64 by default); a longer run:
//! `PROPTEST_CASES=10000 cargo test -p robots --test validate --release`.

use proptest::prelude::*;
use robots::{Robot, RobotError};

const ARM: &str = r#"<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/><link name="upper"/><link name="fore"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.5" upper="1.5" velocity="1" effort="1"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" velocity="1" effort="1"/>
  </joint>
</robot>
"#;

#[test]
fn named_configs_refuse_limits_nan_and_repeats() {
    let r = Robot::from_urdf_str(ARM, "arm.urdf").unwrap();
    let e = r.config_from_named(&[("shoulder", 2.0)]).unwrap_err();
    assert!(matches!(e, RobotError::JointOutOfLimits { .. }), "{e}");
    assert!(e.to_string().contains("\"shoulder\" = 2: expected a finite value in [-1.5, 1.5]"), "{e}");
    let e = r.config_from_named(&[("elbow", f64::NAN)]).unwrap_err();
    assert!(matches!(e, RobotError::JointOutOfLimits { .. }), "{e}");
    let e = r.config_from_named(&[("elbow", 0.1), ("elbow", 0.2)]).unwrap_err();
    assert!(matches!(e, RobotError::RepeatedJoint { .. }) && e.to_string().contains("given twice"), "{e}");
    assert_eq!(r.config_from_named(&[("shoulder", 1.5), ("elbow", -2.0)]).unwrap(), vec![1.5, -2.0]);
}

fn cases() -> ProptestConfig {
    ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(64),
    )
}

fn check(text: &str) -> Result<(), TestCaseError> {
    if let Ok(r) = Robot::from_urdf_str(text, "fuzz.urdf") {
        let q = r.zero_config();
        if let Ok(frames) = r.fk_json(&q) {
            let s = frames.to_string();
            prop_assert!(!s.contains("NaN") && !s.contains("inf"), "{s}");
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,300}") {
        check(&text)?;
    }

    #[test]
    fn mutated_urdf_errors_or_loads(flips in proptest::collection::vec((any::<usize>(), prop::sample::select(vec!['<', '>', '"', '0', '-', 'e', '9', ' ', '/', 'x', '.'])), 1..6)) {
        let mut chars: Vec<char> = ARM.chars().collect();
        for (i, c) in flips {
            let k = i % chars.len();
            chars[k] = c;
        }
        check(&chars.into_iter().collect::<String>())?;
    }

    #[test]
    fn numbers_in_attributes(v in prop::sample::select(vec!["nan", "inf", "-inf", "1e308", "1e-320", "0", "-0", "1e400", "abc", ""])) {
        check(&ARM.replace("0.3 0 0", &format!("{v} 0 0")))?;
        check(&ARM.replace("lower=\"-2\"", &format!("lower=\"{v}\"")))?;
        check(&ARM.replace("0 1 0", &format!("0 {v} 0")))?;
    }
}
