//! Hostile inputs, replayed as one table: every case a new user could type — a `runner train` or
//! `experiment` command line, a training config TOML, a scene TOML, a URDF and `fk` joints, a
//! `disparity` command line, weights or checkpoint files, and the writes around a run folder —
//! with the outcome the workspace promises:
//!
//! - `Refused(names)`: a clear error before any work, whose message names every string of
//!   `names` (the key, flag, file or value at fault);
//! - `Runs`: a valid input that is accepted (so the bounds are not simply "refuse everything");
//! - `Keeps`: a write path (kill, corrupt checkpoint, second plan, stale temporary file) that must
//!   leave what the user saved intact; the case returns a description of anything lost.
//!
//! Most cases call the library functions the binaries call (parse, then validate, then build),
//! so the table runs in seconds in a debug build; the runner binary is spawned only where the
//! behaviour is the binary's (its flags, exit status and messages). The test prints one line per
//! case and the counts — cases, clear errors, runs, kept, panics, silent results (a bad value
//! accepted), unclear errors (refused without naming the culprit), wrong refusals and data losses —
//! and fails unless panics, silent results, unclear errors, wrong refusals and losses are all 0.
//! `HOSTILE_ONLY=<substring>` runs only the cases whose label contains it.

use experiments::results::RunFolder;
use experiments::train::{TrainConfig, run_training, run_training_with};
use serde_json::Value;
use sim_worlds::scene::Scene;
use sim_worlds::world::World;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

#[allow(dead_code)]
#[path = "../../stereo-vision/examples/disparity.rs"]
mod disparity;
#[allow(dead_code)]
#[path = "../../robots/examples/fk.rs"]
mod fk;
#[allow(dead_code)]
#[path = "../../../xtask/src/status.rs"]
mod xtask_status;

/// What a case must give.
#[derive(Debug, Clone)]
enum Expect {
    /// A clear error naming each of these strings.
    Refused(Vec<String>),
    /// Accepted.
    Runs,
    /// Nothing the user saved is lost (the case returns `Err(what was lost)` otherwise).
    Keeps,
}

type Check = Box<dyn Fn() -> Result<(), String>>;

struct Case {
    label: String,
    expect: Expect,
    run: Check,
}

/// How a case ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Outcome {
    ClearError,
    Runs,
    Kept,
    Panic,
    Silent,
    Unclear,
    WronglyRefused,
    Loss,
}

fn refused(names: &[&str]) -> Expect {
    Expect::Refused(names.iter().map(|s| s.to_string()).collect())
}

/// A fresh scratch folder.
fn scratch(label: &str) -> PathBuf {
    let clean: String =
        label.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).take(60).collect();
    let d = std::env::temp_dir().join(format!("hostile-{}-{clean}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

fn err<E: std::fmt::Display>(e: E) -> String {
    format!("{e:#}")
}

// ---------------------------------------------------------------------------------------------
// Drivers: what a case runs.

/// A small, fast run: added in front of a case's TOML (a key the case sets again is its own).
const SMALL: &str = "steps = 300\neval_episodes = 2\nprogress = false\n";

/// `runner train --config F` as the library runs it: parse + validate the TOML, then train into a
/// scratch folder (only after every check passed).
fn train_toml(env: &str, algo: &str, toml: &str) -> Result<(), String> {
    let head = format!("env = \"{env}\"\nalgo = \"{algo}\"\n");
    let mut text = head.clone();
    // Keys of the case override the small run's (TOML refuses a key given twice).
    for line in SMALL.lines() {
        let key = line.split('=').next().unwrap_or("").trim();
        if !toml.lines().any(|l| l.split('=').next().unwrap_or("").trim() == key) {
            text.push_str(line);
            text.push('\n');
        }
    }
    text.push_str(toml);
    let cfg = TrainConfig::from_toml(&text, "case.toml").map_err(err)?;
    let out = scratch(&format!("train-{env}-{algo}-{toml}"));
    let r = run_training(&cfg, &out.join("run")).map(|_| ()).map_err(err);
    std::fs::remove_dir_all(&out).ok();
    r
}

/// The runner binary with `args`; `Err(stderr)` when it fails.
fn runner(args: &[&str]) -> Result<(), String> {
    let o = Command::new(env!("CARGO_BIN_EXE_runner"))
        .args(args)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .map_err(err)?;
    if o.status.success() { Ok(()) } else { Err(String::from_utf8_lossy(&o.stderr).into_owned()) }
}

/// `runner train --env cartpole --algo dqn --no-progress --out <scratch> <args>`.
fn runner_train(args: &[&str]) -> Result<(), String> {
    let out = scratch(&format!("runner-{}", args.join("_")));
    let o = out.join("run").display().to_string();
    let mut v = vec!["train", "--no-progress", "--out", &o];
    v.extend_from_slice(args);
    let r = runner(&v);
    std::fs::remove_dir_all(&out).ok();
    r
}

/// A study's command line, parsed and resolved into its plan (what happens before any work).
fn experiment(name: &str, args: &str) -> Result<(), String> {
    let argv: Vec<String> = args.split_whitespace().map(String::from).collect();
    match name {
        "q-vs-dqn" => {
            let a: experiments::q_vs_dqn::Args = experiments::parse_args(name, &argv).map_err(err)?;
            experiments::q_vs_dqn::Plan::from_args(&a).map(|_| ()).map_err(err)
        }
        "brabo" => {
            let a: experiments::brabo::Args = experiments::parse_args(name, &argv).map_err(err)?;
            experiments::brabo::BraboConfig::from_args(&a).map(|_| ()).map_err(err)
        }
        other => experiments::registry::run(other, &argv).map_err(err),
    }
}

/// A minimal valid scene around `objects` (a 4 m × 4 m room with a robot spawn region).
fn scene_text(objects: &str) -> String {
    format!(
        "name = \"case\"\n[bounds]\nmin = [0.0, 0.0]\nmax = [4.0, 4.0]\n[floor]\nmaterial = \"m\"\n\
         [[materials]]\nname = \"m\"\nkind = \"flat\"\ncolor = [0.5, 0.5, 0.5]\n\
         [[spawn]]\nname = \"robot\"\nmin = [0.5, 0.5]\nmax = [1.0, 1.0]\n{objects}"
    )
}

fn object(name: &str, geom: &str, pos: &str) -> String {
    format!("[[objects]]\nname = \"{name}\"\n{geom}\nposition = {pos}\nmaterial = \"m\"\n")
}

/// An object `o`: a sphere of radius `r` at `pos`.
fn sphere(r: &str, pos: &str) -> String {
    object("o", &format!("shape = \"sphere\"\nradius = {r}"), pos)
}

/// Load a scene from text and, if it loads, build its world and query a distance (parry sees it).
fn scene(text: &str) -> Result<(), String> {
    let s = Scene::from_toml_str(text, "case_scene.toml").map_err(err)?;
    let w = World::new(s);
    let ball = parry3d::shape::Ball::new(0.1);
    let pose = sim_worlds::world::base_pose(&robots::Pose2 { x: 0.75, y: 0.75, yaw: 0.0 }, 0.1);
    let (d, _) = w.distance(&ball, &pose, 10.0);
    if d.is_finite() { Ok(()) } else { Err(format!("distance {d}")) }
}

/// A scene file on disk (`Scene::load`).
fn scene_file(path: &Path) -> Result<(), String> {
    Scene::load(path).map(|_| ()).map_err(err)
}

/// `fk --urdf FILE --joints SPEC`, as the example runs it.
fn fk_case(urdf: &str, joints: &str) -> Result<(), String> {
    let j = fk::parse_joints(joints).map_err(err)?;
    fk::fk_text(urdf, &j).map(|_| ()).map_err(err)
}

/// `disparity ARGS` parsed as the example parses them.
fn disparity_args(args: &str) -> Result<(), String> {
    disparity::parse(args.split_whitespace().map(String::from).collect::<Vec<_>>().into_iter())
        .map(|_| ())
        .map_err(err)
}

fn urdf_path(name: &str) -> String {
    experiments::results::asset_path(&format!("assets/robots/{name}")).display().to_string()
}

fn net() -> nets::Sequential {
    nets::Sequential::new(&nets::LayerSpec::mlp(&[3, 4, 2]), 1).expect("a small net")
}

/// Weights bytes into a small network.
fn weights(bytes: &[u8]) -> Result<(), String> {
    net().load_safetensors_bytes(bytes, "case.safetensors").map_err(err)
}

/// A checkpoint file (`Sections::read`).
fn checkpoint_file(path: &Path) -> Result<(), String> {
    rl_core::checkpoint::Sections::read(path).map(|_| ()).map_err(err)
}

fn write(path: &Path, bytes: &[u8]) -> PathBuf {
    if let Some(p) = path.parent() {
        std::fs::create_dir_all(p).expect("folder");
    }
    std::fs::write(path, bytes).expect("write");
    path.to_path_buf()
}

/// Every file under `dir` (relative path → bytes), hidden files and the lock aside.
fn snapshot(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, d: &Path, out: &mut std::collections::BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out);
            } else if !e.file_name().to_string_lossy().starts_with('.') {
                let rel = p.strip_prefix(root).unwrap_or(&p).display().to_string();
                out.insert(rel, std::fs::read(&p).unwrap_or_default());
            }
        }
    }
    let mut out = Default::default();
    walk(dir, dir, &mut out);
    out
}

/// What `before` held that `after` lost or changed.
fn lost(
    before: &std::collections::BTreeMap<String, Vec<u8>>,
    after: &std::collections::BTreeMap<String, Vec<u8>>,
) -> Result<(), String> {
    let gone: Vec<&String> =
        before.iter().filter(|(k, v)| after.get(*k) != Some(*v)).map(|(k, _)| k).collect();
    if gone.is_empty() { Ok(()) } else { Err(format!("lost or changed: {gone:?}")) }
}

/// A finished small DQN run with a checkpoint into `dir` (for the write cases).
fn small_run(dir: &Path) -> TrainConfig {
    let cfg = TrainConfig::from_toml(
        "steps = 400\ncheckpoint_every = 200\neval_episodes = 2\nprogress = false\n\
         [dqn]\nhidden = [8]\nlearning_starts = 100\nbuffer_size = 1000\nbatch_size = 8\n",
        "small.toml",
    )
    .expect("the small config");
    run_training(&cfg, dir).expect("the small run");
    cfg
}

// ---------------------------------------------------------------------------------------------
// The table.

fn cases() -> Vec<Case> {
    let mut v: Vec<Case> = Vec::new();
    let mut add = |label: String, expect: Expect, run: Check| v.push(Case { label, expect, run });

    // --- training configs: values once accepted silently, each through the TOML.
    let train_refused: &[(&str, &str, &str, &[&str])] = &[
        ("cartpole", "dqn", "[dqn]\noptimizer = { type = \"adam\", lr = nan }", &["optimizer.lr = NaN"]),
        ("cartpole", "dqn", "[dqn]\noptimizer = { type = \"adam\", lr = -5.0 }", &["optimizer.lr = -5"]),
        ("cartpole", "dqn", "[dqn]\noptimizer = { type = \"adam\", lr = inf }", &["optimizer.lr = inf"]),
        ("cartpole", "dqn", "[dqn]\noptimizer = { type = \"sgd\", lr = 0.0 }", &["optimizer.lr = 0"]),
        ("cartpole", "dqn", "[dqn]\ngamma = nan", &["gamma = NaN"]),
        ("cartpole", "dqn", "[dqn]\ngamma = 1.5", &["gamma = 1.5"]),
        ("cartpole", "dqn", "[dqn]\ngamma = -0.1", &["gamma = -0.1"]),
        ("cartpole", "dqn", "[dqn]\nexploration_final_eps = 2.0", &["exploration_final_eps = 2"]),
        ("cartpole", "dqn", "[dqn]\nexploration_initial_eps = -1.0", &["exploration_initial_eps = -1"]),
        ("cartpole", "dqn", "[dqn]\nexploration_fraction = nan", &["exploration_fraction = NaN"]),
        ("cartpole", "dqn", "[dqn]\nbuffer_size = 0", &["buffer_size = 0"]),
        ("cartpole", "dqn", "[dqn]\nbuffer_size = 1000000000000", &["buffer_size", "this machine has"]),
        ("cartpole", "dqn", "[dqn]\nbatch_size = 0", &["batch_size = 0"]),
        ("cartpole", "dqn", "[dqn]\nbatch_size = 1000000000000", &["batch_size = 1000000000000"]),
        ("cartpole", "dqn", "[dqn]\nhidden = [0]", &["hidden[0] = 0"]),
        ("cartpole", "dqn", "[dqn]\nhidden = [1000000000000]", &["hidden[0] = 1000000000000"]),
        ("cartpole", "dqn", "[dqn]\nhidden = [1000000, 1000000]", &["this machine has"]),
        ("cartpole", "dqn", "[dqn]\ntrain_freq = 0", &["train_freq = 0"]),
        ("cartpole", "dqn", "[dqn]\ntarget_update_interval = 0", &["target_update_interval = 0"]),
        ("cartpole", "dqn", "[dqn]\ntau = 0.0", &["tau = 0"]),
        ("cartpole", "dqn", "[dqn]\ntau = nan", &["tau = NaN"]),
        ("cartpole", "dqn", "[dqn]\nmax_grad_norm = -1.0", &["max_grad_norm = -1"]),
        ("cartpole", "dqn", "[dqn]\neval_max_steps = 0", &["eval_max_steps = 0"]),
        ("cartpole", "dqn", "[dqn]\nepsilon = { kind = \"constant\", value = 1.5 }", &["epsilon", "1.5"]),
        ("cartpole", "dqn", "steps = 0", &["steps = 0"]),
        ("cartpole", "dqn", "steps = 18446744073709551615", &["steps = 18446744073709551615"]),
        ("cartpole", "dqn", "steps = -1", &["steps", "case.toml"]),
        ("cartpole", "dqn", "steps = \"many\"", &["steps", "case.toml"]),
        ("cartpole", "dqn", "steps = 1.5", &["steps", "case.toml"]),
        ("cartpole", "dqn", "eval_episodes = 0", &["eval_episodes = 0"]),
        ("cartpole", "dqn", "eval_episodes = 1000000000", &["eval_episodes = 1000000000"]),
        ("cartpole", "dqn", "seed = -3", &["seed", "case.toml"]),
        ("cartpole", "dqn", "no_such_key = 1", &["no_such_key", "case.toml"]),
        ("cartpole", "dqn", "[dqn]\nno_such_key = 1", &["no_such_key", "case.toml"]),
        ("cartpole", "dqn", "[dqn]\nhidden = \"wide\"", &["hidden", "case.toml"]),
        ("cartpole", "dqn", "[dqn]\noptimizer = { type = \"lbfgs\", lr = 0.1 }", &["lbfgs", "case.toml"]),
        ("cartpole", "q_learning", "cartpole_bins = [3, 0, 12, 12]", &["cartpole_bins[1] = 0"]),
        ("cartpole", "q_learning", "cartpole_bins = [3, 3, 12]", &["cartpole_bins", "case.toml"]),
        (
            "cartpole",
            "q_learning",
            "cartpole_bins = [1000, 1000, 1000, 1000]",
            &["cartpole_bins", "this machine has"],
        ),
        ("cartpole", "q_learning", "[q_learning]\nalpha = nan", &["alpha = NaN"]),
        ("cartpole", "q_learning", "[q_learning]\nalpha = 0.0", &["alpha = 0"]),
        ("cartpole", "sarsa", "[sarsa]\ngamma = 2.0", &["gamma = 2"]),
        (
            "cartpole",
            "sarsa",
            "[sarsa]\nepsilon = { kind = \"constant\", value = -0.5 }",
            &["epsilon", "-0.5"],
        ),
        ("cartpole", "q_learning", "[q_learning]\nmax_steps_per_episode = 0", &["max_steps_per_episode = 0"]),
        ("cartpole", "q_learning", "[q_learning]\ninit_q = inf", &["init_q = inf"]),
        ("gridworld", "q_learning", "grid_max_steps = 0", &["grid_max_steps = 0"]),
        (
            "gridworld",
            "q_learning",
            "[grid]\nrows = 5\ncols = 5\nstart = [1, 1]\ngoal = [1, 1]",
            &["start and goal are the same cell"],
        ),
        ("gridworld", "q_learning", "[grid]\nrows = 5\ncols = 5\nstart = [1, 1]\ngoal = [9, 9]", &["goal"]),
        (
            "gridworld",
            "q_learning",
            "[grid]\nrows = 5\ncols = 5\nstart = [1, 1]\ngoal = [3, 3]\nobstacles = [[3, 3]]",
            &["goal"],
        ),
        ("gridworld", "q_learning", "[grid]\nrows = 0\ncols = 5\nstart = [0, 0]\ngoal = [0, 1]", &["rows"]),
        (
            "gridworld",
            "q_learning",
            "[grid]\nrows = 1000000000\ncols = 1000000000\nstart = [0, 0]\ngoal = [0, 1]",
            &["needs ~"],
        ),
        (
            "gridworld",
            "dqn",
            "[grid]\nrows = 5\ncols = 5\nstart = [1, 1]\ngoal = [1, 1]",
            &["start and goal"],
        ),
    ];
    for &(env, algo, toml, names) in train_refused {
        add(
            format!("train --env {env} --algo {algo} --config {{{}}}", toml.replace('\n', "; ")),
            refused(names),
            Box::new(move || train_toml(env, algo, toml)),
        );
    }
    let train_runs: &[(&str, &str, &str)] = &[
        ("cartpole", "dqn", "[dqn]\nhidden = [8]\nlearning_starts = 50\nbatch_size = 8\nbuffer_size = 500"),
        (
            "cartpole",
            "double_dqn",
            "[dqn]\nhidden = [8]\nlearning_starts = 50\nbatch_size = 8\nbuffer_size = 500",
        ),
        ("cartpole", "q_learning", "cartpole_bins = [1, 1, 1, 1]"),
        ("gridworld", "sarsa", "grid_max_steps = 1"),
        ("gridworld", "q_learning", "checkpoint_every = 100"),
        ("cartpole", "sarsa", "checkpoint_every = 100"),
        ("gridworld", "q_learning", "[q_learning]\nalpha = 1.0\ngamma = 0.0"),
    ];
    for &(env, algo, toml) in train_runs {
        add(
            format!("train --env {env} --algo {algo} --config {{{}}}", toml.replace('\n', "; ")),
            Expect::Runs,
            Box::new(move || train_toml(env, algo, toml)),
        );
    }

    // --- the runner's own flags and files.
    let runner_refused: &[(&[&str], &[&str])] = &[
        (&["--env", "cartpole", "--algo", "dqn", "--steps", "0"], &["steps = 0"]),
        (&["--env", "cartpole", "--algo", "dqn", "--steps", "-5"], &["--steps"]),
        (&["--env", "cartpole", "--algo", "dqn", "--steps", "99999999999999999999"], &["--steps"]),
        (
            &["--env", "cartpole", "--algo", "dqn", "--steps", "18446744073709551615"],
            &["steps = 18446744073709551615"],
        ),
        (&["--env", "grid", "--algo", "q_learning", "--steps", "100"], &["--env grid", "gridworld"]),
        (&["--env", "cartpole", "--algo", "ppo"], &["--algo ppo", "dqn"]),
        (&["--env", "cartpole", "--algo", "dqn", "--seed", "x"], &["--seed"]),
        (
            &["--env", "cartpole", "--algo", "dqn", "--config", "/nonexistent/train.toml"],
            &["/nonexistent/train.toml"],
        ),
        (&["--env", "cartpole", "--algo", "dqn", "--config", "/tmp"], &["/tmp"]),
        (&["--algo", "dqn"], &["--env"]),
    ];
    for &(args, names) in runner_refused {
        add(format!("runner train {}", args.join(" ")), refused(names), Box::new(move || runner_train(args)));
    }
    add(
        "runner train --env gridworld --algo q_learning --steps 500".into(),
        Expect::Runs,
        Box::new(|| runner_train(&["--env", "gridworld", "--algo", "q_learning", "--steps", "500"])),
    );
    let bad_utf8 = |name: &str| -> Check {
        let name = name.to_string();
        Box::new(move || {
            let d = scratch(&format!("utf8-{name}"));
            let p = write(&d.join(&name), &[b's', b't', 0xff, 0xfe, b'\n']);
            let r = match name.as_str() {
                "train.toml" => runner_train(&[
                    "--env",
                    "cartpole",
                    "--algo",
                    "dqn",
                    "--config",
                    &p.display().to_string(),
                ]),
                _ => scene_file(&p),
            };
            std::fs::remove_dir_all(&d).ok();
            r
        })
    };
    add("runner train --config <not UTF-8>".into(), refused(&["train.toml"]), bad_utf8("train.toml"));
    add("runner train --config <empty file>".into(), Expect::Runs, {
        Box::new(|| {
            let d = scratch("empty-config");
            let p = write(&d.join("empty.toml"), b"");
            let r = runner_train(&[
                "--env",
                "gridworld",
                "--algo",
                "q_learning",
                "--steps",
                "200",
                "--config",
                &p.display().to_string(),
            ]);
            std::fs::remove_dir_all(&d).ok();
            r
        })
    });
    add(
        "runner train --resume with no unfinished run of this configuration".into(),
        refused(&["--resume", "no unfinished run", "results/train"]),
        Box::new(|| {
            runner(&["train", "--env", "cartpole", "--algo", "dqn", "--seed", "987654321", "--resume"])
        }),
    );
    add(
        "runner train --out <an existing file>".into(),
        refused(&["output folder", "not_a_dir"]),
        Box::new(|| {
            let d = scratch("out-file");
            let p = write(&d.join("not_a_dir"), b"user data");
            let r = runner(&[
                "train",
                "--env",
                "gridworld",
                "--algo",
                "q_learning",
                "--steps",
                "100",
                "--no-progress",
                "--out",
                &p.display().to_string(),
            ]);
            let kept = std::fs::read(&p).ok() == Some(b"user data".to_vec());
            std::fs::remove_dir_all(&d).ok();
            if !kept {
                return Ok(()); // counted as silent: the user's file was touched
            }
            r
        }),
    );

    // --- experiments: unbounded flags and values once clamped.
    let exp_refused: &[(&str, &str, &[&str])] = &[
        ("q-vs-dqn", "--threads 100000", &["--threads", "100000"]),
        ("q-vs-dqn", "--calibrate --calib-supersample 0", &["--calib-supersample", "0"]),
        ("q-vs-dqn", "--calib-supersample 4", &["--calibrate"]),
        ("q-vs-dqn", "--seeds 99999999999", &["--seeds", "99999999999"]),
        ("q-vs-dqn", "--seeds 0", &["--seeds", "0"]),
        ("q-vs-dqn", "--steps 18446744073709551615", &["--steps"]),
        ("q-vs-dqn", "--steps 0", &["--steps", "0"]),
        ("q-vs-dqn", "--eval-episodes 0", &["--eval-episodes", "0"]),
        ("q-vs-dqn", "--eval-steps 0", &["--eval-steps", "0"]),
        ("q-vs-dqn", "--obs lidar", &["--obs", "lidar"]),
        ("q-vs-dqn", "--bm-uniqueness 5000", &["--bm-uniqueness", "5000"]),
        ("q-vs-dqn", "--bm-speckle 999999,16", &["--bm-speckle", "999999"]),
        ("q-vs-dqn", "--quick --full", &["--quick", "--full"]),
        ("q-vs-dqn", "--out", &["--out"]),
        ("q-vs-dqn", "--fresh --out /tmp/x", &["--fresh", "--out"]),
        ("brabo", "--seq-len 0", &["--seq-len", "0"]),
        ("brabo", "--train-freq 0", &["--train-freq", "0"]),
        ("brabo", "--seq-len 100000", &["--seq-len", "100000"]),
        ("brabo", "--ga 1 5", &["--ga", "1"]),
        ("brabo", "--ga 50", &["--ga"]),
        ("brabo", "--pso 40 0", &["--pso", "0"]),
        ("brabo", "--deep-episode-scale nan", &["--deep-episode-scale", "nan"]),
        ("brabo", "--deep-episode-scale -1", &["--deep-episode-scale", "-1"]),
        ("brabo", "--deep-episode-scale 1e300", &["--deep-episode-scale", "1e300"]),
        ("brabo", "--fit cubic", &["--fit", "cubic"]),
        ("no-such-study", "", &["unknown experiment `no-such-study`"]),
    ];
    for &(name, args, names) in exp_refused {
        add(format!("experiment {name} {args}"), refused(names), Box::new(move || experiment(name, args)));
    }
    for (name, args) in
        [("q-vs-dqn", "--quick --seeds 2 --threads 1"), ("brabo", "--quick --seq-len 1 --train-freq 1")]
    {
        add(format!("experiment {name} {args}"), Expect::Runs, Box::new(move || experiment(name, args)));
    }
    add(
        "runner experiment q-vs-dqn --threads 100000".into(),
        refused(&["--threads", "100000"]),
        Box::new(|| runner(&["experiment", "q-vs-dqn", "--threads", "100000"])),
    );

    // --- scenes.
    let scene_refused: Vec<(String, String, Vec<&str>)> = vec![
        ("box of size 1e20".into(), object("big", "shape = \"box\"\nsize = [1e20, 1.0, 1.0]", "[2.0, 2.0, 0.5]"), vec!["objects[0].size (big)"]),
        ("box of size 1e38 on every axis".into(), object("big", "shape = \"box\"\nsize = [1e38, 1e38, 1e38]", "[2.0, 2.0, 0.5]"), vec!["objects[0].size (big)"]),
        (
            "cylinder of radius 1e8 enclosing the robot".into(),
            object("drum", "shape = \"cylinder\"\nradius = 1e8\nheight = 1.0", "[2.0, 2.0, 0.5]"),
            vec!["objects[0].size (drum)"],
        ),
        (
            "cylinder of radius 3 covering the spawn region".into(),
            object("drum", "shape = \"cylinder\"\nradius = 3.0\nheight = 1.0", "[1.0, 1.0, 0.5]"),
            vec!["spawn[0] (robot)", "drum"],
        ),
        ("object outside the room".into(), sphere("0.2", "[50.0, 50.0, 0.2]"), vec!["objects[0].position (o)", "outside the room"]),
        ("object at 1e30".into(), sphere("0.2", "[1e30, 0.0, 0.2]"), vec!["objects[0].position (o)"]),
        ("object at nan".into(), sphere("0.2", "[nan, 0.0, 0.2]"), vec!["objects[0].position"]),
        ("sphere of radius 0".into(), sphere("0.0", "[2.0, 2.0, 0.2]"), vec!["objects[0].radius"]),
        ("sphere of radius -1".into(), sphere("-1.0", "[2.0, 2.0, 0.2]"), vec!["objects[0].radius"]),
        ("sphere of radius 1e-9".into(), sphere("1e-9", "[2.0, 2.0, 0.2]"), vec!["objects[0].size (o)"]),
        ("sphere of radius inf".into(), sphere("inf", "[2.0, 2.0, 0.2]"), vec!["objects[0].radius"]),
        (
            "duplicate object names".into(),
            format!("{}{}", sphere("0.2", "[2.0, 2.0, 0.2]"), sphere("0.3", "[3.0, 3.0, 0.3]")),
            vec!["objects[1].name (o)", "defined twice"],
        ),
        ("empty object name".into(), object("", "shape = \"sphere\"\nradius = 0.2", "[2.0, 2.0, 0.2]"), vec!["objects[0].name"]),
        ("unknown shape".into(), object("o", "shape = \"torus\"\nradius = 0.2", "[2.0, 2.0, 0.2]"), vec!["objects[0].shape", "torus"]),
        ("box without size".into(), object("o", "shape = \"box\"", "[2.0, 2.0, 0.2]"), vec!["objects[0].size"]),
        ("box with a radius".into(), object("o", "shape = \"box\"\nsize = [1.0, 1.0, 1.0]\nradius = 1.0", "[2.0, 2.0, 0.5]"), vec!["objects[0].radius"]),
        ("capsule shorter than its diameter".into(), object("o", "shape = \"capsule\"\nradius = 0.5\nheight = 0.5", "[2.0, 2.0, 0.5]"), vec!["objects[0].height"]),
        ("size with two numbers".into(), object("o", "shape = \"box\"\nsize = [1.0, 1.0]", "[2.0, 2.0, 0.5]"), vec!["case_scene.toml", "size"]),
        ("size as a string".into(), object("o", "shape = \"box\"\nsize = \"big\"", "[2.0, 2.0, 0.5]"), vec!["case_scene.toml", "size"]),
        ("unknown material".into(), "[[objects]]\nname = \"o\"\nshape = \"sphere\"\nradius = 0.2\nposition = [2.0, 2.0, 0.2]\nmaterial = \"gold\"\n".into(), vec!["objects[0].material", "gold"]),
        ("unknown key".into(), "colour_depth = 8\n".into(), vec!["case_scene.toml", "colour_depth"]),
    ];
    for (what, objs, names) in scene_refused {
        let text = scene_text(&objs);
        add(format!("scene: {what}"), refused(&names), Box::new(move || scene(&text)));
    }
    let whole_refused: Vec<(&str, String, Vec<&str>)> = vec![
        ("empty file", String::new(), vec!["case_scene.toml", "bounds", "empty scene"]),
        ("room of 1e9 m", "[bounds]\nmin = [0.0, 0.0]\nmax = [1e9, 1e9]\n".into(), vec!["case_scene.toml", "bounds"]),
        ("room min above max", "[bounds]\nmin = [4.0, 0.0]\nmax = [0.0, 4.0]\n".into(), vec!["bounds", "below max"]),
        (
            "spawn region outside the room",
            "[bounds]\nmin = [0.0, 0.0]\nmax = [4.0, 4.0]\n[[spawn]]\nname = \"robot\"\nmin = [5.0, 5.0]\nmax = [6.0, 6.0]\n".into(),
            vec!["spawn[0].min/max", "leaves the scene bounds"],
        ),
        ("ambient 2", "ambient = 2.0\n[bounds]\nmin = [0.0, 0.0]\nmax = [4.0, 4.0]\n".into(), vec!["ambient", "2"]),
        ("not TOML", "name = \n[[[".into(), vec!["case_scene.toml", "not a valid scene"]),
        (
            "camera of 100000 pixels",
            "[bounds]\nmin = [0.0, 0.0]\nmax = [4.0, 4.0]\n[[cameras]]\nname = \"c\"\nposition = [0.0, 0.0, 1.0]\nlook_at = [1.0, 1.0, 1.0]\nwidth = 100000\nheight = 10\nhfov_deg = 60.0\n".into(),
            vec!["cameras[0].width/height", "100000"],
        ),
    ];
    for (what, text, names) in whole_refused {
        add(format!("scene: {what}"), refused(&names), Box::new(move || scene(&text)));
    }
    add(
        "scene: the workspace's own scenes".into(),
        Expect::Runs,
        Box::new(|| {
            for n in ["miro_room", "miro_arena", "brabo_workspace"] {
                let s = Scene::builtin(n).map_err(err)?;
                World::try_new(s).map_err(err)?;
            }
            Ok(())
        }),
    );
    add(
        "scene: a valid small room".into(),
        Expect::Runs,
        Box::new(|| scene(&scene_text(&sphere("0.2", "[2.0, 2.0, 0.2]")))),
    );
    add(
        "scene: a missing file".into(),
        refused(&["/nonexistent/room.toml", "cannot read"]),
        Box::new(|| scene_file(Path::new("/nonexistent/room.toml"))),
    );
    add(
        "scene: a directory as the file".into(),
        refused(&["cannot read"]),
        Box::new(|| scene_file(&std::env::temp_dir())),
    );
    add(
        "scene: a file that is not UTF-8".into(),
        refused(&["scene.toml", "cannot read"]),
        bad_utf8("scene.toml"),
    );
    add(
        "scene: World::try_new on a scene edited in code (a box of 1e20)".into(),
        refused(&["objects[0].size (big)"]),
        Box::new(|| {
            let mut s = Scene::from_toml_str(&scene_text(&sphere("0.2", "[2.0, 2.0, 0.2]")), "edited.toml")
                .map_err(err)?;
            s.objects[0].name = "big".into();
            s.objects[0].shape = sim_worlds::scene::Shape::Cuboid { half_extents: glam::Vec3::splat(5e19) };
            World::try_new(s).map(|_| ()).map_err(err)
        }),
    );
    add(
        "sim: a MiRo environment on a missing scene file".into(),
        refused(&["/nonexistent/arena.toml"]),
        Box::new(|| {
            let cfg = sim_worlds::miro::MiroConfig {
                scene: "/nonexistent/arena.toml".into(),
                ..Default::default()
            };
            sim_worlds::miro::MiroEnv::new(cfg, 0).map(|_| ()).map_err(err)
        }),
    );

    // --- fk: joints beyond their limits, twice, unknown; URDF files.
    let brabo = urdf_path("tal_brabo.urdf");
    let fk_cases: Vec<(&str, String, Expect)> = vec![
        ("joint_1=3.5", brabo.clone(), refused(&["joint_1", "3.5"])),
        ("joint_2=-1.75", brabo.clone(), refused(&["joint_2", "-1.75"])),
        ("joint_1=0.1,joint_1=0.2", brabo.clone(), refused(&["joint_1"])),
        ("elbow=0.1", brabo.clone(), refused(&["elbow"])),
        ("joint_1=nan", brabo.clone(), refused(&["joint_1=nan", "finite"])),
        ("joint_1=inf", brabo.clone(), refused(&["joint_1=inf", "finite"])),
        ("joint_1=abc", brabo.clone(), refused(&["joint_1=abc", "not a number"])),
        ("joint_1", brabo.clone(), refused(&["joint_1", "name=radians"])),
        ("base_joint=0.1", brabo.clone(), refused(&["base_joint"])),
        ("", "/nonexistent/robot.urdf".into(), refused(&["/nonexistent/robot.urdf"])),
        (
            "",
            std::env::temp_dir().display().to_string(),
            refused(&[&std::env::temp_dir().display().to_string()]),
        ),
        ("joint_1=2.7,joint_2=-1.7", brabo.clone(), Expect::Runs),
        ("", urdf_path("miro.urdf"), Expect::Runs),
    ];
    for (joints, urdf, expect) in fk_cases {
        let label = format!(
            "fk --urdf {} --joints {joints:?}",
            Path::new(&urdf).file_name().unwrap_or_default().to_string_lossy()
        );
        add(label, expect, Box::new(move || fk_case(&urdf, joints)));
    }
    let urdf_text: &[(&str, &str, &[&str])] = &[
        ("empty URDF", "", &["case.urdf"]),
        ("not XML", "<robot name=\"r\"><link", &["case.urdf"]),
        (
            "joint naming a missing link",
            "<robot name=\"r\"><link name=\"a\"/><joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"zz\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint></robot>",
            &["case.urdf", "zz"],
        ),
        (
            "limits lower above upper",
            "<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/><joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><limit lower=\"1\" upper=\"-1\" effort=\"1\" velocity=\"1\"/></joint></robot>",
            &["case.urdf", "j"],
        ),
    ];
    for &(what, text, names) in urdf_text {
        add(
            format!("urdf: {what}"),
            refused(names),
            Box::new(move || robots::Robot::from_urdf_str(text, "case.urdf").map(|_| ()).map_err(err)),
        );
    }

    // --- disparity: flags.
    let base = "--left l.png --right r.png --out o.pfm --num-disparities 16";
    let disp: Vec<(String, Expect)> = vec![
        (format!("{base} --block-size 5 --algo bm --paths 8"), refused(&["--paths `8`", "bm"])),
        (format!("{base} --block-size 5 --algo sgbm --paths 4"), refused(&["--paths `4`", "3way"])),
        (format!("{base} --block-size 5 --algo census"), refused(&["--algo `census`"])),
        (format!("{base} --block-size 31 --algo sgbm"), refused(&["--block-size 31", "sgbm"])),
        (format!("{base} --block-size 5 --algo sgbm --repeat 0"), refused(&["--repeat"])),
        (format!("{base} --block-size 5 --algo sgbm --threads 0"), refused(&["--threads"])),
        (format!("{base} --block-size x --algo sgbm"), refused(&["--block-size"])),
        (format!("{base} --block-size 5 --algo sgbm --frobnicate"), refused(&["--frobnicate"])),
        (
            "--right r.png --out o.pfm --algo bm --num-disparities 16 --block-size 5".into(),
            refused(&["--left"]),
        ),
        (format!("{base} --block-size 5 --algo sgbm --paths 8"), Expect::Runs),
        (format!("{base} --block-size 11 --algo sgbm"), Expect::Runs),
    ];
    for (args, expect) in disp {
        add(format!("disparity {args}"), expect, Box::new(move || disparity_args(&args)));
    }
    let img = |w: usize, h: usize| stereo_vision::image::Image::<u8>::filled(w, h, 1, 100);
    add(
        "disparity: bm with --num-disparities 15".into(),
        refused(&["num_disparities", "15"]),
        Box::new(move || {
            let bm = stereo_vision::bm::StereoBm::new(stereo_vision::bm::StereoBmParams {
                num_disparities: 15,
                block_size: 5,
                ..Default::default()
            });
            bm.compute(&img(64, 32), &img(64, 32)).map(|_| ()).map_err(err)
        }),
    );
    add(
        "disparity: left and right of different sizes".into(),
        refused(&["size mismatch"]),
        Box::new(move || {
            let bm = stereo_vision::bm::StereoBm::new(stereo_vision::bm::StereoBmParams {
                num_disparities: 16,
                block_size: 5,
                ..Default::default()
            });
            bm.compute(&img(64, 32), &img(60, 32)).map(|_| ()).map_err(err)
        }),
    );
    add(
        "disparity: a missing PNG".into(),
        refused(&["/nonexistent/left.png"]),
        Box::new(|| stereo_vision::image::read_png_u8("/nonexistent/left.png").map(|_| ()).map_err(err)),
    );
    add(
        "disparity: a PNG that is text".into(),
        refused(&["left.png", "PNG"]),
        Box::new(|| {
            let d = scratch("png-text");
            let p = write(&d.join("left.png"), b"not a png at all");
            let r = stereo_vision::image::read_png_u8(&p).map(|_| ()).map_err(err);
            std::fs::remove_dir_all(&d).ok();
            r
        }),
    );
    add(
        "disparity: a directory as the PNG".into(),
        refused(&[&std::env::temp_dir().display().to_string()]),
        Box::new(|| stereo_vision::image::read_png_u8(std::env::temp_dir()).map(|_| ()).map_err(err)),
    );
    add(
        "pfm: a header of 99999999999 x 3".into(),
        refused(&["huge.pfm", "bad PFM", "expected 1199999999988"]),
        Box::new(|| {
            let d = scratch("pfm");
            let p = write(&d.join("huge.pfm"), b"Pf\n99999999999 3\n-1.0\n\0\0\0\0");
            let r = stereo_vision::image::read_pfm(&p).map(|_| ()).map_err(err);
            std::fs::remove_dir_all(&d).ok();
            r
        }),
    );

    // --- weights and checkpoints.
    add(
        "safetensors with a NaN weight".into(),
        refused(&["case.safetensors", "non-finite"]),
        Box::new(|| {
            let mut n = net();
            n.params_mut()[2] = f32::NAN;
            weights(&n.to_safetensors_bytes().map_err(err)?)
        }),
    );
    add(
        "safetensors of another shape".into(),
        refused(&["case.safetensors"]),
        Box::new(|| {
            let n = nets::Sequential::new(&nets::LayerSpec::mlp(&[3, 5, 2]), 1).map_err(err)?;
            weights(&n.to_safetensors_bytes().map_err(err)?)
        }),
    );
    add("safetensors: empty bytes".into(), refused(&["case.safetensors"]), Box::new(|| weights(b"")));
    add(
        "safetensors: truncated".into(),
        refused(&["case.safetensors"]),
        Box::new(|| {
            let b = net().to_safetensors_bytes().map_err(err)?;
            weights(&b[..b.len() / 2])
        }),
    );
    add(
        "safetensors: the same network".into(),
        Expect::Runs,
        Box::new(|| weights(&net().to_safetensors_bytes().map_err(err)?)),
    );
    add(
        "safetensors: a missing file".into(),
        refused(&["/nonexistent/w.safetensors"]),
        Box::new(|| net().load_safetensors(Path::new("/nonexistent/w.safetensors")).map_err(err)),
    );
    let ckpt_bytes: Vec<(&str, Vec<u8>, Vec<&str>)> = vec![
        ("empty", vec![], vec!["ckpt.bin", "truncated"]),
        ("garbage", b"hello world, not a checkpoint".to_vec(), vec!["ckpt.bin", "not a checkpoint"]),
        (
            "header only, payload missing",
            {
                let mut b = b"RLCKPT\0\x01".to_vec();
                b.extend_from_slice(&1000u64.to_le_bytes());
                b.extend_from_slice(&0u64.to_le_bytes());
                b
            },
            vec!["ckpt.bin", "truncated"],
        ),
        (
            "a flipped byte",
            {
                let mut s = rl_core::checkpoint::Sections::default();
                s.put("meta", b"{}".to_vec());
                let mut b = s.to_bytes();
                let n = b.len();
                b[n - 1] ^= 0x40;
                b
            },
            vec!["ckpt.bin", "corrupted"],
        ),
    ];
    for (what, bytes, names) in ckpt_bytes {
        add(
            format!("checkpoint: {what}"),
            refused(&names),
            Box::new(move || {
                let d = scratch(&format!("ckpt-{what}"));
                let p = write(&d.join("ckpt.bin"), &bytes);
                let r = checkpoint_file(&p);
                std::fs::remove_dir_all(&d).ok();
                r
            }),
        );
    }
    add(
        "checkpoint: a directory".into(),
        refused(&[&std::env::temp_dir().display().to_string()]),
        Box::new(|| checkpoint_file(&std::env::temp_dir())),
    );

    // --- writes: nothing the user saved is lost.
    add(
        "resume from a corrupted checkpoint: refused before the metrics are touched".into(),
        Expect::Keeps,
        Box::new(|| {
            let d = scratch("corrupt-ckpt");
            let out = d.join("run");
            let cfg = small_run(&out);
            std::fs::remove_file(out.join("complete.json")).map_err(err)?;
            let ck = out.join("checkpoint.bin");
            let mut b = std::fs::read(&ck).map_err(err)?;
            let n = b.len();
            b[n / 2] ^= 0xff;
            std::fs::write(&ck, &b).map_err(err)?;
            let before = snapshot(&out);
            let r = run_training_with(&cfg, &out, true, false);
            let after = snapshot(&out);
            std::fs::remove_dir_all(&d).ok();
            match r {
                Ok(_) => Err("the corrupted checkpoint was accepted".into()),
                Err(e) if !format!("{e:#}").contains("checkpoint.bin") => Err(format!("unclear: {e:#}")),
                Err(_) => lost(&before, &after),
            }
        }),
    );
    add(
        "resume from another configuration's checkpoint: refused, metrics kept".into(),
        Expect::Keeps,
        Box::new(|| {
            let d = scratch("foreign-ckpt");
            let (a, b) = (d.join("a"), d.join("b"));
            let cfg = small_run(&a);
            let other = TrainConfig { seed: 9, ..cfg.clone() };
            run_training(&other, &b).map_err(err)?;
            std::fs::remove_file(a.join("complete.json")).map_err(err)?;
            std::fs::copy(b.join("checkpoint.bin"), a.join("checkpoint.bin")).map_err(err)?;
            let before = snapshot(&a);
            let r = run_training_with(&cfg, &a, true, false);
            let after = snapshot(&a);
            std::fs::remove_dir_all(&d).ok();
            match r {
                Ok(_) => Err("a foreign checkpoint was accepted".into()),
                Err(_) => lost(&before, &after),
            }
        }),
    );
    add(
        "a second plan into a finished run's folder: refused, folder unchanged".into(),
        Expect::Keeps,
        Box::new(|| {
            let d = scratch("second-plan");
            let out = d.join("run");
            let cfg = small_run(&out);
            let before = snapshot(&out);
            let r = run_training_with(&TrainConfig { steps: 500, ..cfg }, &out, false, false);
            let after = snapshot(&out);
            std::fs::remove_dir_all(&d).ok();
            match r {
                Ok(_) => Err("the second plan ran into the folder".into()),
                Err(e) if !format!("{e:#}").contains("steps: 400 (in the folder) vs 500 (this run)") => {
                    Err(format!("unclear: {e:#}"))
                }
                Err(_) => lost(&before, &after),
            }
        }),
    );
    add(
        "the same plan again without --resume: refused, folder unchanged".into(),
        Expect::Keeps,
        Box::new(|| {
            let d = scratch("same-plan");
            let out = d.join("run");
            let cfg = small_run(&out);
            std::fs::remove_file(out.join("complete.json")).map_err(err)?;
            let before = snapshot(&out);
            let r = run_training_with(&cfg, &out, false, false);
            let after = snapshot(&out);
            std::fs::remove_dir_all(&d).ok();
            match r {
                Ok(_) => Err("the run was restarted over the old one".into()),
                Err(_) => lost(&before, &after),
            }
        }),
    );
    add(
        "--force: the old folder is moved aside intact".into(),
        Expect::Keeps,
        Box::new(|| {
            let d = scratch("force");
            let out = d.join("run");
            let cfg = small_run(&out);
            let before = snapshot(&out);
            run_training_with(&TrainConfig { steps: 500, ..cfg }, &out, false, true).map_err(err)?;
            let aside: Vec<PathBuf> = std::fs::read_dir(&d)
                .map_err(err)?
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("run.replaced-")))
                .collect();
            let r = match aside.as_slice() {
                [one] => lost(&before, &snapshot(one)),
                other => Err(format!("{} folders moved aside", other.len())),
            };
            std::fs::remove_dir_all(&d).ok();
            r
        }),
    );
    add(
        "a stale temporary file of a killed run is removed, the user's files kept".into(),
        Expect::Keeps,
        Box::new(|| {
            let d = scratch("stale-tmp");
            let out = d.join("run");
            let cfg = small_run(&out);
            std::fs::remove_file(out.join("complete.json")).map_err(err)?;
            write(&out.join(".summary.json.tmp4242-0"), b"torn");
            write(&out.join("notes.txt"), b"my notes");
            let before = snapshot(&out);
            run_training_with(&cfg, &out, true, false).map_err(err)?;
            let after = snapshot(&out);
            let tmp_left = out.join(".summary.json.tmp4242-0").exists();
            std::fs::remove_dir_all(&d).ok();
            if tmp_left {
                return Err("the stale .tmp file is still there".into());
            }
            let notes = "notes.txt".to_string();
            lost(&before.into_iter().filter(|(k, _)| *k == notes).collect(), &after)
        }),
    );
    add(
        "a folder of other files (no config.json) is not written into".into(),
        Expect::Keeps,
        Box::new(|| {
            let d = scratch("foreign-folder");
            write(&d.join("thesis.tex"), b"\\documentclass{article}");
            let before = snapshot(&d);
            let cfg = TrainConfig::from_toml(SMALL, "small.toml").map_err(err)?;
            let r = run_training(&cfg, &d);
            let after = snapshot(&d);
            std::fs::remove_dir_all(&d).ok();
            match r {
                Ok(_) => Err("a run was written into a folder of other files".into()),
                Err(e) if !format!("{e:#}").contains("holds no config.json") => {
                    Err(format!("unclear: {e:#}"))
                }
                Err(_) => lost(&before, &after),
            }
        }),
    );
    add(
        "a corrupted config.json: refused, not overwritten".into(),
        Expect::Keeps,
        Box::new(|| {
            let d = scratch("bad-config-json");
            let out = d.join("run");
            let cfg = small_run(&out);
            std::fs::write(out.join("config.json"), b"{ torn").map_err(err)?;
            let before = snapshot(&out);
            let r = run_training_with(&cfg, &out, true, false);
            let after = snapshot(&out);
            std::fs::remove_dir_all(&d).ok();
            match r {
                Ok(_) => Err("ran over an unreadable config.json".into()),
                Err(_) => lost(&before, &after),
            }
        }),
    );
    add(
        "a finished folder rerun with --resume: nothing redone, nothing changed".into(),
        Expect::Keeps,
        Box::new(|| {
            let d = scratch("finished-resume");
            let out = d.join("run");
            let cfg = small_run(&out);
            let before = snapshot(&out);
            run_training_with(&cfg, &out, true, false).map_err(err)?;
            let after = snapshot(&out);
            std::fs::remove_dir_all(&d).ok();
            lost(&before, &after)
        }),
    );
    add(
        "a run folder locked by a live process is refused, naming it and the pid".into(),
        refused(&["is in use by another run (process 1,", "hostile-"]),
        Box::new(|| {
            let d = scratch("live-lock");
            write(&d.join(".lock"), b"1");
            let r = RunFolder::open(&d, "x", &Value::Null, &Value::Null, false).map(|_| ()).map_err(err);
            std::fs::remove_dir_all(&d).ok();
            r
        }),
    );
    add(
        "floats written to a job's JSON read back bit for bit".into(),
        Expect::Keeps,
        Box::new(|| {
            let xs =
                [25.641025641025642f64, 0.1 + 0.2, 1.0 / 3.0, 5e-324, f64::MAX, -2.2250738585072014e-308];
            let bad: Vec<String> = xs
                .iter()
                .filter_map(|&x| {
                    let text = serde_json::to_string_pretty(&serde_json::json!({ "v": x })).ok()?;
                    let back: Value = serde_json::from_str(&text).ok()?;
                    let y = back["v"].as_f64()?;
                    (y.to_bits() != x.to_bits()).then(|| format!("{x:?} read back as {y:?}"))
                })
                .collect();
            if bad.is_empty() { Ok(()) } else { Err(bad.join(", ")) }
        }),
    );
    add(
        "xtask: the runner killed by a signal is said so".into(),
        refused(&["killed by signal 9", "SIGKILL", "--resume"]),
        Box::new(|| {
            let status = Command::new("sh").args(["-c", "kill -9 $$"]).status().map_err(err)?;
            match xtask_status::killed_by_signal("runner", &status) {
                Some(line) => Err(line),
                None => Ok(()),
            }
        }),
    );
    v
}

#[test]
fn hostile_inputs_are_refused_clearly_and_nothing_saved_is_lost() {
    let only = std::env::var("HOSTILE_ONLY").ok();
    let mut counts: std::collections::BTreeMap<&str, usize> = Default::default();
    let mut bad = Vec::new();
    let mut n = 0;
    for c in cases() {
        if only.as_ref().is_some_and(|o| !c.label.contains(o.as_str())) {
            continue;
        }
        n += 1;
        let r = catch_unwind(AssertUnwindSafe(|| (c.run)()));
        let (outcome, detail) = match (&c.expect, r) {
            (_, Err(p)) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()));
                (Outcome::Panic, msg.unwrap_or_default())
            }
            (Expect::Refused(_), Ok(Ok(()))) => (Outcome::Silent, "accepted".into()),
            (Expect::Refused(names), Ok(Err(e))) => {
                let missing: Vec<&String> = names.iter().filter(|k| !e.contains(k.as_str())).collect();
                if missing.is_empty() {
                    (Outcome::ClearError, e)
                } else {
                    (Outcome::Unclear, format!("does not name {missing:?}: {e}"))
                }
            }
            (Expect::Runs, Ok(Ok(()))) => (Outcome::Runs, String::new()),
            (Expect::Runs, Ok(Err(e))) => (Outcome::WronglyRefused, e),
            (Expect::Keeps, Ok(Ok(()))) => (Outcome::Kept, String::new()),
            (Expect::Keeps, Ok(Err(e))) => (Outcome::Loss, e),
        };
        let first_line = detail.lines().next().unwrap_or("").chars().take(160).collect::<String>();
        println!("{:<15} {}  | {first_line}", format!("{outcome:?}"), c.label);
        let key = match outcome {
            Outcome::ClearError => "clear errors",
            Outcome::Runs => "runs (valid input accepted)",
            Outcome::Kept => "writes kept",
            Outcome::Panic => "panics",
            Outcome::Silent => "silent results",
            Outcome::Unclear => "unclear errors",
            Outcome::WronglyRefused => "valid input refused",
            Outcome::Loss => "data losses",
        };
        *counts.entry(key).or_default() += 1;
        if !matches!(outcome, Outcome::ClearError | Outcome::Runs | Outcome::Kept) {
            bad.push(format!("{outcome:?}: {} — {detail}", c.label));
        }
    }
    println!("\ncases tried: {n}");
    for k in [
        "clear errors",
        "runs (valid input accepted)",
        "writes kept",
        "panics",
        "silent results",
        "unclear errors",
        "valid input refused",
        "data losses",
    ] {
        println!("{k:<28} {}", counts.get(k).copied().unwrap_or(0));
    }
    assert!(n > 0, "no case ran");
    assert!(bad.is_empty(), "{} case(s) not as promised:\n{}", bad.len(), bad.join("\n"));
}
