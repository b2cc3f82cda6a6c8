//! One job: train one policy at one discount with one seed in its world, then test it greedily in
//! the Corridor and in Generic maps. Everything random derives from the seed; a job runs on one
//! thread, so its result does not depend on how many jobs run at once.

use super::config::{Plan, Policy, stream};
use crate::job_checkpoint::{JobCheckpoint, PersistentCallback, train_job};
use anyhow::{Context, Result};
use rl_core::FrameStack;
use rl_core::agent::Transition;
use rl_core::callbacks::{LossBins, LossRow};
use rl_core::dqn::Dqn;
use rl_core::train::{
    Budget, Callback, Control, Ctx, EpisodeEnd, EvalHook, EvalPlan, EvalSeeds, Explore, Plan as RunPlan,
    TrainError, evaluate_with, mean_std,
};
use serde::{Deserialize, Serialize};
use sim_worlds::record::Route;
use sim_worlds::simnav::{MapKind, SimnavEnv, Struck};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// What a job trains: a policy, its discount, its head, a seed, and where it is tested.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JobSpec {
    pub policy: Policy,
    pub gamma: f32,
    /// Dueling head (else a plain linear one).
    pub dueling: bool,
    pub seed: u64,
    /// Tested in both worlds (the Table 3.1 jobs) or in its training world only (the γ sweep).
    pub both_maps: bool,
}

impl JobSpec {
    /// File name stem: `p_cor_g0.95_dueling_seed0`.
    pub fn key(&self) -> String {
        let head = if self.dueling { "dueling" } else { "plain" };
        format!("{}_g{}_{head}_seed{}", self.policy.key(), self.gamma, self.seed)
    }
    /// The worlds it is tested in.
    pub fn test_maps(&self) -> Vec<MapKind> {
        if self.both_maps { vec![MapKind::Corridor, MapKind::Generic] } else { vec![self.policy.train_map()] }
    }
}

/// One training episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Cumulative training steps at the episode's end.
    pub end_step: u64,
    pub steps: u64,
    pub total_reward: f64,
    pub collided: bool,
}

/// How a test episode ended: what it struck if it collided, and the block it ended in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TestEnd {
    /// What the collision struck (`None`: the episode ran its 500 steps).
    pub struck: Option<Struck>,
    /// In a Generic map: the track index of the block the episode ended in (0 = the begin block).
    pub block: Option<u32>,
}

/// A greedy test in one world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapTest {
    pub map: MapKind,
    /// Every test episode's total reward (at most 10).
    pub returns: Vec<f64>,
    pub lengths: Vec<u64>,
    /// Episodes ended by a collision.
    pub collisions: u64,
    pub mean: f64,
    /// Standard deviation over the episodes (population, as numpy's default).
    pub sd: f64,
    /// Share of steps that drove forward.
    pub forward_share: f64,
    /// The first test episode's route.
    pub route: Route,
    /// Every test episode's end (empty in results written before it was recorded).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ends: Vec<TestEnd>,
}

/// Everything one job produces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobResult {
    pub spec: JobSpec,
    pub episodes: Vec<EpisodeRow>,
    pub loss: Vec<LossRow>,
    pub tests: Vec<MapTest>,
    /// Training seconds, over every process that worked on the job (see `resumed_at`).
    pub train_s: f64,
    /// Training and test seconds.
    pub wall_s: f64,
    /// Training steps at which the job continued from its checkpoint (none: trained in one go).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub resumed_at: Vec<u64>,
}

impl JobResult {
    pub fn test(&self, map: MapKind) -> Option<&MapTest> {
        self.tests.iter().find(|t| t.map == map)
    }
}

struct Recorder<'a> {
    episodes: Vec<EpisodeRow>,
    progress: &'a AtomicU64,
}

impl PersistentCallback<Vec<f32>> for Recorder<'_> {
    fn save_state(&self) -> Result<Vec<u8>, String> {
        serde_json::to_vec(&self.episodes).map_err(|e| format!("training episodes: {e}"))
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        self.episodes = serde_json::from_slice(bytes).map_err(|e| format!("training episodes: {e}"))?;
        Ok(())
    }
}

impl Callback<Vec<f32>> for Recorder<'_> {
    fn on_episode_end(&mut self, cx: &mut Ctx<'_, Vec<f32>>, ep: &EpisodeEnd) -> Result<(), TrainError> {
        self.episodes.push(EpisodeRow {
            end_step: cx.counters.global_step,
            steps: ep.len,
            total_reward: ep.ret,
            collided: ep.terminated,
        });
        Ok(())
    }
    fn on_step(
        &mut self,
        _cx: &mut Ctx<'_, Vec<f32>>,
        _t: &Transition<'_, Vec<f32>>,
    ) -> Result<Control, TrainError> {
        self.progress.fetch_add(1, Ordering::Relaxed);
        Ok(Control::Continue)
    }
}

/// The trained online network's weights in a job's folder (safetensors, PyTorch names; the layer
/// spec in the metadata under `"layers"`).
pub const POLICY_FILE: &str = "policy.safetensors";

/// The environment of `map` as `pol` sees it: its turn set and its frame stack.
pub fn make_env(
    plan: &Plan,
    map: MapKind,
    pol: Policy,
    test: bool,
    seed: u64,
) -> Result<FrameStack<SimnavEnv>> {
    let env = SimnavEnv::new(plan.env_config(map, pol, test), seed)
        .with_context(|| format!("building the {} world", map.key()))?;
    Ok(FrameStack::new(env, pol.frames(plan)))
}

/// The test episodes' reset seeds (the same for every policy).
pub fn eval_seeds(plan: &Plan) -> Vec<u64> {
    (0..plan.eval_episodes as u64).map(|e| stream(plan.eval_seed, 100 + e)).collect()
}

struct TestHook<'a> {
    forward: u64,
    steps: u64,
    first_route: Option<Route>,
    ends: Vec<TestEnd>,
    progress: &'a AtomicU64,
}

impl EvalHook<FrameStack<SimnavEnv>> for TestHook<'_> {
    fn on_step(
        &mut self,
        _env: &FrameStack<SimnavEnv>,
        t: &Transition<'_, Vec<f32>>,
    ) -> Result<Control, TrainError> {
        self.progress.fetch_add(1, Ordering::Relaxed);
        self.steps += 1;
        self.forward += u64::from(t.action.is_multiple_of(2));
        Ok(Control::Continue)
    }
    fn on_episode_end(&mut self, env: &FrameStack<SimnavEnv>, _ep: &EpisodeEnd) -> Result<(), TrainError> {
        let env = env.inner();
        if self.first_route.is_none() {
            self.first_route = Some(env.route().clone());
        }
        self.ends.push(TestEnd {
            struck: env.last_contact().map(|c| c.struck),
            block: env.block().map(|b| b as u32),
        });
        Ok(())
    }
}

/// Greedy test of `agent` (policy `pol`) in `map`: `eval_episodes` episodes of at most `eval_steps`.
pub fn test_policy(
    plan: &Plan,
    pol: Policy,
    map: MapKind,
    agent: &mut Dqn,
    progress: &AtomicU64,
) -> Result<MapTest> {
    let mut env = make_env(plan, map, pol, true, stream(plan.eval_seed, 1))?;
    let mut hook = TestHook { forward: 0, steps: 0, first_route: None, ends: Vec::new(), progress };
    let eval = EvalPlan { seeds: EvalSeeds::Given(eval_seeds(plan)), max_steps: plan.eval_steps as u64 };
    let s = evaluate_with(agent, &mut env, &eval, &mut hook)?;
    let (mean, sd) = mean_std(&s.returns);
    Ok(MapTest {
        map,
        collisions: s.terminated.iter().filter(|&&t| t).count() as u64,
        returns: s.returns,
        lengths: s.lengths,
        mean,
        sd,
        forward_share: hook.forward as f64 / hook.steps.max(1) as f64,
        route: hook.first_route.unwrap_or_default(),
        ends: hook.ends,
    })
}

/// Train, then test.
pub fn run_job(plan: &Plan, spec: JobSpec, ckpt: &JobCheckpoint, progress: &AtomicU64) -> Result<JobResult> {
    let pol = spec.policy;
    let mut env = make_env(plan, pol.train_map(), pol, false, stream(spec.seed, 1))?;
    let cfg = plan.agent(pol, spec.gamma, spec.dueling)?;
    let obs_dim = pol.frames(plan) * (plan.corridor.image as usize).pow(2);
    let mut agent = Dqn::new(obs_dim, 2 * pol.turns(plan).len(), cfg, stream(spec.seed, 3))?;
    let run = RunPlan {
        budget: Budget::Steps { total: plan.train_steps, max_episode_steps: Some(plan.eval_steps as u64) },
        explore: Explore::per_step(agent.cfg.epsilon_schedule(plan.train_steps)),
        reset_seed: Some(stream(spec.seed, 2)),
    };
    let mut rec = Recorder { episodes: Vec::new(), progress };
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
    // the trained policy beside the job's result, for later tests or use (PyTorch-loadable)
    if let Some(dir) = ckpt.path.parent() {
        let path = dir.join(POLICY_FILE);
        agent.online.save_safetensors(&path).with_context(|| format!("saving {}", path.display()))?;
    }
    let tested = Instant::now();
    let mut tests = Vec::new();
    for map in spec.test_maps() {
        tests.push(test_policy(plan, pol, map, &mut agent, progress)?);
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
pub fn job_steps(plan: &Plan, spec: &JobSpec) -> u64 {
    plan.train_steps + (spec.test_maps().len() * plan.eval_episodes * plan.eval_steps) as u64
}
