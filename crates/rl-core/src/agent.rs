//! The agent contract that [`crate::train::train`] and [`crate::train::evaluate`] drive.
//!
//! An agent acts (ε-greedy with the exploration value the loop's schedule gives, or greedily),
//! observes each transition (stores it and, when its own config says so, trains), hears when an
//! episode starts, and saves/loads its state as checkpoint [`Sections`]. Implemented by
//! [`crate::tabular::Tabular`] (Q-learning and SARSA) and [`crate::dqn::Dqn`] (DQN, Double,
//! Dueling, recurrent); [`Preprocessed`] maps the environment's observation into the one an agent
//! takes (a normalisation, a state index scaled to `[0, 1]`).
//!
//! The order of calls in one episode is `begin_episode`, then per step `act(obs)` → environment
//! step → `observe(transition)`. Agents with an acting state (the recurrent DQN's window of recent
//! observations) keep it per [`Phase`], so a greedy evaluation in the middle of a training episode
//! does not disturb it. SARSA's on-policy target needs the action taken next: it draws that action
//! in `observe` (with [`Transition::explore`], the value the next `act` of the episode would get)
//! and the next `act` returns it — see [`crate::tabular`].

use crate::checkpoint::{CheckpointError, Sections};
use crate::dqn::DqnError;
use std::path::Path;

/// One environment step as the agent (and the callbacks) see it.
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a, O> {
    pub obs: &'a O,
    pub action: usize,
    pub reward: f64,
    pub next_obs: &'a O,
    /// A true end: the target does not bootstrap.
    pub terminated: bool,
    /// The episode was cut — by the environment's time limit, the loop's per-episode step cap or
    /// the end of the step budget; the target bootstraps.
    pub truncated: bool,
    /// The exploration value after this step: what the next action of this episode would get.
    pub explore: f64,
}

impl<O> Transition<'_, O> {
    /// The episode is over, for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// Whose episode starts: a training episode (ε-greedy, observed) or an evaluation episode (greedy).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Train,
    Eval,
}

/// What one training round of an agent (a burst of gradient steps) reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainStats {
    pub gradient_steps: u64,
    /// Mean TD loss over the gradient steps.
    pub loss: f64,
    /// Mean of `Q_online(s, a)` over the gradient steps' batches.
    pub q_mean: f64,
}

/// Errors of an agent.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error(transparent)]
    Dqn(#[from] DqnError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("agent: {0}")]
    Other(String),
    #[error("invalid agent config: {0}")]
    Config(#[from] crate::bounds::ConfigError),
}

/// A value-based agent over observations `O` with `Discrete` actions.
pub trait Agent<O> {
    /// An episode of `phase` starts (the next `act` or `greedy` sees its first observation).
    fn begin_episode(&mut self, phase: Phase);
    /// The behaviour action for `obs` with exploration value `explore` (ε of ε-greedy).
    fn act(&mut self, obs: &O, explore: f64) -> Result<usize, AgentError>;
    /// The greedy action for `obs` (evaluation; lowest index on ties).
    fn greedy(&mut self, obs: &O) -> Result<usize, AgentError>;
    /// Store the transition of the last `act` and train if the agent's schedule says so.
    fn observe(&mut self, t: &Transition<'_, O>) -> Result<Option<TrainStats>, AgentError>;
    /// Gradient steps taken so far (0 for tabular agents).
    fn updates(&self) -> u64 {
        0
    }
    /// The agent's config bounds, checked by the training loop before its first step (DQN checks
    /// its own in [`crate::dqn::Dqn::new`]; a tabular agent's are [`crate::tabular::TabularConfig::validate`]).
    fn validate(&self) -> Result<(), AgentError> {
        Ok(())
    }
    /// Step cap of one greedy evaluation episode.
    fn eval_max_steps(&self) -> u64 {
        crate::bounds::DEFAULT_EVAL_MAX_STEPS
    }
    /// Write the agent's whole state (weights, optimiser, replay, random streams, counters).
    fn save(&self, out: &mut Sections) -> Result<(), AgentError>;
    /// Restore a [`Agent::save`]; `path` names the checkpoint in errors.
    fn load(&mut self, from: &Sections, path: &Path) -> Result<(), AgentError>;
}

impl<O, A: Agent<O> + ?Sized> Agent<O> for Box<A> {
    fn begin_episode(&mut self, phase: Phase) {
        (**self).begin_episode(phase)
    }
    fn act(&mut self, obs: &O, explore: f64) -> Result<usize, AgentError> {
        (**self).act(obs, explore)
    }
    fn greedy(&mut self, obs: &O) -> Result<usize, AgentError> {
        (**self).greedy(obs)
    }
    fn observe(&mut self, t: &Transition<'_, O>) -> Result<Option<TrainStats>, AgentError> {
        (**self).observe(t)
    }
    fn updates(&self) -> u64 {
        (**self).updates()
    }
    fn validate(&self) -> Result<(), AgentError> {
        (**self).validate()
    }
    fn eval_max_steps(&self) -> u64 {
        (**self).eval_max_steps()
    }
    fn save(&self, out: &mut Sections) -> Result<(), AgentError> {
        (**self).save(out)
    }
    fn load(&mut self, from: &Sections, path: &Path) -> Result<(), AgentError> {
        (**self).load(from, path)
    }
}

/// An agent over `Vec<f32>` fed observations `O` mapped by `f` (e.g. the MiRo study's distance
/// normalisation, or BRABO's cell index scaled to `[0, 1]`).
pub struct Preprocessed<A, F> {
    pub inner: A,
    f: F,
}

impl<A, F> Preprocessed<A, F> {
    pub fn new(inner: A, f: F) -> Self {
        Preprocessed { inner, f }
    }
}

impl<O, A, F> Agent<O> for Preprocessed<A, F>
where
    A: Agent<Vec<f32>>,
    F: Fn(&O) -> Vec<f32>,
{
    fn begin_episode(&mut self, phase: Phase) {
        self.inner.begin_episode(phase)
    }
    fn act(&mut self, obs: &O, explore: f64) -> Result<usize, AgentError> {
        self.inner.act(&(self.f)(obs), explore)
    }
    fn greedy(&mut self, obs: &O) -> Result<usize, AgentError> {
        self.inner.greedy(&(self.f)(obs))
    }
    fn observe(&mut self, t: &Transition<'_, O>) -> Result<Option<TrainStats>, AgentError> {
        let (obs, next_obs) = ((self.f)(t.obs), (self.f)(t.next_obs));
        self.inner.observe(&Transition {
            obs: &obs,
            action: t.action,
            reward: t.reward,
            next_obs: &next_obs,
            terminated: t.terminated,
            truncated: t.truncated,
            explore: t.explore,
        })
    }
    fn updates(&self) -> u64 {
        self.inner.updates()
    }
    fn validate(&self) -> Result<(), AgentError> {
        self.inner.validate()
    }
    fn eval_max_steps(&self) -> u64 {
        self.inner.eval_max_steps()
    }
    fn save(&self, out: &mut Sections) -> Result<(), AgentError> {
        self.inner.save(out)
    }
    fn load(&mut self, from: &Sections, path: &Path) -> Result<(), AgentError> {
        self.inner.load(from, path)
    }
}
