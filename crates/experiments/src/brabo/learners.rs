//! The four learners on the BRABO grid world and the figures of one training run: the greedy path
//! after training (cells, length in mm by eq. 11, whether and how far it misses the goal), the
//! average reward and steps of the last episodes, the total agent steps and the training time.
//!
//! - Q-learning and SARSA: rl-core's tabular agents, Q initialised to 0, ε linear from 1 to 0.01
//!   over the episodes (counted per episode).
//! - DQN and Double DQN: rl-core's DQN with the paper's network — an LSTM with 1 input (the cell
//!   index scaled to [0, 1]) and 24 hidden units, then a linear layer to the 4 actions — trained
//!   on windows of `seq_len` observations from replay, batch 64, Adam with L2 1e-4 (added to the
//!   gradient, MATLAB's `L2RegularizationFactor`), MSE loss; the target network follows the online
//!   one by Polyak averaging every step (MATLAB's `TargetSmoothFactor`); ε linear 1 → 0.01 over
//!   the episodes. The study's "learning rate" is Adam's step size for these two.
//!
//! The greedy path follows the greedy action from the start until the goal, a cell already on
//! the path (the deterministic policy would loop for ever from there), or the episode step limit;
//! the path is the cells visited up to that point.

use super::robot::{cell_distance_mm, path_length_mm};
use anyhow::{Context, Result};
use nets::{AdamConfig, OptimizerConfig};
use rl_core::Env;
use rl_core::dqn::{Dqn, DqnConfig, Loss, Recurrent};
use rl_core::envs::gridworld::{GridConfig, GridWorld, Shaping};
use rl_core::schedule::Schedule;
use rl_core::tabular::{Identity, Per, QLearning, QLearningConfig, QTable, Sarsa};
use serde::Serialize;
use std::time::Instant;

/// The learners, in the paper's order of Table A4.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Algo {
    QLearning,
    Sarsa,
    Dqn,
    DoubleDqn,
}

impl Algo {
    pub const ALL: [Algo; 4] = [Algo::QLearning, Algo::Sarsa, Algo::Dqn, Algo::DoubleDqn];
    pub fn key(self) -> &'static str {
        match self {
            Algo::QLearning => "q_learning",
            Algo::Sarsa => "sarsa",
            Algo::Dqn => "dqn",
            Algo::DoubleDqn => "double_dqn",
        }
    }
    pub fn label(self) -> &'static str {
        match self {
            Algo::QLearning => "Q-learning",
            Algo::Sarsa => "SARSA",
            Algo::Dqn => "DQN",
            Algo::DoubleDqn => "Double DQN",
        }
    }
    pub fn is_deep(self) -> bool {
        matches!(self, Algo::Dqn | Algo::DoubleDqn)
    }
    pub fn parse(s: &str) -> Option<Algo> {
        Algo::ALL.into_iter().find(|a| a.key() == s)
    }
}

/// The two reward variants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Reward {
    /// The paper's rule: +5 whenever the Manhattan distance to the goal decreases.
    Paper,
    /// Potential-based shaping `5 · (d − γ d′)` with the learner's γ (Ng et al.), which cannot be
    /// farmed by stepping back and forth.
    Potential,
}

impl Reward {
    pub const ALL: [Reward; 2] = [Reward::Paper, Reward::Potential];
    pub fn key(self) -> &'static str {
        match self {
            Reward::Paper => "paper",
            Reward::Potential => "potential",
        }
    }
}

/// The four studied hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Hyper {
    pub episodes: u64,
    pub steps_per_episode: u64,
    pub learning_rate: f64,
    pub gamma: f64,
}

/// Settings of the deep learners that the study does not vary.
#[derive(Debug, Clone, Serialize)]
pub struct DeepConfig {
    pub lstm_hidden: usize,
    /// Observations per LSTM input window (MATLAB's `SequenceLength`). 1 by default: the state is
    /// Markov, and each extra step multiplies the cost of a gradient step (measured 130 / 290 / 620
    /// µs per agent step for 1 / 2 / 4 on the loaded 2-core machine).
    pub seq_len: usize,
    pub batch_size: usize,
    pub l2: f32,
    pub buffer_size: usize,
    /// Transitions in replay before the first gradient step.
    pub learning_starts: u64,
    /// One gradient step every this many agent steps (MATLAB trains every step; 4 as SB3, for
    /// cost — the target's Polyak factor is scaled to match, 4 × MATLAB's 1e-3).
    pub train_freq: u64,
    /// Polyak factor of the target update after each gradient step.
    pub target_tau: f32,
}

impl Default for DeepConfig {
    fn default() -> Self {
        DeepConfig {
            lstm_hidden: 24,
            seq_len: 1,
            batch_size: 64,
            l2: 1e-4,
            buffer_size: 10_000,
            learning_starts: 64,
            train_freq: 4,
            target_tau: 4e-3,
        }
    }
}

/// What one training run produced.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    pub algo: Algo,
    pub reward: Reward,
    pub hyper: Hyper,
    pub seed: u64,
    /// Greedy path, 1-based (row, col), start first.
    pub path: Vec<(usize, usize)>,
    pub path_length_mm: f64,
    pub reaches_goal: bool,
    pub goal_error_mm: f64,
    /// Mean return and length of the last `average_window` training episodes.
    pub average_reward: f64,
    pub average_steps: f64,
    pub total_agent_steps: u64,
    pub train_s: f64,
    /// Per training episode: return and length.
    #[serde(skip)]
    pub returns: Vec<f32>,
    #[serde(skip)]
    pub lengths: Vec<u32>,
}

/// The environment of a layout with a reward variant (the potential uses the learner's γ).
pub fn make_env(layout: &GridConfig, reward: Reward, gamma: f64) -> Result<GridWorld> {
    let mut cfg = layout.clone();
    cfg.shaping = match reward {
        Reward::Paper => Shaping::Closer,
        Reward::Potential => Shaping::Potential { gamma },
    };
    GridWorld::new(cfg).context("building the grid world")
}

fn eps_schedule(episodes: u64) -> Schedule {
    Schedule::linear(1.0, 0.01, episodes.saturating_sub(1).max(1))
}

/// Follow `policy` greedily from the start (see the module doc for the stopping rule).
pub fn greedy_path(
    env: &GridWorld,
    max_steps: u64,
    mut policy: impl FnMut(usize, &[usize]) -> Result<usize>,
) -> Result<Vec<usize>> {
    let mut path = vec![env.start_index()];
    let mut s = env.start_index();
    for _ in 0..max_steps {
        let a = policy(s, &path)?;
        let (next, _, done) = env.transition(s, a).context("greedy action outside the action space")?;
        if path.contains(&next) {
            break;
        }
        path.push(next);
        s = next;
        if done {
            break;
        }
    }
    Ok(path)
}

#[allow(clippy::too_many_arguments)]
fn finish(
    env: &GridWorld,
    algo: Algo,
    reward: Reward,
    hyper: Hyper,
    seed: u64,
    path: Vec<usize>,
    returns: Vec<f32>,
    lengths: Vec<u32>,
    train_s: f64,
    window: usize,
) -> RunResult {
    let cells: Vec<(usize, usize)> = path.iter().map(|&c| env.cell_rc(c)).collect();
    let goal = env.cell_rc(env.goal_index());
    let last = *cells.last().unwrap_or(&env.cell_rc(env.start_index()));
    let n = returns.len();
    let w = window.clamp(1, n.max(1));
    let tail = |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
    let r: Vec<f64> = returns[n.saturating_sub(w)..].iter().map(|&x| x as f64).collect();
    let l: Vec<f64> = lengths[n.saturating_sub(w)..].iter().map(|&x| x as f64).collect();
    RunResult {
        algo,
        reward,
        hyper,
        seed,
        path_length_mm: path_length_mm(&cells),
        reaches_goal: last == goal,
        goal_error_mm: cell_distance_mm(last, goal),
        path: cells,
        average_reward: tail(&r),
        average_steps: tail(&l),
        total_agent_steps: lengths.iter().map(|&x| x as u64).sum(),
        train_s,
        returns,
        lengths,
    }
}

/// Train one learner on `layout` and measure it.
pub fn train(
    algo: Algo,
    layout: &GridConfig,
    reward: Reward,
    hyper: Hyper,
    deep: &DeepConfig,
    average_window: usize,
    seed: u64,
) -> Result<RunResult> {
    let mut env = make_env(layout, reward, hyper.gamma)?;
    let n = env.n_states();
    let disc = Identity { n };
    let t0 = Instant::now();
    let tab = |q: &QTable, env: &GridWorld| greedy_path(env, hyper.steps_per_episode, |s, _| Ok(q.greedy(s)));
    let tabular = QLearningConfig {
        alpha: hyper.learning_rate,
        gamma: hyper.gamma,
        epsilon: eps_schedule(hyper.episodes),
        epsilon_per: Per::Episode,
        episodes: hyper.episodes,
        max_steps_per_episode: hyper.steps_per_episode,
        init_q: 0.0,
        seed,
    };
    let (path, returns, lengths) = match algo {
        Algo::QLearning => {
            let mut agent = QLearning::new(n, 4, tabular);
            let run = agent.train(&mut env, &disc).map_err(|e| anyhow::anyhow!("Q-learning: {e}"))?;
            let (r, l) = run.episodes.iter().map(|e| (e.ret as f32, e.steps as u32)).unzip();
            (tab(agent.q(), &env)?, r, l)
        }
        Algo::Sarsa => {
            let mut agent = Sarsa::new(n, 4, tabular.into());
            let run = agent.train(&mut env, &disc).map_err(|e| anyhow::anyhow!("SARSA: {e}"))?;
            let (r, l) = run.episodes.iter().map(|e| (e.ret as f32, e.steps as u32)).unzip();
            (tab(agent.q(), &env)?, r, l)
        }
        Algo::Dqn | Algo::DoubleDqn => train_deep(algo == Algo::DoubleDqn, &mut env, hyper, deep, seed)?,
    };
    let train_s = t0.elapsed().as_secs_f64();
    Ok(finish(&env, algo, reward, hyper, seed, path, returns, lengths, train_s, average_window))
}

/// The DQN settings for one run.
pub fn dqn_config(double: bool, hyper: Hyper, deep: &DeepConfig) -> DqnConfig {
    DqnConfig {
        hidden: vec![],
        dueling: false,
        double,
        recurrent: Some(Recurrent { hidden: deep.lstm_hidden, seq_len: deep.seq_len.max(1) }),
        layers: None,
        optimizer: OptimizerConfig::Adam(AdamConfig {
            lr: hyper.learning_rate as f32,
            weight_decay: deep.l2,
            ..AdamConfig::default()
        }),
        gamma: hyper.gamma as f32,
        batch_size: deep.batch_size,
        buffer_size: deep.buffer_size,
        learning_starts: deep.learning_starts,
        train_freq: deep.train_freq.max(1),
        gradient_steps: 1,
        target_update_interval: 1,
        tau: deep.target_tau,
        loss: Loss::Mse,
        max_grad_norm: None,
        epsilon: Some(eps_schedule(hyper.episodes)),
        ..DqnConfig::default()
    }
}

type Trained = (Vec<usize>, Vec<f32>, Vec<u32>);

fn train_deep(
    double: bool,
    env: &mut GridWorld,
    hyper: Hyper,
    deep: &DeepConfig,
    seed: u64,
) -> Result<Trained> {
    let cfg = dqn_config(double, hyper, deep);
    let eps = eps_schedule(hyper.episodes);
    let mut agent = Dqn::new(1, 4, cfg, seed).map_err(|e| anyhow::anyhow!("DQN: {e}"))?;
    let scale = 1.0 / (env.n_states().max(2) - 1) as f32;
    let obs = |s: usize| [s as f32 * scale];
    let mut hist = agent.history();
    let mut returns = Vec::with_capacity(hyper.episodes as usize);
    let mut lengths = Vec::with_capacity(hyper.episodes as usize);
    let mut total: u64 = 0;
    let e = |e: rl_core::dqn::DqnError| anyhow::anyhow!("DQN: {e}");
    for ep in 0..hyper.episodes {
        let epsilon = eps.value(ep);
        let mut s = env.reset(None);
        hist.reset(&obs(s));
        let (mut ret, mut len) = (0.0f64, 0u32);
        for t in 0..hyper.steps_per_episode {
            let a = agent.act(&hist.window(), epsilon).map_err(e)?;
            let step = env.step(a).map_err(|err| anyhow::anyhow!("grid world: {err}"))?;
            let last = t + 1 == hyper.steps_per_episode;
            let o2 = obs(step.obs);
            agent
                .remember(&obs(s), a, step.reward, &o2, step.terminated, step.terminated || last)
                .map_err(e)?;
            hist.push(&o2);
            total += 1;
            ret += step.reward;
            len += 1;
            s = step.obs;
            if agent.replay.len() as u64 >= deep.learning_starts.max(1)
                && total.is_multiple_of(deep.train_freq.max(1))
            {
                agent.train_step().map_err(e)?;
                agent.update_target().map_err(e)?;
            }
            if step.terminated {
                break;
            }
        }
        returns.push(ret as f32);
        lengths.push(len);
    }
    // Greedy path: the LSTM sees the window of the cells visited so far.
    let mut h = agent.history();
    let path = greedy_path(env, hyper.steps_per_episode, |_, path| {
        h.reset(&obs(path[0]));
        for &c in &path[1..] {
            h.push(&obs(c));
        }
        agent.greedy(&h.window()).map_err(e)
    })?;
    Ok((path, returns, lengths))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn greedy_path_stops_at_a_revisit_and_at_the_goal() {
        let env = make_env(&GridConfig::brabo(), Reward::Paper, 0.99).unwrap();
        // Always east: (1,1) → (1,10), then east is off the grid (stay) → revisit → stop.
        let p = greedy_path(&env, 300, |_, _| Ok(2)).unwrap();
        assert_eq!(p.len(), 10);
        assert_eq!(env.cell_rc(*p.last().unwrap()), (1, 10));
        // South four times, then east: reaches (5, 9) with a jump over the obstacle (4, 8)? No:
        // row 5 is free, so 4 + 8 moves.
        let p = greedy_path(&env, 300, |s, _| Ok(if env.cell_rc(s).0 < 5 { 1 } else { 2 })).unwrap();
        assert_eq!(env.cell_rc(*p.last().unwrap()), (5, 9));
        assert_eq!(p.len(), 13);
    }
}
