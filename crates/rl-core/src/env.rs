//! The environment contract, with Gymnasium's semantics.
//!
//! `reset(seed)` starts an episode (a `Some(seed)` reseeds the environment's random stream, `None`
//! continues it) or reports why it cannot; `step(action)` returns the next observation, the reward, and whether the episode
//! *terminated* (a true end: do not bootstrap) or was *truncated* (a time limit: bootstrap).

use crate::space::Space;

/// What one `step` returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Step<O> {
    pub obs: O,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}

impl<O> Step<O> {
    /// The episode is over, for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// Errors an environment reports instead of panicking.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EnvError {
    #[error("action {action} is outside the action space {space}")]
    BadAction { action: String, space: String },
    #[error("step() called before reset() or after the episode ended; call reset() first")]
    NeedsReset,
    #[error("{0}")]
    Other(String),
}

/// A reinforcement-learning environment (Gymnasium's `Env`).
pub trait Env {
    /// The observation: `Vec<f32>` for vector envs; images and sequences use their own types.
    type Obs: Clone;
    /// The action: `usize` for `Space::Discrete`.
    type Action: Clone + std::fmt::Debug;

    fn observation_space(&self) -> Space;
    fn action_space(&self) -> Space;
    /// Start an episode. `Some(seed)` reseeds every random stream of the environment. An
    /// environment that cannot produce its first observation (a failed render) says why.
    fn reset(&mut self, seed: Option<u64>) -> Result<Self::Obs, EnvError>;
    /// Advance one step. A bad action, or a step without a live episode, is an error.
    fn step(&mut self, action: Self::Action) -> Result<Step<Self::Obs>, EnvError>;

    /// The environment's whole state (episode and random streams) as bytes, for checkpoints that
    /// resume bit for bit; `None` (the default) when the environment does not support it.
    fn snapshot(&self) -> Option<Vec<u8>> {
        None
    }
    /// Restore a [`Env::snapshot`]. The default refuses.
    fn restore(&mut self, _bytes: &[u8]) -> Result<(), EnvError> {
        Err(EnvError::Other("this environment does not support restoring a snapshot".into()))
    }
}
