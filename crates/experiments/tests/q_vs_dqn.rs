//! End to end: `q-vs-dqn` on its hidden `--tiny` size with ground-truth depth observations. Checks
//! the summary's keys (docs/INTERFACES.md), that every output file is written, that the DQN's
//! reward per step at the end of training lies above a random policy's by an interval over seeds, and that a rerun with the
//! same `--out` resumes: it reuses finished seeds and recomputes a deleted one bit for bit on a
//! different number of threads.

use experiments::{RunArgs, q_vs_dqn};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn opts(out: &Path, threads: u64) -> q_vs_dqn::Args {
    q_vs_dqn::Args {
        run: RunArgs { tiny: true, out: Some(out.to_path_buf()), no_progress: true, ..RunArgs::default() },
        obs: q_vs_dqn::ObsChoice::Depth,
        threads,
        ..q_vs_dqn::Args::default()
    }
}

/// A job file's result without its wall-clock times.
fn without_times(mut v: Value) -> Value {
    let r = &mut v["result"];
    r.as_object_mut().map(|o| o.remove("wall_s"));
    r["train"].as_object_mut().map(|o| o.remove("wall_s"));
    v
}

/// Whether an f64 survives the JSON text round trip the job files go through.
#[test]
fn floats_round_trip_exactly() {
    for x in [25.641025641025642_f64, 0.1 + 0.2, 1.0 / 3.0, f64::from(0.001_f32), 1e-300, 123456.789e10] {
        let back: f64 = serde_json::from_str(&serde_json::to_string(&x).unwrap()).unwrap();
        assert_eq!(back.to_bits(), x.to_bits(), "{x}");
    }
}

fn read_json(p: &Path) -> Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn number(v: &Value, path: &str) -> f64 {
    let mut cur = v;
    for k in path.split('.') {
        cur = &cur[k];
    }
    cur.as_f64().unwrap_or_else(|| panic!("summary.json: `{path}` is not a number: {cur}"))
}

fn per_seed(v: &Value, path: &str) -> Vec<f64> {
    let mut cur = v;
    for k in path.split('.') {
        cur = &cur[k];
    }
    let xs: Vec<f64> = cur
        .as_array()
        .unwrap_or_else(|| panic!("summary.json: `{path}` is not an array"))
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    assert!(xs.len() >= 2, "summary.json: `{path}` has {} seeds, an interval needs 2", xs.len());
    xs
}

/// Reward per step of a uniformly random policy over `steps` steps in the plan's training room
/// (its ground-truth depth observation: the policy ignores it anyway), episodes reset as in training.
fn random_policy_reward_per_step(plan: &q_vs_dqn::Plan, steps: u64) -> f64 {
    use rl_core::Env;
    let cfg = plan.env_config(q_vs_dqn::SceneKind::Room, sim_worlds::miro::ObsMode::Depth, false);
    let mut env = sim_worlds::miro::MiroEnv::new(cfg, 7).expect("room");
    env.reset(Some(7)).expect("reset");
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut total = 0.0;
    for _ in 0..steps {
        // SplitMix64: the action stream of this reference policy
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        let step = env.step(((z ^ (z >> 31)) % 3) as usize).expect("step");
        total += step.reward;
        if step.done() {
            env.reset(None).expect("reset");
        }
    }
    total / steps as f64
}

#[test]
fn tiny_run_writes_everything_learns_and_resumes() {
    let out: PathBuf = std::env::temp_dir().join(format!("q-vs-dqn-e2e-{}", std::process::id()));
    std::fs::remove_dir_all(&out).ok();
    q_vs_dqn::run(&opts(&out, 2)).expect("tiny run");

    let s = read_json(&out.join("summary.json"));
    assert_eq!(s["obs"], "depth");
    for l in ["q_learning", "dqn"] {
        let r = |k: &str| number(&s, &format!("results.{l}.{k}"));
        let m = r("reward_per_step.mean");
        assert!(m.is_finite() && (-10.0..=2.0).contains(&m), "{l}: reward per step {m} outside [-10, 2]");
        assert!(r("reward_per_step.ci95") >= 0.0);
        for sc in ["room", "arena"] {
            let c = r(&format!("test.{sc}.collisions_per_1000_steps"));
            assert!((0.0..=1000.0).contains(&c), "{l} {sc}: collisions per 1000 steps {c}");
            let cov = r(&format!("test.{sc}.coverage"));
            assert!(cov > 0.0 && cov <= 1.0, "{l} {sc}: coverage {cov} (the start cell alone counts)");
        }
    }
    // Learning, as an interval over seeds that can fail: the lower end of the 95 % Student-t
    // interval of the DQN's reward per step over the last tenth of training lies above a uniformly
    // random policy's reward per step in the same room (measured below over 3 000 steps: 0.80).
    // An unlearned network does not pass: its seeds start far apart (release run of this size,
    // first tenth 1.56 and 1.27, an interval reaching below zero) and only agree once both have
    // learned to drive on (last tenth 1.65 and 1.59, interval 1.62 ± 0.36). Q-learning is not
    // checked: in 1500 steps its 216 000-state table barely changes.
    let last = per_seed(&s, "results.dqn.reward_per_step_last_tenth.per_seed");
    let (m, hw) = (experiments::stats::mean(&last), experiments::stats::ci95_half_width(&last));
    let plan = q_vs_dqn::Plan::from_args(&opts(&out, 1)).expect("plan");
    let random = random_policy_reward_per_step(&plan, 3_000);
    eprintln!("dqn last tenth {m:.3} ± {hw:.3} over seeds {last:?}; random policy {random:.3}");
    assert!(
        m - hw > random,
        "dqn: last-tenth reward per step {m:.3} ± {hw:.3} over seeds {last:?} does not lie above a \
         random policy's {random:.3}"
    );
    for l in ["q_learning", "dqn"] {
        for sc in ["room", "arena"] {
            let free = number(&s, &format!("results.{l}.test.{sc}.collision_free_share"));
            assert!((0.0..=1.0).contains(&free), "{l} {sc}: collision-free share {free}");
        }
    }

    for f in [
        "config.json",
        "report.md",
        "curves_depth.csv",
        "episodes_depth.csv",
        "dqn_loss_depth.csv",
        "test_depth.csv",
    ] {
        let p = out.join(f);
        let len = std::fs::metadata(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())).len();
        assert!(len > 50, "{} has only {len} bytes", p.display());
    }
    let figs = s["figures"].as_array().expect("summary.figures");
    for name in [
        "fig12_training_depth.png",
        "fig12_episodes_depth.png",
        "fig12_dqn_loss_depth.png",
        "fig13_routes_depth_dqn_room.png",
        "fig13_routes_depth_dqn_arena.png",
        "fig13_routes_depth_q_learning_room.png",
        "fig4_disparity.png",
        "fig4_eyes_disparity_depth.png",
    ] {
        assert!(figs.iter().any(|f| f == name), "summary.figures lacks {name}");
        let bytes = std::fs::read(out.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(&bytes[1..4], b"PNG", "{name} is not a PNG");
        assert!(bytes.len() > 1000, "{name}: {} bytes", bytes.len());
    }
    let cfg = read_json(&out.join("config.json"));
    assert_eq!(cfg["plan"]["seeds"].as_array().map(Vec::len), Some(2));
    assert!(cfg["git_describe"].is_string());
    let curves = std::fs::read_to_string(out.join("curves_depth.csv")).unwrap();
    assert_eq!(curves.lines().next(), Some("learner,seed,step,cum_reward"));
    assert_eq!(curves.lines().count(), 1 + 4 * 150, "2 learners × 2 seeds × 150 samples");

    // Resume: delete one finished seed, rerun on one thread; the other three are reused and the
    // recomputed one is identical.
    // Removing its completion marker makes a finished job unfinished: it is redone.
    let key = q_vs_dqn::Plan::from_args(&opts(&out, 1)).expect("plan").job_fingerprint(
        sim_worlds::miro::ObsMode::Depth,
        q_vs_dqn::Learner::Dqn,
        1,
    );
    let job_dir = experiments::jobs::JobStore::new(&out).dir(&key);
    let job = job_dir.join("result.json");
    let before = without_times(serde_json::json!({"result": read_json(&job)}));
    std::fs::remove_file(job_dir.join("complete.json")).unwrap();
    q_vs_dqn::run(&opts(&out, 1)).expect("resumed run");
    let s2 = read_json(&out.join("summary.json"));
    assert_eq!(read_json(&out.join("complete.json"))["jobs_reused"], 3);
    assert!(
        without_times(serde_json::json!({"result": read_json(&job)})) == before,
        "the recomputed job differs from the first run's"
    );
    // Aggregates over reused (text round-tripped) and fresh per-seed values agree bit for bit
    // (serde_json's `float_roundtrip`: a stored f64 reads back as the same f64).
    assert_eq!(s2["results"], s["results"], "a reused job equals the freshly computed one bit for bit");
    std::fs::remove_dir_all(&out).ok();
}

/// The matcher's flags reach the room and the arena alike; a malformed one is refused naming it.
#[test]
fn matcher_flags_set_both_scenes_and_bad_values_are_refused() {
    let argv = |s: &str| s.split_whitespace().map(String::from).collect::<Vec<_>>();
    let a: q_vs_dqn::Args =
        experiments::parse_args("q-vs-dqn", &argv("--quick --bm-speckle 50,32 --bm-uniqueness 30")).unwrap();
    let plan = q_vs_dqn::Plan::from_args(&a).unwrap();
    for c in [&plan.room, &plan.arena] {
        assert_eq!((c.bm_speckle_window_size, c.bm_speckle_range, c.bm_uniqueness_ratio), (50, 32, 30));
    }
    // the defaults: the filter on at 0.7 % of the map (-1), 1 px; OpenCV's uniqueness
    let d: q_vs_dqn::Args = experiments::parse_args("q-vs-dqn", &argv("--quick")).unwrap();
    let plan = q_vs_dqn::Plan::from_args(&d).unwrap();
    assert_eq!((plan.room.bm_speckle_window_size, plan.room.bm_speckle_range), (-1, 16));
    assert_eq!(sim_worlds::miro::speckle_window_for(160, 90), 100);
    assert_eq!(sim_worlds::miro::speckle_window_for(640, 360), 1600);
    for bad in ["--bm-speckle 100", "--bm-speckle 999999,16", "--bm-uniqueness 5000"] {
        let e = experiments::parse_args::<q_vs_dqn::Args>("q-vs-dqn", &argv(bad))
            .and_then(|a| q_vs_dqn::Plan::from_args(&a).map(|_| ()))
            .expect_err(bad)
            .to_string();
        assert!(e.contains(bad.split_whitespace().next().unwrap()), "{bad}: {e}");
    }
}
