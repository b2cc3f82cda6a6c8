//! One job: train one learner with one seed on the training scene, then fly it greedily in the
//! three scenes, recording per flight its reward, outcome, the greedy Q-value along the path and
//! the route. Everything random derives from the seed; a job runs on one thread, so its result
//! does not depend on how many jobs run at once.

use super::config::{Learner, Plan, SceneKey, stream};
use crate::job_checkpoint::{JobCheckpoint, PersistentCallback, train_job};
use anyhow::{Context, Result, anyhow};
use rl_core::Env;
use rl_core::agent::{Agent, Phase, Transition};
use rl_core::callbacks::{LossBins, LossRow};
use rl_core::dqn::{Dqn, argmax};
use rl_core::train::{Budget, Callback, Control, Ctx, EpisodeEnd, Explore, Plan as RunPlan, TrainError};
use serde::{Deserialize, Serialize};
use sim_worlds::uav::{Outcome, UavEnv};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// What a job trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct JobSpec {
    pub learner: Learner,
    pub seed: u64,
}

impl JobSpec {
    /// File name stem: `dqn_seed0`.
    pub fn key(&self) -> String {
        format!("{}_seed{}", self.learner.key(), self.seed)
    }
}

/// How a flight ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum End {
    Target,
    Crash,
    TimeLimit,
}

impl End {
    fn of(o: Option<Outcome>) -> End {
        match o {
            Some(Outcome::Target) => End::Target,
            Some(Outcome::Crash(_)) => End::Crash,
            _ => End::TimeLimit,
        }
    }
    pub fn key(self) -> &'static str {
        match self {
            End::Target => "target",
            End::Crash => "crash",
            End::TimeLimit => "time_limit",
        }
    }
}

/// One training episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Cumulative training steps at the episode's end.
    pub end_step: u64,
    pub steps: u64,
    pub total_reward: f64,
    pub end: End,
}

/// One point of a flown route: the body's position after a step and the greedy Q-value (max over
/// the actions) of the state the step was chosen in (`None` at the start point).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RoutePoint {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub q: Option<f32>,
    pub action: u8,
}

/// One greedy test flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Flight {
    pub steps: u64,
    pub total_reward: f64,
    /// `total_reward / steps`: the reading of Form 5's "average reward per round".
    pub reward_per_step: f64,
    /// Mean over the flight's steps of `max_a Q(s, a)`.
    pub mean_q: f64,
    pub end: End,
}

/// The greedy tests in one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneTest {
    pub scene: SceneKey,
    pub flights: Vec<Flight>,
    /// The first flight's route (start first).
    pub route: Vec<RoutePoint>,
}

impl SceneTest {
    fn mean_of(&self, f: impl Fn(&Flight) -> f64) -> f64 {
        crate::stats::mean(&self.flights.iter().map(f).collect::<Vec<_>>())
    }
    pub fn reward_per_step(&self) -> f64 {
        self.mean_of(|f| f.reward_per_step)
    }
    pub fn total_reward(&self) -> f64 {
        self.mean_of(|f| f.total_reward)
    }
    pub fn mean_q(&self) -> f64 {
        self.mean_of(|f| f.mean_q)
    }
    pub fn share(&self, e: End) -> f64 {
        self.mean_of(|f| f64::from(u8::from(f.end == e)))
    }
}

/// Everything one job produces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobResult {
    pub spec: JobSpec,
    pub episodes: Vec<EpisodeRow>,
    pub loss: Vec<LossRow>,
    pub tests: Vec<SceneTest>,
    /// Training seconds, over every process that worked on the job (see `resumed_at`).
    pub train_s: f64,
    /// Training and test seconds.
    pub wall_s: f64,
    /// Training steps at which the job continued from its checkpoint (none: trained in one go).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub resumed_at: Vec<u64>,
}

impl JobResult {
    pub fn test(&self, scene: SceneKey) -> Option<&SceneTest> {
        self.tests.iter().find(|t| t.scene == scene)
    }
}

struct Recorder<'a> {
    episodes: Vec<EpisodeRow>,
    last_positive: bool,
    progress: &'a AtomicU64,
}

impl PersistentCallback<Vec<f32>> for Recorder<'_> {
    fn save_state(&self) -> Result<Vec<u8>, String> {
        serde_json::to_vec(&(&self.episodes, self.last_positive))
            .map_err(|e| format!("training episodes: {e}"))
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        (self.episodes, self.last_positive) =
            serde_json::from_slice(bytes).map_err(|e| format!("training episodes: {e}"))?;
        Ok(())
    }
}

impl Callback<Vec<f32>> for Recorder<'_> {
    fn on_episode_end(&mut self, cx: &mut Ctx<'_, Vec<f32>>, ep: &EpisodeEnd) -> Result<(), TrainError> {
        // the env's outcome is not visible here; a terminated flight ended at the target when its
        // last reward was the positive terminal (recorded by the step hook below)
        let end = if !ep.terminated {
            End::TimeLimit
        } else if self.last_positive {
            End::Target
        } else {
            End::Crash
        };
        self.episodes.push(EpisodeRow {
            end_step: cx.counters.global_step,
            steps: ep.len,
            total_reward: ep.ret,
            end,
        });
        Ok(())
    }
    fn on_step(
        &mut self,
        _cx: &mut Ctx<'_, Vec<f32>>,
        t: &Transition<'_, Vec<f32>>,
    ) -> Result<Control, TrainError> {
        self.progress.fetch_add(1, Ordering::Relaxed);
        self.last_positive = t.terminated && t.reward > 0.0;
        Ok(Control::Continue)
    }
}

/// The environment of `scene`.
pub fn make_env(plan: &Plan, scene: SceneKey, seed: u64) -> Result<UavEnv> {
    UavEnv::new(plan.env_config(scene), seed)
        .with_context(|| format!("building the {} scene", scene.course()))
}

/// The test flights' reset seeds (the same for every learner and seed).
pub fn eval_seeds(plan: &Plan) -> Vec<u64> {
    (0..plan.eval_episodes as u64).map(|e| stream(plan.eval_seed, 100 + e)).collect()
}

/// Greedy flights of `agent` in `scene`: the agent's own acting window (one frame, or DRQN's last
/// `seq_len` frames), the action the argmax of its Q-values (what [`Agent::greedy`] takes).
pub fn test_scene(plan: &Plan, scene: SceneKey, agent: &mut Dqn, progress: &AtomicU64) -> Result<SceneTest> {
    let mut env = make_env(plan, scene, stream(plan.eval_seed, 1))?;
    let mut flights = Vec::new();
    let mut route = Vec::new();
    for (k, &seed) in eval_seeds(plan).iter().enumerate() {
        let mut obs = env.reset(Some(seed)).map_err(|e| anyhow!("{}: reset: {e}", scene.course()))?;
        agent.begin_episode(Phase::Eval);
        let mut hist = agent.history();
        let (mut ret, mut qsum, mut n) = (0.0f64, 0.0f64, 0u64);
        if k == 0 {
            let p = env.route()[0];
            route.push(RoutePoint { x: p.x, y: p.y, z: p.z, q: None, action: 0 });
        }
        loop {
            hist.push(&obs);
            let q = agent.q_values(&hist.window())?;
            let a = argmax(&q);
            let qmax = q[a];
            let s = env.step(a).map_err(|e| anyhow!("{}: step: {e}", scene.course()))?;
            progress.fetch_add(1, Ordering::Relaxed);
            n += 1;
            ret += s.reward;
            qsum += qmax as f64;
            if k == 0
                && let Some(p) = env.route().last()
            {
                route.push(RoutePoint { x: p.x, y: p.y, z: p.z, q: Some(qmax), action: a as u8 });
            }
            if s.terminated || s.truncated {
                break;
            }
            obs = s.obs;
        }
        flights.push(Flight {
            steps: n,
            total_reward: ret,
            reward_per_step: ret / n.max(1) as f64,
            mean_q: qsum / n.max(1) as f64,
            end: End::of(env.outcome()),
        });
    }
    Ok(SceneTest { scene, flights, route })
}

/// The agent of a job, before training.
pub fn new_agent(plan: &Plan, spec: &JobSpec) -> Result<Dqn> {
    let cfg = plan.agent(spec.learner)?;
    let obs_dim = super::config::STATE_H * super::config::STATE_W;
    Dqn::new(obs_dim, super::config::ACTIONS, cfg, stream(spec.seed, 3))
        .with_context(|| format!("building the {} agent", spec.learner.label()))
}

/// Train, then test in the three scenes.
pub fn run_job(plan: &Plan, spec: JobSpec, ckpt: &JobCheckpoint, progress: &AtomicU64) -> Result<JobResult> {
    let mut env = make_env(plan, SceneKey::Train, stream(spec.seed, 1))?;
    let mut agent = new_agent(plan, &spec)?;
    let schedule = agent.cfg.epsilon_schedule(plan.train_steps);
    let run = RunPlan {
        budget: Budget::Steps { total: plan.train_steps, max_episode_steps: Some(plan.env.max_steps as u64) },
        explore: Explore::per_step(schedule),
        reset_seed: Some(stream(spec.seed, 2)),
    };
    let mut rec = Recorder { episodes: Vec::new(), last_positive: false, progress };
    let mut loss = LossBins::new(plan.curve_every);
    let trained = train_job(
        &mut agent,
        &mut env,
        &run,
        &mut [("episodes", &mut rec), ("loss", &mut loss)],
        ckpt,
        progress,
    )?;
    let train_s = trained.train_s;
    let tested = Instant::now();
    let mut tests = Vec::new();
    for scene in SceneKey::ALL {
        tests.push(test_scene(plan, scene, &mut agent, progress)?);
    }
    Ok(JobResult {
        spec,
        episodes: rec.episodes,
        loss: loss.to_rows(),
        tests,
        train_s,
        wall_s: train_s + tested.elapsed().as_secs_f64(),
        resumed_at: trained.resumed_at,
    })
}

/// Steps a job takes at most (training plus its tests), for the progress bar.
pub fn job_steps(plan: &Plan) -> u64 {
    plan.train_steps + (3 * plan.eval_episodes * plan.env.max_steps) as u64
}
