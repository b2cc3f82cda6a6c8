//! An environment checker in the spirit of Gymnasium's `check_env`; every env of the workspace runs it.
//!
//! [`check_env`] builds fresh environments with a closure and verifies: the spaces are well formed;
//! a step before the first reset is refused; every observation lies in the observation space and every
//! reward is finite; the same seed gives the same episode (also on a second, fresh instance); a
//! finished episode refuses further steps and `reset` starts a new valid one; an action outside the
//! action space is reported as [`EnvError::BadAction`].

use crate::env::{Env, EnvError};
use crate::space::Space;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Debug;

/// Observations that can say whether they lie in a [`Space`].
pub trait InSpace {
    fn in_space(&self, space: &Space) -> bool;
}

impl InSpace for usize {
    fn in_space(&self, space: &Space) -> bool {
        space.contains_discrete(*self)
    }
}

impl InSpace for Vec<f32> {
    fn in_space(&self, space: &Space) -> bool {
        space.contains_f32(self)
    }
}

/// Actions the checker can draw from a space, and one it can build outside of it.
pub trait SampleAction: Sized {
    /// A uniformly random action of `space`, or `None` if this type cannot represent it.
    fn sample<R: Rng + ?Sized>(space: &Space, rng: &mut R) -> Option<Self>;
    /// An action outside `space`, if one exists.
    fn invalid(space: &Space) -> Option<Self>;
}

impl SampleAction for usize {
    fn sample<R: Rng + ?Sized>(space: &Space, rng: &mut R) -> Option<Self> {
        match space {
            Space::Discrete(n) if *n > 0 => Some(rng.random_range(0..*n)),
            _ => None,
        }
    }
    fn invalid(space: &Space) -> Option<Self> {
        space.n()
    }
}

impl SampleAction for Vec<f32> {
    fn sample<R: Rng + ?Sized>(space: &Space, rng: &mut R) -> Option<Self> {
        match space {
            Space::Box { low, high, .. } => Some(
                low.iter()
                    .zip(high)
                    .map(|(l, h)| {
                        let (l, h) = (l.max(-1e6), h.min(1e6));
                        l + (h - l) * rng.random::<f32>()
                    })
                    .collect(),
            ),
            Space::Discrete(_) => None,
        }
    }
    fn invalid(space: &Space) -> Option<Self> {
        match space {
            Space::Box { low, .. } => Some(vec![0.0; low.len() + 1]),
            Space::Discrete(_) => None,
        }
    }
}

/// What the checker does.
#[derive(Debug, Clone)]
pub struct CheckConfig {
    /// Seed for the episodes and for the random actions.
    pub seed: u64,
    /// Steps per checked episode (an episode may end earlier).
    pub max_steps: usize,
    /// Episodes run after the three seeded ones (the seeded episode, its replay on the same instance and
    /// on a fresh one are compared); these continue the env's stream with `reset(None)`.
    pub episodes: usize,
}

impl Default for CheckConfig {
    fn default() -> Self {
        CheckConfig { seed: 7, max_steps: 200, episodes: 3 }
    }
}

/// What the checker saw.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// Steps taken in all checked episodes.
    pub steps: usize,
    /// Checked episodes that ended (terminated or truncated) within `max_steps`.
    pub episodes_finished: usize,
}

/// A broken rule of the Env contract, with what was expected.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CheckError {
    #[error("malformed space {which}: {why}")]
    BadSpace { which: &'static str, why: String },
    #[error("step() before the first reset() should be Err(NeedsReset), got {0}")]
    StepBeforeReset(String),
    #[error("observation {obs} at step {step} of episode {episode} lies outside {space}")]
    ObsOutsideSpace { obs: String, space: String, step: usize, episode: usize },
    #[error("reward {reward} at step {step} is not finite")]
    BadReward { reward: f64, step: usize },
    #[error("the same seed gave a different episode: {what} differ at step {step}")]
    NotDeterministic { what: String, step: usize },
    #[error("step() after the episode ended should be Err(NeedsReset), got {0}")]
    StepAfterEnd(String),
    #[error("the action {action} outside {space} should be Err(BadAction), got {got}")]
    BadActionAccepted { action: String, space: String, got: String },
    #[error("the env refused a valid action: {0}")]
    Refused(EnvError),
    #[error("reset() failed: {0}")]
    ResetFailed(EnvError),
    #[error("could not sample an action of {0} for this action type")]
    CannotSample(String),
}

fn check_space(which: &'static str, s: &Space) -> Result<(), CheckError> {
    match s {
        Space::Discrete(0) => Err(CheckError::BadSpace { which, why: "Discrete(0) has no values".into() }),
        Space::Discrete(_) => Ok(()),
        Space::Box { shape, low, high } => {
            let n: usize = shape.iter().product();
            if low.len() != n || high.len() != n {
                return Err(CheckError::BadSpace {
                    which,
                    why: format!(
                        "shape {shape:?} has {n} elements but low/high have {}/{}",
                        low.len(),
                        high.len()
                    ),
                });
            }
            if let Some(i) = (0..n).find(|&i| low[i].is_nan() || high[i].is_nan() || low[i] > high[i]) {
                return Err(CheckError::BadSpace {
                    which,
                    why: format!("element {i}: low {} > high {} or NaN", low[i], high[i]),
                });
            }
            Ok(())
        }
    }
}

type Trace<O> = Vec<(O, f64, bool, bool)>;

/// Run one episode with actions drawn from `rng`; returns the reset obs and the steps.
fn episode<E>(
    env: &mut E,
    seed: Option<u64>,
    rng: &mut ChaCha8Rng,
    max_steps: usize,
    episode: usize,
) -> Result<(E::Obs, Trace<E::Obs>), CheckError>
where
    E: Env,
    E::Obs: InSpace + Debug,
    E::Action: SampleAction,
{
    let os = env.observation_space();
    let asp = env.action_space();
    let first = env.reset(seed).map_err(CheckError::ResetFailed)?;
    if !first.in_space(&os) {
        return Err(CheckError::ObsOutsideSpace {
            obs: format!("{first:?}"),
            space: format!("{os}"),
            step: 0,
            episode,
        });
    }
    let mut trace = Vec::new();
    for t in 0..max_steps {
        let a = E::Action::sample(&asp, rng).ok_or_else(|| CheckError::CannotSample(format!("{asp}")))?;
        let s = env.step(a).map_err(CheckError::Refused)?;
        if !s.obs.in_space(&os) {
            return Err(CheckError::ObsOutsideSpace {
                obs: format!("{:?}", s.obs),
                space: format!("{os}"),
                step: t + 1,
                episode,
            });
        }
        if !s.reward.is_finite() {
            return Err(CheckError::BadReward { reward: s.reward, step: t + 1 });
        }
        let done = s.done();
        trace.push((s.obs, s.reward, s.terminated, s.truncated));
        if done {
            break;
        }
    }
    Ok((first, trace))
}

fn compare<O: PartialEq + Debug>(a: &(O, Trace<O>), b: &(O, Trace<O>)) -> Result<(), CheckError> {
    if a.0 != b.0 {
        return Err(CheckError::NotDeterministic { what: "reset observations".into(), step: 0 });
    }
    if a.1.len() != b.1.len() {
        return Err(CheckError::NotDeterministic {
            what: format!("episode lengths ({} vs {})", a.1.len(), b.1.len()),
            step: a.1.len().min(b.1.len()),
        });
    }
    for (t, (x, y)) in a.1.iter().zip(&b.1).enumerate() {
        if x.0 != y.0 {
            return Err(CheckError::NotDeterministic { what: "observations".into(), step: t + 1 });
        }
        if x.1.to_bits() != y.1.to_bits() {
            return Err(CheckError::NotDeterministic { what: "rewards".into(), step: t + 1 });
        }
        if (x.2, x.3) != (y.2, y.3) {
            return Err(CheckError::NotDeterministic { what: "terminated/truncated".into(), step: t + 1 });
        }
    }
    Ok(())
}

/// Check the Env contract on environments made by `make` (called twice, for two fresh instances).
pub fn check_env<E, F>(make: F, cfg: &CheckConfig) -> Result<CheckReport, CheckError>
where
    F: Fn() -> E,
    E: Env,
    E::Obs: InSpace + PartialEq + Debug,
    E::Action: SampleAction,
{
    let mut env = make();
    check_space("observation_space", &env.observation_space())?;
    let asp = env.action_space();
    check_space("action_space", &asp)?;

    // A step before any reset is refused.
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let a = E::Action::sample(&asp, &mut rng).ok_or_else(|| CheckError::CannotSample(format!("{asp}")))?;
    match env.step(a) {
        Err(EnvError::NeedsReset) => {}
        other => return Err(CheckError::StepBeforeReset(format!("{other:?}"))),
    }

    // Same seed, same episode: on this instance and on a fresh one.
    let mut steps = 0;
    let mut finished = 0;
    let run = |env: &mut E, ep: usize| {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x9E37_79B9);
        episode(env, Some(cfg.seed), &mut rng, cfg.max_steps, ep)
    };
    let first = run(&mut env, 0)?;
    let ended = first.1.last().is_some_and(|s| s.2 || s.3);
    if ended {
        finished += 1;
        let a =
            E::Action::sample(&asp, &mut rng).ok_or_else(|| CheckError::CannotSample(format!("{asp}")))?;
        match env.step(a) {
            Err(EnvError::NeedsReset) => {}
            other => return Err(CheckError::StepAfterEnd(format!("{other:?}"))),
        }
    }
    steps += first.1.len();
    let again = run(&mut env, 1)?;
    compare(&first, &again)?;
    steps += again.1.len();
    let mut fresh = make();
    let third = run(&mut fresh, 2)?;
    compare(&first, &third)?;
    steps += third.1.len();
    if ended {
        finished += 2;
    }

    // Further episodes continue the env's own stream (reset(None)) and must stay valid.
    for ep in 3..3 + cfg.episodes {
        let (_, tr) = episode(&mut env, None, &mut rng, cfg.max_steps, ep)?;
        if tr.last().is_some_and(|s| s.2 || s.3) {
            finished += 1;
        }
        steps += tr.len();
    }

    // A bad action is an error, not a panic.
    if let Some(bad) = E::Action::invalid(&asp) {
        env.reset(Some(cfg.seed)).map_err(CheckError::ResetFailed)?;
        match env.step(bad.clone()) {
            Err(EnvError::BadAction { .. }) => {}
            other => {
                return Err(CheckError::BadActionAccepted {
                    action: format!("{bad:?}"),
                    space: format!("{asp}"),
                    got: format!("{other:?}"),
                });
            }
        }
    }
    Ok(CheckReport { steps, episodes_finished: finished })
}
