//! Checkpoints inside study jobs: a simnav and a UAV run stopped mid-training (every job writes
//! its checkpoint and stops), then run again, finish with the results of an uninterrupted run bit
//! for bit (timing fields aside), record where they continued, and leave no checkpoint behind.

use experiments::RunArgs;
use experiments::uav::Learner;
use experiments::{simnav, uav};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn tmp(label: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("experiments-jobckpt-{label}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

fn run_args(dir: &Path, stop_at_step: Option<u64>) -> RunArgs {
    RunArgs {
        tiny: true,
        seeds: Some(1),
        out: Some(dir.to_path_buf()),
        no_progress: true,
        stop_at_step,
        ..RunArgs::default()
    }
}

/// Every job folder's `result.json` by folder name, without its timing fields.
fn results(dir: &Path) -> Vec<(String, Value, Value)> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir.join("jobs")).unwrap().flatten() {
        let mut r: Value =
            serde_json::from_str(&std::fs::read_to_string(e.path().join("result.json")).unwrap()).unwrap();
        let o = r.as_object_mut().unwrap();
        let resumed = o.remove("resumed_at").unwrap_or(Value::Null);
        for k in ["train_s", "wall_s"] {
            assert!(o.remove(k).is_some(), "{k} in {}", e.path().display());
        }
        v.push((e.file_name().to_string_lossy().into_owned(), r, resumed));
    }
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

fn checkpoints(dir: &Path) -> usize {
    std::fs::read_dir(dir.join("jobs"))
        .map(|d| d.flatten().filter(|e| e.path().join("checkpoint.bin").exists()).count())
        .unwrap_or(0)
}

/// Run uninterrupted into one folder, stopped at `stop` then continued into another, and compare.
fn stopped_and_continued_equals_uninterrupted(
    label: &str,
    stop: u64,
    csvs: &[&str],
    run: impl Fn(RunArgs) -> anyhow::Result<()>,
) {
    let (a, b) = (tmp(&format!("{label}-whole")), tmp(&format!("{label}-split")));
    run(run_args(&a, None)).expect("the uninterrupted run");
    let e = run(run_args(&b, Some(stop))).expect_err("a run told to stop does not complete");
    let msg = format!("{e:#}");
    assert!(msg.contains(&format!("stopped at training step {stop} as asked")), "{msg}");
    let n_jobs = std::fs::read_dir(a.join("jobs")).unwrap().count();
    assert_eq!(checkpoints(&b), n_jobs, "every job left its checkpoint");
    assert!(!b.join("summary.json").exists(), "no summary before the jobs finish");
    run(run_args(&b, None)).expect("the continued run");
    assert_eq!(checkpoints(&b), 0, "finished jobs keep no checkpoint");
    let (ra, rb) = (results(&a), results(&b));
    assert_eq!(ra.len(), n_jobs);
    for ((na, va, resumed_a), (nb, vb, resumed_b)) in ra.iter().zip(&rb) {
        assert_eq!(na, nb, "the same jobs");
        let differ: Vec<&String> = va
            .as_object()
            .unwrap()
            .iter()
            .filter(|(k, x)| vb.get(k.as_str()) != Some(x))
            .map(|(k, _)| k)
            .collect();
        assert!(
            differ.is_empty(),
            "{label} job {na}: the continued job's result differs from the uninterrupted one in {differ:?}"
        );
        assert_eq!(*resumed_a, Value::Null, "an uninterrupted job records no continuation");
        assert_eq!(*resumed_b, serde_json::json!([stop]), "job {nb} continued at step {stop}");
    }
    for f in csvs {
        let (x, y) = (std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap());
        assert!(x == y, "{label}: {f} differs");
    }
    std::fs::remove_dir_all(&a).ok();
    std::fs::remove_dir_all(&b).ok();
}

#[test]
fn a_simnav_run_stopped_mid_job_continues_to_the_same_results() {
    stopped_and_continued_equals_uninterrupted(
        "simnav",
        150,
        &["train_episodes.csv", "td_loss.csv", "test_episodes.csv"],
        |run| simnav::run(&simnav::Args { run, ..simnav::Args::default() }),
    );
}

#[test]
fn a_uav_run_stopped_mid_job_continues_to_the_same_results() {
    // DRQN: the recurrent agent's windows and the rapier flight replayed from the episode log
    for learner in [Learner::Drqn, Learner::Dueling] {
        stopped_and_continued_equals_uninterrupted(
            &format!("uav-{learner:?}"),
            17,
            &["train_episodes.csv", "td_loss.csv"],
            |run| uav::run(&uav::Args { run, learners: Some(vec![learner]), ..uav::Args::default() }),
        );
    }
}

#[test]
fn a_checkpoint_of_another_job_is_refused() {
    let d = tmp("foreign");
    let args = |stop| simnav::Args { run: run_args(&d, stop), ..simnav::Args::default() };
    simnav::run(&args(Some(100))).expect_err("stopped");
    // swap two jobs' checkpoints: each now belongs to the other job
    let dirs: Vec<PathBuf> = std::fs::read_dir(d.join("jobs")).unwrap().flatten().map(|e| e.path()).collect();
    assert!(dirs.len() >= 2, "{dirs:?}");
    let (x, y) = (dirs[0].join("checkpoint.bin"), dirs[1].join("checkpoint.bin"));
    let t = d.join("swap.bin");
    std::fs::rename(&x, &t).unwrap();
    std::fs::rename(&y, &x).unwrap();
    std::fs::rename(&t, &y).unwrap();
    let e = simnav::run(&args(None)).expect_err("a foreign checkpoint");
    let msg = format!("{e:#}");
    assert!(msg.contains("continuing the job from") && msg.contains("different configuration"), "{msg}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn studies_without_mid_job_checkpoints_refuse_the_flags() {
    let d = tmp("refused");
    let run = RunArgs { stop_after_minutes: Some(5.0), ..run_args(&d, None) };
    let e = experiments::q_vs_dqn::run(&experiments::q_vs_dqn::Args {
        run: run.clone(),
        ..experiments::q_vs_dqn::Args::default()
    })
    .expect_err("q-vs-dqn refuses --stop-after-minutes");
    assert!(
        format!("{e:#}").contains("--stop-after-minutes: q-vs-dqn's jobs do not checkpoint mid-job"),
        "{e:#}"
    );
    let e = experiments::robobo::run(&experiments::robobo::Args {
        run: RunArgs { checkpoint_minutes: Some(1.0), ..run_args(&d, None) },
        ..experiments::robobo::Args::default()
    })
    .expect_err("robobo refuses --checkpoint-minutes");
    assert!(format!("{e:#}").contains("--checkpoint-minutes: robobo's jobs"), "{e:#}");
    let e = experiments::brabo::run(&experiments::brabo::Args {
        run: RunArgs { report_so_far: true, ..run_args(&d, None) },
        ..experiments::brabo::Args::default()
    })
    .expect_err("brabo refuses --report-so-far");
    assert!(format!("{e:#}").contains("--report-so-far: brabo's jobs"), "{e:#}");
    assert!(!d.exists(), "nothing was written");
    // the registry's list of the studies that checkpoint mid-job (the runner stops those on a
    // signal with their checkpoints) is the list of those that take the flags
    use experiments::registry::{EXPERIMENTS, Status};
    for name in EXPERIMENTS.iter().filter(|e| matches!(e.status, Status::Runs)).map(|e| e.name) {
        let argv: Vec<String> =
            ["--tiny", "--report-so-far", "--out", d.to_str().unwrap()].map(String::from).into();
        let e = experiments::registry::run(name, &argv).expect_err("nothing to report on");
        let refused = format!("{e:#}").contains("do not checkpoint mid-job");
        assert_eq!(refused, !experiments::registry::checkpoints_mid_job(name), "{name}: {e:#}");
    }
    assert!(!d.exists(), "nothing was written");
}

#[test]
fn jobs_reached_after_the_stop_time_do_not_start() {
    let d = tmp("late");
    let run = RunArgs { stop_after_minutes: Some(0.0), ..run_args(&d, None) };
    let e = simnav::run(&simnav::Args { run, ..simnav::Args::default() }).expect_err("past its stop time");
    assert!(format!("{e:#}").contains("not started: the run's stop time"), "{e:#}");
    assert_eq!(checkpoints(&d), 0, "no job wrote a checkpoint");
    std::fs::remove_dir_all(&d).ok();
}

/// The folder of a job whose `job.json` spec satisfies `pick`.
fn job_dir_where(dir: &Path, pick: impl Fn(&Value) -> bool) -> PathBuf {
    let mut dirs: Vec<PathBuf> =
        std::fs::read_dir(dir.join("jobs")).unwrap().flatten().map(|e| e.path()).collect();
    dirs.sort();
    dirs.into_iter()
        .find(|p| {
            let j: Value =
                serde_json::from_str(&std::fs::read_to_string(p.join("job.json")).unwrap()).unwrap();
            pick(&j["key"]["spec"])
        })
        .expect("a job of that kind")
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

#[test]
fn a_long_run_reports_its_finished_jobs_so_far() {
    let d = tmp("so-far");
    let args = |stop, so_far| simnav::Args {
        run: RunArgs { report_so_far: so_far, ..run_args(&d, stop) },
        ..simnav::Args::default()
    };
    let e = simnav::run(&args(None, true)).expect_err("nothing to report on");
    assert!(format!("{e:#}").contains("--report-so-far: no run of simnav"), "{e:#}");

    simnav::run(&args(Some(60), false)).expect_err("stopped");
    let e = simnav::run(&args(None, true)).expect_err("no job finished");
    assert!(format!("{e:#}").contains("none of the 5 jobs"), "{e:#}");
    assert!(!d.join("report_so_far.md").exists());

    simnav::run(&args(None, false)).expect("the continued run");
    let whole = read_json(&d.join("summary.json"));
    let git = experiments::results::git_describe();
    assert_eq!(
        whole["jobs_git_describe"],
        serde_json::json!({ git.as_str(): 5 }),
        "each job records its code"
    );
    let level = simd::level().as_str();
    assert_eq!(whole["jobs_simd"], serde_json::json!({ level: 5 }), "and the SIMD level it ran at");
    // take back one γ-sweep job (not in Table 3.1) and the run's completion
    let sweep_job = job_dir_where(&d, |s| s["both_maps"] == Value::Bool(false));
    std::fs::remove_file(sweep_job.join("complete.json")).unwrap();
    std::fs::remove_file(d.join("complete.json")).unwrap();
    // and one finished job's record of its code (as jobs finished before it was recorded)
    let table_job = job_dir_where(&d, |s| s["both_maps"] == Value::Bool(true));
    let mut done = read_json(&table_job.join("complete.json"));
    assert_eq!(done.as_object_mut().unwrap().remove("git_describe"), Some(Value::String(git.clone())));
    assert_eq!(done["machine"]["simd"], Value::from(level));
    assert!(done["machine"]["cpu"].as_str().is_some_and(|c| !c.is_empty()), "{done}");
    done.as_object_mut().unwrap().remove("machine");
    std::fs::write(table_job.join("complete.json"), done.to_string()).unwrap();
    let jobs_before: Vec<_> =
        std::fs::read_dir(d.join("jobs")).unwrap().flatten().map(|e| e.path()).collect();

    simnav::run(&args(None, true)).expect("a report of the finished jobs");
    let so_far = read_json(&d.join("summary_so_far.json"));
    assert_eq!((so_far["jobs"].as_u64(), so_far["jobs_finished"].as_u64()), (Some(5), Some(4)));
    assert_eq!(so_far["table"], whole["table"], "Table 3.1's jobs all finished: the same table");
    let gamma_rows = |s: &Value| s["gamma_sweep"]["rows"].as_array().unwrap().clone();
    let (rows_whole, rows_so_far) = (gamma_rows(&whole), gamma_rows(&so_far));
    assert_eq!(rows_whole.len(), rows_so_far.len());
    let changed = rows_whole.iter().zip(&rows_so_far).filter(|(a, b)| a != b).count();
    assert_eq!(changed, 1, "only the γ row of the unfinished job changes: {rows_so_far:?}");
    let md = std::fs::read_to_string(d.join("report_so_far.md")).unwrap();
    assert!(md.contains("so far: 4 of 5 jobs finished"), "{md}");
    assert_eq!(so_far["jobs_git_describe"], serde_json::json!({ git.as_str(): 3, "not recorded": 1 }));
    assert_eq!(so_far["jobs_simd"], serde_json::json!({ level: 3, "not recorded": 1 }));
    assert!(md.contains(&format!("(git {git}; jobs trained at {git} (3), not recorded (1))")), "{md}");
    assert!(!d.join("complete.json").exists(), "a report so far does not complete the run");
    let jobs_after: Vec<_> = std::fs::read_dir(d.join("jobs")).unwrap().flatten().map(|e| e.path()).collect();
    assert_eq!(jobs_before, jobs_after, "and trains nothing");
    assert!(!sweep_job.join("complete.json").exists());

    simnav::run(&args(None, false)).expect("the run finished");
    assert!(d.join("complete.json").exists());
    assert!(
        !d.join("report_so_far.md").exists() && !d.join("summary_so_far.json").exists(),
        "the whole report replaces the partial one"
    );
    assert_eq!(read_json(&d.join("summary.json"))["table"], whole["table"]);
    std::fs::remove_dir_all(&d).ok();
}
