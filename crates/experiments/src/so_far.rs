//! `--report-so-far`: the report of a long run over the jobs that have finished, while it runs
//! or between its sittings. Nothing is trained and the run folder's lock is not taken; the two
//! files ([`SO_FAR_REPORT`], [`SO_FAR_SUMMARY`]) are written atomically beside the jobs and
//! removed when the run completes (its whole report replaces them).

use crate::RunArgs;
use crate::jobs::{JobPlan, JobStore};
use crate::results::{SO_FAR_REPORT, SO_FAR_SUMMARY, write_atomic, write_json};
use anyhow::Result;
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::{Value, json};
use std::path::PathBuf;

/// The finished jobs of the run a command would continue.
#[derive(Debug)]
pub struct SoFar<R> {
    /// The experiment's name.
    pub name: String,
    /// The size's name (`quick`, `default`, `full`).
    pub size: String,
    /// The run folder.
    pub out: PathBuf,
    /// The finished jobs' results, in the plan's order.
    pub done: Vec<R>,
    /// How many jobs the plan has.
    pub jobs: usize,
    /// Training seconds of the finished jobs together.
    pub train_s: f64,
}

impl<R: Serialize + DeserializeOwned + Send + Clone> SoFar<R> {
    /// Load the finished jobs of `jobs` (named by `key`) in the folder of the run of `name` with
    /// `plan` that `run` points at; an error when there is no such run or no job has finished.
    pub fn load<J: Sync>(
        run: &RunArgs,
        name: &str,
        plan: &impl Serialize,
        jobs: Vec<J>,
        key: impl Fn(&J) -> Value,
        train_s: impl Fn(&R) -> f64,
    ) -> Result<SoFar<R>> {
        let out = run.existing_study_folder(name, plan)?;
        let store = JobStore::new(&out);
        let pool = JobPlan::<_, R>::load(&store, jobs, key);
        let done: Vec<R> = pool.finished().into_iter().cloned().collect();
        if done.is_empty() {
            anyhow::bail!(
                "--report-so-far: none of the {} jobs in {} has finished yet",
                pool.len(),
                out.display()
            );
        }
        let train_s = done.iter().map(train_s).sum();
        Ok(SoFar {
            name: name.into(),
            size: run.size().as_str().into(),
            out,
            done,
            jobs: pool.len(),
            train_s,
        })
    }

    /// What the report says in place of a whole run's wall time.
    pub fn timing(&self) -> String {
        format!(
            "**so far: {} of {} jobs finished** ({:.0} s of training between them; the table holds only \
             these, so a cell may rest on fewer seeds than the plan's)",
            self.done.len(),
            self.jobs,
            self.train_s
        )
    }

    /// The report header's git: `git`, with the finished jobs' code when it differs
    /// ([`crate::results::git_with_jobs`]).
    pub fn git_line(&self, git: &str) -> String {
        crate::results::git_with_jobs(git, &crate::results::jobs_git_describe(&self.out))
    }

    /// Write the study's `summary` (with the experiment, size, `git`, the finished jobs' `git` and
    /// the counts added) and report `md`, then print `table`.
    pub fn write(&self, mut summary: Value, md: &str, table: &str, git: &str) -> Result<()> {
        summary["experiment"] = json!(self.name);
        summary["size"] = json!(self.size);
        summary["git_describe"] = json!(git);
        summary["jobs_git_describe"] = json!(crate::results::jobs_git_describe(&self.out));
        summary["jobs_simd"] = json!(crate::results::jobs_simd(&self.out));
        summary["jobs"] = json!(self.jobs);
        summary["jobs_finished"] = json!(self.done.len());
        summary["train_s_finished"] = json!(self.train_s);
        write_json(&self.out.join(SO_FAR_SUMMARY), &summary)?;
        write_atomic(&self.out.join(SO_FAR_REPORT), md.as_bytes())?;
        println!(
            "{table}{} of {} jobs finished; {SO_FAR_REPORT} in {}",
            self.done.len(),
            self.jobs,
            self.out.display()
        );
        Ok(())
    }
}
