//! Callbacks of [`crate::train::train`]: metrics files, periodic evaluation, loss bins,
//! checkpoints, a progress bar, and a stop.
//!
//! Metrics use CleanRL's names and are keyed by the global environment step: `metrics.jsonl`
//! (`{"step": N, "name": "...", "value": V}` per line) and `metrics.csv` (`step,name,value`) hold
//! everything deterministic (`charts/episodic_return`, `charts/episodic_length`, `charts/epsilon`,
//! `losses/td_loss`, `losses/q_values`, `eval/mean_return`, `eval/std_return`); wall-clock figures
//! (`charts/SPS`) go to `timing.csv` so that two runs with the same seed give identical metrics files.
//!
//! A checkpoint ([`Checkpointer`], [`save_run`], [`load_run`]) holds the agent's sections
//! ([`Agent::save`]: weights, optimiser, replay, random streams, counters), the environment's
//! snapshot, the loop's counters and the current observation; resuming from it into the same
//! output folder ([`MetricsWriter::open_resumed`]) truncates the metrics files to the checkpoint's
//! step and continues, giving the same files and weights as a run that was never interrupted.

use crate::agent::{Agent, TrainStats, Transition};
use crate::checkpoint::{self, CheckpointError, Sections};
use crate::env::Env;
use crate::train::{Callback, Control, Counters, Ctx, EpisodeEnd, Resume, RunSummary, TrainError, evaluate};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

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

/// Keep the lines of a metrics file whose step is <= `step` (the header too). A torn last line
/// (no newline: the process was killed while writing it) is dropped.
fn truncate_after(path: &Path, step: u64, csv: bool) -> Result<(), TrainError> {
    if !path.exists() {
        return Ok(());
    }
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let mut out = String::new();
    for (i, line) in text.split_inclusive('\n').enumerate() {
        let Some(line) = line.strip_suffix('\n') else { continue };
        let s = if csv {
            if i == 0 {
                out.push_str(line);
                out.push('\n');
                continue;
            }
            let f: Vec<&str> = line.split(',').collect();
            (f.len() == 3).then(|| f[0].parse::<u64>().ok()).flatten()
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
    /// Start the files afresh in `dir` (whatever they held is dropped).
    pub fn create(dir: &Path) -> Result<Self, TrainError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        for f in ["metrics.jsonl", "metrics.csv", "timing.csv"] {
            let p = dir.join(f);
            if p.exists() {
                std::fs::remove_file(&p).map_err(io_err(&p))?;
            }
        }
        Self::open(dir)
    }
    /// Drop rows after `step` (for resuming) and open. Call it only after the checkpoint of `step`
    /// was read and validated ([`resume_run`] does both in that order).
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

/// A greedy evaluation every `every` steps on its own environment, seeded from `seed`.
pub struct EvalEvery<E> {
    pub env: E,
    pub every: u64,
    pub episodes: usize,
    pub seed: u64,
}

/// Writes the metrics files: finished episodes, training rounds (`losses/*`, `charts/epsilon`),
/// periodic evaluations (`eval/*`), `charts/SPS` every `sps_every` steps; flushes every
/// `flush_every` steps (put it before a [`Checkpointer`] with the same period).
pub struct Recorder<E> {
    pub metrics: MetricsWriter,
    pub eval: Option<EvalEvery<E>>,
    pub sps_every: u64,
    pub flush_every: u64,
    sps: (Instant, u64),
}

impl<E> Recorder<E> {
    /// `start_step` is 0, or the step a resumed run continues from.
    pub fn new(metrics: MetricsWriter, eval: Option<EvalEvery<E>>, start_step: u64) -> Self {
        Recorder { metrics, eval, sps_every: 1000, flush_every: 0, sps: (Instant::now(), start_step) }
    }
}

impl<E: Env<Action = usize>> Callback<E::Obs> for Recorder<E> {
    fn on_episode_end(&mut self, cx: &mut Ctx<'_, E::Obs>, ep: &EpisodeEnd) -> Result<(), TrainError> {
        if !ep.budget_cut {
            let gs = cx.counters.global_step;
            self.metrics.log(gs, "charts/episodic_return", ep.ret)?;
            self.metrics.log(gs, "charts/episodic_length", ep.len as f64)?;
        }
        Ok(())
    }
    fn on_train(
        &mut self,
        cx: &mut Ctx<'_, E::Obs>,
        t: &Transition<'_, E::Obs>,
        stats: &TrainStats,
    ) -> Result<(), TrainError> {
        let gs = cx.counters.global_step;
        self.metrics.log(gs, "losses/td_loss", stats.loss)?;
        self.metrics.log(gs, "losses/q_values", stats.q_mean)?;
        self.metrics.log(gs, "charts/epsilon", t.explore)
    }
    fn on_step(
        &mut self,
        cx: &mut Ctx<'_, E::Obs>,
        _t: &Transition<'_, E::Obs>,
    ) -> Result<Control, TrainError> {
        let gs = cx.counters.global_step;
        if let Some(ev) = &mut self.eval
            && ev.every > 0
            && gs.is_multiple_of(ev.every)
        {
            let (m, sd) = evaluate(&mut *cx.agent, &mut ev.env, ev.episodes, ev.seed)?.mean_std();
            self.metrics.log(gs, "eval/mean_return", m)?;
            self.metrics.log(gs, "eval/std_return", sd)?;
        }
        if self.sps_every > 0 && gs.is_multiple_of(self.sps_every) {
            let dt = self.sps.0.elapsed().as_secs_f64().max(1e-9);
            self.metrics.log_timing(gs, "charts/SPS", (gs - self.sps.1) as f64 / dt)?;
            self.sps = (Instant::now(), gs);
        }
        if self.flush_every > 0 && gs.is_multiple_of(self.flush_every) {
            self.metrics.flush()?;
        }
        Ok(Control::Continue)
    }
    fn on_run_end(&mut self, _cx: &mut Ctx<'_, E::Obs>, _s: &RunSummary) -> Result<(), TrainError> {
        self.metrics.flush()
    }
}

/// One closed bin of [`LossBins`]: the mean TD loss and mean Q over the gradient steps of the bin
/// ending at environment step `step` (the row the studies store and plot).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LossRow {
    pub step: u64,
    pub td_loss: f64,
    pub q_mean: f64,
}

/// Mean TD loss and Q over bins of `every` environment steps (a bin closes at a multiple of
/// `every` and at the end of the run, if it holds any gradient step).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LossBins {
    pub every: u64,
    /// `(end step, mean loss, mean Q)` per closed bin.
    pub rows: Vec<(u64, f64, f64)>,
    sum: (f64, f64, u64),
}

impl LossBins {
    pub fn new(every: u64) -> Self {
        LossBins { every, ..Default::default() }
    }
    /// The closed bins as rows.
    pub fn to_rows(&self) -> Vec<LossRow> {
        self.rows.iter().map(|&(step, td_loss, q_mean)| LossRow { step, td_loss, q_mean }).collect()
    }
    fn close(&mut self, step: u64) {
        let (l, q, n) = self.sum;
        if n > 0 {
            self.rows.push((step, l / n as f64, q / n as f64));
            self.sum = (0.0, 0.0, 0);
        }
    }
}

impl<O> Callback<O> for LossBins {
    fn on_train(
        &mut self,
        _cx: &mut Ctx<'_, O>,
        _t: &Transition<'_, O>,
        s: &TrainStats,
    ) -> Result<(), TrainError> {
        // a burst's means weighted by its steps: exact for one gradient step per round
        let n = s.gradient_steps;
        self.sum.0 += s.loss * n as f64;
        self.sum.1 += s.q_mean * n as f64;
        self.sum.2 += n;
        Ok(())
    }
    fn on_step(&mut self, cx: &mut Ctx<'_, O>, _t: &Transition<'_, O>) -> Result<Control, TrainError> {
        let gs = cx.counters.global_step;
        if self.every > 0 && gs.is_multiple_of(self.every) {
            self.close(gs);
        }
        Ok(Control::Continue)
    }
    fn on_run_end(&mut self, _cx: &mut Ctx<'_, O>, s: &RunSummary) -> Result<(), TrainError> {
        self.close(s.steps);
        Ok(())
    }
}

/// An observation as checkpoint bytes.
pub trait ObsBytes: Sized {
    fn to_bytes(&self) -> Vec<u8>;
    fn from_bytes(b: &[u8]) -> Option<Self>;
}

impl ObsBytes for Vec<f32> {
    fn to_bytes(&self) -> Vec<u8> {
        checkpoint::f32_bytes(self)
    }
    fn from_bytes(b: &[u8]) -> Option<Self> {
        checkpoint::bytes_f32(b)
    }
}

impl ObsBytes for usize {
    fn to_bytes(&self) -> Vec<u8> {
        (*self as u64).to_le_bytes().to_vec()
    }
    fn from_bytes(b: &[u8]) -> Option<Self> {
        Some(u64::from_le_bytes(b.try_into().ok()?) as usize)
    }
}

/// Write a checkpoint of a run: the agent, the environment's snapshot, the counters and the
/// current observation, with a `fingerprint` of the configuration that [`load_run`] checks.
pub fn save_run<O: ObsBytes + Clone>(
    path: &Path,
    agent: &dyn Agent<O>,
    env: &dyn Env<Obs = O, Action = usize>,
    counters: &Counters,
    obs: &O,
    fingerprint: &str,
) -> Result<(), TrainError> {
    save_run_with(path, agent, env, counters, obs, fingerprint, Sections::default())
}

/// [`save_run`] with `extra` sections of the caller's beside the run's (e.g. the state of its
/// callbacks, read back by [`load_run_with`]). Their names must start with `extra.`, so that they
/// cannot overwrite the run's own sections.
pub fn save_run_with<O: ObsBytes + Clone>(
    path: &Path,
    agent: &dyn Agent<O>,
    env: &dyn Env<Obs = O, Action = usize>,
    counters: &Counters,
    obs: &O,
    fingerprint: &str,
    extra: Sections,
) -> Result<(), TrainError> {
    if let Some(name) = extra.map.keys().find(|k| !k.starts_with("extra.")) {
        return Err(TrainError::Config(format!(
            "checkpoint section `{name}`: a caller's section must be named `extra.*`"
        )));
    }
    let mut s = extra;
    let meta = serde_json::json!({
        "version": 2,
        "fingerprint": fingerprint,
        "global_step": counters.global_step,
        "episodes": counters.episodes,
        "ep_ret_bits": counters.ep_return.to_bits(),
        "ep_len": counters.ep_len,
    });
    s.put("meta", meta.to_string().into_bytes());
    agent.save(&mut s)?;
    let snap = env.snapshot().ok_or_else(|| {
        TrainError::Config("checkpoints are enabled but the environment does not support snapshots".into())
    })?;
    s.put("env", snap);
    s.put("obs", obs.to_bytes());
    s.write(path)?;
    Ok(())
}

/// Read a [`save_run`] checkpoint into `agent` and `env`; returns where to resume.
pub fn load_run<E>(
    path: &Path,
    agent: &mut dyn Agent<E::Obs>,
    env: &mut E,
    fingerprint: &str,
) -> Result<Resume<E::Obs>, TrainError>
where
    E: Env<Action = usize>,
    E::Obs: ObsBytes,
{
    load_run_with(path, agent, env, fingerprint).map(|(r, _)| r)
}

/// [`load_run`] of a [`save_run_with`] checkpoint: also returns its `extra.*` sections.
pub fn load_run_with<E>(
    path: &Path,
    agent: &mut dyn Agent<E::Obs>,
    env: &mut E,
    fingerprint: &str,
) -> Result<(Resume<E::Obs>, Sections), TrainError>
where
    E: Env<Action = usize>,
    E::Obs: ObsBytes,
{
    let mut s = Sections::read(path)?;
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
    let counters = Counters {
        global_step: num("global_step")?,
        episodes: num("episodes")?,
        ep_return: f64::from_bits(num("ep_ret_bits")?),
        ep_len: num("ep_len")?,
    };
    agent.load(&s, path)?;
    env.restore(s.get(path, "env")?)?;
    let obs = E::Obs::from_bytes(s.get(path, "obs")?).ok_or_else(|| bad("obs".into()))?;
    s.map.retain(|k, _| k.starts_with("extra."));
    Ok((Resume { counters, obs }, s))
}

/// Resume a run into `dir`: read and validate the checkpoint at `path` into `agent` and `env`
/// ([`load_run`]), and only then truncate the metrics files in `dir` to its step and open them.
/// A checkpoint that does not load leaves the metrics files untouched.
pub fn resume_run<E>(
    path: &Path,
    dir: &Path,
    agent: &mut dyn Agent<E::Obs>,
    env: &mut E,
    fingerprint: &str,
) -> Result<(Resume<E::Obs>, MetricsWriter), TrainError>
where
    E: Env<Action = usize>,
    E::Obs: ObsBytes,
{
    let r = load_run(path, agent, env, fingerprint)?;
    let m = MetricsWriter::open_resumed(dir, r.counters.global_step)?;
    Ok((r, m))
}

/// Saves a checkpoint to `path` every `every` steps.
pub struct Checkpointer {
    pub path: PathBuf,
    pub every: u64,
    pub fingerprint: String,
}

impl<O: ObsBytes + Clone> Callback<O> for Checkpointer {
    fn on_step(&mut self, cx: &mut Ctx<'_, O>, _t: &Transition<'_, O>) -> Result<Control, TrainError> {
        let gs = cx.counters.global_step;
        if self.every > 0 && gs.is_multiple_of(self.every) {
            save_run(&self.path, &*cx.agent, cx.env, &cx.counters, cx.obs, &self.fingerprint)?;
        }
        Ok(Control::Continue)
    }
}

/// An `indicatif` progress bar over environment steps, showing the last episode's return.
pub struct ProgressBar {
    bar: indicatif::ProgressBar,
}

impl ProgressBar {
    /// A bar of `total` steps starting at `start`; hidden when `show` is false.
    pub fn new(total: u64, start: u64, show: bool) -> Self {
        let bar = if show {
            let b = indicatif::ProgressBar::new(total);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} steps {per_sec} eta {eta} {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b.set_position(start);
            b
        } else {
            indicatif::ProgressBar::hidden()
        };
        ProgressBar { bar }
    }
}

impl<O> Callback<O> for ProgressBar {
    fn on_episode_end(&mut self, cx: &mut Ctx<'_, O>, ep: &EpisodeEnd) -> Result<(), TrainError> {
        self.bar.set_message(format!("ep {} return {:.1}", cx.counters.episodes, ep.ret));
        Ok(())
    }
    fn on_step(&mut self, cx: &mut Ctx<'_, O>, _t: &Transition<'_, O>) -> Result<Control, TrainError> {
        if cx.counters.global_step.is_multiple_of(256) {
            self.bar.set_position(cx.counters.global_step);
        }
        Ok(Control::Continue)
    }
    fn on_run_end(&mut self, _cx: &mut Ctx<'_, O>, _s: &RunSummary) -> Result<(), TrainError> {
        self.bar.finish_and_clear();
        Ok(())
    }
}

/// Stops the run after a given global step (to simulate an interruption).
pub struct StopAt(pub u64);

impl<O> Callback<O> for StopAt {
    fn on_step(&mut self, cx: &mut Ctx<'_, O>, _t: &Transition<'_, O>) -> Result<Control, TrainError> {
        Ok(if cx.counters.global_step >= self.0 { Control::Stop } else { Control::Continue })
    }
}
