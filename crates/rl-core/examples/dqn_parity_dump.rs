//! Dumps what `tools/sb3_dqn_parity.py` needs to replay our DQN update inside Stable-Baselines3's own
//! `DQN.train`: the initial online weights, the replay batches of two bursts of gradient steps (RL-Zoo
//! CartPole settings, a hard target update between them), and our losses and final weights.
//!
//! `cargo run --release -p rl-core --example dqn_parity_dump -- OUT.json [--steps-per-burst N]`

use rl_core::Env;
use rl_core::dqn::{Dqn, DqnConfig};
use rl_core::envs::CartPole;
use rl_core::replay::Batch;
use serde_json::{Value, json};

fn named(net: &nets::Sequential) -> Value {
    let mut m = serde_json::Map::new();
    for t in net.named_params() {
        m.insert(t.name.clone(), json!({"shape": t.tensor.shape(), "data": t.tensor.data()}));
    }
    Value::Object(m)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = args.next().ok_or("usage: dqn_parity_dump OUT.json [--steps-per-burst N]")?;
    let mut per_burst = 128usize;
    while let Some(a) = args.next() {
        if a == "--steps-per-burst" {
            per_burst = args.next().ok_or("--steps-per-burst needs a value")?.parse()?;
        }
    }
    let mut agent = Dqn::new(4, 2, DqnConfig::default(), 0)?;
    let mut env = CartPole::v1();
    let mut obs = env.reset(Some(0))?;
    for _ in 0..3000 {
        let a = agent.random_action();
        let s = env.step(a)?;
        agent.remember(&obs, a, s.reward, &s.obs, s.terminated, s.done())?;
        obs = if s.done() { env.reset(None)? } else { s.obs };
    }
    let params0 = named(&agent.online);
    let mut bursts = Vec::new();
    for burst in 0..2 {
        if burst > 0 {
            agent.update_target()?;
        }
        let mut batches = Vec::new();
        let mut losses = Vec::new();
        for _ in 0..per_burst {
            // The agent's next sample: same buffer, same stream.
            let mut rep = agent.replay.clone();
            let mut b = Batch::default();
            rep.sample(agent.cfg.batch_size, &mut b);
            batches.push(json!({
                "obs": b.obs, "next_obs": b.next_obs, "actions": b.actions,
                "rewards": b.rewards, "terminated": b.terminated,
            }));
            losses.push(agent.train_step()?.loss);
        }
        bursts.push(json!({"batches": batches, "losses": losses, "params_after": named(&agent.online)}));
    }
    let doc = json!({"params0": params0, "bursts": bursts});
    std::fs::write(&out, serde_json::to_vec(&doc)?)?;
    println!("wrote {out}");
    Ok(())
}
