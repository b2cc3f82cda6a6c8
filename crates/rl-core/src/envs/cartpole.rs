//! CartPole-v1 with Gymnasium 1.x's exact dynamics: f64 state, f32 observation, explicit Euler.
//!
//! Constants, the order of floating-point operations and the termination thresholds follow
//! `gymnasium/envs/classic_control/cartpole.py`; the reward is +1 on every step including the
//! terminating one. [`CartPole::v1`] adds the 500-step `TimeLimit`. The reset state is uniform in
//! ±0.05 per component, drawn from a ChaCha8 stream (not numpy's, so reset states differ from
//! Gymnasium's; the transition function is the same, see the `cartpole_reference` test).

use crate::env::{Env, EnvError, Step};
use crate::space::Space;
use crate::wrappers::TimeLimit;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const GRAVITY: f64 = 9.8;
pub const MASS_CART: f64 = 1.0;
pub const MASS_POLE: f64 = 0.1;
pub const TOTAL_MASS: f64 = MASS_POLE + MASS_CART;
/// Half the pole's length.
pub const LENGTH: f64 = 0.5;
pub const POLEMASS_LENGTH: f64 = MASS_POLE * LENGTH;
pub const FORCE_MAG: f64 = 10.0;
/// Seconds between state updates.
pub const TAU: f64 = 0.02;
/// 12 degrees, as Gymnasium computes it.
pub const THETA_THRESHOLD_RADIANS: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
pub const X_THRESHOLD: f64 = 2.4;
/// CartPole-v1's episode limit.
pub const MAX_EPISODE_STEPS: usize = 500;

/// Gymnasium's transition: returns the next state and whether it terminates.
#[allow(clippy::manual_range_contains)] // Gymnasium's comparisons, with its NaN behaviour
pub fn cartpole_dynamics(state: [f64; 4], action: usize) -> ([f64; 4], bool) {
    let [x, x_dot, theta, theta_dot] = state;
    let force = if action == 1 { FORCE_MAG } else { -FORCE_MAG };
    let costheta = theta.cos();
    let sintheta = theta.sin();
    let temp = (force + POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS;
    let thetaacc = (GRAVITY * sintheta - costheta * temp)
        / (LENGTH * (4.0 / 3.0 - MASS_POLE * (costheta * costheta) / TOTAL_MASS));
    let xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS;
    let x = x + TAU * x_dot;
    let x_dot = x_dot + TAU * xacc;
    let theta = theta + TAU * theta_dot;
    let theta_dot = theta_dot + TAU * thetaacc;
    let terminated = x < -X_THRESHOLD
        || x > X_THRESHOLD
        || theta < -THETA_THRESHOLD_RADIANS
        || theta > THETA_THRESHOLD_RADIANS;
    ([x, x_dot, theta, theta_dot], terminated)
}

/// The unwrapped CartPole (no time limit). Actions: 0 push left, 1 push right.
#[derive(Debug, Clone)]
pub struct CartPole {
    state: [f64; 4],
    rng: ChaCha8Rng,
    live: bool,
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new()
    }
}

impl CartPole {
    /// Until the first `reset(Some(seed))`, resets draw from the stream of seed 0.
    pub fn new() -> Self {
        CartPole { state: [0.0; 4], rng: ChaCha8Rng::seed_from_u64(0), live: false }
    }
    /// `CartPole-v1`: the 500-step time limit around the unwrapped env.
    pub fn v1() -> TimeLimit<CartPole> {
        TimeLimit::new(CartPole::new(), MAX_EPISODE_STEPS)
    }
    /// The f64 internal state (x, x_dot, theta, theta_dot).
    pub fn state(&self) -> [f64; 4] {
        self.state
    }
    /// Put the cart in `state` and make the episode live (for reference replays).
    pub fn set_state(&mut self, state: [f64; 4]) {
        self.state = state;
        self.live = true;
    }
    /// The f32 observation of the current state.
    pub fn obs(&self) -> Vec<f32> {
        self.state.iter().map(|&v| v as f32).collect()
    }
}

impl Env for CartPole {
    type Obs = Vec<f32>;
    type Action = usize;

    fn observation_space(&self) -> Space {
        let high = [(X_THRESHOLD * 2.0) as f32, f32::MAX, (THETA_THRESHOLD_RADIANS * 2.0) as f32, f32::MAX];
        Space::Box { shape: vec![4], low: high.iter().map(|h| -h).collect(), high: high.to_vec() }
    }
    fn action_space(&self) -> Space {
        Space::Discrete(2)
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, EnvError> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        for v in &mut self.state {
            *v = self.rng.random_range(-0.05..0.05);
        }
        self.live = true;
        Ok(self.obs())
    }
    fn step(&mut self, action: usize) -> Result<Step<Vec<f32>>, EnvError> {
        if action > 1 {
            return Err(EnvError::BadAction { action: action.to_string(), space: "Discrete(2)".into() });
        }
        if !self.live {
            return Err(EnvError::NeedsReset);
        }
        let (next, terminated) = cartpole_dynamics(self.state, action);
        self.state = next;
        if terminated {
            self.live = false;
        }
        Ok(Step { obs: self.obs(), reward: 1.0, terminated, truncated: false })
    }
    fn snapshot(&self) -> Option<Vec<u8>> {
        let mut b: Vec<u8> = self.state.iter().flat_map(|v| v.to_bits().to_le_bytes()).collect();
        b.push(self.live as u8);
        b.extend_from_slice(&crate::checkpoint::rng_bytes(&self.rng));
        Some(b)
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), EnvError> {
        let bad =
            || EnvError::Other(format!("CartPole snapshot: {} bytes are not a CartPole state", bytes.len()));
        let mut r = crate::checkpoint::Reader::new(bytes);
        let mut st = [0.0; 4];
        for v in &mut st {
            *v = r.f64().ok_or_else(bad)?;
        }
        let live = r.u8().ok_or_else(bad)? != 0;
        let rng = crate::checkpoint::bytes_rng(r.take(56).ok_or_else(bad)?).ok_or_else(bad)?;
        if !r.done() {
            return Err(bad());
        }
        (self.state, self.live, self.rng) = (st, live, rng);
        Ok(())
    }
}
