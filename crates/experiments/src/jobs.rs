//! The one job store every multi-job command uses: the studies' own seeds × learners (q-vs-dqn),
//! their training table (brabo) and the sweeps' grid cells × seeds.
//!
//! A job is named by a content hash of its key (a JSON value saying everything its result depends
//! on): FNV-1a 64 ([`rl_core::checkpoint::fnv1a64`]) of the key's canonical JSON text (serde_json's
//! sorted object keys, no whitespace), printed as 16 hex digits. Its folder `jobs/<hash>/` holds
//!
//! - `job.json` (`{"key": ...}`), written first;
//! - the job's result files (`result.json` for a study's own jobs; a whole run folder `run/` for a
//!   sweep's), each written atomically (temporary file + rename);
//! - `complete.json`, written last: only then does the job count as finished (with the time and
//!   the `git_describe` of the code that finished it). A job that failed has `failed.json`
//!   instead (exit code, the tail of its stderr).
//!
//! "N reused" means everywhere: N jobs whose `complete.json` existed, with the same key, when
//! the command started.
//!
//! [`JobPlan`] is the one loop the studies share over their own jobs: load the finished ones,
//! run the rest in parallel (rayon, one job per task, an optional fixed thread count) under one
//! progress bar of environment steps, save each result the moment it finishes, and hand back the
//! results in the plan's order.

use crate::results::{now_stamp, write_json};
use anyhow::{Context, Result};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// The file written first in a job folder.
pub const JOB: &str = "job.json";
/// The file written last: the job finished.
pub const COMPLETE: &str = "complete.json";
/// A failed job's record (exit code, stderr tail).
pub const FAILED: &str = "failed.json";
/// A study job's result.
pub const RESULT: &str = "result.json";

/// `value` after a round trip through JSON text (what a stored copy reads back as: an f32 field
/// printed and parsed is a different f64 than the one in memory).
pub fn normalised(value: &Value) -> Value {
    serde_json::from_str(&value.to_string()).unwrap_or_else(|_| value.clone())
}

/// The content hash naming a job: FNV-1a 64 of the key's canonical JSON text, 16 hex digits.
pub fn hash_key(key: &Value) -> String {
    format!("{:016x}", rl_core::checkpoint::fnv1a64(normalised(key).to_string().as_bytes()))
}

/// Where a job stands on disk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    /// No folder, or a folder whose `job.json` holds another key.
    Absent,
    /// Started (`job.json`) but neither finished nor recorded as failed: running or interrupted.
    Unfinished,
    /// `failed.json`.
    Failed,
    /// `complete.json`.
    Complete,
}

/// A folder of jobs (`<run folder>/jobs`).
#[derive(Debug, Clone)]
pub struct JobStore {
    root: PathBuf,
}

impl JobStore {
    /// The store of a run folder: `<folder>/jobs`.
    pub fn new(folder: &Path) -> JobStore {
        JobStore { root: folder.join("jobs") }
    }

    /// The `jobs` folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The folder of the job with `key`.
    pub fn dir(&self, key: &Value) -> PathBuf {
        self.root.join(hash_key(key))
    }

    /// Where the job with `key` stands (`job.json` must hold the same key).
    pub fn state(&self, key: &Value) -> JobState {
        state_of(&self.dir(key), Some(key))
    }

    /// Whether the job with `key` finished.
    pub fn is_complete(&self, key: &Value) -> bool {
        self.state(key) == JobState::Complete
    }

    /// Start the job with `key`: create its folder, drop an old completion or failure record and
    /// write `job.json` (with `extra` fields beside the key). Returns the folder.
    pub fn begin(&self, key: &Value, extra: &Value) -> Result<PathBuf> {
        let dir = self.dir(key);
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("creating the job folder {}", dir.display()))?;
        for f in [COMPLETE, FAILED] {
            let p = dir.join(f);
            if p.exists() {
                std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
            }
        }
        let mut job = json!({"key": normalised(key)});
        if let (Some(o), Value::Object(e)) = (job.as_object_mut(), extra) {
            for (k, v) in e {
                o.entry(k.clone()).or_insert_with(|| v.clone());
            }
        }
        write_json(&dir.join(JOB), &job)?;
        Ok(dir)
    }

    /// Mark the job finished (`complete.json` with `info` and the time), last and atomically.
    pub fn complete(&self, key: &Value, info: &Value) -> Result<()> {
        mark_complete(&self.dir(key), info)
    }

    /// A finished job's `result.json`, if the job with `key` is complete and the file reads as `T`.
    pub fn load<T: DeserializeOwned>(&self, key: &Value) -> Option<T> {
        if !self.is_complete(key) {
            return None;
        }
        let text = std::fs::read_to_string(self.dir(key).join(RESULT)).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Save a study job's `result` in one go: `job.json`, `result.json`, then `complete.json`.
    pub fn save<T: Serialize>(&self, key: &Value, result: &T) -> Result<()> {
        let dir = self.begin(key, &Value::Null)?;
        write_json(&dir.join(RESULT), result)?;
        self.complete(key, &Value::Null)
    }
}

/// A running job's folder and the hash of its key (what its checkpoint must belong to).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobDir {
    pub path: PathBuf,
    pub fingerprint: String,
}

/// A study's jobs against its store: each job is either finished (its result loaded from a
/// `complete.json`-marked folder with the same key) or still to run.
#[derive(Debug)]
pub struct JobPlan<'a, J, R> {
    store: &'a JobStore,
    jobs: Vec<J>,
    keys: Vec<Value>,
    done: Vec<Option<R>>,
}

/// How a [`JobPlan`] runs its jobs.
#[derive(Debug, Clone, Copy)]
pub struct PoolParams {
    /// Worker threads; 0 = rayon's global pool (one per core).
    pub threads: usize,
    /// Draw a progress bar of environment steps on stderr.
    pub progress: bool,
}

impl<'a, J: Sync, R: Serialize + DeserializeOwned + Send> JobPlan<'a, J, R> {
    /// The plan of `jobs`, each named by `key(job)`; finished ones are loaded now.
    pub fn load(store: &'a JobStore, jobs: Vec<J>, key: impl Fn(&J) -> Value) -> Self {
        let keys: Vec<Value> = jobs.iter().map(key).collect();
        let done = keys.iter().map(|k| store.load(k)).collect();
        JobPlan { store, jobs, keys, done }
    }

    /// The jobs, in the plan's order.
    pub fn jobs(&self) -> &[J] {
        &self.jobs
    }

    /// How many jobs the plan has.
    pub fn len(&self) -> usize {
        self.jobs.len()
    }

    /// Whether the plan has no jobs.
    pub fn is_empty(&self) -> bool {
        self.jobs.is_empty()
    }

    /// The finished jobs' results, in the plan's order.
    pub fn finished(&self) -> Vec<&R> {
        self.done.iter().flatten().collect()
    }

    /// How many were finished before this command started.
    pub fn reused(&self) -> usize {
        self.done.iter().filter(|d| d.is_some()).count()
    }

    /// Run every unfinished job in parallel: `run(job, progress)` adds its environment steps to
    /// `progress` as it goes (`steps(job)` is its total, for the bar); each result is saved
    /// (`result.json`, then `complete.json`) as soon as it is back. An error names the job by
    /// `label(job)`; the other jobs still finish and are saved first. Results come back in the
    /// plan's order.
    pub fn run(
        self,
        params: PoolParams,
        steps: impl Fn(&J) -> u64,
        label: impl Fn(&J) -> String + Sync,
        run: impl Fn(&J, &AtomicU64) -> Result<R> + Sync,
    ) -> Result<Vec<R>> {
        self.run_in(params, steps, label, |j, _dir, p| run(j, p))
    }

    /// [`JobPlan::run`], giving `run` the job's folder too (created, with `job.json`) for what a
    /// job keeps while it runs: its checkpoint ([`crate::job_checkpoint`]), removed once the
    /// job's result is saved.
    pub fn run_in(
        self,
        params: PoolParams,
        steps: impl Fn(&J) -> u64,
        label: impl Fn(&J) -> String + Sync,
        run: impl Fn(&J, &JobDir, &AtomicU64) -> Result<R> + Sync,
    ) -> Result<Vec<R>> {
        use rayon::prelude::*;
        let JobPlan { store, jobs, keys, mut done } = self;
        let todo: Vec<usize> = (0..jobs.len()).filter(|&i| done[i].is_none()).collect();
        let total: u64 = todo.iter().map(|&i| steps(&jobs[i])).sum();
        let progress = AtomicU64::new(0);
        let finished = AtomicBool::new(false);
        let results: Vec<(usize, Result<R>)> = std::thread::scope(|scope| {
            if params.progress && total > 0 {
                let (progress, finished) = (&progress, &finished);
                scope.spawn(move || {
                    let bar = indicatif::ProgressBar::new(total);
                    bar.set_style(
                        indicatif::ProgressStyle::with_template(
                            "{elapsed_precise} {bar:40} {pos}/{len} env steps ({per_sec}, eta {eta})",
                        )
                        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
                    );
                    while !finished.load(Ordering::Relaxed) {
                        bar.set_position(progress.load(Ordering::Relaxed).min(total));
                        std::thread::sleep(Duration::from_millis(250));
                    }
                    bar.finish_and_clear();
                });
            }
            let work = || {
                todo.par_iter()
                    .with_max_len(1)
                    .map(|&i| {
                        let res = store.begin(&keys[i], &Value::Null).and_then(|path| {
                            let dir = JobDir { path, fingerprint: hash_key(&keys[i]) };
                            let r = run(&jobs[i], &dir, &progress)?;
                            store.save(&keys[i], &r)?;
                            let ckpt = dir.path.join(crate::job_checkpoint::CHECKPOINT);
                            if ckpt.exists() {
                                std::fs::remove_file(&ckpt).with_context(|| {
                                    format!("removing the finished job's {}", ckpt.display())
                                })?;
                            }
                            Ok(r)
                        });
                        (i, res.with_context(|| format!("job {}", label(&jobs[i]))))
                    })
                    .collect::<Vec<_>>()
            };
            let r = if params.threads > 0 {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(params.threads)
                    .build()
                    .map(|pool| pool.install(work))
                    .map_err(|e| {
                        anyhow::anyhow!("--threads {}: cannot build the thread pool: {e}", params.threads)
                    })
            } else {
                Ok(work())
            };
            finished.store(true, Ordering::Relaxed);
            r
        })?;
        for (i, r) in results {
            done[i] = Some(r?);
        }
        done.into_iter()
            .zip(&jobs)
            .map(|(d, j)| d.ok_or_else(|| anyhow::anyhow!("job {} has no result", label(j))))
            .collect()
    }
}

/// Write `complete.json` (with `info`, the time and the `git_describe` of the code that ran it)
/// into the job folder `dir`.
pub fn mark_complete(dir: &Path, info: &Value) -> Result<()> {
    let mut v = json!({
        "finished_utc": now_stamp(),
        "git_describe": crate::results::git_describe(),
        "machine": crate::results::machine(),
    });
    if let (Some(o), Value::Object(i)) = (v.as_object_mut(), info) {
        o.extend(i.clone());
    }
    write_json(&dir.join(COMPLETE), &v)
}

/// Record the job in `dir` as failed: `failed.json` with `info` and the time.
pub fn mark_failed(dir: &Path, info: &Value) -> Result<()> {
    let mut v = json!({"failed_utc": now_stamp()});
    if let (Some(o), Value::Object(i)) = (v.as_object_mut(), info) {
        o.extend(i.clone());
    }
    write_json(&dir.join(FAILED), &v)
}

/// The key in a job folder's `job.json`, if readable.
pub fn read_key(dir: &Path) -> Option<Value> {
    let text = std::fs::read_to_string(dir.join(JOB)).ok()?;
    let v: Value = serde_json::from_str(&text).ok()?;
    v.get("key").cloned()
}

/// Where the job in folder `dir` stands; with `key`, a `job.json` holding another key is `Absent`.
pub fn state_of(dir: &Path, key: Option<&Value>) -> JobState {
    match (read_key(dir), key) {
        (None, _) => JobState::Absent,
        (Some(k), Some(want)) if k != normalised(want) => JobState::Absent,
        _ if dir.join(COMPLETE).exists() => JobState::Complete,
        _ if dir.join(FAILED).exists() => JobState::Failed,
        _ => JobState::Unfinished,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_counts_only_once_complete_and_only_for_its_key() {
        let d = std::env::temp_dir().join(format!("jobs-store-{}", std::process::id()));
        std::fs::remove_dir_all(&d).ok();
        let s = JobStore::new(&d);
        let k = json!({"seed": 1, "lr": 0.001f32});
        assert_eq!(s.state(&k), JobState::Absent);
        let dir = s.begin(&k, &json!({"label": "x"})).unwrap();
        assert_eq!(s.state(&k), JobState::Unfinished);
        assert!(s.load::<Value>(&k).is_none());
        mark_failed(&dir, &json!({"exit_code": 3})).unwrap();
        assert_eq!(s.state(&k), JobState::Failed);
        s.save(&k, &json!({"y": 2.5})).unwrap();
        assert_eq!(s.state(&k), JobState::Complete);
        assert!(!dir.join(FAILED).exists(), "a redone job drops its failure record");
        assert_eq!(s.load::<Value>(&k), Some(json!({"y": 2.5})));
        // Another key hashing elsewhere is absent; a folder holding another key is not this job.
        let k2 = json!({"seed": 2, "lr": 0.001f32});
        assert_eq!(s.state(&k2), JobState::Absent);
        assert_eq!(state_of(&dir, Some(&k2)), JobState::Absent);
        // The hash is of the canonical text: key order does not matter, values do.
        assert_eq!(hash_key(&json!({"a": 1, "b": 2})), hash_key(&json!({"b": 2, "a": 1})));
        assert_ne!(hash_key(&json!({"a": 1})), hash_key(&json!({"a": 2})));
        // The canonical text is compact JSON: `{"a":1}`, whose FNV-1a 64 is this (the published
        // offset basis and prime, by hand in Python).
        assert_eq!(hash_key(&json!({"a": 1})), "9c3e82dd6fcae8b1");
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_job_plan_runs_only_unfinished_jobs_and_returns_results_in_order() {
        let d = std::env::temp_dir().join(format!("jobs-plan-{}", std::process::id()));
        std::fs::remove_dir_all(&d).ok();
        let s = JobStore::new(&d);
        let key = |j: &u64| json!({"job": j});
        s.save(&key(&2), &200u64).unwrap();
        let ran = std::sync::Mutex::new(Vec::new());
        let plan = JobPlan::<u64, u64>::load(&s, vec![1, 2, 3, 4], key);
        assert_eq!((plan.len(), plan.reused()), (4, 1));
        let params = PoolParams { threads: 2, progress: false };
        let out = plan
            .run(
                params,
                |_| 1,
                |j| j.to_string(),
                |&j, p| {
                    p.fetch_add(1, Ordering::Relaxed);
                    ran.lock().unwrap().push(j);
                    Ok(j * 10)
                },
            )
            .unwrap();
        assert_eq!(out, vec![10, 200, 30, 40], "the stored job is loaded, not rerun");
        let mut ran = ran.into_inner().unwrap();
        ran.sort();
        assert_eq!(ran, vec![1, 3, 4]);
        // Everything is now stored; a failing job is named and does not lose the others.
        let plan = JobPlan::<u64, u64>::load(&s, vec![1, 2, 3, 4, 5, 6], key);
        assert_eq!(plan.reused(), 4);
        let err = plan
            .run(
                params,
                |_| 1,
                |j| format!("number {j}"),
                |&j, _| {
                    if j == 5 { Err(anyhow::anyhow!("boom")) } else { Ok(j * 10) }
                },
            )
            .unwrap_err();
        assert!(format!("{err:#}").contains("job number 5: boom"), "{err:#}");
        assert!(s.is_complete(&key(&6)), "the job beside the failing one was saved");
        std::fs::remove_dir_all(&d).ok();
    }
}
