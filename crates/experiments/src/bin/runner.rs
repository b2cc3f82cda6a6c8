//! The release binary that `cargo xtask experiment|train` launches for the heavy work.

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use experiments::sweep::{Executor, SlurmOptions};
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
    /// Run an experiment over a grid of settings and seeds, locally or on Slurm (docs/SWEEPS.md):
    /// `sweep FILE.toml`, `sweep <experiment> --set key=v1,v2`, `sweep status DIR`, `sweep report DIR`.
    Sweep(SweepCli),
    /// One job of a sweep (what the executors run): `sweep-job <job folder>`.
    #[command(hide = true, name = "sweep-job")]
    SweepJob(SweepJobArgs),
}

#[derive(Args, Debug, Clone)]
struct SweepCli {
    /// A sweep file (TOML), an experiment name (with `--set`), or `status` / `report` followed by
    /// a sweep folder.
    target: String,
    /// The sweep folder (after `status` or `report`).
    dir: Option<PathBuf>,
    /// An axis of the inline form: `key=v1,v2,...` (values are TOML literals; repeatable).
    #[arg(long = "set", value_name = "KEY=V1,V2,..")]
    set: Vec<String>,
    /// A fixed setting of the inline form: `key=value` (repeatable), e.g. `--base quick=true`.
    #[arg(long = "base", value_name = "KEY=VALUE")]
    base: Vec<String>,
    /// Seeds per cell: `0..N` (overrides the file's `seeds`; inline default 5).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    seeds: Option<u64>,
    /// The sweep's name (inline form; results/<experiment>/<name>/).
    #[arg(long)]
    name: Option<String>,
    /// Where the jobs run.
    #[arg(long, value_enum, default_value_t = Executor::Local)]
    executor: Executor,
    /// Local: worker processes (default one per core); Slurm: array tasks at once (`%K`).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    jobs: Option<u64>,
    /// The sweep folder (default results/<experiment>/<name>/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run the jobs that failed before again (else they are kept as failed).
    #[arg(long)]
    retry_failed: bool,
    /// Into a folder holding another sweep: move it aside to `<out>.replaced-<UTC time>`.
    #[arg(long)]
    force: bool,
    /// No progress bar.
    #[arg(long)]
    no_progress: bool,
    /// Check the sweep and list its cells and job count; run nothing.
    #[arg(long)]
    dry_run: bool,
    #[command(flatten)]
    slurm: SlurmOptions,
}

#[derive(Args, Debug, Clone)]
struct SweepJobArgs {
    /// The job folder (`<sweep>/jobs/<hash>`).
    dir: PathBuf,
    /// Record the job as failed with this exit code (the Slurm task wrapper's call).
    #[arg(long, allow_negative_numbers = true)]
    failed: Option<i32>,
}

/// `experiment <name> [flags]`: the flags are the study's own (`--help` after the name lists them).
#[derive(Args, Debug, Clone)]
pub struct ExperimentArgs {
    /// Experiment name (see `cargo xtask list`).
    name: String,
    /// The experiment's flags, parsed by the experiment (e.g. `--quick --obs depth`).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    args: Vec<String>,
}

#[derive(Args, Debug, Clone)]
struct TrainArgs {
    #[arg(long)]
    env: String,
    #[arg(long)]
    algo: String,
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long, allow_negative_numbers = true)]
    seed: Option<u64>,
    #[arg(long, allow_negative_numbers = true)]
    steps: Option<u64>,
    /// Output folder (default: a new `results/train/{env}__{algo}__{seed}__{time}/`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in `--out` from its last checkpoint (the metrics files are truncated back
    /// to the checkpoint's step, so the result equals an uninterrupted run's). Without `--out`: the
    /// newest unfinished `results/train/{env}__{algo}__{seed}__*` of the same configuration.
    #[arg(long)]
    resume: bool,
    /// No progress bar (tests, logs).
    #[arg(long)]
    no_progress: bool,
    /// Into a folder that holds another run: move it aside to `<out>.replaced-<UTC time>` and start
    /// afresh.
    #[arg(long)]
    force: bool,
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
            match stop_on_signals_for(&a.name).and_then(|()| experiments::registry::run(&a.name, &a.args)) {
                Err(e) if e.downcast_ref::<clap::Error>().is_some() => {
                    // `--help`, or flags the study's parser refused: clap prints and picks the exit code.
                    if let Some(ce) = e.downcast_ref::<clap::Error>() {
                        ce.exit()
                    }
                    Err(e)
                }
                r => r,
            }
        }
        Task::Train(t) => train(t),
        Task::Sweep(s) => sweep(s),
        Task::SweepJob(j) => match j.failed {
            Some(rc) => {
                let signal = (rc > 128).then_some(rc - 128);
                experiments::sweep::record_failure(&j.dir, Some(rc), signal, "the job process failed")
            }
            None => {
                // The error chain alone, as the last line of stderr (a failed job's record keeps the
                // tail of stderr; a backtrace would push the message out of it).
                if let Err(e) = experiments::sweep::run_job(&j.dir) {
                    eprintln!("error: {e:#}");
                    std::process::exit(1);
                }
                Ok(())
            }
        },
    }
}

/// A study whose jobs checkpoint mid-job stops on the first SIGINT or SIGTERM with every running
/// job's checkpoint written (a second signal quits at once).
fn stop_on_signals_for(name: &str) -> Result<()> {
    use anyhow::Context;
    if experiments::registry::checkpoints_mid_job(name) {
        experiments::job_checkpoint::stop_on_signals()
            .context("installing the SIGINT/SIGTERM handlers that checkpoint the running jobs")?;
    }
    Ok(())
}

/// `cargo xtask sweep ...`.
fn sweep(s: SweepCli) -> Result<()> {
    use anyhow::{Context, bail};
    use experiments::sweep::{SweepFile, SweepOptions};
    match (s.target.as_str(), &s.dir) {
        ("status", Some(dir)) => {
            let (text, _) = experiments::sweep::status::status(dir)?;
            print!("{text}");
            return Ok(());
        }
        ("report", Some(dir)) => {
            let md = experiments::sweep::report::write_report(dir)?;
            println!(
                "{}",
                std::fs::read_to_string(&md).with_context(|| format!("reading {}", md.display()))?
            );
            eprintln!("report in {}", md.display());
            return Ok(());
        }
        ("status" | "report", None) => {
            bail!("`sweep {}` needs the sweep folder: sweep {} DIR", s.target, s.target)
        }
        (_, Some(d)) => bail!("unexpected argument {}: a sweep takes one file or experiment", d.display()),
        _ => {}
    }
    let path = std::path::Path::new(&s.target);
    let mut file = if path.is_file() || s.target.ends_with(".toml") {
        if !s.set.is_empty() || !s.base.is_empty() {
            bail!("--set and --base go with an experiment name, not with a sweep file ({})", s.target);
        }
        let mut f = SweepFile::load(path)?;
        if let Some(n) = &s.name {
            f.name = n.clone();
        }
        f
    } else {
        if s.set.is_empty() && s.base.is_empty() {
            bail!(
                "`{}` is neither a sweep file nor an experiment with --set key=v1,v2 (see docs/SWEEPS.md)",
                s.target
            );
        }
        SweepFile::inline(&s.target, &s.set, &s.base, s.seeds.unwrap_or(5), s.name.as_deref())?
    };
    if let Some(n) = s.seeds {
        file.seeds = (0..n).collect();
    }
    if s.dry_run {
        let plan = experiments::sweep::Plan::new(file)?;
        println!(
            "sweep {} of {}: {} cells × {} seeds = {} jobs, into {}",
            plan.file.name,
            plan.file.experiment,
            plan.cells.len(),
            plan.file.seeds.len(),
            plan.jobs.len(),
            experiments::sweep::sweep_dir(&plan.file, s.out.as_deref()).display()
        );
        for (i, c) in plan.cells.iter().enumerate() {
            println!("  cell {i}: {}", c.label());
        }
        return Ok(());
    }
    let opts = SweepOptions {
        executor: s.executor,
        jobs: s.jobs.map(|n| n as usize),
        out: s.out,
        retry_failed: s.retry_failed,
        force: s.force,
        progress: !s.no_progress,
        slurm: s.slurm,
        runner: std::env::current_exe().context("locating the runner binary")?,
    };
    let o = experiments::sweep::run_sweep(file, &opts)?;
    if o.failed > 0 {
        bail!(
            "{} of {} jobs failed (see `cargo xtask sweep status {}`; rerun with --retry-failed to run them again)",
            o.failed,
            o.jobs,
            o.out.display()
        );
    }
    if o.unfinished > 0 && !opts.slurm.no_wait {
        bail!("{} of {} jobs did not finish; rerun the sweep to resume", o.unfinished, o.jobs);
    }
    Ok(())
}

/// `cargo xtask train`: one run of [`experiments::train::run_training`], into `--out` or
/// `results/train/{env}__{algo}__{seed}__{time}/`.
fn train(t: TrainArgs) -> Result<()> {
    use anyhow::Context;
    use experiments::train::{Algo, EnvName, TrainConfig, run_training_with};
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
    cfg.progress = !t.no_progress;
    let root = experiments::results::workspace_root();
    let out = match (t.out, t.resume) {
        (Some(out), _) => out,
        (None, true) => {
            let out = experiments::train::resumable_out(&root, &cfg)?;
            eprintln!(
                "--resume: continuing the newest unfinished run of this configuration, {}",
                out.display()
            );
            out
        }
        (None, false) => experiments::train::default_out(&root, &cfg),
    };
    let summary = run_training_with(&cfg, &out, t.resume, t.force).context("training failed")?;
    println!("{}", serde_json::to_string(&summary)?);
    eprintln!("results in {}", out.display());
    Ok(())
}
