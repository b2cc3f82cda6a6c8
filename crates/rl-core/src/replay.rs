//! A ring replay buffer of flat f32 observations with seeded sampling, for DQN and (as sequences of
//! consecutive steps) for DRQN.
//!
//! Storage is columnar and compact: one `f32` slab for observations and one for next observations
//! (`capacity × obs_dim` each), `u32` actions, `f32` rewards, and one flag byte per transition
//! (bit 0 terminated, bit 1 episode end). Sampling is uniform with replacement (as SB3's
//! `ReplayBuffer.sample`) from the buffer's own ChaCha8 stream.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TERMINATED: u8 = 1;
const EPISODE_END: u8 = 2;

/// A sampled batch, row-major.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Batch {
    /// `[batch, obs_dim]`, or `[batch, seq_len, obs_dim]` for sequences.
    pub obs: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub actions: Vec<usize>,
    pub rewards: Vec<f32>,
    /// 1.0 where the transition terminated (no bootstrap), else 0.0.
    pub terminated: Vec<f32>,
}

/// The ring buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    pos: usize,
    len: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<u32>,
    rewards: Vec<f32>,
    flags: Vec<u8>,
    rng: ChaCha8Rng,
}

/// The raw contents of a buffer (for checkpoints).
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayParts {
    pub capacity: usize,
    pub obs_dim: usize,
    pub pos: usize,
    pub len: usize,
    pub obs: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub actions: Vec<u32>,
    pub rewards: Vec<f32>,
    pub flags: Vec<u8>,
    pub rng: ChaCha8Rng,
}

impl ReplayBuffer {
    /// A buffer for `capacity` transitions of `obs_dim` floats. Memory is reserved as it fills.
    pub fn new(capacity: usize, obs_dim: usize, seed: u64) -> Self {
        let capacity = capacity.max(1);
        ReplayBuffer {
            capacity,
            obs_dim,
            pos: 0,
            len: 0,
            obs: Vec::new(),
            next_obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            flags: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    pub fn capacity(&self) -> usize {
        self.capacity
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Store one transition; `episode_end` marks the last transition of an episode (terminated or
    /// truncated), which sequences do not cross. Observations of the wrong length are an error.
    pub fn push(
        &mut self,
        obs: &[f32],
        action: usize,
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
        episode_end: bool,
    ) -> Result<(), String> {
        if obs.len() != self.obs_dim || next_obs.len() != self.obs_dim {
            return Err(format!(
                "replay push: observations have {} and {} values, the buffer holds {}",
                obs.len(),
                next_obs.len(),
                self.obs_dim
            ));
        }
        let flag = ((terminated as u8) * TERMINATED) | ((episode_end as u8) * EPISODE_END);
        let d = self.obs_dim;
        if self.actions.len() < self.capacity {
            self.obs.extend_from_slice(obs);
            self.next_obs.extend_from_slice(next_obs);
            self.actions.push(action as u32);
            self.rewards.push(reward);
            self.flags.push(flag);
        } else {
            let p = self.pos;
            self.obs[p * d..(p + 1) * d].copy_from_slice(obs);
            self.next_obs[p * d..(p + 1) * d].copy_from_slice(next_obs);
            self.actions[p] = action as u32;
            self.rewards[p] = reward;
            self.flags[p] = flag;
        }
        self.pos = (self.pos + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        Ok(())
    }

    /// Append `n` uniform draws (with replacement) of stored transition indices to `out`, from the
    /// buffer's stream: the indices [`ReplayBuffer::sample`] would use for `n` rows, so that
    /// `sample_indices(k·b)` followed by [`ReplayBuffer::gather`] per `b` rows gives the same batches
    /// as `k` calls of `sample(b)`. Draws nothing from an empty buffer.
    pub fn sample_indices(&mut self, n: usize, out: &mut Vec<usize>) {
        if self.len == 0 {
            return;
        }
        out.reserve(n);
        for _ in 0..n {
            out.push(self.rng.random_range(0..self.len));
        }
    }

    /// The batch of the transitions `idx` (each `< len()`): observations (or, with `seq_len > 1`,
    /// the window of `seq_len` observations ending at each, as [`ReplayBuffer::sample_sequences`]),
    /// actions, rewards and termination flags. `out.next_obs` is left empty (see
    /// [`ReplayBuffer::gather_next`]).
    pub fn gather(&self, idx: &[usize], seq_len: usize, out: &mut Batch) {
        out.obs.clear();
        out.next_obs.clear();
        out.actions.clear();
        out.rewards.clear();
        out.terminated.clear();
        let d = self.obs_dim;
        if seq_len <= 1 {
            out.obs.reserve(idx.len() * d);
            for &i in idx {
                out.obs.extend_from_slice(&self.obs[i * d..(i + 1) * d]);
            }
        } else {
            out.obs.reserve(idx.len() * seq_len * d);
            for &i in idx {
                self.window_frames(i, seq_len, 0, &mut out.obs);
            }
        }
        out.actions.extend(idx.iter().map(|&i| self.actions[i] as usize));
        out.rewards.extend(idx.iter().map(|&i| self.rewards[i]));
        out.terminated.extend(idx.iter().map(|&i| if self.flags[i] & TERMINATED != 0 { 1.0 } else { 0.0 }));
    }

    /// Append the next-state inputs of the transitions `idx` to `out`: next observations, or with
    /// `seq_len > 1` the observation window shifted by one step (ending at the next observation).
    pub fn gather_next(&self, idx: &[usize], seq_len: usize, out: &mut Vec<f32>) {
        let d = self.obs_dim;
        if seq_len <= 1 {
            out.reserve(idx.len() * d);
            for &i in idx {
                out.extend_from_slice(&self.next_obs[i * d..(i + 1) * d]);
            }
        } else {
            out.reserve(idx.len() * seq_len * d);
            for &i in idx {
                self.window_frames(i, seq_len, 1, out);
                out.extend_from_slice(&self.next_obs[i * d..(i + 1) * d]);
            }
        }
    }

    /// A uniform batch of single transitions. Panics never; an empty buffer gives an empty batch.
    pub fn sample(&mut self, batch: usize, out: &mut Batch) {
        self.sample_with(batch, 1, out);
    }

    fn sample_with(&mut self, batch: usize, seq_len: usize, out: &mut Batch) {
        let mut idx = Vec::with_capacity(batch);
        self.sample_indices(batch, &mut idx);
        self.gather(&idx, seq_len, out);
        self.gather_next(&idx, seq_len, &mut out.next_obs);
    }

    /// The index of the oldest stored transition.
    fn oldest(&self) -> usize {
        if self.len < self.capacity { 0 } else { self.pos }
    }

    /// The observation window of `seq_len` steps ending at transition `i` (oldest first), padded at
    /// the episode's (or the buffer's) start by repeating the first available observation — the
    /// same windows the acting loop builds (see [`History`]) — appended to `out` from its frame
    /// `skip` on (`skip == 1`: all but the oldest, for the next-state window).
    fn window_frames(&self, i: usize, seq_len: usize, skip: usize, out: &mut Vec<f32>) {
        let d = self.obs_dim;
        let oldest = self.oldest();
        // Walk back while the previous transition is stored and did not end an episode: `first`
        // is the window's oldest stored transition, `stored` how many it holds (`first..=i`).
        let (mut first, mut stored) = (i, 1);
        while stored < seq_len && first != oldest {
            let prev = (first + self.capacity - 1) % self.capacity;
            if self.flags[prev] & EPISODE_END != 0 {
                break;
            }
            first = prev;
            stored += 1;
        }
        let pad = seq_len - stored;
        for t in skip..seq_len {
            let k = if t < pad { first } else { (first + t - pad) % self.capacity };
            out.extend_from_slice(&self.obs[k * d..(k + 1) * d]);
        }
    }

    /// A uniform batch of sequences for a recurrent Q-network: `obs` holds, per sampled transition,
    /// the window of `seq_len` observations ending at it, and `next_obs` the window shifted by one
    /// step (ending at its next observation); both `[batch, seq_len, obs_dim]`.
    pub fn sample_sequences(&mut self, batch: usize, seq_len: usize, out: &mut Batch) {
        if seq_len == 0 {
            self.gather(&[], 1, out);
            return;
        }
        self.sample_with(batch, seq_len, out);
    }

    /// The stored observations and next observations (`len × obs_dim` each, ring order), for
    /// checkpoints that should not copy a large buffer twice.
    pub fn observations(&self) -> (&[f32], &[f32]) {
        (&self.obs, &self.next_obs)
    }

    /// [`ReplayBuffer::to_parts`] without the observations ([`ReplayBuffer::observations`]).
    pub fn to_parts_without_observations(&self) -> ReplayParts {
        ReplayParts {
            capacity: self.capacity,
            obs_dim: self.obs_dim,
            pos: self.pos,
            len: self.len,
            obs: Vec::new(),
            next_obs: Vec::new(),
            actions: self.actions.clone(),
            rewards: self.rewards.clone(),
            flags: self.flags.clone(),
            rng: self.rng.clone(),
        }
    }

    /// Take the buffer apart (for checkpoints).
    pub fn to_parts(&self) -> ReplayParts {
        ReplayParts {
            capacity: self.capacity,
            obs_dim: self.obs_dim,
            pos: self.pos,
            len: self.len,
            obs: self.obs.clone(),
            next_obs: self.next_obs.clone(),
            actions: self.actions.clone(),
            rewards: self.rewards.clone(),
            flags: self.flags.clone(),
            rng: self.rng.clone(),
        }
    }

    /// Rebuild a buffer, checking that the parts are consistent.
    pub fn from_parts(p: ReplayParts) -> Result<Self, String> {
        let n = p.actions.len();
        let ok = p.capacity >= 1
            && n <= p.capacity
            && p.len == n
            && p.pos < p.capacity
            && (n == p.capacity || p.pos == n % p.capacity)
            && p.obs.len() == n * p.obs_dim
            && p.next_obs.len() == n * p.obs_dim
            && p.rewards.len() == n
            && p.flags.len() == n;
        if !ok {
            return Err(format!(
                "replay parts are inconsistent: capacity {}, len {}, pos {}, {} actions, {} obs values for obs_dim {}",
                p.capacity,
                p.len,
                p.pos,
                n,
                p.obs.len(),
                p.obs_dim
            ));
        }
        Ok(ReplayBuffer {
            capacity: p.capacity,
            obs_dim: p.obs_dim,
            pos: p.pos,
            len: p.len,
            obs: p.obs,
            next_obs: p.next_obs,
            actions: p.actions,
            rewards: p.rewards,
            flags: p.flags,
            rng: p.rng,
        })
    }
}

/// The last `seq_len` observations of the current episode, padded with the first one, for acting
/// with a recurrent Q-network (the same windows [`ReplayBuffer::sample_sequences`] builds).
#[derive(Debug, Clone, PartialEq)]
pub struct History {
    seq_len: usize,
    obs_dim: usize,
    buf: std::collections::VecDeque<Vec<f32>>,
}

impl History {
    pub fn new(seq_len: usize, obs_dim: usize) -> Self {
        History { seq_len: seq_len.max(1), obs_dim, buf: Default::default() }
    }
    /// Start an episode with its first observation.
    pub fn reset(&mut self, obs: &[f32]) {
        self.buf.clear();
        for _ in 0..self.seq_len {
            self.buf.push_back(obs.to_vec());
        }
    }
    /// Forget the episode: the next [`History::push`] starts a new one.
    pub fn clear(&mut self) {
        self.buf.clear();
    }
    /// Append an observation (the first of an episode fills the window).
    pub fn push(&mut self, obs: &[f32]) {
        if self.buf.is_empty() {
            self.reset(obs);
            return;
        }
        self.buf.pop_front();
        self.buf.push_back(obs.to_vec());
    }
    /// `[seq_len, obs_dim]`, oldest first.
    pub fn window(&self) -> Vec<f32> {
        let mut v = Vec::with_capacity(self.seq_len * self.obs_dim);
        self.window_into(&mut v);
        v
    }
    /// [`History::window`] into a reused buffer (cleared first).
    pub fn window_into(&self, out: &mut Vec<f32>) {
        out.clear();
        for o in &self.buf {
            out.extend_from_slice(o);
        }
    }
    /// All observations, oldest first (for checkpoints).
    pub fn frames(&self) -> Vec<Vec<f32>> {
        self.buf.iter().cloned().collect()
    }
    pub fn set_frames(&mut self, frames: Vec<Vec<f32>>) {
        self.buf = frames.into();
    }
}
