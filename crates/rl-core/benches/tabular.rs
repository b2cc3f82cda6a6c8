//! Tabular Q-learning on the BRABO grid world through the training loop: environment steps per
//! second on one core.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rl_core::envs::{GridConfig, GridWorld};
use rl_core::tabular::{Identity, Tabular, TabularConfig};
use rl_core::train::{Budget, Plan, train};
use rl_core::{Env, Schedule};
use std::hint::black_box;

const STEPS: u64 = 1_000_000;

fn bench(c: &mut Criterion) {
    let mut env = GridWorld::new(seven_by_ten()).expect("brabo grid");
    let cfg = TabularConfig {
        alpha: 0.5,
        gamma: 0.99,
        epsilon: Schedule::constant(0.1),
        max_steps_per_episode: 300,
        ..TabularConfig::default()
    };
    let n_actions = env.action_space().n().unwrap_or(4);
    let mut agent = Tabular::new(Identity { n: env.n_states() }, n_actions, cfg.clone());
    let plan = Plan {
        budget: Budget::Steps { total: STEPS, max_episode_steps: Some(cfg.max_steps_per_episode) },
        explore: cfg.explore(),
        reset_seed: None,
    };
    let mut g = c.benchmark_group("tabular");
    g.throughput(Throughput::Elements(STEPS));
    g.bench_function("q_learning_grid_1M_steps", |b| {
        b.iter(|| black_box(train(&mut agent, &mut env, &plan, &mut []).expect("valid actions")))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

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
