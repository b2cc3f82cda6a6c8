//! The Gymnasium-style `Env` contract, value-based agents, and the one training loop.
//!
//! - [`env`], [`space`]: the contract; [`wrappers`]: `TimeLimit`, `FrameStack`, `DiscreteObs`;
//!   [`check`]: `check_env`, which every environment of the workspace runs; [`vector`]: N envs with
//!   next-step autoreset.
//! - [`envs`]: CartPole-v1 (Gymnasium-exact) and a configurable grid world (BRABO).
//! - [`bounds`]: the one error type of config bounds and the documented step caps.
//! - [`agent`]: the [`agent::Agent`] trait the loop drives (act, greedy, observe, save/load).
//! - [`schedule`], [`tabular`]: ε schedules, discretisers, Q-learning and SARSA (one type).
//! - [`search`]: GA and PSO over bounded integer/real boxes.
//! - [`replay`], [`dqn`]: replay buffer (transitions and sequences) and DQN / Double / Dueling / DRQN.
//! - [`train`]: the one training loop ([`train::train`]) and the one greedy evaluation
//!   ([`train::evaluate`]); [`callbacks`]: metrics files, periodic evaluation, loss bins,
//!   checkpoints ([`checkpoint`]), a progress bar.

pub mod agent;
pub mod bounds;
pub mod callbacks;
pub mod check;
pub mod checkpoint;
pub mod dqn;
pub mod env;
pub mod envs;
pub mod replay;
pub mod schedule;
pub mod search;
pub mod space;
pub mod tabular;
pub mod train;
pub mod vector;
pub mod wrappers;

pub use agent::Agent;
pub use check::{CheckConfig, CheckError, CheckReport, InSpace, SampleAction, check_env};
pub use env::{Env, EnvError, Step};
pub use schedule::{Per, Schedule};
pub use space::Space;
pub use vector::{Exec, VecEnv, VecStep};
pub use wrappers::{DiscreteEncoding, DiscreteObs, FrameStack, TimeLimit};
