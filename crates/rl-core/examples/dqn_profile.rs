//! Times the parts of DQN's RL-Zoo CartPole update (for profiling): a full gradient step, one batch
//! step within a burst of 128, one batch forward of the target network, one greedy action, and one replay sample; prints one JSON line with
//! median microseconds per call.
//!
//! `cargo run --release -p rl-core --example dqn_profile -- [--reps N]`; `DQN_PROFILE=bursts|steps|fill`
//! instead runs a fixed amount of work (for `perf stat`).

use rl_core::Env;
use rl_core::dqn::{Dqn, DqnConfig};
use rl_core::envs::CartPole;
use rl_core::replay::Batch;
use std::time::Instant;

fn median_us(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut reps = 2000usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--reps" {
            reps = args.next().ok_or("--reps needs a value")?.parse()?;
        }
    }
    let mut agent = Dqn::new(4, 2, DqnConfig::default(), 0)?;
    let mut env = CartPole::v1();
    let mut obs = env.reset(Some(0))?;
    for _ in 0..20_000 {
        let a = agent.random_action();
        let s = env.step(a)?;
        agent.remember(&obs, a, s.reward, &s.obs, s.terminated, s.done())?;
        obs = if s.done() { env.reset(None)? } else { s.obs };
    }
    // Fixed work for `perf stat` (CPU time and instructions are robust on a loaded machine):
    // DQN_PROFILE=bursts runs 20 bursts of 128 steps, DQN_PROFILE=steps the same 2560 single steps.
    match std::env::var("DQN_PROFILE").as_deref() {
        Ok("bursts") => {
            for _ in 0..20 {
                std::hint::black_box(agent.train_burst(128)?);
            }
            return Ok(());
        }
        Ok("steps") => {
            for _ in 0..20 * 128 {
                std::hint::black_box(agent.train_step()?);
            }
            return Ok(());
        }
        Ok("fill") => return Ok(()),
        _ => {}
    }
    let mut t_train = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t = Instant::now();
        std::hint::black_box(agent.train_step()?);
        t_train.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let mut t_burst = Vec::new();
    for _ in 0..(reps / 128).max(3) {
        let t = Instant::now();
        std::hint::black_box(agent.train_burst(128)?);
        t_burst.push(t.elapsed().as_secs_f64() * 1e6 / 128.0);
    }
    let mut t_after = Vec::new();
    for _ in 0..128 {
        let t = Instant::now();
        std::hint::black_box(agent.train_step()?);
        t_after.push(t.elapsed().as_secs_f64() * 1e6);
    }
    eprintln!("train_step after the bursts: {:.2} us", median_us(t_after));
    let mut t_greedy = Vec::with_capacity(reps);
    for i in 0..reps {
        let x = [0.01 * i as f32, 0.1, -0.02, 0.3];
        let t = Instant::now();
        std::hint::black_box(agent.greedy_action(&x)?);
        t_greedy.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let mut t_sample = Vec::with_capacity(reps);
    let mut b = Batch::default();
    for _ in 0..reps {
        let t = Instant::now();
        agent.replay.sample(64, &mut b);
        std::hint::black_box(&b);
        t_sample.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let mut t_target = Vec::with_capacity(reps);
    let x = nets::Tensor::new(vec![64, 4], b.next_obs.clone())?;
    for _ in 0..reps {
        let t = Instant::now();
        std::hint::black_box(agent.target.forward_ref(&x, nets::Mode::Eval)?);
        t_target.push(t.elapsed().as_secs_f64() * 1e6);
    }
    for m in [64usize, 128, 256, 512, 1024, 4096] {
        let x = nets::Tensor::new(vec![m, 4], (0..m * 4).map(|i| (i % 13) as f32 * 0.01).collect())?;
        let mut t = Vec::new();
        for _ in 0..(20_000 / m).max(5) {
            let t0 = Instant::now();
            std::hint::black_box(agent.target.forward_ref(&x, nets::Mode::Eval)?);
            t.push(t0.elapsed().as_secs_f64() * 1e6 / m as f64 * 64.0);
        }
        eprintln!("target forward rows {m}: {:.2} us per 64 rows", median_us(t));
    }
    println!(
        "{{\"train_step_us\": {:.2}, \"burst128_per_step_us\": {:.2}, \"target_forward_b64_us\": {:.2}, \"greedy_us\": {:.2}, \"sample_b64_us\": {:.2}}}",
        median_us(t_train),
        median_us(t_burst),
        median_us(t_target),
        median_us(t_greedy),
        median_us(t_sample)
    );
    Ok(())
}
