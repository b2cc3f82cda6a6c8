//! The study's configuration: the Table A4 centre and one-at-a-time values, tuning budgets, sizes
//! (`--quick`, default, `--full`) and the experiment-specific flags.

use super::*;
use crate::RunArgs;

/// The pixel → grid map fitted to the calibration points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitChoice {
    /// The paper's eq. A7, `T = P0·P⁺`.
    Affine,
    /// A homography (stereo-vision's normalised DLT).
    Projective,
}

/// A positive, finite number (for scale factors).
fn positive_finite(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 && v <= 100.0 {
        Ok(v)
    } else {
        Err(format!("`{s}`: expected a finite number in (0, 100]"))
    }
}

/// A number in (0, 1].
fn unit_interval(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 && v <= 1.0 {
        Ok(v)
    } else {
        Err(format!("`{s}`: expected a number in (0, 1]"))
    }
}

/// The arguments of one run of `brabo` (`cargo xtask experiment brabo --help`). A value left out
/// takes the size's preset ([`BraboConfig::for_size`]); the resolved [`BraboConfig`] is written to
/// `config.json`.
#[derive(clap::Args, Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Args {
    #[command(flatten)]
    pub run: RunArgs,
    /// The reading of eq. 4's reward (default: table-a4, the one Table A4's rows imply).
    #[arg(long, value_enum)]
    pub reward: Option<Reward>,
    /// Skip the GA/PSO tuning.
    #[arg(long)]
    pub no_tuning: bool,
    /// The learner GA and PSO train at every evaluation (default: double_dqn; the paper does not
    /// name one).
    #[arg(long, value_enum)]
    pub tune_algo: Option<Algo>,
    /// Train only the centre configuration, not the Table A4 one-at-a-time study.
    #[arg(long)]
    pub no_sweep: bool,
    /// The pixel → grid map (default: affine, the paper's eq. A7).
    #[arg(long, value_enum)]
    pub fit: Option<FitChoice>,
    /// Multiply the deep learners' episodes by this (1 = the paper's; default: the size's).
    #[arg(long, value_parser = positive_finite)]
    pub deep_episode_scale: Option<f64>,
    /// The LSTM learners' sequence length (states in one input window).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=300))]
    pub seq_len: Option<u64>,
    /// Train the deep learners every N agent steps (default 1, the toolbox's).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub train_freq: Option<u64>,
    /// The deep learners' target smoothing factor after each gradient step (default 1e-3).
    #[arg(long, value_parser = unit_interval)]
    pub target_tau: Option<f64>,
    /// What the deep learners' network is fed (default: raw, the state number 1 … 70).
    #[arg(long, value_enum)]
    pub deep_input: Option<learners::DeepInput>,
    /// ε is multiplied by 1 − X after every step down to 0.01 (default 0.005, the toolbox's).
    #[arg(long, value_parser = unit_interval)]
    pub epsilon_decay: Option<f64>,
    /// Run the deep learners' one-at-a-time points on the first N seeds only (default: the size's).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub deep_sweep_seeds: Option<u64>,
    /// GA population and generations.
    #[arg(long, num_args = 2, value_names = ["POP", "GENS"], value_parser = clap::value_parser!(u64).range(2..=10_000))]
    pub ga: Option<Vec<u64>>,
    /// PSO swarm size and iterations.
    #[arg(long, num_args = 2, value_names = ["SWARM", "ITERS"], value_parser = clap::value_parser!(u64).range(2..=10_000))]
    pub pso: Option<Vec<u64>>,
}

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
    /// The deep learners' one-at-a-time points (not their centre) run on this many of the seeds
    /// (all when `None`).
    pub deep_sweep_seeds: Option<usize>,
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
    /// A deep tuned learner trains `episodes × episode_scale` episodes (the study's deep scale, at
    /// most [`TUNING_DEEP_EPISODE_SCALE`]);
    /// the searched and reported episode counts stay in Table 5's units. 1 for a tabular learner.
    pub episode_scale: f64,
    /// What a greedy path that misses the goal scores before its distance from the goal is added:
    /// longer than any greedy path that reaches it ([`miss_floor_mm`]), so every miss ranks below
    /// every hit.
    pub miss_floor_mm: f64,
    /// Points per axis of the objective's profile through the best point found (its flatness).
    pub profile_points: usize,
}

/// A deep tuned learner trains at most this share of the searched episodes (10–250 of Table 5's
/// 200–5000): each evaluation is one deep training, and a failing one runs every episode to its
/// step cap with a gradient step per agent step.
pub const TUNING_DEEP_EPISODE_SCALE: f64 = 0.05;

/// An upper bound on the length of any greedy path that reaches the goal: such a path visits each
/// of the `rows × cols` cells at most once, and no move is longer than a jump over one cell.
pub fn miss_floor_mm(rows: usize, cols: usize) -> f64 {
    let jump = robot::cell_distance_mm((1, 1), (3, 1)).max(robot::cell_distance_mm((1, 1), (1, 3)));
    (rows * cols) as f64 * jump
}

/// The tuning objective (mm, minimised): a greedy path that reaches the goal scores its length;
/// one that misses scores `miss_floor` plus its distance from the goal, so every miss ranks below
/// every hit, and misses rank by how close to the goal they end.
pub fn tuning_objective(r: &RunResult, miss_floor: f64) -> f64 {
    if r.reaches_goal { r.path_length_mm } else { miss_floor + r.goal_error_mm }
}

/// Every parameter of a run (written to `config.json`).
#[derive(Debug, Clone, Serialize)]
pub struct BraboConfig {
    pub size: String,
    pub seeds: Vec<u64>,
    /// The reading of eq. 4 every learner (and the tuning) trains with.
    pub reward: Reward,
    pub layout: GridConfig,
    /// ε-greedy exploration of all four learners (MATLAB's defaults).
    pub exploration: learners::Exploration,
    pub study: StudyConfig,
    pub deep: DeepConfig,
    pub average_window: usize,
    pub vision: vision::VisionConfig,
    pub tuning: TuningConfig,
    pub robot: robot::RobotConfig,
    /// Layouts of Fig. 14/15 (recovered by the camera) trained with this learner.
    pub layouts_algo: Algo,
}

pub(crate) fn hyper(episodes: u64, steps: u64, lr: f64, gamma: f64) -> Hyper {
    Hyper { episodes, steps_per_episode: steps, learning_rate: lr, gamma }
}

impl BraboConfig {
    /// The configuration of a size (`tiny` is the end-to-end test's).
    pub fn for_size(size: &str) -> Result<Self> {
        let table5 = paper::TABLE_5.iter().map(|(n, l, h)| (n.to_string(), *l, *h)).collect::<Vec<_>>();
        let mut c = BraboConfig {
            size: size.into(),
            seeds: vec![0, 1, 2],
            reward: Reward::default(),
            layout: paper_grid(),
            exploration: learners::Exploration::default(),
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
                deep_sweep_seeds: None,
            },
            deep: DeepConfig::default(),
            average_window: 5,
            vision: vision::VisionConfig::default(),
            tuning: TuningConfig {
                enabled: true,
                algo: Algo::DoubleDqn,
                reward: Reward::default(),
                ga: paper_ga(),
                pso: paper_pso(),
                bounds: table5,
                episode_scale: 1.0,
                miss_floor_mm: miss_floor_mm(7, 10),
                profile_points: 9,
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
                c.deep.batch_size = 16;
                c.vision.random_layouts_per_count = 1;
                c.tuning.ga = GaConfig { population: 3, generations: 1, ..paper_ga() };
                c.tuning.pso = PsoConfig { swarm: 3, iterations: 1, ..paper_pso() };
                c.tuning.profile_points = 3;
                c.tuning.bounds = vec![
                    ("episodes".into(), 20.0, 60.0),
                    ("steps_per_episode".into(), 20.0, 50.0),
                    ("learning_rate".into(), 0.0, 1.0),
                    ("gamma".into(), 0.0, 1.0),
                ];
            }
            "quick" => {
                c.seeds = vec![0, 1];
                c.study.deep_episode_scale = 0.05;
                c.study.deep_sweep_seeds = Some(1);
                c.tuning.ga = GaConfig { population: 6, generations: 2, ..paper_ga() };
                c.tuning.pso = PsoConfig { swarm: 6, iterations: 2, ..paper_pso() };
                c.tuning.profile_points = 5;
                c.vision.random_layouts_per_count = 3;
            }
            "default" => {
                c.study.deep_episode_scale = 0.1;
                c.study.deep_sweep_seeds = Some(1);
                c.tuning.ga = GaConfig { population: 6, generations: 3, ..paper_ga() };
                c.tuning.pso = PsoConfig { swarm: 6, iterations: 3, ..paper_pso() };
                c.tuning.profile_points = 5;
            }
            "full" => {
                // The deep learners at Table A4's smallest episode count (1000), their centre on
                // every seed and their one-at-a-time points on the first: with a gradient step
                // per agent step (the toolbox's) a 5000-episode deep run that fails costs
                // 1.5 M steps, and the whole deep study on 5 seeds would take hours on 2 cores.
                c.seeds = vec![0, 1, 2, 3, 4];
                c.study.deep_episode_scale = 0.2;
                c.study.deep_sweep_seeds = Some(1);
                c.vision.random_layouts_per_count = 10;
                c.tuning.ga = GaConfig { population: 8, generations: 4, ..paper_ga() };
                c.tuning.pso = PsoConfig { swarm: 8, iterations: 4, ..paper_pso() };
                c.tuning.profile_points = 7;
            }
            other => bail!("brabo: unknown size `{other}`; expected tiny, quick, default or full"),
        }
        Ok(c)
    }

    /// The configuration for `args`: the size's preset, then every value the arguments set.
    pub fn from_args(args: &Args) -> Result<Self> {
        args.run.refuse_job_checkpoints("brabo")?;
        let size = args.run.size().as_str();
        let mut c = BraboConfig::for_size(size)?;
        c.seeds = args.run.seed_list(c.seeds.len() as u64);
        if let Some(r) = args.reward {
            c.reward = r;
        }
        c.tuning.reward = c.reward;
        if let Some(a) = args.tune_algo {
            c.tuning.algo = a;
        }
        if let Some(t) = args.target_tau {
            c.deep.target_tau = t as f32;
        }
        if let Some(i) = args.deep_input {
            c.deep.input = i;
        }
        if let Some(d) = args.epsilon_decay {
            c.exploration.epsilon_decay = d;
        }
        if let Some(fit) = args.fit {
            c.vision.fit = match fit {
                FitChoice::Affine => vision::FitModel::Affine,
                FitChoice::Projective => vision::FitModel::Projective,
            };
        }
        if args.no_tuning {
            c.tuning.enabled = false;
        }
        if args.no_sweep {
            c.study.sweep = false;
        }
        if let Some(n) = args.deep_sweep_seeds {
            c.study.deep_sweep_seeds = Some(n as usize);
        }
        if let Some(x) = args.deep_episode_scale {
            c.study.deep_episode_scale = x;
        }
        if let Some(n) = args.seq_len {
            c.deep.seq_len = n as usize;
        }
        if let Some(n) = args.train_freq {
            c.deep.train_freq = n;
        }
        // A deep tuned learner trains at the study's deep scale, on the size's small budget (a
        // 5000-episode deep training per evaluation is out of reach on 2 cores); a tabular one at
        // the paper's scale, with the paper's budget at --full (GA 50 × 400, PSO 40 × 800; both
        // with the toolbox's stall stops).
        if c.tuning.algo.is_deep() {
            c.tuning.episode_scale = c.study.deep_episode_scale.min(TUNING_DEEP_EPISODE_SCALE);
        } else if size == "full" {
            (c.tuning.ga, c.tuning.pso) = (paper_ga(), paper_pso());
        }
        if let Some(v) = &args.ga {
            (c.tuning.ga.population, c.tuning.ga.generations) = (v[0] as usize, v[1] as usize);
        }
        if let Some(v) = &args.pso {
            (c.tuning.pso.swarm, c.tuning.pso.iterations) = (v[0] as usize, v[1] as usize);
        }
        Ok(c)
    }

    /// The centre of `algo`'s study, with the deep episode scale applied.
    pub(crate) fn centre(&self, algo: Algo) -> Hyper {
        if algo.is_deep() { self.scale_deep(self.study.centre_deep) } else { self.study.centre_tabular }
    }

    pub(crate) fn scale_deep(&self, mut h: Hyper) -> Hyper {
        h.episodes = ((h.episodes as f64 * self.study.deep_episode_scale).round() as u64).max(1);
        h
    }

    /// The one-at-a-time points of `algo`: (parameter, value, hyper), the centre under "centre".
    pub(crate) fn study_points(&self, algo: Algo, sweep: bool) -> Vec<(String, f64, Hyper)> {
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

/// The paper's grid world: 7 × 10, start (1, 1), goal (5, 9), obstacles (2, 3) and (4, 8) (its
/// Table 1 layout as cells), the paper's reward components and the literal "closer" reading.
pub fn paper_grid() -> GridConfig {
    GridConfig {
        rows: 7,
        cols: 10,
        start: (1, 1),
        goal: (5, 9),
        obstacles: vec![(2, 3), (4, 8)],
        rewards: rl_core::envs::gridworld::GridRewards::default(),
        shaping: rl_core::envs::gridworld::Shaping::Closer,
    }
}

/// The paper's tabular centre: 5000 episodes of 300 steps, α 1, γ 0.99, ε linear 1 → 0.01 over the
/// episodes.
pub fn paper_tabular() -> rl_core::tabular::TabularConfig {
    use rl_core::tabular::{TabularConfig, UpdateRule};
    use rl_core::{Per, Schedule};
    TabularConfig {
        rule: UpdateRule::QLearning,
        alpha: 1.0,
        gamma: 0.99,
        epsilon: Schedule::linear(1.0, 0.01, 5000),
        epsilon_per: Per::Episode,
        episodes: 5000,
        max_steps_per_episode: 300,
        init_q: 0.0,
        seed: 0,
    }
}

/// The paper's GA: population 50, 400 generations — MATLAB `ga`'s defaults for 4 variables, as
/// is every setting the paper leaves out (rl-core's `GaConfig::default`).
pub fn paper_ga() -> GaConfig {
    GaConfig { population: 50, generations: 400, ..GaConfig::default() }
}

/// The paper's PSO: swarm 40 ("(100, 40)": min(100, 10 · nvars)), 800 iterations, initial span
/// 2000, weights 1.49 — MATLAB `particleswarm`'s defaults for 4 variables, as is every setting the
/// paper leaves out (adaptive inertia in [0.1, 1.1], MinNeighborsFraction 0.25, stall stop).
pub fn paper_pso() -> PsoConfig {
    PsoConfig { swarm: 40, iterations: 800, initial_span: 2000.0, ..PsoConfig::default() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brabo::learners::{Hyper, Outcome};

    fn run_ending(path: Vec<(usize, usize)>) -> RunResult {
        let goal = (5, 9);
        let last = *path.last().unwrap();
        RunResult {
            algo: Algo::DoubleDqn,
            reward: Reward::TableA4,
            hyper: Hyper { episodes: 1, steps_per_episode: 300, learning_rate: 1e-4, gamma: 0.99 },
            seed: 0,
            path_length_mm: robot::path_length_mm(&path),
            progress_length_mm: 0.0,
            reaches_goal: last == goal,
            end_cell: last,
            outcome: Outcome::of(last, goal),
            goal_error_mm: robot::cell_distance_mm(last, goal),
            path,
            average_reward: 0.0,
            average_steps: 0.0,
            total_agent_steps: 0,
            train_s: 0.0,
            returns: vec![],
            lengths: vec![],
        }
    }

    /// A miss never ties with or beats a hit: the shortest miss one cell short (198.16 mm at
    /// (5, 8)) scores above the longest greedy path that could reach the goal — a snake through
    /// all 70 cells, each move a jump — and above the paper's 216.07 mm; misses rank by their
    /// distance from the goal; a hit scores its path length.
    #[test]
    fn the_objective_ranks_every_miss_below_every_hit() {
        let floor = miss_floor_mm(7, 10);
        let mut short: Vec<(usize, usize)> = (1..=5).map(|r| (r, 1)).collect();
        short.extend((2..=8).map(|c| (5, c)));
        let one_short = run_ending(short.clone());
        assert!((one_short.path_length_mm - 198.16).abs() < 0.005);
        let mut hit_path = short;
        hit_path.push((5, 9));
        let hit = run_ending(hit_path);
        assert!(hit.reaches_goal && !one_short.reaches_goal);
        assert_eq!(tuning_objective(&hit, floor), hit.path_length_mm);
        assert!(tuning_objective(&one_short, floor) > tuning_objective(&hit, floor));
        // The longest conceivable hit: 70 cells visited once, every move a two-cell jump.
        let jump = robot::cell_distance_mm((1, 1), (3, 1)).max(robot::cell_distance_mm((1, 1), (1, 3)));
        assert!(tuning_objective(&one_short, floor) > 69.0 * jump);
        // Closer misses score lower.
        let far = run_ending(vec![(1, 1)]);
        assert!(tuning_objective(&far, floor) > tuning_objective(&one_short, floor));
        // A boustrophedon through every free cell that ends on the goal is a hit below the floor.
        let mut snake = Vec::new();
        for r in 1..=7 {
            for c in 1..=10 {
                snake.push((r, if r % 2 == 1 { c } else { 11 - c }));
            }
        }
        assert!(robot::path_length_mm(&snake) < floor);
    }
}
