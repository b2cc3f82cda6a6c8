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

const OURS: &[&str] = &[
    "simd",
    "nets",
    "rl-core",
    "stereo-vision",
    "robots",
    "sim-worlds",
    "experiments",
    "bench",
    "xtask",
    "integration-tests",
];

/// The rules of docs/ARCHITECTURE.md ("Invariants").
pub const RULES: &[Rule] = &[
    Rule {
        krate: "nets",
        forbidden: &[
            "rl-core",
            "stereo-vision",
            "robots",
            "sim-worlds",
            "experiments",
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
            "experiments",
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
            "experiments",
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
            "experiments",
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
        forbidden: &["experiments", "bench", "xtask", "integration-tests"],
        why: "sim-worlds is a library below the experiment runners",
    },
    Rule {
        krate: "bench",
        forbidden: &["experiments", "xtask", "integration-tests", "rapier3d", "parry3d", "glam", "urdf-rs"],
        why: "bench holds benchmarks and perf only: no study (experiments) and no geometry crate of its own",
    },
    Rule {
        krate: "experiments",
        forbidden: &["bench", "xtask", "integration-tests"],
        why: "experiments is the top library; benchmarks and tasks sit beside it, not below",
    },
    Rule {
        krate: "xtask",
        forbidden: &[
            "nets",
            "rl-core",
            "stereo-vision",
            "robots",
            "sim-worlds",
            "experiments",
            "bench",
            "rapier3d",
            "parry3d",
            "faer",
        ],
        why: "xtask stays light: heavy work runs in release binaries it launches",
    },
];

/// Crates that must have no normal dependency at all (the SIMD leaf).
pub const LEAVES: &[&str] = &["simd"];

/// The only crates (besides tests) that may depend on `sim-worlds`: the studies, and the
/// benchmarks of its hot paths.
pub const SIM_WORLDS_USERS: &[&str] = &["experiments", "bench", "integration-tests"];

/// Check `cargo metadata --format-version 1` JSON against [`RULES`]; returns one line per breach.
/// Dev-dependencies are exempt (a crate's tests may use a sibling), normal and build ones are not.
pub fn check_dependency_rules(metadata: &Value) -> Result<Vec<String>, String> {
    let packages =
        metadata.get("packages").and_then(Value::as_array).ok_or("cargo metadata: no `packages` array")?;
    let mut breaches = Vec::new();
    let mut seen = Vec::new();
    for p in packages {
        let name = p.get("name").and_then(Value::as_str).ok_or("package without `name`")?;
        let deps = p.get("dependencies").and_then(Value::as_array).ok_or("package without `dependencies`")?;
        let normal = deps.iter().filter(|d| d.get("kind").and_then(Value::as_str) != Some("dev"));
        for d in normal {
            let dep = d.get("name").and_then(Value::as_str).unwrap_or("?");
            if LEAVES.contains(&name) {
                breaches.push(format!("{name} depends on {dep}: {name} is a leaf with no dependencies"));
            }
            if dep == "sim-worlds" && !SIM_WORLDS_USERS.contains(&name) {
                breaches.push(format!(
                    "{name} depends on sim-worlds: only {} may (study presets live in experiments)",
                    SIM_WORLDS_USERS.join(", ")
                ));
            }
            if let Some(rule) = RULES.iter().find(|r| r.krate == name)
                && rule.forbidden.contains(&dep)
            {
                breaches.push(format!("{name} depends on {dep}: {}", rule.why));
            }
        }
        if RULES.iter().any(|r| r.krate == name) || LEAVES.contains(&name) {
            seen.push(name);
        }
    }
    for k in RULES.iter().map(|r| r.krate).chain(LEAVES.iter().copied()) {
        if !seen.contains(&k) {
            breaches.push(format!("crate {k} not found in cargo metadata"));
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
