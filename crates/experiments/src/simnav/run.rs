//! The study end to end: plan the jobs, run (or reuse) them in parallel, then write the summary,
//! CSV curves, figures and `report.md`, in a [`crate::results::RunFolder`] (one plan per folder,
//! finished jobs reused bit for bit, `complete.json` last).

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

const NAME: &str = "simnav";

/// The jobs of a plan: the Table 3.1 policies at `gamma` (tested in both worlds), then the
/// γ sweep of `sweep_policy` (tested in its own world; the sweep's γ equal to `gamma` is the Table
/// 3.1 job itself), then the plain-head variant if asked, each for every seed.
pub fn jobs(plan: &Plan) -> Vec<JobSpec> {
    let mut v = Vec::new();
    for &seed in &plan.seeds {
        for &policy in &plan.policies {
            v.push(JobSpec { policy, gamma: plan.gamma, dueling: true, seed, both_maps: true });
        }
        for &g in &plan.gamma_sweep {
            if g != plan.gamma {
                v.push(JobSpec {
                    policy: plan.sweep_policy,
                    gamma: g,
                    dueling: true,
                    seed,
                    both_maps: false,
                });
            }
        }
        if plan.plain_head
            && let Some(&g) = plan.gamma_sweep.first()
        {
            v.push(JobSpec { policy: plan.sweep_policy, gamma: g, dueling: false, seed, both_maps: false });
        }
    }
    v
}

/// What a job's result depends on: a rerun reuses it only when this matches.
fn fingerprint(plan: &Plan, spec: &JobSpec) -> Value {
    let mut p = serde_json::to_value(plan).unwrap_or(Value::Null);
    if let Some(o) = p.as_object_mut() {
        for k in ["seeds", "threads", "size", "gamma_sweep", "plain_head", "policies"] {
            o.remove(k);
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
        "simnav ({} size): {} jobs ({} seeds), {} reused from {}; {} training steps each, {} test episodes of {} steps per world",
        plan.size,
        n_jobs,
        plan.seeds.len(),
        reused,
        out.display(),
        plan.train_steps,
        plan.eval_episodes,
        plan.eval_steps
    );
    let jobs = pool.run_in(
        PoolParams { threads: plan.threads, progress: args.run.progress() },
        |s| job::job_steps(&plan, s),
        |s| s.key(),
        |&s, dir, progress| job::run_job(&plan, s, &args.run.job_checkpoint(dir, t0), progress),
    )?;

    let sum = report::Summary::of(&plan, &jobs);
    write_csvs(&out, &jobs)?;
    let figs = figures::all(&out, &plan, &jobs, &sum)?;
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
    let mut eps =
        String::from("job,policy,gamma,dueling,seed,episode,end_step,steps,total_reward,collided\n");
    let mut loss = String::from("job,step,td_loss,q_mean\n");
    let mut test =
        String::from("job,policy,gamma,dueling,seed,map,episode,steps,total_reward,struck,block\n");
    for j in jobs {
        let s = &j.spec;
        let head = format!("{},{},{},{},{}", s.key(), s.policy.key(), s.gamma, s.dueling, s.seed);
        for (n, e) in j.episodes.iter().enumerate() {
            eps +=
                &format!("{head},{n},{},{},{},{}\n", e.end_step, e.steps, e.total_reward, e.collided as u8);
        }
        for r in &j.loss {
            loss += &format!("{},{},{},{}\n", s.key(), r.step, r.td_loss, r.q_mean);
        }
        for t in &j.tests {
            for (e, (r, l)) in t.returns.iter().zip(&t.lengths).enumerate() {
                // struck: wall, obstacle, or empty (the episode ran its steps); block: Generic only
                let end = t.ends.get(e);
                let struck = end.and_then(|x| x.struck).map_or("", |x| x.key());
                let block = end.and_then(|x| x.block).map_or(String::new(), |b| b.to_string());
                test += &format!("{head},{},{e},{l},{r},{struck},{block}\n", t.map.key());
            }
            let p = out.join("routes").join(format!("{}_{}_ep0.csv", s.key(), t.map.key()));
            write_atomic(&p, t.route.to_csv().as_bytes())?;
        }
    }
    write_atomic(&out.join("train_episodes.csv"), eps.as_bytes())?;
    write_atomic(&out.join("td_loss.csv"), loss.as_bytes())?;
    write_atomic(&out.join("test_episodes.csv"), test.as_bytes())?;
    Ok(())
}
