//! Sweeps: any experiment over a grid of settings and seeds, on this machine (a pool of worker
//! processes) or as one Slurm array job; resumable, nothing lost. See `docs/SWEEPS.md`.
//!
//! - [`file`]: the sweep file (TOML) and the inline `--set key=v1,v2` form;
//! - [`plan`]: keys and values checked against the experiment, the grid expanded into jobs named
//!   by a content hash of (experiment, resolved config, seed);
//! - [`local`] and [`slurm`]: the two executors; each job runs as `runner sweep-job <job folder>`
//!   ([`run_job`]) in its own process;
//! - [`status`] and [`report`]: what stands where, and the tables and plots over seeds.
//!
//! The sweep folder (`results/<experiment>/<name>/` unless `--out`) follows the results
//! discipline ([`crate::results::RunFolder`]: `config.json` first holding the plan, `.lock`,
//! `complete.json` last); its jobs live in the job store ([`crate::jobs`]): `jobs/<hash>/job.json`
//! first, the job's run folder `jobs/<hash>/run/`, `complete.json` last (or `failed.json`).

pub mod file;
pub mod local;
pub mod plan;
pub mod report;
pub mod slurm;
pub mod status;

use crate::jobs::{self, JobState, JobStore};
use crate::results::{RunFolder, git_describe, now_stamp, write_json};
use anyhow::{Context, Result, anyhow, bail};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use file::SweepFile;
pub use plan::Plan;

/// The `experiment` a sweep folder's `config.json` names.
pub const FOLDER_KIND: &str = "sweep";
/// The sweep's description next to `config.json`: the plan, cells and jobs (for status, report).
pub const SWEEP_JSON: &str = "sweep.json";

/// Where jobs run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Executor {
    /// A pool of worker processes on this machine.
    #[default]
    Local,
    /// One Slurm array job (`sbatch`); needs a filesystem shared with the compute nodes.
    Slurm,
}

/// Slurm's flags, passed through to `sbatch`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SlurmOptions {
    /// Slurm partition (`sbatch --partition`).
    #[arg(long)]
    pub partition: Option<String>,
    /// Slurm account (`sbatch --account`).
    #[arg(long)]
    pub account: Option<String>,
    /// Time limit per array task (`sbatch --time`, e.g. 1:00:00).
    #[arg(long)]
    pub time: Option<String>,
    /// Memory per array task (`sbatch --mem`, e.g. 4G).
    #[arg(long)]
    pub mem: Option<String>,
    /// CPUs per array task (`sbatch --cpus-per-task`; default 1).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=1024))]
    pub cpus_per_task: u64,
    /// Submit and return at once; follow later with `sweep status DIR`, rerun to resume.
    #[arg(long)]
    pub no_wait: bool,
}

/// How a sweep runs.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    pub executor: Executor,
    /// Worker processes (local) or array tasks at once (Slurm's `%K`); default: one per core
    /// (local), unlimited (Slurm).
    pub jobs: Option<usize>,
    pub out: Option<PathBuf>,
    /// Run again the jobs that failed before (else they are kept as failed and reported).
    pub retry_failed: bool,
    /// Into a folder holding another sweep: move it aside.
    pub force: bool,
    pub progress: bool,
    pub slurm: SlurmOptions,
    /// The `runner` binary that runs `sweep-job` (normally this very binary).
    pub runner: PathBuf,
}

/// What a sweep ended with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    pub out: PathBuf,
    pub jobs: usize,
    pub reused: usize,
    pub complete: usize,
    pub failed: usize,
    /// Neither finished nor failed (`--no-wait`, or lost).
    pub unfinished: usize,
}

/// The folder of a sweep: `out`, or `results/<experiment>/<name>/` under the workspace.
pub fn sweep_dir(file: &SweepFile, out: Option<&Path>) -> PathBuf {
    out.map(Path::to_path_buf).unwrap_or_else(|| {
        crate::results::workspace_root().join("results").join(&file.experiment).join(&file.name)
    })
}

/// Run (or resume) a sweep: check it all, open and lock its folder, skip finished jobs, run the
/// rest with the executor, then write the report and, when every job finished, `complete.json`.
pub fn run_sweep(file: SweepFile, opts: &SweepOptions) -> Result<Outcome> {
    let t0 = Instant::now();
    let plan = Plan::new(file)?;
    let out = sweep_dir(&plan.file, opts.out.as_deref());
    slurm::refuse_if_active(&out)?;
    let provenance = json!({
        "git_describe": git_describe(),
        "started_utc": now_stamp(),
        "command": std::env::args().collect::<Vec<_>>(),
    });
    let folder = RunFolder::open(&out, FOLDER_KIND, &plan.folder_plan(), &provenance, opts.force)?;
    folder.incomplete()?;
    write_json(&out.join(SWEEP_JSON), &plan.sweep_json())?;
    let store = JobStore::new(&out);
    let mut todo = Vec::new();
    let (mut reused, mut kept_failed) = (0, 0);
    for (i, j) in plan.jobs.iter().enumerate() {
        match store.state(&j.key) {
            JobState::Complete => reused += 1,
            JobState::Failed if !opts.retry_failed => kept_failed += 1,
            _ => todo.push(i),
        }
    }
    eprintln!(
        "sweep {} of {}: {} jobs ({} cells × {} seeds), {reused} reused, {kept_failed} failed before{}, {} to run; {}",
        plan.file.name,
        plan.file.experiment,
        plan.jobs.len(),
        plan.cells.len(),
        plan.file.seeds.len(),
        if kept_failed > 0 { " (kept: pass --retry-failed to run them again)" } else { "" },
        todo.len(),
        out.display()
    );
    // job.json first, for every job about to run.
    for &i in &todo {
        let j = &plan.jobs[i];
        let cell: serde_json::Map<String, Value> = plan.cells[j.cell].settings.iter().cloned().collect();
        store.begin(&j.key, &json!({"cell": cell, "hash": j.hash}))?;
    }
    let todo_jobs: Vec<&plan::Job> = todo.iter().map(|&i| &plan.jobs[i]).collect();
    match opts.executor {
        Executor::Local => {
            let workers = opts.jobs.unwrap_or_else(default_workers).max(1);
            local::run_local(&opts.runner, &out, &todo_jobs, workers, opts.progress)?;
        }
        Executor::Slurm => {
            // The folder lock is this process's; the array tasks write only inside their job folders.
            slurm::run_slurm(&opts.runner, &out, &plan, &todo_jobs, opts)?;
        }
    }
    let (mut complete, mut failed, mut unfinished) = (0, 0, 0);
    for j in &plan.jobs {
        match store.state(&j.key) {
            JobState::Complete => complete += 1,
            JobState::Failed => failed += 1,
            _ => unfinished += 1,
        }
    }
    if complete > 0 {
        report::write_report(&out)?;
    }
    let outcome = Outcome { out: out.clone(), jobs: plan.jobs.len(), reused, complete, failed, unfinished };
    if complete == plan.jobs.len() {
        folder.complete(&json!({
            "experiment": plan.file.experiment,
            "jobs": plan.jobs.len(),
            "jobs_reused": reused,
            "failed": 0,
            "wall_s": t0.elapsed().as_secs_f64(),
        }))?;
    }
    eprintln!(
        "sweep {}: {complete} of {} jobs finished ({reused} reused), {failed} failed, {unfinished} unfinished; {:.1} s; {}",
        plan.file.name,
        plan.jobs.len(),
        t0.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(outcome)
}

/// One worker per core.
pub fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Set by the local executor for its workers: the pool's process id. A worker whose parent is no
/// longer that process (the pool was killed) stops at once instead of running on as an orphan.
pub const PARENT_ENV: &str = "VISION_AVOID_SWEEP_POOL";

/// `runner sweep-job <job folder>`: run one job from its `job.json` into `<job folder>/run/`,
/// then write `complete.json` (last). A job already complete is left as it is.
pub fn run_job(dir: &Path) -> Result<()> {
    let key = jobs::read_key(dir).ok_or_else(|| {
        anyhow!("{}: no readable job.json (a job folder holds job.json, written first)", dir.display())
    })?;
    let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let hash = jobs::hash_key(&key);
    if name != hash {
        bail!("{}: job.json hashes to {hash}, not to the folder's name", dir.display());
    }
    if dir.join(jobs::COMPLETE).exists() {
        eprintln!("{}: already complete", dir.display());
        return Ok(());
    }
    let exp =
        key["experiment"].as_str().ok_or_else(|| anyhow!("{}: job.json has no experiment", dir.display()))?;
    let checkpoints = crate::registry::checkpoints_mid_job(exp);
    watch_parent(checkpoints);
    if checkpoints {
        // (a batch system's SIGTERM at the time limit leaves the running job's checkpoint, so
        // `--retry-failed` continues it)
        crate::job_checkpoint::stop_on_signals()
            .context("installing the SIGINT/SIGTERM handlers that checkpoint the running job")?;
    }
    let failed = dir.join(jobs::FAILED);
    if failed.exists() {
        std::fs::remove_file(&failed).with_context(|| format!("removing {}", failed.display()))?;
    }
    let seed = key["seed"].as_u64().ok_or_else(|| anyhow!("{}: job.json has no seed", dir.display()))?;
    let t = Instant::now();
    crate::registry::run_config(exp, &key["config"], seed, &dir.join("run"))
        .with_context(|| format!("sweep job {hash} ({exp}, seed {seed})"))?;
    jobs::mark_complete(dir, &json!({"run_s": t.elapsed().as_secs_f64()}))
}

/// Under the local executor: end this process when the pool that started it is gone — at once,
/// or, for a job that checkpoints mid-job (`checkpoints`), once its running training has written
/// its checkpoint ([`crate::job_checkpoint::request_stop`]; a job past its training finishes).
fn watch_parent(checkpoints: bool) {
    #[cfg(unix)]
    if let Some(pool) = std::env::var(PARENT_ENV).ok().and_then(|p| p.parse::<u32>().ok()) {
        std::thread::spawn(move || {
            loop {
                if std::os::unix::process::parent_id() != pool {
                    if checkpoints {
                        eprintln!(
                            "sweep job: the worker pool (process {pool}) is gone; stopping once the running job has written its checkpoint"
                        );
                        crate::job_checkpoint::request_stop();
                        return;
                    }
                    eprintln!("sweep job: the worker pool (process {pool}) is gone; stopping");
                    std::process::exit(137);
                }
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
        });
    }
}

/// The last `lines` lines of a file (at most 4 KiB of it).
pub fn tail(path: &Path, lines: usize) -> String {
    let Ok(bytes) = std::fs::read(path) else { return String::new() };
    let start = bytes.len().saturating_sub(4096);
    let text = String::from_utf8_lossy(&bytes[start..]).into_owned();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

/// Record the job in `dir` as failed: exit code (or signal), the tail of its `stderr.log`.
pub fn record_failure(dir: &Path, exit_code: Option<i32>, signal: Option<i32>, note: &str) -> Result<()> {
    jobs::mark_failed(
        dir,
        &json!({
            "exit_code": exit_code,
            "signal": signal,
            "note": note,
            "stderr_tail": tail(&dir.join("stderr.log"), 20),
        }),
    )
}

/// Read a sweep folder's `sweep.json` and `config.json` plan.
pub fn read_sweep(dir: &Path) -> Result<Value> {
    let p = dir.join(SWEEP_JSON);
    let text = std::fs::read_to_string(&p)
        .with_context(|| format!("{} is not a sweep folder: cannot read {}", dir.display(), p.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", p.display()))
}
