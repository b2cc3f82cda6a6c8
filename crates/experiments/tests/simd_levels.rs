//! A simnav run gives the same numbers at every SIMD level this CPU supports (the `runner`
//! binary under `VISION_AVOID_SIMD`): a long run continued on another machine (`runs/`) mixes
//! jobs of different levels, which is sound only because every kernel simnav's jobs use — the
//! depth renderer, the CNN's products and element-wise passes, the replay — gives the same bits
//! at every level. Each job's `complete.json` names the level it ran at.

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmp(label: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("experiments-levels-{label}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

fn read_json(p: &Path) -> Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Each job's `result.json` without its timings, by job folder name, and the SIMD levels the jobs'
/// `complete.json` record.
fn results(dir: &Path) -> (BTreeMap<String, Value>, Vec<String>) {
    let (mut out, mut levels) = (BTreeMap::new(), Vec::new());
    for e in std::fs::read_dir(dir.join("jobs")).expect("a jobs folder").flatten() {
        let mut r = read_json(&e.path().join("result.json"));
        for k in ["train_s", "wall_s"] {
            r.as_object_mut().expect("a result object").remove(k);
        }
        out.insert(e.file_name().to_string_lossy().into_owned(), r);
        let done = read_json(&e.path().join("complete.json"));
        levels.push(done["machine"]["simd"].as_str().unwrap_or("none").to_string());
    }
    (out, levels)
}

#[test]
fn a_simnav_run_gives_the_same_numbers_at_every_simd_level() {
    let mut first: Option<(simd::Level, BTreeMap<String, Value>)> = None;
    for level in simd::levels() {
        let d = tmp(level.as_str());
        let run = Command::new(env!("CARGO_BIN_EXE_runner"))
            .args(["experiment", "simnav", "--tiny", "--no-progress", "--threads", "2", "--out"])
            .arg(&d)
            .env(simd::OVERRIDE_VAR, level.as_str())
            .output()
            .expect("the runner starts");
        assert!(
            run.status.success(),
            "{}: {}\n{}",
            level.as_str(),
            run.status,
            String::from_utf8_lossy(&run.stderr)
        );
        let (jobs, recorded) = results(&d);
        assert!(!jobs.is_empty(), "{}: no job", level.as_str());
        assert!(recorded.iter().all(|l| l == level.as_str()), "{}: jobs record {recorded:?}", level.as_str());
        match &first {
            None => first = Some((level, jobs)),
            Some((l0, want)) => {
                assert_eq!(want.keys().collect::<Vec<_>>(), jobs.keys().collect::<Vec<_>>());
                for (job, r) in &jobs {
                    assert!(
                        want.get(job) == Some(r),
                        "job {job}: {} and {} differ",
                        l0.as_str(),
                        level.as_str()
                    );
                }
            }
        }
        std::fs::remove_dir_all(&d).ok();
    }
}
