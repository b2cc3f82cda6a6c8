//! Diagnostic: how many hidden units of the RL-Zoo CartPole DQN are inactive for a whole batch of 64
//! (ReLU output zero for every row), and how many activations are zero, during a training run.
use rl_core::Env;
use rl_core::dqn::{Dqn, DqnConfig};
use rl_core::envs::CartPole;
use rl_core::replay::Batch;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seed: u64 = std::env::args().nth(1).map(|s| s.parse()).transpose()?.unwrap_or(0);
    let cfg = DqnConfig::default();
    let total = 50_000u64;
    let eps = cfg.epsilon_schedule(total);
    let mut agent = Dqn::new(4, 2, cfg.clone(), seed)?;
    let mut env = CartPole::v1();
    let mut obs = env.reset(Some(seed))?;
    let mut idx = Vec::new();
    let mut batch = Batch::default();
    for gs in 1..=total {
        let a = if gs <= cfg.learning_starts {
            agent.random_action()
        } else {
            agent.epsilon_greedy(&obs, eps.value(gs - 1))?
        };
        let s = env.step(a)?;
        agent.remember(&obs, a, s.reward, &s.obs, s.terminated, s.done())?;
        obs = if s.done() { env.reset(None)? } else { s.obs };
        if gs % cfg.target_update_interval == 0 {
            agent.update_target()?;
        }
        if gs % cfg.train_freq == 0 && gs > cfg.learning_starts {
            agent.train_burst(cfg.gradient_steps)?;
        }
        if gs % 5000 == 0 {
            let w1 = agent.online.param("0.weight").ok_or("w1")?.data;
            let b1 = agent.online.param("0.bias").ok_or("b1")?.data;
            let w2 = agent.online.param("2.weight").ok_or("w2")?.data;
            let b2 = agent.online.param("2.bias").ok_or("b2")?.data;
            let (mut dead1, mut dead2, mut z1, mut z2, mut nb) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for _ in 0..50 {
                idx.clear();
                agent.replay.sample_indices(64, &mut idx);
                agent.replay.gather(&idx, 1, &mut batch);
                let mut act1 = vec![false; 256];
                let mut act2 = vec![false; 256];
                for r in 0..64 {
                    let x = &batch.obs[r * 4..r * 4 + 4];
                    let h1: Vec<f32> = (0..256)
                        .map(|o| (b1[o] + (0..4).map(|i| w1[o * 4 + i] * x[i]).sum::<f32>()).max(0.0))
                        .collect();
                    let h2: Vec<f32> = (0..256)
                        .map(|o| (b2[o] + (0..256).map(|i| w2[o * 256 + i] * h1[i]).sum::<f32>()).max(0.0))
                        .collect();
                    for o in 0..256 {
                        act1[o] |= h1[o] > 0.0;
                        act2[o] |= h2[o] > 0.0;
                        z1 += (h1[o] == 0.0) as u32 as f64;
                        z2 += (h2[o] == 0.0) as u32 as f64;
                    }
                }
                dead1 += act1.iter().filter(|&&a| !a).count() as f64;
                dead2 += act2.iter().filter(|&&a| !a).count() as f64;
                nb += 1.0;
            }
            println!(
                "step {gs}: batch-dead units L1 {:.1}/256 L2 {:.1}/256; zero activations L1 {:.3} L2 {:.3}",
                dead1 / nb,
                dead2 / nb,
                z1 / (nb * 64.0 * 256.0),
                z2 / (nb * 64.0 * 256.0)
            );
        }
    }
    Ok(())
}
