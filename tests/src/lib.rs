//! Workspace tidy checks: module docs and the crate dependency rules of docs/ARCHITECTURE.md.
//!
//! The checks are plain functions over file texts and `cargo metadata` JSON so that the tests can
//! feed them deliberately bad inputs and prove they are not vacuous.

use serde_json::Value;
use std::path::{Path, PathBuf};

/// One dependency rule: crate `krate` must not depend (directly) on any of `forbidden`.
pub struct Rule {
    pub krate: &'static str,
    pub forbidden: &'static [&'static str],
    pub why: &'static str,
}

const OURS: &[&str] =
    &["nets", "rl-core", "stereo-vision", "robots", "sim-worlds", "bench", "xtask", "integration-tests"];

/// The rules of docs/ARCHITECTURE.md ("Invariants").
pub const RULES: &[Rule] = &[
    Rule {
        krate: "nets",
        forbidden: &[
            "rl-core",
            "stereo-vision",
            "robots",
            "sim-worlds",
            "bench",
            "xtask",
            "integration-tests",
            "rapier3d",
            "parry3d",
            "urdf-rs",
        ],
        why: "nets depends on no crate of ours and knows nothing of worlds",
    },
    Rule {
        krate: "stereo-vision",
        forbidden: &[
            "nets",
            "rl-core",
            "robots",
            "sim-worlds",
            "bench",
            "xtask",
            "integration-tests",
            "rapier3d",
            "parry3d",
            "urdf-rs",
        ],
        why: "stereo-vision depends on no crate of ours",
    },
    Rule {
        krate: "robots",
        forbidden: &[
            "nets",
            "rl-core",
            "stereo-vision",
            "sim-worlds",
            "bench",
            "xtask",
            "integration-tests",
            "rapier3d",
        ],
        why: "robots depends on no crate of ours",
    },
    Rule {
        krate: "rl-core",
        forbidden: &[
            "stereo-vision",
            "robots",
            "sim-worlds",
            "bench",
            "xtask",
            "integration-tests",
            "rapier3d",
            "parry3d",
            "urdf-rs",
        ],
        why: "rl-core knows nothing of rapier, cameras or URDF (it may use nets)",
    },
    Rule {
        krate: "sim-worlds",
        forbidden: &["bench", "xtask", "integration-tests"],
        why: "sim-worlds is a library below the experiment runners",
    },
    Rule {
        krate: "xtask",
        forbidden: &[
            "nets",
            "rl-core",
            "stereo-vision",
            "robots",
            "sim-worlds",
            "bench",
            "rapier3d",
            "parry3d",
            "faer",
        ],
        why: "xtask stays light: heavy work runs in release binaries it launches",
    },
];

/// Check `cargo metadata --format-version 1` JSON against [`RULES`]; returns one line per breach.
/// Dev-dependencies are exempt (a crate's tests may use a sibling), normal and build ones are not.
pub fn check_dependency_rules(metadata: &Value) -> Result<Vec<String>, String> {
    let packages =
        metadata.get("packages").and_then(Value::as_array).ok_or("cargo metadata: no `packages` array")?;
    let mut breaches = Vec::new();
    let mut seen = Vec::new();
    for p in packages {
        let name = p.get("name").and_then(Value::as_str).ok_or("package without `name`")?;
        let Some(rule) = RULES.iter().find(|r| r.krate == name) else {
            continue;
        };
        seen.push(name);
        let deps = p.get("dependencies").and_then(Value::as_array).ok_or("package without `dependencies`")?;
        for d in deps {
            let dep = d.get("name").and_then(Value::as_str).unwrap_or("?");
            let kind = d.get("kind").and_then(Value::as_str);
            if kind == Some("dev") {
                continue;
            }
            if rule.forbidden.contains(&dep) {
                breaches.push(format!("{name} depends on {dep}: {}", rule.why));
            }
        }
    }
    for r in RULES {
        if !seen.contains(&r.krate) {
            breaches.push(format!("crate {} not found in cargo metadata", r.krate));
        }
    }
    Ok(breaches)
}

/// Names of our crates (used by the tests to be sure the metadata is the workspace's).
pub fn our_crates() -> &'static [&'static str] {
    OURS
}

/// Whether a Rust source text opens with a `//!` module doc line (blank lines and `#![...]`
/// attributes before it are not allowed: the doc line comes first).
pub fn has_module_doc(text: &str) -> bool {
    text.lines().find(|l| !l.trim().is_empty()).is_some_and(|l| l.trim_start().starts_with("//!"))
}

/// Every `.rs` file below `root`, skipping `target/` and hidden folders.
pub fn rust_files(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for e in entries.flatten() {
            let path = e.path();
            let file_name = e.file_name();
            let n = file_name.to_string_lossy();
            if path.is_dir() {
                if n == "target" || n.starts_with('.') || n == "results" {
                    continue;
                }
                stack.push(path);
            } else if n.ends_with(".rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// The files below `root` that lack a leading `//!` line.
pub fn files_missing_module_doc(root: &Path) -> Vec<PathBuf> {
    rust_files(root)
        .into_iter()
        .filter(|p| std::fs::read_to_string(p).map(|t| !has_module_doc(&t)).unwrap_or(true))
        .collect()
}
