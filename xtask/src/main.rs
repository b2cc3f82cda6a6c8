//! `cargo xtask`: the workspace's task runner (experiments, training runs, perf, ci).
//!
//! It stays light: it parses the task, then launches the release `runner` binary of the
//! `experiments` crate (`experiment`, `train`, `sweep`), the `perf` binary of `bench`, or `.ci/run`, which
//! do the heavy work.

use anyhow::{Context, Result, bail};
use std::path::PathBuf;
use std::process::{Command, ExitCode};

/// The experiments: the same list the runner dispatches on (one file, compiled into both).
#[allow(dead_code)]
#[path = "../../crates/experiments/src/registry_table.rs"]
mod registry;
mod status;

const TASKS: &[(&str, &str)] = &[
    (
        "experiment <name> [--quick|--full] [--seeds N] [--out DIR] [--fresh] [--force]",
        "reproduce a study (reruns resume the newest unfinished folder)",
    ),
    (
        "train --env <env> --algo <algo> [--config F.toml] [--seed N] [--steps N] [--out DIR] [--resume] [--force]",
        "one training run",
    ),
    (
        "sweep FILE.toml | <experiment> --set k=v1,v2 [--seeds N] [--executor local|slurm] [--jobs N] [--out DIR]",
        "run an experiment over a grid of settings (docs/SWEEPS.md)",
    ),
    ("sweep status DIR | sweep report DIR", "where a sweep's jobs stand; its tables and plots"),
    (
        "perf [--quick] [--peers] [--only nets,stereo,..]",
        "headline speed figures to target/perf/latest.jsonl",
    ),
    ("ci", "run .ci/run (fmt, clippy, cargo test --workspace)"),
    ("list", "this list"),
];

fn print_list() {
    println!("cargo xtask <task>\n\ntasks:");
    for (t, what) in TASKS {
        println!("  {t:<90} {what}");
    }
    println!("\nexperiments:");
    for e in registry::EXPERIMENTS {
        println!("  {:<10} {:<8} {}", e.name, e.status.as_str(), e.summary);
    }
}

fn workspace_root() -> PathBuf {
    // xtask/Cargo.toml sits one level below the root.
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Build and run the release binary `bin` of `package` with `args`, returning its exit status.
/// A binary killed by a signal is said so (not just "exit 1").
fn run_release(package: &str, bin: &str, args: &[String]) -> Result<ExitCode> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut child = Command::new(cargo)
        .current_dir(workspace_root())
        .args(["run", "--quiet", "--release", "-p", package, "--bin", bin, "--"])
        .args(args)
        .spawn()
        .with_context(|| format!("launching the release `{bin}` binary of `{package}` through cargo"))?;
    let status = status::wait_passing_signals(&mut child)
        .with_context(|| format!("waiting for the release `{bin}` binary of `{package}`"))?;
    if status.success() {
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(line) = status::killed_by_signal(bin, &status) {
        eprintln!("{line}");
    }
    Ok(ExitCode::FAILURE)
}

fn main() -> Result<ExitCode> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        None | Some("list") | Some("help") | Some("--help") | Some("-h") => {
            print_list();
            Ok(ExitCode::SUCCESS)
        }
        Some("experiment") => {
            let Some(name) = args.get(1) else {
                print_list();
                bail!("`cargo xtask experiment` needs an experiment name");
            };
            if registry::find(name).is_none() {
                bail!("unknown experiment `{name}`; expected one of {}", registry::names());
            }
            run_release("experiments", "runner", &args)
        }
        Some("train") | Some("sweep") => run_release("experiments", "runner", &args),
        Some("perf") => run_release("bench", "perf", &args),
        Some("ci") => {
            let status = Command::new("bash")
                .arg(workspace_root().join(".ci/run"))
                .current_dir(workspace_root())
                .status()
                .context("running .ci/run")?;
            Ok(if status.success() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
        }
        Some(other) => {
            print_list();
            bail!("unknown task `{other}`")
        }
    }
}
