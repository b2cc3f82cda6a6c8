//! Checkpoints inside a study job, so that a job longer than a sitting (a `--full` UAV learner
//! trains for hours) survives being stopped and continues where it was.
//!
//! A job trains through [`train_job`] instead of [`rl_core::train::train`]. Its callbacks that
//! hold results (episode rows, loss bins) implement [`PersistentCallback`]; the checkpoint
//! (`<job folder>/checkpoint.bin`, written atomically) holds the agent (weights, optimiser, replay,
//! random streams), the environment's snapshot, the loop's counters and observation, those
//! callbacks' states and the training time spent so far. A job started again with the same key
//! finds it and continues: the result is the one an uninterrupted job gives, bit for bit (only
//! the wall times differ). The job store removes the file once the job's result is saved.
//!
//! When checkpoints are written is not part of a result: every `every_s` seconds of training
//! (`--checkpoint-minutes`), and when the run is told to stop (`--stop-after-minutes`, SIGINT or
//! SIGTERM once [`stop_on_signals`] is on, or a step, for tests), after which the job ends with
//! [`Interrupted`] and is not marked complete.

use rl_core::agent::{Agent, TrainStats, Transition};
use rl_core::callbacks::{LossBins, ObsBytes, load_run_with, save_run_with};
use rl_core::checkpoint::Sections;
use rl_core::env::Env;
use rl_core::train::{Callback, Control, Ctx, EpisodeEnd, Plan, RunSummary, TrainError, train_from};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, LazyLock};
use std::time::Instant;

/// Set by the first SIGINT or SIGTERM once [`stop_on_signals`] is on: every running job writes
/// its checkpoint at its next step and stops, and no further job starts.
static STOP_SIGNAL: LazyLock<Arc<AtomicBool>> = LazyLock::new(|| Arc::new(AtomicBool::new(false)));

/// Whether the process was asked to stop ([`stop_on_signals`], [`request_stop`]).
pub fn stop_requested() -> bool {
    STOP_SIGNAL.load(Ordering::Relaxed)
}

/// Ask every running job of this process to write its checkpoint at its next step and stop, and
/// no further job to start (what a first SIGINT or SIGTERM does once [`stop_on_signals`] is on;
/// a sweep job whose worker pool is gone does it too). For the whole process: it is not undone.
pub fn request_stop() {
    STOP_SIGNAL.store(true, Ordering::Relaxed);
}

/// From now on the first SIGINT (Ctrl-C) or SIGTERM (a batch system's time limit, `kill`) does
/// not end the process: it sets the flag that makes every running job write its checkpoint and
/// stop (as `--stop-after-minutes` does), so a run loses no training; a second one ends the
/// process at once (exit status 130 or 143), as the signal would have. For the commands whose
/// jobs checkpoint mid-job (the runner turns it on for those only; elsewhere a first Ctrl-C would
/// do nothing). Calling it again changes nothing.
pub fn stop_on_signals() -> std::io::Result<()> {
    static ON: std::sync::OnceLock<std::io::Result<()>> = std::sync::OnceLock::new();
    let r = ON.get_or_init(|| {
        #[cfg(unix)]
        {
            use signal_hook::consts::{SIGINT, SIGTERM};
            use signal_hook::flag;
            for (sig, code) in [(SIGINT, 130), (SIGTERM, 143)] {
                // (in this order: the second signal finds the flag set by the first and exits)
                flag::register_conditional_shutdown(sig, code, Arc::clone(&STOP_SIGNAL))?;
                flag::register(sig, Arc::clone(&STOP_SIGNAL))?;
            }
        }
        Ok(())
    });
    match r {
        Ok(()) => Ok(()),
        Err(e) => Err(std::io::Error::new(e.kind(), e.to_string())),
    }
}

/// A callback whose state is part of a job's result and so goes into its checkpoints.
pub trait PersistentCallback<O>: Callback<O> {
    /// The state as bytes; a message says what could not be written.
    fn save_state(&self) -> Result<Vec<u8>, String>;
    /// Restore [`PersistentCallback::save_state`]'s bytes; a message says what is wrong.
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String>;
}

impl<O> PersistentCallback<O> for LossBins {
    fn save_state(&self) -> Result<Vec<u8>, String> {
        serde_json::to_vec(self).map_err(|e| format!("loss bins: {e}"))
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        *self = serde_json::from_slice(bytes).map_err(|e| format!("loss bins: {e}"))?;
        Ok(())
    }
}

/// When a job stops early.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopAt {
    /// At this wall-clock instant (the first step after it).
    Time(Instant),
    /// After this many environment steps of training (tests).
    Step(u64),
}

/// Where and how often a job checkpoints.
#[derive(Debug, Clone, PartialEq)]
pub struct JobCheckpoint {
    /// `<job folder>/checkpoint.bin`.
    pub path: PathBuf,
    /// What the checkpoint must belong to (the job's key hash): another job's file is refused.
    pub fingerprint: String,
    /// Seconds of training between checkpoints; 0 = only when stopping.
    pub every_s: f64,
    /// Stop early (with a checkpoint).
    pub stop: Option<StopAt>,
}

/// The file name of a job's checkpoint in its folder.
pub const CHECKPOINT: &str = "checkpoint.bin";

impl JobCheckpoint {
    /// The checkpoint of the job in `dir` with key hash `fingerprint`.
    pub fn in_dir(dir: &Path, fingerprint: &str, every_s: f64, stop: Option<StopAt>) -> Self {
        JobCheckpoint { path: dir.join(CHECKPOINT), fingerprint: fingerprint.to_string(), every_s, stop }
    }
}

/// A job stopped on request after writing its checkpoint; running it again continues it.
#[derive(Debug, thiserror::Error)]
#[error("stopped at training step {step} as asked; its checkpoint is {}: run the same command again to continue", path.display())]
pub struct Interrupted {
    pub step: u64,
    pub path: PathBuf,
}

/// What [`train_job`] reports besides the run's summary.
#[derive(Debug, Clone, PartialEq)]
pub struct Trained {
    pub summary: RunSummary,
    /// Training seconds of this process and of the earlier ones it continued.
    pub train_s: f64,
    /// Steps at which this job was continued from a checkpoint (empty: trained in one go).
    pub resumed_at: Vec<u64>,
}

const EXTRA_ELAPSED: &str = "extra.train_s";
const EXTRA_RESUMED: &str = "extra.resumed_at";

fn hook_section(name: &str) -> String {
    format!("extra.hook.{name}")
}

/// The job's callbacks behind one, which also writes the checkpoints.
struct Saving<'h, 'a, O> {
    hooks: &'h mut [(&'static str, &'a mut dyn PersistentCallback<O>)],
    ckpt: &'h JobCheckpoint,
    t0: Instant,
    last: Instant,
    earlier_s: f64,
    resumed_at: Vec<u64>,
    interrupted: Option<u64>,
}

/// One checkpoint written at a time in a process: writing one holds a second copy of the job's
/// replay for a moment, and parallel jobs reach their checkpoints together.
static WRITING: std::sync::Mutex<()> = std::sync::Mutex::new(());

impl<O: ObsBytes + Clone> Saving<'_, '_, O> {
    fn save(&mut self, cx: &Ctx<'_, O>) -> Result<(), TrainError> {
        let _one_at_a_time = WRITING.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        let mut extra = Sections::default();
        for (name, hook) in self.hooks.iter() {
            let state = hook.save_state().map_err(|e| {
                TrainError::Config(format!("checkpoint {}: callback `{name}`: {e}", self.ckpt.path.display()))
            })?;
            extra.put(&hook_section(name), state);
        }
        let train_s = self.earlier_s + self.t0.elapsed().as_secs_f64();
        extra.put(EXTRA_ELAPSED, train_s.to_bits().to_le_bytes().to_vec());
        extra.put(EXTRA_RESUMED, self.resumed_at.iter().flat_map(|s| s.to_le_bytes()).collect());
        save_run_with(
            &self.ckpt.path,
            &*cx.agent,
            cx.env,
            &cx.counters,
            cx.obs,
            &self.ckpt.fingerprint,
            extra,
        )?;
        let step = cx.counters.global_step;
        tracing::info!(
            "checkpoint {}: step {step}, {:.0} s of training, {:.0} steps/s",
            self.ckpt.path.display(),
            train_s,
            step as f64 / train_s.max(1e-9)
        );
        self.last = Instant::now();
        Ok(())
    }
}

impl<O: ObsBytes + Clone> Callback<O> for Saving<'_, '_, O> {
    fn on_episode_end(&mut self, cx: &mut Ctx<'_, O>, ep: &EpisodeEnd) -> Result<(), TrainError> {
        for (_, h) in self.hooks.iter_mut() {
            h.on_episode_end(cx, ep)?;
        }
        Ok(())
    }
    fn on_train(
        &mut self,
        cx: &mut Ctx<'_, O>,
        t: &Transition<'_, O>,
        s: &TrainStats,
    ) -> Result<(), TrainError> {
        for (_, h) in self.hooks.iter_mut() {
            h.on_train(cx, t, s)?;
        }
        Ok(())
    }
    fn on_step(&mut self, cx: &mut Ctx<'_, O>, t: &Transition<'_, O>) -> Result<Control, TrainError> {
        let mut control = Control::Continue;
        for (_, h) in self.hooks.iter_mut() {
            if h.on_step(cx, t)? == Control::Stop {
                control = Control::Stop;
            }
        }
        let step = cx.counters.global_step;
        let signalled = stop_requested();
        let stop = signalled
            || match self.ckpt.stop {
                Some(StopAt::Step(s)) => step >= s,
                Some(StopAt::Time(t)) => Instant::now() >= t,
                None => false,
            };
        if signalled {
            tracing::warn!(
                "asked to stop (SIGINT, SIGTERM, or the sweep's worker pool gone): writing {} at step {step}; a second signal quits at once, losing it",
                self.ckpt.path.display()
            );
        }
        let due = self.ckpt.every_s > 0.0 && self.last.elapsed().as_secs_f64() >= self.ckpt.every_s;
        if stop || due {
            self.save(cx)?;
        }
        if stop {
            self.interrupted = Some(step);
            control = Control::Stop;
        }
        Ok(control)
    }
    fn on_run_end(&mut self, cx: &mut Ctx<'_, O>, summary: &RunSummary) -> Result<(), TrainError> {
        // an interrupted run's bins stay open: the continued run closes them
        if self.interrupted.is_none() {
            for (_, h) in self.hooks.iter_mut() {
                h.on_run_end(cx, summary)?;
            }
        }
        Ok(())
    }
}

/// Train like [`rl_core::train::train`] with the job's `hooks`, continuing from the job's
/// checkpoint when there is one (a checkpoint of another configuration is an error, never
/// silently replaced) and writing checkpoints as `ckpt` asks; a continued job adds the steps it
/// skips to `progress` (its hooks count the rest). Returns [`Interrupted`] (inside the
/// error) when the job stopped early on request.
pub fn train_job<E>(
    agent: &mut dyn Agent<E::Obs>,
    env: &mut E,
    plan: &Plan,
    hooks: &mut [(&'static str, &mut dyn PersistentCallback<E::Obs>)],
    ckpt: &JobCheckpoint,
    progress: &AtomicU64,
) -> anyhow::Result<Trained>
where
    E: Env<Action = usize>,
    E::Obs: ObsBytes + Clone,
{
    use anyhow::Context;
    let t0 = Instant::now();
    if let Some(StopAt::Time(t)) = ckpt.stop
        && t0 >= t
    {
        // a job the pool reaches after the stop time does not start (nor write a checkpoint)
        anyhow::bail!(
            "not started: the run's stop time (--stop-after-minutes) had passed; run the same command again to continue"
        );
    }
    if stop_requested() {
        anyhow::bail!(
            "not started: the run was asked to stop (SIGINT, SIGTERM, or the sweep's worker pool gone); run the same command again to continue"
        );
    }
    let mut earlier_s = 0.0;
    let mut resumed_at = Vec::new();
    let resume = if ckpt.path.exists() {
        let (r, extra) = load_run_with(&ckpt.path, agent, env, &ckpt.fingerprint)
            .with_context(|| format!("continuing the job from {}", ckpt.path.display()))?;
        let bad = |what: &str| anyhow::anyhow!("{}: section {what} is malformed", ckpt.path.display());
        for (name, hook) in hooks.iter_mut() {
            let sec = hook_section(name);
            let b = extra.get(&ckpt.path, &sec)?;
            hook.load_state(b).map_err(|e| anyhow::anyhow!("{}: {sec}: {e}", ckpt.path.display()))?;
        }
        let e = extra.get(&ckpt.path, EXTRA_ELAPSED)?;
        earlier_s = f64::from_bits(u64::from_le_bytes(e.try_into().map_err(|_| bad(EXTRA_ELAPSED))?));
        let r_at = extra.get(&ckpt.path, EXTRA_RESUMED)?;
        if !r_at.len().is_multiple_of(8) {
            return Err(bad(EXTRA_RESUMED));
        }
        resumed_at =
            r_at.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().unwrap_or_default())).collect();
        resumed_at.push(r.counters.global_step);
        tracing::info!(
            "continuing {} at step {} after {earlier_s:.0} s of training",
            ckpt.path.display(),
            r.counters.global_step
        );
        progress.fetch_add(r.counters.global_step, Ordering::Relaxed);
        Some(r)
    } else {
        None
    };
    let mut saving = Saving { hooks, ckpt, t0, last: t0, earlier_s, resumed_at, interrupted: None };
    let summary = train_from(agent, env, plan, &mut [&mut saving], resume)?;
    if let Some(step) = saving.interrupted {
        return Err(Interrupted { step, path: ckpt.path.clone() }.into());
    }
    Ok(Trained { summary, train_s: earlier_s + t0.elapsed().as_secs_f64(), resumed_at: saving.resumed_at })
}
