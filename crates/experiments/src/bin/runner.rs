//! The release binary that `cargo xtask experiment|train` launches for the heavy work.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use experiments::{ExperimentOptions, Size};
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "runner", about = "vision-avoid experiment and training runner")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Subcommand)]
enum Task {
    /// Reproduce one study (see docs/studies/).
    Experiment(ExperimentArgs),
    /// One training run of one algorithm on one environment.
    Train(TrainArgs),
}

/// Flags shared by every experiment.
#[derive(Args, Debug, Clone)]
pub struct ExperimentArgs {
    /// Experiment name (see `cargo xtask list`).
    name: String,
    /// Smallest size (minutes; used by tests and CI smoke runs).
    #[arg(long, conflicts_with = "full")]
    quick: bool,
    /// The paper's scale.
    #[arg(long)]
    full: bool,
    /// Number of seeds (default depends on the size).
    #[arg(long)]
    seeds: Option<usize>,
    /// Output folder (default results/<name>/<run-id>/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Experiment-specific flags, passed through (e.g. `--obs depth`).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    rest: Vec<String>,
}

#[derive(Args, Debug, Clone)]
struct TrainArgs {
    #[arg(long)]
    env: String,
    #[arg(long)]
    algo: String,
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long)]
    seed: Option<u64>,
    #[arg(long)]
    steps: Option<u64>,
    #[arg(long)]
    out: Option<PathBuf>,
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.task {
        Task::Experiment(a) => {
            // The shared flags may also come after an experiment flag (clap then hands them over
            // in `rest`): take them out so every experiment sees them in one place.
            let mut a = a;
            let mut rest = Vec::new();
            let mut it = std::mem::take(&mut a.rest).into_iter();
            while let Some(arg) = it.next() {
                match arg.as_str() {
                    "--quick" => a.quick = true,
                    "--full" => a.full = true,
                    "--out" => a.out = Some(it.next().map(PathBuf::from).context("--out needs a folder")?),
                    "--seeds" => {
                        let v = it.next().context("--seeds needs a number")?;
                        a.seeds = Some(v.parse().with_context(|| format!("--seeds {v}: expected a count"))?);
                    }
                    _ => rest.push(arg),
                }
            }
            a.rest = rest;
            if a.quick && a.full {
                bail!("--quick and --full exclude each other");
            }
            let size = if a.quick {
                Size::Quick
            } else if a.full {
                Size::Full
            } else {
                Size::Default
            };
            let opts = ExperimentOptions { size, seeds: a.seeds, out: a.out, rest: a.rest, progress: true };
            experiments::registry::run(&a.name, &opts)
        }
        Task::Train(t) => train(t),
    }
}

/// `cargo xtask train`: one run of [`experiments::train::run_training`], into `--out` or
/// `results/train/{env}__{algo}__{seed}__{time}/`.
fn train(t: TrainArgs) -> Result<()> {
    use experiments::train::{Algo, EnvName, TrainConfig, run_training};
    let mut cfg = match &t.config {
        Some(path) => TrainConfig::load(path)?,
        None => TrainConfig::default(),
    };
    cfg.env = t.env.parse::<EnvName>().map_err(|e| anyhow::anyhow!("--env {}: {e}", t.env))?;
    cfg.algo = t.algo.parse::<Algo>().map_err(|e| anyhow::anyhow!("--algo {}: {e}", t.algo))?;
    if let Some(seed) = t.seed {
        cfg.seed = seed;
    }
    if let Some(steps) = t.steps {
        cfg.steps = steps;
    }
    cfg.progress = true;
    let out = t.out.unwrap_or_else(|| {
        experiments::results::workspace_root().join("results/train").join(experiments::results::run_name(
            cfg.env.as_str(),
            cfg.algo.as_str(),
            cfg.seed,
        ))
    });
    let summary = run_training(&cfg, &out).map_err(|e| anyhow::anyhow!("training failed: {e}"))?;
    println!("{}", serde_json::to_string(&summary)?);
    eprintln!("results in {}", out.display());
    Ok(())
}
