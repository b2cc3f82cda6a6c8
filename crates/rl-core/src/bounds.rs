//! The bounds of configuration values, in one error type: every config struct of the crate has a
//! `validate(&self)` that checks its own fields against the ranges stated there, and is called
//! where the config enters (constructors, the training loop's entry), before any work starts.
//!
//! Caps that are not a value's natural range are documented constants here: [`MAX_TOTAL_STEPS`]
//! (a run's environment steps) and [`DEFAULT_EVAL_MAX_STEPS`] (an evaluation episode's steps).

pub use nets::mem::TooLarge;

/// The most environment steps one run may take (10^10: about a day at 10^5 steps/s). A budget
/// above it is refused rather than left to run "forever".
pub const MAX_TOTAL_STEPS: u64 = 10_000_000_000;

/// The default step cap of one greedy evaluation episode (an episode that never ends is cut,
/// `truncated`); DQN's is the config value `eval_max_steps`.
pub const DEFAULT_EVAL_MAX_STEPS: u64 = 1_000_000;

/// A configuration value outside its range, or a configuration too large for the machine.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// `key = value`, which should be `expected`.
    #[error("{key} = {value}: expected {expected}")]
    OutOfRange { key: String, value: String, expected: String },
    /// The memory the configuration needs exceeds the machine's.
    #[error(transparent)]
    TooLarge(#[from] TooLarge),
}

impl ConfigError {
    pub fn out_of_range(key: impl Into<String>, value: impl ToString, expected: impl Into<String>) -> Self {
        ConfigError::OutOfRange { key: key.into(), value: value.to_string(), expected: expected.into() }
    }
}

/// `v` finite and in `[lo, hi]`.
pub fn unit(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::out_of_range(key, v, format!("a finite value in [{lo}, {hi}]")))
    }
}

/// `v` finite.
pub fn finite(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() { Ok(()) } else { Err(ConfigError::out_of_range(key, v, "a finite value")) }
}

/// `v` in `[lo, hi]`.
pub fn count(key: &str, v: u64, lo: u64, hi: u64) -> Result<(), ConfigError> {
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::out_of_range(key, v, format!("an integer in [{lo}, {hi}]")))
    }
}

/// Every value a schedule can take lies in `[0, 1]` (ε or any probability).
pub fn probability_schedule(key: &str, s: &crate::schedule::Schedule) -> Result<(), ConfigError> {
    use crate::schedule::Schedule;
    match *s {
        Schedule::Constant { value } => unit(&format!("{key}.value"), value, 0.0, 1.0),
        Schedule::Linear { start, end, .. } | Schedule::InverseStep { start, end, .. } => {
            unit(&format!("{key}.start"), start, 0.0, 1.0)?;
            unit(&format!("{key}.end"), end, 0.0, 1.0)
        }
        Schedule::Exponential { start, end, decay } => {
            unit(&format!("{key}.start"), start, 0.0, 1.0)?;
            unit(&format!("{key}.end"), end, 0.0, 1.0)?;
            unit(&format!("{key}.decay"), decay, 0.0, 1.0)
        }
    }
}
