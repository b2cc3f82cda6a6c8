//! The study's configuration: the Table A4 centre and one-at-a-time values, tuning budgets, sizes
//! (`--quick`, default, `--full`) and the experiment-specific flags.

use super::*;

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
    pub(crate) fn apply_rest(&mut self, rest: &[String]) -> Result<()> {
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

pub(crate) fn next_num(it: &mut std::slice::Iter<'_, String>, name: &str) -> Result<f64> {
    let v = it.next().with_context(|| format!("brabo: {name} needs a value"))?;
    v.parse::<f64>().with_context(|| format!("brabo: {name} expects a number, got `{v}`"))
}

pub(crate) fn size_name(opts: &ExperimentOptions) -> &'static str {
    if opts.rest.iter().any(|f| f == "--tiny") {
        return "tiny";
    }
    match opts.size {
        Size::Quick => "quick",
        Size::Default => "default",
        Size::Full => "full",
    }
}
