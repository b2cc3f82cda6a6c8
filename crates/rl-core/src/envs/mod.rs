//! Reference environments: Gymnasium's CartPole-v1 and a configurable grid world.

pub mod cartpole;
pub mod gridworld;

pub use cartpole::CartPole;
pub use gridworld::{GridConfig, GridError, GridRewards, GridWorld, Shaping};
