//! Records the `git describe --always --dirty --tags` of the sources this crate is compiled from
//! as `VISION_AVOID_GIT_DESCRIBE` ("unknown" outside a git checkout or without git), so that a
//! result names the code of the binary that made it, not the checkout's state when it ran.
//!
//! Rerun when a commit or a branch moves (the repository's `HEAD`, `refs/`, `packed-refs`, found
//! through `git rev-parse`, so worktrees work too) or when a source of the workspace's crates
//! changes (the `-dirty` mark).

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(root: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).current_dir(root).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into()));
    let root = manifest.ancestors().nth(2).map(Path::to_path_buf).unwrap_or(manifest.clone());
    let describe =
        git(&root, &["describe", "--always", "--dirty", "--tags"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=VISION_AVOID_GIT_DESCRIBE={describe}");
    for dir in ["--git-dir", "--git-common-dir"] {
        if let Some(d) = git(&root, &["rev-parse", dir]) {
            let d = root.join(d);
            for f in ["HEAD", "refs", "packed-refs"] {
                if d.join(f).exists() {
                    println!("cargo:rerun-if-changed={}", d.join(f).display());
                }
            }
        }
    }
    for p in ["crates", "Cargo.toml", "Cargo.lock"] {
        if root.join(p).exists() {
            println!("cargo:rerun-if-changed={}", root.join(p).display());
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}
