//! A long study run by the `runner` binary and sent SIGTERM mid-job (what a batch system sends at
//! its time limit; Ctrl-C's SIGINT takes the same path) writes its running jobs' checkpoints and
//! stops, not killed by the signal, with the message to run it again; run again, it continues
//! each job from its checkpoint.
#![cfg(unix)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn tmp(label: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("experiments-signal-{label}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

fn checkpoints(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("jobs"))
        .map(|d| d.flatten().map(|e| e.path().join("checkpoint.bin")).filter(|p| p.exists()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

/// `runner experiment simnav` at the tiny size with a long training (so that the signal lands
/// mid-job) and frequent checkpoints (so that the test sees training under way), plus `extra`.
fn simnav(out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_runner"));
    c.args(["experiment", "simnav", "--tiny", "--seeds", "1", "--steps", "1000000", "--no-progress"])
        .args(["--checkpoint-minutes", "0.002", "--threads", "2", "--out"])
        .arg(out)
        .args(extra)
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

#[test]
fn a_simnav_run_sent_sigterm_checkpoints_its_jobs_and_continues_from_them() {
    let d = tmp("term");
    let mut child = simnav(&d, &[]).spawn().expect("the runner starts");
    // training is under way once a periodic checkpoint exists
    let t0 = Instant::now();
    while checkpoints(&d).is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(120), "no checkpoint within 2 minutes");
        assert!(child.try_wait().unwrap().is_none(), "the runner ended before training");
        std::thread::sleep(Duration::from_millis(20));
    }
    let pid = child.id().to_string();
    assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
    let t1 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t1.elapsed() > Duration::from_secs(120) {
            child.kill().ok();
            panic!("the runner did not stop within 2 minutes of SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(status.signal(), None, "the signal was caught, not fatal: {status:?}\n{err}");
    assert_eq!(status.code(), Some(1), "a stopped run does not succeed\n{err}");
    assert!(err.contains("stopped at training step"), "{err}");
    // each running job says where it writes its last checkpoint
    let stopped: Vec<u64> = err
        .lines()
        .filter(|l| l.contains("asked to stop (SIGINT, SIGTERM, or the sweep's worker pool gone): writing"))
        .map(|l| l.split(" at step ").nth(1).unwrap().split(';').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(stopped.len(), 2, "both running jobs stopped: {err}");
    assert!(stopped.iter().all(|&s| s > 0 && s < 1_000_000), "mid-job: {stopped:?}");
    let ckpts = checkpoints(&d);
    assert_eq!(ckpts.len(), 2, "both running jobs left their checkpoint: {ckpts:?}\n{err}");
    assert!(!d.join("complete.json").exists());

    // run again (stopping soon after): each job continues from its checkpoint's step
    let last = *stopped.iter().max().unwrap();
    let more = (last + 5).to_string();
    let out = simnav(&d, &["--stop-at-step", &more]).output().unwrap();
    let err2 = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "stopped again at step {more}\n{err2}");
    for s in &stopped {
        assert!(err2.contains(&format!("at step {s} after")), "continued at step {s}:\n{err2}");
    }
    std::fs::remove_dir_all(&d).ok();
}
