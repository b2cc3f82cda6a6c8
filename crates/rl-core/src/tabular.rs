//! Tabular Q-learning and SARSA over a state [`Discretiser`]: one agent type, [`Tabular`], with
//! the update rule in its [`TabularConfig`].
//!
//! The agent is ε-greedy over a [`QTable`] of f64 (ties go to the lowest action index), with ε from
//! the loop's schedule (counted in episodes or in steps, [`TabularConfig::explore`]). Episodes end on
//! termination (no bootstrap) or by a truncation (the update bootstraps).
//!
//! Q-learning: `Q(s,a) += α (r + γ (1 − term) max_a' Q(s',a') − Q(s,a))`.
//! SARSA: `Q(s,a) += α (r + γ (1 − term) Q(s',a') − Q(s,a))` with `a'` the next action taken:
//! `observe` draws it and the next `act` returns it (see [`Tabular`]).

use crate::agent::{Agent, AgentError, Phase, TrainStats, Transition};
use crate::bounds::ConfigError;
use crate::checkpoint::{self, CheckpointError, Sections};
pub use crate::schedule::Per;
use crate::schedule::Schedule;
use crate::train::{Budget, Explore};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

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
    #[error("UniformBins: {0}")]
    TooLarge(#[from] nets::mem::TooLarge),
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
        let n = bins
            .iter()
            .try_fold(1usize, |a, &b| a.checked_mul(b))
            .ok_or_else(|| DiscretiserError::TooMany(format!("{bins:?}")))?;
        // A Q table over these states, f64, with at least two actions.
        nets::mem::check_fits(format!("bins {bins:?} ({n} states)"), n as u128 * 16)?;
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

/// Which target the update uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UpdateRule {
    /// Off-policy: `r + γ max_a' Q(s', a')`.
    QLearning,
    /// On-policy: `r + γ Q(s', a')` with `a'` the action taken next.
    Sarsa,
}

/// A tabular agent's settings (both rules). `Default` is the q-vs-dqn study's Q-learning (α 0.1,
/// γ 0.9, constant ε 0.1 per step, episodes of at most 1000 steps); [`TabularConfig::brabo`] is the
/// BRABO study's centre point. `epsilon`/`epsilon_per`, `episodes` and `max_steps_per_episode` are
/// the run's schedule: [`TabularConfig::explore`] and [`TabularConfig::budget`] hand them to
/// [`crate::train::train`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TabularConfig {
    pub rule: UpdateRule,
    /// Learning rate α.
    pub alpha: f64,
    /// Discount γ.
    pub gamma: f64,
    /// ε of the ε-greedy behaviour policy.
    pub epsilon: Schedule,
    /// Whether `epsilon` counts episodes or steps.
    pub epsilon_per: Per,
    /// Episodes of an episode-budget run.
    pub episodes: u64,
    /// Truncation length of an episode.
    pub max_steps_per_episode: u64,
    /// Initial Q value.
    pub init_q: f64,
    /// Seed of the exploration stream (callers also reset the env with it on the first episode).
    pub seed: u64,
}

/// The name the studies use for a Q-learning config.
pub type QLearningConfig = TabularConfig;

impl Default for TabularConfig {
    fn default() -> Self {
        TabularConfig {
            rule: UpdateRule::QLearning,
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

impl TabularConfig {
    /// Every bound of the config in one place; errors name the key and the expected range:
    /// `alpha` in (0, 1], `gamma` in [0, 1], every value of `epsilon` in [0, 1], `episodes` in
    /// [1, 10^9], `max_steps_per_episode` in [1, [`crate::bounds::MAX_TOTAL_STEPS`]], `init_q` finite.
    pub fn validate(&self) -> Result<(), ConfigError> {
        use crate::bounds::{count, finite, probability_schedule, unit};
        if !(self.alpha.is_finite() && self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(ConfigError::out_of_range("alpha", self.alpha, "a finite value in (0, 1]"));
        }
        unit("gamma", self.gamma, 0.0, 1.0)?;
        probability_schedule("epsilon", &self.epsilon)?;
        count("episodes", self.episodes, 1, 1_000_000_000)?;
        count("max_steps_per_episode", self.max_steps_per_episode, 1, crate::bounds::MAX_TOTAL_STEPS)?;
        finite("init_q", self.init_q)
    }
    /// The ε schedule with what it counts.
    pub fn explore(&self) -> Explore {
        Explore { schedule: self.epsilon, per: self.epsilon_per }
    }
    /// `episodes` episodes of at most `max_steps_per_episode` steps.
    pub fn budget(&self) -> Budget {
        Budget::Episodes { episodes: self.episodes, max_episode_steps: self.max_steps_per_episode }
    }
}

/// Tabular Q-learning or SARSA (by [`TabularConfig::rule`]) over the states of a [`Discretiser`].
///
/// SARSA's next action: `observe` draws `a'` ε-greedily for `s'` with [`Transition::explore`]
/// (before updating `Q(s, a)`, from the same stream, also on the episode's last step), bootstraps
/// from `Q(s', a')`, and keeps `(s', a')` pending; the next `act` on state `s'` returns `a'`, so the
/// action the target used is the action taken. `begin_episode` drops a pending action.
#[derive(Debug, Clone)]
pub struct Tabular<D> {
    pub cfg: TabularConfig,
    pub disc: D,
    q: QTable,
    rng: ChaCha8Rng,
    /// SARSA: the next state and the action drawn for it.
    pending: Option<(usize, usize)>,
}

impl<D> Tabular<D> {
    /// A table of `disc.n_states() × n_actions` values `cfg.init_q`; the stream is seeded `cfg.seed`.
    pub fn new<O>(disc: D, n_actions: usize, cfg: TabularConfig) -> Self
    where
        D: Discretiser<O>,
    {
        Tabular {
            q: QTable::new(disc.n_states(), n_actions, cfg.init_q),
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            cfg,
            disc,
            pending: None,
        }
    }
    /// [`Tabular::new`] after [`TabularConfig::validate`] and a check that the table
    /// (`n_states × n_actions` f64 values) fits in memory.
    pub fn try_new<O>(disc: D, n_actions: usize, cfg: TabularConfig) -> Result<Self, ConfigError>
    where
        D: Discretiser<O>,
    {
        cfg.validate()?;
        if n_actions == 0 {
            return Err(ConfigError::out_of_range("n_actions", 0, "an integer >= 1"));
        }
        let cells = (disc.n_states() as u128).saturating_mul(n_actions as u128);
        nets::mem::check_fits(
            format!("a Q table of {} states x {n_actions} actions", disc.n_states()),
            cells * 8,
        )?;
        Ok(Self::new(disc, n_actions, cfg))
    }
    /// The table learnt so far.
    pub fn q(&self) -> &QTable {
        &self.q
    }

    /// ε-greedy for state `s` (no draw at all when ε is 0).
    #[inline]
    fn explore(&mut self, s: usize, eps: f64) -> usize {
        if eps > 0.0 && self.rng.random::<f64>() < eps {
            self.rng.random_range(0..self.q.n_actions)
        } else {
            self.q.greedy(s)
        }
    }

    /// One update of `Q(s, a)` toward `target`; returns the TD error.
    #[inline]
    fn update(&mut self, s: usize, a: usize, target: f64) -> f64 {
        let i = s * self.q.n_actions + a;
        let td = target - self.q.q[i];
        self.q.q[i] += self.cfg.alpha * td;
        td
    }
}

impl<O, D: Discretiser<O>> Agent<O> for Tabular<D> {
    fn begin_episode(&mut self, phase: Phase) {
        if phase == Phase::Train {
            self.pending = None;
        }
    }
    fn act(&mut self, obs: &O, explore: f64) -> Result<usize, AgentError> {
        let s = self.disc.index(obs);
        match self.pending.take() {
            Some((ps, a)) if ps == s => Ok(a),
            _ => Ok(self.explore(s, explore)),
        }
    }
    fn greedy(&mut self, obs: &O) -> Result<usize, AgentError> {
        Ok(self.q.greedy(self.disc.index(obs)))
    }
    fn validate(&self) -> Result<(), AgentError> {
        Ok(self.cfg.validate()?)
    }
    fn observe(&mut self, t: &Transition<'_, O>) -> Result<Option<TrainStats>, AgentError> {
        let (s, s2) = (self.disc.index(t.obs), self.disc.index(t.next_obs));
        let next = match self.cfg.rule {
            UpdateRule::QLearning => self.q.max(s2),
            UpdateRule::Sarsa => {
                let a2 = self.explore(s2, t.explore);
                self.pending = Some((s2, a2));
                self.q.get(s2, a2)
            }
        };
        let target = if t.terminated { t.reward } else { t.reward + self.cfg.gamma * next };
        self.update(s, t.action, target);
        Ok(None)
    }
    fn save(&self, out: &mut Sections) -> Result<(), AgentError> {
        out.put("tabular.q", self.q.q.iter().flat_map(|v| v.to_bits().to_le_bytes()).collect());
        out.put("tabular.rng", checkpoint::rng_bytes(&self.rng));
        let p = self.pending.map_or([u64::MAX; 2], |(s, a)| [s as u64, a as u64]);
        out.put("tabular.pending", p.iter().flat_map(|v| v.to_le_bytes()).collect());
        Ok(())
    }
    fn load(&mut self, from: &Sections, path: &Path) -> Result<(), AgentError> {
        let bad = |msg: &str| CheckpointError::Malformed { path: path.to_path_buf(), msg: msg.into() };
        let q = from.get(path, "tabular.q")?;
        if q.len() != self.q.q.len() * 8 {
            return Err(CheckpointError::Mismatch {
                path: path.to_path_buf(),
                msg: format!("{} Q bytes stored, the table has {} values", q.len(), self.q.q.len()),
            }
            .into());
        }
        for (v, c) in self.q.q.iter_mut().zip(q.chunks_exact(8)) {
            *v = f64::from_bits(u64::from_le_bytes(c.try_into().map_err(|_| bad("tabular.q"))?));
        }
        self.rng = checkpoint::bytes_rng(from.get(path, "tabular.rng")?).ok_or_else(|| bad("tabular.rng"))?;
        let mut r = checkpoint::Reader::new(from.get(path, "tabular.pending")?);
        let (s, a) =
            (r.u64().ok_or_else(|| bad("tabular.pending"))?, r.u64().ok_or_else(|| bad("tabular.pending"))?);
        self.pending = (s != u64::MAX).then_some((s as usize, a as usize));
        Ok(())
    }
}
