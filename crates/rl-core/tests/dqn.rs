//! DQN (plain, Double, Dueling, recurrent) learns a small grid task; replay sequences; same seed →
//! identical metrics; resuming from a mid-run checkpoint (the checkpoint callback) reproduces the
//! uninterrupted run; damaged checkpoints are refused with a clear error; `evaluate` equals
//! stepping by hand.

use rl_core::agent::{Agent, Phase};
use rl_core::callbacks::{Checkpointer, EvalEvery, MetricsWriter, Recorder, StopAt, resume_run};
use rl_core::checkpoint::CheckpointError;
use rl_core::dqn::{Dqn, DqnConfig, Loss, Recurrent};
use rl_core::envs::{CartPole, GridConfig, GridWorld, Shaping};
use rl_core::replay::{Batch, ReplayBuffer};
use rl_core::train::{Budget, Explore, Plan, RunSummary, TrainError, evaluate, train_from};
use rl_core::{DiscreteEncoding, DiscreteObs, Env, FrameStack, Schedule, TimeLimit};
use std::path::{Path, PathBuf};

type Grid = DiscreteObs<TimeLimit<GridWorld>>;

/// A 3 × 4 world, start (1,1), goal (3,4), one obstacle at (2,2): 5 steps at best.
fn small_grid() -> Grid {
    let cfg = GridConfig {
        rows: 3,
        cols: 4,
        start: (1, 1),
        goal: (3, 4),
        obstacles: vec![(2, 2)],
        shaping: Shaping::Potential { gamma: 1.0 },
        ..seven_by_ten()
    };
    DiscreteObs::new(TimeLimit::new(GridWorld::new(cfg).unwrap(), 30), DiscreteEncoding::OneHot).unwrap()
}

fn small_cfg() -> DqnConfig {
    DqnConfig {
        hidden: vec![32],
        buffer_size: 5000,
        batch_size: 32,
        learning_starts: 200,
        train_freq: 1,
        gradient_steps: 1,
        target_update_interval: 50,
        gamma: 0.9,
        optimizer: nets::OptimizerConfig::Adam(nets::AdamConfig { lr: 3e-3, ..Default::default() }),
        epsilon: Some(Schedule::linear(1.0, 0.05, 1500)),
        ..DqnConfig::default()
    }
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rl-core-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// How a test run is driven.
#[derive(Debug, Clone)]
struct Run {
    steps: u64,
    seed: u64,
    eval_every: u64,
    eval_episodes: usize,
    checkpoint_every: u64,
}

fn quiet(steps: u64, seed: u64) -> Run {
    Run { steps, seed, eval_every: 0, eval_episodes: 5, checkpoint_every: 0 }
}

/// A DQN run through the one loop with the metrics recorder (periodic evaluation on `eval`), a
/// checkpoint callback and a stop at `stop`, optionally resumed from `resume`; then the final
/// one-episode evaluation's mean return (NaN when stopped).
fn run_dqn<E>(
    agent: &mut Dqn,
    env: &mut E,
    eval: E,
    run: &Run,
    out: &Path,
    resume: Option<&Path>,
    stop: u64,
) -> Result<(RunSummary, f64), TrainError>
where
    E: Env<Obs = Vec<f32>, Action = usize>,
{
    let fingerprint = format!("{}|{run:?}", serde_json::to_string(&agent.cfg).unwrap());
    let plan = Plan {
        budget: Budget::steps(run.steps),
        explore: Explore::per_step(agent.cfg.epsilon_schedule(run.steps)),
        reset_seed: Some(run.seed),
    };
    let (start, metrics) = match resume {
        Some(p) => {
            let (r, m) = resume_run(p, out, agent, env, &fingerprint)?;
            (Some(r), m)
        }
        None => (None, MetricsWriter::open(out)?),
    };
    let ev = EvalEvery { env: eval, every: run.eval_every, episodes: run.eval_episodes, seed: run.seed };
    let mut rec = Recorder::new(metrics, Some(ev), start.as_ref().map_or(0, |r| r.counters.global_step));
    rec.flush_every = run.checkpoint_every;
    let mut ckpt =
        Checkpointer { path: out.join("checkpoint.bin"), every: run.checkpoint_every, fingerprint };
    let mut stop = StopAt(stop);
    let r = train_from(agent, env, &plan, &mut [&mut rec, &mut ckpt, &mut stop], start)?;
    let ret = match (r.stopped, rec.eval.as_mut()) {
        (false, Some(ev)) => evaluate(agent, &mut ev.env, 1, run.seed.wrapping_add(1))?.mean_std().0,
        _ => f64::NAN,
    };
    Ok((r, ret))
}

fn learns(cfg: DqnConfig, steps: u64, label: &str) {
    let (mut env, eval) = (small_grid(), small_grid());
    let mut agent = Dqn::new(12, 4, cfg, 1).unwrap();
    let out = tmp(label);
    let (r, eval_return) =
        run_dqn(&mut agent, &mut env, eval, &quiet(steps, 1), &out, None, u64::MAX).unwrap();
    assert_eq!(r.steps, steps);
    // Greedy rollout: the shortest path (5 steps), so the return is 5 * 5 (potential) + 10 (goal).
    let mut g = small_grid();
    let mut obs = g.reset(None).unwrap();
    agent.begin_episode(Phase::Eval);
    let mut n = 0;
    loop {
        let s = g.step(agent.greedy(&obs).unwrap()).unwrap();
        n += 1;
        obs = s.obs.clone();
        if s.done() {
            assert!(s.terminated, "{label}: greedy policy did not reach the goal");
            break;
        }
    }
    assert_eq!(n, g.inner().inner().shortest_path_len().unwrap(), "{label}");
    assert_eq!(eval_return, 35.0, "{label}");
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn dqn_learns_the_small_grid() {
    learns(small_cfg(), 2500, "dqn");
}

#[test]
fn double_dueling_dqn_learns_the_small_grid() {
    learns(DqnConfig { double: true, dueling: true, loss: Loss::Mse, ..small_cfg() }, 2500, "double-dueling");
}

#[test]
fn recurrent_dqn_learns_the_small_grid() {
    let cfg = DqnConfig {
        recurrent: Some(Recurrent { hidden: 16, seq_len: 2 }),
        hidden: vec![],
        optimizer: nets::OptimizerConfig::Adam(nets::AdamConfig { lr: 1e-2, ..Default::default() }),
        ..small_cfg()
    };
    learns(cfg, 3000, "drqn");
}

#[test]
fn replay_ring_and_sequences() {
    let mut rb = ReplayBuffer::new(5, 1, 0);
    // Two episodes: 0,1,2 (ends), 3,4,5,6 — capacity 5 keeps transitions 2..=6.
    for t in 0..7u32 {
        let end = t == 2 || t == 6;
        rb.push(&[t as f32], t as usize, t as f32, &[t as f32 + 0.5], t == 2, end).unwrap();
    }
    assert_eq!(rb.len(), 5);
    assert!(rb.push(&[0.0, 1.0], 0, 0.0, &[0.0], false, false).is_err());
    let mut b = Batch::default();
    rb.sample_sequences(200, 3, &mut b);
    assert_eq!(b.obs.len(), 600);
    for i in 0..200 {
        let t = b.actions[i] as f32;
        assert!((2.0..=6.0).contains(&t));
        let w = &b.obs[i * 3..i * 3 + 3];
        let nw = &b.next_obs[i * 3..i * 3 + 3];
        assert_eq!(w[2], t, "the window ends at the sampled transition");
        assert_eq!(nw[2], t + 0.5);
        assert_eq!(&nw[..2], &w[1..]);
        // Episode 2 starts at transition 3: windows never reach back into transition 2.
        let want: Vec<f32> = match t as u32 {
            2 => vec![2.0, 2.0, 2.0],
            3 => vec![3.0, 3.0, 3.0],
            4 => vec![3.0, 3.0, 4.0],
            5 => vec![3.0, 4.0, 5.0],
            _ => vec![4.0, 5.0, 6.0],
        };
        assert_eq!(w, want.as_slice());
        assert_eq!(b.terminated[i], if t == 2.0 { 1.0 } else { 0.0 });
    }
    // Every stored transition gets sampled, and seeding makes sampling repeatable.
    let mut seen = [false; 7];
    b.actions.iter().for_each(|&a| seen[a] = true);
    assert_eq!(seen, [false, false, true, true, true, true, true]);
    let mut a1 = rb.clone();
    let (mut x, mut y) = (Batch::default(), Batch::default());
    a1.sample(16, &mut x);
    let mut a2 = ReplayBuffer::from_parts(rb.to_parts()).unwrap();
    a2.sample(16, &mut y);
    assert_eq!(x, y);
}

/// The windows of `gather` and `gather_next` against the rule they implement, computed here from
/// a record of every push (the reference: walk back from the sampled transition while the
/// previous one is still stored and did not end an episode, pad with the oldest frame found; the
/// next-state window drops its oldest frame and ends at the next observation): random episode
/// lengths (1 to 9 steps), a ring of 23 transitions overwritten several times, window lengths 1
/// to 6, observations of 3 values, every stored index.
#[test]
fn replay_windows_match_the_reference_rule() {
    let (cap, d) = (23usize, 3usize);
    let mut rb = ReplayBuffer::new(cap, d, 1);
    // (obs, next_obs, episode_end) of every push, oldest first
    let mut log: Vec<(Vec<f32>, Vec<f32>, bool)> = Vec::new();
    let mut seed = 77u64;
    let mut rnd = |n: u64| {
        seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (seed >> 33) % n
    };
    let mut t = 0u32;
    for round in 0..5 {
        while log.len() < (round + 1) * 19 + 3 {
            let len = 1 + rnd(9) as usize;
            for s in 0..len {
                let o: Vec<f32> = (0..d).map(|c| (t * 10 + c as u32) as f32).collect();
                let n: Vec<f32> = o.iter().map(|v| v + 0.5).collect();
                let end = s + 1 == len;
                rb.push(&o, s, 0.0, &n, end && rnd(2) == 0, end).unwrap();
                log.push((o, n, end));
                t += 1;
            }
        }
        // the stored transitions: the last `len` pushes; ring slot of push `p` is `p % cap`
        let len = rb.len();
        let first_push = log.len() - len;
        for seq in 1..=6usize {
            let slots: Vec<usize> = (0..len).map(|q| (first_push + q) % cap).collect();
            let mut b = Batch::default();
            rb.gather(&slots, seq, &mut b);
            let mut next = Vec::new();
            rb.gather_next(&slots, seq, &mut next);
            for (q, _) in slots.iter().enumerate() {
                let p = first_push + q;
                let mut frames = vec![p];
                while frames.len() < seq {
                    let j = *frames.last().unwrap();
                    if j == first_push || log[j - 1].2 {
                        break;
                    }
                    frames.push(j - 1);
                }
                let oldest = *frames.last().unwrap();
                while frames.len() < seq {
                    frames.push(oldest);
                }
                frames.reverse();
                let want: Vec<f32> = frames.iter().flat_map(|&j| log[j].0.clone()).collect();
                let mut want_next: Vec<f32> = frames[1..].iter().flat_map(|&j| log[j].0.clone()).collect();
                want_next.extend_from_slice(&log[p].1);
                let w = seq * d;
                assert_eq!(&b.obs[q * w..(q + 1) * w], want.as_slice(), "window of push {p}, seq {seq}");
                assert_eq!(
                    &next[q * w..(q + 1) * w],
                    want_next.as_slice(),
                    "next window of push {p}, seq {seq}"
                );
            }
        }
    }
}

fn cartpole_cfg() -> DqnConfig {
    DqnConfig {
        hidden: vec![16],
        buffer_size: 2000,
        learning_starts: 300,
        train_freq: 64,
        gradient_steps: 8,
        target_update_interval: 10,
        batch_size: 16,
        dueling: true,
        double: true,
        ..DqnConfig::default()
    }
}

fn cartpole_run(out: &Path, run: &Run, resume: Option<&Path>, stop: u64) -> (Vec<f32>, bool) {
    let (mut env, eval) = (CartPole::v1(), CartPole::v1());
    let mut agent = Dqn::new(4, 2, cartpole_cfg(), 9).unwrap();
    let (r, _) = run_dqn(&mut agent, &mut env, eval, run, out, resume, stop).unwrap();
    (agent.online.params().to_vec(), r.stopped)
}

#[test]
fn same_seed_same_metrics_and_resume_reproduces_the_run() {
    let run = Run { eval_every: 500, eval_episodes: 2, checkpoint_every: 700, ..quiet(1500, 4) };
    let (a, b, c) = (tmp("a"), tmp("b"), tmp("c"));
    let (wa, _) = cartpole_run(&a, &run, None, u64::MAX);
    let (wb, _) = cartpole_run(&b, &run, None, u64::MAX);
    let ma = std::fs::read(a.join("metrics.jsonl")).unwrap();
    assert!(ma.len() > 1000, "metrics were written");
    assert_eq!(ma, std::fs::read(b.join("metrics.jsonl")).unwrap());
    assert_eq!(std::fs::read(a.join("metrics.csv")).unwrap(), std::fs::read(b.join("metrics.csv")).unwrap());
    assert_eq!(wa, wb);
    let text = String::from_utf8(ma.clone()).unwrap();
    for name in ["charts/episodic_return", "losses/td_loss", "losses/q_values", "eval/mean_return"] {
        assert!(text.contains(name), "{name} missing");
    }

    // Interrupted at 1000 (after the checkpoint at 700), resumed: the same files and weights.
    let (_, stopped) = cartpole_run(&c, &run, None, 1000);
    assert!(stopped);
    let saved = c.join("checkpoint.bin");
    let kept = tmp("ckpt");
    std::fs::create_dir_all(&kept).unwrap();
    std::fs::copy(&saved, kept.join("at700.bin")).unwrap();
    let (wc, stopped) = cartpole_run(&c, &run, Some(&kept.join("at700.bin")), u64::MAX);
    assert!(!stopped);
    assert_eq!(wc, wa, "resumed weights equal the uninterrupted run's");
    assert_eq!(std::fs::read(c.join("metrics.jsonl")).unwrap(), ma);

    // A different seed gives different metrics.
    let d = tmp("d");
    cartpole_run(&d, &Run { seed: 5, ..run.clone() }, None, u64::MAX);
    assert_ne!(std::fs::read(d.join("metrics.jsonl")).unwrap(), ma);

    // Damaged checkpoints are refused with a clear error.
    let bytes = std::fs::read(kept.join("at700.bin")).unwrap();
    let mut flipped = bytes.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x40;
    std::fs::write(kept.join("flipped.bin"), &flipped).unwrap();
    std::fs::write(kept.join("short.bin"), &bytes[..bytes.len() - 100]).unwrap();
    std::fs::write(kept.join("junk.bin"), b"not a checkpoint at all").unwrap();
    let attempt = |cfg: DqnConfig, f: &str| {
        let (mut env, eval) = (CartPole::v1(), CartPole::v1());
        let mut agent = Dqn::new(4, 2, cfg, 9).unwrap();
        run_dqn(&mut agent, &mut env, eval, &run, &tmp("e"), Some(&kept.join(f)), 0).unwrap_err()
    };
    let e = attempt(cartpole_cfg(), "flipped.bin");
    assert!(matches!(e, TrainError::Checkpoint(CheckpointError::Corrupted { .. })), "{e}");
    assert!(e.to_string().contains("corrupted checkpoint"), "{e}");
    let e = attempt(cartpole_cfg(), "short.bin");
    assert!(matches!(e, TrainError::Checkpoint(CheckpointError::Truncated { .. })), "{e}");
    assert!(e.to_string().contains("truncated") && e.to_string().contains("short.bin"), "{e}");
    assert!(matches!(
        attempt(cartpole_cfg(), "junk.bin"),
        TrainError::Checkpoint(CheckpointError::BadMagic { .. })
    ));
    // A checkpoint of another configuration is refused too.
    let e = attempt(DqnConfig { gamma: 0.5, ..cartpole_cfg() }, "at700.bin");
    assert!(matches!(e, TrainError::Checkpoint(CheckpointError::Mismatch { .. })), "{e}");

    // evaluate is deterministic for a fixed agent.
    let mut agent = Dqn::new(4, 2, cartpole_cfg(), 9).unwrap();
    let mut e1 = CartPole::v1();
    let x = evaluate(&mut agent, &mut e1, 3, 1).unwrap();
    assert_eq!(x, evaluate(&mut agent, &mut e1, 3, 1).unwrap());
    for p in [a, b, c, d, kept] {
        let _ = std::fs::remove_dir_all(p);
    }
}

/// `evaluate` gives the returns and lengths of greedy episodes stepped by hand with the same
/// seeds, also for a recurrent agent (whose window the evaluation builds from each episode's
/// observations) and in the middle of a training episode (whose window it leaves alone).
#[test]
fn evaluate_equals_stepping_by_hand() {
    let cfg =
        DqnConfig { hidden: vec![8], recurrent: Some(Recurrent { hidden: 8, seq_len: 3 }), ..cartpole_cfg() };
    let mut agent = Dqn::new(4, 2, cfg, 5).unwrap();
    let mut env = CartPole::v1();
    // a training episode under way: its acting window must survive the evaluation
    let o = env.reset(Some(1)).unwrap();
    agent.begin_episode(Phase::Train);
    let _ = agent.act(&o, 0.0).unwrap();
    let before = agent.clone();
    let got = evaluate(&mut agent, &mut CartPole::v1(), 4, 7).unwrap();
    let mut by_hand = (Vec::new(), Vec::new());
    let mut e = CartPole::v1();
    for k in 0..4u64 {
        let mut obs = e.reset(Some(rl_core::dqn::derive_seed(7, 10_000 + k))).unwrap();
        let mut window = agent.history();
        let (mut ret, mut len) = (0.0, 0u64);
        loop {
            window.push(&obs);
            let s = e.step(agent.greedy_action(&window.window()).unwrap()).unwrap();
            ret += s.reward;
            len += 1;
            obs = s.obs.clone();
            if s.done() {
                break;
            }
        }
        by_hand.0.push(ret);
        by_hand.1.push(len);
    }
    assert_eq!(got.returns, by_hand.0);
    assert_eq!(got.lengths, by_hand.1);
    let (mut x, mut y) = (rl_core::checkpoint::Sections::default(), rl_core::checkpoint::Sections::default());
    agent.save(&mut x).unwrap();
    before.save(&mut y).unwrap();
    assert_eq!(x.map["history"], y.map["history"], "the training window is untouched");
}

/// A burst of gradient steps (batches drawn up front, target values computed once per distinct
/// transition) is the same as as many single steps, for plain, Double and recurrent DQN.
#[test]
fn train_burst_equals_single_steps() {
    let cases = [
        ("plain", DqnConfig { hidden: vec![32, 32], batch_size: 16, ..DqnConfig::default() }),
        ("double_dueling", cartpole_cfg()),
        (
            "recurrent",
            DqnConfig {
                hidden: vec![8],
                batch_size: 8,
                recurrent: Some(Recurrent { hidden: 8, seq_len: 3 }),
                ..DqnConfig::default()
            },
        ),
    ];
    for (label, cfg) in cases {
        let mut a = Dqn::new(4, 2, cfg, 3).unwrap();
        let mut env = CartPole::v1();
        let mut obs = env.reset(Some(3)).unwrap();
        for _ in 0..400 {
            let act = a.random_action();
            let s = env.step(act).unwrap();
            a.remember(&obs, act, s.reward, &s.obs, s.terminated, s.done()).unwrap();
            obs = if s.done() { env.reset(None).unwrap() } else { s.obs };
        }
        let mut b = a.clone();
        let burst = a.train_burst(12).unwrap();
        let (mut l, mut q) = (0.0f64, 0.0f64);
        for _ in 0..12 {
            let ts = b.train_step().unwrap();
            l += ts.loss as f64;
            q += ts.q_mean as f64;
        }
        assert_eq!(a.n_updates, b.n_updates, "{label}");
        let worst = a
            .online
            .params()
            .iter()
            .zip(b.online.params())
            .map(|(x, y)| (x - y).abs() / y.abs().max(1e-3))
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "{label}: weights differ by {worst} (relative)");
        assert!((burst.loss - l / 12.0).abs() <= 1e-5 * (l / 12.0).abs().max(1e-3), "{label}: loss");
        assert!((burst.q_mean - q / 12.0).abs() <= 1e-5 * (q / 12.0).abs().max(1e-3), "{label}: q");
    }
}

/// rl-core's clipping follows torch's rule (`clip_grad_norm_`): a sequential f64 sum of squares,
/// scale by `max / (norm + 1e-6)` when that is below 1.
#[test]
fn clip_grad_norm_follows_torch_rule() {
    for n in [0usize, 1, 7, 8, 9, 33, 1000, 66_818] {
        let g: Vec<f32> = (0..n).map(|i| ((i * 7919 % 1000) as f32 - 500.0) * 1e-3).collect();
        for max in [0.01f32, 1.0, 1e6] {
            let mut a = g.clone();
            let na = rl_core::dqn::clip_grad_norm(&mut a, max);
            let nb = g.iter().map(|&x| x as f64 * x as f64).sum::<f64>().sqrt() as f32;
            assert_eq!(na, nb, "n {n}: norm");
            let coef = max / (nb + 1e-6);
            for (x, y) in a.iter().zip(&g) {
                let want = if coef < 1.0 { y * coef } else { *y };
                assert_eq!(x.to_bits(), want.to_bits(), "n {n} max {max}");
            }
        }
    }
}

/// A 7 × 10 layout with two obstacles (the size and shape of the BRABO study's grid).
fn seven_by_ten() -> GridConfig {
    GridConfig {
        rows: 7,
        cols: 10,
        start: (1, 1),
        goal: (5, 9),
        obstacles: vec![(2, 3), (4, 8)],
        ..GridConfig::default()
    }
}

/// A checkpoint whose acting history has the wrong length is refused before the metrics files are
/// truncated to its step: the folder of the interrupted run is left as it was.
#[test]
fn a_bad_history_is_refused_before_the_metrics_are_truncated() {
    let run = Run { checkpoint_every: 300, ..quiet(900, 4) };
    let out = tmp("bad-history");
    let (_, stopped) = cartpole_run(&out, &run, None, 700);
    assert!(stopped);
    let ckpt = out.join("checkpoint.bin");
    let mut s = rl_core::checkpoint::Sections::read(&ckpt).unwrap();
    let mut h = s.map["history"].clone();
    h.extend_from_slice(&1.0f32.to_le_bytes());
    s.put("history", h);
    s.write(&ckpt).unwrap();
    let before = std::fs::read(out.join("metrics.jsonl")).unwrap();
    let (mut env, mut agent) = (CartPole::v1(), Dqn::new(4, 2, cartpole_cfg(), 9).unwrap());
    let fingerprint = format!("{}|{run:?}", serde_json::to_string(&agent.cfg).unwrap());
    let e = resume_run(&ckpt, &out, &mut agent, &mut env, &fingerprint).err().expect("refused");
    assert!(e.to_string().contains("history"), "{e}");
    assert_eq!(std::fs::read(out.join("metrics.jsonl")).unwrap(), before, "metrics untouched");
    std::fs::remove_dir_all(&out).ok();
}

/// `all_finite` says what `iter().all(is_finite)` says: one non-finite value (NaN of either
/// sign, ±∞) at every position of lengths around its blocks of 256, subnormals and ±0 finite.
#[test]
fn all_finite_matches_the_per_value_check() {
    use rl_core::dqn::all_finite;
    for n in [0usize, 1, 7, 255, 256, 257, 600] {
        let base: Vec<f32> =
            (0..n).map(|i| [1.5, -0.0, 0.0, f32::MIN_POSITIVE / 4.0, f32::MAX][i % 5]).collect();
        assert!(all_finite(&base));
        for bad in [f32::NAN, -f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            for at in 0..n {
                let mut v = base.clone();
                v[at] = bad;
                assert_eq!(all_finite(&v), v.iter().all(|x| x.is_finite()));
                assert!(!all_finite(&v), "{bad} at {at} of {n}");
            }
        }
    }
}

/// Push `n` transitions of a `k`-frame stack over CartPole (random actions, episodes also cut at
/// random lengths of 1 to 30 steps) into every buffer of `bufs`.
fn push_stacked_cartpole(bufs: &mut [&mut ReplayBuffer], k: usize, n: usize, seed: u64) {
    let mut env = FrameStack::new(CartPole::v1(), k);
    let mut state = seed;
    let mut rnd = |m: u64| {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (state >> 33) % m
    };
    let mut obs = env.reset(Some(seed)).unwrap();
    let mut cut = 1 + rnd(30);
    let mut t = 0;
    for i in 0..n {
        let a = rnd(2) as usize;
        let s = env.step(a).unwrap();
        t += 1;
        // the last push ends its episode: the next call starts a new one
        let truncated = s.truncated || t >= cut || i + 1 == n;
        for b in bufs.iter_mut() {
            b.push(&obs, a, s.reward as f32, &s.obs, s.terminated, s.terminated || truncated).unwrap();
        }
        obs = s.obs;
        if s.terminated || truncated {
            obs = env.reset(Some(rnd(1 << 30))).unwrap();
            (cut, t) = (1 + rnd(30), 0);
        }
    }
}

/// A replay of stacked frames against whole observations: the same pushes (4 frames of CartPole,
/// episodes of 1 to 30 steps, a ring of 37 transitions overwritten many times) draw the same
/// indices and give bit-identical batches of every stored transition, at every fill level
/// checked, with `(37 + 3) / (37 · 4)` of the observation memory; taken apart and rebuilt, the
/// buffer is the same and goes on the same.
#[test]
fn stacked_replay_gives_the_batches_of_whole_observations() {
    let (cap, k, d) = (37usize, 4usize, 4usize);
    let mut whole = ReplayBuffer::new(cap, k * d, 3);
    let mut stacked = ReplayBuffer::stacked(cap, k * d, k, 3).unwrap();
    assert_eq!(stacked.frames(), k);
    for (round, n) in [5usize, 30, 40, 200, 400].into_iter().enumerate() {
        push_stacked_cartpole(&mut [&mut whole, &mut stacked], k, n, round as u64);
        assert_eq!(stacked.len(), whole.len());
        let all: Vec<usize> = (0..whole.len()).collect();
        let (mut bw, mut bs) = (Batch::default(), Batch::default());
        whole.gather(&all, 1, &mut bw);
        stacked.gather(&all, 1, &mut bs);
        whole.gather_next(&all, 1, &mut bw.next_obs);
        stacked.gather_next(&all, 1, &mut bs.next_obs);
        assert_eq!(bw.obs.len(), all.len() * k * d);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&bs.obs), bits(&bw.obs), "round {round}: observations");
        assert_eq!(bits(&bs.next_obs), bits(&bw.next_obs), "round {round}: next observations");
        assert_eq!((&bs.actions, &bs.rewards, &bs.terminated), (&bw.actions, &bw.rewards, &bw.terminated));
        // whole observations restacked give the same batches too
        let mut re = whole.clone().restack(k).unwrap();
        let mut br = Batch::default();
        re.gather(&all, 1, &mut br);
        re.gather_next(&all, 1, &mut br.next_obs);
        assert_eq!(bits(&br.obs), bits(&bw.obs), "round {round}: restacked observations");
        assert_eq!(bits(&br.next_obs), bits(&bw.next_obs), "round {round}: restacked next observations");
        let (mut x, mut y, mut z) = (Batch::default(), Batch::default(), Batch::default());
        whole.sample(64, &mut x);
        stacked.sample(64, &mut y);
        re.sample(64, &mut z);
        assert_eq!(x, y, "round {round}: sampled batches");
        assert_eq!(x, z, "round {round}: sampled batches of the restacked buffer");
        // and go on as the whole buffer
        let (mut w2, mut r2) = (whole.clone(), re);
        push_stacked_cartpole(&mut [&mut w2, &mut r2], k, 45, 99);
        let (mut x, mut z) = (Batch::default(), Batch::default());
        w2.sample(64, &mut x);
        r2.sample(64, &mut z);
        assert!(x == z, "round {round}: the restacked buffer goes on as the whole one");
    }
    assert_eq!(whole.observation_bytes(), 2 * cap * k * d * 4);
    assert_eq!(stacked.observation_bytes(), 2 * (cap + k - 1) * d * 4);
    let mut rebuilt = ReplayBuffer::from_parts(stacked.to_parts()).unwrap();
    assert_eq!(rebuilt, stacked);
    push_stacked_cartpole(&mut [&mut rebuilt, &mut whole], k, 50, 9);
    let (mut x, mut y) = (Batch::default(), Batch::default());
    whole.sample(64, &mut x);
    rebuilt.sample(64, &mut y);
    assert_eq!(x, y, "a rebuilt buffer goes on as the whole one");
    // inconsistent parts are refused, naming what is wrong
    let mut parts = stacked.to_parts();
    parts.stack.as_mut().unwrap().flags[0] ^= 2;
    let e = ReplayBuffer::from_parts(parts).unwrap_err();
    assert!(e.contains("flags of slot"), "{e}");
    // a whole buffer whose observations are not stacks is not restacked
    let mut w = ReplayBuffer::new(4, 4, 0);
    w.push(&[1., 2., 3., 4.], 0, 0.0, &[3., 4., 5., 6.], false, false).unwrap();
    let e = w.restack(2).unwrap_err();
    assert!(e.contains("slot 0") && e.contains("frame 0 of the observation"), "{e}");
    let mut parts = stacked.to_parts();
    parts.obs.pop();
    assert!(ReplayBuffer::from_parts(parts).unwrap_err().contains("inconsistent"));
}

/// What is not a frame stack, or a next observation that is not its stack's successor, is refused
/// with an error naming the frame, and leaves the buffer as it was; bad sizes are refused at
/// construction.
#[test]
fn stacked_replay_refuses_what_is_not_a_stack() {
    let mut rb = ReplayBuffer::stacked(10, 6, 3, 0).unwrap();
    // an episode's first observation must repeat its first frame (a reset's padding)
    let e = rb.push(&[1., 1., 1., 2., 1., 1.], 0, 0.0, &[1., 2., 1., 1., 3., 3.], false, false).unwrap_err();
    assert!(e.contains("frame 1 of the observation"), "{e}");
    rb.push(&[1., 1., 1., 1., 1., 1.], 0, 0.0, &[1., 1., 1., 1., 2., 2.], false, false).unwrap();
    // the next step's older frames must be the stored newest frames
    let e = rb.push(&[1., 1., 9., 9., 2., 2.], 0, 0.0, &[9., 9., 2., 2., 3., 3.], false, false).unwrap_err();
    assert!(e.contains("frame 1 of the observation"), "{e}");
    let e = rb.push(&[1., 1., 1., 1., 2., 2.], 0, 0.0, &[1., 1., 7., 7., 3., 3.], false, false).unwrap_err();
    assert!(e.contains("frame 1 of the next observation is not frame 2"), "{e}");
    assert_eq!(rb.len(), 1, "refused pushes leave the buffer unchanged");
    rb.push(&[1., 1., 1., 1., 2., 2.], 0, 0.0, &[1., 1., 2., 2., 3., 3.], false, true).unwrap();
    // after an episode end, a new stack starts
    rb.push(&[5., 5., 5., 5., 5., 5.], 1, 0.0, &[5., 5., 5., 5., 6., 6.], false, false).unwrap();
    let mut b = Batch::default();
    rb.gather(&[0, 1, 2], 1, &mut b);
    assert_eq!(b.obs, [[1.; 6], [1., 1., 1., 1., 2., 2.], [5.; 6]].concat());
    for (cap, dim, k) in [(10, 6, 1), (10, 7, 3), (10, 0, 2)] {
        assert!(ReplayBuffer::stacked(cap, dim, k, 0).unwrap_err().contains("frames"));
    }
}

fn stacked_cfg(frames: Option<usize>) -> DqnConfig {
    DqnConfig { buffer_size: 150, replay_frames: frames, ..cartpole_cfg() }
}

fn stacked_run(cfg: DqnConfig, out: &Path, run: &Run, resume: Option<&Path>, stop: u64) -> Vec<f32> {
    let mut env = FrameStack::new(CartPole::v1(), 3);
    let eval = FrameStack::new(CartPole::v1(), 3);
    let mut agent = Dqn::new(12, 2, cfg, 9).unwrap();
    run_dqn(&mut agent, &mut env, eval, run, out, resume, stop).unwrap();
    agent.online.params().to_vec()
}

/// DQN on 3 stacked CartPole frames learns the same weights, bit for bit, whether its replay
/// (150 transitions, overwritten ten times) keeps whole observations or each frame once; a run
/// stopped after its checkpoint and resumed ends with the same weights; a checkpoint of one
/// storage is refused by an agent of the other; `replay_frames` is checked.
#[test]
fn stacked_replay_trains_as_whole_observations_and_resumes() {
    let run = Run { checkpoint_every: 700, ..quiet(1500, 4) };
    let (a, b, c) = (tmp("stack-a"), tmp("stack-b"), tmp("stack-c"));
    let whole = stacked_run(stacked_cfg(None), &a, &run, None, u64::MAX);
    let frames = stacked_run(stacked_cfg(Some(3)), &b, &run, None, u64::MAX);
    assert_eq!(whole, frames);
    stacked_run(stacked_cfg(Some(3)), &c, &run, None, 1000);
    let kept = tmp("stack-ckpt");
    std::fs::create_dir_all(&kept).unwrap();
    std::fs::copy(c.join("checkpoint.bin"), kept.join("at700.bin")).unwrap();
    let resumed = stacked_run(stacked_cfg(Some(3)), &c, &run, Some(&kept.join("at700.bin")), u64::MAX);
    assert_eq!(resumed, frames, "resumed weights equal the uninterrupted run's");
    let mut agent = Dqn::new(12, 2, stacked_cfg(None), 9).unwrap();
    let sections = rl_core::checkpoint::Sections::read(&kept.join("at700.bin")).unwrap();
    let e = agent.load(&sections, &kept.join("at700.bin")).unwrap_err();
    assert!(e.to_string().contains("3 frame(s) each, this agent's as 1"), "{e}");
    // a checkpoint of whole observations is restacked by an agent that stores frames
    let d = tmp("stack-d");
    stacked_run(stacked_cfg(None), &d, &run, None, 1000);
    let path = d.join("checkpoint.bin");
    let sections = rl_core::checkpoint::Sections::read(&path).unwrap();
    let mut whole_agent = Dqn::new(12, 2, stacked_cfg(None), 9).unwrap();
    whole_agent.load(&sections, &path).unwrap();
    let mut frames_agent = Dqn::new(12, 2, stacked_cfg(Some(3)), 9).unwrap();
    frames_agent.load(&sections, &path).unwrap();
    assert_eq!(frames_agent.replay.frames(), 3);
    assert_eq!(frames_agent.replay.len(), 150);
    let (mut x, mut y) = (Batch::default(), Batch::default());
    whole_agent.replay.sample(100, &mut x);
    frames_agent.replay.sample(100, &mut y);
    assert_eq!(x, y);
    for (frames, recurrent) in [(Some(1), None), (Some(3), Some(Recurrent { hidden: 4, seq_len: 2 }))] {
        let e = Dqn::new(12, 2, DqnConfig { recurrent, ..stacked_cfg(frames) }, 9).unwrap_err();
        assert!(e.to_string().contains("replay_frames"), "{e}");
    }
    let e = Dqn::new(10, 2, stacked_cfg(Some(3)), 9).unwrap_err();
    assert!(e.to_string().contains("replay_frames 3"), "{e}");
    for p in [a, b, c, d, kept] {
        let _ = std::fs::remove_dir_all(p);
    }
}
