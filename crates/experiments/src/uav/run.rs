//! The study end to end: plan the jobs, run (or reuse) them in parallel, then write the summary,
//! CSV curves, figures and `report.md`, in a [`crate::results::RunFolder`] (one plan per folder,
//! finished jobs reused bit for bit through [`JobStore`], `complete.json` last).

use super::config::{Args, Plan};
use super::figures;
use super::job::{self, JobResult, JobSpec};
use super::report;
use crate::jobs::{JobPlan, JobStore, PoolParams};
use crate::results::{LongRunTiming, git_describe, write_atomic};
use crate::so_far::SoFar;
use anyhow::Result;
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;

const NAME: &str = "uav";

/// The jobs of a plan: every learner for every seed.
pub fn jobs(plan: &Plan) -> Vec<JobSpec> {
    let mut v = Vec::new();
    for &seed in &plan.seeds {
        for &learner in &plan.learners {
            v.push(JobSpec { learner, seed });
        }
    }
    v
}

/// What a job's result depends on: a rerun reuses it only when this matches. The DRQN settings
/// are left out of the other learners' keys (they do not change them).
fn fingerprint(plan: &Plan, spec: &JobSpec) -> Value {
    let mut p = serde_json::to_value(plan).unwrap_or(Value::Null);
    if let Some(o) = p.as_object_mut() {
        for k in ["seeds", "threads", "size", "learners"] {
            o.remove(k);
        }
        if spec.learner != super::config::Learner::Drqn {
            o.remove("drqn_seq_len");
            o.remove("drqn_hidden");
        }
    }
    json!({"version": 1, "spec": spec, "plan": p})
}

/// Run the experiment.
pub fn run(args: &Args) -> Result<()> {
    let t0 = Instant::now();
    let plan = Plan::from_args(args)?;
    let git = git_describe();
    if args.run.report_so_far {
        return report_so_far(args, &plan, &git);
    }
    let folder = args.run.open_study_folder(NAME, &plan, plan.threads, args)?;
    folder.incomplete()?;
    let out = folder.dir().to_path_buf();
    let store = JobStore::new(&out);

    let pool = JobPlan::<_, JobResult>::load(&store, jobs(&plan), |s| fingerprint(&plan, s));
    let (n_jobs, reused) = (pool.len(), pool.reused());
    eprintln!(
        "uav ({} size): {} jobs ({} learners × {} seeds), {} reused from {}; {} training steps each, {} test flights per scene",
        plan.size,
        n_jobs,
        plan.learners.len(),
        plan.seeds.len(),
        reused,
        out.display(),
        plan.train_steps,
        plan.eval_episodes,
    );
    let jobs = pool.run_in(
        PoolParams { threads: plan.threads, progress: args.run.progress() },
        |_| job::job_steps(&plan),
        |s| s.key(),
        |&s, dir, progress| job::run_job(&plan, s, &args.run.job_checkpoint(dir, t0), progress),
    )?;

    let sum = report::Summary::of(&plan, &jobs);
    write_csvs(&out, &jobs)?;
    let figs = figures::all(&out, &plan, &jobs)?;
    let timing = LongRunTiming::since(t0, n_jobs, reused, jobs.iter().map(|j| j.train_s));
    timing.finish(&folder, (NAME, &plan.size), &git, &figs, sum.json(&plan), |t, g| {
        report::report_md(&plan, &sum, &figs, t, g)
    })?;
    println!("{}{}; results in {}", report::text_table(&plan, &sum), timing.line(), out.display());
    Ok(())
}

/// `--report-so-far`: the table of the run's finished jobs ([`crate::so_far`]).
fn report_so_far(args: &Args, plan: &Plan, git: &str) -> Result<()> {
    let so_far =
        SoFar::load(&args.run, NAME, plan, jobs(plan), |s| fingerprint(plan, s), |j: &JobResult| j.train_s)?;
    let sum = report::Summary::of(plan, &so_far.done);
    let md = report::report_md(plan, &sum, &[], &so_far.timing(), &so_far.git_line(git));
    so_far.write(sum.json(plan), &md, &report::text_table(plan, &sum), git)
}

fn write_csvs(out: &Path, jobs: &[JobResult]) -> Result<()> {
    let mut eps = String::from("job,learner,seed,episode,end_step,steps,total_reward,end\n");
    let mut loss = String::from("job,step,td_loss,q_mean\n");
    let mut test =
        String::from("job,learner,seed,scene,flight,steps,total_reward,reward_per_step,mean_q,end\n");
    for j in jobs {
        let s = &j.spec;
        let head = format!("{},{},{}", s.key(), s.learner.key(), s.seed);
        for (n, e) in j.episodes.iter().enumerate() {
            eps += &format!("{head},{n},{},{},{},{}\n", e.end_step, e.steps, e.total_reward, e.end.key());
        }
        for r in &j.loss {
            loss += &format!("{},{},{},{}\n", s.key(), r.step, r.td_loss, r.q_mean);
        }
        for t in &j.tests {
            for (k, f) in t.flights.iter().enumerate() {
                test += &format!(
                    "{head},{},{k},{},{},{},{},{}\n",
                    t.scene.key(),
                    f.steps,
                    f.total_reward,
                    f.reward_per_step,
                    f.mean_q,
                    f.end.key()
                );
            }
            let mut r = String::from("step,x,y,z,q,action\n");
            for (i, p) in t.route.iter().enumerate() {
                let q = p.q.map_or(String::new(), |q| q.to_string());
                r += &format!("{i},{},{},{},{q},{}\n", p.x, p.y, p.z, p.action);
            }
            let p = out.join("routes").join(format!("{}_{}_flight0.csv", s.key(), t.scene.key()));
            write_atomic(&p, r.as_bytes())?;
        }
    }
    write_atomic(&out.join("train_episodes.csv"), eps.as_bytes())?;
    write_atomic(&out.join("td_loss.csv"), loss.as_bytes())?;
    write_atomic(&out.join("test_flights.csv"), test.as_bytes())?;
    Ok(())
}
