//! Vector execution of N environments, sequential or with rayon, with Gymnasium's next-step autoreset.
//!
//! Gymnasium 1.x `AutoresetMode.NEXT_STEP`: when sub-env `i` ends (terminated or truncated) at step
//! `t`, step `t` returns its final observation; at step `t + 1` the action for `i` is ignored, the
//! sub-env is reset, and it returns the reset observation with reward 0 and both flags false.
//! `reset(Some(seed))` seeds sub-env `i` with `seed + i`, as Gymnasium does.

use crate::env::{Env, EnvError};
use rayon::prelude::*;

/// How the sub-environments are stepped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Exec {
    Sequential,
    Rayon,
}

/// What one vector step returns, one entry per sub-env.
#[derive(Debug, Clone, PartialEq)]
pub struct VecStep<O> {
    pub obs: Vec<O>,
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
}

/// N environments stepped together.
pub struct VecEnv<E> {
    envs: Vec<E>,
    exec: Exec,
    autoreset: Vec<bool>,
    started: bool,
}

struct One<O> {
    obs: O,
    reward: f64,
    terminated: bool,
    truncated: bool,
}

fn step_one<E: Env>(env: &mut E, autoreset: &mut bool, action: E::Action) -> Result<One<E::Obs>, EnvError> {
    if *autoreset {
        *autoreset = false;
        let obs = env.reset(None)?;
        return Ok(One { obs, reward: 0.0, terminated: false, truncated: false });
    }
    let s = env.step(action)?;
    *autoreset = s.done();
    Ok(One { obs: s.obs, reward: s.reward, terminated: s.terminated, truncated: s.truncated })
}

impl<E> VecEnv<E>
where
    E: Env + Send,
    E::Obs: Send,
    E::Action: Send,
{
    /// Fails on an empty list.
    pub fn new(envs: Vec<E>, exec: Exec) -> Result<Self, EnvError> {
        if envs.is_empty() {
            return Err(EnvError::Other("VecEnv needs at least one environment".into()));
        }
        let n = envs.len();
        Ok(VecEnv { envs, exec, autoreset: vec![false; n], started: false })
    }
    pub fn len(&self) -> usize {
        self.envs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    pub fn envs(&self) -> &[E] {
        &self.envs
    }
    pub fn envs_mut(&mut self) -> &mut [E] {
        &mut self.envs
    }

    /// Reset every sub-env; sub-env `i` gets `seed + i` when a seed is given.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<Vec<E::Obs>, EnvError> {
        self.started = true;
        self.autoreset.iter_mut().for_each(|a| *a = false);
        let sd = |i: usize| seed.map(|s| s.wrapping_add(i as u64));
        match self.exec {
            Exec::Sequential => self.envs.iter_mut().enumerate().map(|(i, e)| e.reset(sd(i))).collect(),
            Exec::Rayon => self.envs.par_iter_mut().enumerate().map(|(i, e)| e.reset(sd(i))).collect(),
        }
    }

    /// Step every sub-env with its action (one per sub-env).
    pub fn step(&mut self, actions: Vec<E::Action>) -> Result<VecStep<E::Obs>, EnvError> {
        if !self.started {
            return Err(EnvError::NeedsReset);
        }
        if actions.len() != self.envs.len() {
            return Err(EnvError::Other(format!(
                "VecEnv::step got {} actions for {} environments",
                actions.len(),
                self.envs.len()
            )));
        }
        let results: Vec<Result<One<E::Obs>, EnvError>> = match self.exec {
            Exec::Sequential => self
                .envs
                .iter_mut()
                .zip(self.autoreset.iter_mut())
                .zip(actions)
                .map(|((e, ar), a)| step_one(e, ar, a))
                .collect(),
            Exec::Rayon => self
                .envs
                .par_iter_mut()
                .zip(self.autoreset.par_iter_mut())
                .zip(actions.into_par_iter())
                .map(|((e, ar), a)| step_one(e, ar, a))
                .collect(),
        };
        let n = results.len();
        let mut out = VecStep {
            obs: Vec::with_capacity(n),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
        };
        for r in results {
            let r = r?;
            out.obs.push(r.obs);
            out.rewards.push(r.reward);
            out.terminated.push(r.terminated);
            out.truncated.push(r.truncated);
        }
        Ok(out)
    }
}
