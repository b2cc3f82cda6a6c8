//! The one training loop, [`train`], and the one greedy evaluation, [`evaluate`].
//!
//! [`train`] drives any [`Agent`] on any environment with `Discrete` actions under a [`Plan`]: a
//! [`Budget`] (total environment steps, or episodes × a per-episode step cap), an exploration
//! schedule with what it counts ([`Explore`]: ε by step for CartPole and MiRo, by episode for
//! BRABO) and the seed of the first reset. One step, top to bottom:
//!
//! 0. before the first step: the budget ([`Budget::validate`], at most
//!    [`crate::bounds::MAX_TOTAL_STEPS`]), the exploration schedule (values in [0, 1]) and the
//!    agent's config ([`Agent::validate`]) are checked;
//! 1. `explore = schedule(step or episode)`, `a = agent.act(obs, explore)`, `env.step(a)` (a
//!    non-finite reward stops the run with [`TrainError::NonFiniteReward`] naming the step);
//! 2. the transition is truncated when the per-episode cap or the budget ends the episode;
//!    `agent.observe(transition)` stores it and trains when the agent's own config says so;
//! 3. callbacks: `on_episode_end` (if the episode ended), `on_train` (if the agent trained);
//! 4. a finished episode resets the environment (`reset(None)`) and calls `begin_episode`;
//! 5. callbacks: `on_step` (evaluation, timing, checkpoints, progress; any may stop the run).
//!
//! Everything else — writing metrics, binning losses, checkpoints, progress bars — is a
//! [`Callback`] (see [`crate::callbacks`]). A run restarts from a checkpoint with [`train_from`].
//!
//! [`evaluate`] runs greedy episodes (seeded `derive_seed(seed, 10_000 + k)`, as SB3's
//! `evaluate_policy` on a fresh stream) and returns every episode's return and length;
//! [`evaluate_with`] takes other seeds, a step cap and an [`EvalHook`] that sees each step and may
//! cut an episode short (BRABO's greedy path stops at a revisited cell).

use crate::agent::{Agent, AgentError, Phase, TrainStats, Transition};
use crate::bounds::{ConfigError, MAX_TOTAL_STEPS};
use crate::checkpoint::CheckpointError;
use crate::dqn::{DqnError, derive_seed};
use crate::env::{Env, EnvError};
use crate::schedule::{Per, Schedule};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Instant;

/// Errors of a training run, naming the file or setting involved.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Agent(#[from] AgentError),
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    #[error("config: {0}")]
    Config(String),
    #[error("config: {0}")]
    Bounds(#[from] ConfigError),
    /// The environment returned a non-finite reward.
    #[error("environment step {step}: non-finite reward {reward}")]
    NonFiniteReward { step: u64, reward: f64 },
}

impl From<DqnError> for TrainError {
    fn from(e: DqnError) -> Self {
        TrainError::Agent(AgentError::Dqn(e))
    }
}

/// How long a run lasts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum Budget {
    /// `total` environment steps; with `max_episode_steps`, an episode is also cut (truncated)
    /// after that many steps. The episode running when the budget ends is cut too.
    Steps { total: u64, max_episode_steps: Option<u64> },
    /// `episodes` episodes, each cut (truncated) after `max_episode_steps` steps.
    Episodes { episodes: u64, max_episode_steps: u64 },
}

impl Budget {
    /// Steps only, no per-episode cap.
    pub fn steps(total: u64) -> Self {
        Budget::Steps { total, max_episode_steps: None }
    }
    fn over(&self, c: &Counters) -> bool {
        match *self {
            Budget::Steps { total, .. } => c.global_step >= total,
            Budget::Episodes { episodes, .. } => c.episodes >= episodes,
        }
    }
    fn cap(&self) -> Option<u64> {
        match *self {
            Budget::Steps { max_episode_steps, .. } => max_episode_steps,
            Budget::Episodes { max_episode_steps, .. } => Some(max_episode_steps),
        }
    }
    /// The bounds: `total` (or `episodes × max_episode_steps`) in [1, [`MAX_TOTAL_STEPS`]],
    /// `max_episode_steps` >= 1 when given.
    pub fn validate(&self) -> Result<(), ConfigError> {
        use crate::bounds::count;
        match *self {
            Budget::Steps { total, max_episode_steps } => {
                count("steps", total, 1, MAX_TOTAL_STEPS)?;
                if let Some(m) = max_episode_steps {
                    count("max_episode_steps", m, 1, MAX_TOTAL_STEPS)?;
                }
            }
            Budget::Episodes { episodes, max_episode_steps } => {
                count("episodes", episodes, 1, MAX_TOTAL_STEPS)?;
                count("max_episode_steps", max_episode_steps, 1, MAX_TOTAL_STEPS)?;
                count(
                    "episodes x max_episode_steps",
                    episodes.saturating_mul(max_episode_steps),
                    1,
                    MAX_TOTAL_STEPS,
                )?;
            }
        }
        Ok(())
    }
    /// Steps the run takes at most (for a progress bar), if known.
    pub fn max_steps(&self) -> u64 {
        match *self {
            Budget::Steps { total, .. } => total,
            Budget::Episodes { episodes, max_episode_steps } => episodes.saturating_mul(max_episode_steps),
        }
    }
}

/// An exploration schedule and the counter it is indexed by.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Explore {
    pub schedule: Schedule,
    pub per: Per,
}

impl Explore {
    /// ε by environment step.
    pub fn per_step(schedule: Schedule) -> Self {
        Explore { schedule, per: Per::Step }
    }
    /// ε by episode.
    pub fn per_episode(schedule: Schedule) -> Self {
        Explore { schedule, per: Per::Episode }
    }
    /// The value after `c.global_step` steps and `c.episodes` finished episodes.
    pub fn value(&self, c: &Counters) -> f64 {
        self.schedule.value(match self.per {
            Per::Step => c.global_step,
            Per::Episode => c.episodes,
        })
    }
}

/// What [`train`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub budget: Budget,
    pub explore: Explore,
    /// Seed of the first reset (`None`: continue the environment's stream).
    pub reset_seed: Option<u64>,
}

/// The loop's counters.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Counters {
    /// Environment steps taken.
    pub global_step: u64,
    /// Episodes finished (an episode cut by the end of a step budget does not count).
    pub episodes: u64,
    /// Return and length of the running episode.
    pub ep_return: f64,
    pub ep_len: u64,
}

/// Where a run stands between two steps: counters and the current observation (a checkpoint).
#[derive(Debug, Clone, PartialEq)]
pub struct Resume<O> {
    pub counters: Counters,
    pub obs: O,
}

/// An episode that ended in training or evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeEnd {
    pub ret: f64,
    pub len: u64,
    pub terminated: bool,
    pub truncated: bool,
    /// Cut by the end of a step budget, not by the environment or the per-episode cap.
    pub budget_cut: bool,
}

/// Stop or go on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    Continue,
    Stop,
}

/// What callbacks may look at and use: the agent (to evaluate or save it), the training
/// environment (to snapshot it), the counters after the step and the current observation (the
/// first of the next episode when this step ended one).
pub struct Ctx<'a, O> {
    pub agent: &'a mut dyn Agent<O>,
    pub env: &'a dyn Env<Obs = O, Action = usize>,
    pub counters: Counters,
    pub obs: &'a O,
}

/// Hooks into [`train`], called in the order the module doc gives.
pub trait Callback<O> {
    fn on_episode_end(&mut self, _cx: &mut Ctx<'_, O>, _ep: &EpisodeEnd) -> Result<(), TrainError> {
        Ok(())
    }
    fn on_train(
        &mut self,
        _cx: &mut Ctx<'_, O>,
        _t: &Transition<'_, O>,
        _stats: &TrainStats,
    ) -> Result<(), TrainError> {
        Ok(())
    }
    fn on_step(&mut self, _cx: &mut Ctx<'_, O>, _t: &Transition<'_, O>) -> Result<Control, TrainError> {
        Ok(Control::Continue)
    }
    fn on_run_end(&mut self, _cx: &mut Ctx<'_, O>, _summary: &RunSummary) -> Result<(), TrainError> {
        Ok(())
    }
}

/// What a run reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub steps: u64,
    /// Finished episodes.
    pub episodes: u64,
    /// The agent's gradient steps.
    pub updates: u64,
    /// Stopped by a callback before the budget was spent.
    pub stopped: bool,
    pub wall_s: f64,
}

/// Train `agent` on `env` from a fresh start (see the module doc).
pub fn train<E>(
    agent: &mut dyn Agent<E::Obs>,
    env: &mut E,
    plan: &Plan,
    callbacks: &mut [&mut dyn Callback<E::Obs>],
) -> Result<RunSummary, TrainError>
where
    E: Env<Action = usize>,
{
    train_from(agent, env, plan, callbacks, None)
}

/// [`train`], continuing from `resume` (a checkpoint already loaded into `agent` and `env`, see
/// [`crate::callbacks::load_run`]) when given.
pub fn train_from<E>(
    agent: &mut dyn Agent<E::Obs>,
    env: &mut E,
    plan: &Plan,
    callbacks: &mut [&mut dyn Callback<E::Obs>],
    resume: Option<Resume<E::Obs>>,
) -> Result<RunSummary, TrainError>
where
    E: Env<Action = usize>,
{
    plan.budget.validate()?;
    crate::bounds::probability_schedule("explore", &plan.explore.schedule)?;
    agent.validate()?;
    let t0 = Instant::now();
    let (mut c, mut obs) = match resume {
        Some(r) => (r.counters, r.obs),
        None => {
            let obs = env.reset(plan.reset_seed)?;
            agent.begin_episode(Phase::Train);
            (Counters::default(), obs)
        }
    };
    let mut stopped = false;
    while !plan.budget.over(&c) {
        let action = agent.act(&obs, plan.explore.value(&c))?;
        let s = env.step(action)?;
        c.global_step += 1;
        if !s.reward.is_finite() {
            return Err(TrainError::NonFiniteReward { step: c.global_step, reward: s.reward });
        }
        c.ep_len += 1;
        c.ep_return += s.reward;
        let capped = plan.budget.cap().is_some_and(|m| c.ep_len >= m);
        let budget_end = matches!(plan.budget, Budget::Steps { total, .. } if c.global_step >= total);
        let t = Transition {
            obs: &obs,
            action,
            reward: s.reward,
            next_obs: &s.obs,
            terminated: s.terminated,
            truncated: s.truncated || capped || budget_end,
            explore: plan.explore.value(&c),
        };
        let stats = agent.observe(&t)?;
        let done = t.done();
        let ended = done.then(|| EpisodeEnd {
            ret: c.ep_return,
            len: c.ep_len,
            terminated: t.terminated,
            truncated: t.truncated,
            budget_cut: budget_end && !(s.done() || capped),
        });
        if let Some(ep) = &ended {
            if !ep.budget_cut {
                c.episodes += 1;
            }
            (c.ep_return, c.ep_len) = (0.0, 0);
        }
        let next = if done && !plan.budget.over(&c) {
            let o = env.reset(None)?;
            agent.begin_episode(Phase::Train);
            Some(o)
        } else {
            None
        };
        let mut cx =
            Ctx { agent: &mut *agent, env: &*env, counters: c, obs: next.as_ref().unwrap_or(&s.obs) };
        if let Some(ep) = &ended {
            for cb in callbacks.iter_mut() {
                cb.on_episode_end(&mut cx, ep)?;
            }
        }
        if let Some(stats) = &stats {
            for cb in callbacks.iter_mut() {
                cb.on_train(&mut cx, &t, stats)?;
            }
        }
        for cb in callbacks.iter_mut() {
            stopped |= cb.on_step(&mut cx, &t)? == Control::Stop;
        }
        obs = next.unwrap_or(s.obs);
        if stopped {
            break;
        }
    }
    let summary = RunSummary {
        steps: c.global_step,
        episodes: c.episodes,
        updates: agent.updates(),
        stopped,
        wall_s: t0.elapsed().as_secs_f64(),
    };
    let mut cx = Ctx { agent, env: &*env, counters: c, obs: &obs };
    for cb in callbacks.iter_mut() {
        cb.on_run_end(&mut cx, &summary)?;
    }
    Ok(summary)
}

/// Which seeds the evaluation episodes reset with.
#[derive(Debug, Clone, PartialEq)]
pub enum EvalSeeds {
    /// One seed per episode (the list's length is the number of episodes).
    Given(Vec<u64>),
    /// `reset(None)`: continue the environment's stream, `episodes` times.
    Continue(usize),
}

/// A greedy evaluation: seeds and a per-episode step cap.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalPlan {
    pub seeds: EvalSeeds,
    pub max_steps: u64,
}

impl EvalPlan {
    /// `episodes` episodes seeded from `seed`, at most
    /// [`crate::bounds::DEFAULT_EVAL_MAX_STEPS`] steps each.
    pub fn seeded(episodes: usize, seed: u64) -> Self {
        EvalPlan {
            seeds: EvalSeeds::Given(derived(episodes, seed)),
            max_steps: crate::bounds::DEFAULT_EVAL_MAX_STEPS,
        }
    }
}

fn derived(episodes: usize, seed: u64) -> Vec<u64> {
    (0..episodes as u64).map(|k| derive_seed(seed, 10_000 + k)).collect()
}

/// Per-step and per-episode hooks of [`evaluate_with`]. `Stop` from `on_step` ends the episode
/// in progress there (the evaluation goes on with the next one).
pub trait EvalHook<E: Env> {
    fn on_step(&mut self, _env: &E, _t: &Transition<'_, E::Obs>) -> Result<Control, TrainError> {
        Ok(Control::Continue)
    }
    fn on_episode_end(&mut self, _env: &E, _ep: &EpisodeEnd) -> Result<(), TrainError> {
        Ok(())
    }
}

/// No hooks.
impl<E: Env> EvalHook<E> for () {}

/// Every evaluation episode's figures.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EvalSummary {
    pub returns: Vec<f64>,
    pub lengths: Vec<u64>,
    pub terminated: Vec<bool>,
}

impl EvalSummary {
    /// Mean and population standard deviation of the returns (SB3's `evaluate_policy`).
    pub fn mean_std(&self) -> (f64, f64) {
        mean_std(&self.returns)
    }
}

/// Greedy evaluation over `episodes` (>= 1) episodes seeded `derive_seed(seed, 10_000 + k)`, each
/// cut at the agent's [`Agent::eval_max_steps`] (DQN's `eval_max_steps`).
pub fn evaluate<E>(
    agent: &mut dyn Agent<E::Obs>,
    env: &mut E,
    episodes: usize,
    seed: u64,
) -> Result<EvalSummary, TrainError>
where
    E: Env<Action = usize>,
{
    crate::bounds::count("eval_episodes", episodes as u64, 1, u32::MAX as u64)?;
    let plan = EvalPlan { max_steps: agent.eval_max_steps(), ..EvalPlan::seeded(episodes, seed) };
    evaluate_with(agent, env, &plan, &mut ())
}

/// Greedy evaluation under `plan`, with `hook` seeing every step and episode end.
pub fn evaluate_with<E>(
    agent: &mut dyn Agent<E::Obs>,
    env: &mut E,
    plan: &EvalPlan,
    hook: &mut dyn EvalHook<E>,
) -> Result<EvalSummary, TrainError>
where
    E: Env<Action = usize>,
{
    let seeds: Vec<Option<u64>> = match &plan.seeds {
        EvalSeeds::Given(v) => v.iter().map(|&s| Some(s)).collect(),
        EvalSeeds::Continue(n) => vec![None; *n],
    };
    let mut out = EvalSummary::default();
    for seed in seeds {
        let mut obs = env.reset(seed)?;
        agent.begin_episode(Phase::Eval);
        let (mut ret, mut len) = (0.0, 0u64);
        let (mut terminated, mut truncated) = (false, false);
        while len < plan.max_steps {
            let action = agent.greedy(&obs)?;
            let s = env.step(action)?;
            len += 1;
            ret += s.reward;
            let t = Transition {
                obs: &obs,
                action,
                reward: s.reward,
                next_obs: &s.obs,
                terminated: s.terminated,
                truncated: s.truncated || len >= plan.max_steps,
                explore: 0.0,
            };
            let cut = hook.on_step(env, &t)? == Control::Stop;
            (terminated, truncated) = (t.terminated, t.truncated || cut);
            if t.done() || cut {
                break;
            }
            obs = s.obs;
        }
        out.returns.push(ret);
        out.lengths.push(len);
        out.terminated.push(terminated);
        let ep = EpisodeEnd { ret, len, terminated, truncated, budget_cut: false };
        hook.on_episode_end(env, &ep)?;
    }
    Ok(out)
}

/// Mean and population standard deviation (as SB3's `evaluate_policy`, numpy's default).
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64;
    (m, var.sqrt())
}
