//! The simnav plan: every parameter of a run (sizes, seeds, the two worlds, the three policies, the
//! CNN, the DQN and the γ sweep), parsed from the run's [`Args`] and written to `config.json`.

use crate::RunArgs;
use anyhow::{Result, bail};
use nets::{AdamConfig, LayerSpec, OptimizerConfig};
use rl_core::dqn::{DqnConfig, Loss};
use serde::{Deserialize, Serialize};
use sim_worlds::simnav::{GenericMapConfig, MapKind, SimnavConfig};

/// The three policies of Table 3.1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Policy {
    /// Trained in the Corridor on 4 stacked frames, 5 turns.
    PCor,
    /// Trained in Generic maps on 4 stacked frames, 3 turns.
    PGen4,
    /// Trained in Generic maps on the current frame only, 3 turns.
    PGen1,
}

impl Policy {
    pub const ALL: [Policy; 3] = [Policy::PCor, Policy::PGen4, Policy::PGen1];
    /// The key in `summary.json` and file names.
    pub fn key(self) -> &'static str {
        match self {
            Policy::PCor => "p_cor",
            Policy::PGen4 => "p_gen4",
            Policy::PGen1 => "p_gen1",
        }
    }
    pub fn label(self) -> &'static str {
        match self {
            Policy::PCor => "P_Cor",
            Policy::PGen4 => "P_Gen4",
            Policy::PGen1 => "P_Gen1",
        }
    }
    /// The world it is trained in.
    pub fn train_map(self) -> MapKind {
        match self {
            Policy::PCor => MapKind::Corridor,
            Policy::PGen4 | Policy::PGen1 => MapKind::Generic,
        }
    }
    /// Frames it sees.
    pub fn frames(self, plan: &Plan) -> usize {
        match self {
            Policy::PGen1 => 1,
            _ => plan.frames,
        }
    }
    /// Its turn set (degrees): the Corridor's five, or the Generic map's three.
    pub fn turns(self, plan: &Plan) -> Vec<f64> {
        match self {
            Policy::PCor => plan.corridor_turns_deg.clone(),
            _ => plan.generic_turns_deg.clone(),
        }
    }
}

/// The CNN in front of the dueling head: convolutions (ReLU after each), one hidden fully
/// connected layer (ReLU, then dropout), then the dueling head `Q = V + A − mean(A)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CnnSpec {
    /// `[out_channels, kernel, stride]` per convolution (no padding).
    pub conv: Vec<[usize; 3]>,
    pub hidden: usize,
    /// Drop probability after the hidden layer (train mode only).
    pub dropout: f32,
}

impl CnnSpec {
    /// The layers for `frames × image × image` inputs and `actions` outputs.
    pub fn layers(&self, frames: usize, image: usize, actions: usize) -> Result<Vec<LayerSpec>> {
        let mut l = Vec::new();
        let (mut c, mut s) = (frames, image);
        for (i, &[out, k, st]) in self.conv.iter().enumerate() {
            if k == 0 || st == 0 || out == 0 || s < k {
                bail!(
                    "cnn.conv[{i}] = {:?}: needs non-zero sizes and an input of at least {k} pixels (has {s})",
                    [out, k, st]
                );
            }
            l.push(LayerSpec::conv2d(c, out, [k, k], [st, st], [0, 0]));
            l.push(LayerSpec::Relu);
            c = out;
            s = (s - k) / st + 1;
        }
        l.push(LayerSpec::Flatten);
        l.push(LayerSpec::linear(c * s * s, self.hidden));
        l.push(LayerSpec::Relu);
        if self.dropout > 0.0 {
            l.push(LayerSpec::Dropout { p: self.dropout });
        }
        l.push(LayerSpec::Dueling { inputs: self.hidden, actions });
        Ok(l)
    }
}

/// Every parameter of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// `tiny` (tests), `quick`, `default` or `full`.
    pub size: String,
    pub seeds: Vec<u64>,
    /// Environment steps of training per policy and seed.
    pub train_steps: u64,
    /// The training curve averages the episode returns in bins of this many steps.
    pub curve_every: u64,
    /// Test episodes per policy and world (the paper: 100).
    pub eval_episodes: usize,
    /// Length of a test episode (the paper: 500); also the training episodes' cap.
    pub eval_steps: usize,
    /// Seed of the test episodes (start poses, Generic maps), the same for every policy.
    pub eval_seed: u64,
    /// The Table 3.1 policies trained (and tested in both worlds); all three unless `--policies`
    /// names fewer (left out of `config.json` when all three, as before the field existed).
    #[serde(default = "all_policies", skip_serializing_if = "is_all_policies")]
    pub policies: Vec<Policy>,
    /// Discount of the three Table 3.1 policies.
    pub gamma: f32,
    /// The γ sweep (Fig. 3.5), trained as `sweep_policy`.
    pub gamma_sweep: Vec<f32>,
    pub sweep_policy: Policy,
    /// Also train `sweep_policy` with a plain linear head at the first γ of the sweep (Fig. 3.5 a).
    pub plain_head: bool,
    /// Frames stacked for P_Cor and P_Gen4.
    pub frames: usize,
    pub corridor_turns_deg: Vec<f64>,
    pub generic_turns_deg: Vec<f64>,
    /// The Corridor (its `turn_deg` is replaced by each policy's turn set).
    pub corridor: SimnavConfig,
    /// The Generic map (its `turn_deg` is replaced by each policy's turn set).
    pub generic: SimnavConfig,
    pub cnn: CnnSpec,
    /// The agent without its network (`layers` and `obs_shape` are set per policy) and γ.
    pub dqn: DqnConfig,
    /// Worker threads for the jobs (0 = one per core). Results do not depend on it.
    pub threads: usize,
}

/// The arguments of one run of `simnav` (`cargo xtask experiment simnav --help`). A value left out
/// takes the size's preset ([`Plan::for_size`]); the resolved [`Plan`] is written to `config.json`.
#[derive(clap::Args, Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Args {
    #[command(flatten)]
    pub run: RunArgs,
    /// Training steps per policy and seed.
    #[arg(long, value_parser = clap::value_parser!(u64).range(100..=100_000_000))]
    pub steps: Option<u64>,
    /// Test episodes per policy and world (the paper: 100).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub eval_episodes: Option<u64>,
    /// Test episode length (the paper: 500).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub eval_steps: Option<u64>,
    /// The Table 3.1 policies to train, comma-separated (default all three); a sensitivity of a
    /// Generic map's parameters can train only the policies trained there. Cells of the others
    /// stay empty and their claims undecided. The γ sweep is apart from it (`--gamma-sweep 0.95`
    /// leaves the sweep out).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub policies: Option<Vec<Policy>>,
    /// Discount of the three Table 3.1 policies (default 0.95, the paper's best).
    #[arg(long)]
    pub gamma: Option<f32>,
    /// The γ sweep, comma-separated (default 0.9,0.95,0.99).
    #[arg(long, value_delimiter = ',')]
    pub gamma_sweep: Option<Vec<f32>>,
    /// The policy the γ sweep trains.
    #[arg(long, value_enum)]
    pub sweep_policy: Option<Policy>,
    /// Also train the sweep policy with a plain linear head (no dueling) at the sweep's first γ.
    #[arg(long)]
    pub plain_head: bool,
    /// Depth image side in pixels (default: the size's; 84 except in tests).
    #[arg(long, value_parser = clap::value_parser!(u32).range(8..=512))]
    pub image: Option<u32>,
    /// Frames stacked for P_Cor and P_Gen4 (P_Gen1 always sees 1).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=16))]
    pub frames: Option<u64>,
    /// Horizontal field of the depth camera in degrees, both worlds (default 90, UnrealCV's; the
    /// image stays square, so the vertical field follows).
    #[arg(long)]
    pub hfov: Option<f64>,
    /// Depth (m) that reads 1 in the observation, nearer depths scaled linearly (default 10).
    #[arg(long)]
    pub max_depth: Option<f32>,
    /// Replay buffer size.
    #[arg(long, value_parser = clap::value_parser!(u64).range(100..=10_000_000))]
    pub buffer: Option<u64>,
    /// Adam learning rate.
    #[arg(long)]
    pub lr: Option<f64>,
    /// Dropout after the CNN's hidden layer.
    #[arg(long)]
    pub dropout: Option<f32>,
    /// Blocks per Generic map (begin and end included).
    #[arg(long, value_parser = clap::value_parser!(u64).range(2..=400))]
    pub blocks: Option<u64>,
    /// Least gap (m) between the begin block's obstacle and the spawn point of a Generic map
    /// (default 1: the obstacle's near side at least 0.8 m from the robot's side).
    #[arg(long)]
    pub spawn_gap: Option<f32>,
    /// Radius range (m) of a Generic map's obstacles, `LOW,HIGH` (default 0.15,0.5).
    #[arg(long, value_delimiter = ',', num_args = 1)]
    pub obstacle_radius: Option<Vec<f32>>,
    /// Generic maps without their cylinder obstacles (an ablation: the same tracks, walls only),
    /// in training and test.
    #[arg(long)]
    pub no_obstacles: bool,
    /// The reward constant k per metre (default: 10 / (500 · 0.2 m) = 0.1, so the best 500-step
    /// episode totals 10; 50 reads "average reward" as the mean per step, a best step earning 10).
    /// Test scores are always scaled so that the best episode scores 10.
    #[arg(long)]
    pub reward_k: Option<f64>,
    /// Share of training over which ε falls linearly from 1 to its final value.
    #[arg(long)]
    pub explore_fraction: Option<f64>,
    /// Worker threads for the jobs (0 = one per core). Results do not depend on it.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1024))]
    pub threads: u64,
}

/// The study's DQN (γ and the network are set per job): Adam 2.5e-4, batch 32, Huber loss, gradient
/// norm clipped at 10, training every 4 steps with one gradient step, target copied every 1000
/// steps, ε linear from 1 to 0.05 over the first half of training.
pub fn simnav_dqn(buffer: usize, learning_starts: u64) -> DqnConfig {
    DqnConfig {
        hidden: Vec::new(),
        dueling: true,
        double: true,
        optimizer: OptimizerConfig::Adam(AdamConfig { lr: 2.5e-4, ..AdamConfig::default() }),
        gamma: 0.95,
        batch_size: 32,
        buffer_size: buffer,
        learning_starts,
        train_freq: 4,
        gradient_steps: 1,
        target_update_interval: 1000,
        loss: Loss::Huber,
        max_grad_norm: Some(10.0),
        epsilon: None,
        exploration_fraction: 0.5,
        exploration_initial_eps: 1.0,
        exploration_final_eps: 0.05,
        ..DqnConfig::default()
    }
}

impl Plan {
    /// The plan of a size before flags.
    pub fn for_size(size: &str) -> Result<Plan> {
        // (seeds, train steps, eval episodes, image, buffer, learning starts, blocks)
        let (n_seeds, train_steps, eval_episodes, image, buffer, starts, blocks) = match size {
            "tiny" => (2, 300, 2, 36, 300, 50, 4),
            "quick" => (2, 3_000, 5, 42, 3_000, 300, 8),
            "default" => (3, 10_000, 10, 84, 5_000, 1_000, 16),
            "full" => (5, 200_000, 100, 84, 20_000, 5_000, 16),
            other => bail!("size {other}: expected tiny, quick, default or full"),
        };
        let eval_steps = if size == "tiny" { 60 } else { 500 };
        let corridor = SimnavConfig {
            map: MapKind::Corridor,
            image,
            max_steps: eval_steps,
            parallel_render: false,
            record: false,
            ..SimnavConfig::default()
        };
        let generic = SimnavConfig {
            map: MapKind::Generic,
            generic: GenericMapConfig { blocks, ..GenericMapConfig::default() },
            map_per_episode: true,
            ..corridor.clone()
        };
        Ok(Plan {
            size: size.to_string(),
            seeds: (0..n_seeds).collect(),
            train_steps,
            curve_every: (train_steps / 50).max(10),
            eval_episodes,
            eval_steps,
            eval_seed: 0x51A7,
            policies: all_policies(),
            gamma: 0.95,
            gamma_sweep: vec![0.9, 0.95, 0.99],
            sweep_policy: Policy::PCor,
            plain_head: false,
            frames: 4,
            corridor_turns_deg: vec![0.0, 10.0, -10.0, 20.0, -20.0],
            generic_turns_deg: vec![0.0, 10.0, -10.0],
            corridor,
            generic,
            cnn: CnnSpec { conv: vec![[16, 8, 4], [32, 4, 2]], hidden: 256, dropout: 0.2 },
            dqn: simnav_dqn(buffer, starts),
            threads: 0,
        })
    }

    /// The plan for `args`: the size's preset, then every value the arguments set; then checked.
    pub fn from_args(args: &Args) -> Result<Plan> {
        let mut p = Plan::for_size(args.run.size().as_str())?;
        p.seeds = args.run.seed_list(p.seeds.len() as u64);
        if let Some(n) = args.steps {
            p.train_steps = n;
            p.curve_every = (n / 50).max(10);
        }
        if let Some(n) = args.eval_episodes {
            p.eval_episodes = n as usize;
        }
        if let Some(n) = args.eval_steps {
            p.eval_steps = n as usize;
            p.corridor.max_steps = n as usize;
            p.generic.max_steps = n as usize;
        }
        if let Some(ps) = &args.policies {
            // in the order of Table 3.1, each once
            p.policies = Policy::ALL.into_iter().filter(|q| ps.contains(q)).collect();
        }
        if let Some(g) = args.gamma {
            p.gamma = g;
        }
        if let Some(g) = &args.gamma_sweep {
            p.gamma_sweep = g.clone();
        }
        if let Some(s) = args.sweep_policy {
            p.sweep_policy = s;
        }
        p.plain_head = args.plain_head;
        if let Some(n) = args.image {
            p.corridor.image = n;
            p.generic.image = n;
        }
        // both bounded by the worlds' `validate` (`hfov_deg`, `max_depth_m`)
        if let Some(h) = args.hfov {
            p.corridor.hfov_deg = h;
            p.generic.hfov_deg = h;
        }
        if let Some(d) = args.max_depth {
            p.corridor.max_depth_m = d;
            p.generic.max_depth_m = d;
        }
        if let Some(n) = args.frames {
            p.frames = n as usize;
        }
        if let Some(n) = args.buffer {
            p.dqn.buffer_size = n as usize;
        }
        if let Some(lr) = args.lr {
            p.dqn.optimizer = OptimizerConfig::Adam(AdamConfig { lr: lr as f32, ..AdamConfig::default() });
        }
        if let Some(d) = args.dropout {
            p.cnn.dropout = d;
        }
        if let Some(b) = args.blocks {
            p.generic.generic.blocks = b as usize;
        }
        if let Some(g) = args.spawn_gap {
            p.generic.generic.spawn_gap_m = g;
        }
        if let Some(r) = &args.obstacle_radius {
            let &[lo, hi] = r.as_slice() else {
                bail!("--obstacle-radius {r:?}: expected two radii LOW,HIGH in metres");
            };
            p.generic.generic.obstacle_radius_m = [lo, hi];
        }
        if args.no_obstacles {
            p.generic.generic.obstacles = false;
        }
        if let Some(k) = args.reward_k {
            p.corridor.reward_k = Some(k);
            p.generic.reward_k = Some(k);
        }
        if let Some(f) = args.explore_fraction {
            p.dqn.exploration_fraction = f;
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
        if self.policies.is_empty() {
            bail!("--policies: at least one of p-cor, p-gen4, p-gen1");
        }
        for (k, g) in std::iter::once(("--gamma", self.gamma))
            .chain(self.gamma_sweep.iter().map(|&g| ("--gamma-sweep", g)))
        {
            if !(g.is_finite() && (0.0..=1.0).contains(&g)) {
                bail!("{k} {g}: expected a discount in [0, 1]");
            }
        }
        if !(self.cnn.dropout.is_finite() && (0.0..1.0).contains(&self.cnn.dropout)) {
            bail!("--dropout {}: expected a probability in [0, 1)", self.cnn.dropout);
        }
        if !(self.dqn.exploration_fraction.is_finite()
            && (0.0..=1.0).contains(&self.dqn.exploration_fraction))
        {
            bail!("--explore-fraction {}: expected a share in [0, 1]", self.dqn.exploration_fraction);
        }
        self.corridor.validate().map_err(|e| anyhow::anyhow!("corridor: {e}"))?;
        self.generic.validate().map_err(|e| anyhow::anyhow!("generic map: {e}"))?;
        for pol in Policy::ALL {
            let n = self.corridor.image as usize;
            self.cnn.layers(pol.frames(self), n, 2 * pol.turns(self).len())?;
            self.agent(pol, self.gamma, true)?
                .validate()
                .map_err(|e| anyhow::anyhow!("agent (--lr, --buffer, ...): {e}"))?;
        }
        Ok(())
    }

    /// The world `map` as policy `pol` acts in it (its turn set), for training or test.
    pub fn env_config(&self, map: MapKind, pol: Policy, test: bool) -> SimnavConfig {
        let mut c = match map {
            MapKind::Corridor => self.corridor.clone(),
            MapKind::Generic => self.generic.clone(),
        };
        c.turn_deg = pol.turns(self);
        c.record = test;
        c
    }

    /// The agent of policy `pol` at discount `gamma`, with a dueling or a plain linear head.
    pub fn agent(&self, pol: Policy, gamma: f32, dueling: bool) -> Result<DqnConfig> {
        let n = self.corridor.image as usize;
        let f = pol.frames(self);
        let actions = 2 * pol.turns(self).len();
        let mut layers = self.cnn.layers(f, n, actions)?;
        if !dueling && let Some(LayerSpec::Dueling { inputs, actions }) = layers.pop() {
            layers.push(LayerSpec::linear(inputs, actions));
        }
        Ok(DqnConfig {
            gamma,
            dueling,
            layers: Some(layers),
            obs_shape: Some(vec![f, n, n]),
            // each depth frame once in replay (the same batches, a quarter of the memory at 4)
            replay_frames: (f > 1).then_some(f),
            eval_max_steps: self.eval_steps as u64,
            ..self.dqn.clone()
        })
    }
}

fn all_policies() -> Vec<Policy> {
    Policy::ALL.to_vec()
}

fn is_all_policies(p: &[Policy]) -> bool {
    p == Policy::ALL
}

/// Derive an independent stream seed from a run seed (SplitMix64 via rl-core).
pub fn stream(seed: u64, stream: u64) -> u64 {
    rl_core::dqn::derive_seed(seed, stream)
}
