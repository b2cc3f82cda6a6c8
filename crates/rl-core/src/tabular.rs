//! Tabular Q-learning and SARSA over a state [`Discretiser`].
//!
//! Both agents are ε-greedy over a [`QTable`] of f64 (ties go to the lowest action index), with ε from
//! a [`Schedule`] counted in episodes or in steps. Episodes end on termination (no bootstrap) or after
//! `max_steps_per_episode` steps (a truncation: the update bootstraps).
//!
//! Q-learning: `Q(s,a) += α (r + γ (1 − term) max_a' Q(s',a') − Q(s,a))`.
//! SARSA: `Q(s,a) += α (r + γ (1 − term) Q(s',a') − Q(s,a))` with `a'` the next action taken.

use crate::env::{Env, EnvError};
use crate::schedule::Schedule;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Maps observations to state indices `0..n_states()`.
pub trait Discretiser<O> {
    fn n_states(&self) -> usize;
    fn index(&self, obs: &O) -> usize;
}

/// For environments whose observation already is a state index (`Discrete(n)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Identity {
    pub n: usize,
}

impl Discretiser<usize> for Identity {
    fn n_states(&self) -> usize {
        self.n
    }
    #[inline]
    fn index(&self, obs: &usize) -> usize {
        (*obs).min(self.n.saturating_sub(1))
    }
}

/// Equal-width bins per dimension over `[low, high)`; values outside clamp into the end bins; the
/// index is mixed-radix with the first dimension most significant. The q-vs-dqn study's 140 … 440
/// step 5 is `low 140, high 440, bins 60` per column.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UniformBins {
    low: Vec<f32>,
    high: Vec<f32>,
    bins: Vec<usize>,
}

/// A discretiser that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DiscretiserError {
    #[error("UniformBins: low, high and bins have lengths {0}, {1}, {2}; they must be equal and non-zero")]
    Lengths(usize, usize, usize),
    #[error(
        "UniformBins dimension {dim}: need low < high and bins >= 1, got low {low}, high {high}, bins {bins}"
    )]
    Dim { dim: usize, low: f32, high: f32, bins: usize },
    #[error("UniformBins: {0} states overflow usize")]
    TooMany(String),
}

impl UniformBins {
    pub fn new(low: Vec<f32>, high: Vec<f32>, bins: Vec<usize>) -> Result<Self, DiscretiserError> {
        if low.len() != high.len() || low.len() != bins.len() || low.is_empty() {
            return Err(DiscretiserError::Lengths(low.len(), high.len(), bins.len()));
        }
        for d in 0..low.len() {
            if low[d].partial_cmp(&high[d]) != Some(std::cmp::Ordering::Less) || bins[d] == 0 {
                return Err(DiscretiserError::Dim { dim: d, low: low[d], high: high[d], bins: bins[d] });
            }
        }
        bins.iter()
            .try_fold(1usize, |a, &b| a.checked_mul(b))
            .ok_or_else(|| DiscretiserError::TooMany(format!("{bins:?}")))?;
        Ok(UniformBins { low, high, bins })
    }
    /// The bin of value `v` in dimension `d`.
    pub fn bin(&self, d: usize, v: f32) -> usize {
        let f = (v - self.low[d]) / (self.high[d] - self.low[d]) * self.bins[d] as f32;
        if f.is_nan() || f < 0.0 { 0 } else { (f as usize).min(self.bins[d] - 1) }
    }
}

impl Discretiser<Vec<f32>> for UniformBins {
    fn n_states(&self) -> usize {
        self.bins.iter().product()
    }
    fn index(&self, obs: &Vec<f32>) -> usize {
        let mut i = 0;
        for d in 0..self.bins.len() {
            let v = obs.get(d).copied().unwrap_or(self.low[d]);
            i = i * self.bins[d] + self.bin(d, v);
        }
        i
    }
}

/// A table of action values, `n_states × n_actions`, row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QTable {
    pub n_states: usize,
    pub n_actions: usize,
    pub q: Vec<f64>,
}

impl QTable {
    pub fn new(n_states: usize, n_actions: usize, init: f64) -> Self {
        QTable { n_states, n_actions, q: vec![init; n_states * n_actions] }
    }
    #[inline]
    pub fn row(&self, s: usize) -> &[f64] {
        &self.q[s * self.n_actions..(s + 1) * self.n_actions]
    }
    #[inline]
    pub fn get(&self, s: usize, a: usize) -> f64 {
        self.q[s * self.n_actions + a]
    }
    /// The greedy action (lowest index on ties).
    #[inline]
    pub fn greedy(&self, s: usize) -> usize {
        let row = self.row(s);
        let mut best = 0;
        for a in 1..row.len() {
            if row[a] > row[best] {
                best = a;
            }
        }
        best
    }
    #[inline]
    pub fn max(&self, s: usize) -> f64 {
        self.row(s).iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }
}

/// What ε counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Per {
    Episode,
    Step,
}

/// Q-learning's settings. `Default` is the q-vs-dqn study's (α 0.1, γ 0.9, constant ε 0.1, episodes of
/// at most 1000 steps); [`QLearningConfig::brabo`] is the BRABO study's centre point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QLearningConfig {
    /// Learning rate α.
    pub alpha: f64,
    /// Discount γ.
    pub gamma: f64,
    /// ε of the ε-greedy behaviour policy.
    pub epsilon: Schedule,
    /// Whether `epsilon` counts episodes or steps.
    pub epsilon_per: Per,
    /// Episodes `train` runs.
    pub episodes: u64,
    /// Truncation length of an episode.
    pub max_steps_per_episode: u64,
    /// Initial Q value.
    pub init_q: f64,
    /// Seed of the exploration stream (the env is reset with `seed + episode` on the first episode).
    pub seed: u64,
}

impl Default for QLearningConfig {
    fn default() -> Self {
        QLearningConfig {
            alpha: 0.1,
            gamma: 0.9,
            epsilon: Schedule::constant(0.1),
            epsilon_per: Per::Step,
            episodes: 1000,
            max_steps_per_episode: 1000,
            init_q: 0.0,
            seed: 0,
        }
    }
}

impl QLearningConfig {
    /// BRABO: 5000 episodes of 300 steps, α 1, γ 0.99, ε linear 1 → 0.01 over the episodes.
    pub fn brabo() -> Self {
        QLearningConfig {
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
}

/// SARSA's settings. `Default` is the BRABO study's centre point (5000 episodes of 300 steps, α 1,
/// γ 0.99, ε linear 1 → 0.01 over the episodes), the only study that uses SARSA.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SarsaConfig {
    pub alpha: f64,
    pub gamma: f64,
    pub epsilon: Schedule,
    pub epsilon_per: Per,
    pub episodes: u64,
    pub max_steps_per_episode: u64,
    pub init_q: f64,
    pub seed: u64,
}

impl Default for SarsaConfig {
    fn default() -> Self {
        QLearningConfig::brabo().into()
    }
}

/// The same settings for SARSA (the two configs have the same fields; only their defaults differ).
impl From<QLearningConfig> for SarsaConfig {
    fn from(c: QLearningConfig) -> Self {
        let QLearningConfig {
            alpha,
            gamma,
            epsilon,
            epsilon_per,
            episodes,
            max_steps_per_episode,
            init_q,
            seed,
        } = c;
        SarsaConfig { alpha, gamma, epsilon, epsilon_per, episodes, max_steps_per_episode, init_q, seed }
    }
}

/// One episode's figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    pub ret: f64,
    pub steps: u64,
    pub terminated: bool,
}

/// A finished training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TabularRun {
    pub episodes: Vec<EpisodeStats>,
    pub total_steps: u64,
}

/// Shared counters and the ε-greedy rule.
#[derive(Debug, Clone)]
struct Explorer {
    rng: ChaCha8Rng,
    steps: u64,
    episodes: u64,
}

impl Explorer {
    #[inline]
    fn eps(&self, s: &Schedule, per: Per) -> f64 {
        s.value(match per {
            Per::Episode => self.episodes,
            Per::Step => self.steps,
        })
    }
    #[inline]
    fn act(&mut self, q: &QTable, s: usize, eps: f64) -> usize {
        if eps > 0.0 && self.rng.random::<f64>() < eps {
            self.rng.random_range(0..q.n_actions)
        } else {
            q.greedy(s)
        }
    }
}

macro_rules! common_agent_api {
    () => {
        /// The table learnt so far.
        pub fn q(&self) -> &QTable {
            &self.q
        }
        /// Total environment steps taken in training.
        pub fn total_steps(&self) -> u64 {
            self.ex.steps
        }
        /// Episodes finished in training.
        pub fn episodes_done(&self) -> u64 {
            self.ex.episodes
        }
        /// The current ε.
        pub fn epsilon(&self) -> f64 {
            self.ex.eps(&self.cfg.epsilon, self.cfg.epsilon_per)
        }
        /// ε-greedy action for state `s` with the current ε.
        pub fn act(&mut self, s: usize) -> usize {
            let e = self.epsilon();
            self.ex.act(&self.q, s, e)
        }
        /// Run `cfg.episodes` training episodes.
        pub fn train<E, D>(&mut self, env: &mut E, disc: &D) -> Result<TabularRun, EnvError>
        where
            E: Env<Action = usize>,
            D: Discretiser<E::Obs>,
        {
            let mut episodes = Vec::with_capacity(self.cfg.episodes as usize);
            let start = self.ex.steps;
            for _ in 0..self.cfg.episodes {
                episodes.push(self.train_episode(env, disc)?);
            }
            Ok(TabularRun { episodes, total_steps: self.ex.steps - start })
        }
    };
}

/// Tabular Q-learning.
#[derive(Debug, Clone)]
pub struct QLearning {
    pub cfg: QLearningConfig,
    q: QTable,
    ex: Explorer,
}

impl QLearning {
    pub fn new(n_states: usize, n_actions: usize, cfg: QLearningConfig) -> Self {
        let ex = Explorer { rng: ChaCha8Rng::seed_from_u64(cfg.seed), steps: 0, episodes: 0 };
        QLearning { q: QTable::new(n_states, n_actions, cfg.init_q), cfg, ex }
    }
    common_agent_api!();

    /// One Q-learning update; returns the TD error.
    #[inline]
    pub fn update(&mut self, s: usize, a: usize, r: f64, s2: usize, terminated: bool) -> f64 {
        let target = if terminated { r } else { r + self.cfg.gamma * self.q.max(s2) };
        let i = s * self.q.n_actions + a;
        let td = target - self.q.q[i];
        self.q.q[i] += self.cfg.alpha * td;
        td
    }

    /// One training episode.
    pub fn train_episode<E, D>(&mut self, env: &mut E, disc: &D) -> Result<EpisodeStats, EnvError>
    where
        E: Env<Action = usize>,
        D: Discretiser<E::Obs>,
    {
        let seed = (self.ex.episodes == 0).then_some(self.cfg.seed);
        let mut s = disc.index(&env.reset(seed));
        let eps_ep = self.epsilon();
        let mut st = EpisodeStats { ret: 0.0, steps: 0, terminated: false };
        while st.steps < self.cfg.max_steps_per_episode {
            let eps = if self.cfg.epsilon_per == Per::Episode { eps_ep } else { self.epsilon() };
            let a = self.ex.act(&self.q, s, eps);
            let step = env.step(a)?;
            let s2 = disc.index(&step.obs);
            self.update(s, a, step.reward, s2, step.terminated);
            self.ex.steps += 1;
            st.steps += 1;
            st.ret += step.reward;
            s = s2;
            if step.done() {
                st.terminated = step.terminated;
                break;
            }
        }
        self.ex.episodes += 1;
        Ok(st)
    }
}

/// Tabular SARSA.
#[derive(Debug, Clone)]
pub struct Sarsa {
    pub cfg: SarsaConfig,
    q: QTable,
    ex: Explorer,
}

impl Sarsa {
    pub fn new(n_states: usize, n_actions: usize, cfg: SarsaConfig) -> Self {
        let ex = Explorer { rng: ChaCha8Rng::seed_from_u64(cfg.seed), steps: 0, episodes: 0 };
        Sarsa { q: QTable::new(n_states, n_actions, cfg.init_q), cfg, ex }
    }
    common_agent_api!();

    /// One SARSA update with the next action `a2`; returns the TD error.
    #[inline]
    pub fn update(&mut self, s: usize, a: usize, r: f64, s2: usize, a2: usize, terminated: bool) -> f64 {
        let target = if terminated { r } else { r + self.cfg.gamma * self.q.get(s2, a2) };
        let i = s * self.q.n_actions + a;
        let td = target - self.q.q[i];
        self.q.q[i] += self.cfg.alpha * td;
        td
    }

    /// One training episode.
    pub fn train_episode<E, D>(&mut self, env: &mut E, disc: &D) -> Result<EpisodeStats, EnvError>
    where
        E: Env<Action = usize>,
        D: Discretiser<E::Obs>,
    {
        let seed = (self.ex.episodes == 0).then_some(self.cfg.seed);
        let mut s = disc.index(&env.reset(seed));
        let eps_ep = self.epsilon();
        let per_step = self.cfg.epsilon_per == Per::Step;
        let mut a = self.ex.act(&self.q, s, eps_ep);
        let mut st = EpisodeStats { ret: 0.0, steps: 0, terminated: false };
        while st.steps < self.cfg.max_steps_per_episode {
            let step = env.step(a)?;
            let s2 = disc.index(&step.obs);
            self.ex.steps += 1;
            let eps = if per_step { self.epsilon() } else { eps_ep };
            let a2 = self.ex.act(&self.q, s2, eps);
            self.update(s, a, step.reward, s2, a2, step.terminated);
            st.steps += 1;
            st.ret += step.reward;
            s = s2;
            a = a2;
            if step.done() {
                st.terminated = step.terminated;
                break;
            }
        }
        self.ex.episodes += 1;
        Ok(st)
    }
}

/// Follow the greedy policy of `q` from a reset for at most `max_steps`; returns the visited state
/// indices (the reset state first), the return, and whether the episode terminated.
pub fn greedy_rollout<E, D>(
    env: &mut E,
    disc: &D,
    q: &QTable,
    seed: Option<u64>,
    max_steps: usize,
) -> Result<(Vec<usize>, f64, bool), EnvError>
where
    E: Env<Action = usize>,
    D: Discretiser<E::Obs>,
{
    let mut s = disc.index(&env.reset(seed));
    let mut path = vec![s];
    let mut ret = 0.0;
    for _ in 0..max_steps {
        let step = env.step(q.greedy(s))?;
        s = disc.index(&step.obs);
        path.push(s);
        ret += step.reward;
        if step.done() {
            return Ok((path, ret, step.terminated));
        }
    }
    Ok((path, ret, false))
}
