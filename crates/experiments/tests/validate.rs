//! `runner train` configs with bad values are refused before any step, by the bounds of the
//! rl-core config types that `run_training` builds: NaN or negative learning rates, NaN γ, ε above
//! 1, an empty replay buffer, a zero episode limit on the grid, zero final evaluation episodes,
//! zero bins, start == goal, zero or endless step budgets. Each error names the key.

use experiments::train::{Algo, EnvName, TrainConfig, run_training};
use rl_core::envs::GridConfig;

fn refused(cfg: TrainConfig, key: &str) {
    let out =
        std::env::temp_dir().join(format!("exp-validate-{}-{}", std::process::id(), key.replace(' ', "_")));
    let e = match run_training(&TrainConfig { progress: false, ..cfg }, &out) {
        Ok(s) => panic!("{key}: accepted, summary {s:?}"),
        Err(e) => format!("{e:#}"),
    };
    assert!(e.contains(key), "{key}: {e}");
    assert!(!out.join("summary.json").exists(), "{key}: a summary was written");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_train_configs_are_refused_naming_the_key() {
    let d = TrainConfig::default;
    let mut c = d();
    c.dqn.optimizer = nets::OptimizerConfig::Adam(nets::AdamConfig { lr: f32::NAN, ..Default::default() });
    refused(c, "optimizer.lr = NaN");
    let mut c = d();
    c.dqn.optimizer = nets::OptimizerConfig::Adam(nets::AdamConfig { lr: -5.0, ..Default::default() });
    refused(c, "optimizer.lr = -5");
    let mut c = d();
    c.dqn.gamma = f32::NAN;
    refused(c, "gamma = NaN");
    let mut c = d();
    c.dqn.exploration_final_eps = 2.0;
    refused(c, "exploration_final_eps = 2");
    let mut c = d();
    c.dqn.buffer_size = 0;
    refused(c, "buffer_size = 0");
    let mut c = d();
    c.dqn.buffer_size = 1_000_000_000_000;
    refused(c, "this machine has");
    refused(TrainConfig { steps: 0, ..d() }, "steps = 0");
    refused(TrainConfig { steps: u64::MAX, ..d() }, "steps = 18446744073709551615");
    let grid = TrainConfig { env: EnvName::Gridworld, algo: Algo::QLearning, ..d() };
    refused(TrainConfig { grid_max_steps: 0, ..grid.clone() }, "grid_max_steps = 0");
    refused(TrainConfig { eval_episodes: 0, ..d() }, "eval_episodes = 0");
    refused(TrainConfig { cartpole_bins: [3, 0, 12, 12], ..d() }, "cartpole_bins[1] = 0");
    let g = GridConfig { start: (1, 1), goal: (1, 1), ..GridConfig::default() };
    refused(TrainConfig { grid: g, ..grid.clone() }, "start and goal are the same cell");
    let mut c = grid;
    c.q_learning.alpha = f64::NAN;
    refused(c, "alpha = NaN");
}
