//! The Gymnasium-style `Env` contract, value-based agents and their training loops (issue #4).

pub mod env;
pub mod space;

pub use env::{Env, EnvError, Step};
pub use space::Space;
