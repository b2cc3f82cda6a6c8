//! The study's plan: every parameter of a run (sizes, seeds, the three tasks' environments and
//! learners), parsed from the run's [`Args`] (clap) and written to `config.json`.

use crate::RunArgs;
use anyhow::{Result, bail};
use nets::{LayerSpec, OptimizerConfig, RmsPropConfig};
use rl_core::Schedule;
use rl_core::dqn::{DqnConfig, Loss};
use serde::{Deserialize, Serialize};
use sim_worlds::robobo::{AvoidConfig, ChaseConfig, ForageConfig, RoboboConfig, Role};

/// Which tasks to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskChoice {
    /// Task 1, IR obstacle avoidance.
    Avoid,
    /// Task 2, foraging by the camera (3-value and 6-value states).
    Forage,
    /// Task 3, the predator and the four prey levels.
    PredatorPrey,
    /// All three.
    #[default]
    All,
}

/// One task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    Avoid,
    Forage,
    PredatorPrey,
}

impl Task {
    pub fn key(self) -> &'static str {
        match self {
            Task::Avoid => "avoid",
            Task::Forage => "forage",
            Task::PredatorPrey => "predator_prey",
        }
    }
}

impl TaskChoice {
    pub fn tasks(self) -> Vec<Task> {
        match self {
            TaskChoice::Avoid => vec![Task::Avoid],
            TaskChoice::Forage => vec![Task::Forage],
            TaskChoice::PredatorPrey => vec![Task::PredatorPrey],
            TaskChoice::All => vec![Task::Avoid, Task::Forage, Task::PredatorPrey],
        }
    }
}

/// One deep Q-learner of the paper: `in → hidden (ReLU, dropout) → 3`, RMSprop, MSE, one gradient
/// step of `batch` per iteration after `random_observations` random steps, ε from `epsilon_start`
/// decreased by 1/N per iteration (N = the training iterations), the target from the online
/// weights (Algorithm 1 has no target network: ours is copied every step, before the update).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Learner {
    pub hidden: usize,
    pub dropout: f32,
    pub gamma: f32,
    pub lr: f32,
    /// RMSprop's squared-gradient smoothing (Keras' `rho`, 0.9) and ε (Keras' 1e-7).
    pub rmsprop_rho: f32,
    pub rmsprop_eps: f32,
    pub batch: usize,
    pub random_observations: u64,
    pub epsilon_start: f64,
    /// Replay capacity (Algorithm 1's N, no value given): large enough to keep every transition.
    pub replay_capacity: usize,
    /// Training iterations (environment steps, the random observations included).
    pub iterations: u64,
}

impl Learner {
    /// The paper's learner with `hidden` units, discount `gamma` and `iterations`.
    pub fn paper(hidden: usize, gamma: f32, iterations: u64) -> Self {
        Learner {
            hidden,
            dropout: 0.2,
            gamma,
            lr: 0.01,
            rmsprop_rho: 0.9,
            rmsprop_eps: 1e-7,
            batch: 64,
            random_observations: 500,
            epsilon_start: 0.9,
            replay_capacity: 100_000,
            iterations,
        }
    }

    /// The rl-core DQN of this learner for `inputs` observations.
    pub fn dqn(&self, inputs: usize) -> DqnConfig {
        DqnConfig {
            layers: Some(vec![
                LayerSpec::linear(inputs, self.hidden),
                LayerSpec::Relu,
                LayerSpec::Dropout { p: self.dropout },
                LayerSpec::linear(self.hidden, 3),
            ]),
            hidden: vec![self.hidden],
            optimizer: OptimizerConfig::RmsProp(RmsPropConfig {
                lr: self.lr,
                alpha: self.rmsprop_rho,
                eps: self.rmsprop_eps,
                ..RmsPropConfig::default()
            }),
            gamma: self.gamma,
            batch_size: self.batch,
            buffer_size: self.replay_capacity,
            learning_starts: self.random_observations,
            random_steps: None,
            train_freq: 1,
            gradient_steps: 1,
            target_update_interval: 1,
            loss: Loss::Mse,
            max_grad_norm: None,
            epsilon: Some(self.epsilon()),
            ..DqnConfig::default()
        }
    }

    /// ε: from `epsilon_start`, minus 1/N per iteration, not below 0.
    pub fn epsilon(&self) -> Schedule {
        Schedule::InverseStep { start: self.epsilon_start, end: 0.0, n: self.iterations.max(1) }
    }
}

/// Every parameter of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub size: String,
    pub tasks: Vec<Task>,
    pub seeds: Vec<u64>,
    /// Task 1.
    pub avoid: AvoidConfig,
    pub avoid_learner: Learner,
    /// Greedy test of the avoidance policy: episodes × steps (a crash ends an episode).
    pub avoid_eval_episodes: usize,
    pub avoid_eval_steps: usize,
    /// Task 2 (its `stacked` is set per state variant).
    pub forage: ForageConfig,
    pub forage_learner: Learner,
    /// Greedy test of a foraging policy: episodes, each until all food is eaten, the robot is
    /// stuck, or this many steps.
    pub forage_eval_episodes: usize,
    pub forage_eval_steps: usize,
    /// Task 3 (its `learner` and `caught_terminates` are set per learner).
    pub chase: ChaseConfig,
    pub predator_learner: Learner,
    pub prey_learner: Learner,
    /// Prey level 1's forward probability and the IR reading at which levels 2 and 3 avoid a wall.
    pub prey_forward_p: f64,
    pub wall_threshold: f32,
    /// Predator–prey test: episodes per prey level and seed, each cut at `catch_max_steps`.
    pub catch_episodes: usize,
    pub catch_max_steps: usize,
    /// "Too close" counts of the learned prey are summed over windows of this many iterations.
    pub too_close_window: u64,
    /// Training curves are binned into this many bins.
    pub curve_bins: usize,
    /// Cell (m) of the coverage grid and heat map.
    pub coverage_cell_m: f32,
    /// Seed of the test start poses (the same for every policy).
    pub eval_seed: u64,
    /// Worker threads (0 = one per core); results do not depend on it.
    pub threads: usize,
}

/// A positive, finite number.
fn positive(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(format!("`{s}`: expected a finite number > 0")) }
}

/// A number in [0, 1].
fn unit(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if (0.0..=1.0).contains(&v) { Ok(v) } else { Err(format!("`{s}`: expected a number in [0, 1]")) }
}

/// The arguments of one run of `robobo` (`cargo xtask experiment robobo --help`). A value left out
/// takes the size's preset ([`Plan::for_size`]); the whole resolved [`Plan`] is written to
/// `config.json`.
#[derive(clap::Args, Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Args {
    #[command(flatten)]
    pub run: RunArgs,
    /// Which tasks to run.
    #[arg(long, value_enum, default_value_t = TaskChoice::All)]
    pub task: TaskChoice,
    /// Task 1 training iterations (paper 9500).
    #[arg(long, value_parser = clap::value_parser!(u64).range(10..=10_000_000))]
    pub avoid_iterations: Option<u64>,
    /// Task 2 training iterations per state variant (paper 19 500).
    #[arg(long, value_parser = clap::value_parser!(u64).range(10..=10_000_000))]
    pub forage_iterations: Option<u64>,
    /// Task 3 predator training iterations (paper 15 000).
    #[arg(long, value_parser = clap::value_parser!(u64).range(10..=10_000_000))]
    pub predator_iterations: Option<u64>,
    /// Task 3 learned-prey training iterations (paper 14 500).
    #[arg(long, value_parser = clap::value_parser!(u64).range(10..=10_000_000))]
    pub prey_iterations: Option<u64>,
    /// Random observations before learning, every learner (paper 500).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    pub random_observations: Option<u64>,
    /// Discounts: task 1 (0.9), task 2 and the predator (0.6), the learned prey (0.9).
    #[arg(long, value_parser = unit)]
    pub avoid_gamma: Option<f64>,
    #[arg(long, value_parser = unit)]
    pub forage_gamma: Option<f64>,
    #[arg(long, value_parser = unit)]
    pub prey_gamma: Option<f64>,
    /// RMSprop learning rate, every learner (paper 0.01).
    #[arg(long, value_parser = positive)]
    pub lr: Option<f64>,
    /// Dropout after the hidden layer, every learner (paper 0.2).
    #[arg(long, value_parser = unit)]
    pub dropout: Option<f64>,
    /// Batch size, every learner (paper 64).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub batch: Option<u64>,
    /// Replay capacity, every learner (not in the paper; default keeps every transition).
    #[arg(long, value_parser = clap::value_parser!(u64).range(64..=100_000_000))]
    pub replay_capacity: Option<u64>,
    /// IR range and saturation distance (m; defaults 0.20 and 0.04).
    #[arg(long, value_parser = positive)]
    pub ir_max_range: Option<f64>,
    #[arg(long, value_parser = positive)]
    pub ir_saturation: Option<f64>,
    /// Forward speed (m/s, 0.2), turn rate (rad/s, π/3) and action duration (s, 0.5).
    #[arg(long, value_parser = positive)]
    pub linear_speed: Option<f64>,
    #[arg(long, value_parser = positive)]
    pub angular_speed: Option<f64>,
    #[arg(long, value_parser = positive)]
    pub action_duration: Option<f64>,
    /// Camera image size (80 × 60).
    #[arg(long, num_args = 2, value_names = ["W", "H"], value_parser = clap::value_parser!(u32).range(8..=2048))]
    pub camera: Option<Vec<u32>>,
    /// Task 1 episode cap in steps (1000).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    pub avoid_max_steps: Option<u64>,
    /// Task 2: blocked motions in a row that count as stuck (3).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub stuck_steps: Option<u64>,
    /// Task 3: "too close" centre distance (m, 0.4) and catch gap (m, 0.03).
    #[arg(long, value_parser = positive)]
    pub too_close_m: Option<f64>,
    #[arg(long, value_parser = positive)]
    pub catch_distance: Option<f64>,
    /// Task 3 test: episodes per prey level and seed (≥ 10 by default sizes) and their step cap.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub catch_episodes: Option<u64>,
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub catch_max_steps: Option<u64>,
    /// IR reading at which prey levels 2 and 3 turn away from a wall (0.3 ≈ 7 cm).
    #[arg(long, value_parser = unit)]
    pub wall_threshold: Option<f64>,
    /// Worker threads (0 = one per core). Results do not depend on it.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1024))]
    pub threads: u64,
}

impl Plan {
    /// The plan of a size before flags.
    pub fn for_size(size: &str) -> Result<Plan> {
        // (seeds, iteration scale, test episodes, catch episodes, catch cap, camera)
        let (n_seeds, scale, eval_eps, catch_eps, catch_cap, cam) = match size {
            "tiny" => (1, 0.03, 1, 2, 60, (40, 30)),
            "quick" => (3, 0.25, 3, 10, 300, (80, 60)),
            "default" => (5, 1.0, 5, 10, 500, (80, 60)),
            "full" => (10, 1.0, 10, 20, 500, (80, 60)),
            other => bail!("robobo: unknown size `{other}`; expected tiny, quick, default or full"),
        };
        let it = |n: f64| ((n * scale).round() as u64).max(40);
        let mut robot = RoboboConfig::default();
        (robot.camera_width, robot.camera_height) = cam;
        let mut avoid_learner = Learner::paper(128, 0.9, it(9500.0));
        let mut forage_learner = Learner::paper(10, 0.6, it(19_500.0));
        let mut predator_learner = Learner::paper(10, 0.6, it(15_000.0));
        let mut prey_learner = Learner::paper(10, 0.9, it(14_500.0));
        if size == "tiny" {
            for l in [&mut avoid_learner, &mut forage_learner, &mut predator_learner, &mut prey_learner] {
                l.random_observations = 50;
                l.batch = 16;
            }
        }
        let avoid = AvoidConfig { robot: robot.clone(), ..AvoidConfig::default() };
        let forage = ForageConfig { robot: robot.clone(), ..ForageConfig::default() };
        let chase = ChaseConfig { robot, ..ChaseConfig::default() };
        Ok(Plan {
            size: size.to_string(),
            tasks: TaskChoice::All.tasks(),
            seeds: (0..n_seeds).collect(),
            avoid,
            avoid_learner,
            avoid_eval_episodes: eval_eps,
            avoid_eval_steps: if size == "tiny" { 100 } else { 1000 },
            forage,
            forage_learner,
            forage_eval_episodes: eval_eps,
            forage_eval_steps: if size == "tiny" { 60 } else { 500 },
            chase,
            predator_learner,
            prey_learner,
            prey_forward_p: 0.6,
            wall_threshold: 0.3,
            catch_episodes: catch_eps,
            catch_max_steps: catch_cap,
            too_close_window: 800,
            curve_bins: 20,
            coverage_cell_m: 0.1,
            eval_seed: 0xB0B0,
            threads: 0,
        })
    }

    /// The plan for `args`: the size's preset, then every value the arguments set.
    pub fn from_args(args: &Args) -> Result<Plan> {
        args.run.refuse_job_checkpoints("robobo")?;
        let mut p = Plan::for_size(args.run.size().as_str())?;
        p.tasks = args.task.tasks();
        p.seeds = args.run.seed_list(p.seeds.len() as u64);
        let set_it = |l: &mut Learner, v: Option<u64>| {
            if let Some(n) = v {
                l.iterations = n;
            }
        };
        set_it(&mut p.avoid_learner, args.avoid_iterations);
        set_it(&mut p.forage_learner, args.forage_iterations);
        set_it(&mut p.predator_learner, args.predator_iterations);
        set_it(&mut p.prey_learner, args.prey_iterations);
        if let Some(g) = args.avoid_gamma {
            p.avoid_learner.gamma = g as f32;
        }
        if let Some(g) = args.forage_gamma {
            p.forage_learner.gamma = g as f32;
            p.predator_learner.gamma = g as f32;
        }
        if let Some(g) = args.prey_gamma {
            p.prey_learner.gamma = g as f32;
        }
        for l in [&mut p.avoid_learner, &mut p.forage_learner, &mut p.predator_learner, &mut p.prey_learner] {
            if let Some(n) = args.random_observations {
                l.random_observations = n;
            }
            if let Some(v) = args.lr {
                l.lr = v as f32;
            }
            if let Some(v) = args.dropout {
                if v >= 1.0 {
                    bail!("--dropout {v}: expected a probability below 1");
                }
                l.dropout = v as f32;
            }
            if let Some(v) = args.batch {
                l.batch = v as usize;
            }
            if let Some(v) = args.replay_capacity {
                l.replay_capacity = v as usize;
            }
        }
        for r in [&mut p.avoid.robot, &mut p.forage.robot, &mut p.chase.robot] {
            if let Some(v) = args.ir_max_range {
                r.ir_max_range = v as f32;
            }
            if let Some(v) = args.ir_saturation {
                r.ir_saturation = v as f32;
            }
            if let Some(v) = args.linear_speed {
                r.linear_speed = v;
            }
            if let Some(v) = args.angular_speed {
                r.angular_speed = v;
            }
            if let Some(v) = args.action_duration {
                r.action_duration = v;
            }
            if let Some(c) = &args.camera {
                (r.camera_width, r.camera_height) = (c[0], c[1]);
            }
            r.validate().map_err(|e| anyhow::anyhow!("robot: {e}"))?;
        }
        if let Some(v) = args.avoid_max_steps {
            p.avoid.max_steps = v as usize;
        }
        if let Some(v) = args.stuck_steps {
            p.forage.stuck_steps = v as usize;
        }
        if let Some(v) = args.too_close_m {
            p.chase.too_close_m = v as f32;
        }
        if let Some(v) = args.catch_distance {
            p.chase.catch_distance = v as f32;
        }
        if let Some(v) = args.catch_episodes {
            p.catch_episodes = v as usize;
        }
        if let Some(v) = args.catch_max_steps {
            p.catch_max_steps = v as usize;
        }
        if let Some(v) = args.wall_threshold {
            p.wall_threshold = v as f32;
        }
        for (name, l) in [
            ("avoid", &p.avoid_learner),
            ("forage", &p.forage_learner),
            ("predator", &p.predator_learner),
            ("prey", &p.prey_learner),
        ] {
            if l.random_observations >= l.iterations {
                bail!(
                    "{name}: --random-observations {} must be below the training iterations {}",
                    l.random_observations,
                    l.iterations
                );
            }
        }
        p.threads = args.threads as usize;
        Ok(p)
    }

    /// The chase environment with `learner` driving its robot.
    pub fn chase_config(&self, learner: Role) -> ChaseConfig {
        let mut c = self.chase.clone();
        c.learner = learner;
        // The predator is the foraging learner (no terminal state); the prey's catch is terminal.
        c.caught_terminates = learner == Role::Prey;
        c
    }
}

/// Derive an independent stream seed from a run seed (SplitMix64 via rl-core).
pub fn stream(seed: u64, stream: u64) -> u64 {
    rl_core::dqn::derive_seed(seed, stream)
}
