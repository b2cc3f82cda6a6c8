//! One job: train one learner with one seed on one observation pipeline in the room, then test the
//! greedy policy in the room and in the unseen arena. Everything random derives from the seed, and
//! a job runs on one thread, so its result does not depend on how many jobs run at once.

use super::config::{Learner, Plan, SceneKind, stream};
use anyhow::{Context, Result};
use rl_core::dqn::Dqn;
use rl_core::tabular::{Discretiser, QLearning, QTable};
use rl_core::{Env, EnvError, Space, Step};
use serde::{Deserialize, Serialize};
use sim_worlds::miro::{FORWARD, MiroEnv, ObsMode, normalise};
use sim_worlds::record::{CoverageGrid, Route};
use std::collections::HashSet;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;
use stereo_vision::depth::CellQuantiser;

/// The Q table's states: exactly `MiroEnv::state_index` (3 cells, 140…440 cm in steps of 5).
#[derive(Debug, Clone, Copy)]
pub struct MiroStates(pub CellQuantiser);

impl Discretiser<Vec<f32>> for MiroStates {
    fn n_states(&self) -> usize {
        self.0.num_states()
    }
    fn index(&self, obs: &Vec<f32>) -> usize {
        let q = &self.0;
        obs.iter().take(q.cells).fold(0usize, |acc, &d| acc * q.bins + q.bin(d as f64 * 100.0))
    }
}

/// One training episode: where it ended on the cumulative step axis and what it earned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Cumulative training steps at the episode's end.
    pub end_step: u64,
    pub steps: u64,
    pub total_reward: f64,
    /// Ended by a collision.
    pub collided: bool,
}

/// Mean TD loss over a bin of DQN training steps ending at `step`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LossRow {
    pub step: u64,
    pub td_loss: f64,
    pub q_mean: f64,
}

/// A training run's record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainRecord {
    pub steps: u64,
    /// Cumulative total reward after `curve_every · (k + 1)` steps.
    pub cum_reward: Vec<f64>,
    pub curve_every: u64,
    pub episodes: Vec<EpisodeRow>,
    /// DQN only.
    pub loss: Vec<LossRow>,
    pub collisions: u64,
    pub forward_share: f64,
    /// Distinct Q-table states (of 216 000) observed in training.
    pub states_visited: usize,
    /// Share of training observations whose three cells all fall in the nearest bin (< 1.45 m).
    pub near_share: f64,
    /// Mean observed distance per cell (m).
    pub obs_mean_m: [f64; 3],
    pub wall_s: f64,
}

/// A greedy test of a trained policy in one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneTest {
    pub scene: SceneKind,
    pub episodes: usize,
    pub steps: u64,
    pub collisions: u64,
    pub collisions_per_1000_steps: f64,
    /// Mean over test episodes of the share of free floor cells visited in the episode.
    pub coverage: f64,
    pub forward_share: f64,
    pub mean_return: f64,
    /// The recorded routes (kept for the first seed only, for the route figures).
    pub routes: Vec<Route>,
}

/// Everything one job produces; written to its own file as soon as it finishes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobResult {
    pub learner: Learner,
    pub obs: ObsMode,
    pub seed: u64,
    pub train: TrainRecord,
    pub test: Vec<SceneTest>,
    pub wall_s: f64,
}

/// Counts steps and samples the cumulative reward curve around the training environment.
struct Recorder<'a> {
    env: MiroEnv,
    steps: u64,
    cum: f64,
    every: u64,
    curve: Vec<f64>,
    forward: u64,
    collisions: u64,
    states: MiroStates,
    seen: HashSet<usize>,
    near: u64,
    obs_sum: [f64; 3],
    progress: &'a AtomicU64,
}

impl<'a> Recorder<'a> {
    fn new(env: MiroEnv, every: u64, progress: &'a AtomicU64) -> Self {
        let states = MiroStates(*env.quantiser());
        Recorder {
            env,
            steps: 0,
            cum: 0.0,
            every,
            curve: Vec::new(),
            forward: 0,
            collisions: 0,
            states,
            seen: HashSet::new(),
            near: 0,
            obs_sum: [0.0; 3],
            progress,
        }
    }

    fn observe(&mut self, obs: &Vec<f32>) {
        let s = self.states.index(obs);
        self.seen.insert(s);
        self.near += u64::from(s == 0);
        for (a, &d) in self.obs_sum.iter_mut().zip(obs) {
            *a += d as f64;
        }
    }

    fn finish(self, episodes: Vec<EpisodeRow>, loss: Vec<LossRow>, t0: Instant) -> TrainRecord {
        let n = self.steps.max(1) as f64;
        TrainRecord {
            steps: self.steps,
            cum_reward: self.curve,
            curve_every: self.every,
            episodes,
            loss,
            collisions: self.collisions,
            forward_share: self.forward as f64 / n,
            states_visited: self.seen.len(),
            near_share: self.near as f64 / n,
            obs_mean_m: self.obs_sum.map(|v| v / n),
            wall_s: t0.elapsed().as_secs_f64(),
        }
    }
}

impl Env for Recorder<'_> {
    type Obs = Vec<f32>;
    type Action = usize;
    fn observation_space(&self) -> Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> Space {
        self.env.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        self.env.reset(seed)
    }
    fn step(&mut self, action: usize) -> Result<Step<Vec<f32>>, EnvError> {
        let s = self.env.step(action)?;
        self.steps += 1;
        self.cum += s.reward;
        self.forward += u64::from(action == FORWARD);
        self.collisions += u64::from(s.terminated);
        self.observe(&s.obs);
        if self.steps.is_multiple_of(self.every) {
            self.curve.push(self.cum);
        }
        self.progress.fetch_add(1, Ordering::Relaxed);
        Ok(s)
    }
}

/// A trained greedy policy.
pub enum Policy {
    Table(Box<QTable>, MiroStates),
    Net(Box<Dqn>),
}

impl Policy {
    pub fn act(&mut self, obs: &[f32]) -> Result<usize> {
        Ok(match self {
            Policy::Table(q, states) => q.greedy(states.index(&obs.to_vec())),
            Policy::Net(d) => d.greedy(&normalise(obs))?,
        })
    }
}

fn train_q(plan: &Plan, obs: ObsMode, seed: u64, progress: &AtomicU64) -> Result<(Policy, TrainRecord)> {
    let t0 = Instant::now();
    let env = MiroEnv::new(plan.env_config(SceneKind::Room, obs, false), stream(seed, 1))
        .context("building the training room")?;
    let states = MiroStates(*env.quantiser());
    let episode_cap = plan.q_learning.max_steps_per_episode.min(env.config.max_steps as u64);
    let mut cfg = plan.q_learning.clone();
    // the first episode's reset seed and the exploration stream
    cfg.seed = stream(seed, 2);
    let mut agent = QLearning::new(states.n_states(), 3, cfg);
    let mut rec = Recorder::new(env, plan.curve_every, progress);
    let mut episodes = Vec::new();
    while rec.steps < plan.train_steps {
        // the last episode is cut at the step budget (a truncation: the update bootstraps)
        agent.cfg.max_steps_per_episode = episode_cap.min(plan.train_steps - rec.steps);
        let st = agent.train_episode(&mut rec, &states)?;
        episodes.push(EpisodeRow {
            end_step: rec.steps,
            steps: st.steps,
            total_reward: st.ret,
            collided: st.terminated,
        });
    }
    let train = rec.finish(episodes, Vec::new(), t0);
    Ok((Policy::Table(Box::new(agent.q().clone()), states), train))
}

fn train_dqn(plan: &Plan, obs: ObsMode, seed: u64, progress: &AtomicU64) -> Result<(Policy, TrainRecord)> {
    let t0 = Instant::now();
    let env = MiroEnv::new(plan.env_config(SceneKind::Room, obs, false), stream(seed, 1))
        .context("building the training room")?;
    let cfg = plan.dqn.clone();
    let mut agent = Dqn::new(3, 3, cfg.clone(), stream(seed, 3))?;
    let eps = cfg.epsilon_schedule(plan.train_steps);
    let mut rec = Recorder::new(env, plan.curve_every, progress);
    let mut raw = rec.reset(Some(stream(seed, 2)));
    let mut x = normalise(&raw);
    let (mut ep_ret, mut ep_len) = (0.0f64, 0u64);
    let mut episodes = Vec::new();
    let mut loss = Vec::new();
    let (mut bin_loss, mut bin_q, mut bin_n) = (0.0f64, 0.0f64, 0u64);
    for gs in 1..=plan.train_steps {
        // SB3's schedule: random actions until `learning_starts`, then ε-greedy
        let action = if gs - 1 < cfg.learning_starts {
            agent.random_action()
        } else {
            agent.act(&x, eps.value(gs - 1))?
        };
        let s = rec.step(action)?;
        let x2 = normalise(&s.obs);
        let budget_end = gs == plan.train_steps;
        agent.remember(&x, action, s.reward, &x2, s.terminated, s.done() || budget_end)?;
        ep_ret += s.reward;
        ep_len += 1;
        if s.done() || budget_end {
            episodes.push(EpisodeRow {
                end_step: gs,
                steps: ep_len,
                total_reward: ep_ret,
                collided: s.terminated,
            });
            (ep_ret, ep_len) = (0.0, 0);
            if !budget_end {
                raw = rec.reset(None);
                x = normalise(&raw);
            }
        } else {
            x = x2;
        }
        if gs.is_multiple_of(cfg.target_update_interval) {
            agent.update_target()?;
        }
        if gs.is_multiple_of(cfg.train_freq) && gs > cfg.learning_starts {
            for _ in 0..cfg.gradient_steps {
                let ts = agent.train_step()?;
                bin_loss += ts.loss as f64;
                bin_q += ts.q_mean as f64;
                bin_n += 1;
            }
        }
        if (gs.is_multiple_of(plan.loss_every) || budget_end) && bin_n > 0 {
            loss.push(LossRow { step: gs, td_loss: bin_loss / bin_n as f64, q_mean: bin_q / bin_n as f64 });
            (bin_loss, bin_q, bin_n) = (0.0, 0.0, 0);
        }
    }
    let train = rec.finish(episodes, loss, t0);
    Ok((Policy::Net(Box::new(agent)), train))
}

/// Greedy test of `policy` in `scene`: `eval_episodes` episodes from the same start poses for every
/// policy, each until a collision or `eval_steps` steps.
pub fn test_policy(
    plan: &Plan,
    obs: ObsMode,
    scene: SceneKind,
    policy: &mut Policy,
    keep_routes: bool,
    progress: &AtomicU64,
) -> Result<SceneTest> {
    let mut env = MiroEnv::new(plan.env_config(scene, obs, true), stream(plan.eval_seed, 1))
        .with_context(|| format!("building the test {}", scene.key()))?;
    let mut grid = CoverageGrid::new(env.world(), env.body(), plan.coverage_cell_m)?;
    let (mut steps, mut collisions, mut forward, mut ret) = (0u64, 0u64, 0u64, 0.0f64);
    let mut coverage = 0.0;
    let mut routes = Vec::new();
    for e in 0..plan.eval_episodes {
        let mut o = env.reset(Some(stream(plan.eval_seed, 100 + e as u64)));
        loop {
            let a = policy.act(&o)?;
            let s = env.step(a)?;
            progress.fetch_add(1, Ordering::Relaxed);
            steps += 1;
            forward += u64::from(a == FORWARD);
            collisions += u64::from(s.terminated);
            ret += s.reward;
            let done = s.done();
            o = s.obs;
            if done {
                break;
            }
        }
        grid.clear();
        grid.visit_route(env.route());
        coverage += grid.coverage();
        if keep_routes {
            routes.push(env.route().clone());
        }
    }
    Ok(SceneTest {
        scene,
        episodes: plan.eval_episodes,
        steps,
        collisions,
        collisions_per_1000_steps: collisions as f64 * 1000.0 / steps.max(1) as f64,
        coverage: coverage / plan.eval_episodes.max(1) as f64,
        forward_share: forward as f64 / steps.max(1) as f64,
        mean_return: ret / plan.eval_episodes.max(1) as f64,
        routes,
    })
}

/// Train, then test in both scenes.
pub fn run_job(
    plan: &Plan,
    obs: ObsMode,
    learner: Learner,
    seed: u64,
    keep_routes: bool,
    progress: &AtomicU64,
) -> Result<JobResult> {
    let t0 = Instant::now();
    let (mut policy, train) = match learner {
        Learner::QLearning => train_q(plan, obs, seed, progress)?,
        Learner::Dqn => train_dqn(plan, obs, seed, progress)?,
    };
    let mut test = Vec::new();
    for scene in SceneKind::ALL {
        test.push(test_policy(plan, obs, scene, &mut policy, keep_routes, progress)?);
    }
    Ok(JobResult { learner, obs, seed, train, test, wall_s: t0.elapsed().as_secs_f64() })
}

/// Steps a job takes (training plus the most test steps), for the progress bar.
pub fn job_steps(plan: &Plan) -> u64 {
    plan.train_steps + 2 * (plan.eval_episodes * plan.eval_steps) as u64
}
