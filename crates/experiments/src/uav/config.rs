//! The uav plan: every parameter of a run (sizes, seeds, the three learners and their network, the
//! DQN hyper-parameters, the course environment and its reward), parsed from the run's [`Args`]
//! and written to `config.json`.

use crate::RunArgs;
use anyhow::{Result, bail};
use nets::{AdamConfig, LayerSpec, OptimizerConfig};
use rl_core::dqn::{DqnConfig, Loss, Recurrent};
use rl_core::schedule::Schedule;
use serde::{Deserialize, Serialize};
use sim_worlds::uav::{ProgressLog, UavConfig};

/// The three learners: one convolutional trunk, three heads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Learner {
    /// Nature DQN: the trunk, FC 512, a linear Q layer; a target network.
    Dqn,
    /// The same with a dueling head `Q = V + A − mean(A)` on the FC 512 features.
    Dueling,
    /// DRQN: the trunk on each frame of a sequence, an LSTM in place of the FC 512, a linear Q layer.
    Drqn,
}

impl Learner {
    pub const ALL: [Learner; 3] = [Learner::Dqn, Learner::Dueling, Learner::Drqn];
    /// The key in `summary.json` and file names.
    pub fn key(self) -> &'static str {
        match self {
            Learner::Dqn => "dqn",
            Learner::Dueling => "dueling",
            Learner::Drqn => "drqn",
        }
    }
    pub fn label(self) -> &'static str {
        match self {
            Learner::Dqn => "DQN",
            Learner::Dueling => "Dueling DQN",
            Learner::Drqn => "DRQN",
        }
    }
}

/// The three scenes: trained on `train`, tested on all three.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneKey {
    Train,
    Test1,
    Test2,
}

impl SceneKey {
    pub const ALL: [SceneKey; 3] = [SceneKey::Train, SceneKey::Test1, SceneKey::Test2];
    pub fn key(self) -> &'static str {
        match self {
            SceneKey::Train => "train",
            SceneKey::Test1 => "test1",
            SceneKey::Test2 => "test2",
        }
    }
    /// The course file in `assets/scenes/`.
    pub fn course(self) -> &'static str {
        match self {
            SceneKey::Train => "uav_train",
            SceneKey::Test1 => "uav_test1",
            SceneKey::Test2 => "uav_test2",
        }
    }
}

/// The reading of `log(r_dis)` (see `docs/studies/uav.md`, "The reward's sign").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum LogReading {
    /// `ln(r_dis / 1 m)`: the progress in metres, as the formula is written (default).
    #[default]
    Metres,
    /// `ln(r_dis / D0)`: the progress as a share of the start–target distance (≤ 0).
    Course,
}

impl LogReading {
    pub fn progress_log(self) -> ProgressLog {
        match self {
            LogReading::Metres => ProgressLog::Metres,
            LogReading::Course => ProgressLog::Course,
        }
    }
}

/// Every parameter of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// `tiny` (tests), `quick`, `default` or `full`.
    pub size: String,
    pub seeds: Vec<u64>,
    pub learners: Vec<Learner>,
    /// Environment steps of training per learner and seed (on the training scene).
    pub train_steps: u64,
    /// ε falls linearly from `eps_start` to `eps_end` over this many steps (the paper: 200 000).
    pub explore_steps: u64,
    pub eps_start: f64,
    pub eps_end: f64,
    /// The training curves average the episodes ending in bins of this many steps.
    pub curve_every: u64,
    /// Greedy test flights per learner, seed and scene.
    pub eval_episodes: usize,
    /// Seed of the test flights' starts, the same for every learner and seed.
    pub eval_seed: u64,
    /// DRQN: steps per training sequence and per acting window.
    pub drqn_seq_len: usize,
    /// DRQN: LSTM units (in place of the FC 512).
    pub drqn_hidden: usize,
    /// Units of the fully connected layer after the convolutions (the paper: 512).
    pub fc: usize,
    /// The environment (its `course` is set per scene).
    pub env: UavConfig,
    /// The reading of `log(r_dis)` (also in `env.reward.progress_log`).
    pub log_reading: LogReading,
    /// The agent without its network (`layers`, `obs_shape`, `dueling`, `recurrent` per learner).
    pub dqn: DqnConfig,
    /// Worker threads for the jobs (0 = one per core). Results do not depend on it.
    pub threads: usize,
}

/// The arguments of one run of `uav` (`cargo xtask experiment uav --help`). A value left out takes
/// the size's preset ([`Plan::for_size`]); the resolved [`Plan`] is written to `config.json`.
#[derive(clap::Args, Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Args {
    #[command(flatten)]
    pub run: RunArgs,
    /// The learners to train, comma- or space-separated (default all three: dqn,dueling,drqn).
    #[arg(long, value_enum, value_delimiter = ',', num_args = 1..)]
    pub learners: Option<Vec<Learner>>,
    /// Training steps per learner and seed.
    #[arg(long, value_parser = clap::value_parser!(u64).range(10..=100_000_000))]
    pub steps: Option<u64>,
    /// Steps over which ε falls from 0.3 to 0.01 (the paper: 200 000; default: the size's).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
    pub explore_steps: Option<u64>,
    /// Greedy test flights per learner, seed and scene.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub eval_episodes: Option<u64>,
    /// Adam learning rate (the paper: 3e-6).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Replay size (the paper: 50 000).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    pub buffer: Option<u64>,
    /// Minibatch size (the paper: 32).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub batch: Option<u64>,
    /// Steps of random flight that fill the replay before learning (the paper: 200).
    #[arg(long, value_parser = clap::value_parser!(u64).range(0..=100_000_000))]
    pub observe_steps: Option<u64>,
    /// Copy the online network to the target every this many steps (the paper: 300).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
    pub target_every: Option<u64>,
    /// Discount (the paper: 0.99).
    #[arg(long)]
    pub gamma: Option<f32>,
    /// DRQN: steps per training sequence and acting window.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=64))]
    pub seq_len: Option<u64>,
    /// DRQN: LSTM units.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub lstm_hidden: Option<u64>,
    /// The reading of log(r_dis): `metres` (ln of the progress in m, as written) or `course`
    /// (ln of the progress over the start–target distance, ≤ 0).
    #[arg(long, value_enum)]
    pub log_reading: Option<LogReading>,
    /// Reward weight w0 of the progress term (default 0.05).
    #[arg(long)]
    pub w_distance: Option<f64>,
    /// Reward weight w1 of the height term |z − h| (default −0.05 per m).
    #[arg(long)]
    pub w_height: Option<f64>,
    /// Reward weight w2 of the fuel term (default −0.01).
    #[arg(long)]
    pub w_fuel: Option<f64>,
    /// Steps per flight before it is cut (default 150).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub max_steps: Option<u64>,
    /// Camera image side in pixels (default 256; the state stays 81 × 80).
    #[arg(long, value_parser = clap::value_parser!(u64).range(80..=2048))]
    pub camera: Option<u64>,
    /// Worker threads for the jobs (0 = one per core). Results do not depend on it.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1024))]
    pub threads: u64,
}

/// The paper's hyper-parameters (Form 2) as a [`DqnConfig`] without its network: Adam at 3e-6,
/// minibatch 32, replay 50 000, γ 0.99, 200 observation steps of random flight before learning,
/// one gradient step per environment step, the target copied every 300 steps, squared TD error
/// (eq. 1), no gradient clipping, ε 0.3 → 0.01 linearly over `explore_steps`.
pub fn paper_dqn(explore_steps: u64) -> DqnConfig {
    DqnConfig {
        hidden: Vec::new(),
        dueling: false,
        double: false,
        optimizer: OptimizerConfig::Adam(AdamConfig { lr: 3e-6, ..AdamConfig::default() }),
        gamma: 0.99,
        batch_size: 32,
        buffer_size: 50_000,
        learning_starts: 200,
        train_freq: 1,
        gradient_steps: 1,
        target_update_interval: 300,
        loss: Loss::Mse,
        max_grad_norm: None,
        epsilon: Some(Schedule::Linear { start: 0.3, end: 0.01, duration: explore_steps }),
        exploration_initial_eps: 0.3,
        exploration_final_eps: 0.01,
        ..DqnConfig::default()
    }
}

/// Side of the state image and its number of rows (80 × 80 grey image + 1 laser row).
pub const STATE_W: usize = 80;
pub const STATE_H: usize = 81;
/// The nine actions (3 vertical × 3 turns).
pub const ACTIONS: usize = 9;

/// The convolutional trunk of Form 1 on one `1 × 81 × 80` state: conv 8×8×32 stride 4 (pad 2) →
/// 20 × 20 × 32, max-pool 2×2 stride 2 → 10 × 10 × 32, conv 4×4×64 stride 2 (pad 1) → 5 × 5 × 64,
/// conv 3×3×64 stride 1 (pad 1) → 5 × 5 × 64, flattened to 1600; ReLU after each convolution.
pub fn trunk() -> Vec<LayerSpec> {
    vec![
        LayerSpec::conv2d(1, 32, [8, 8], [4, 4], [2, 2]),
        LayerSpec::Relu,
        LayerSpec::MaxPool2d { kernel: [2, 2], stride: [2, 2] },
        LayerSpec::conv2d(32, 64, [4, 4], [2, 2], [1, 1]),
        LayerSpec::Relu,
        LayerSpec::conv2d(64, 64, [3, 3], [1, 1], [1, 1]),
        LayerSpec::Relu,
        LayerSpec::Flatten,
    ]
}

/// Features out of [`trunk`]: 5 · 5 · 64.
pub const TRUNK_OUT: usize = 1600;

impl Plan {
    /// The plan of a size before flags. Only `--full` uses the paper's schedule; the smaller sizes
    /// scale the training length (and ε's decay with it) down, and `tiny` also the batch, the
    /// camera and the flights.
    pub fn for_size(size: &str) -> Result<Plan> {
        // (seeds, train steps, eval episodes, batch, camera px, max flight steps, DRQN seq_len)
        let (n_seeds, train_steps, eval_episodes, batch, camera, max_steps, seq) = match size {
            "tiny" => (2, 40, 1, 4, 80, 12, 2),
            "quick" => (2, 1_500, 2, 32, 256, 150, 4),
            "default" => (3, 2_500, 5, 32, 256, 150, 4),
            "full" => (5, 250_000, 20, 32, 256, 150, 4),
            other => bail!("size {other}: expected tiny, quick, default or full"),
        };
        // ε reaches its end at four fifths of training: the paper's 200 000 of 250 000 at `full`.
        let explore_steps = train_steps * 4 / 5;
        let mut dqn = paper_dqn(explore_steps);
        dqn.batch_size = batch;
        dqn.buffer_size = dqn.buffer_size.min(train_steps as usize);
        if size == "tiny" {
            dqn.learning_starts = 10;
        }
        let env = UavConfig {
            image_px: camera,
            max_steps,
            parallel_render: false,
            reward: sim_worlds::uav::RewardConfig { progress_log: ProgressLog::Metres, ..Default::default() },
            ..UavConfig::default()
        };
        Ok(Plan {
            size: size.to_string(),
            seeds: (0..n_seeds).collect(),
            learners: Learner::ALL.to_vec(),
            train_steps,
            explore_steps,
            eps_start: 0.3,
            eps_end: 0.01,
            curve_every: (train_steps / 25).max(5),
            eval_episodes,
            eval_seed: 0x0A5,
            drqn_seq_len: seq,
            drqn_hidden: 512,
            fc: 512,
            env,
            log_reading: LogReading::Metres,
            dqn,
            threads: 0,
        })
    }

    /// The plan for `args`: the size's preset, then every value the arguments set; then checked.
    pub fn from_args(args: &Args) -> Result<Plan> {
        let mut p = Plan::for_size(args.run.size().as_str())?;
        p.seeds = args.run.seed_list(p.seeds.len() as u64);
        if let Some(l) = &args.learners {
            let mut v: Vec<Learner> = Vec::new();
            for &x in l {
                if !v.contains(&x) {
                    v.push(x);
                }
            }
            p.learners = v;
        }
        if let Some(n) = args.steps {
            p.train_steps = n;
            p.curve_every = (n / 25).max(5);
            p.explore_steps = n * 4 / 5;
            p.dqn.buffer_size = Plan::for_size("full")?.dqn.buffer_size.min(n as usize);
        }
        if let Some(n) = args.explore_steps {
            p.explore_steps = n;
        }
        p.dqn.epsilon =
            Some(Schedule::Linear { start: p.eps_start, end: p.eps_end, duration: p.explore_steps });
        if let Some(n) = args.eval_episodes {
            p.eval_episodes = n as usize;
        }
        if let Some(lr) = args.lr {
            p.dqn.optimizer = OptimizerConfig::Adam(AdamConfig { lr: lr as f32, ..AdamConfig::default() });
        }
        if let Some(n) = args.buffer {
            p.dqn.buffer_size = n as usize;
        }
        if let Some(n) = args.batch {
            p.dqn.batch_size = n as usize;
        }
        if let Some(n) = args.observe_steps {
            p.dqn.learning_starts = n;
        }
        if let Some(n) = args.target_every {
            p.dqn.target_update_interval = n;
        }
        if let Some(g) = args.gamma {
            p.dqn.gamma = g;
        }
        if let Some(n) = args.seq_len {
            p.drqn_seq_len = n as usize;
        }
        if let Some(n) = args.lstm_hidden {
            p.drqn_hidden = n as usize;
        }
        if let Some(r) = args.log_reading {
            p.log_reading = r;
        }
        p.env.reward.progress_log = p.log_reading.progress_log();
        if let Some(w) = args.w_distance {
            p.env.reward.w_distance = w;
        }
        if let Some(w) = args.w_height {
            p.env.reward.w_height = w;
        }
        if let Some(w) = args.w_fuel {
            p.env.reward.w_fuel = w;
        }
        if let Some(n) = args.max_steps {
            p.env.max_steps = n as usize;
        }
        if let Some(n) = args.camera {
            p.env.image_px = n as usize;
        }
        p.threads = args.threads as usize;
        p.validate()?;
        Ok(p)
    }

    /// Every bound, before any work; errors name the flag.
    pub fn validate(&self) -> Result<()> {
        if self.seeds.is_empty() {
            bail!("--seeds: at least 1");
        }
        if self.learners.is_empty() {
            bail!("--learners: at least one of dqn, dueling, drqn");
        }
        let g = self.dqn.gamma;
        if !(g.is_finite() && (0.0..=1.0).contains(&g)) {
            bail!("--gamma {g}: expected a discount in [0, 1]");
        }
        if let OptimizerConfig::Adam(a) = &self.dqn.optimizer
            && !(a.lr.is_finite() && a.lr > 0.0 && a.lr <= 1.0)
        {
            bail!("--lr {}: expected a learning rate in (0, 1]", a.lr);
        }
        if self.dqn.learning_starts >= self.train_steps {
            bail!(
                "--observe-steps {}: must be below the training steps ({}), or nothing is learnt",
                self.dqn.learning_starts,
                self.train_steps
            );
        }
        for (k, w) in [
            ("--w-distance", self.env.reward.w_distance),
            ("--w-height", self.env.reward.w_height),
            ("--w-fuel", self.env.reward.w_fuel),
        ] {
            if !w.is_finite() {
                bail!("{k} {w}: expected a finite number");
            }
        }
        for l in &self.learners {
            self.agent(*l)?.validate().map_err(|e| anyhow::anyhow!("agent (--lr, --buffer, ...): {e}"))?;
        }
        Ok(())
    }

    /// The environment of `scene`.
    pub fn env_config(&self, scene: SceneKey) -> UavConfig {
        UavConfig { course: scene.course().to_string(), ..self.env.clone() }
    }

    /// The network of `learner` (input `[batch, 1, 81, 80]`, or `[batch, seq_len, 1, 81, 80]` for
    /// DRQN; output the nine Q-values).
    pub fn layers(&self, learner: Learner) -> Vec<LayerSpec> {
        match learner {
            Learner::Dqn | Learner::Dueling => {
                let mut l = trunk();
                l.push(LayerSpec::linear(TRUNK_OUT, self.fc));
                l.push(LayerSpec::Relu);
                l.push(if learner == Learner::Dueling {
                    LayerSpec::Dueling { inputs: self.fc, actions: ACTIONS }
                } else {
                    LayerSpec::linear(self.fc, ACTIONS)
                });
                l
            }
            Learner::Drqn => {
                let mut l = vec![LayerSpec::FoldTime];
                l.extend(trunk());
                l.push(LayerSpec::UnfoldTime { steps: self.drqn_seq_len });
                l.push(LayerSpec::LstmLast { input_size: TRUNK_OUT, hidden_size: self.drqn_hidden });
                l.push(LayerSpec::linear(self.drqn_hidden, ACTIONS));
                l
            }
        }
    }

    /// The agent of `learner`.
    pub fn agent(&self, learner: Learner) -> Result<DqnConfig> {
        let recurrent = (learner == Learner::Drqn)
            .then_some(Recurrent { hidden: self.drqn_hidden, seq_len: self.drqn_seq_len });
        Ok(DqnConfig {
            dueling: learner == Learner::Dueling,
            recurrent,
            layers: Some(self.layers(learner)),
            obs_shape: Some(vec![1, STATE_H, STATE_W]),
            eval_max_steps: self.env.max_steps as u64,
            ..self.dqn.clone()
        })
    }
}

/// Derive an independent stream seed from a run seed (SplitMix64 via rl-core).
pub fn stream(seed: u64, stream: u64) -> u64 {
    rl_core::dqn::derive_seed(seed, stream)
}
