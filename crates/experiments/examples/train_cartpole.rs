//! DQN on CartPole-v1 with RL-Zoo's settings for several seeds; prints one JSON line per seed and a
//! final line with the count of seeds whose greedy evaluation mean (20 episodes) reaches 475.
//!
//! `cargo run --release -p experiments --example train_cartpole -- [--seeds 0,1,2,3,4] [--steps 50000]
//! [--out DIR]`; a rerun into the same `--out` reuses the finished seeds (another configuration
//! there is refused).

use anyhow::Context;
use experiments::train::{TrainConfig, run_training_with};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let mut seeds: Vec<u64> = vec![0, 1, 2, 3, 4];
    let mut steps = 50_000u64;
    let mut out = PathBuf::from("target/train_cartpole");
    let mut config: Option<PathBuf> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--seeds" => {
                seeds = val()?
                    .split(',')
                    .map(|s| {
                        s.trim().parse::<u64>().with_context(|| format!("--seeds: `{s}` is not a number"))
                    })
                    .collect::<anyhow::Result<_>>()?
            }
            "--steps" => steps = val()?.parse().context("--steps: expected a number")?,
            "--out" => out = PathBuf::from(val()?),
            "--config" => config = Some(PathBuf::from(val()?)),
            other => anyhow::bail!("unknown argument `{other}` (expected --seeds, --steps, --out, --config)"),
        }
    }
    let base = match &config {
        Some(p) => TrainConfig::load(p)?,
        None => TrainConfig::default(),
    };
    let mut solved = 0;
    for &seed in &seeds {
        let cfg = TrainConfig { seed, steps, progress: false, ..base.clone() };
        // A rerun resumes: finished seeds are read back, an interrupted one continues.
        let s = run_training_with(&cfg, &out.join(format!("seed{seed}")), true, false)?;
        if s.eval_mean_return >= 475.0 {
            solved += 1;
        }
        println!("{}", serde_json::to_string(&s)?);
    }
    println!("{}", serde_json::json!({"seeds": seeds.len(), "eval_mean_ge_475": solved}));
    Ok(())
}
