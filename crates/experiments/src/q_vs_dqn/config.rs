//! The experiment's plan: every parameter of a run (sizes, seeds, environments, learners), parsed
//! from [`ExperimentOptions`] and written to `config.json`.

use crate::{ExperimentOptions, Size};
use anyhow::{Context, Result, bail};
use rl_core::dqn::DqnConfig;
use rl_core::tabular::QLearningConfig;
use serde::{Deserialize, Serialize};
use sim_worlds::miro::{MiroConfig, ObsMode};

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
pub const DQN_INPUT: &str =
    "sim_worlds::miro::normalise: (d_cm - 140) / 300, i.e. 1.4 m -> 0, 4.4 m -> 1, not clamped";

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
    pub dqn_input: String,
    /// Eye image size of the Fig. 4 disparity figure (the paper's 640 × 360 except in tests).
    pub figure_size: (u32, u32),
    /// Worker threads for the jobs (`--threads`; 0 = one per core). Results do not depend on it.
    pub threads: usize,
}

/// The flags `q-vs-dqn` understands after the shared ones.
pub const USAGE: &str = "q-vs-dqn flags: --obs stereo|depth|both (default stereo), --steps N (training steps per \
                         learner and seed), --eval-episodes N, --eval-steps N, --threads N (0 = one per core)";

fn parse_num<T: std::str::FromStr>(flag: &str, v: Option<&String>) -> Result<T> {
    let Some(v) = v else { bail!("{flag} needs a value; {USAGE}") };
    v.parse::<T>().ok().with_context(|| format!("{flag} {v}: expected a non-negative integer; {USAGE}"))
}

impl Plan {
    /// The plan of a size before flags.
    pub fn for_size(size: &str) -> Result<Plan> {
        // (seeds, train steps, eval episodes, eval steps, width, height)
        let (n_seeds, train_steps, eval_episodes, eval_steps, w, h) = match size {
            // Stereo at 160 × 90 runs ≈ 340 env steps/s a core (320 × 180: ≈ 70), so the paper's
            // 640 × 360 is kept for the Fig. 4 image only and `full` uses 320 × 180.
            "tiny" => (2, 1_500, 1, 150, 64, 36),
            "quick" => (3, 4_000, 1, 500, 160, 90),
            "default" => (5, 12_000, 2, 1000, 160, 90),
            "full" => (8, 50_000, 5, 1000, 320, 180),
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
            dqn: DqnConfig::miro(),
            dqn_input: DQN_INPUT.to_string(),
            threads: 0,
            figure_size: if size == "tiny" { (160, 90) } else { (640, 360) },
        })
    }

    /// The plan for `opts`: the size's defaults, then `--seeds` and the experiment's own flags.
    pub fn from_options(opts: &ExperimentOptions) -> Result<Plan> {
        let tiny = opts.rest.iter().any(|a| a == "--tiny");
        let late = |f: &str| opts.rest.iter().any(|a| a == f);
        let size = if tiny {
            "tiny"
        } else if late("--quick") {
            "quick"
        } else if late("--full") {
            "full"
        } else {
            match opts.size {
                Size::Quick => "quick",
                Size::Default => "default",
                Size::Full => "full",
            }
        };
        let mut plan = Plan::for_size(size)?;
        if let Some(n) = opts.seeds {
            if n == 0 {
                bail!("--seeds 0: expected at least 1 seed");
            }
            plan.seeds = (0..n as u64).collect();
        }
        let mut it = opts.rest.iter();
        while let Some(flag) = it.next() {
            match flag.as_str() {
                "--tiny" | "--quick" | "--full" => {}
                "--obs" => {
                    let v = it.next().map(String::as_str);
                    plan.obs = match v {
                        Some("stereo") => vec![ObsMode::Stereo],
                        Some("depth") => vec![ObsMode::Depth],
                        Some("both") => vec![ObsMode::Stereo, ObsMode::Depth],
                        other => {
                            bail!("--obs {}: expected stereo, depth or both", other.unwrap_or("<missing>"))
                        }
                    }
                }
                "--steps" => {
                    plan.train_steps = parse_num("--steps", it.next())?;
                    if plan.train_steps < 100 {
                        bail!("--steps {}: expected at least 100 training steps", plan.train_steps);
                    }
                    plan.curve_every = (plan.train_steps / 200).max(10);
                }
                "--eval-episodes" => {
                    plan.eval_episodes = parse_num("--eval-episodes", it.next())?;
                    if plan.eval_episodes == 0 {
                        bail!("--eval-episodes 0: expected at least 1");
                    }
                }
                "--eval-steps" => {
                    plan.eval_steps = parse_num("--eval-steps", it.next())?;
                    if plan.eval_steps == 0 {
                        bail!("--eval-steps 0: expected at least 1");
                    }
                }
                "--threads" => plan.threads = parse_num("--threads", it.next())?,
                // shared flags that the runner passes through when they follow an experiment flag
                "--seeds" => {
                    let n: u64 = parse_num("--seeds", it.next())?;
                    if n == 0 {
                        bail!("--seeds 0: expected at least 1 seed");
                    }
                    plan.seeds = (0..n).collect();
                }
                "--out" => {
                    it.next();
                }
                other => bail!("unknown flag `{other}`; {USAGE}"),
            }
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
            "version": 1,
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
