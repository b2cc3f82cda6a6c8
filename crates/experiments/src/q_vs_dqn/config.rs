//! The experiment's plan: every parameter of a run (sizes, seeds, environments, learners), parsed
//! from the run's [`Args`] (clap) and written to `config.json`.

use crate::RunArgs;
use anyhow::{Result, bail};
use rl_core::dqn::DqnConfig;
use rl_core::tabular::QLearningConfig;
use serde::{Deserialize, Serialize};
use sim_worlds::miro::{BinUnit, InvalidPixels, MiroConfig, ObsMode};

/// The two learners.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Learner {
    QLearning,
    Dqn,
}

impl Learner {
    pub const ALL: [Learner; 2] = [Learner::QLearning, Learner::Dqn];
    /// The key used in `summary.json` and file names.
    pub fn key(self) -> &'static str {
        match self {
            Learner::QLearning => "q_learning",
            Learner::Dqn => "dqn",
        }
    }
    /// The name used in tables and figures.
    pub fn label(self) -> &'static str {
        match self {
            Learner::QLearning => "Q-learning",
            Learner::Dqn => "DQN",
        }
    }
}

/// The two scenes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneKind {
    /// `miro-room`, the 7 × 9 m training room.
    Room,
    /// `miro-arena`, the unseen 3 × 3 m test arena.
    Arena,
}

impl SceneKind {
    pub const ALL: [SceneKind; 2] = [SceneKind::Room, SceneKind::Arena];
    pub fn key(self) -> &'static str {
        match self {
            SceneKind::Room => "room",
            SceneKind::Arena => "arena",
        }
    }
}

/// The name of an observation mode in keys and file names.
pub fn obs_key(obs: ObsMode) -> &'static str {
    match obs {
        ObsMode::Stereo => "stereo",
        ObsMode::Depth => "depth",
    }
}

/// How the DQN's 3 inputs are made from the 3 mean distances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DqnInput {
    /// (d − 140) / 300 in the bin unit, clamped to [0, 1] as eq. 6 clamps the Q state.
    #[default]
    Clamped,
    /// The same scale, not clamped (distances below 140 give negative inputs).
    Raw,
}

/// Every parameter of one run of the experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// `tiny` (tests), `quick`, `default` or `full`.
    pub size: String,
    /// Observation pipelines to run (`--obs stereo|depth|both`).
    pub obs: Vec<ObsMode>,
    /// Training seeds; each seeds its own training environment, agent and exploration.
    pub seeds: Vec<u64>,
    /// Environment steps of training per learner and seed.
    pub train_steps: u64,
    /// The cumulative-reward curve is sampled every this many training steps.
    pub curve_every: u64,
    /// DQN's TD loss is averaged over bins of this many training steps.
    pub loss_every: u64,
    /// Greedy test episodes per scene and trained policy (the same start poses for every policy).
    pub eval_episodes: usize,
    /// Length of a test episode (it ends earlier on a collision).
    pub eval_steps: usize,
    /// Seed of the test start poses (independent of the training seed, so every policy starts alike).
    pub eval_seed: u64,
    /// Coverage grid cell (m): coverage is the share of free cells whose area the base centre visited.
    pub coverage_cell_m: f32,
    /// The training room (its `obs` is replaced by each mode of `obs`).
    pub room: MiroConfig,
    /// The unseen test arena (same cameras and motion as the room).
    pub arena: MiroConfig,
    pub q_learning: QLearningConfig,
    pub dqn: DqnConfig,
    /// How the DQN's inputs are made.
    pub dqn_input: DqnInput,
    /// Eye image size of the Fig. 4 disparity figure (the paper's 640 × 360 except in tests).
    pub figure_size: (u32, u32),
    /// Worker threads for the jobs (`--threads`; 0 = one per core). Results do not depend on it.
    pub threads: usize,
}

/// Which observation pipelines to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObsChoice {
    /// Render both eyes, undistort, rectify, block-match, reproject (the paper's pipeline).
    #[default]
    Stereo,
    /// The ground-truth depth camera (what the pipeline would give with a perfect matcher).
    Depth,
    /// Both, one after the other; the summary's top level is the stereo run.
    Both,
}

impl ObsChoice {
    /// The pipelines this choice runs.
    pub fn modes(self) -> Vec<ObsMode> {
        match self {
            ObsChoice::Stereo => vec![ObsMode::Stereo],
            ObsChoice::Depth => vec![ObsMode::Depth],
            ObsChoice::Both => vec![ObsMode::Stereo, ObsMode::Depth],
        }
    }
}

/// The arguments of one run of `q-vs-dqn` (`cargo xtask experiment q-vs-dqn --help`). A value left
/// out takes the size's preset ([`Plan::for_size`]); the whole resolved [`Plan`] is written to
/// `config.json`.
#[derive(clap::Args, Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Args {
    #[command(flatten)]
    pub run: RunArgs,
    /// Observation pipelines.
    #[arg(long, value_enum, default_value_t = ObsChoice::Stereo)]
    pub obs: ObsChoice,
    /// Training steps per learner and seed (default: the size's).
    #[arg(long, value_parser = clap::value_parser!(u64).range(100..=100_000_000))]
    pub steps: Option<u64>,
    /// Greedy test episodes per scene and policy (default: the size's).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub eval_episodes: Option<u64>,
    /// Length of a test episode in steps (default: the size's).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub eval_steps: Option<u64>,
    /// Worker threads for the jobs (0 = one per core). Results do not depend on it.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1024))]
    pub threads: u64,
    /// Eye image size WxH, also the size of the disparity map the cells tile (default: the
    /// size's; the paper's is 640x360).
    #[arg(long, value_name = "WxH")]
    pub image: Option<String>,
    /// Unit of the bins 140 … 440 step 5: `cm` (default) or `mm`.
    #[arg(long, value_name = "cm|mm")]
    pub bin_unit: Option<BinUnit>,
    /// What a pixel without a disparity counts as in a cell's mean: `near` (default: the
    /// matcher's near limit) or `drop` (left out).
    #[arg(long, value_name = "near|drop")]
    pub invalid_pixels: Option<InvalidPixels>,
    /// The block matcher's near limit in metres (default 0.5): sets its search range and the
    /// field the rectified map keeps.
    #[arg(long, value_name = "M")]
    pub stereo_near: Option<f64>,
    /// StereoBM's uniqueness ratio in percent (OpenCV's `uniquenessRatio`; default 15, OpenCV's):
    /// a pixel is invalid unless its best cost beats every non-neighbouring disparity by this.
    #[arg(long, value_name = "PERCENT", value_parser = clap::value_parser!(u32).range(0..=1000))]
    pub bm_uniqueness: Option<u32>,
    /// StereoBM's speckle filter `WINDOW,RANGE` (OpenCV's `speckleWindowSize` in pixels, and
    /// `speckleRange` in 1/16 px as StereoBM applies it). Default: a window of 0.7 % of the map
    /// (100 px at 160x90) and 16 (1 px), so that BM's false matches nearer than its limit become
    /// invalid pixels; `0,0` is OpenCV's default (off).
    #[arg(long, value_name = "WINDOW,RANGE", value_delimiter = ',')]
    pub bm_speckle: Option<Vec<u32>>,
    /// Control period in seconds: how long each action is held (default 0.5).
    #[arg(long, value_name = "S")]
    pub control_period: Option<f64>,
    /// Discount factor of both learners (default 0.9).
    #[arg(long)]
    pub gamma: Option<f64>,
    /// DQN hidden layers, e.g. `10,3` (default: two hidden layers of 10 and 3 units, as the
    /// text says) or `10` (the 3-unit layer read as the output).
    #[arg(long, value_delimiter = ',', num_args = 1..)]
    pub hidden: Option<Vec<usize>>,
    /// The DQN's inputs: `clamped` (default, eq. 6) or `raw`.
    #[arg(long, value_enum)]
    pub dqn_input: Option<DqnInput>,
    /// Instead of training: calibrate the eyes from 16 rendered chessboard pairs (the paper's
    /// 9 × 7-corner board, 37.14 mm squares) and run the pipeline on the recovered rig
    /// (`calibrate.rs`; `summary.json` says how far the recovered eyes are from the true ones).
    #[arg(long)]
    #[serde(default)]
    pub calibrate: bool,
    /// With `--calibrate`: rays per pixel along each axis of the rendered boards (default 4: the
    /// sensor integrates over the pixel's area; 1: one ray through each pixel centre).
    #[arg(long, value_name = "N", requires = "calibrate", value_parser = clap::value_parser!(u64).range(1..=8))]
    #[serde(default)]
    pub calib_supersample: Option<u64>,
}

/// `WxH` → (w, h), naming the flag on error.
fn parse_image(s: &str) -> Result<(u32, u32)> {
    let bad = || anyhow::anyhow!("--image {s:?}: expected WxH, e.g. 640x360, at least 32x16");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (w.trim().parse().map_err(|_| bad())?, h.trim().parse().map_err(|_| bad())?);
    if w < 32 || h < 16 || w > 4096 || h > 4096 {
        return Err(bad());
    }
    Ok((w, h))
}

impl Plan {
    /// The plan of a size before flags.
    pub fn for_size(size: &str) -> Result<Plan> {
        // (seeds, train steps, eval episodes, eval steps, width, height)
        let (n_seeds, train_steps, eval_episodes, eval_steps, w, h) = match size {
            // `full` uses the paper's 640 × 360. `quick` and the default use 320 × 180, the
            // smallest size at which the pair resolves one 5 cm step at 1.5 m (the first bin's
            // edge) with a quarter of an eye pixel of disparity (docs/studies/q-vs-dqn.md, "image
            // size"); 160 × 90 does not. At least 10 greedy test episodes per scene and seed
            // (quick, default, full) so that a collision-free share means something. The default
            // and `full` train 12 000 steps per learner, the paper's scale: Fig. 12's slopes are
            // read at 9 486 (DQN) and 11 750 (Q-learning) cumulative steps ("training length").
            "tiny" => (2, 1_500, 2, 150, 64, 36),
            "quick" => (3, 4_000, 10, 300, 320, 180),
            "default" => (5, 12_000, 10, 1000, 320, 180),
            "full" => (8, 12_000, 10, 1000, 640, 360),
            other => bail!("size {other}: expected tiny, quick, default or full"),
        };
        let mut room = MiroConfig::room(ObsMode::Stereo);
        room.width = w;
        room.height = h;
        // Seeds run in parallel, one thread each: split work by seed, not by image rows.
        room.parallel_render = false;
        room.record = false;
        let mut arena = room.clone();
        arena.scene = MiroConfig::arena(ObsMode::Stereo).scene;
        let q_learning =
            QLearningConfig { max_steps_per_episode: room.max_steps as u64, ..QLearningConfig::default() };
        Ok(Plan {
            size: size.to_string(),
            obs: vec![ObsMode::Stereo],
            seeds: (0..n_seeds).collect(),
            train_steps,
            curve_every: (train_steps / 200).max(10),
            loss_every: 100,
            eval_episodes,
            eval_steps,
            eval_seed: 0xE7A1,
            coverage_cell_m: 0.25,
            room,
            arena,
            q_learning,
            dqn: miro_dqn(),
            dqn_input: DqnInput::Clamped,
            threads: 0,
            figure_size: if size == "tiny" { (160, 90) } else { (640, 360) },
        })
    }

    /// The plan for `args`: the size's preset, then every value the arguments set.
    pub fn from_args(args: &Args) -> Result<Plan> {
        args.run.refuse_job_checkpoints("q-vs-dqn")?;
        let mut plan = Plan::for_size(args.run.size().as_str())?;
        plan.obs = args.obs.modes();
        plan.seeds = args.run.seed_list(plan.seeds.len() as u64);
        if let Some(n) = args.steps {
            plan.train_steps = n;
            plan.curve_every = (n / 200).max(10);
        }
        if let Some(n) = args.eval_episodes {
            plan.eval_episodes = n as usize;
        }
        if let Some(n) = args.eval_steps {
            plan.eval_steps = n as usize;
        }
        plan.threads = args.threads as usize;
        // the silent choices: the same value in the room and the arena
        let mut env = |f: &dyn Fn(&mut MiroConfig)| {
            f(&mut plan.room);
            f(&mut plan.arena);
        };
        if let Some(s) = &args.image {
            let (w, h) = parse_image(s)?;
            env(&|c| {
                c.width = w;
                c.height = h;
            });
        }
        if let Some(u) = args.bin_unit {
            env(&|c| c.bin_unit = u);
        }
        if let Some(r) = args.invalid_pixels {
            env(&|c| c.invalid_pixels = r);
        }
        if let Some(m) = args.stereo_near {
            if !(m.is_finite() && (0.05..=5.0).contains(&m)) {
                bail!("--stereo-near {m}: expected metres in [0.05, 5]");
            }
            env(&|c| c.stereo_near_m = m);
        }
        if let Some(u) = args.bm_uniqueness {
            env(&|c| c.bm_uniqueness_ratio = u as i32);
        }
        if let Some(sp) = &args.bm_speckle {
            let [w, r] = sp.as_slice() else {
                bail!("--bm-speckle {sp:?}: expected WINDOW,RANGE, e.g. 100,16");
            };
            if *w > 100_000 || *r > 100_000 {
                bail!("--bm-speckle {w},{r}: expected a window and a range of at most 100000");
            }
            let (w, r) = (*w as i32, *r as i32);
            env(&|c| {
                c.bm_speckle_window_size = w;
                c.bm_speckle_range = r;
            });
        }
        if let Some(t) = args.control_period {
            if !(t.is_finite() && t > 0.0 && t <= 10.0) {
                bail!("--control-period {t}: expected seconds in (0, 10]");
            }
            env(&|c| c.control_period = t);
        }
        if let Some(g) = args.gamma {
            if !(g.is_finite() && (0.0..1.0).contains(&g)) {
                bail!("--gamma {g}: expected a discount in [0, 1)");
            }
            plan.dqn.gamma = g as f32;
            plan.q_learning.gamma = g;
        }
        if let Some(h) = &args.hidden {
            if h.is_empty() || h.len() > 4 || h.iter().any(|&n| n == 0 || n > 1024) {
                bail!("--hidden {h:?}: expected 1 to 4 layer widths in 1..=1024, e.g. 10,3");
            }
            plan.dqn.hidden = h.clone();
        }
        if let Some(i) = args.dqn_input {
            plan.dqn_input = i;
        }
        Ok(plan)
    }

    /// The environment of `scene` with observation mode `obs`, for training (`record` off) or test.
    pub fn env_config(&self, scene: SceneKind, obs: ObsMode, test: bool) -> MiroConfig {
        let mut c = match scene {
            SceneKind::Room => self.room.clone(),
            SceneKind::Arena => self.arena.clone(),
        };
        c.obs = obs;
        if test {
            c.record = true;
            c.max_steps = self.eval_steps;
        }
        c
    }

    /// What a finished seed's result depends on: a rerun reuses the result only when this matches.
    pub fn job_fingerprint(&self, obs: ObsMode, learner: Learner, seed: u64) -> serde_json::Value {
        let agent = match learner {
            Learner::QLearning => serde_json::to_value(&self.q_learning),
            Learner::Dqn => serde_json::to_value(&self.dqn),
        }
        .unwrap_or(serde_json::Value::Null);
        serde_json::json!({
            "version": 2,
            "obs": obs_key(obs),
            "learner": learner.key(),
            "seed": seed,
            "train_steps": self.train_steps,
            "curve_every": self.curve_every,
            "loss_every": self.loss_every,
            "eval_episodes": self.eval_episodes,
            "eval_steps": self.eval_steps,
            "eval_seed": self.eval_seed,
            "coverage_cell_m": self.coverage_cell_m,
            "room": self.env_config(SceneKind::Room, obs, false),
            "arena": self.env_config(SceneKind::Arena, obs, false),
            "agent": agent,
            "dqn_input": self.dqn_input,
        })
    }
}

/// Derive an independent stream seed from a run seed (SplitMix64 via rl-core).
pub fn stream(seed: u64, stream: u64) -> u64 {
    rl_core::dqn::derive_seed(seed, stream)
}

/// The study's DQN: 3 → 10 → 3 → 3 (two hidden layers of 10 and 3 units, as the text says), γ 0.9, Adam 1e-3, batch 32, replay 10 000, learning from step 32,
/// target copied every 100 steps, constant ε 0.1, MSE loss, one gradient step per env step.
pub fn miro_dqn() -> DqnConfig {
    use nets::{AdamConfig, OptimizerConfig};
    use rl_core::Schedule;
    use rl_core::dqn::Loss;
    DqnConfig {
        hidden: vec![10, 3],
        optimizer: OptimizerConfig::Adam(AdamConfig { lr: 1e-3, ..AdamConfig::default() }),
        gamma: 0.9,
        batch_size: 32,
        buffer_size: 10_000,
        learning_starts: 32,
        train_freq: 1,
        gradient_steps: 1,
        target_update_interval: 100,
        loss: Loss::Mse,
        max_grad_norm: None,
        epsilon: Some(Schedule::constant(0.1)),
        ..DqnConfig::default()
    }
}
