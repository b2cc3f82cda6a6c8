//! Deep Q-learning on `nets`: DQN with flags for Double targets, a Dueling head and a recurrent
//! (LSTM, DRQN-style) network trained on sequences from replay.
//!
//! One gradient step (SB3's `DQN.train`, per step of `gradient_steps`):
//! 1. sample `batch_size` transitions (or windows of `seq_len` steps when recurrent);
//! 2. `v' = max_a Q_target(s', a)`, or with `double`, `Q_target(s', argmax_a Q_online(s', a))`;
//! 3. `y = r + γ (1 − terminated) v'` (truncated transitions bootstrap);
//! 4. Huber (smooth L1, β 1) or MSE between `Q_online(s, a)` and `y`, mean over the batch;
//! 5. gradients clipped to global norm `max_grad_norm`, one optimiser step.
//!
//! The schedule around it (when to act randomly, train, and update the target) is the agent's
//! own config, applied in its [`Agent::observe`] (SB3's `learning_starts`, `train_freq`,
//! `gradient_steps`, `target_update_interval` semantics by default); [`crate::train::train`]
//! drives it like any other agent.

use crate::agent::{Agent, AgentError, Phase, TrainStats as StepStats, Transition};
use crate::bounds::ConfigError;
use crate::checkpoint::{self, CheckpointError, Sections};
use crate::replay::{Batch, FrameParts, History, ReplayBuffer, ReplayParts};
use crate::schedule::Schedule;
use nets::{
    AdamConfig, AnyOptimizer, LayerSpec, Mode, NetError, Optimizer, OptimizerConfig, Sequential, Tensor,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The TD loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    /// Smooth L1 with β = 1 (SB3's and CleanRL's default).
    Huber,
    Mse,
}

/// A recurrent Q-network: an LSTM over the last `seq_len` observations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recurrent {
    /// LSTM hidden units.
    pub hidden: usize,
    /// Steps per training sequence and per acting window.
    pub seq_len: usize,
}

/// What `target_update_interval` counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    /// Environment steps, checked before training on the same step (SB3).
    #[default]
    EnvSteps,
    /// Gradient steps, right after the gradient step (MATLAB's per-step target smoothing).
    GradientSteps,
}

/// DQN's settings. `Default` is RL-Zoo's CartPole-v1 DQN (INTERFACES.md): Adam 2.3e-3, batch 64,
/// buffer 100 000, learning_starts 1000, γ 0.99, target update every 10 steps, train_freq 256,
/// gradient_steps 128, ε 1 → 0.04 over the first 16 % of steps, net [256, 256], Huber loss, gradient
/// norm clipped at 10 (SB3's default), hard target updates (τ = 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnConfig {
    /// Hidden layer sizes of the MLP (ReLU between); after the LSTM when recurrent.
    pub hidden: Vec<usize>,
    /// Dueling head `Q = V + A − mean(A)` instead of a linear output.
    pub dueling: bool,
    /// Double-DQN targets.
    pub double: bool,
    /// An LSTM first layer trained on sequences (DRQN-style).
    pub recurrent: Option<Recurrent>,
    /// A full network spec that replaces `hidden`/`dueling`/`recurrent`'s construction (its input
    /// must take the observation, its output one value per action).
    pub layers: Option<Vec<LayerSpec>>,
    /// The shape of one observation as the network takes it, e.g. `[frames, height, width]` for a
    /// convolutional `layers` spec (the flat observation is viewed as `[batch, ..obs_shape]`; its
    /// product must equal the observation size). `None`: `[batch, obs_dim]`. With `recurrent` (and
    /// then a `layers` spec) the input is `[batch, seq_len, ..obs_shape]`, e.g. a convolutional
    /// trunk per frame (`fold_time` … `unfold_time`) before the LSTM.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub obs_shape: Option<Vec<usize>>,
    /// The observation is a stack of this many frames, oldest first, as
    /// [`crate::wrappers::FrameStack`] gives it: the replay stores each frame once
    /// ([`ReplayBuffer::stacked`]: this many times less memory, the same batches) and refuses an
    /// observation that is not such a stack. `None`: whole observations. Not with `recurrent`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay_frames: Option<usize>,
    pub optimizer: OptimizerConfig,
    pub gamma: f32,
    pub batch_size: usize,
    pub buffer_size: usize,
    /// Steps of uniformly random actions before learning; training starts once the step count
    /// exceeds it (SB3).
    pub learning_starts: u64,
    /// Steps of uniformly random actions when they differ from `learning_starts` (`Some(0)`:
    /// ε-greedy from the first step).
    pub random_steps: Option<u64>,
    /// Train every `train_freq` environment steps...
    pub train_freq: u64,
    /// ...with this many gradient steps.
    pub gradient_steps: u64,
    /// Update the target network every this many environment steps (SB3 counts env steps) or
    /// gradient steps, as `target_update_clock` says.
    pub target_update_interval: u64,
    pub target_update_clock: Clock,
    /// Polyak factor of the target update: 1 = hard copy.
    pub tau: f32,
    pub loss: Loss,
    /// Global gradient-norm clip (`None`: no clipping).
    pub max_grad_norm: Option<f32>,
    /// An explicit ε schedule over environment steps; when `None`, SB3's linear schedule from
    /// `exploration_initial_eps` to `exploration_final_eps` over `exploration_fraction` of the run.
    pub epsilon: Option<Schedule>,
    pub exploration_fraction: f64,
    pub exploration_initial_eps: f64,
    pub exploration_final_eps: f64,
    /// Step cap of one greedy evaluation episode ([`crate::train::evaluate`]); an episode still
    /// running after it is cut (`truncated`). Default [`crate::bounds::DEFAULT_EVAL_MAX_STEPS`].
    pub eval_max_steps: u64,
    /// Keep training after a gradient step produced a non-finite loss or parameter (default
    /// `false`: the run stops with [`DqnError::NonFinite`] naming the step).
    pub continue_on_non_finite: bool,
}

impl Default for DqnConfig {
    fn default() -> Self {
        DqnConfig {
            hidden: vec![256, 256],
            dueling: false,
            double: false,
            recurrent: None,
            layers: None,
            obs_shape: None,
            replay_frames: None,
            optimizer: OptimizerConfig::Adam(AdamConfig { lr: 2.3e-3, ..AdamConfig::default() }),
            gamma: 0.99,
            batch_size: 64,
            buffer_size: 100_000,
            learning_starts: 1000,
            random_steps: None,
            train_freq: 256,
            gradient_steps: 128,
            target_update_interval: 10,
            target_update_clock: Clock::EnvSteps,
            tau: 1.0,
            loss: Loss::Huber,
            max_grad_norm: Some(10.0),
            epsilon: None,
            exploration_fraction: 0.16,
            exploration_initial_eps: 1.0,
            exploration_final_eps: 0.04,
            eval_max_steps: crate::bounds::DEFAULT_EVAL_MAX_STEPS,
            continue_on_non_finite: false,
        }
    }
}

/// Largest batch size, hidden width, sequence length, or steps per burst (2^24); larger values
/// are refused (memory is checked separately, with the estimate, in [`Dqn::new`]).
pub const MAX_DIM: u64 = 1 << 24;

impl DqnConfig {
    /// Every bound of the config in one place; errors name the key and the expected range:
    /// the optimiser's ([`nets::OptimizerConfig::validate`]); `gamma` in [0, 1]; `batch_size`,
    /// `hidden[i]`, `recurrent.hidden`, `recurrent.seq_len`, `gradient_steps` in [1, 2^24]
    /// (`gradient_steps` may be 0: no training); `buffer_size` in [1, 2^40]; `train_freq` and
    /// `target_update_interval` >= 1; `replay_frames` >= 2 and not with `recurrent`; `tau` in
    /// (0, 1]; `max_grad_norm` finite and > 0; `exploration_*` and every value of `epsilon` in
    /// [0, 1]; `eval_max_steps` in [1, [`crate::bounds::MAX_TOTAL_STEPS`]].
    pub fn validate(&self) -> Result<(), ConfigError> {
        use crate::bounds::{count, probability_schedule, unit};
        self.optimizer.validate().map_err(|e| match e {
            NetError::OutOfRange { key, value, expected } => ConfigError::OutOfRange { key, value, expected },
            other => ConfigError::out_of_range("optimizer", other, "a valid optimiser"),
        })?;
        unit("gamma", self.gamma as f64, 0.0, 1.0)?;
        count("batch_size", self.batch_size as u64, 1, MAX_DIM)?;
        count("buffer_size", self.buffer_size as u64, 1, 1 << 40)?;
        count("train_freq", self.train_freq, 1, u64::MAX)?;
        count("gradient_steps", self.gradient_steps, 0, MAX_DIM)?;
        count("target_update_interval", self.target_update_interval, 1, u64::MAX)?;
        for (i, &h) in self.hidden.iter().enumerate() {
            count(&format!("hidden[{i}]"), h as u64, 1, MAX_DIM)?;
        }
        if let Some(r) = self.recurrent {
            count("recurrent.hidden", r.hidden as u64, 1, MAX_DIM)?;
            count("recurrent.seq_len", r.seq_len as u64, 1, MAX_DIM)?;
        }
        if let Some(k) = self.replay_frames {
            count("replay_frames", k as u64, 2, MAX_DIM)?;
            if self.recurrent.is_some() {
                return Err(ConfigError::out_of_range(
                    "replay_frames",
                    k,
                    "no value with `recurrent` (a replay of stacked frames keeps no sequences)",
                ));
            }
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(ConfigError::out_of_range("tau", self.tau, "a value in (0, 1]"));
        }
        if let Some(m) = self.max_grad_norm
            && !(m.is_finite() && m > 0.0)
        {
            return Err(ConfigError::out_of_range("max_grad_norm", m, "a finite value > 0"));
        }
        unit("exploration_fraction", self.exploration_fraction, 0.0, 1.0)?;
        unit("exploration_initial_eps", self.exploration_initial_eps, 0.0, 1.0)?;
        unit("exploration_final_eps", self.exploration_final_eps, 0.0, 1.0)?;
        if let Some(e) = &self.epsilon {
            probability_schedule("epsilon", e)?;
        }
        count("eval_max_steps", self.eval_max_steps, 1, crate::bounds::MAX_TOTAL_STEPS)
    }

    /// Bytes the agent needs at most for `obs_dim` inputs, beyond the networks' parameters (which
    /// [`nets::Sequential::new`] checks): the full replay buffer (observation and next observation,
    /// or with `replay_frames` their newest frames, action, reward, flags per transition), a
    /// burst's sampled indices, and the activations and gradients of a batch through the widest
    /// layer, online and target.
    pub fn memory_estimate(&self, obs_dim: usize) -> u128 {
        let (o, b) = (obs_dim as u128, self.batch_size as u128);
        let seq = self.recurrent.map_or(1, |r| r.seq_len) as u128;
        let stored = self.replay_frames.map_or(o, |k| o / k.max(1) as u128);
        let replay = self.buffer_size as u128 * (8 * stored + 9);
        let burst = self.gradient_steps as u128 * b * 12;
        let widest =
            self.hidden.iter().copied().chain(self.recurrent.map(|r| r.hidden)).max().unwrap_or(0) as u128;
        let acts = b * seq * (o + widest * (self.hidden.len() as u128 + 1)) * 4 * 4;
        replay + burst + acts
    }

    /// The ε schedule for a run of `total_steps`.
    pub fn epsilon_schedule(&self, total_steps: u64) -> Schedule {
        self.epsilon.unwrap_or(Schedule::Linear {
            start: self.exploration_initial_eps,
            end: self.exploration_final_eps,
            duration: (self.exploration_fraction * total_steps as f64) as u64,
        })
    }

    /// The Q-network for `obs_dim` inputs and `n_actions` outputs.
    pub fn network(&self, obs_dim: usize, n_actions: usize) -> Vec<LayerSpec> {
        if let Some(l) = &self.layers {
            return l.clone();
        }
        let mut layers = Vec::new();
        let mut width = obs_dim;
        if let Some(r) = self.recurrent {
            layers.push(LayerSpec::LstmLast { input_size: obs_dim, hidden_size: r.hidden });
            width = r.hidden;
        }
        for &h in &self.hidden {
            layers.push(LayerSpec::linear(width, h));
            layers.push(LayerSpec::Relu);
            width = h;
        }
        if self.dueling {
            layers.push(LayerSpec::Dueling { inputs: width, actions: n_actions });
        } else {
            layers.push(LayerSpec::linear(width, n_actions));
        }
        layers
    }
}

/// Errors of the DQN agent.
#[derive(Debug, thiserror::Error)]
pub enum DqnError {
    #[error("network: {0}")]
    Net(#[from] NetError),
    #[error("replay: {0}")]
    Replay(String),
    #[error("invalid DQN config: {0}")]
    Config(String),
    #[error("invalid DQN config: {0}")]
    Bounds(#[from] ConfigError),
    /// A gradient step produced a non-finite loss or parameter (see `continue_on_non_finite`).
    #[error(
        "non-finite {what} at gradient step {update} (environment step {env_step}); lower the learning rate or set continue_on_non_finite = true"
    )]
    NonFinite { what: &'static str, update: u64, env_step: u64 },
}

/// Figures of one gradient step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainStats {
    pub loss: f32,
    /// Mean of `Q_online(s, a)` over the batch (CleanRL's `losses/q_values`).
    pub q_mean: f32,
}

/// Mean figures of a burst of gradient steps ([`Dqn::train_burst`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BurstStats {
    pub steps: u64,
    /// Mean TD loss over the steps (each step's loss summed in f64).
    pub loss: f64,
    /// Mean of the steps' `q_mean`.
    pub q_mean: f64,
}

/// Derive independent seeds from one (SplitMix64).
pub fn derive_seed(seed: u64, stream: u64) -> u64 {
    crate::search::eval_seed(seed, 0x5EED, stream)
}

/// The DQN agent: online and target networks, optimiser, replay buffer, and its action stream.
#[derive(Debug, Clone)]
pub struct Dqn {
    pub cfg: DqnConfig,
    pub online: Sequential,
    pub target: Sequential,
    pub opt: AnyOptimizer,
    pub replay: ReplayBuffer,
    /// The ε-greedy action stream.
    pub rng: ChaCha8Rng,
    /// Gradient steps taken.
    pub n_updates: u64,
    /// Environment steps observed.
    pub steps: u64,
    /// Acting windows of the training and of the evaluation episodes.
    train_hist: History,
    eval_hist: History,
    /// The gradient-step count at the last hard target copy (a copy in between copies the same).
    synced_at: Option<u64>,
    input: Vec<f32>,
    obs_dim: usize,
    n_actions: usize,
    seed: u64,
    scratch: Scratch,
}

/// Rows per target-network forward when a burst's next-state values are computed up front.
const TARGET_CHUNK: usize = 256;

/// Reused buffers of the update and of acting. They hold no state between calls (a clone or a
/// checkpoint need not carry them); they only spare the allocations.
#[derive(Debug, Clone, Default)]
struct Scratch {
    /// The burst's sampled transition indices, `steps × batch_size`.
    idx: Vec<usize>,
    /// Those indices sorted and deduplicated, and each sampled index's position among them.
    uniq: Vec<usize>,
    slot: Vec<u32>,
    /// `Q_target(s', ·)` of each unique index, `uniq.len() × n_actions`.
    tq: Vec<f32>,
    batch: Batch,
    x: Tensor,
    next: Tensor,
    grad: Tensor,
    targets: Vec<f32>,
    act: Tensor,
}

impl Dqn {
    /// A fresh agent; every stream derives from `seed`.
    pub fn new(obs_dim: usize, n_actions: usize, cfg: DqnConfig, seed: u64) -> Result<Self, DqnError> {
        if obs_dim == 0 || n_actions == 0 {
            return Err(DqnError::Config(format!(
                "obs_dim {obs_dim} and n_actions {n_actions} must be >= 1"
            )));
        }
        cfg.validate()?;
        nets::mem::check_fits(
            format!("buffer_size {} with batch_size {} on {obs_dim} inputs", cfg.buffer_size, cfg.batch_size),
            cfg.memory_estimate(obs_dim),
        )
        .map_err(ConfigError::from)?;
        if let Some(s) = &cfg.obs_shape {
            let n = s.iter().try_fold(1usize, |a, &b| a.checked_mul(b));
            if s.is_empty() || n != Some(obs_dim) {
                return Err(DqnError::Config(format!(
                    "obs_shape {s:?} must be non-empty and hold exactly obs_dim = {obs_dim} values"
                )));
            }
            if cfg.recurrent.is_some() && cfg.layers.is_none() {
                return Err(DqnError::Config(format!(
                    "obs_shape {s:?} with `recurrent` needs a `layers` spec that takes [batch, seq_len, ..obs_shape] (the built-in recurrent network takes flat observations)"
                )));
            }
        }
        let spec = cfg.network(obs_dim, n_actions);
        let online = Sequential::new(&spec, derive_seed(seed, 1))?;
        let in_shape: Vec<usize> = std::iter::once(1).chain(Dqn::shape_of(&cfg, obs_dim)).collect();
        let out = online.output_shape(&in_shape)?;
        if out != vec![1, n_actions] {
            return Err(DqnError::Config(format!(
                "the network maps input {in_shape:?} to {out:?}, expected [1, {n_actions}]"
            )));
        }
        let mut target = online.clone();
        target.copy_from(&online)?;
        let seq_len = cfg.recurrent.map_or(1, |r| r.seq_len);
        let replay = match cfg.replay_frames {
            None => ReplayBuffer::new(cfg.buffer_size, obs_dim, derive_seed(seed, 2)),
            Some(k) => ReplayBuffer::stacked(cfg.buffer_size, obs_dim, k, derive_seed(seed, 2))
                .map_err(|e| DqnError::Config(format!("replay_frames {k}: {e}")))?,
        };
        Ok(Dqn {
            opt: AnyOptimizer::new(&cfg.optimizer),
            replay,
            rng: ChaCha8Rng::seed_from_u64(derive_seed(seed, 3)),
            cfg,
            online,
            target,
            n_updates: 0,
            steps: 0,
            train_hist: History::new(seq_len, obs_dim),
            eval_hist: History::new(seq_len, obs_dim),
            synced_at: None,
            input: Vec::new(),
            obs_dim,
            n_actions,
            seed,
            scratch: Scratch::default(),
        })
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// Sequence length of the network input (1 when not recurrent).
    pub fn seq_len(&self) -> usize {
        self.cfg.recurrent.map_or(1, |r| r.seq_len)
    }
    /// A fresh acting history for this agent.
    pub fn history(&self) -> History {
        History::new(self.seq_len(), self.obs_dim)
    }

    /// Q-values of one input: an observation, or a `[seq_len, obs_dim]` window when recurrent.
    pub fn q_values(&mut self, input: &[f32]) -> Result<Vec<f32>, DqnError> {
        Ok(self.q_values_ref(input)?.to_vec())
    }

    /// [`Dqn::q_values`] without allocating: the network's output buffer.
    fn q_values_ref(&mut self, input: &[f32]) -> Result<&[f32], DqnError> {
        let mut shape = std::mem::take(&mut self.scratch.act.shape);
        self.input_shape(1, &mut shape);
        let x = &mut self.scratch.act;
        x.shape = shape;
        x.data.clear();
        x.data.extend_from_slice(input);
        Ok(self.online.forward_ref(&self.scratch.act, Mode::Eval)?.data())
    }

    /// The greedy action for a network input (lowest index on ties).
    pub fn greedy_action(&mut self, input: &[f32]) -> Result<usize, DqnError> {
        Ok(argmax(self.q_values_ref(input)?))
    }

    /// ε-greedy: a uniformly random action with probability `eps` (SB3 draws the coin first).
    pub fn epsilon_greedy(&mut self, input: &[f32], eps: f64) -> Result<usize, DqnError> {
        if self.rng.random::<f64>() < eps {
            Ok(self.rng.random_range(0..self.n_actions))
        } else {
            self.greedy_action(input)
        }
    }

    /// A uniformly random action from the agent's stream (before `learning_starts`).
    pub fn random_action(&mut self) -> usize {
        self.rng.random_range(0..self.n_actions)
    }

    /// Store a transition in replay.
    pub fn remember(
        &mut self,
        obs: &[f32],
        action: usize,
        reward: f64,
        next_obs: &[f32],
        terminated: bool,
        episode_end: bool,
    ) -> Result<(), DqnError> {
        self.replay
            .push(obs, action, reward as f32, next_obs, terminated, episode_end)
            .map_err(DqnError::Replay)
    }

    /// Update the target network: a hard copy when `tau == 1`, else Polyak averaging.
    pub fn update_target(&mut self) -> Result<(), DqnError> {
        if self.cfg.tau >= 1.0 {
            self.target.copy_from(&self.online)?;
        } else {
            self.target.soft_update(&self.online, self.cfg.tau)?;
        }
        Ok(())
    }

    /// One gradient step on a replay batch.
    pub fn train_step(&mut self) -> Result<TrainStats, DqnError> {
        let mut last = TrainStats { loss: f32::NAN, q_mean: f32::NAN };
        self.burst(1, |ts| last = ts)?;
        Ok(last)
    }

    /// `steps` gradient steps in a row (SB3's `DQN.train(gradient_steps)`), the same as as many calls
    /// of [`Dqn::train_step`]: the target network does not change within a burst, so the batches are
    /// drawn up front (the same stream, the same indices) and `Q_target(s', ·)` is computed once per
    /// distinct sampled transition in large batches. Returns the mean loss and Q over the steps.
    pub fn train_burst(&mut self, steps: u64) -> Result<BurstStats, DqnError> {
        let (mut l, mut q) = (0.0f64, 0.0f64);
        self.burst(steps as usize, |ts| {
            l += ts.loss as f64;
            q += ts.q_mean as f64;
        })?;
        let n = (steps as f64).max(1.0);
        Ok(BurstStats { steps, loss: l / n, q_mean: q / n })
    }

    fn burst(&mut self, steps: usize, on_step: impl FnMut(TrainStats)) -> Result<(), DqnError> {
        if steps == 0 {
            return Ok(());
        }
        if self.replay.is_empty() {
            return Err(DqnError::Replay("train_step on an empty replay buffer".into()));
        }
        let mut s = std::mem::take(&mut self.scratch);
        let r = self.burst_with(&mut s, steps, on_step);
        self.scratch = s;
        r
    }

    fn input_shape(&self, rows: usize, shape: &mut Vec<usize>) {
        shape.clear();
        shape.push(rows);
        shape.extend(Dqn::shape_of(&self.cfg, self.obs_dim));
    }

    /// The shape of one network input without its batch dimension: `[seq_len]` when recurrent,
    /// then `obs_shape` (or `[obs_dim]`).
    fn shape_of(cfg: &DqnConfig, obs_dim: usize) -> Vec<usize> {
        let mut v = Vec::new();
        if let Some(r) = cfg.recurrent {
            v.push(r.seq_len);
        }
        match &cfg.obs_shape {
            Some(s) => v.extend_from_slice(s),
            None => v.push(obs_dim),
        }
        v
    }

    fn burst_with(
        &mut self,
        s: &mut Scratch,
        steps: usize,
        mut on_step: impl FnMut(TrainStats),
    ) -> Result<(), DqnError> {
        let bs = self.cfg.batch_size;
        let a = self.n_actions;
        let seq = self.seq_len();
        let gamma = self.cfg.gamma;
        s.idx.clear();
        self.replay.sample_indices(steps * bs, &mut s.idx);
        s.uniq.clear();
        s.uniq.extend_from_slice(&s.idx);
        s.uniq.sort_unstable();
        s.uniq.dedup();
        s.slot.clear();
        s.slot.extend(s.idx.iter().map(|i| s.uniq.binary_search(i).unwrap_or_else(|p| p) as u32));
        // Q_target(s', ·) of every distinct sampled transition (the target is fixed for the burst).
        s.tq.clear();
        for chunk in s.uniq.chunks(TARGET_CHUNK) {
            self.input_shape(chunk.len(), &mut s.next.shape);
            s.next.data.clear();
            self.replay.gather_next(chunk, seq, &mut s.next.data);
            s.tq.extend_from_slice(self.target.forward_ref(&s.next, Mode::Eval)?.data());
        }
        for k in 0..steps {
            let rows = &s.idx[k * bs..(k + 1) * bs];
            let slots = &s.slot[k * bs..(k + 1) * bs];
            self.replay.gather(rows, seq, &mut s.batch);
            s.targets.clear();
            if self.cfg.double {
                self.input_shape(bs, &mut s.next.shape);
                s.next.data.clear();
                self.replay.gather_next(rows, seq, &mut s.next.data);
                let qo = self.online.forward_ref(&s.next, Mode::Eval)?.data();
                for (i, &j) in slots.iter().enumerate() {
                    let v = s.tq[j as usize * a + argmax(&qo[i * a..(i + 1) * a])];
                    s.targets.push(s.batch.rewards[i] + (1.0 - s.batch.terminated[i]) * gamma * v);
                }
            } else {
                for (i, &j) in slots.iter().enumerate() {
                    let j = j as usize;
                    let v = s.tq[j * a..(j + 1) * a].iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    s.targets.push(s.batch.rewards[i] + (1.0 - s.batch.terminated[i]) * gamma * v);
                }
            }
            self.input_shape(bs, &mut s.x.shape);
            std::mem::swap(&mut s.x.data, &mut s.batch.obs);
            self.online.reseed_dropout(derive_seed(self.seed, 1000 + self.n_updates));
            let q = self.online.forward_ref(&s.x, Mode::Train)?;
            let q_mean = s.batch.actions.iter().enumerate().map(|(i, &ac)| q.data()[i * a + ac]).sum::<f32>()
                / bs as f32;
            let loss = match self.cfg.loss {
                Loss::Huber => nets::q_huber_into(q, &s.batch.actions, &s.targets, &mut s.grad)?,
                Loss::Mse => nets::q_mse_into(q, &s.batch.actions, &s.targets, &mut s.grad)?,
            };
            self.online.backward_params_replace(&s.grad)?;
            if let Some(m) = self.cfg.max_grad_norm {
                clip_grad_norm(self.online.grads_mut(), m);
            }
            self.opt.step(&mut self.online)?;
            self.n_updates += 1;
            if !self.cfg.continue_on_non_finite {
                let what = if !loss.is_finite() {
                    Some("loss")
                } else if !all_finite(self.online.params()) {
                    Some("parameter")
                } else {
                    None
                };
                if let Some(what) = what {
                    return Err(DqnError::NonFinite { what, update: self.n_updates, env_step: self.steps });
                }
            }
            on_step(TrainStats { loss, q_mean });
        }
        Ok(())
    }
}

impl Dqn {
    /// Steps of uniformly random actions before ε-greedy acting.
    pub fn random_steps(&self) -> u64 {
        self.cfg.random_steps.unwrap_or(self.cfg.learning_starts)
    }

    /// The target update counted in environment steps: a hard copy is skipped when the online
    /// network has not changed since the last copy (it would copy the same weights).
    fn env_step_target_update(&mut self) -> Result<(), DqnError> {
        let hard = self.cfg.tau >= 1.0;
        if !(hard && self.synced_at == Some(self.n_updates)) {
            self.update_target()?;
            self.synced_at = hard.then_some(self.n_updates);
        }
        Ok(())
    }
}

/// SB3's `DQN.learn` schedule, per observed environment step `n`: store the transition; when
/// `target_update_clock` is `EnvSteps`, update the target every `target_update_interval` steps;
/// every `train_freq` steps once `n > learning_starts`, run `gradient_steps` gradient steps (as
/// one [`Dqn::train_burst`], or one by one with a target update every `target_update_interval`
/// gradient steps when the clock is `GradientSteps`). Acting is uniformly random for the first
/// [`Dqn::random_steps`] steps, then ε-greedy on the window of the episode's last observations.
impl Agent<Vec<f32>> for Dqn {
    fn begin_episode(&mut self, phase: Phase) {
        match phase {
            Phase::Train => self.train_hist.clear(),
            Phase::Eval => self.eval_hist.clear(),
        }
    }
    fn act(&mut self, obs: &Vec<f32>, explore: f64) -> Result<usize, AgentError> {
        self.train_hist.push(obs);
        if self.steps < self.random_steps() {
            return Ok(self.random_action());
        }
        let mut input = std::mem::take(&mut self.input);
        self.train_hist.window_into(&mut input);
        let a = self.epsilon_greedy(&input, explore);
        self.input = input;
        Ok(a?)
    }
    fn greedy(&mut self, obs: &Vec<f32>) -> Result<usize, AgentError> {
        self.eval_hist.push(obs);
        let mut input = std::mem::take(&mut self.input);
        self.eval_hist.window_into(&mut input);
        let a = self.greedy_action(&input);
        self.input = input;
        Ok(a?)
    }
    fn observe(&mut self, t: &Transition<'_, Vec<f32>>) -> Result<Option<StepStats>, AgentError> {
        self.remember(t.obs, t.action, t.reward, t.next_obs, t.terminated, t.done())?;
        self.steps += 1;
        let n = self.steps;
        let c = &self.cfg;
        let (interval, per_env_step) = (c.target_update_interval, c.target_update_clock == Clock::EnvSteps);
        let train_now = n.is_multiple_of(c.train_freq) && n > c.learning_starts && c.gradient_steps > 0;
        let k = c.gradient_steps;
        if per_env_step && n.is_multiple_of(interval) {
            self.env_step_target_update()?;
        }
        if !train_now {
            return Ok(None);
        }
        if per_env_step {
            let b = self.train_burst(k)?;
            return Ok(Some(StepStats { gradient_steps: k, loss: b.loss, q_mean: b.q_mean }));
        }
        let (mut l, mut q) = (0.0f64, 0.0f64);
        for _ in 0..k {
            let s = self.train_step()?;
            (l, q) = (l + s.loss as f64, q + s.q_mean as f64);
            if self.n_updates.is_multiple_of(interval) {
                self.update_target()?;
            }
        }
        Ok(Some(StepStats { gradient_steps: k, loss: l / k as f64, q_mean: q / k as f64 }))
    }
    fn updates(&self) -> u64 {
        self.n_updates
    }
    fn eval_max_steps(&self) -> u64 {
        self.cfg.eval_max_steps
    }
    fn save(&self, s: &mut Sections) -> Result<(), AgentError> {
        let meta = serde_json::json!({"n_updates": self.n_updates, "steps": self.steps});
        s.put("dqn.meta", meta.to_string().into_bytes());
        s.put("online", checkpoint::f32_bytes(self.online.params()));
        s.put("target", checkpoint::f32_bytes(self.target.params()));
        let opt = serde_json::to_vec(&self.opt).map_err(|e| AgentError::Other(format!("optimizer: {e}")))?;
        s.put("optimizer", opt);
        s.put("rng.agent", checkpoint::rng_bytes(&self.rng));
        // the observations straight from the buffer: one copy of a replay that can be gigabytes
        let rp = self.replay.to_parts_without_observations();
        let mut rmeta =
            serde_json::json!({"capacity": rp.capacity, "obs_dim": rp.obs_dim, "pos": rp.pos, "len": rp.len});
        if let Some(st) = &rp.stack {
            rmeta["frames"] = st.frames.into();
            rmeta["pushed"] = st.pushed.into();
            s.put("replay.frame_flags", st.flags.clone());
        }
        s.put("replay.meta", rmeta.to_string().into_bytes());
        let (obs, next_obs) = self.replay.observations();
        s.put("replay.obs", checkpoint::f32_bytes(obs));
        s.put("replay.next_obs", checkpoint::f32_bytes(next_obs));
        s.put("replay.actions", checkpoint::u32_bytes(&rp.actions));
        s.put("replay.rewards", checkpoint::f32_bytes(&rp.rewards));
        s.put("replay.flags", rp.flags);
        s.put("rng.replay", checkpoint::rng_bytes(&rp.rng));
        s.put("history", checkpoint::f32_bytes(&self.train_hist.frames().concat()));
        Ok(())
    }
    fn load(&mut self, s: &Sections, path: &Path) -> Result<(), AgentError> {
        let bad = |msg: String| CheckpointError::Malformed { path: path.to_path_buf(), msg };
        let meta: serde_json::Value =
            serde_json::from_slice(s.get(path, "dqn.meta")?).map_err(|e| bad(format!("dqn.meta: {e}")))?;
        let num = |k: &str| meta[k].as_u64().ok_or_else(|| bad(format!("dqn.meta.{k} is missing")));
        let f32s = |name: &str| -> Result<Vec<f32>, CheckpointError> {
            checkpoint::bytes_f32(s.get(path, name)?).ok_or_else(|| bad(format!("{name}: length")))
        };
        // Validate the acting history first: empty (between episodes) or exactly one window.
        let frames = f32s("history")?;
        let window = self.seq_len() * self.obs_dim;
        if !(frames.is_empty() || frames.len() == window) {
            return Err(CheckpointError::Mismatch {
                path: path.to_path_buf(),
                msg: format!("history holds {} values, the agent's window has {window}", frames.len()),
            }
            .into());
        }
        let online = f32s("online")?;
        let target = f32s("target")?;
        if online.len() != self.online.param_count() || target.len() != self.target.param_count() {
            return Err(CheckpointError::Mismatch {
                path: path.to_path_buf(),
                msg: format!(
                    "{} weights stored, the network has {}",
                    online.len(),
                    self.online.param_count()
                ),
            }
            .into());
        }
        self.online.params_mut().copy_from_slice(&online);
        self.target.params_mut().copy_from_slice(&target);
        self.opt =
            serde_json::from_slice(s.get(path, "optimizer")?).map_err(|e| bad(format!("optimizer: {e}")))?;
        self.rng = checkpoint::bytes_rng(s.get(path, "rng.agent")?).ok_or_else(|| bad("rng.agent".into()))?;
        let rmeta: serde_json::Value = serde_json::from_slice(s.get(path, "replay.meta")?)
            .map_err(|e| bad(format!("replay.meta: {e}")))?;
        let rn =
            |k: &str| rmeta[k].as_u64().map(|v| v as usize).ok_or_else(|| bad(format!("replay.meta.{k}")));
        let stored_frames = if rmeta.get("frames").is_some() { rn("frames")? } else { 1 };
        // a checkpoint of whole observations restacks into an agent that stores frames
        if stored_frames != self.replay.frames() && stored_frames > 1 {
            return Err(CheckpointError::Mismatch {
                path: path.to_path_buf(),
                msg: format!(
                    "the checkpoint's replay stores observations as {stored_frames} frame(s) each, this agent's as {} (replay_frames)",
                    self.replay.frames()
                ),
            }
            .into());
        }
        let stack = if stored_frames > 1 {
            Some(FrameParts {
                frames: stored_frames,
                pushed: rn("pushed")? as u64,
                flags: s.get(path, "replay.frame_flags")?.to_vec(),
            })
        } else {
            None
        };
        let parts = ReplayParts {
            capacity: rn("capacity")?,
            obs_dim: rn("obs_dim")?,
            pos: rn("pos")?,
            len: rn("len")?,
            obs: f32s("replay.obs")?,
            next_obs: f32s("replay.next_obs")?,
            actions: checkpoint::bytes_u32(s.get(path, "replay.actions")?)
                .ok_or_else(|| bad("replay.actions".into()))?,
            rewards: f32s("replay.rewards")?,
            flags: s.get(path, "replay.flags")?.to_vec(),
            rng: checkpoint::bytes_rng(s.get(path, "rng.replay")?).ok_or_else(|| bad("rng.replay".into()))?,
            stack,
        };
        let replay = ReplayBuffer::from_parts(parts).map_err(bad)?;
        let k = self.replay.frames();
        self.replay = if k > 1 {
            replay.restack(k).map_err(|e| CheckpointError::Mismatch {
                path: path.to_path_buf(),
                msg: format!("its replay of whole observations cannot be kept as {k}-frame stacks: {e}"),
            })?
        } else {
            replay
        };
        self.n_updates = num("n_updates")?;
        self.steps = num("steps")?;
        self.synced_at = None;
        self.train_hist.set_frames(frames.chunks(self.obs_dim).map(<[f32]>::to_vec).collect());
        Ok(())
    }
}

/// Global-norm gradient clipping with `torch.nn.utils.clip_grad_norm_`'s rule: when
/// `max_norm / (norm + 1e-6)` is below 1 every gradient is scaled by it. This is
/// [`nets::clip_grad_norm_slice`] (squares summed in f64 in 32 vectorised lanes, a fixed order).
/// Returns the norm before clipping.
pub fn clip_grad_norm(grads: &mut [f32], max_norm: f32) -> f32 {
    nets::clip_grad_norm_slice(grads, max_norm)
}

/// Whether every value is finite (what `v.iter().all(|x| x.is_finite())` says), by blocks of 256
/// values scanned without a branch per value (the loop vectorises; the per-value form does not,
/// and it ran over every parameter after each gradient step).
pub fn all_finite(v: &[f32]) -> bool {
    const EXP: u32 = 0x7f80_0000;
    v.chunks(256).all(|c| c.iter().fold(0u32, |m, x| m | u32::from(x.to_bits() & EXP == EXP)) == 0)
}

/// Index of the largest value (lowest index on ties; NaN never wins).
pub fn argmax(v: &[f32]) -> usize {
    let mut best = 0;
    for i in 1..v.len() {
        if v[i] > v[best] {
            best = i;
        }
    }
    best
}
