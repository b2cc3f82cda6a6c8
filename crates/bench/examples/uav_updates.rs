//! Times the UAV study's gradient steps for profiling (`perf record`) and A/B runs:
//! `cargo run --release -p bench --example uav_updates -- <dqn|dueling|drqn> [updates] [warm-up]`.
//!
//! The agent is the study's (`crates/experiments/src/uav/config.rs`, as perf's `cnn_uav_81x80`, from
//! `bench::perf::work::uav_trunk`): the CNN trunk on `1 × 81 × 80` states, FC 1600 → 512 (or, for
//! DRQN, the trunk on each frame of a 4-step window and an LSTM of 512 units), nine Q-values, Adam
//! 3e-6, batch 32, MSE, the target copied every 300 updates. The replay holds 3000 transitions of
//! seeded synthetic episodes (smooth random images, 20–150 steps each), or with `UAV_REAL=1` 800
//! of random flights in the study's training course. After the warm-up updates it runs
//! `updates` more, one `train_step` each, and prints the CPU time (of the main thread, where all
//! the work runs) and wall time per update, then an FNV hash of every loss and of the final
//! parameters: the same seed gives the same hash whatever the code path, so two builds compare
//! their results bit for bit.

use anyhow::{Result, anyhow, bail};
use nets::{AdamConfig, LayerSpec, OptimizerConfig};
use rl_core::dqn::{Dqn, DqnConfig, Loss, Recurrent};
use std::time::Instant;

const W: usize = 80;
const H: usize = 81;
const ACTIONS: usize = 9;

use bench::perf::work::uav_trunk as trunk;

fn config(learner: &str, buffer: usize) -> Result<DqnConfig> {
    let (layers, recurrent) = match learner {
        "dqn" | "dueling" => {
            let mut l = trunk();
            l.push(LayerSpec::linear(1600, 512));
            l.push(LayerSpec::Relu);
            l.push(if learner == "dueling" {
                LayerSpec::Dueling { inputs: 512, actions: ACTIONS }
            } else {
                LayerSpec::linear(512, ACTIONS)
            });
            (l, None)
        }
        "drqn" => {
            let mut l = vec![LayerSpec::FoldTime];
            l.extend(trunk());
            l.push(LayerSpec::UnfoldTime { steps: 4 });
            l.push(LayerSpec::LstmLast { input_size: 1600, hidden_size: 512 });
            l.push(LayerSpec::linear(512, ACTIONS));
            (l, Some(Recurrent { hidden: 512, seq_len: 4 }))
        }
        other => bail!("learner {other}: expected dqn, dueling or drqn"),
    };
    Ok(DqnConfig {
        hidden: Vec::new(),
        dueling: learner == "dueling",
        double: false,
        recurrent,
        layers: Some(layers),
        obs_shape: Some(vec![1, H, W]),
        optimizer: OptimizerConfig::Adam(AdamConfig { lr: 3e-6, ..AdamConfig::default() }),
        gamma: 0.99,
        batch_size: 32,
        buffer_size: buffer,
        learning_starts: 200,
        train_freq: 1,
        gradient_steps: 1,
        target_update_interval: 300,
        loss: Loss::Mse,
        max_grad_norm: None,
        ..DqnConfig::default()
    })
}

/// SplitMix64 in [0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// A smooth grey image (a few drifting blobs) with a laser row of 16 distances repeated to 80.
fn frame(rng: &mut Rng, blobs: &[(f32, f32, f32)], t: f32) -> Vec<f32> {
    let mut v = vec![0.0f32; H * W];
    for y in 0..80 {
        for x in 0..W {
            let mut s = 0.3 + 0.05 * rng.next();
            for &(bx, by, r) in blobs {
                let (dx, dy) = (x as f32 - bx - t, y as f32 - by);
                s += 0.6 * (-(dx * dx + dy * dy) / (r * r)).exp();
            }
            v[y * W + x] = s.min(1.0);
        }
    }
    for k in 0..16 {
        let d = rng.next();
        for x in 0..5 {
            v[80 * W + k * 5 + x] = d;
        }
    }
    v
}

/// `n` transitions of random flights in the study's training course (camera 256 px, flights of
/// at most 150 steps, ProgressLog::Metres: the `--full` plan's environment).
fn fill_real(agent: &mut Dqn, n: usize, rng: &mut Rng) -> Result<()> {
    use rl_core::env::Env;
    use sim_worlds::uav::{ProgressLog, RewardConfig, UavConfig, UavEnv};
    let cfg = UavConfig {
        image_px: 256,
        max_steps: 150,
        parallel_render: false,
        reward: RewardConfig { progress_log: ProgressLog::Metres, ..Default::default() },
        ..UavConfig::default()
    };
    let mut env = UavEnv::new(cfg, 3).map_err(|e| anyhow!("{e}"))?;
    let mut obs = env.reset(Some(4)).map_err(|e| anyhow!("{e}"))?;
    let mut t = 0;
    for k in 0..n {
        let a = (rng.next() * ACTIONS as f32) as usize % ACTIONS;
        let s = env.step(a).map_err(|e| anyhow!("{e}"))?;
        t += 1;
        let end = s.done() || t == 150 || k + 1 == n;
        agent.remember(&obs, a, s.reward, &s.obs, s.terminated, end).map_err(|e| anyhow!("{e}"))?;
        obs = if end {
            t = 0;
            env.reset(None).map_err(|e| anyhow!("{e}"))?
        } else {
            s.obs
        };
    }
    Ok(())
}

fn fill(agent: &mut Dqn, n: usize, rng: &mut Rng) -> Result<()> {
    let mut done = 0;
    while done < n {
        let len = 20 + (rng.next() * 130.0) as usize;
        let blobs: Vec<(f32, f32, f32)> =
            (0..3).map(|_| (rng.next() * 80.0, rng.next() * 80.0, 4.0 + rng.next() * 12.0)).collect();
        let mut obs = frame(rng, &blobs, 0.0);
        for t in 0..len {
            let next = frame(rng, &blobs, (t + 1) as f32);
            let end = t + 1 == len || done + 1 == n;
            let a = (rng.next() * ACTIONS as f32) as usize % ACTIONS;
            let r = f64::from(rng.next()) - 0.5;
            agent.remember(&obs, a, r, &next, end && rng.next() < 0.5, end).map_err(|e| anyhow!("{e}"))?;
            obs = next;
            done += 1;
            if end {
                break;
            }
        }
    }
    Ok(())
}

/// CPU seconds of the main thread, where all the work runs (`/proc/thread-self/schedstat`, ns;
/// falls back to the process's user + system ticks of `/proc/self/stat`).
fn cpu_s() -> f64 {
    if let Some(ns) = std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()))
    {
        return ns * 1e-9;
    }
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let rest = s.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // fields after the command: state(0) ... utime(11) stime(12)
    (tick(11) + tick(12)) / 100.0
}

fn fnv(h: &mut u64, bits: u32) {
    for b in bits.to_le_bytes() {
        *h ^= u64::from(b);
        *h = h.wrapping_mul(0x100_0000_01b3);
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let learner = args.first().map(String::as_str).unwrap_or("drqn");
    if learner == "parts" {
        return parts(args.get(1).and_then(|s| s.parse().ok()).unwrap_or(5));
    }
    let updates: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let warm: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    let real = std::env::var("UAV_REAL").is_ok_and(|v| v == "1");
    let buffer = if real { 800 } else { 3000 };
    let mut agent = Dqn::new(H * W, ACTIONS, config(learner, buffer)?, 7).map_err(|e| anyhow!("{e}"))?;
    let mut rng = Rng(11);
    if real {
        fill_real(&mut agent, buffer, &mut rng)?;
    } else {
        fill(&mut agent, buffer, &mut rng)?;
    }
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for _ in 0..warm {
        let s = agent.train_step().map_err(|e| anyhow!("{e}"))?;
        fnv(&mut h, s.loss.to_bits());
    }
    let (c0, t0) = (cpu_s(), Instant::now());
    for k in 0..updates {
        let s = agent.train_step().map_err(|e| anyhow!("{e}"))?;
        fnv(&mut h, s.loss.to_bits());
        fnv(&mut h, s.q_mean.to_bits());
        if (warm + k + 1).is_multiple_of(300) {
            agent.update_target().map_err(|e| anyhow!("{e}"))?;
        }
    }
    let (cpu, wall) = (cpu_s() - c0, t0.elapsed().as_secs_f64());
    let mut hp = 0xcbf2_9ce4_8422_2325u64;
    for &p in agent.online.params() {
        fnv(&mut hp, p.to_bits());
    }
    println!(
        "{learner} simd {} updates {updates}: {:.1} CPU-ms/update, {:.1} wall-ms/update; losses {h:016x} params {hp:016x}",
        simd::level(),
        cpu * 1e3 / updates as f64,
        wall * 1e3 / updates as f64
    );
    Ok(())
}

/// `parts`: CPU time of the pieces of a DRQN update on its shapes, each alone.
fn parts(reps: usize) -> Result<()> {
    use nets::{Mode, Sequential, Tensor};
    let mut rng = Rng(5);
    let only = std::env::var("UAV_PARTS").unwrap_or_default();
    let time = |name: &str, f: &mut dyn FnMut() -> Result<()>| -> Result<()> {
        if !only.is_empty() && !name.contains(only.as_str()) {
            return Ok(());
        }
        f()?;
        let c0 = cpu_s();
        for _ in 0..reps {
            f()?;
        }
        println!("{name:40} {:8.2} CPU-ms", (cpu_s() - c0) * 1e3 / reps as f64);
        Ok(())
    };
    let frames = |n: usize, rng: &mut Rng| -> Tensor {
        let d: Vec<f32> = (0..n * H * W).map(|_| rng.next()).collect();
        Tensor::new(vec![n, 1, H, W], d).unwrap_or_else(|_| Tensor::zeros(&[n, 1, H, W]))
    };
    for n in [32usize, 128] {
        let mut net = Sequential::new(&trunk(), 1)?;
        let x = frames(n, &mut rng);
        let g = Tensor::new(vec![n, 1600], (0..n * 1600).map(|_| rng.next() - 0.5).collect())?;
        time(&format!("trunk eval fwd, {n} frames"), &mut || {
            net.forward_ref(&x, Mode::Eval)?;
            Ok(())
        })?;
        time(&format!("trunk train fwd+bwd, {n} frames"), &mut || {
            net.forward_ref(&x, Mode::Train)?;
            net.backward_params_replace(&g)?;
            Ok(())
        })?;
    }
    let head = [LayerSpec::LstmLast { input_size: 1600, hidden_size: 512 }, LayerSpec::linear(512, ACTIONS)];
    let mut net = Sequential::new(&head, 1)?;
    // a ReLU's output with a third of the features zero throughout the batch (as the trunk's on
    // the study's frames: 550-590 of 1600) and half of the values zero
    let x = Tensor::new(
        vec![32, 4, 1600],
        (0..32 * 4 * 1600)
            .map(|q| {
                let v = rng.next();
                if q % 1600 % 3 == 0 || v < 0.25 { 0.0 } else { v }
            })
            .collect(),
    )?;
    let g = Tensor::new(vec![32, ACTIONS], (0..32 * ACTIONS).map(|_| rng.next() - 0.5).collect())?;
    time("lstm+linear eval fwd", &mut || {
        net.forward_ref(&x, Mode::Eval)?;
        Ok(())
    })?;
    time("lstm+linear fwd+bwd (with dx)", &mut || {
        net.forward_ref(&x, Mode::Train)?;
        net.backward_ref(&g)?;
        Ok(())
    })?;
    // as in the DRQN: the LSTM after the trunk's ReLU (here a ReLU alone, the identity on these
    // inputs), its gradients stored, its input gradient computed
    let after_relu = [LayerSpec::Relu, head[0].clone(), head[1].clone()];
    let mut drqn_head = Sequential::new(&after_relu, 1)?;
    time("lstm after relu fwd+bwd (replace)", &mut || {
        drqn_head.forward_ref(&x, Mode::Train)?;
        drqn_head.backward_params_replace(&g)?;
        Ok(())
    })?;
    let mut opt = nets::Adam::new(AdamConfig { lr: 3e-6, ..AdamConfig::default() });
    use nets::Optimizer;
    time("adam over lstm+linear", &mut || {
        opt.step(&mut net)?;
        Ok(())
    })?;
    Ok(())
}
