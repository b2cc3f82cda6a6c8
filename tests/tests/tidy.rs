//! Tidy: every module opens with `//!`, and crates keep the dependency rules.

use integration_tests::{check_dependency_rules, files_missing_module_doc, has_module_doc, our_crates};
use serde_json::json;
use std::path::Path;
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ sits below the root")
}

#[test]
fn every_module_opens_with_a_doc_line() {
    let missing = files_missing_module_doc(root());
    assert!(missing.is_empty(), "modules without a leading `//!` line: {missing:#?}");
}

#[test]
fn module_doc_checker_catches_a_bad_file() {
    assert!(has_module_doc("//! fine\nfn x() {}"));
    assert!(has_module_doc("\n\n//! fine after blank lines"));
    assert!(!has_module_doc("use std::fmt;\n//! too late"));
    assert!(!has_module_doc("/// an item doc is not a module doc\nfn x() {}"));
    assert!(!has_module_doc(""));
    let dir = std::env::temp_dir().join(format!("tidy-bad-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("src")).unwrap();
    std::fs::write(dir.join("src/good.rs"), "//! good\n").unwrap();
    std::fs::write(dir.join("src/bad.rs"), "fn main() {}\n").unwrap();
    let missing = files_missing_module_doc(&dir);
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(missing.len(), 1, "{missing:?}");
    assert!(missing[0].ends_with("src/bad.rs"));
}

#[test]
fn workspace_keeps_the_dependency_rules() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(root())
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .output()
        .expect("running cargo metadata");
    assert!(out.status.success(), "cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("metadata JSON");
    let names: Vec<&str> =
        meta["packages"].as_array().unwrap().iter().filter_map(|p| p["name"].as_str()).collect();
    for c in our_crates() {
        assert!(names.contains(c), "workspace lacks crate {c}: {names:?}");
    }
    let breaches = check_dependency_rules(&meta).unwrap();
    assert!(breaches.is_empty(), "dependency rules broken:\n{}", breaches.join("\n"));
}

#[test]
fn dependency_checker_catches_a_violation() {
    let pkg = |name: &str, deps: &[(&str, Option<&str>)]| json!({"name": name, "dependencies": deps.iter().map(|(d, k)| json!({"name": d, "kind": k})).collect::<Vec<_>>()});
    let all_ok = [
        pkg("nets", &[("faer", None), ("simd", None)]),
        pkg("stereo-vision", &[("simd", None)]),
        pkg("robots", &[("glam", None)]),
        pkg("rl-core", &[("nets", None), ("sim-worlds", Some("dev"))]),
        pkg("sim-worlds", &[("rl-core", None), ("parry3d", None)]),
        pkg("experiments", &[("sim-worlds", None), ("rl-core", None)]),
        pkg("bench", &[("sim-worlds", None), ("criterion", Some("dev"))]),
        pkg("simd", &[]),
        pkg("xtask", &[("anyhow", None)]),
    ];
    let meta = json!({ "packages": all_ok });
    assert_eq!(check_dependency_rules(&meta).unwrap(), Vec::<String>::new());

    let mut bad = all_ok.to_vec();
    bad[3] = pkg("rl-core", &[("nets", None), ("rapier3d", None)]);
    bad[1] = pkg("stereo-vision", &[("robots", None)]);
    let breaches = check_dependency_rules(&json!({ "packages": bad })).unwrap();
    assert_eq!(breaches.len(), 2, "{breaches:?}");
    assert!(breaches.iter().any(|b| b.starts_with("rl-core depends on rapier3d")));
    assert!(breaches.iter().any(|b| b.starts_with("stereo-vision depends on robots")));

    // bench with a geometry crate, a leaf with a dependency, a library on sim-worlds.
    let mut bad = all_ok.to_vec();
    bad[6] = pkg("bench", &[("sim-worlds", None), ("parry3d", None)]);
    bad[7] = pkg("simd", &[("rayon", None)]);
    bad[2] = pkg("robots", &[("sim-worlds", None)]);
    let breaches = check_dependency_rules(&json!({ "packages": bad })).unwrap();
    assert!(breaches.iter().any(|b| b.starts_with("bench depends on parry3d")), "{breaches:?}");
    assert!(breaches.iter().any(|b| b.starts_with("simd depends on rayon")), "{breaches:?}");
    assert!(breaches.iter().any(|b| b.starts_with("robots depends on sim-worlds: only")), "{breaches:?}");

    // A metadata file missing one of our crates is itself a breach, not a silent pass.
    let missing = check_dependency_rules(&json!({ "packages": all_ok[..8].to_vec() })).unwrap();
    assert_eq!(missing, vec!["crate xtask not found in cargo metadata".to_string()]);
}
