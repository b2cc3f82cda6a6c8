//! Training and evaluation loops: metrics, callbacks, periodic greedy evaluation, a progress bar and
//! resumable checkpoints; and [`TrainConfig`] / [`run_training`], the library side of
//! `cargo xtask train`.
//!
//! Metrics use CleanRL's names and are keyed by the global environment step: `metrics.jsonl`
//! (`{"step": N, "name": "...", "value": V}` per line) and `metrics.csv` (`step,name,value`) hold
//! everything deterministic (`charts/episodic_return`, `charts/episodic_length`, `charts/epsilon`,
//! `losses/td_loss`, `losses/q_values`, `eval/mean_return`, `eval/std_return`); wall-clock figures
//! (`charts/SPS`) go to `timing.csv` so that two runs with the same seed give identical metrics files.
//!
//! The DQN loop follows SB3's `DQN.learn` with one environment: random actions while the step count
//! is below `learning_starts`; after each env step the target network is updated every
//! `target_update_interval` steps and ε follows its schedule; every `train_freq` steps, once the step
//! count exceeds `learning_starts`, `gradient_steps` gradient steps run.
//!
//! A checkpoint holds the weights of both networks, the optimiser state, the replay contents, every
//! random stream (agent, replay, environment), the environment's state, the current observation
//! window and the counters; resuming from it into the same output folder truncates the metrics
//! files to the checkpoint's step and continues, giving the same files and weights as a run that was
//! never interrupted.

use crate::checkpoint::{self, CheckpointError, Sections};
use crate::dqn::{Dqn, DqnConfig, DqnError, derive_seed};
use crate::env::{Env, EnvError};
use crate::envs::{CartPole, GridConfig, GridWorld};
use crate::replay::{ReplayBuffer, ReplayParts};
use crate::space::Space;
use crate::tabular::{
    Discretiser, Identity, QLearning, QLearningConfig, Sarsa, SarsaConfig, UniformBins, greedy_rollout,
};
use crate::wrappers::{DiscreteEncoding, DiscreteObs, TimeLimit};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Errors of a training run, naming the file or setting involved.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Dqn(#[from] DqnError),
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    #[error("config: {0}")]
    Config(String),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io { path: path.to_path_buf(), source }
}

/// Writes metrics as JSONL and CSV (deterministic) and timing as CSV.
pub struct MetricsWriter {
    jsonl: std::io::BufWriter<std::fs::File>,
    csv: std::io::BufWriter<std::fs::File>,
    timing: std::io::BufWriter<std::fs::File>,
    dir: PathBuf,
}

fn open_append(path: &Path, header: &str) -> Result<std::io::BufWriter<std::fs::File>, TrainError> {
    let new = !path.exists();
    let f = std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(io_err(path))?;
    let mut w = std::io::BufWriter::new(f);
    if new && !header.is_empty() {
        writeln!(w, "{header}").map_err(io_err(path))?;
    }
    Ok(w)
}

/// Keep the lines of a metrics file whose step is <= `step` (the header too).
fn truncate_after(path: &Path, step: u64, csv: bool) -> Result<(), TrainError> {
    if !path.exists() {
        return Ok(());
    }
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        let s = if csv {
            if i == 0 {
                out.push_str(line);
                out.push('\n');
                continue;
            }
            line.split(',').next().and_then(|v| v.parse::<u64>().ok())
        } else {
            serde_json::from_str::<serde_json::Value>(line).ok().and_then(|v| v.get("step")?.as_u64())
        };
        if s.is_some_and(|s| s <= step) {
            out.push_str(line);
            out.push('\n');
        }
    }
    checkpoint::write_atomic(path, out.as_bytes())?;
    Ok(())
}

impl MetricsWriter {
    /// Open (appending) the files in `dir`.
    pub fn open(dir: &Path) -> Result<Self, TrainError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        Ok(MetricsWriter {
            jsonl: open_append(&dir.join("metrics.jsonl"), "")?,
            csv: open_append(&dir.join("metrics.csv"), "step,name,value")?,
            timing: open_append(&dir.join("timing.csv"), "step,name,value")?,
            dir: dir.to_path_buf(),
        })
    }
    /// Drop rows after `step` (for resuming) and open.
    pub fn open_resumed(dir: &Path, step: u64) -> Result<Self, TrainError> {
        truncate_after(&dir.join("metrics.jsonl"), step, false)?;
        truncate_after(&dir.join("metrics.csv"), step, true)?;
        truncate_after(&dir.join("timing.csv"), step, true)?;
        Self::open(dir)
    }
    /// One deterministic value.
    pub fn log(&mut self, step: u64, name: &str, value: f64) -> Result<(), TrainError> {
        let p = self.dir.join("metrics.jsonl");
        let v = serde_json::json!({"step": step, "name": name, "value": value});
        writeln!(self.jsonl, "{v}").map_err(io_err(&p))?;
        writeln!(self.csv, "{step},{name},{value}").map_err(io_err(&p))?;
        Ok(())
    }
    /// One wall-clock value (not compared between runs).
    pub fn log_timing(&mut self, step: u64, name: &str, value: f64) -> Result<(), TrainError> {
        let p = self.dir.join("timing.csv");
        writeln!(self.timing, "{step},{name},{value:.1}").map_err(io_err(&p))
    }
    pub fn flush(&mut self) -> Result<(), TrainError> {
        let p = self.dir.join("metrics.jsonl");
        self.jsonl.flush().map_err(io_err(&p))?;
        self.csv.flush().map_err(io_err(&p))?;
        self.timing.flush().map_err(io_err(&p))
    }
}

/// What callbacks see after each environment step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    pub global_step: u64,
    pub episodes: u64,
    /// The return and length of an episode that ended on this step.
    pub episode_end: Option<(f64, u64)>,
    /// Mean TD loss of a training burst that ran on this step.
    pub td_loss: Option<f64>,
    /// Mean and standard deviation of a greedy evaluation that ran on this step.
    pub eval: Option<(f64, f64)>,
}

/// Stop or go on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    Continue,
    Stop,
}

/// Hooks into the training loop.
pub trait Callback {
    fn on_step(&mut self, _info: &StepInfo) -> Control {
        Control::Continue
    }
}

/// No callbacks.
pub struct NoCallback;
impl Callback for NoCallback {}

/// Stops the run after a given global step (to simulate an interruption).
pub struct StopAt(pub u64);
impl Callback for StopAt {
    fn on_step(&mut self, info: &StepInfo) -> Control {
        if info.global_step >= self.0 { Control::Stop } else { Control::Continue }
    }
}

impl<F: FnMut(&StepInfo) -> Control> Callback for F {
    fn on_step(&mut self, info: &StepInfo) -> Control {
        self(info)
    }
}

/// How a DQN run is driven.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Environment steps.
    pub total_steps: u64,
    pub seed: u64,
    /// Greedy evaluation every this many steps (0: none during training).
    pub eval_every: u64,
    /// Episodes per periodic evaluation.
    pub eval_episodes: usize,
    /// Episodes of the final greedy evaluation.
    pub final_eval_episodes: usize,
    /// Checkpoint (to `checkpoint.bin` in the output folder) every this many steps (0: never).
    pub checkpoint_every: u64,
    /// Write `charts/SPS` to `timing.csv` every this many steps.
    pub sps_every: u64,
    /// Show a progress bar.
    pub progress: bool,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            total_steps: 50_000,
            seed: 0,
            eval_every: 0,
            eval_episodes: 5,
            final_eval_episodes: 20,
            checkpoint_every: 0,
            sps_every: 1000,
            progress: true,
        }
    }
}

/// What a DQN run reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DqnRunSummary {
    pub steps: u64,
    pub episodes: u64,
    pub updates: u64,
    pub wall_s: f64,
    pub eval_mean_return: f64,
    pub eval_std_return: f64,
    pub eval_episodes: usize,
    /// Whether the run was stopped by a callback before `total_steps`.
    pub stopped: bool,
}

/// Greedy evaluation over `episodes` episodes seeded `derive_seed(seed, 10_000 + k)`.
pub fn evaluate_greedy<E>(
    agent: &mut Dqn,
    env: &mut E,
    episodes: usize,
    seed: u64,
) -> Result<(f64, f64), TrainError>
where
    E: Env<Obs = Vec<f32>, Action = usize>,
{
    let mut rets = Vec::with_capacity(episodes);
    let mut hist = agent.history();
    let mut input = Vec::new();
    for k in 0..episodes {
        let obs = env.reset(Some(derive_seed(seed, 10_000 + k as u64)));
        hist.reset(&obs);
        let mut ret = 0.0;
        for _ in 0..1_000_000u64 {
            hist.window_into(&mut input);
            let a = agent.greedy(&input)?;
            let s = env.step(a)?;
            ret += s.reward;
            hist.push(&s.obs);
            if s.done() {
                break;
            }
        }
        rets.push(ret);
    }
    Ok(mean_std(&rets))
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

struct LoopState {
    global_step: u64,
    episodes: u64,
    ep_ret: f64,
    ep_len: u64,
    obs: Vec<f32>,
}

fn save_checkpoint<E: Env>(
    path: &Path,
    agent: &Dqn,
    env: &E,
    st: &LoopState,
    hist: &crate::replay::History,
    fingerprint: &str,
) -> Result<(), TrainError> {
    let mut s = Sections::default();
    let meta = serde_json::json!({
        "version": 1,
        "fingerprint": fingerprint,
        "global_step": st.global_step,
        "episodes": st.episodes,
        "ep_ret_bits": st.ep_ret.to_bits(),
        "ep_len": st.ep_len,
        "n_updates": agent.n_updates,
    });
    s.put("meta", meta.to_string().into_bytes());
    s.put("online", checkpoint::f32_bytes(agent.online.params()));
    s.put("target", checkpoint::f32_bytes(agent.target.params()));
    s.put("optimizer", serde_json::to_vec(&agent.opt).map_err(|e| TrainError::Config(e.to_string()))?);
    s.put("rng.agent", checkpoint::rng_bytes(&agent.rng));
    let rp = agent.replay.to_parts();
    let rmeta =
        serde_json::json!({"capacity": rp.capacity, "obs_dim": rp.obs_dim, "pos": rp.pos, "len": rp.len});
    s.put("replay.meta", rmeta.to_string().into_bytes());
    s.put("replay.obs", checkpoint::f32_bytes(&rp.obs));
    s.put("replay.next_obs", checkpoint::f32_bytes(&rp.next_obs));
    s.put("replay.actions", checkpoint::u32_bytes(&rp.actions));
    s.put("replay.rewards", checkpoint::f32_bytes(&rp.rewards));
    s.put("replay.flags", rp.flags);
    s.put("rng.replay", checkpoint::rng_bytes(&rp.rng));
    let snap = env.snapshot().ok_or_else(|| {
        TrainError::Config("checkpoint_every is set but the environment does not support snapshots".into())
    })?;
    s.put("env", snap);
    s.put("obs", checkpoint::f32_bytes(&st.obs));
    s.put("history", checkpoint::f32_bytes(&hist.frames().concat()));
    s.write(path)?;
    Ok(())
}

fn load_checkpoint<E: Env>(
    path: &Path,
    agent: &mut Dqn,
    env: &mut E,
    hist: &mut crate::replay::History,
    fingerprint: &str,
) -> Result<LoopState, TrainError> {
    let s = Sections::read(path)?;
    let bad = |msg: String| CheckpointError::Malformed { path: path.to_path_buf(), msg };
    let meta: serde_json::Value =
        serde_json::from_slice(s.get(path, "meta")?).map_err(|e| bad(format!("meta: {e}")))?;
    if meta["fingerprint"].as_str() != Some(fingerprint) {
        return Err(CheckpointError::Mismatch {
            path: path.to_path_buf(),
            msg: "it was written by a run with a different configuration or seed".into(),
        }
        .into());
    }
    let num = |k: &str| meta[k].as_u64().ok_or_else(|| bad(format!("meta.{k} is missing")));
    let f32s = |name: &str| -> Result<Vec<f32>, TrainError> {
        Ok(checkpoint::bytes_f32(s.get(path, name)?).ok_or_else(|| bad(format!("{name}: length")))?)
    };
    let online = f32s("online")?;
    let target = f32s("target")?;
    if online.len() != agent.online.param_count() || target.len() != agent.target.param_count() {
        return Err(CheckpointError::Mismatch {
            path: path.to_path_buf(),
            msg: format!("{} weights stored, the network has {}", online.len(), agent.online.param_count()),
        }
        .into());
    }
    agent.online.params_mut().copy_from_slice(&online);
    agent.target.params_mut().copy_from_slice(&target);
    agent.opt =
        serde_json::from_slice(s.get(path, "optimizer")?).map_err(|e| bad(format!("optimizer: {e}")))?;
    agent.rng = checkpoint::bytes_rng(s.get(path, "rng.agent")?).ok_or_else(|| bad("rng.agent".into()))?;
    let rmeta: serde_json::Value =
        serde_json::from_slice(s.get(path, "replay.meta")?).map_err(|e| bad(format!("replay.meta: {e}")))?;
    let rn = |k: &str| rmeta[k].as_u64().map(|v| v as usize).ok_or_else(|| bad(format!("replay.meta.{k}")));
    let parts = ReplayParts {
        capacity: rn("capacity")?,
        obs_dim: rn("obs_dim")?,
        pos: rn("pos")?,
        len: rn("len")?,
        obs: f32s("replay.obs")?,
        next_obs: f32s("replay.next_obs")?,
        actions: checkpoint::bytes_u32(s.get(path, "replay.actions")?)
            .ok_or_else(|| bad("replay.actions".into()))?,
        rewards: f32s("replay.rewards")?,
        flags: s.get(path, "replay.flags")?.to_vec(),
        rng: checkpoint::bytes_rng(s.get(path, "rng.replay")?).ok_or_else(|| bad("rng.replay".into()))?,
    };
    agent.replay = ReplayBuffer::from_parts(parts).map_err(bad)?;
    agent.n_updates = num("n_updates")?;
    env.restore(s.get(path, "env")?)?;
    let obs = f32s("obs")?;
    let frames = f32s("history")?;
    let d = obs.len().max(1);
    hist.set_frames(frames.chunks(d).map(<[f32]>::to_vec).collect());
    Ok(LoopState {
        global_step: num("global_step")?,
        episodes: num("episodes")?,
        ep_ret: f64::from_bits(num("ep_ret_bits")?),
        ep_len: num("ep_len")?,
        obs,
    })
}

/// Train `agent` on `env` (evaluating on `eval_env`), writing metrics and checkpoints to `out`.
/// With `resume`, continue from that checkpoint (written by the same configuration).
#[allow(clippy::too_many_arguments)]
pub fn train_dqn<E, C>(
    agent: &mut Dqn,
    env: &mut E,
    eval_env: &mut E,
    run: &RunConfig,
    out: &Path,
    resume: Option<&Path>,
    callback: &mut C,
) -> Result<DqnRunSummary, TrainError>
where
    E: Env<Obs = Vec<f32>, Action = usize>,
    C: Callback + ?Sized,
{
    let t0 = Instant::now();
    let fingerprint = format!(
        "{}|{}|{}|{}",
        serde_json::to_string(&agent.cfg).unwrap_or_default(),
        serde_json::to_string(run).unwrap_or_default().replace("\"progress\":true", "\"progress\":false"),
        agent.obs_dim(),
        agent.n_actions()
    );
    let ckpt_path = out.join("checkpoint.bin");
    let mut hist = agent.history();
    let (mut st, mut metrics) = match resume {
        Some(p) => {
            let st = load_checkpoint(p, agent, env, &mut hist, &fingerprint)?;
            let m = MetricsWriter::open_resumed(out, st.global_step)?;
            (st, m)
        }
        None => {
            let obs = env.reset(Some(run.seed));
            hist.reset(&obs);
            (
                LoopState { global_step: 0, episodes: 0, ep_ret: 0.0, ep_len: 0, obs },
                MetricsWriter::open(out)?,
            )
        }
    };
    let eps = agent.cfg.epsilon_schedule(run.total_steps);
    let cfg = agent.cfg.clone();
    let bar = if run.progress {
        let b = indicatif::ProgressBar::new(run.total_steps);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} steps {per_sec} eta {eta} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_position(st.global_step);
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let (mut sps_t, mut sps_step) = (Instant::now(), st.global_step);
    let mut stopped = false;
    let mut input = Vec::new();
    // The gradient-step count at the last hard target copy made by this loop: the online network
    // only changes in training bursts, so the copies in between would copy the same weights.
    let mut synced_at: Option<u64> = None;
    while st.global_step < run.total_steps {
        let e = eps.value(st.global_step);
        let action = if st.global_step < cfg.learning_starts {
            agent.random_action()
        } else {
            hist.window_into(&mut input);
            agent.act(&input, e)?
        };
        let s = env.step(action)?;
        st.global_step += 1;
        let gs = st.global_step;
        let done = s.done();
        agent.remember(&st.obs, action, s.reward, &s.obs, s.terminated, done)?;
        st.ep_ret += s.reward;
        st.ep_len += 1;
        let mut info =
            StepInfo { global_step: gs, episodes: st.episodes, episode_end: None, td_loss: None, eval: None };
        if done {
            metrics.log(gs, "charts/episodic_return", st.ep_ret)?;
            metrics.log(gs, "charts/episodic_length", st.ep_len as f64)?;
            info.episode_end = Some((st.ep_ret, st.ep_len));
            st.episodes += 1;
            info.episodes = st.episodes;
            bar.set_message(format!("ep {} return {:.1}", st.episodes, st.ep_ret));
            st.ep_ret = 0.0;
            st.ep_len = 0;
            st.obs = env.reset(None);
            hist.reset(&st.obs);
        } else {
            st.obs = s.obs;
            hist.push(&st.obs);
        }
        if gs % cfg.target_update_interval == 0 {
            let hard = cfg.tau >= 1.0;
            if !(hard && synced_at == Some(agent.n_updates)) {
                agent.update_target()?;
                synced_at = hard.then_some(agent.n_updates);
            }
        }
        if gs % cfg.train_freq == 0 && gs > cfg.learning_starts && cfg.gradient_steps > 0 {
            let b = agent.train_burst(cfg.gradient_steps)?;
            metrics.log(gs, "losses/td_loss", b.loss)?;
            metrics.log(gs, "losses/q_values", b.q_mean)?;
            metrics.log(gs, "charts/epsilon", eps.value(gs))?;
            info.td_loss = Some(b.loss);
        }
        if run.eval_every > 0 && gs % run.eval_every == 0 {
            let (m, sd) = evaluate_greedy(agent, eval_env, run.eval_episodes, run.seed)?;
            metrics.log(gs, "eval/mean_return", m)?;
            metrics.log(gs, "eval/std_return", sd)?;
            info.eval = Some((m, sd));
        }
        if run.sps_every > 0 && gs % run.sps_every == 0 {
            let dt = sps_t.elapsed().as_secs_f64().max(1e-9);
            metrics.log_timing(gs, "charts/SPS", (gs - sps_step) as f64 / dt)?;
            (sps_t, sps_step) = (Instant::now(), gs);
        }
        if run.checkpoint_every > 0 && gs % run.checkpoint_every == 0 {
            metrics.flush()?;
            save_checkpoint(&ckpt_path, agent, env, &st, &hist, &fingerprint)?;
        }
        if gs % 256 == 0 {
            bar.set_position(gs);
        }
        if callback.on_step(&info) == Control::Stop {
            stopped = true;
            break;
        }
    }
    bar.finish_and_clear();
    let (m, sd) = if stopped || run.final_eval_episodes == 0 {
        (f64::NAN, f64::NAN)
    } else {
        let r = evaluate_greedy(agent, eval_env, run.final_eval_episodes, run.seed.wrapping_add(1))?;
        metrics.log(st.global_step, "eval/final_mean_return", r.0)?;
        metrics.log(st.global_step, "eval/final_std_return", r.1)?;
        r
    };
    metrics.flush()?;
    Ok(DqnRunSummary {
        steps: st.global_step,
        episodes: st.episodes,
        updates: agent.n_updates,
        wall_s: t0.elapsed().as_secs_f64(),
        eval_mean_return: m,
        eval_std_return: sd,
        eval_episodes: if stopped { 0 } else { run.final_eval_episodes },
        stopped,
    })
}

// ---------------------------------------------------------------------------------------------
// `cargo xtask train`

/// `--env`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EnvName {
    Cartpole,
    Gridworld,
}

/// `--algo`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algo {
    QLearning,
    Sarsa,
    Dqn,
    DoubleDqn,
    DuelingDqn,
}

impl std::str::FromStr for EnvName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "cartpole" => Ok(EnvName::Cartpole),
            "gridworld" => Ok(EnvName::Gridworld),
            _ => Err(format!("unknown env `{s}`: expected cartpole or gridworld")),
        }
    }
}

impl std::str::FromStr for Algo {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "q_learning" => Ok(Algo::QLearning),
            "sarsa" => Ok(Algo::Sarsa),
            "dqn" => Ok(Algo::Dqn),
            "double_dqn" => Ok(Algo::DoubleDqn),
            "dueling_dqn" => Ok(Algo::DuelingDqn),
            _ => {
                Err(format!("unknown algo `{s}`: expected q_learning, sarsa, dqn, double_dqn or dueling_dqn"))
            }
        }
    }
}

impl EnvName {
    pub fn as_str(&self) -> &'static str {
        match self {
            EnvName::Cartpole => "cartpole",
            EnvName::Gridworld => "gridworld",
        }
    }
}

impl Algo {
    pub fn as_str(&self) -> &'static str {
        match self {
            Algo::QLearning => "q_learning",
            Algo::Sarsa => "sarsa",
            Algo::Dqn => "dqn",
            Algo::DoubleDqn => "double_dqn",
            Algo::DuelingDqn => "dueling_dqn",
        }
    }
}

/// One training run, loadable from TOML (every field optional). With no file, `dqn` is RL-Zoo's
/// CartPole-v1 DQN (see [`DqnConfig`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    pub env: EnvName,
    pub algo: Algo,
    pub seed: u64,
    /// Environment steps of training.
    pub steps: u64,
    pub dqn: DqnConfig,
    pub q_learning: QLearningConfig,
    pub sarsa: SarsaConfig,
    /// The grid world (`--env gridworld`).
    pub grid: GridConfig,
    /// Episode limit on the grid world (a truncation).
    pub grid_max_steps: usize,
    /// Bins per CartPole observation component for the tabular agents, over ±(2.4, 3, 0.21, 3.5).
    pub cartpole_bins: [usize; 4],
    /// Episodes of the final greedy evaluation.
    pub eval_episodes: usize,
    /// Periodic greedy evaluation (DQN), every this many steps; 0 = none.
    pub eval_every: u64,
    /// Checkpoint every this many steps (DQN); 0 = none.
    pub checkpoint_every: u64,
    pub progress: bool,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            env: EnvName::Cartpole,
            algo: Algo::Dqn,
            seed: 0,
            steps: 50_000,
            dqn: DqnConfig::default(),
            q_learning: QLearningConfig::default(),
            sarsa: SarsaConfig::default(),
            grid: GridConfig::brabo(),
            grid_max_steps: 300,
            cartpole_bins: [3, 3, 12, 12],
            eval_episodes: 20,
            eval_every: 0,
            checkpoint_every: 0,
            progress: true,
        }
    }
}

impl TrainConfig {
    /// Parse TOML text (`origin` names the source in errors).
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, TrainError> {
        toml::from_str(text).map_err(|e| TrainError::Config(format!("{origin}: {e}")))
    }
    /// Read a TOML file.
    pub fn load(path: &Path) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).map_err(io_err(path))?;
        Self::from_toml(&text, &path.display().to_string())
    }
}

/// `summary.json` of one run (INTERFACES.md keys, plus a few more).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainSummary {
    pub env: String,
    pub algo: String,
    pub seed: u64,
    pub steps: u64,
    pub wall_s: f64,
    pub steps_per_s: f64,
    pub eval_mean_return: f64,
    pub eval_std_return: f64,
    pub eval_episodes: usize,
    pub episodes: u64,
    pub updates: u64,
}

fn cartpole_bins(b: [usize; 4]) -> Result<UniformBins, TrainError> {
    UniformBins::new(vec![-2.4, -3.0, -0.21, -3.5], vec![2.4, 3.0, 0.21, 3.5], b.to_vec())
        .map_err(|e| TrainError::Config(format!("cartpole_bins: {e}")))
}

/// Tabular training until `steps` env steps, then a greedy evaluation.
fn run_tabular<E, D>(
    cfg: &TrainConfig,
    env: &mut E,
    disc: &D,
    metrics: &mut MetricsWriter,
) -> Result<(u64, u64, f64, f64), TrainError>
where
    E: Env<Action = usize>,
    D: Discretiser<E::Obs>,
{
    let n_actions = env
        .action_space()
        .n()
        .ok_or_else(|| TrainError::Config("tabular agents need Discrete actions".into()))?;
    enum Agent {
        Q(Box<QLearning>),
        S(Box<Sarsa>),
    }
    let mut agent = match cfg.algo {
        Algo::QLearning => Agent::Q(Box::new(QLearning::new(
            disc.n_states(),
            n_actions,
            QLearningConfig { seed: cfg.seed, ..cfg.q_learning.clone() },
        ))),
        _ => Agent::S(Box::new(Sarsa::new(
            disc.n_states(),
            n_actions,
            SarsaConfig { seed: cfg.seed, ..cfg.sarsa.clone() },
        ))),
    };
    let mut steps = 0;
    let mut episodes = 0;
    while steps < cfg.steps {
        let st = match &mut agent {
            Agent::Q(a) => a.train_episode(env, disc)?,
            Agent::S(a) => a.train_episode(env, disc)?,
        };
        steps += st.steps;
        episodes += 1;
        metrics.log(steps, "charts/episodic_return", st.ret)?;
        metrics.log(steps, "charts/episodic_length", st.steps as f64)?;
    }
    let q = match &agent {
        Agent::Q(a) => a.q().clone(),
        Agent::S(a) => a.q().clone(),
    };
    let mut rets = Vec::new();
    for k in 0..cfg.eval_episodes {
        let (_, r, _) =
            greedy_rollout(env, disc, &q, Some(derive_seed(cfg.seed, 10_000 + k as u64)), 100_000)?;
        rets.push(r);
    }
    let (m, s) = mean_std(&rets);
    Ok((steps, episodes, m, s))
}

/// Run one training as `cargo xtask train` does: writes `summary.json`, `config.json`, the metrics
/// files and (if enabled) `checkpoint.bin` into `out`.
pub fn run_training(cfg: &TrainConfig, out: &Path) -> Result<TrainSummary, TrainError> {
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let t0 = Instant::now();
    let config_json = serde_json::to_vec_pretty(cfg).map_err(|e| TrainError::Config(e.to_string()))?;
    checkpoint::write_atomic(&out.join("config.json"), &config_json)?;
    let mut dqn_cfg = cfg.dqn.clone();
    match cfg.algo {
        Algo::DoubleDqn => dqn_cfg.double = true,
        Algo::DuelingDqn => dqn_cfg.dueling = true,
        _ => {}
    }
    let run = RunConfig {
        total_steps: cfg.steps,
        seed: cfg.seed,
        eval_every: cfg.eval_every,
        final_eval_episodes: cfg.eval_episodes,
        checkpoint_every: cfg.checkpoint_every,
        progress: cfg.progress,
        ..RunConfig::default()
    };
    let (steps, episodes, updates, m, s) = match (cfg.env, cfg.algo) {
        (EnvName::Cartpole, Algo::QLearning | Algo::Sarsa) => {
            let mut metrics = MetricsWriter::open(out)?;
            let r = run_tabular(cfg, &mut CartPole::v1(), &cartpole_bins(cfg.cartpole_bins)?, &mut metrics)?;
            metrics.flush()?;
            (r.0, r.1, 0, r.2, r.3)
        }
        (EnvName::Gridworld, Algo::QLearning | Algo::Sarsa) => {
            let g = GridWorld::new(cfg.grid.clone()).map_err(|e| TrainError::Config(format!("grid: {e}")))?;
            let mut env = TimeLimit::new(g, cfg.grid_max_steps);
            let n = env.inner().n_states();
            let mut metrics = MetricsWriter::open(out)?;
            let r = run_tabular(cfg, &mut env, &Identity { n }, &mut metrics)?;
            metrics.flush()?;
            (r.0, r.1, 0, r.2, r.3)
        }
        (EnvName::Cartpole, _) => {
            let (mut env, mut eval) = (CartPole::v1(), CartPole::v1());
            let mut agent = Dqn::new(4, 2, dqn_cfg, cfg.seed)?;
            let r = train_dqn(&mut agent, &mut env, &mut eval, &run, out, None, &mut NoCallback)?;
            (r.steps, r.episodes, r.updates, r.eval_mean_return, r.eval_std_return)
        }
        (EnvName::Gridworld, _) => {
            let make = || -> Result<_, TrainError> {
                let g =
                    GridWorld::new(cfg.grid.clone()).map_err(|e| TrainError::Config(format!("grid: {e}")))?;
                Ok(DiscreteObs::new(TimeLimit::new(g, cfg.grid_max_steps), DiscreteEncoding::OneHot)?)
            };
            let (mut env, mut eval) = (make()?, make()?);
            let obs_dim = match env.observation_space() {
                Space::Box { low, .. } => low.len(),
                Space::Discrete(_) => 1,
            };
            let mut agent = Dqn::new(obs_dim, 4, dqn_cfg, cfg.seed)?;
            let r = train_dqn(&mut agent, &mut env, &mut eval, &run, out, None, &mut NoCallback)?;
            (r.steps, r.episodes, r.updates, r.eval_mean_return, r.eval_std_return)
        }
    };
    let wall_s = t0.elapsed().as_secs_f64();
    let summary = TrainSummary {
        env: cfg.env.as_str().into(),
        algo: cfg.algo.as_str().into(),
        seed: cfg.seed,
        steps,
        wall_s,
        steps_per_s: steps as f64 / wall_s.max(1e-9),
        eval_mean_return: m,
        eval_std_return: s,
        eval_episodes: cfg.eval_episodes,
        episodes,
        updates,
    };
    let text = serde_json::to_vec_pretty(&summary).map_err(|e| TrainError::Config(e.to_string()))?;
    checkpoint::write_atomic(&out.join("summary.json"), &text)?;
    Ok(summary)
}
