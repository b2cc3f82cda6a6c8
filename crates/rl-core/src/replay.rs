//! A ring replay buffer of flat f32 observations with seeded sampling, for DQN and (as sequences of
//! consecutive steps) for DRQN.
//!
//! Storage is columnar and compact: `u32` actions, `f32` rewards, one flag byte per transition
//! (bit 0 terminated, bit 1 episode end), and the observations in one of two stores:
//!
//! - **whole** ([`ReplayBuffer::new`]): one `f32` slab for observations and one for next
//!   observations, `capacity × obs_dim` each;
//! - **frames** ([`ReplayBuffer::stacked`]): for observations that are stacks of the last `k`
//!   frames of an episode (what [`crate::wrappers::FrameStack`] gives, oldest first, `k` copies of
//!   the first frame after a reset), only each transition's newest frame and its next
//!   observation's newest frame, `(capacity + k − 1) × frame` each — `k` times less memory. A
//!   stack is rebuilt from the newest frames of the transitions before it in its episode; the
//!   `k − 1` extra slots keep the predecessors of the oldest stored transition. Every push checks
//!   that the observation is the stack the stored frames rebuild and that the next observation
//!   is its successor (bit for bit), so a batch is the one whole observations would give — an
//!   observation that is not such a stack is an error, never a silently different batch.
//!
//! Sampling is uniform with replacement (as SB3's `ReplayBuffer.sample`) from the buffer's own
//! ChaCha8 stream; both stores draw the same indices and give the same batches.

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
    store: Store,
    actions: Vec<u32>,
    rewards: Vec<f32>,
    flags: Vec<u8>,
    rng: ChaCha8Rng,
}

/// Where the observations live.
#[derive(Debug, Clone, PartialEq)]
enum Store {
    /// Observations and next observations by slot, `len × obs_dim` each.
    Whole { obs: Vec<f32>, next_obs: Vec<f32> },
    /// Each frame of stacked observations once.
    Frames(Frames),
}

/// The frame store of stacked observations. Transition number `g` (counting every push) keeps its
/// newest observation frame, its next observation's newest frame and its flags in slot
/// `g mod slots`, `slots = capacity + k − 1`.
#[derive(Debug, Clone, PartialEq)]
struct Frames {
    /// Frames per observation (≥ 2).
    k: usize,
    /// Values per frame (`obs_dim / k`).
    d: usize,
    slots: usize,
    /// Transitions pushed so far.
    pushed: u64,
    /// `min(pushed, slots) × d` each, by slot.
    newest: Vec<f32>,
    next: Vec<f32>,
    flags: Vec<u8>,
}

/// The parts of the frame store (for checkpoints).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameParts {
    /// Frames per observation.
    pub frames: usize,
    /// Transitions pushed so far.
    pub pushed: u64,
    /// The flags of the frame slots (`min(pushed, capacity + frames − 1)`).
    pub flags: Vec<u8>,
}

/// The raw contents of a buffer (for checkpoints). With `stack` set, `obs` and `next_obs` hold the
/// newest frames of the frame store's slots rather than whole observations.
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
    pub stack: Option<FrameParts>,
}

/// The transition number (counting every push) in slot `i` of a ring of `capacity` slots after
/// `pushed` pushes: the last number `≡ i (mod capacity)` below `pushed`.
fn slot_number(capacity: usize, pushed: u64, i: usize) -> u64 {
    let c = capacity as u64;
    if pushed <= c { i as u64 } else { pushed - 1 - (pushed - 1 - i as u64) % c }
}

/// Bitwise equality of two frames (NaN equals itself, −0 differs from +0: the batches of the two
/// stores must be the same bits).
fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl Frames {
    fn slot(&self, g: u64) -> usize {
        (g % self.slots as u64) as usize
    }
    fn frame(&self, g: u64) -> &[f32] {
        let s = self.slot(g);
        &self.newest[s * self.d..(s + 1) * self.d]
    }
    fn next_frame(&self, g: u64) -> &[f32] {
        let s = self.slot(g);
        &self.next[s * self.d..(s + 1) * self.d]
    }
    /// The first transition of the stack ending at transition `g` and how many of its frames are
    /// stored (`first..=g`); the rest repeat `first`'s frame (a reset's padding). The transitions
    /// before `g` must be in the store (`g − k + 1 ≥ pushed − slots`, true for every stored
    /// transition and for `g == pushed`).
    fn stack_start(&self, g: u64) -> (u64, usize) {
        let (mut first, mut stored) = (g, 1);
        while stored < self.k && first > 0 && self.flags[self.slot(first - 1)] & EPISODE_END == 0 {
            first -= 1;
            stored += 1;
        }
        (first, stored)
    }
    /// The transitions whose newest frames make up the stack ending at `g`, oldest first (`k` of
    /// them, the padding repeating the first).
    fn sources(&self, g: u64) -> impl Iterator<Item = u64> {
        let (first, stored) = self.stack_start(g);
        let pad = self.k - stored;
        (0..self.k).map(move |t| if t < pad { first } else { first + (t - pad) as u64 })
    }
    /// Append the observation of transition `g` (`skip == 1`: without its oldest frame).
    fn stack_into(&self, g: u64, skip: usize, out: &mut Vec<f32>) {
        for src in self.sources(g).skip(skip) {
            out.extend_from_slice(self.frame(src));
        }
    }
    fn push(&mut self, obs: &[f32], next_obs: &[f32], flag: u8) -> Result<(), String> {
        let (k, d, g) = (self.k, self.d, self.pushed);
        let newest = &obs[(k - 1) * d..];
        for (t, src) in self.sources(g).enumerate().take(k - 1) {
            let want = if src == g { newest } else { self.frame(src) };
            if !same_bits(&obs[t * d..(t + 1) * d], want) {
                return Err(format!(
                    "replay push: frame {t} of the observation is not the frame the stored episode puts there (a replay of stacked frames takes the {k}-frame stacks of one environment, oldest frame first, pushed in the order they were seen, as FrameStack gives them)"
                ));
            }
        }
        for t in 0..k - 1 {
            if !same_bits(&next_obs[t * d..(t + 1) * d], &obs[(t + 1) * d..(t + 2) * d]) {
                return Err(format!(
                    "replay push: frame {t} of the next observation is not frame {} of the observation (a stack of {k} frames moves on by one frame per step)",
                    t + 1
                ));
            }
        }
        let s = self.slot(g);
        if self.flags.len() < self.slots {
            self.newest.extend_from_slice(newest);
            self.next.extend_from_slice(&next_obs[(k - 1) * d..]);
            self.flags.push(flag);
        } else {
            self.newest[s * d..(s + 1) * d].copy_from_slice(newest);
            self.next[s * d..(s + 1) * d].copy_from_slice(&next_obs[(k - 1) * d..]);
            self.flags[s] = flag;
        }
        self.pushed += 1;
        Ok(())
    }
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
            store: Store::Whole { obs: Vec::new(), next_obs: Vec::new() },
            actions: Vec::new(),
            rewards: Vec::new(),
            flags: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// A buffer for `capacity` transitions whose observations are stacks of `frames` frames of
    /// `obs_dim / frames` floats each, oldest first, storing each frame once (see the module
    /// documentation). It samples the same indices and gives the same batches as
    /// [`ReplayBuffer::new`] given the same pushes. `frames` must be at least 2 and divide
    /// `obs_dim`; sequences ([`ReplayBuffer::sample_sequences`]) are not supported.
    pub fn stacked(capacity: usize, obs_dim: usize, frames: usize, seed: u64) -> Result<Self, String> {
        if frames < 2 || obs_dim == 0 || !obs_dim.is_multiple_of(frames) {
            return Err(format!(
                "a replay of stacked frames needs at least 2 frames that divide the observation: {frames} frames of an observation of {obs_dim} values"
            ));
        }
        let mut b = ReplayBuffer::new(capacity, obs_dim, seed);
        b.store = Store::Frames(Frames {
            k: frames,
            d: obs_dim / frames,
            slots: b.capacity + frames - 1,
            pushed: 0,
            newest: Vec::new(),
            next: Vec::new(),
            flags: Vec::new(),
        });
        Ok(b)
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
    /// Frames per observation of a [`ReplayBuffer::stacked`] buffer; 1 for whole observations.
    pub fn frames(&self) -> usize {
        match &self.store {
            Store::Whole { .. } => 1,
            Store::Frames(f) => f.k,
        }
    }
    /// Bytes held by the observations (both stores' slabs as filled so far).
    pub fn observation_bytes(&self) -> usize {
        let n = match &self.store {
            Store::Whole { obs, next_obs } => obs.len() + next_obs.len(),
            Store::Frames(f) => f.newest.len() + f.next.len(),
        };
        n * std::mem::size_of::<f32>()
    }

    /// Store one transition; `episode_end` marks the last transition of an episode (terminated or
    /// truncated), which sequences and stacks do not cross. Observations of the wrong length are
    /// an error, and so, for a stacked buffer, is an observation that is not the stack its stored
    /// episode rebuilds or a next observation that is not its successor; the buffer is then
    /// unchanged.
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
        let grow = self.actions.len() < self.capacity;
        let p = self.pos;
        match &mut self.store {
            Store::Frames(f) => f.push(obs, next_obs, flag)?,
            Store::Whole { obs: o, next_obs: n } if grow => {
                o.extend_from_slice(obs);
                n.extend_from_slice(next_obs);
            }
            Store::Whole { obs: o, next_obs: n } => {
                o[p * d..(p + 1) * d].copy_from_slice(obs);
                n[p * d..(p + 1) * d].copy_from_slice(next_obs);
            }
        }
        if grow {
            self.actions.push(action as u32);
            self.rewards.push(reward);
            self.flags.push(flag);
        } else {
            self.actions[p] = action as u32;
            self.rewards[p] = reward;
            self.flags[p] = flag;
        }
        self.pos = (self.pos + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        Ok(())
    }

    /// The transition number (counting every push) held by slot `i` of a frame store.
    fn number(&self, f: &Frames, i: usize) -> u64 {
        slot_number(self.capacity, f.pushed, i)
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
        out.obs.reserve(idx.len() * seq_len.max(1) * d);
        match &self.store {
            Store::Frames(f) => {
                debug_assert!(seq_len <= 1, "a replay of stacked frames gives no sequences");
                for &i in idx {
                    f.stack_into(self.number(f, i), 0, &mut out.obs);
                }
            }
            Store::Whole { obs, .. } if seq_len <= 1 => {
                for &i in idx {
                    out.obs.extend_from_slice(&obs[i * d..(i + 1) * d]);
                }
            }
            Store::Whole { obs, .. } => {
                for &i in idx {
                    self.window_frames(obs, i, seq_len, 0, &mut out.obs);
                }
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
        out.reserve(idx.len() * seq_len.max(1) * d);
        match &self.store {
            Store::Frames(f) => {
                debug_assert!(seq_len <= 1, "a replay of stacked frames gives no sequences");
                for &i in idx {
                    let g = self.number(f, i);
                    f.stack_into(g, 1, out);
                    out.extend_from_slice(f.next_frame(g));
                }
            }
            Store::Whole { next_obs, .. } if seq_len <= 1 => {
                for &i in idx {
                    out.extend_from_slice(&next_obs[i * d..(i + 1) * d]);
                }
            }
            Store::Whole { obs, next_obs } => {
                for &i in idx {
                    self.window_frames(obs, i, seq_len, 1, out);
                    out.extend_from_slice(&next_obs[i * d..(i + 1) * d]);
                }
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
    fn window_frames(&self, obs: &[f32], i: usize, seq_len: usize, skip: usize, out: &mut Vec<f32>) {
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
            out.extend_from_slice(&obs[k * d..(k + 1) * d]);
        }
    }

    /// A uniform batch of sequences for a recurrent Q-network: `obs` holds, per sampled transition,
    /// the window of `seq_len` observations ending at it, and `next_obs` the window shifted by one
    /// step (ending at its next observation); both `[batch, seq_len, obs_dim]`. A replay of
    /// stacked frames gives an empty batch (it keeps no sequences).
    pub fn sample_sequences(&mut self, batch: usize, seq_len: usize, out: &mut Batch) {
        if seq_len == 0 || matches!(self.store, Store::Frames(_)) {
            self.gather(&[], 1, out);
            return;
        }
        self.sample_with(batch, seq_len, out);
    }

    /// The stored observations and next observations (`len × obs_dim` each, ring order; for a
    /// stacked buffer the newest frames of its frame slots), for checkpoints that should not copy
    /// a large buffer twice.
    pub fn observations(&self) -> (&[f32], &[f32]) {
        match &self.store {
            Store::Whole { obs, next_obs } => (obs, next_obs),
            Store::Frames(f) => (&f.newest, &f.next),
        }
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
            stack: match &self.store {
                Store::Whole { .. } => None,
                Store::Frames(f) => {
                    Some(FrameParts { frames: f.k, pushed: f.pushed, flags: f.flags.clone() })
                }
            },
        }
    }

    /// Take the buffer apart (for checkpoints).
    pub fn to_parts(&self) -> ReplayParts {
        let (obs, next_obs) = self.observations();
        ReplayParts { obs: obs.to_vec(), next_obs: next_obs.to_vec(), ..self.to_parts_without_observations() }
    }

    /// This buffer as a [`ReplayBuffer::stacked`] buffer of `frames` frames per observation (for a
    /// checkpoint written with whole observations): the same indices, batches and stream. When
    /// the buffer is full, the predecessors of its oldest transition come from that transition's
    /// own stack. An error if the observations are not such stacks (see
    /// [`ReplayBuffer::push`]); a buffer already stacked so is returned as it is.
    pub fn restack(self, frames: usize) -> Result<ReplayBuffer, String> {
        let (obs, next_obs) = match &self.store {
            Store::Whole { obs, next_obs } => (obs, next_obs),
            Store::Frames(f) if f.k == frames => return Ok(self),
            Store::Frames(f) => {
                return Err(format!(
                    "a replay of {}-frame stacks cannot be restacked as {frames} frames",
                    f.k
                ));
            }
        };
        let fresh = ReplayBuffer::stacked(self.capacity, self.obs_dim, frames, 0)?;
        let Store::Frames(mut f) = fresh.store else { unreachable!("stacked() makes a frame store") };
        let (k, d, c, n, od) = (f.k, f.d, self.capacity, self.len, self.obs_dim);
        if n == c {
            // number the oldest transition `first ≥ k − 1` (≡ pos mod capacity) and give it
            // predecessors: its own stack's older frames, with no episode end between them
            let first = self.pos as u64 + (k as u64 - 1).div_ceil(c as u64) * c as u64;
            f.newest = vec![0.0; f.slots * d];
            f.next = vec![0.0; f.slots * d];
            f.flags = vec![0; f.slots];
            let o = &obs[self.pos * od..(self.pos + 1) * od];
            for j in 0..k - 1 {
                let s = f.slot(first - (k - 1 - j) as u64);
                f.newest[s * d..(s + 1) * d].copy_from_slice(&o[j * d..(j + 1) * d]);
                f.next[s * d..(s + 1) * d].copy_from_slice(&o[(j + 1) * d..(j + 2) * d]);
            }
            f.pushed = first;
        }
        for q in 0..n {
            let i = (self.oldest() + q) % c;
            f.push(&obs[i * od..(i + 1) * od], &next_obs[i * od..(i + 1) * od], self.flags[i])
                .map_err(|e| format!("transition in slot {i}: {e}"))?;
        }
        Ok(ReplayBuffer { store: Store::Frames(f), ..self })
    }

    /// Rebuild a buffer, checking that the parts are consistent.
    pub fn from_parts(p: ReplayParts) -> Result<Self, String> {
        let n = p.actions.len();
        let ring = p.capacity >= 1
            && n <= p.capacity
            && p.len == n
            && p.pos < p.capacity
            && (n == p.capacity || p.pos == n % p.capacity)
            && p.rewards.len() == n
            && p.flags.len() == n;
        let (capacity, len, pos, values, obs_dim) = (p.capacity, p.len, p.pos, p.obs.len(), p.obs_dim);
        let inconsistent = |what: &str| {
            format!(
                "replay parts are inconsistent ({what}): capacity {capacity}, len {len}, pos {pos}, {n} actions, {values} obs values for obs_dim {obs_dim}"
            )
        };
        if !ring {
            return Err(inconsistent("the ring"));
        }
        let store = match p.stack {
            None => {
                if p.obs.len() != n * p.obs_dim || p.next_obs.len() != n * p.obs_dim {
                    return Err(inconsistent("the observations"));
                }
                Store::Whole { obs: p.obs, next_obs: p.next_obs }
            }
            Some(s) => {
                let k = s.frames;
                if k < 2 || p.obs_dim == 0 || !p.obs_dim.is_multiple_of(k) {
                    return Err(inconsistent(&format!("{k} frames per observation")));
                }
                let (d, slots) = (p.obs_dim / k, p.capacity + k - 1);
                let kept = s.pushed.min(slots as u64) as usize;
                let ok = s.pushed.min(p.capacity as u64) as usize == n
                    && (s.pushed % p.capacity as u64) as usize == p.pos
                    && s.flags.len() == kept
                    && p.obs.len() == kept * d
                    && p.next_obs.len() == kept * d;
                if !ok {
                    return Err(inconsistent(&format!("{} pushes, {} frame slots", s.pushed, s.flags.len())));
                }
                let f =
                    Frames { k, d, slots, pushed: s.pushed, newest: p.obs, next: p.next_obs, flags: s.flags };
                if let Some(i) =
                    (0..n).find(|&i| p.flags[i] != f.flags[f.slot(slot_number(p.capacity, f.pushed, i))])
                {
                    return Err(inconsistent(&format!("the flags of slot {i} differ from its frame slot's")));
                }
                Store::Frames(f)
            }
        };
        Ok(ReplayBuffer {
            capacity: p.capacity,
            obs_dim: p.obs_dim,
            pos: p.pos,
            len: p.len,
            store,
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
