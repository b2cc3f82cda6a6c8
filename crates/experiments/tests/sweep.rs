//! Sweeps end to end through the `runner` binary, as `cargo xtask sweep` runs it, on a tiny brabo
//! grid (seconds per job in a debug build):
//!
//! - the worker pool killed with SIGKILL midway and rerun gives a report identical, byte for
//!   byte, to an uninterrupted sweep's, every job's summary equal (timing fields aside), and no job
//!   folder half-written (a job with `complete.json` has every file; one without is redone);
//! - a failing job is recorded with its exit code and stderr tail while the others finish; a
//!   rerun skips finished jobs, keeps the failed one unless `--retry-failed`, and redoes a job whose
//!   completion marker is gone;
//! - a second sweep on a folder in use is refused by the lock; a sweep file with an unknown key,
//!   an empty axis or a value of the wrong type is refused before any job starts, naming the key.

use experiments::sweep::{Plan, SweepFile};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn tmp(label: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("experiments-sweep-{label}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn runner(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_runner"));
    c.args(args).env("RUST_LOG", "warn").stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

fn run(args: &[&str]) -> (bool, String) {
    let o = runner(args).output().expect("runner starts");
    (o.status.success(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn run_ok(args: &[&str]) -> String {
    let (ok, err) = run(args);
    assert!(ok, "runner {args:?} failed:\n{err}");
    err
}

fn read_json(p: &Path) -> Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `v` without wall-clock and machine fields (at any depth).
fn without_timing(mut v: Value) -> Value {
    fn strip(v: &mut Value) {
        match v {
            Value::Object(o) => {
                for k in ["wall_s", "timings_s", "train_s", "steps_per_s", "elapsed_s", "threads", "git"] {
                    o.remove(k);
                }
                o.values_mut().for_each(strip);
            }
            Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut v);
    v
}

/// A tiny brabo grid: 3 cells (the deep learners' training frequency) × 2 seeds.
const SWEEP: &str = r#"
experiment = "brabo"
name = "tiny-train-freq"
seeds = 2
metrics = ["results.q_learning.path_length_mm", "results.dqn.path_length_mm", "results.dqn.reaches_goal"]
[base]
tiny = true
no_tuning = true
[axes]
train_freq = [1, 2, 4]
"#;

fn write_sweep(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("grid.toml");
    std::fs::write(&p, text).expect("sweep file");
    p
}

fn plan_of(file: &Path) -> Plan {
    Plan::new(SweepFile::load(file).expect("sweep file")).expect("plan")
}

/// Every file under `dir`, relative, sorted.
fn files(dir: &Path) -> Vec<PathBuf> {
    fn walk(root: &Path, d: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out);
            } else if let Ok(r) = p.strip_prefix(root) {
                out.push(r.to_path_buf());
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

fn complete_jobs(out: &Path) -> usize {
    std::fs::read_dir(out.join("jobs"))
        .map(|es| es.flatten().filter(|e| e.path().join("complete.json").exists()).count())
        .unwrap_or(0)
}

/// A job folder with `complete.json` holds its whole run and no temporary file; with `settled`
/// (no sweep was killed since) no folder holds a temporary file.
fn assert_no_half_written_job(out: &Path, settled: bool) {
    for e in std::fs::read_dir(out.join("jobs")).expect("jobs/").flatten() {
        let d = e.path();
        let complete = d.join("complete.json").exists();
        for f in files(&d) {
            let name = f.file_name().unwrap_or_default().to_string_lossy().into_owned();
            let tmp = name.starts_with('.') && name.contains(".tmp");
            assert!(!(tmp && (complete || settled)), "{}: a temporary file {name}", d.display());
        }
        if complete {
            read_json(&d.join("job.json"));
            read_json(&d.join("complete.json"));
            read_json(&d.join("run/summary.json"));
            assert!(
                d.join("run/complete.json").exists(),
                "{}: complete without its run's marker",
                d.display()
            );
        }
    }
}

#[test]
fn a_killed_sweep_resumes_to_the_uninterrupted_report() {
    let root = tmp("kill");
    let file = write_sweep(&root, SWEEP);
    let f = file.to_string_lossy().into_owned();
    let (a, b) = (root.join("whole"), root.join("killed"));
    let (a_s, b_s) = (a.to_string_lossy().into_owned(), b.to_string_lossy().into_owned());
    let n = plan_of(&file).jobs.len();
    assert_eq!(n, 6);

    run_ok(&["sweep", &f, "--out", &a_s, "--jobs", "2", "--no-progress"]);
    assert_eq!(read_json(&a.join("complete.json"))["jobs_reused"], 0);

    // Start the same sweep in its own process group; SIGKILL the whole pool once a job finished.
    let mut child = {
        use std::os::unix::process::CommandExt;
        let mut c = runner(&["sweep", &f, "--out", &b_s, "--jobs", "2", "--no-progress"]);
        c.stderr(Stdio::null()).process_group(0);
        c.spawn().expect("runner starts")
    };
    let t0 = Instant::now();
    while complete_jobs(&b) == 0 {
        if let Ok(Some(st)) = child.try_wait() {
            panic!("the sweep ended ({st}) before it could be killed");
        }
        assert!(t0.elapsed() < Duration::from_secs(900), "no job finished");
        std::thread::sleep(Duration::from_millis(2));
    }
    let pgid = child.id().to_string();
    let k = Command::new("kill").args(["-KILL", "--", &format!("-{pgid}")]).status().expect("kill");
    assert!(k.success(), "kill -KILL -{pgid}");
    child.wait().ok();
    let finished = complete_jobs(&b);
    assert!(finished < n, "the killed sweep had not finished ({finished} of {n} jobs)");
    assert!(!b.join("complete.json").exists());
    assert_no_half_written_job(&b, false);

    let err = run_ok(&["sweep", &f, "--out", &b_s, "--jobs", "2", "--no-progress"]);
    let done = read_json(&b.join("complete.json"));
    let reused = done["jobs_reused"].as_u64().expect("jobs_reused") as usize;
    assert!(reused >= finished && reused < n, "reused {reused} of {n} after {finished} finished:\n{err}");
    assert_no_half_written_job(&b, true);

    // The reports are identical byte for byte; so is every job's summary, timing aside.
    let report_files = files(&a.join("report"));
    assert!(
        report_files.iter().any(|p| p.ends_with("report.md")) && report_files.len() >= 6,
        "{report_files:?}"
    );
    assert_eq!(report_files, files(&b.join("report")));
    for r in &report_files {
        let (x, y) = (
            std::fs::read(a.join("report").join(r)).unwrap(),
            std::fs::read(b.join("report").join(r)).unwrap(),
        );
        assert!(x == y, "report/{} differs between the uninterrupted and the resumed sweep", r.display());
    }
    for j in plan_of(&file).jobs {
        let s = |d: &Path| without_timing(read_json(&d.join("jobs").join(&j.hash).join("run/summary.json")));
        assert_eq!(s(&a), s(&b), "job {} differs", j.hash);
    }
    let md = std::fs::read_to_string(a.join("report/report.md")).unwrap();
    assert!(
        md.contains("## `results.dqn.path_length_mm`") && md.contains("| train_freq | n | mean ± 95 % |"),
        "{md}"
    );
    let csv = std::fs::read_to_string(a.join("report/results.dqn.path_length_mm.csv")).unwrap();
    assert_eq!(csv.lines().next(), Some("train_freq,n,mean,ci95_half_width"));
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(csv.lines().skip(1).all(|l| l.split(',').nth(1) == Some("2")), "two seeds per cell:\n{csv}");
    let png = std::fs::read(a.join("report/plots/results.dqn.path_length_mm__train_freq.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");

    // `sweep status` reads the folder.
    let o = runner(&["sweep", "status", &a_s]).stdout(Stdio::piped()).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("complete 6, failed 0"), "{text}");
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn faults_are_recorded_and_reruns_skip_keep_or_retry() {
    let root = tmp("faults");
    let file = write_sweep(&root, &SWEEP.replace("seeds = 2", "seeds = 1"));
    let f = file.to_string_lossy().into_owned();
    let out = root.join("out");
    let o = out.to_string_lossy().into_owned();
    let jobs = plan_of(&file).jobs;
    assert_eq!(jobs.len(), 3);
    run_ok(&["sweep", &f, "--out", &o, "--no-progress"]);
    let dir = |i: usize| out.join("jobs").join(&jobs[i].hash);
    // Jobs 1 and 2 lose their completion marker; job 1 also meets a fault outside its control:
    // its run folder's place is taken by a file.
    for i in [1, 2] {
        std::fs::remove_file(dir(i).join("complete.json")).unwrap();
    }
    std::fs::remove_dir_all(dir(1).join("run")).unwrap();
    std::fs::write(dir(1).join("run"), "in the way").unwrap();
    // One worker: job 1 fails first, job 2 still runs.
    let (ok, err) = run(&["sweep", &f, "--out", &o, "--jobs", "1", "--no-progress"]);
    assert!(!ok, "a sweep with a failed job exits non-zero");
    assert!(err.contains("1 reused, 0 failed before, 2 to run"), "{err}");
    assert!(err.contains("1 of 3 jobs failed") && err.contains("--retry-failed"), "{err}");
    let failed = read_json(&dir(1).join("failed.json"));
    assert_eq!(failed["exit_code"], 1, "{failed}");
    assert!(failed["stderr_tail"].as_str().is_some_and(|t| t.contains("run")), "{failed}");
    assert!(dir(2).join("complete.json").exists(), "the other job went on");
    assert!(!out.join("complete.json").exists());
    let st = runner(&["sweep", "status", &o]).stdout(Stdio::piped()).output().unwrap();
    let st = String::from_utf8_lossy(&st.stdout);
    assert!(st.contains("complete 2, failed 1") && st.contains("exit code 1"), "{st}");

    // A rerun keeps the failed job (and says so) and reuses the finished ones.
    let (ok, err) = run(&["sweep", &f, "--out", &o, "--no-progress"]);
    assert!(!ok && err.contains("2 reused, 1 failed before") && err.contains("0 to run"), "{err}");
    // --retry-failed, with the fault removed, finishes the sweep.
    std::fs::remove_file(dir(1).join("run")).unwrap();
    let err = run_ok(&["sweep", &f, "--out", &o, "--retry-failed", "--no-progress"]);
    assert!(err.contains("2 reused, 0 failed before, 1 to run"), "{err}");
    assert!(!dir(1).join("failed.json").exists());
    assert_eq!(read_json(&out.join("complete.json"))["jobs_reused"], 2);
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn a_folder_in_use_and_bad_sweep_files_are_refused_before_any_job() {
    let root = tmp("refuse");
    let file = write_sweep(&root, SWEEP);
    let f = file.to_string_lossy().into_owned();
    // A live process (this test) holds the folder's lock.
    let out = root.join("busy");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join(".lock"), std::process::id().to_string()).unwrap();
    let (ok, err) = run(&["sweep", &f, "--out", &out.to_string_lossy(), "--no-progress"]);
    assert!(!ok && err.contains("is in use by another run"), "{err}");
    assert!(!out.join("jobs").exists(), "nothing ran");

    let refused = |text: &str, want: &[&str]| {
        let d = tmp("bad");
        let p = write_sweep(&d, text);
        let o = d.join("out");
        let (ok, err) = run(&["sweep", &p.to_string_lossy(), "--out", &o.to_string_lossy(), "--no-progress"]);
        assert!(!ok, "{text} was accepted");
        for w in want {
            assert!(err.contains(w), "refusing\n{text}\nshould say {w:?}:\n{err}");
        }
        assert!(!o.exists(), "a refused sweep creates no folder");
        std::fs::remove_dir_all(&d).ok();
    };
    refused(
        &SWEEP.replace("train_freq = [1, 2, 4]", "train_frequency = [1, 2]"),
        &["`train_frequency`", "unknown key"],
    );
    refused(&SWEEP.replace("train_freq = [1, 2, 4]", "train_freq = []"), &["axis `train_freq` is empty"]);
    refused(
        &SWEEP.replace("train_freq = [1, 2, 4]", "train_freq = [1, \"often\"]"),
        &["key `train_freq`", "often"],
    );
    refused(&SWEEP.replace("no_tuning = true", "no_tuning = \"yes\""), &["[base] key `no_tuning`"]);
    refused(&SWEEP.replace("seeds = 2", "seeds = 2\ncolour = \"red\""), &["unknown key `colour`"]);
    refused(
        &SWEEP.replace("train_freq = [1, 2, 4]", "train_freq = [0, 2]"),
        &["key `train_freq`", "--train-freq"],
    );
    std::fs::remove_dir_all(&root).ok();
}

/// One tiny simnav job trained long (so that the pool dies mid-job), checkpointing often (so that
/// the test sees the training under way).
const SIMNAV_LONG: &str = r#"
experiment = "simnav"
name = "tiny-orphan"
seeds = 1
metrics = ["train_steps"]
[base]
tiny = true
steps = 1000000
checkpoint_minutes = 0.002
threads = 1
[axes]
gamma = [0.95]
"#;

/// A sweep's worker pool killed (the pool alone, SIGKILL) while a simnav job trains: the orphaned
/// worker does not just end (as a brabo worker does, losing nothing of note), it writes its job's
/// checkpoint and stops, so the rerun continues the job from there.
#[test]
fn an_orphaned_simnav_worker_checkpoints_its_job_before_it_stops() {
    let root = tmp("orphan");
    let file = write_sweep(&root, SIMNAV_LONG);
    let f = file.to_string_lossy().into_owned();
    let out = root.join("out");
    let out_s = out.to_string_lossy().into_owned();
    let job = out.join("jobs").join(&plan_of(&file).jobs[0].hash);
    let ckpt_dir = job.join("run/jobs");
    let checkpoints = || -> Vec<PathBuf> {
        std::fs::read_dir(&ckpt_dir)
            .map(|d| d.flatten().map(|e| e.path().join("checkpoint.bin")).filter(|p| p.exists()).collect())
            .unwrap_or_default()
    };
    let mut pool = runner(&["sweep", &f, "--out", &out_s, "--jobs", "1", "--no-progress"]).spawn().unwrap();
    let t0 = Instant::now();
    while checkpoints().is_empty() {
        assert!(pool.try_wait().unwrap().is_none(), "the sweep ended before its job trained");
        assert!(t0.elapsed() < Duration::from_secs(120), "no checkpoint within 2 minutes");
        std::thread::sleep(Duration::from_millis(20));
    }
    pool.kill().unwrap();
    pool.wait().unwrap();
    // the worker says it stops, then that it wrote its last checkpoint, then ends
    let log = job.join("stderr.log");
    let t1 = Instant::now();
    let text = loop {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        if text.contains("stopped at training step") {
            break text;
        }
        assert!(t1.elapsed() < Duration::from_secs(120), "the orphaned worker did not stop:\n{text}");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(text.contains("the worker pool (process") && text.contains("is gone; stopping once"), "{text}");
    let step: u64 = text
        .split("asked to stop (SIGINT, SIGTERM, or the sweep's worker pool gone): writing ")
        .nth(1)
        .and_then(|t| t.split(" at step ").nth(1))
        .and_then(|t| t.split(';').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no checkpoint step in:\n{text}"));
    assert!(step > 0 && step < 1_000_000, "mid-job: {step}");
    assert_eq!(checkpoints().len(), 1, "the job's checkpoint is left for the rerun");
    assert!(!job.join("complete.json").exists() && !job.join("failed.json").exists());
    std::fs::remove_dir_all(&root).ok();
}
