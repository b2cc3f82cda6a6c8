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
use rl_core::agent::{Agent, Preprocessed, Transition};
use rl_core::dqn::{Clock, Dqn, DqnConfig, Loss, Recurrent};
use rl_core::envs::gridworld::{GridConfig, GridWorld, Shaping};
use rl_core::schedule::{Per, Schedule};
use rl_core::tabular::{Identity, Tabular, TabularConfig, UpdateRule};
use rl_core::train::{
    Budget, Callback, Control, Ctx, EpisodeEnd, EvalHook, EvalPlan, EvalSeeds, Explore, Plan, TrainError,
    evaluate_with,
};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The learners, in the paper's order of Table A4.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Serialize, Deserialize)]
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

/// Extends the greedy path by each new cell and cuts the episode at a revisit.
struct PathHook {
    path: Vec<usize>,
}

impl EvalHook<GridWorld> for PathHook {
    fn on_step(&mut self, _env: &GridWorld, t: &Transition<'_, usize>) -> Result<Control, TrainError> {
        if self.path.contains(t.next_obs) {
            return Ok(Control::Stop);
        }
        self.path.push(*t.next_obs);
        Ok(Control::Continue)
    }
}

/// Follow `agent` greedily from the start (see the module doc for the stopping rule).
pub fn greedy_path(env: &mut GridWorld, max_steps: u64, agent: &mut dyn Agent<usize>) -> Result<Vec<usize>> {
    let mut hook = PathHook { path: vec![env.start_index()] };
    let plan = EvalPlan { seeds: EvalSeeds::Continue(1), max_steps };
    evaluate_with(agent, env, &plan, &mut hook).context("greedy path")?;
    Ok(hook.path)
}

/// Each training episode's return and length.
#[derive(Default)]
struct Episodes {
    returns: Vec<f32>,
    lengths: Vec<u32>,
}

impl Callback<usize> for Episodes {
    fn on_episode_end(&mut self, _cx: &mut Ctx<'_, usize>, ep: &EpisodeEnd) -> Result<(), TrainError> {
        self.returns.push(ep.ret as f32);
        self.lengths.push(ep.len as u32);
        Ok(())
    }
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

/// The learner of `algo` for a grid of `n` cells.
pub fn learner(
    algo: Algo,
    n: usize,
    hyper: Hyper,
    deep: &DeepConfig,
    seed: u64,
) -> Result<Box<dyn Agent<usize>>> {
    let tabular = |rule| TabularConfig {
        rule,
        alpha: hyper.learning_rate,
        gamma: hyper.gamma,
        epsilon: eps_schedule(hyper.episodes),
        epsilon_per: Per::Episode,
        episodes: hyper.episodes,
        max_steps_per_episode: hyper.steps_per_episode,
        init_q: 0.0,
        seed,
    };
    Ok(match algo {
        Algo::QLearning => Box::new(Tabular::new(Identity { n }, 4, tabular(UpdateRule::QLearning))),
        Algo::Sarsa => Box::new(Tabular::new(Identity { n }, 4, tabular(UpdateRule::Sarsa))),
        Algo::Dqn | Algo::DoubleDqn => {
            let cfg = dqn_config(algo == Algo::DoubleDqn, hyper, deep);
            let dqn = Dqn::new(1, 4, cfg, seed).map_err(|e| anyhow::anyhow!("DQN: {e}"))?;
            // the cell index scaled to [0, 1]
            let scale = 1.0 / (n.max(2) - 1) as f32;
            Box::new(Preprocessed::new(dqn, move |s: &usize| vec![*s as f32 * scale]))
        }
    })
}

/// Train one learner on `layout` and measure it: `episodes` episodes of at most
/// `steps_per_episode` steps, ε by episode, then the greedy path.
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
    let t0 = Instant::now();
    let mut agent = learner(algo, env.n_states(), hyper, deep, seed)?;
    let plan = Plan {
        budget: Budget::Episodes { episodes: hyper.episodes, max_episode_steps: hyper.steps_per_episode },
        explore: Explore::per_episode(eps_schedule(hyper.episodes)),
        reset_seed: Some(seed),
    };
    let mut episodes = Episodes::default();
    rl_core::train::train(&mut *agent, &mut env, &plan, &mut [&mut episodes])
        .with_context(|| format!("training {}", algo.label()))?;
    let path = greedy_path(&mut env, hyper.steps_per_episode, &mut *agent)?;
    let train_s = t0.elapsed().as_secs_f64();
    let Episodes { returns, lengths } = episodes;
    Ok(finish(&env, algo, reward, hyper, seed, path, returns, lengths, train_s, average_window))
}

/// The DQN settings for one run: the loop's schedule reproduces MATLAB's — ε-greedy from the first
/// step (no random warm-up), a gradient step every `train_freq` agent steps once replay holds
/// `learning_starts` transitions (SB3 counts "more than", hence the −1), and a Polyak target update
/// after every gradient step.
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
        learning_starts: deep.learning_starts.max(1) - 1,
        random_steps: Some(0),
        train_freq: deep.train_freq.max(1),
        gradient_steps: 1,
        target_update_interval: 1,
        target_update_clock: Clock::GradientSteps,
        tau: deep.target_tau,
        loss: Loss::Mse,
        max_grad_norm: None,
        epsilon: Some(eps_schedule(hyper.episodes)),
        ..DqnConfig::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fixed policy of the cell index.
    struct Fixed<F>(F);

    impl<F: Fn(usize) -> usize> Agent<usize> for Fixed<F> {
        fn begin_episode(&mut self, _phase: rl_core::agent::Phase) {}
        fn act(&mut self, obs: &usize, _explore: f64) -> Result<usize, rl_core::agent::AgentError> {
            Ok((self.0)(*obs))
        }
        fn greedy(&mut self, obs: &usize) -> Result<usize, rl_core::agent::AgentError> {
            Ok((self.0)(*obs))
        }
        fn observe(
            &mut self,
            _t: &Transition<'_, usize>,
        ) -> Result<Option<rl_core::agent::TrainStats>, rl_core::agent::AgentError> {
            Ok(None)
        }
        fn save(&self, _out: &mut rl_core::checkpoint::Sections) -> Result<(), rl_core::agent::AgentError> {
            Ok(())
        }
        fn load(
            &mut self,
            _from: &rl_core::checkpoint::Sections,
            _path: &std::path::Path,
        ) -> Result<(), rl_core::agent::AgentError> {
            Ok(())
        }
    }

    #[test]
    fn greedy_path_stops_at_a_revisit_and_at_the_goal() {
        let mut env = make_env(&crate::brabo::config::paper_grid(), Reward::Paper, 0.99).unwrap();
        // Always east: (1,1) → (1,10), then east is off the grid (stay) → revisit → stop.
        let p = greedy_path(&mut env, 300, &mut Fixed(|_| 2)).unwrap();
        assert_eq!(p.len(), 10);
        assert_eq!(env.cell_rc(*p.last().unwrap()), (1, 10));
        // South four times, then east: row 5 is free, so 4 + 8 moves reach (5, 9).
        let rc = make_env(&crate::brabo::config::paper_grid(), Reward::Paper, 0.99).unwrap();
        let p =
            greedy_path(&mut env, 300, &mut Fixed(move |s| if rc.cell_rc(s).0 < 5 { 1 } else { 2 })).unwrap();
        assert_eq!(env.cell_rc(*p.last().unwrap()), (5, 9));
        assert_eq!(p.len(), 13);
    }
}
