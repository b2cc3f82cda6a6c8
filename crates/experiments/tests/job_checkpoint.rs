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
