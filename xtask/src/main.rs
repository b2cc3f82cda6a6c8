//! `cargo xtask`: the workspace's task runner (experiments, training runs, perf, ci).
//!
//! It stays light: it parses the task, then launches the release `runner` binary of the
//! `bench` crate (or `.ci/run`) which does the heavy work.

use anyhow::{Context, Result, bail};
use std::path::PathBuf;
use std::process::{Command, ExitCode};

/// The experiments of `../shared/spec/EXPERIMENTS.md`, in the order they are built.
const EXPERIMENTS: &[(&str, &str)] = &[
    ("q-vs-dqn", "MiRo, stereo vision, tabular Q-learning vs DQN (000)"),
    ("brabo", "TAL BRABO arm, camera-built grid world, Q/SARSA/DQN/DDQN, GA and PSO (002)"),
    ("simnav", "corridor and generic maps, CNN Double Dueling DQN (001)"),
    ("robobo", "IR avoidance, foraging, predator and prey (003)"),
    ("uav", "3-D obstacle course, DQN vs Dueling vs DRQN (004)"),
];

const TASKS: &[(&str, &str)] = &[
    ("experiment <name> [--quick|--full] [--seeds N] [--out DIR]", "reproduce a study"),
    (
        "train --env <env> --algo <algo> [--config F.toml] [--seed N] [--steps N] [--out DIR]",
        "one training run",
    ),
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
    for (name, what) in EXPERIMENTS {
        println!("  {name:<10} {what}");
    }
}

fn workspace_root() -> PathBuf {
    // xtask/Cargo.toml sits one level below the root.
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Build and run the release `runner` binary with `args`, returning its exit status.
fn run_runner(args: &[String]) -> Result<ExitCode> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(cargo)
        .current_dir(workspace_root())
        .args(["run", "--quiet", "--release", "-p", "bench", "--bin", "runner", "--"])
        .args(args)
        .status()
        .context("launching the release runner through cargo")?;
    Ok(if status.success() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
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
            if !EXPERIMENTS.iter().any(|(n, _)| n == name) {
                let names: Vec<_> = EXPERIMENTS.iter().map(|(n, _)| *n).collect();
                bail!("unknown experiment `{name}`; expected one of {}", names.join(", "));
            }
            run_runner(&args)
        }
        Some("train") | Some("perf") => run_runner(&args),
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
