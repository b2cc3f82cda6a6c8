//! Schedules for ε (or any parameter) over steps or episodes: constant, linear, exponential, and
//! "decrease by 1/N".

use serde::{Deserialize, Serialize};

/// What a schedule counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Per {
    Episode,
    Step,
}

/// A value as a function of a counter `t` (steps or episodes, as the user decides).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum Schedule {
    /// Always `value`.
    Constant { value: f64 },
    /// From `start` to `end` linearly over `duration` counts, then `end` (SB3's linear schedule with
    /// `duration = exploration_fraction · total_timesteps`).
    Linear { start: f64, end: f64, duration: u64 },
    /// `max(end, start · decay^t)` (or `min` when `end > start`).
    Exponential { start: f64, end: f64, decay: f64 },
    /// Decrease by `1/n` per count: `max(end, start − t/n)` (the Robobo study's ε rule).
    InverseStep { start: f64, end: f64, n: u64 },
}

impl Schedule {
    pub fn constant(value: f64) -> Self {
        Schedule::Constant { value }
    }
    pub fn linear(start: f64, end: f64, duration: u64) -> Self {
        Schedule::Linear { start, end, duration }
    }
    /// The value at count `t`.
    pub fn value(&self, t: u64) -> f64 {
        match *self {
            Schedule::Constant { value } => value,
            Schedule::Linear { start, end, duration } => {
                if duration == 0 {
                    return end;
                }
                if t >= duration {
                    return end;
                }
                start + (t as f64 / duration as f64) * (end - start)
            }
            Schedule::Exponential { start, end, decay } => {
                let v = start * decay.powf(t as f64);
                if end <= start { v.max(end) } else { v.min(end) }
            }
            Schedule::InverseStep { start, end, n } => {
                if n == 0 {
                    return end;
                }
                (start - t as f64 / n as f64).max(end)
            }
        }
    }
}
