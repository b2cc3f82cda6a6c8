//! Wrappers with Gymnasium's semantics: `TimeLimit`, `FrameStack`, and a discrete-observation encoder.

use crate::env::{Env, EnvError, Step};
use crate::space::Space;
use std::collections::VecDeque;

/// Truncates an episode after `max_steps` steps (Gymnasium's `TimeLimit`).
///
/// As in Gymnasium, `truncated` is set on the step that reaches the limit even when the inner
/// environment terminated on that very step (both flags may be true). After the episode ends for
/// either reason, `step` is refused with [`EnvError::NeedsReset`] until `reset`. A limit of 0 steps
/// is refused by `reset` (no episode could take a step).
#[derive(Debug, Clone)]
pub struct TimeLimit<E> {
    env: E,
    max_steps: usize,
    elapsed: usize,
    live: bool,
}

impl<E: Env> TimeLimit<E> {
    pub fn new(env: E, max_steps: usize) -> Self {
        TimeLimit { env, max_steps, elapsed: 0, live: false }
    }
    /// Steps taken in the current episode.
    pub fn elapsed(&self) -> usize {
        self.elapsed
    }
    pub fn max_steps(&self) -> usize {
        self.max_steps
    }
    pub fn inner(&self) -> &E {
        &self.env
    }
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }
    pub fn into_inner(self) -> E {
        self.env
    }
}

impl<E: Env> Env for TimeLimit<E> {
    type Obs = E::Obs;
    type Action = E::Action;

    fn observation_space(&self) -> Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> Space {
        self.env.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Self::Obs, EnvError> {
        if self.max_steps == 0 {
            return Err(EnvError::Other("TimeLimit max_steps = 0: expected an integer >= 1".into()));
        }
        let obs = self.env.reset(seed)?;
        self.elapsed = 0;
        self.live = true;
        Ok(obs)
    }
    fn step(&mut self, action: Self::Action) -> Result<Step<Self::Obs>, EnvError> {
        if !self.live {
            return Err(EnvError::NeedsReset);
        }
        let mut s = self.env.step(action)?;
        self.elapsed += 1;
        if self.elapsed >= self.max_steps {
            s.truncated = true;
        }
        if s.done() {
            self.live = false;
        }
        Ok(s)
    }
    fn snapshot(&self) -> Option<Vec<u8>> {
        let mut b = (self.elapsed as u64).to_le_bytes().to_vec();
        b.push(self.live as u8);
        b.extend(self.env.snapshot()?);
        Some(b)
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), EnvError> {
        if bytes.len() < 9 {
            return Err(EnvError::Other(format!(
                "TimeLimit snapshot: {} bytes, need at least 9",
                bytes.len()
            )));
        }
        self.env.restore(&bytes[9..])?;
        self.elapsed = u64::from_le_bytes(bytes[..8].try_into().unwrap_or_default()) as usize;
        self.live = bytes[8] != 0;
        Ok(())
    }
}

/// Stacks the last `k` observations of a `Vec<f32>` environment, oldest first
/// (Gymnasium's `FrameStackObservation` with `padding_type="reset"`: after a reset the stack holds
/// `k` copies of the first observation). The observation space becomes `Box([k, ..shape])`.
#[derive(Debug, Clone)]
pub struct FrameStack<E> {
    env: E,
    k: usize,
    frames: VecDeque<Vec<f32>>,
}

impl<E: Env<Obs = Vec<f32>>> FrameStack<E> {
    /// `k` must be at least 1 (a `k` of 0 is treated as 1).
    pub fn new(env: E, k: usize) -> Self {
        let k = k.max(1);
        FrameStack { env, k, frames: VecDeque::with_capacity(k) }
    }
    pub fn inner(&self) -> &E {
        &self.env
    }
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }
    fn stacked(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.frames.iter().map(Vec::len).sum());
        for f in &self.frames {
            out.extend_from_slice(f);
        }
        out
    }
}

impl<E: Env<Obs = Vec<f32>>> Env for FrameStack<E> {
    type Obs = Vec<f32>;
    type Action = E::Action;

    fn observation_space(&self) -> Space {
        match self.env.observation_space() {
            Space::Box { shape, low, high } => {
                let mut s = vec![self.k];
                s.extend_from_slice(&shape);
                Space::Box { shape: s, low: low.repeat(self.k), high: high.repeat(self.k) }
            }
            d @ Space::Discrete(_) => d,
        }
    }
    fn action_space(&self) -> Space {
        self.env.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, EnvError> {
        let first = self.env.reset(seed)?;
        self.frames.clear();
        for _ in 0..self.k {
            self.frames.push_back(first.clone());
        }
        Ok(self.stacked())
    }
    fn step(&mut self, action: Self::Action) -> Result<Step<Vec<f32>>, EnvError> {
        if self.frames.is_empty() {
            return Err(EnvError::NeedsReset);
        }
        let s = self.env.step(action)?;
        self.frames.pop_front();
        self.frames.push_back(s.obs);
        Ok(Step { obs: self.stacked(), reward: s.reward, terminated: s.terminated, truncated: s.truncated })
    }
    fn snapshot(&self) -> Option<Vec<u8>> {
        let mut b = (self.frames.len() as u64).to_le_bytes().to_vec();
        let d = self.frames.front().map_or(0, Vec::len);
        b.extend_from_slice(&(d as u64).to_le_bytes());
        for f in &self.frames {
            b.extend(crate::checkpoint::f32_bytes(f));
        }
        b.extend(self.env.snapshot()?);
        Some(b)
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), EnvError> {
        let bad = || EnvError::Other("FrameStack snapshot is malformed".into());
        let mut r = crate::checkpoint::Reader::new(bytes);
        let (k, d) = (r.u64().ok_or_else(bad)? as usize, r.u64().ok_or_else(bad)? as usize);
        let mut frames = VecDeque::with_capacity(k);
        for _ in 0..k {
            frames.push_back(r.f32s(d).ok_or_else(bad)?);
        }
        let used = 16 + k * d * 4;
        self.env.restore(&bytes[used..])?;
        self.frames = frames;
        Ok(())
    }
}

/// How [`DiscreteObs`] turns a discrete observation into a vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DiscreteEncoding {
    /// `n` values, a single 1 at the state's index.
    OneHot,
    /// One value, `index / (n - 1)` in `[0, 1]` (the BRABO study's 1-input LSTM).
    Scalar,
}

/// Presents a `Discrete(n)` observation (`usize`) as `Vec<f32>` so that function approximators can use it.
#[derive(Debug, Clone)]
pub struct DiscreteObs<E> {
    env: E,
    n: usize,
    encoding: DiscreteEncoding,
}

impl<E: Env<Obs = usize>> DiscreteObs<E> {
    /// Fails when the inner observation space is not `Discrete`.
    pub fn new(env: E, encoding: DiscreteEncoding) -> Result<Self, EnvError> {
        match env.observation_space() {
            Space::Discrete(n) if n > 0 => Ok(DiscreteObs { env, n, encoding }),
            other => Err(EnvError::Other(format!(
                "DiscreteObs needs a non-empty Discrete observation space, got {other}"
            ))),
        }
    }
    pub fn inner(&self) -> &E {
        &self.env
    }
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }
    /// The encoding of state `i`.
    pub fn encode(&self, i: usize) -> Vec<f32> {
        match self.encoding {
            DiscreteEncoding::OneHot => {
                let mut v = vec![0.0; self.n];
                if i < self.n {
                    v[i] = 1.0;
                }
                v
            }
            DiscreteEncoding::Scalar => {
                vec![if self.n > 1 { i as f32 / (self.n - 1) as f32 } else { 0.0 }]
            }
        }
    }
}

impl<E: Env<Obs = usize>> Env for DiscreteObs<E> {
    type Obs = Vec<f32>;
    type Action = E::Action;
    fn observation_space(&self) -> Space {
        match self.encoding {
            DiscreteEncoding::OneHot => Space::uniform_box(&[self.n], 0.0, 1.0),
            DiscreteEncoding::Scalar => Space::uniform_box(&[1], 0.0, 1.0),
        }
    }
    fn action_space(&self) -> Space {
        self.env.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, EnvError> {
        let o = self.env.reset(seed)?;
        Ok(self.encode(o))
    }
    fn step(&mut self, action: Self::Action) -> Result<Step<Vec<f32>>, EnvError> {
        let s = self.env.step(action)?;
        Ok(Step {
            obs: self.encode(s.obs),
            reward: s.reward,
            terminated: s.terminated,
            truncated: s.truncated,
        })
    }
    fn snapshot(&self) -> Option<Vec<u8>> {
        self.env.snapshot()
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), EnvError> {
        self.env.restore(bytes)
    }
}
