//! The five studies the workspace reproduces, one module each with the same layout, all driven
//! through its own clap arguments (flattening [`RunArgs`]) and listed once in [`registry`].
//!
//! Each study's parameters, our decisions where its paper is silent, and what reproducing it means
//! are in `docs/studies/<name>.md`. Study presets (the paper's settings) live here and nowhere else:
//! the libraries keep neutral, documented defaults.
//!
//! - [`results`]: result folders, run ids, atomic writes, `config.json` provenance.
//! - [`stats`]: means, 95 % intervals over seeds, slopes through the origin.
//! - [`plot`]: PNG line charts with an embedded font (no system font needed).
//! - [`jobs`]: the one job store (content-hashed, completion-marked, atomic) of studies and sweeps.
//! - [`sweep`]: sweeps of any experiment over a grid of settings, local or on Slurm.
//! - [`envs`]: the registry of environments by name (what the Python package registers).

use std::path::PathBuf;

pub mod brabo;
pub mod envs;
pub mod job_checkpoint;
pub mod jobs;
pub mod plot;
pub mod q_vs_dqn;
pub mod registry;
pub mod results;
pub mod robobo;
pub mod simnav;
pub mod so_far;
pub mod stats;
pub mod sweep;
pub mod train;
pub mod uav;

/// The sizes every experiment offers (`tiny` is hidden: the end-to-end tests' size).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Size {
    /// Seconds in a debug build; the end-to-end tests' size (`--tiny`, hidden).
    Tiny,
    /// Minutes on 2 cores; used by tests and CI smoke runs.
    Quick,
    /// About ten minutes or less on 2 cores.
    Default,
    /// The paper's scale.
    Full,
}

impl Size {
    pub fn as_str(self) -> &'static str {
        match self {
            Size::Tiny => "tiny",
            Size::Quick => "quick",
            Size::Default => "default",
            Size::Full => "full",
        }
    }
}

/// The flags every experiment takes (flattened into each study's own arguments).
#[derive(clap::Args, Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunArgs {
    /// Smallest size (minutes on 2 cores; tests and CI smoke runs).
    #[arg(long, conflicts_with_all = ["full", "tiny"])]
    pub quick: bool,
    /// The paper's scale.
    #[arg(long, conflicts_with = "tiny")]
    pub full: bool,
    /// Seconds in a debug build (the end-to-end tests' size).
    #[arg(long, hide = true)]
    pub tiny: bool,
    /// Number of seeds (default: the size's).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub seeds: Option<u64>,
    /// The first seed: the seeds are `first_seed .. first_seed + seeds` (a sweep runs each job
    /// with `--seeds 1 --first-seed S`).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=u64::MAX / 2))]
    #[serde(default)]
    pub first_seed: u64,
    /// Output folder (default: the newest unfinished `results/<experiment>/<experiment>__<size>__*`
    /// with the same plan, resumed; else a new `results/<experiment>/<experiment>__<size>__<time>/`).
    /// A folder holds one plan: rerunning the same plan reuses its finished jobs, another plan is
    /// refused (see `--force`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Start a new timestamped folder instead of resuming the newest unfinished one.
    #[arg(long, conflicts_with = "out")]
    pub fresh: bool,
    /// Into a folder that holds another plan: move the old folder aside to
    /// `<out>.replaced-<UTC time>` and start afresh (instead of refusing).
    #[arg(long)]
    pub force: bool,
    /// No progress bars (tests, logs).
    #[arg(long)]
    pub no_progress: bool,
    /// Write a job's checkpoint every this many minutes of its training (0: only when stopping),
    /// so that a stopped run continues mid-job; results do not depend on it.
    /// (Default 30; simnav and uav, whose jobs are long.)
    #[arg(long, value_parser = parse_minutes)]
    #[serde(default)]
    pub checkpoint_minutes: Option<f64>,
    /// Stop training after this many minutes: every running job writes its checkpoint and stops;
    /// the same command continues the run (e.g. inside a batch system's time limit).
    #[arg(long, value_parser = parse_minutes)]
    #[serde(default)]
    pub stop_after_minutes: Option<f64>,
    /// Stop every job after this many training steps, with a checkpoint (tests).
    #[arg(long, hide = true)]
    #[serde(default)]
    pub stop_at_step: Option<u64>,
    /// Train nothing: write `report_so_far.md` and `summary_so_far.json` over the jobs of the run
    /// this command would continue that have finished (while it runs, too; simnav and uav).
    #[arg(long, conflicts_with_all = ["fresh", "force", "checkpoint_minutes", "stop_after_minutes", "stop_at_step"])]
    #[serde(default)]
    pub report_so_far: bool,
}

/// Minutes between a job's checkpoints when `--checkpoint-minutes` is not given.
pub const DEFAULT_CHECKPOINT_MINUTES: f64 = 30.0;

fn parse_minutes(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(m) if m.is_finite() && (0.0..=1e6).contains(&m) => Ok(m),
        _ => Err(format!("`{s}`: expected minutes, a number in [0, 1000000]")),
    }
}

impl RunArgs {
    /// The size the flags ask for.
    pub fn size(&self) -> Size {
        if self.tiny {
            Size::Tiny
        } else if self.quick {
            Size::Quick
        } else if self.full {
            Size::Full
        } else {
            Size::Default
        }
    }

    /// The seeds to run: `first_seed .. first_seed + n`, `n` from `--seeds` or `default_count`.
    pub fn seed_list(&self, default_count: u64) -> Vec<u64> {
        let n = self.seeds.unwrap_or(default_count);
        (self.first_seed..self.first_seed + n).collect()
    }

    /// Whether to draw progress bars.
    pub fn progress(&self) -> bool {
        !self.no_progress
    }

    /// The checkpoint of a job in `dir` as the flags ask (`started`: when the command started,
    /// from which `--stop-after-minutes` counts).
    pub fn job_checkpoint(
        &self,
        dir: &jobs::JobDir,
        started: std::time::Instant,
    ) -> job_checkpoint::JobCheckpoint {
        use job_checkpoint::StopAt;
        let stop = match (self.stop_at_step, self.stop_after_minutes) {
            (Some(s), _) => Some(StopAt::Step(s)),
            (None, Some(m)) => Some(StopAt::Time(started + std::time::Duration::from_secs_f64(m * 60.0))),
            (None, None) => None,
        };
        let every_s = self.checkpoint_minutes.unwrap_or(DEFAULT_CHECKPOINT_MINUTES) * 60.0;
        job_checkpoint::JobCheckpoint::in_dir(&dir.path, &dir.fingerprint, every_s, stop)
    }

    /// Refuse the checkpoint flags and `--report-so-far` in a study whose jobs do not checkpoint
    /// mid-job (they take minutes; a stopped run redoes only its unfinished jobs).
    pub fn refuse_job_checkpoints(&self, study: &str) -> anyhow::Result<()> {
        let given = [
            ("--checkpoint-minutes", self.checkpoint_minutes.is_some()),
            ("--stop-after-minutes", self.stop_after_minutes.is_some()),
            ("--stop-at-step", self.stop_at_step.is_some()),
            ("--report-so-far", self.report_so_far),
        ];
        if let Some((flag, _)) = given.iter().find(|(_, g)| *g) {
            anyhow::bail!(
                "{flag}: {study}'s jobs do not checkpoint mid-job (only simnav's and uav's do); a stopped {study} run redoes its unfinished jobs"
            );
        }
        Ok(())
    }

    /// The folder of the run this command would continue (`--out`, or the newest unfinished one
    /// with this plan), for `--report-so-far`: it must hold a run of `name` with `plan` (without
    /// its thread count, as [`RunArgs::open_study_folder`] writes it). The folder is not locked.
    pub fn existing_study_folder(&self, name: &str, plan: &impl serde::Serialize) -> anyhow::Result<PathBuf> {
        use anyhow::Context;
        let mut plan_json = serde_json::to_value(plan).context("serialising the plan")?;
        if let Some(o) = plan_json.as_object_mut() {
            o.remove("threads");
        }
        let out = self.out_dir(name, &plan_json);
        if !crate::results::holds_run_of(&out, name, &plan_json) {
            anyhow::bail!(
                "--report-so-far: no run of {name} ({} size) with this plan at {}; start it with the same command without --report-so-far",
                self.size().as_str(),
                out.display()
            );
        }
        Ok(out)
    }

    /// The output folder: `--out`, or [`crate::results::default_out`] under the workspace (the
    /// newest unfinished folder of this size and `plan`, or a new timestamped one; `--fresh`: new).
    pub fn out_dir(&self, name: &str, plan: &serde_json::Value) -> PathBuf {
        self.out.clone().unwrap_or_else(|| {
            crate::results::default_out(
                &crate::results::workspace_root(),
                name,
                self.size().as_str(),
                plan,
                self.fresh,
            )
        })
    }

    /// Open the run folder of a study's run: the plan it holds is `plan` without its thread count
    /// (threads do not change the numbers), and the provenance written beside it says the size,
    /// seeds, git state, start time, thread count, command line and the full `args`.
    pub fn open_study_folder(
        &self,
        name: &str,
        plan: &impl serde::Serialize,
        threads: usize,
        args: &impl serde::Serialize,
    ) -> anyhow::Result<crate::results::RunFolder> {
        use anyhow::Context;
        let mut plan_json = serde_json::to_value(plan).context("serialising the plan")?;
        if let Some(o) = plan_json.as_object_mut() {
            o.remove("threads");
        }
        let provenance = serde_json::json!({
            "size": plan_json.get("size"),
            "seeds": plan_json.get("seeds"),
            "git_describe": crate::results::git_describe(),
            "machine": crate::results::machine(),
            "started_utc": crate::results::now_stamp(),
            "threads": if threads > 0 { threads } else { rayon::current_num_threads() },
            "command": std::env::args().collect::<Vec<_>>(),
            "args": args,
        });
        self.open_folder(name, &plan_json, &provenance)
    }

    /// Open the run folder of experiment `name` for `plan` ([`crate::results::RunFolder::open`]).
    pub fn open_folder(
        &self,
        name: &str,
        plan: &serde_json::Value,
        provenance: &serde_json::Value,
    ) -> anyhow::Result<crate::results::RunFolder> {
        crate::results::RunFolder::open(&self.out_dir(name, plan), name, plan, provenance, self.force)
    }
}

/// Parse a study's arguments (`argv` without the experiment's name) with clap; errors and
/// `--help` come back as a [`clap::Error`] inside the `anyhow::Error` (the runner prints and exits).
pub fn parse_args<A: clap::Args>(name: &str, argv: &[String]) -> anyhow::Result<A> {
    use clap::{CommandFactory, FromArgMatches, Parser};
    #[derive(Parser)]
    struct Cli<A: clap::Args> {
        #[command(flatten)]
        args: A,
    }
    // A negative number is a value (so `--seeds -1` is refused naming `--seeds`, not as an
    // unknown argument `-1`).
    let cmd = Cli::<A>::command()
        .name(name.to_string())
        .bin_name(format!("cargo xtask experiment {name}"))
        .mut_args(|a| {
            let takes_value = a.get_action().takes_values();
            a.allow_negative_numbers(takes_value)
        });
    let m = cmd.try_get_matches_from(std::iter::once(name.to_string()).chain(argv.iter().cloned()))?;
    Ok(Cli::<A>::from_arg_matches(&m)?.args)
}
