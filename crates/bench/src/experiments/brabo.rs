//! `cargo xtask experiment brabo`: the TAL BRABO camera-to-arm study of seed 002
//! (002_473b06e0ecfe874c.txt) end to end.
//!
//! 1. Vision ([`vision`]): the `brabo-workspace` overhead camera (tilted 26°) renders the table top
//!    with noise; the paper's colour segmentation (channel − grey, 3 × 3 median, thresholds 0.05 /
//!    0.18 / 0.1, blobs → centroids) and the fitted pixel → grid map of eq. A7 recover the cells of
//!    the paper's layout and of random layouts with 2, 3 and 4 obstacles (`vision.cells_correct` of
//!    `vision.cells_total`). The learners train on the layout the camera recovered.
//! 2. The grid world of the paper (7 × 10, N/S/E/W, +10 goal, +5 closer, −1 obstacle, +1 jump; the
//!    decisions of EXPERIMENTS.md, rl-core's `GridWorld`) with the paper's reward and with a
//!    potential-based "closer" term; both are reported.
//! 3. Four learners ([`learners`]) and the Table A4 one-at-a-time study around (5000 episodes, 300
//!    steps, learning rate 1, γ 0.99) over several seeds, beside the paper's Tables A4, 2, 3, 4.
//! 4. GA (population 50, 400 generations) and PSO (swarm 40, 800 iterations, 1.49) over the Table 5
//!    bounds, objective = greedy path length (mm) + a penalty when the path misses the goal; best
//!    beside Table 6.
//! 5. The arm ([`robot`]): the path by eq. 11 in robot mm at z = 300 mm, IK on `tal_brabo.urdf`
//!    within the joint limits, a timed joint trajectory, its speed profile and joint velocities.
//!
//! Decisions where the paper is silent or contradicts itself (all are config fields, written to
//! `config.json`):
//! - The deep learners' centre learning rate is 1e-4, not 1: Table A4's DQN and Double DQN rows at
//!   learning rate 0.0001 are identical to their centre rows (episodes 5000, steps 300, γ 0.99),
//!   while their rows at 1 are not; for Q-learning and SARSA the rows at 1 are the centre ones.
//! - Path length is the Euclidean length of the greedy cell path mapped by eq. 11; this reproduces
//!   the paper's 216.07 mm (the 12-move shortest path) and 198.16 mm (one cell short) exactly.
//! - The greedy path stops at the goal, at a revisit (a loop), or after the episode step limit.
//! - `average_reward` / `average_steps`: the mean over the last `average_window` training episodes
//!   (MATLAB's moving-average training statistics, window 5 by default).
//! - Tuning trains Q-learning (the paper does not say which learner the GA/PSO objective trained;
//!   20 050 and 32 040 deep trainings are out of reach), with the paper's reward.
//! - The robot follows the first of Double DQN, DQN, SARSA, Q-learning (seed 0, paper reward, then
//!   potential reward) whose greedy path reaches the goal.
//!
//! Sizes: `--quick` (≈2 min), default (≤ 10 min), `--full` (the paper's scale); a hidden `--tiny`
//! (through `rest`) is the end-to-end test's configuration. Other `rest` flags: `--no-tuning`,
//! `--no-sweep`, `--fit affine|projective`,
//! `--deep-episode-scale X` (multiplies the deep learners' episodes), `--seq-len N`, `--train-freq N`.

pub mod figures;
pub mod learners;
pub mod paper;
pub mod robot;
pub mod vision;

use super::{ExperimentOptions, Size};
use crate::plot::{PALETTE, Series, Style, line_chart};
use crate::results::{git_describe, write_atomic, write_json};
use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use learners::{Algo, DeepConfig, Hyper, Reward, RunResult};
use rayon::prelude::*;
use rl_core::envs::gridworld::{GridConfig, GridWorld};
use rl_core::search::{GaConfig, Param, PsoConfig, SearchResult, ga_minimize, pso_minimize};
use serde::Serialize;
use serde_json::{Value, json};
use sim_worlds::brabo::{BraboLayout, BraboWorkspace};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Mutex;
use std::time::Instant;

/// The study's one-at-a-time values (Table A4).
#[derive(Debug, Clone, Serialize)]
pub struct StudyConfig {
    pub episodes: Vec<u64>,
    pub steps_per_episode: Vec<u64>,
    pub learning_rate_tabular: Vec<f64>,
    pub learning_rate_deep: Vec<f64>,
    pub gamma: Vec<f64>,
    /// Centre of the study for Q-learning and SARSA.
    pub centre_tabular: Hyper,
    /// Centre for DQN and Double DQN (learning rate 1e-4, see the module doc).
    pub centre_deep: Hyper,
    /// The deep learners' episode counts are multiplied by this (1 = the paper's).
    pub deep_episode_scale: f64,
    /// Run the whole one-at-a-time study (else only the centre).
    pub sweep: bool,
    /// Also sweep Q-learning and SARSA with the potential-based reward.
    pub sweep_potential_tabular: bool,
}

/// The GA / PSO tuning.
#[derive(Debug, Clone, Serialize)]
pub struct TuningConfig {
    pub enabled: bool,
    pub algo: Algo,
    pub reward: Reward,
    pub ga: GaConfig,
    pub pso: PsoConfig,
    /// (name, low, high) of episodes, steps per episode, learning rate, γ (Table 5).
    pub bounds: Vec<(String, f64, f64)>,
    /// Added (mm) to the path length when the greedy path misses the goal, plus its goal error.
    pub miss_penalty_mm: f64,
}

/// Every parameter of a run (written to `config.json`).
#[derive(Debug, Clone, Serialize)]
pub struct BraboConfig {
    pub size: String,
    pub seeds: Vec<u64>,
    pub layout: GridConfig,
    pub study: StudyConfig,
    pub deep: DeepConfig,
    pub average_window: usize,
    pub vision: vision::VisionConfig,
    pub tuning: TuningConfig,
    pub robot: robot::RobotConfig,
    /// Layouts of Fig. 14/15 (recovered by the camera) trained with this learner.
    pub layouts_algo: Algo,
}

fn hyper(episodes: u64, steps: u64, lr: f64, gamma: f64) -> Hyper {
    Hyper { episodes, steps_per_episode: steps, learning_rate: lr, gamma }
}

impl BraboConfig {
    /// The configuration of a size (`tiny` is the end-to-end test's).
    pub fn for_size(size: &str) -> Result<Self> {
        let table5 = paper::TABLE_5.iter().map(|(n, l, h)| (n.to_string(), *l, *h)).collect::<Vec<_>>();
        let mut c = BraboConfig {
            size: size.into(),
            seeds: vec![0, 1, 2],
            layout: GridConfig::brabo(),
            study: StudyConfig {
                episodes: vec![1000, 3000, 5000],
                steps_per_episode: vec![50, 100, 300],
                learning_rate_tabular: vec![0.0001, 0.2, 1.0],
                learning_rate_deep: vec![0.0001, 0.2, 1.0],
                gamma: vec![0.01, 0.5, 0.99],
                centre_tabular: hyper(5000, 300, 1.0, 0.99),
                centre_deep: hyper(5000, 300, 1e-4, 0.99),
                deep_episode_scale: 1.0,
                sweep: true,
                sweep_potential_tabular: true,
            },
            deep: DeepConfig::default(),
            average_window: 5,
            vision: vision::VisionConfig::default(),
            tuning: TuningConfig {
                enabled: true,
                algo: Algo::QLearning,
                reward: Reward::Paper,
                ga: GaConfig::default(),
                pso: PsoConfig::default(),
                bounds: table5,
                miss_penalty_mm: 10_000.0,
            },
            robot: robot::RobotConfig::default(),
            layouts_algo: Algo::DoubleDqn,
        };
        match size {
            "tiny" => {
                c.seeds = vec![0];
                c.study.episodes = vec![20, 30, 40];
                c.study.steps_per_episode = vec![20, 30, 50];
                c.study.centre_tabular = hyper(40, 50, 1.0, 0.99);
                c.study.centre_deep = hyper(40, 50, 1e-3, 0.99);
                c.study.deep_episode_scale = 0.25;
                c.study.sweep = false;
                c.study.sweep_potential_tabular = false;
                c.deep.batch_size = 16;
                c.vision.random_layouts_per_count = 1;
                c.tuning.ga = GaConfig { population: 3, generations: 1, ..GaConfig::default() };
                c.tuning.pso = PsoConfig { swarm: 3, iterations: 1, ..PsoConfig::default() };
                c.tuning.bounds = vec![
                    ("episodes".into(), 20.0, 60.0),
                    ("steps_per_episode".into(), 20.0, 50.0),
                    ("learning_rate".into(), 0.0, 1.0),
                    ("gamma".into(), 0.0, 1.0),
                ];
            }
            "quick" => {
                c.seeds = vec![0, 1];
                c.study.deep_episode_scale = 0.1;
                c.tuning.ga = GaConfig { population: 10, generations: 5, ..GaConfig::default() };
                c.tuning.pso = PsoConfig { swarm: 8, iterations: 6, ..PsoConfig::default() };
                c.vision.random_layouts_per_count = 3;
            }
            "default" => {
                c.study.deep_episode_scale = 0.4;
                c.tuning.ga = GaConfig { population: 20, generations: 40, ..GaConfig::default() };
                c.tuning.pso = PsoConfig { swarm: 16, iterations: 50, ..PsoConfig::default() };
            }
            "full" => {
                c.seeds = vec![0, 1, 2, 3, 4];
                c.vision.random_layouts_per_count = 10;
            }
            other => bail!("brabo: unknown size `{other}`; expected tiny, quick, default or full"),
        }
        Ok(c)
    }

    /// Apply the experiment's own `rest` flags.
    fn apply_rest(&mut self, rest: &[String]) -> Result<()> {
        let mut it = rest.iter();
        while let Some(flag) = it.next() {
            match flag.as_str() {
                "--tiny" => {}
                "--fit" => {
                    self.vision.fit = match it.next().map(String::as_str) {
                        Some("affine") => vision::FitModel::Affine,
                        Some("projective") => vision::FitModel::Projective,
                        v => bail!("brabo: --fit expects affine or projective, got {v:?}"),
                    }
                }
                "--no-tuning" => self.tuning.enabled = false,
                "--no-sweep" => self.study.sweep = false,
                "--deep-episode-scale" => self.study.deep_episode_scale = next_num(&mut it, flag)?,
                "--seq-len" => self.deep.seq_len = next_num(&mut it, flag)? as usize,
                "--train-freq" => self.deep.train_freq = next_num(&mut it, flag)? as u64,
                "--ga" => {
                    self.tuning.ga.population = next_num(&mut it, flag)? as usize;
                    self.tuning.ga.generations = next_num(&mut it, "--ga generations")? as usize;
                }
                "--pso" => {
                    self.tuning.pso.swarm = next_num(&mut it, flag)? as usize;
                    self.tuning.pso.iterations = next_num(&mut it, "--pso iterations")? as usize;
                }
                other => bail!(
                    "brabo: unknown flag `{other}`; known: --tiny, --no-tuning, --no-sweep, \
                     --fit affine|projective, --deep-episode-scale X, --seq-len N, --train-freq N, --ga POP GENS, --pso SWARM ITERS"
                ),
            }
        }
        Ok(())
    }

    /// The centre of `algo`'s study, with the deep episode scale applied.
    fn centre(&self, algo: Algo) -> Hyper {
        if algo.is_deep() { self.scale_deep(self.study.centre_deep) } else { self.study.centre_tabular }
    }

    fn scale_deep(&self, mut h: Hyper) -> Hyper {
        h.episodes = ((h.episodes as f64 * self.study.deep_episode_scale).round() as u64).max(1);
        h
    }

    /// The one-at-a-time points of `algo`: (parameter, value, hyper), the centre under "centre".
    fn study_points(&self, algo: Algo, sweep: bool) -> Vec<(String, f64, Hyper)> {
        let c = if algo.is_deep() { self.study.centre_deep } else { self.study.centre_tabular };
        let mut v = vec![("centre".to_string(), f64::NAN, c)];
        if sweep {
            let lrs = if algo.is_deep() {
                &self.study.learning_rate_deep
            } else {
                &self.study.learning_rate_tabular
            };
            for &e in &self.study.episodes {
                v.push(("episodes".into(), e as f64, Hyper { episodes: e, ..c }));
            }
            for &s in &self.study.steps_per_episode {
                v.push(("steps_per_episode".into(), s as f64, Hyper { steps_per_episode: s, ..c }));
            }
            for &l in lrs {
                v.push(("learning_rate".into(), l, Hyper { learning_rate: l, ..c }));
            }
            for &g in &self.study.gamma {
                v.push(("gamma".into(), g, Hyper { gamma: g, ..c }));
            }
        }
        if algo.is_deep() {
            for p in &mut v {
                p.2 = self.scale_deep(p.2);
            }
        }
        v
    }
}

fn next_num(it: &mut std::slice::Iter<'_, String>, name: &str) -> Result<f64> {
    let v = it.next().with_context(|| format!("brabo: {name} needs a value"))?;
    v.parse::<f64>().with_context(|| format!("brabo: {name} expects a number, got `{v}`"))
}

fn size_name(opts: &ExperimentOptions) -> &'static str {
    if opts.rest.iter().any(|f| f == "--tiny") {
        return "tiny";
    }
    match opts.size {
        Size::Quick => "quick",
        Size::Default => "default",
        Size::Full => "full",
    }
}

fn mix(a: u64, b: u64) -> u64 {
    rl_core::search::eval_seed(a, 0xB4AB0, b)
}

fn same_hyper(a: &Hyper, b: &Hyper) -> bool {
    a.episodes == b.episodes
        && a.steps_per_episode == b.steps_per_episode
        && a.learning_rate.to_bits() == b.learning_rate.to_bits()
        && a.gamma.to_bits() == b.gamma.to_bits()
}

/// One training job of the study.
#[derive(Debug, Clone)]
struct Job {
    algo: Algo,
    reward: Reward,
    hyper: Hyper,
    seed: u64,
    /// Index into the seed list.
    seed_idx: usize,
}

fn bar(opts: &ExperimentOptions, len: u64, what: &str) -> ProgressBar {
    if !opts.progress {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len);
    if let Ok(s) = ProgressStyle::with_template("{prefix:>12} [{elapsed_precise}] {bar:40} {pos}/{len} {msg}")
    {
        b.set_style(s);
    }
    b.set_prefix(what.to_string());
    b
}

fn cells_u(v: &[(u32, u32)]) -> Vec<(usize, usize)> {
    v.iter().map(|&(r, c)| (r as usize, c as usize)).collect()
}

fn grid_from_layout(l: &BraboLayout, rows: usize, cols: usize) -> GridConfig {
    GridConfig {
        rows,
        cols,
        start: (l.start.0 as usize, l.start.1 as usize),
        goal: (l.goal.0 as usize, l.goal.1 as usize),
        obstacles: cells_u(&l.obstacles),
        ..GridConfig::brabo()
    }
}

/// Mean over seeds of the run figures.
#[derive(Debug, Clone, Serialize)]
struct Agg {
    n: usize,
    path_length_mm: f64,
    reaches_goal: f64,
    goal_error_mm: f64,
    average_reward: f64,
    average_steps: f64,
    total_agent_steps: f64,
    train_s: f64,
}

fn aggregate(runs: &[&RunResult]) -> Agg {
    let m =
        |f: &dyn Fn(&RunResult) -> f64| crate::stats::mean(&runs.iter().map(|r| f(r)).collect::<Vec<_>>());
    Agg {
        n: runs.len(),
        path_length_mm: m(&|r| r.path_length_mm),
        reaches_goal: m(&|r| r.reaches_goal as u8 as f64),
        goal_error_mm: m(&|r| r.goal_error_mm),
        average_reward: m(&|r| r.average_reward),
        average_steps: m(&|r| r.average_steps),
        total_agent_steps: m(&|r| r.total_agent_steps as f64),
        train_s: m(&|r| r.train_s),
    }
}

fn ci(runs: &[&RunResult], f: impl Fn(&RunResult) -> f64) -> f64 {
    crate::stats::ci95_half_width(&runs.iter().map(|r| f(r)).collect::<Vec<_>>())
}

fn fmt_opt(v: f64, prec: usize) -> String {
    if v.is_finite() { format!("{v:.prec$}") } else { "–".into() }
}

/// Run the experiment.
pub fn run(opts: &ExperimentOptions) -> Result<()> {
    let t_all = Instant::now();
    let size = size_name(opts);
    let mut cfg = BraboConfig::for_size(size)?;
    cfg.apply_rest(&opts.rest)?;
    if let Some(n) = opts.seeds {
        if n == 0 {
            bail!("brabo: --seeds must be at least 1");
        }
        cfg.seeds = (0..n as u64).collect();
    }
    let out = opts.out_dir("brabo");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let threads = rayon::current_num_threads();
    eprintln!(
        "brabo ({size}): {} seed(s), {threads} thread(s), results in {}",
        cfg.seeds.len(),
        out.display()
    );
    let mut timings: BTreeMap<String, f64> = BTreeMap::new();

    // 1. Vision.
    let t = Instant::now();
    let ws = BraboWorkspace::new().context("loading the brabo-workspace scene")?;
    let (vis, paper_img) = vision::evaluate(&ws, &cfg.vision, cfg.seeds[0])?;
    let (rows, cols) = (ws.grid().rows as usize, ws.grid().cols as usize);
    let paper_case = &vis.cases[0];
    let seen_layout = paper_case.recovered.layout();
    let layout = match &seen_layout {
        Some(l) if paper_case.cells_correct == paper_case.cells_total => grid_from_layout(l, rows, cols),
        _ => {
            eprintln!(
                "brabo: WARNING the camera did not recover the paper's layout; training on the true layout"
            );
            cfg.layout.clone()
        }
    };
    cfg.layout = layout.clone();
    timings.insert("vision".into(), t.elapsed().as_secs_f64());
    eprintln!(
        "vision: {}/{} cells correct over {} images ({} exact), calibration RMS {:.3} cells",
        vis.cells_correct,
        vis.cells_total,
        vis.cases.len(),
        vis.layouts_exact,
        vis.calibration.rms_residual_cells
    );

    // 2. The study.
    let t = Instant::now();
    let mut jobs: Vec<Job> = Vec::new();
    let mut points: Vec<(Algo, Reward, String, f64, Hyper)> = Vec::new();
    for algo in Algo::ALL {
        for reward in Reward::ALL {
            let sweep = cfg.study.sweep
                && (reward == Reward::Paper || (!algo.is_deep() && cfg.study.sweep_potential_tabular));
            for (param, value, h) in cfg.study_points(algo, sweep) {
                points.push((algo, reward, param, value, h));
            }
        }
    }
    let mut unique: Vec<(Algo, Reward, Hyper)> = Vec::new();
    for (a, r, _, _, h) in &points {
        if !unique.iter().any(|(a2, r2, h2)| a2 == a && r2 == r && same_hyper(h, h2)) {
            unique.push((*a, *r, *h));
        }
    }
    for (k, (a, r, h)) in unique.iter().enumerate() {
        for (i, &s) in cfg.seeds.iter().enumerate() {
            jobs.push(Job { algo: *a, reward: *r, hyper: *h, seed: mix(s, k as u64), seed_idx: i });
        }
    }
    // Longest first, for a balanced parallel schedule; results do not depend on the order.
    let cost = |j: &Job| {
        (j.hyper.episodes * j.hyper.steps_per_episode) as f64 * if j.algo.is_deep() { 1000.0 } else { 1.0 }
    };
    jobs.sort_by(|a, b| cost(b).total_cmp(&cost(a)));
    let pb = bar(opts, jobs.len() as u64, "study");
    let results: Vec<Result<RunResult>> = jobs
        .par_iter()
        .map(|j| {
            let r =
                learners::train(j.algo, &layout, j.reward, j.hyper, &cfg.deep, cfg.average_window, j.seed);
            pb.inc(1);
            pb.set_message(format!("{} {}", j.algo.key(), j.reward.key()));
            r
        })
        .collect();
    pb.finish_and_clear();
    let mut runs: Vec<(usize, RunResult)> = Vec::new();
    for (j, r) in jobs.iter().zip(results) {
        let r = r.with_context(|| format!("training {} ({:?})", j.algo.key(), j.hyper))?;
        runs.push((j.seed_idx, r));
    }
    timings.insert("study".into(), t.elapsed().as_secs_f64());
    let select = |algo: Algo, reward: Reward, h: &Hyper| -> Vec<&RunResult> {
        runs.iter()
            .filter(|(_, r)| r.algo == algo && r.reward == reward && same_hyper(&r.hyper, h))
            .map(|(_, r)| r)
            .collect()
    };
    let seed0 = |algo: Algo, reward: Reward, h: &Hyper| -> Option<&RunResult> {
        runs.iter()
            .find(|(s, r)| *s == 0 && r.algo == algo && r.reward == reward && same_hyper(&r.hyper, h))
            .map(|(_, r)| r)
    };

    // 3. The layouts of Fig. 14/15, as the camera recovered them (the first reachable of each count).
    let t = Instant::now();
    let mut layout_runs: Vec<(String, GridConfig, RunResult)> = Vec::new();
    {
        let mut picked: Vec<(String, GridConfig)> = Vec::new();
        for n in 2..=4 {
            let found =
                vis.cases.iter().filter(|c| c.name.starts_with(&format!("random_{n}_"))).find_map(|c| {
                    let l = c.recovered.layout()?;
                    let g = grid_from_layout(&l, rows, cols);
                    GridWorld::new(g.clone()).ok()?.shortest_path_len()?;
                    Some((format!("{n}_obstacles ({})", c.name), g))
                });
            picked.extend(found);
        }
        let h = cfg.centre(cfg.layouts_algo);
        let pb = bar(opts, picked.len() as u64, "layouts");
        let res: Vec<Result<RunResult>> = picked
            .par_iter()
            .enumerate()
            .map(|(i, (_, g))| {
                let r = learners::train(
                    cfg.layouts_algo,
                    g,
                    Reward::Paper,
                    h,
                    &cfg.deep,
                    cfg.average_window,
                    mix(cfg.seeds[0], 900 + i as u64),
                );
                pb.inc(1);
                r
            })
            .collect();
        pb.finish_and_clear();
        for ((name, g), r) in picked.into_iter().zip(res) {
            layout_runs.push((name, g, r?));
        }
    }
    timings.insert("layouts".into(), t.elapsed().as_secs_f64());

    // 4. Tuning.
    let t = Instant::now();
    let mut tuning: BTreeMap<&str, (SearchResult, Option<RunResult>)> = BTreeMap::new();
    if cfg.tuning.enabled {
        let space: Vec<Param> = cfg
            .tuning
            .bounds
            .iter()
            .map(|(n, l, h)| {
                if n == "episodes" || n == "steps_per_episode" {
                    Param::int(n, *l as i64, *h as i64)
                } else {
                    Param::real(n, *l, *h)
                }
            })
            .collect();
        let tc = cfg.tuning.clone();
        for which in ["ga", "pso"] {
            let evals = match which {
                "ga" => tc.ga.population * (tc.ga.generations + 1),
                _ => tc.pso.swarm * (tc.pso.iterations + 1),
            };
            let pb = bar(opts, evals as u64, which);
            let log: Mutex<Vec<(Vec<f64>, f64, RunResult)>> = Mutex::new(Vec::new());
            let f = |x: &[f64], s: u64| -> f64 {
                let h = hyper(x[0].max(1.0) as u64, x[1].max(1.0) as u64, x[2], x[3]);
                let v =
                    match learners::train(tc.algo, &layout, tc.reward, h, &cfg.deep, cfg.average_window, s) {
                        Ok(r) => {
                            let fit = r.path_length_mm
                                + if r.reaches_goal { 0.0 } else { tc.miss_penalty_mm + r.goal_error_mm };
                            let mut slim = r;
                            slim.returns = Vec::new();
                            slim.lengths = Vec::new();
                            if let Ok(mut l) = log.lock() {
                                l.push((x.to_vec(), fit, slim));
                            }
                            fit
                        }
                        Err(_) => f64::INFINITY,
                    };
                pb.inc(1);
                v
            };
            let mut ga = tc.ga.clone();
            ga.seed = mix(cfg.seeds[0], 0x6A);
            let mut pso = tc.pso.clone();
            pso.seed = mix(cfg.seeds[0], 0x950);
            let res = match which {
                "ga" => ga_minimize(&space, &ga, f)?,
                _ => pso_minimize(&space, &pso, f)?,
            };
            pb.finish_and_clear();
            let log = log.into_inner().unwrap_or_default();
            let best_run = log
                .into_iter()
                .find(|(x, fit, _)| {
                    x.iter().zip(&res.best).all(|(a, b)| a.to_bits() == b.to_bits())
                        && fit.to_bits() == res.best_fitness.to_bits()
                })
                .map(|e| e.2);
            eprintln!(
                "tuning {which}: best {:?} fitness {:.2} ({} evaluations)",
                res.best, res.best_fitness, res.evaluations
            );
            tuning.insert(which, (res, best_run));
        }
    }
    timings.insert("tuning".into(), t.elapsed().as_secs_f64());

    // 5. The arm.
    let t = Instant::now();
    let mut source = None;
    'pick: for reward in Reward::ALL {
        for algo in [Algo::DoubleDqn, Algo::Dqn, Algo::Sarsa, Algo::QLearning] {
            if let Some(r) = seed0(algo, reward, &cfg.centre(algo))
                && r.reaches_goal
            {
                source = Some(r);
                break 'pick;
            }
        }
    }
    let source = match source {
        Some(s) => s,
        None => seed0(Algo::DoubleDqn, Reward::Paper, &cfg.centre(Algo::DoubleDqn))
            .context("no Double DQN run")?,
    };
    let arm_path =
        if source.path.len() >= 2 { source.path.clone() } else { vec![source.path[0], source.path[0]] };
    let brabo = robots::assets::tal_brabo().context("loading tal_brabo.urdf")?;
    let arm = robot::follow_path(&brabo, &arm_path, &cfg.robot)?;
    timings.insert("robot".into(), t.elapsed().as_secs_f64());
    let start_mm = robot::grid_to_robot_mm(layout.start);

    // 6. Outputs.
    let t = Instant::now();
    let centre_summary = |reward: Reward| -> Value {
        let mut m = serde_json::Map::new();
        for algo in Algo::ALL {
            let rs = select(algo, reward, &cfg.centre(algo));
            let a = aggregate(&rs);
            m.insert(
                algo.key().into(),
                json!({
                    "path_length_mm": a.path_length_mm,
                    "path_length_mm_ci95": ci(&rs, |r| r.path_length_mm),
                    "reaches_goal": a.reaches_goal >= 0.5,
                    "reaches_goal_fraction": a.reaches_goal,
                    "goal_error_mm": a.goal_error_mm,
                    "average_reward": a.average_reward,
                    "average_steps": a.average_steps,
                    "total_agent_steps": a.total_agent_steps,
                    "total_agent_steps_ci95": ci(&rs, |r| r.total_agent_steps as f64),
                    "train_s": a.train_s,
                    "seeds": a.n,
                    "hyper": cfg.centre(algo),
                    "paths_seed0": seed0(algo, reward, &cfg.centre(algo)).map(|r| r.path.clone()),
                }),
            );
        }
        Value::Object(m)
    };
    // Ordering: goal reached (fraction of seeds) first, then goal error, then total agent steps.
    let rank = |reward: Reward| -> Vec<Algo> {
        let mut v: Vec<(Algo, Agg)> =
            Algo::ALL.iter().map(|&a| (a, aggregate(&select(a, reward, &cfg.centre(a))))).collect();
        v.sort_by(|x, y| {
            y.1.reaches_goal
                .total_cmp(&x.1.reaches_goal)
                .then(x.1.goal_error_mm.total_cmp(&y.1.goal_error_mm))
                .then(x.1.total_agent_steps.total_cmp(&y.1.total_agent_steps))
        });
        v.into_iter().map(|(a, _)| a).collect()
    };
    let order_paper = rank(Reward::Paper);
    let order_potential = rank(Reward::Potential);
    let ordering_reproduced = order_paper.iter().map(|a| a.key()).eq(paper::ORDERING.iter().copied());

    let tuning_json = |which: &str| -> Value {
        match tuning.get(which) {
            Some((res, run)) => json!({
                "best": {
                    "episodes": res.best[0],
                    "steps_per_episode": res.best[1],
                    "learning_rate": res.best[2],
                    "gamma": res.best[3],
                    "path_length_mm": run.as_ref().map(|r| r.path_length_mm),
                    "reaches_goal": run.as_ref().map(|r| r.reaches_goal),
                    "fitness": res.best_fitness,
                },
                "evaluations": res.evaluations,
                "history": res.history,
                "paper": if which == "ga" { paper::TABLE_6_GA } else { paper::TABLE_6_PSO },
            }),
            None => json!({"skipped": true}),
        }
    };
    let summary = json!({
        "experiment": "brabo",
        "size": size,
        "seeds": cfg.seeds,
        "threads": threads,
        "results": centre_summary(Reward::Paper),
        "results_potential": centre_summary(Reward::Potential),
        "ordering": {
            "paper": paper::ORDERING,
            "ours_paper_reward": order_paper.iter().map(|a| a.key()).collect::<Vec<_>>(),
            "ours_potential_reward": order_potential.iter().map(|a| a.key()).collect::<Vec<_>>(),
            "reproduced": ordering_reproduced,
            "rule": "goal reached (fraction of seeds), then goal error, then total agent steps",
        },
        "tuning": { "algo": cfg.tuning.algo.key(), "ga": tuning_json("ga"), "pso": tuning_json("pso") },
        "vision": {
            "cells_correct": vis.cells_correct,
            "cells_total": vis.cells_total,
            "images": vis.cases.len(),
            "layouts_exact": vis.layouts_exact,
            "paper_layout_recovered": paper_case.cells_correct == paper_case.cells_total,
            "calibration_rms_cells": vis.calibration.rms_residual_cells,
            "calibration_max_cells": vis.calibration.max_residual_cells,
            "calibration_fit": cfg.vision.fit,
            "calibration_affine_rms_cells": vis.calibration.affine_rms_residual_cells,
            "calibration_affine_max_cells": vis.calibration.affine_max_residual_cells,
            "pixel_to_grid_4x4": vis.calibration.transform.as_4x4(),
            "camera_tilt_deg": vis.camera_tilt_deg,
        },
        "robot": {
            "start_mm": [start_mm.0, start_mm.1],
            "start_mm_paper": [paper::START_MM.0, paper::START_MM.1],
            "z_mm": cfg.robot.z_mm,
            "path_source": format!("{} ({} reward, seed {})", source.algo.key(), source.reward.key(), cfg.seeds[0]),
            "waypoints_mm": arm.waypoints_mm,
            "max_ik_error_mm": arm.max_ik_error_mm,
            "within_joint_limits": arm.within_limits,
            "duration_s": arm.duration_s,
            "max_joint_speed_rad_s": arm.max_joint_speed_rad_s,
            "max_speed_mm_s": arm.max_speed_mm_s,
        },
        "layouts": layout_runs.iter().map(|(n, g, r)| json!({
            "name": n, "algo": r.algo.key(), "start": g.start, "goal": g.goal, "obstacles": g.obstacles,
            "path": r.path, "path_length_mm": r.path_length_mm, "reaches_goal": r.reaches_goal,
            "goal_error_mm": r.goal_error_mm,
            "shortest_mm": GridWorld::new(g.clone()).ok().and_then(|w| w.shortest_path_len()),
        })).collect::<Vec<_>>(),
        "timings_s": timings,
        "wall_s": t_all.elapsed().as_secs_f64(),
        "git": git_describe(),
    });

    // CSVs.
    let mut csv = String::from(
        "algo,reward,parameter,value,seed,episodes,steps_per_episode,learning_rate,gamma,path_length_mm,reaches_goal,goal_error_mm,average_reward,average_steps,total_agent_steps,train_s,path\n",
    );
    for (algo, reward, param, value, h) in &points {
        for (s, r) in
            runs.iter().filter(|(_, r)| r.algo == *algo && r.reward == *reward && same_hyper(&r.hyper, h))
        {
            let path: Vec<String> = r.path.iter().map(|(a, b)| format!("{a}:{b}")).collect();
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{},{},{},{:.3},{},{:.3},{:.3},{:.3},{},{:.4},{}",
                algo.key(),
                reward.key(),
                param,
                value,
                cfg.seeds[*s],
                h.episodes,
                h.steps_per_episode,
                h.learning_rate,
                h.gamma,
                r.path_length_mm,
                r.reaches_goal,
                r.goal_error_mm,
                r.average_reward,
                r.average_steps,
                r.total_agent_steps,
                r.train_s,
                path.join(" ")
            );
        }
    }
    write_atomic(&out.join("study.csv"), csv.as_bytes())?;
    let mut curves = String::from("algo,reward,episode,return,steps\n");
    for algo in Algo::ALL {
        for reward in Reward::ALL {
            if let Some(r) = seed0(algo, reward, &cfg.centre(algo)) {
                for (i, (ret, len)) in r.returns.iter().zip(&r.lengths).enumerate() {
                    let _ = writeln!(curves, "{},{},{},{},{}", algo.key(), reward.key(), i, ret, len);
                }
            }
        }
    }
    write_atomic(&out.join("curves.csv"), curves.as_bytes())?;
    let mut vcsv = String::from(
        "image,truth_start,truth_goal,truth_obstacles,found_start,found_goal,found_obstacles,cells_correct,cells_total,max_rounding_cells\n",
    );
    let fmt_cells =
        |v: &[(u32, u32)]| v.iter().map(|(a, b)| format!("{a}:{b}")).collect::<Vec<_>>().join(" ");
    for c in &vis.cases {
        let _ = writeln!(
            vcsv,
            "{},{},{},{},{},{},{},{},{},{:.3}",
            c.name,
            fmt_cells(&[c.truth.start]),
            fmt_cells(&[c.truth.goal]),
            fmt_cells(&c.truth.obstacles),
            fmt_cells(&c.recovered.start),
            fmt_cells(&c.recovered.goal),
            fmt_cells(&c.recovered.obstacles),
            c.cells_correct,
            c.cells_total,
            c.recovered.max_rounding_cells
        );
    }
    write_atomic(&out.join("vision.csv"), vcsv.as_bytes())?;
    let mut rcsv = String::from("t_s,speed_mm_s,qd1,qd2,qd3,qd4,qd5\n");
    for (i, t) in arm.t.iter().enumerate() {
        let qd: Vec<String> = arm.qd[i].iter().map(|v| format!("{v:.6}")).collect();
        let _ = writeln!(rcsv, "{t:.4},{:.4},{}", arm.speed_mm_s[i], qd.join(","));
    }
    write_atomic(&out.join("robot_trajectory.csv"), rcsv.as_bytes())?;
    let mut wcsv = String::from("cell_row,cell_col,x_mm,y_mm,z_mm,q1,q2,q3,q4,q5\n");
    for (i, w) in arm.waypoints_mm.iter().enumerate() {
        let q: Vec<String> = arm.joints[i].iter().map(|v| format!("{v:.6}")).collect();
        let _ = writeln!(
            wcsv,
            "{},{},{:.3},{:.3},{:.1},{}",
            arm_path[i].0,
            arm_path[i].1,
            w[0],
            w[1],
            w[2],
            q.join(",")
        );
    }
    write_atomic(&out.join("robot_waypoints.csv"), wcsv.as_bytes())?;
    let mut tcsv = String::from("search,iteration,best_fitness\n");
    for (which, (res, _)) in &tuning {
        for (i, v) in res.history.iter().enumerate() {
            let _ = writeln!(tcsv, "{which},{i},{v}");
        }
    }
    write_atomic(&out.join("tuning.csv"), tcsv.as_bytes())?;

    // Figures.
    write_figures(&out, &cfg, &layout, &vis, &paper_img, &runs, &layout_runs, &arm, &arm_path, &tuning)?;

    // Config, summary, report.
    let config = json!({
        "experiment": "brabo",
        "config": cfg,
        "seeds": cfg.seeds,
        "git_describe": git_describe(),
        "threads": threads,
        "rest": opts.rest,
        "scene": "assets/scenes/brabo_workspace.toml",
        "robot_urdf": "assets/robots/tal_brabo.urdf",
    });
    write_json(&out.join("config.json"), &config)?;
    let report = report_md(&cfg, &summary, &runs, &points, &vis, &tuning, &layout_runs, &arm);
    write_atomic(&out.join("report.md"), report.as_bytes())?;
    timings.insert("outputs".into(), t.elapsed().as_secs_f64());
    let mut summary = summary;
    summary["timings_s"] = json!(timings);
    summary["wall_s"] = json!(t_all.elapsed().as_secs_f64());
    write_json(&out.join("summary.json"), &summary)?;
    println!("{}", console_table(&cfg, &runs));
    println!(
        "ordering (paper reward): {} — paper: Double DQN > DQN > SARSA > Q-learning — reproduced: {}",
        order_paper.iter().map(|a| a.label()).collect::<Vec<_>>().join(" > "),
        ordering_reproduced
    );
    println!(
        "vision {}/{} cells; start (1,1) → ({:.3}, {:.3}) mm; arm max joint speed {:.3} rad/s; wall {:.1} s; {}",
        vis.cells_correct,
        vis.cells_total,
        start_mm.0,
        start_mm.1,
        arm.max_joint_speed_rad_s,
        t_all.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}

fn console_table(cfg: &BraboConfig, runs: &[(usize, RunResult)]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<11} {:<9} {:>10} {:>7} {:>9} {:>10} {:>9} {:>12} {:>9} | paper: {:>7} {:>8} {:>10}",
        "algo",
        "reward",
        "path mm",
        "goal",
        "err mm",
        "avg rew",
        "avg steps",
        "agent steps",
        "train s",
        "path",
        "time s",
        "steps"
    );
    for reward in Reward::ALL {
        for algo in Algo::ALL {
            let h = cfg.centre(algo);
            let rs: Vec<&RunResult> = runs
                .iter()
                .filter(|(_, r)| r.algo == algo && r.reward == reward && same_hyper(&r.hyper, &h))
                .map(|(_, r)| r)
                .collect();
            let a = aggregate(&rs);
            let p = paper::TABLE_A4
                .iter()
                .find(|r| r.algo == algo.key() && r.parameter == "episodes" && r.value == 5000.0);
            let steps = paper::TABLE_4.iter().find(|r| r.0 == algo.key()).map(|r| r.1).unwrap_or(0);
            let _ = writeln!(
                s,
                "{:<11} {:<9} {:>10.2} {:>6.0}% {:>9.2} {:>10.2} {:>9.2} {:>12.0} {:>9.3} | paper: {:>7.2} {:>8.1} {:>10}",
                algo.label(),
                reward.key(),
                a.path_length_mm,
                a.reaches_goal * 100.0,
                a.goal_error_mm,
                a.average_reward,
                a.average_steps,
                a.total_agent_steps,
                a.train_s,
                p.map_or(f64::NAN, |p| p.path_length_mm),
                p.map_or(f64::NAN, |p| p.time_s),
                steps
            );
        }
    }
    s
}

#[allow(clippy::too_many_arguments)]
fn write_figures(
    out: &Path,
    cfg: &BraboConfig,
    layout: &GridConfig,
    vis: &vision::VisionReport,
    paper_img: &sim_worlds::RgbImage,
    runs: &[(usize, RunResult)],
    layout_runs: &[(String, GridConfig, RunResult)],
    arm: &robot::ArmRun,
    arm_path: &[(usize, usize)],
    tuning: &BTreeMap<&str, (SearchResult, Option<RunResult>)>,
) -> Result<()> {
    let seed0 = |algo: Algo, reward: Reward, h: &Hyper| -> Option<&RunResult> {
        runs.iter()
            .find(|(s, r)| *s == 0 && r.algo == algo && r.reward == reward && same_hyper(&r.hyper, h))
            .map(|(_, r)| r)
    };
    let panel = |title: String, g: &GridConfig, path: Vec<(usize, usize)>| figures::GridPanel {
        title,
        rows: g.rows,
        cols: g.cols,
        start: g.start,
        goal: g.goal,
        obstacles: g.obstacles.clone(),
        path,
    };
    // Camera image with the centroids the pipeline found.
    let mut marks = Vec::new();
    for class in [vision::Class::Start, vision::Class::Goal, vision::Class::Obstacle] {
        marks.extend(vision::segment(paper_img, class, &cfg.vision)?.iter().map(|b| b.centroid));
    }
    figures::camera_image(&out.join("camera.png"), paper_img, &marks)?;
    let _ = vis;
    // Greedy paths of the four learners (Fig. 12/13 style), both rewards.
    for reward in Reward::ALL {
        let panels: Vec<figures::GridPanel> = Algo::ALL
            .iter()
            .filter_map(|&a| {
                let r = seed0(a, reward, &cfg.centre(a))?;
                Some(panel(
                    format!("{} ({} reward): {:.2} mm", a.label(), reward.key(), r.path_length_mm),
                    layout,
                    r.path.clone(),
                ))
            })
            .collect();
        figures::grid_paths(&out.join(format!("grid_paths_{}.png", reward.key())), &panels, 2)?;
    }
    // Steps-per-episode sweep (Fig. 12) for the paper reward.
    let mut panels = Vec::new();
    for a in Algo::ALL {
        for &s in &cfg.study.steps_per_episode {
            let mut h = if a.is_deep() { cfg.study.centre_deep } else { cfg.study.centre_tabular };
            h.steps_per_episode = s;
            if a.is_deep() {
                h = cfg.scale_deep(h);
            }
            if let Some(r) = seed0(a, Reward::Paper, &h) {
                panels.push(panel(
                    format!("{} steps {s}: {:.2} mm", a.label(), r.path_length_mm),
                    layout,
                    r.path.clone(),
                ));
            }
        }
    }
    if !panels.is_empty() {
        figures::grid_paths(&out.join("grid_paths_steps.png"), &panels, 3)?;
    }
    // Layouts (Fig. 14).
    if !layout_runs.is_empty() {
        let panels: Vec<figures::GridPanel> = layout_runs
            .iter()
            .map(|(n, g, r)| {
                panel(format!("{} {n}: {:.2} mm", r.algo.label(), r.path_length_mm), g, r.path.clone())
            })
            .collect();
        figures::grid_paths(&out.join("layouts.png"), &panels, 3)?;
    }
    // Robot coordinates (Fig. 15).
    figures::robot_path(
        &out.join("robot_path.png"),
        "greedy path in robot coordinates (eq. 11)",
        &panel(String::new(), layout, arm_path.to_vec()),
    )?;
    for (k, (n, g, r)) in layout_runs.iter().enumerate() {
        figures::robot_path(
            &out.join(format!("robot_path_layout{}.png", k + 1)),
            &format!("{} {n}", r.algo.label()),
            &panel(String::new(), g, r.path.clone()),
        )?;
    }
    // Speed profile and joint velocities (Fig. 17).
    let speed = Series {
        label: "tool speed".into(),
        points: arm.t.iter().zip(&arm.speed_mm_s).map(|(t, v)| (*t, *v)).collect(),
        color: PALETTE[0],
        style: Style::Line,
    };
    line_chart(
        &out.join("speed_profile.png"),
        "speed profile along the path",
        "t (s)",
        "speed (mm/s)",
        &[speed],
        (800, 450),
    )?;
    let joints: Vec<Series> = (0..arm.qd.first().map_or(0, Vec::len))
        .map(|j| Series {
            label: format!("joint {}", j + 1),
            points: arm.t.iter().zip(&arm.qd).map(|(t, q)| (*t, q[j])).collect(),
            color: PALETTE[j % PALETTE.len()],
            style: Style::Line,
        })
        .collect();
    line_chart(&out.join("joint_velocities.png"), "joint velocities", "t (s)", "rad/s", &joints, (800, 450))?;
    // Convergence (Fig. 10): moving average (10) of the episode return over the first 500 episodes.
    let ma = |v: &[f32], k: usize, n: usize| -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        let mut acc = 0.0f64;
        for (i, x) in v.iter().take(n).enumerate() {
            acc += *x as f64;
            if i >= k {
                acc -= v[i - k] as f64;
            }
            out.push((i as f64 + 1.0, acc / (i + 1).min(k) as f64));
        }
        out
    };
    for reward in Reward::ALL {
        let series: Vec<Series> = Algo::ALL
            .iter()
            .enumerate()
            .filter_map(|(i, &a)| {
                let r = seed0(a, reward, &cfg.centre(a))?;
                Some(Series {
                    label: a.label().into(),
                    points: ma(&r.returns, 10, 500),
                    color: PALETTE[i],
                    style: Style::Line,
                })
            })
            .collect();
        if !series.is_empty() {
            line_chart(
                &out.join(format!("convergence_{}.png", reward.key())),
                &format!("episode return, first 500 episodes ({} reward, moving average 10)", reward.key()),
                "episode",
                "return",
                &series,
                (900, 500),
            )?;
        }
    }
    // Convergence by learning rate (Fig. 11).
    for a in Algo::ALL {
        let lrs = if a.is_deep() { &cfg.study.learning_rate_deep } else { &cfg.study.learning_rate_tabular };
        let series: Vec<Series> = lrs
            .iter()
            .enumerate()
            .filter_map(|(i, &lr)| {
                let mut h = if a.is_deep() { cfg.study.centre_deep } else { cfg.study.centre_tabular };
                h.learning_rate = lr;
                if a.is_deep() {
                    h = cfg.scale_deep(h);
                }
                let r = seed0(a, Reward::Paper, &h)?;
                Some(Series {
                    label: format!("lr {lr}"),
                    points: ma(&r.returns, 10, 500),
                    color: PALETTE[i],
                    style: Style::Line,
                })
            })
            .collect();
        if !series.is_empty() {
            line_chart(
                &out.join(format!("convergence_lr_{}.png", a.key())),
                &format!("{}: episode return by learning rate (moving average 10)", a.label()),
                "episode",
                "return",
                &series,
                (900, 500),
            )?;
        }
    }
    // Tuning histories.
    let series: Vec<Series> = tuning
        .iter()
        .enumerate()
        .map(|(i, (w, (res, _)))| Series {
            label: w.to_uppercase(),
            points: res.history.iter().enumerate().map(|(k, v)| (k as f64, v.min(20_000.0))).collect(),
            color: PALETTE[i],
            style: Style::Line,
        })
        .collect();
    if !series.is_empty() {
        line_chart(
            &out.join("tuning.png"),
            "best objective so far (path mm + miss penalty)",
            "generation / iteration",
            "objective",
            &series,
            (800, 450),
        )?;
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn report_md(
    cfg: &BraboConfig,
    summary: &Value,
    runs: &[(usize, RunResult)],
    points: &[(Algo, Reward, String, f64, Hyper)],
    vis: &vision::VisionReport,
    tuning: &BTreeMap<&str, (SearchResult, Option<RunResult>)>,
    layout_runs: &[(String, GridConfig, RunResult)],
    arm: &robot::ArmRun,
) -> String {
    let mut s = String::new();
    let sel = |a: Algo, r: Reward, h: &Hyper| -> Vec<&RunResult> {
        runs.iter()
            .filter(|(_, x)| x.algo == a && x.reward == r && same_hyper(&x.hyper, h))
            .map(|(_, x)| x)
            .collect()
    };
    let _ = writeln!(s, "# brabo — TAL BRABO camera → grid world → Q / SARSA / DQN / Double DQN → arm\n");
    let _ = writeln!(
        s,
        "Size `{}`, seeds {:?}, git `{}`, wall {:.1} s on {} thread(s). Paper: 002_473b06e0ecfe874c.txt. \
         Means over seeds; `goal` is the fraction of seeds whose greedy path reaches the goal.\n",
        cfg.size,
        cfg.seeds,
        summary["git"].as_str().unwrap_or("?"),
        summary["wall_s"].as_f64().unwrap_or(f64::NAN),
        summary["threads"]
    );
    if cfg.study.deep_episode_scale != 1.0 {
        let _ = writeln!(
            s,
            "**Scaled down:** the deep learners' episode counts are × {} of the paper's.\n",
            cfg.study.deep_episode_scale
        );
    }
    let _ = writeln!(s, "## Centre configuration (Tables 3 and 4)\n");
    let _ = writeln!(
        s,
        "| algo | reward | path mm | goal | goal error mm | avg reward | avg steps | total agent steps | train s | paper path mm | paper avg steps | paper time s | paper agent steps |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for reward in Reward::ALL {
        for a in Algo::ALL {
            let g = aggregate(&sel(a, reward, &cfg.centre(a)));
            let p3 = paper::TABLE_3.iter().find(|r| r.0 == a.key());
            let p4 = paper::TABLE_4.iter().find(|r| r.0 == a.key());
            let pa = paper::TABLE_A4
                .iter()
                .find(|r| r.algo == a.key() && r.parameter == "episodes" && r.value == 5000.0);
            let _ = writeln!(
                s,
                "| {} | {} | {:.2} | {:.0}% | {:.2} | {:.2} | {:.2} | {:.0} | {:.3} | {} | {} | {} | {} |",
                a.label(),
                reward.key(),
                g.path_length_mm,
                g.reaches_goal * 100.0,
                g.goal_error_mm,
                g.average_reward,
                g.average_steps,
                g.total_agent_steps,
                g.train_s,
                pa.map_or("–".into(), |p| format!("{:.2}", p.path_length_mm)),
                p3.map_or("–".into(), |p| format!("{:.1}", p.2)),
                p3.map_or("–".into(), |p| format!("{:.1}", p.1)),
                p4.map_or("–".into(), |p| p.1.to_string()),
            );
        }
    }
    let o = &summary["ordering"];
    let _ = writeln!(
        s,
        "\nOrdering (goal reached, then goal error, then total agent steps): paper reward {}, potential reward {}; \
         the paper's Double DQN > DQN > SARSA > Q-learning reproduced: **{}**.\n",
        o["ours_paper_reward"], o["ours_potential_reward"], o["reproduced"]
    );
    let _ = writeln!(s, "## Table A4 — one at a time (paper reward)\n");
    let _ = writeln!(
        s,
        "| algo | parameter | value | path mm | goal | err mm | avg reward | avg steps | agent steps | train s | paper path | paper avg reward | paper avg steps | paper time s |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for a in Algo::ALL {
        for (pa, r, param, value, h) in points {
            if *pa != a || *r != Reward::Paper || param == "centre" {
                continue;
            }
            let g = aggregate(&sel(a, *r, h));
            let p = paper::TABLE_A4
                .iter()
                .find(|x| x.algo == a.key() && x.parameter == param && x.value == *value);
            let _ = writeln!(
                s,
                "| {} | {} | {} | {:.2} | {:.0}% | {:.2} | {:.2} | {:.2} | {:.0} | {:.3} | {} | {} | {} | {} |",
                a.label(),
                param,
                if param == "episodes" && a.is_deep() {
                    format!("{value} (ran {})", h.episodes)
                } else {
                    value.to_string()
                },
                g.path_length_mm,
                g.reaches_goal * 100.0,
                g.goal_error_mm,
                g.average_reward,
                g.average_steps,
                g.total_agent_steps,
                g.train_s,
                p.map_or("–".into(), |p| format!("{:.2}", p.path_length_mm)),
                p.map_or("–".into(), |p| format!("{:.2}", p.average_reward)),
                p.map_or("–".into(), |p| format!("{:.2}", p.average_steps)),
                p.map_or("–".into(), |p| format!("{:.1}", p.time_s)),
            );
        }
    }
    let _ = writeln!(s, "\n## Table 2 — mean path length over the three values of each parameter (mm)\n");
    let _ = writeln!(s, "| algo | reward | episodes | steps/episode | learning rate | discount | paper |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for reward in Reward::ALL {
        for a in Algo::ALL {
            let mut cols = Vec::new();
            for param in ["episodes", "steps_per_episode", "learning_rate", "gamma"] {
                let v: Vec<f64> = points
                    .iter()
                    .filter(|(pa, r, p, _, _)| *pa == a && *r == reward && p == param)
                    .map(|(_, _, _, _, h)| aggregate(&sel(a, reward, h)).path_length_mm)
                    .collect();
                cols.push(if v.is_empty() { "–".into() } else { format!("{:.2}", crate::stats::mean(&v)) });
            }
            if cols.iter().all(|c| c == "–") {
                continue;
            }
            let p = paper::TABLE_2.iter().find(|x| x.0 == a.key()).map(|x| x.1);
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                a.label(),
                reward.key(),
                cols.join(" | "),
                p.map_or("–".into(), |p| format!("{:.2} / {:.2} / {:.2} / {:.2}", p[0], p[1], p[2], p[3]))
            );
        }
    }
    let _ = writeln!(
        s,
        "\n## Tuning (Tables 5 and 6), objective = path mm + {} if the goal is missed\n",
        cfg.tuning.miss_penalty_mm
    );
    let _ = writeln!(
        s,
        "Learner: {} ({} reward). GA population {} × {} generations; PSO swarm {} × {} iterations, coefficients {} / {}, inertia {}.\n",
        cfg.tuning.algo.label(),
        cfg.tuning.reward.key(),
        cfg.tuning.ga.population,
        cfg.tuning.ga.generations,
        cfg.tuning.pso.swarm,
        cfg.tuning.pso.iterations,
        cfg.tuning.pso.cognitive,
        cfg.tuning.pso.social,
        cfg.tuning.pso.inertia
    );
    let _ = writeln!(
        s,
        "| search | episodes | steps | learning rate | γ | path mm | reaches goal | evaluations | paper (Table 6) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for (which, (res, run)) in tuning {
        let p = if *which == "ga" { paper::TABLE_6_GA } else { paper::TABLE_6_PSO };
        let _ = writeln!(
            s,
            "| {} | {:.0} | {:.0} | {:.4} | {:.4} | {} | {} | {} | ({}, {}, {}, {}) |",
            which.to_uppercase(),
            res.best[0],
            res.best[1],
            res.best[2],
            res.best[3],
            run.as_ref().map_or("–".into(), |r| format!("{:.2}", r.path_length_mm)),
            run.as_ref().map_or("–".into(), |r| r.reaches_goal.to_string()),
            res.evaluations,
            p[0],
            p[1],
            p[2],
            p[3]
        );
    }
    if tuning.is_empty() {
        let _ = writeln!(s, "| (tuning skipped) | | | | | | | | |");
    }
    let _ = writeln!(s, "\n## Vision\n");
    let _ = writeln!(
        s,
        "{} of {} cells recovered over {} images ({} layouts exact): the paper's layout and {} random layouts each with 2, 3 and 4 obstacles, \
         camera tilt {:.1}°, Gaussian noise σ {} levels, salt-and-pepper {}. Pixel → grid fit (eq. A7, {:?}) from {} block centroids: RMS residual {:.3} cells, max {:.3}; \
         the paper's affine T = P0·P⁺ on the same points: RMS {:.3}, max {:.3} cells (cells are found by rounding, so 0.5 is the limit).\n",
        vis.cells_correct,
        vis.cells_total,
        vis.cases.len(),
        vis.layouts_exact,
        cfg.vision.random_layouts_per_count,
        vis.camera_tilt_deg,
        vis.noise_sigma,
        vis.salt_pepper,
        cfg.vision.fit,
        vis.calibration.correspondences.len(),
        vis.calibration.rms_residual_cells,
        vis.calibration.max_residual_cells,
        vis.calibration.affine_rms_residual_cells,
        vis.calibration.affine_max_residual_cells
    );
    let m = vis.calibration.transform.as_4x4();
    let _ = writeln!(s, "Fitted T (pixel → grid, the paper's eq. 1 form):\n\n```");
    for row in m {
        let _ = writeln!(s, "[{:>10.5} {:>10.5} {:>4} {:>10.4}]", row[0], row[1], row[2], row[3]);
    }
    let _ = writeln!(
        s,
        "```\n\nThe paper's Table 1 (pixels, grid, robot mm) beside eq. 11 applied to its grid cells:\n"
    );
    let _ = writeln!(s, "| object | paper pixels | grid | paper robot mm | eq. 11 mm |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for (name, px, cell, mm) in paper::TABLE_1 {
        let e = robot::grid_to_robot_mm((cell.0 as usize, cell.1 as usize));
        let _ = writeln!(
            s,
            "| {name} | ({}, {}) | ({}, {}) | ({}, {}) | ({:.3}, {:.3}) |",
            px.0, px.1, cell.0, cell.1, mm.0, mm.1, e.0, e.1
        );
    }
    let _ = writeln!(s, "\n## Layouts seen by the camera (Fig. 14/15)\n");
    let _ = writeln!(
        s,
        "| layout | learner | path mm | reaches goal | goal error mm | shortest possible moves |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for (n, g, r) in layout_runs {
        let sp = GridWorld::new(g.clone()).ok().and_then(|w| w.shortest_path_len());
        let _ = writeln!(
            s,
            "| {n} | {} | {:.2} | {} | {:.2} | {} |",
            r.algo.label(),
            r.path_length_mm,
            r.reaches_goal,
            r.goal_error_mm,
            sp.map_or("–".into(), |v| v.to_string())
        );
    }
    let _ = writeln!(s, "\nPaper (Fig. 15, Double DQN): {:?}.\n", paper::FIG15_PATHS_MM);
    let rb = &summary["robot"];
    let _ = writeln!(s, "## Robot\n");
    let _ = writeln!(
        s,
        "Path from {}; start (1,1) → ({:.3}, {:.3}) mm by eq. 11 (paper {:?}); {} waypoints at z = {} mm; IK on tal_brabo.urdf: max position error {:.2e} mm, \
         within joint limits: {}; trapezoidal joint timing at {} of the URDF speed limits and {} rad/s²: duration {:.2} s, max joint speed {:.3} rad/s, \
         max tool speed {:.1} mm/s.\n",
        rb["path_source"].as_str().unwrap_or("?"),
        rb["start_mm"][0].as_f64().unwrap_or(f64::NAN),
        rb["start_mm"][1].as_f64().unwrap_or(f64::NAN),
        paper::START_MM,
        arm.waypoints_mm.len(),
        cfg.robot.z_mm,
        arm.max_ik_error_mm,
        arm.within_limits,
        cfg.robot.speed_fraction,
        cfg.robot.accel_rad_s2,
        arm.duration_s,
        arm.max_joint_speed_rad_s,
        arm.max_speed_mm_s
    );
    let _ = writeln!(
        s,
        "## Timings (s)\n\n```\n{}\n```\n",
        serde_json::to_string_pretty(&summary["timings_s"]).unwrap_or_default()
    );
    let _ = writeln!(
        s,
        "Figures: camera.png, grid_paths_paper.png, grid_paths_potential.png, grid_paths_steps.png, layouts.png, robot_path*.png, speed_profile.png, joint_velocities.png, convergence_*.png, convergence_lr_*.png, tuning.png."
    );
    let _ = fmt_opt;
    s
}
