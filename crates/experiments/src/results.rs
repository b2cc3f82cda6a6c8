//! Result folders, run ids, atomic file writes and the provenance written into `config.json`.
//!
//! Every command that writes results (both experiments and `train`) goes through one discipline,
//! [`RunFolder::open`]:
//!
//! - a folder holds one plan: `config.json` (`{"experiment", "plan", ...provenance}`) is written
//!   first; reopening compares `experiment` and `plan` (provenance such as the time, the command or
//!   the thread count is not compared). The same plan resumes; another plan (or another
//!   experiment's folder) is refused with the first differing keys of both, unless `force`, which
//!   moves the old folder aside to `<out>.replaced-<UTC stamp>` and starts afresh;
//! - `.lock` (created with `create_new`, holding the pid) refuses a second concurrent run, naming
//!   the folder and the pid; a lock whose process is gone is taken over. Whether a process is alive
//!   is read from `/proc/<pid>` on Linux and from `ps -p <pid>` on other Unix systems; elsewhere a
//!   lock is always taken as live (the refusal names the file to delete);
//! - stale temporary files of a killed run (`*.tmp*`) are removed on opening;
//! - `complete.json`, written last and atomically ([`RunFolder::complete`]), says the run finished.

use anyhow::{Context, Result, anyhow, bail};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// The file that says a run finished.
pub const COMPLETE: &str = "complete.json";
/// The lock file of a run in progress.
pub const LOCK: &str = ".lock";

/// An open run folder: locked for this process until dropped.
#[derive(Debug)]
pub struct RunFolder {
    dir: PathBuf,
    /// The folder already held this plan (a resumed run).
    pub resumed: bool,
}

/// `value` after a round trip through JSON text (what a stored copy looks like when read back).
fn normalised(value: &Value) -> Value {
    serde_json::from_str(&value.to_string()).unwrap_or_else(|_| value.clone())
}

/// Dotted paths of the leaves where `a` and `b` differ (at most `max`), with both values.
pub fn first_differences(a: &Value, b: &Value, max: usize) -> Vec<(String, String, String)> {
    fn walk(
        p: &str,
        a: Option<&Value>,
        b: Option<&Value>,
        out: &mut Vec<(String, String, String)>,
        max: usize,
    ) {
        if out.len() >= max || a == b {
            return;
        }
        let show = |v: Option<&Value>| v.map_or("(absent)".to_string(), Value::to_string);
        let key = |k: &str| if p.is_empty() { k.to_string() } else { format!("{p}.{k}") };
        match (a, b) {
            (Some(Value::Object(x)), Some(Value::Object(y))) => {
                let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
                keys.sort();
                keys.dedup();
                for k in keys {
                    walk(&key(k), x.get(k), y.get(k), out, max);
                }
            }
            (Some(Value::Array(x)), Some(Value::Array(y))) if x.len() == y.len() => {
                for (i, (u, v)) in x.iter().zip(y).enumerate() {
                    walk(&key(&i.to_string()), Some(u), Some(v), out, max);
                }
            }
            _ => {
                out.push((if p.is_empty() { "(top level)".into() } else { p.to_string() }, show(a), show(b)))
            }
        }
    }
    let mut out = Vec::new();
    walk("", Some(a), Some(b), &mut out, max);
    out
}

/// Whether process `pid` is alive. Linux: `/proc/<pid>` exists and is not a zombie (a killed
/// process whose parent died too stays a zombie until init reaps it). Other Unix systems (no
/// `/proc`): `ps -p <pid>` succeeds (POSIX; it sees every user's processes). Elsewhere (Windows) the
/// process is assumed alive, so a stale lock is never taken over there: the refusal names the lock
/// file to delete by hand. A pid reused by an unrelated process after a crash also reads as alive
/// (the same message applies).
fn pid_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    if Path::new("/proc/self").exists() {
        return match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
            // `pid (comm) S ...`: the state follows the last `)` (comm may hold spaces and parens).
            Ok(stat) => !matches!(
                stat.rsplit_once(')').and_then(|(_, r)| r.trim_start().chars().next()),
                Some('Z' | 'X')
            ),
            Err(_) => Path::new(&format!("/proc/{pid}")).exists(),
        };
    }
    if cfg!(unix) {
        return std::process::Command::new("ps")
            .args(["-p", &pid.to_string()])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status()
            .map_or(true, |s| s.success());
    }
    true
}

/// Take `dir/.lock` for this process, taking over a lock whose process is gone.
fn take_lock(dir: &Path) -> Result<()> {
    let lock = dir.join(LOCK);
    for _ in 0..3 {
        match std::fs::OpenOptions::new().write(true).create_new(true).open(&lock) {
            Ok(mut f) => {
                use std::io::Write;
                write!(f, "{}", std::process::id()).with_context(|| format!("writing {}", lock.display()))?;
                return Ok(());
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let text = std::fs::read_to_string(&lock).unwrap_or_default();
                match text.trim().parse::<u32>() {
                    Ok(pid) if pid_alive(pid) => bail!(
                        "{} is in use by another run (process {pid}, lock file {}); wait for it to finish, \
                         or pass another --out (if process {pid} is not such a run, delete the lock file)",
                        dir.display(),
                        lock.display()
                    ),
                    // A stale lock (its process is gone) or a torn one: take it over.
                    _ => {
                        std::fs::remove_file(&lock).ok();
                    }
                }
            }
            Err(e) => return Err(e).with_context(|| format!("creating the lock file {}", lock.display())),
        }
    }
    Err(anyhow!("{}: cannot take the lock file {}", dir.display(), lock.display()))
}

/// Remove temporary files (`*.tmp*`, as the atomic writes name them) under `dir`, recursively.
fn remove_stale_tmp(dir: &Path) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(()) };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            remove_stale_tmp(&p)?;
        } else if name.starts_with('.') && name.contains(".tmp") {
            std::fs::remove_file(&p).with_context(|| format!("removing the stale {}", p.display()))?;
        }
    }
    Ok(())
}

/// Whether a folder holds nothing a run wrote (no entries, or only a lock and temporary files).
fn is_blank(dir: &Path) -> bool {
    std::fs::read_dir(dir).map_or(true, |es| {
        es.flatten().all(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n == LOCK || (n.starts_with('.') && n.contains(".tmp"))
        })
    })
}

/// A run continued by code other than the one that started it: say so (each job's
/// `complete.json` records its own `git_describe`, and the long studies' reports list them).
fn warn_of_other_code(cfg_path: &Path, provenance: &Value) {
    let started = std::fs::read_to_string(cfg_path)
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .and_then(|c| c.get("git_describe").and_then(Value::as_str).map(str::to_string));
    let now = provenance.get("git_describe").and_then(Value::as_str);
    if let (Some(started), Some(now)) = (started, now)
        && started != now
    {
        tracing::warn!(
            "continuing {}, started at git {started}, with git {now}: its finished jobs are reused as they are, so the run mixes the two (sound only if nothing between them changed a number)",
            cfg_path.parent().unwrap_or(cfg_path).display()
        );
    }
}

impl RunFolder {
    /// Open `out` for a run of `experiment` with the resolved `plan` (see the module doc).
    /// `provenance` (time, command, git, threads) is written next to the plan but not compared.
    pub fn open(
        out: &Path,
        experiment: &str,
        plan: &Value,
        provenance: &Value,
        force: bool,
    ) -> Result<RunFolder> {
        let plan = normalised(plan);
        std::fs::create_dir_all(out)
            .with_context(|| format!("creating the output folder {}", out.display()))?;
        take_lock(out)?;
        let mut folder = RunFolder { dir: out.to_path_buf(), resumed: false };
        let cfg_path = out.join("config.json");
        let conflict = if cfg_path.exists() {
            let old: Value = std::fs::read_to_string(&cfg_path)
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())
                .unwrap_or(Value::Null);
            let (old_exp, old_plan) = (old.get("experiment").cloned(), old.get("plan").cloned());
            if old_exp.as_ref().and_then(Value::as_str) != Some(experiment) {
                Some(format!(
                    "{} holds a run of {}, not of {experiment}",
                    out.display(),
                    old_exp
                        .map_or("an unknown experiment (no readable config.json)".into(), |e| e.to_string())
                ))
            } else if old_plan.as_ref() != Some(&plan) {
                let d = first_differences(old_plan.as_ref().unwrap_or(&Value::Null), &plan, 5);
                let list: Vec<String> = d
                    .iter()
                    .map(|(k, a, b)| format!("  {k}: {a} (in the folder) vs {b} (this run)"))
                    .collect();
                Some(format!(
                    "{} holds another plan of {experiment}; the first differing keys:\n{}",
                    out.display(),
                    list.join("\n")
                ))
            } else {
                None
            }
        } else if !is_blank(out) {
            Some(format!("{} is not empty and holds no config.json of a run", out.display()))
        } else {
            None
        };
        match (conflict, force) {
            (None, _) => {
                folder.resumed = cfg_path.exists();
                if folder.resumed {
                    warn_of_other_code(&cfg_path, provenance);
                }
            }
            (Some(msg), false) => {
                folder.release();
                bail!(
                    "{msg}\nrefusing to mix two plans in one folder: pass another --out, or --force to move the old folder aside and start afresh"
                );
            }
            (Some(_), true) => folder.move_aside()?,
        }
        remove_stale_tmp(out)?;
        if !folder.resumed {
            let mut cfg = serde_json::json!({"experiment": experiment, "plan": plan});
            if let (Some(c), Value::Object(p)) = (cfg.as_object_mut(), provenance) {
                for (k, v) in p {
                    c.entry(k.clone()).or_insert_with(|| v.clone());
                }
            }
            write_json(&cfg_path, &cfg)?;
        }
        Ok(folder)
    }

    /// Move this folder aside to `<out>.replaced-<UTC stamp>` and recreate it empty (locked).
    fn move_aside(&mut self) -> Result<()> {
        let out = self.dir.clone();
        let aside = aside_path(&out);
        self.release();
        std::fs::rename(&out, &aside)
            .with_context(|| format!("moving {} aside to {}", out.display(), aside.display()))?;
        eprintln!("--force: moved the old {} aside to {}", out.display(), aside.display());
        std::fs::create_dir_all(&out)
            .with_context(|| format!("creating the output folder {}", out.display()))?;
        take_lock(&out)?;
        self.resumed = false;
        Ok(())
    }

    /// Start over although the folder holds the same plan: move it aside (as `--force` does for
    /// another plan) and open it afresh.
    pub fn replace(mut self, experiment: &str, plan: &Value, provenance: &Value) -> Result<RunFolder> {
        self.move_aside()?;
        let dir = self.dir.clone();
        drop(self);
        RunFolder::open(&dir, experiment, plan, provenance, false)
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Whether the folder's run finished (`complete.json` exists).
    pub fn is_complete(&self) -> bool {
        self.dir.join(COMPLETE).exists()
    }

    /// Mark the run finished: `complete.json` (with `info` and the time), written last, atomically.
    pub fn complete(&self, info: &Value) -> Result<()> {
        // the whole report replaces a partial one
        for name in [SO_FAR_REPORT, SO_FAR_SUMMARY] {
            let p = self.dir.join(name);
            if p.exists() {
                std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
            }
        }
        let mut v = serde_json::json!({"finished_utc": now_stamp()});
        if let (Some(o), Value::Object(i)) = (v.as_object_mut(), info) {
            o.extend(i.clone());
        }
        write_json(&self.dir.join(COMPLETE), &v)
    }

    /// Drop the completion marker (a resumed run that redoes work).
    pub fn incomplete(&self) -> Result<()> {
        let p = self.dir.join(COMPLETE);
        if p.exists() {
            std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
        }
        Ok(())
    }

    fn release(&mut self) {
        let lock = self.dir.join(LOCK);
        if std::fs::read_to_string(&lock).ok().and_then(|t| t.trim().parse::<u32>().ok())
            == Some(std::process::id())
        {
            std::fs::remove_file(&lock).ok();
        }
    }
}

impl Drop for RunFolder {
    fn drop(&mut self) {
        self.release();
    }
}

/// `<out>.replaced-<UTC stamp>` (with a counter if taken).
fn aside_path(out: &Path) -> PathBuf {
    let base = format!("{}.replaced-{}", out.display(), now_stamp());
    let mut p = PathBuf::from(&base);
    let mut n = 1;
    while p.exists() {
        p = PathBuf::from(format!("{base}-{n}"));
        n += 1;
    }
    p
}

/// The default folder of an experiment: the newest `results/<name>/<name>__<size>__*` without
/// `complete.json` whose plan equals `plan` (resuming it), else a new timestamped one; `fresh`
/// always gives a new one.
pub fn default_out(root: &Path, name: &str, size: &str, plan: &Value, fresh: bool) -> PathBuf {
    let parent = root.join("results").join(name);
    let prefix = format!("{name}__{size}__");
    let new = parent.join(format!("{prefix}{}", now_stamp()));
    if fresh {
        return new;
    }
    newest_unfinished(&parent, &prefix, name, plan).unwrap_or(new)
}

/// The newest folder `parent/<prefix>*` (by name: the names end in a UTC stamp) without
/// `complete.json` whose `config.json` holds a run of `experiment` with `plan`; folders moved
/// aside by `--force` are skipped.
pub fn newest_unfinished(parent: &Path, prefix: &str, experiment: &str, plan: &Value) -> Option<PathBuf> {
    let plan = normalised(plan);
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(parent)
        .map(|es| {
            es.flatten()
                .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
                .filter(|e| !e.file_name().to_string_lossy().contains(".replaced-"))
                .map(|e| e.path())
                .filter(|p| p.is_dir())
                .collect()
        })
        .unwrap_or_default();
    dirs.sort();
    dirs.into_iter().rev().find(|d| !d.join(COMPLETE).exists() && holds_run_of(d, experiment, &plan))
}

/// Whether `dir/config.json` holds a run of `experiment` with `plan`.
pub fn holds_run_of(dir: &Path, experiment: &str, plan: &Value) -> bool {
    let plan = normalised(plan);
    std::fs::read_to_string(dir.join("config.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .is_some_and(|c| {
            c.get("experiment").and_then(Value::as_str) == Some(experiment) && c.get("plan") == Some(&plan)
        })
}

/// `--report-so-far`'s files in a run folder (removed when the run completes).
pub const SO_FAR_REPORT: &str = "report_so_far.md";
/// See [`SO_FAR_REPORT`].
pub const SO_FAR_SUMMARY: &str = "summary_so_far.json";

/// Write `bytes` to `path` atomically: rl-core's [`rl_core::checkpoint::write_atomic`] (a synced
/// temporary file in the same folder, renamed; removed again when anything fails).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    rl_core::checkpoint::write_atomic(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// Serialise `value` as pretty JSON into `path`, atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).context("serialising JSON")?;
    write_atomic(path, text.as_bytes())
}

/// UTC time as `YYYYMMDDTHHMMSSZ` (for run ids) from seconds since the Unix epoch.
pub fn utc_stamp(unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let rem = unix_s % 86_400;
    let (y, m, d) = civil_from_days(days);
    format!("{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z", rem / 3600, (rem / 60) % 60, rem % 60)
}

/// Now, as [`utc_stamp`].
pub fn now_stamp() -> String {
    utc_stamp(SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0))
}

/// Days since 1970-01-01 → (year, month, day), proleptic Gregorian (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// CleanRL-style run name: `{env}__{algo}__{seed}__{time}`.
pub fn run_name(env: &str, algo: &str, seed: u64) -> String {
    format!("{env}__{algo}__{seed}__{}", now_stamp())
}

/// `git describe --always --dirty --tags` of the sources this binary was compiled from (recorded
/// by the build script; `"unknown"` when built outside a git checkout): every run's `config.json`,
/// summary and every job's `complete.json` carry it.
pub fn git_describe() -> String {
    env!("VISION_AVOID_GIT_DESCRIBE").to_string()
}

/// What a job's `complete.json` without `git_describe` counts as in [`jobs_git_describe`] (a
/// job finished before it was recorded).
pub const GIT_NOT_RECORDED: &str = "not recorded";

/// How many of the finished jobs under `run_dir/jobs/` each `git_describe` (from their
/// `complete.json`) trained: a run continued over several sittings may hold jobs of several
/// commits, which is only sound where the code between them changed no number.
pub fn jobs_git_describe(run_dir: &Path) -> std::collections::BTreeMap<String, usize> {
    jobs_count_by(run_dir, |v| v.get("git_describe").and_then(Value::as_str).map(str::to_string))
}

/// How many of the finished jobs under `run_dir/jobs/` ran at each SIMD level (from the `machine`
/// of their `complete.json`, [`machine`]): a run continued on other machines may mix levels, and
/// kernels of different levels need not agree bit for bit.
pub fn jobs_simd(run_dir: &Path) -> std::collections::BTreeMap<String, usize> {
    jobs_count_by(run_dir, |v| v.pointer("/machine/simd").and_then(Value::as_str).map(str::to_string))
}

/// Count the finished jobs under `run_dir/jobs/` by what `field` reads from their `complete.json`
/// ([`GIT_NOT_RECORDED`] where it reads nothing).
fn jobs_count_by(
    run_dir: &Path,
    field: impl Fn(&Value) -> Option<String>,
) -> std::collections::BTreeMap<String, usize> {
    let mut n = std::collections::BTreeMap::new();
    let Ok(rd) = std::fs::read_dir(run_dir.join("jobs")) else { return n };
    for e in rd.flatten() {
        let Ok(text) = std::fs::read_to_string(e.path().join(crate::jobs::COMPLETE)) else { continue };
        let v: Value = serde_json::from_str(&text).unwrap_or(Value::Null);
        let g = field(&v).unwrap_or_else(|| GIT_NOT_RECORDED.to_string());
        *n.entry(g).or_insert(0) += 1;
    }
    n
}

/// The machine this process runs on, as every job's `complete.json` and every run's
/// `config.json` record it: `{"cpu": <the first "model name" of /proc/cpuinfo, or "unknown">,
/// "simd": <the SIMD level the kernels run at>, "cores": <available parallelism>}`.
pub fn machine() -> Value {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".to_string());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0);
    serde_json::json!({"cpu": cpu, "simd": simd::level().as_str(), "cores": cores})
}

/// Add to a long study's `summary` what every such summary carries: the experiment `name`, the
/// `size`, the wall time, the run's `git`, the finished jobs' code in `out` ([`jobs_git_describe`])
/// and the file names of `figs`. Returns the git line for the report's header ([`git_with_jobs`]).
pub fn stamp_summary(
    summary: &mut Value,
    (name, size): (&str, &str),
    wall_s: f64,
    git: &str,
    out: &Path,
    figs: &[PathBuf],
) -> String {
    let jobs_git = jobs_git_describe(out);
    summary["experiment"] = Value::from(name);
    summary["size"] = Value::from(size);
    summary["wall_s"] = Value::from(wall_s);
    summary["git_describe"] = Value::from(git);
    summary["jobs_git_describe"] = serde_json::json!(jobs_git);
    summary["jobs_simd"] = serde_json::json!(jobs_simd(out));
    summary["figures"] = figs
        .iter()
        .filter_map(|p| p.file_name())
        .map(|n| Value::from(n.to_string_lossy().into_owned()))
        .collect();
    git_with_jobs(git, &jobs_git)
}

/// The end of a long run (simnav, uav), whose finished jobs of earlier sittings are reused: this
/// sitting's wall time and the training time of all the run's jobs (`jobs_train_s`, summed over
/// the jobs; each job trains on one thread, beside the others on their own cores).
#[derive(Debug, Clone, Copy)]
pub struct LongRunTiming {
    pub wall_s: f64,
    pub jobs: usize,
    pub reused: usize,
    pub jobs_train_s: f64,
}

impl LongRunTiming {
    /// The run started at `t0` with `jobs` jobs, `reused` of them from earlier sittings, whose
    /// training seconds are `train_s`.
    pub fn since(
        t0: std::time::Instant,
        jobs: usize,
        reused: usize,
        train_s: impl Iterator<Item = f64>,
    ) -> Self {
        LongRunTiming { wall_s: t0.elapsed().as_secs_f64(), jobs, reused, jobs_train_s: train_s.sum() }
    }

    /// The timing the report's header and the printed table give.
    pub fn line(&self) -> String {
        let (wall_s, reused, jobs, train_s) = (self.wall_s, self.reused, self.jobs, self.jobs_train_s);
        if reused == 0 {
            format!("wall time {wall_s:.1} s; the jobs' training {train_s:.0} s in all")
        } else {
            format!(
                "wall time {wall_s:.1} s in the last sitting, which reused {reused} of the {jobs} jobs from \
                 earlier ones; the jobs' training {train_s:.0} s in all"
            )
        }
    }

    /// Finish the run of study `name` at `size` in `folder`: `summary.json` (stamped by
    /// [`stamp_summary`], with `jobs_train_s`), `report.md` from `report_md(timing line, git line)`,
    /// then `complete.json`.
    pub fn finish(
        &self,
        folder: &RunFolder,
        (name, size): (&str, &str),
        git: &str,
        figs: &[PathBuf],
        mut summary: Value,
        report_md: impl FnOnce(&str, &str) -> String,
    ) -> Result<()> {
        let out = folder.dir();
        let git_line = stamp_summary(&mut summary, (name, size), self.wall_s, git, out, figs);
        summary["jobs_train_s"] = Value::from(self.jobs_train_s);
        write_json(&out.join("summary.json"), &summary)?;
        write_atomic(&out.join("report.md"), report_md(&self.line(), &git_line).as_bytes())?;
        folder
            .complete(&serde_json::json!({"experiment": name, "jobs": self.jobs, "jobs_reused": self.reused,
            "wall_s": self.wall_s, "jobs_train_s": self.jobs_train_s}))
    }
}

/// The run's `git` as a report's header gives it: alone when every finished job in `jobs`
/// ([`jobs_git_describe`]) was trained at `git`, else with the count of each, e.g.
/// `6e25d72; jobs trained at 821dc53 (3), 6e25d72 (2), not recorded (8)`.
pub fn git_with_jobs(git: &str, jobs: &std::collections::BTreeMap<String, usize>) -> String {
    if jobs.keys().all(|g| g == git) {
        return git.to_string();
    }
    let list: Vec<String> = jobs.iter().map(|(g, n)| format!("{g} ({n})")).collect();
    format!("{git}; jobs trained at {}", list.join(", "))
}

/// The workspace root (two levels above this crate's manifest).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).ancestors().nth(2).map(PathBuf::from).unwrap_or_else(|| ".".into())
}

/// Resolve a path relative to the workspace root (absolute paths pass through).
pub fn asset_path(rel: &str) -> PathBuf {
    let p = Path::new(rel);
    if p.is_absolute() { p.to_path_buf() } else { workspace_root().join(p) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamp_matches_known_dates() {
        assert_eq!(utc_stamp(0), "19700101T000000Z");
        // 2000-02-29 12:34:56 UTC = 951827696
        assert_eq!(utc_stamp(951_827_696), "20000229T123456Z");
        // 2026-12-13 02:53:27 UTC = 1797130407
        assert_eq!(utc_stamp(1_797_130_407), "20261213T025327Z");
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() {
        let dir = std::env::temp_dir().join(format!("bench-atomic-{}", std::process::id()));
        let f = dir.join("a.json");
        write_atomic(&f, b"one").unwrap();
        write_atomic(&f, b"two").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"two");
        let n = std::fs::read_dir(&dir).unwrap().count();
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(n, 1);
    }

    fn tmp(label: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("results-{label}-{}", std::process::id()));
        std::fs::remove_dir_all(&d).ok();
        d
    }

    #[test]
    fn a_folder_holds_one_plan() {
        let d = tmp("one-plan");
        let a = serde_json::json!({"steps": 100, "lr": 0.001});
        let b = serde_json::json!({"steps": 200, "lr": 0.001});
        let f = RunFolder::open(&d, "x", &a, &Value::Null, false).unwrap();
        assert!(!f.resumed);
        drop(f);
        assert!(RunFolder::open(&d, "x", &a, &Value::Null, false).unwrap().resumed);
        let e = RunFolder::open(&d, "x", &b, &Value::Null, false).unwrap_err().to_string();
        assert!(
            e.contains("steps: 100 (in the folder) vs 200 (this run)")
                && e.contains(&d.display().to_string()),
            "{e}"
        );
        let e = RunFolder::open(&d, "y", &a, &Value::Null, false).unwrap_err().to_string();
        assert!(e.contains("not of y"), "{e}");
        std::fs::write(d.join("mine.txt"), "saved").unwrap();
        let f = RunFolder::open(&d, "x", &b, &Value::Null, true).unwrap();
        assert!(!f.resumed);
        drop(f);
        let parent = d.parent().unwrap();
        let stem = d.file_name().unwrap().to_string_lossy().into_owned();
        let aside: Vec<PathBuf> = std::fs::read_dir(parent)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with(&format!("{stem}.replaced-")))
            .collect();
        assert_eq!(aside.len(), 1);
        assert_eq!(std::fs::read_to_string(aside[0].join("mine.txt")).unwrap(), "saved");
        std::fs::remove_dir_all(&aside[0]).ok();
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn the_lock_refuses_a_live_run_and_takes_over_a_stale_one() {
        let d = tmp("lock");
        let p = Value::Null;
        let f = RunFolder::open(&d, "x", &p, &Value::Null, false).unwrap();
        let e = RunFolder::open(&d, "x", &p, &Value::Null, false).unwrap_err().to_string();
        assert!(e.contains("in use by another run"), "{e}");
        drop(f);
        assert!(!d.join(LOCK).exists());
        // A pid that cannot be alive (above the kernel's maximum).
        std::fs::write(d.join(LOCK), "4294967295").unwrap();
        std::fs::write(d.join(".x.json.tmp123"), "torn").unwrap();
        let f = RunFolder::open(&d, "x", &p, &Value::Null, false).unwrap();
        assert!(!d.join(".x.json.tmp123").exists(), "stale temporary files are removed");
        drop(f);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn the_default_folder_resumes_the_newest_unfinished_matching_run() {
        let root = tmp("default");
        let plan = serde_json::json!({"n": 1});
        let a = root.join("results/e/e__tiny__20260101T000000Z");
        let b = root.join("results/e/e__tiny__20260102T000000Z");
        for d in [&a, &b] {
            drop(RunFolder::open(d, "e", &plan, &Value::Null, false).unwrap());
        }
        assert_eq!(default_out(&root, "e", "tiny", &plan, false), b);
        RunFolder::open(&b, "e", &plan, &Value::Null, false).unwrap().complete(&Value::Null).unwrap();
        assert_eq!(default_out(&root, "e", "tiny", &plan, false), a);
        let other = default_out(&root, "e", "tiny", &serde_json::json!({"n": 2}), false);
        assert!(other != a && other != b);
        assert!(default_out(&root, "e", "tiny", &plan, true) != a);
        std::fs::remove_dir_all(&root).ok();
    }
}
