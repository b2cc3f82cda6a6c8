//! Tabular Q-learning on the BRABO grid world: environment steps per second on one core.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rl_core::envs::{GridConfig, GridWorld};
use rl_core::tabular::{Identity, QLearning, QLearningConfig};
use rl_core::{Env, Schedule};
use std::hint::black_box;

const STEPS: u64 = 1_000_000;

fn bench(c: &mut Criterion) {
    let mut env = GridWorld::new(GridConfig::brabo()).expect("brabo grid");
    let disc = Identity { n: env.n_states() };
    let cfg = QLearningConfig {
        alpha: 0.5,
        gamma: 0.99,
        epsilon: Schedule::constant(0.1),
        max_steps_per_episode: 300,
        ..QLearningConfig::default()
    };
    let mut agent = QLearning::new(env.n_states(), env.action_space().n().unwrap_or(4), cfg);
    let mut g = c.benchmark_group("tabular");
    g.throughput(Throughput::Elements(STEPS));
    g.bench_function("q_learning_grid_1M_steps", |b| {
        b.iter(|| {
            let start = agent.total_steps();
            while agent.total_steps() - start < STEPS {
                black_box(agent.train_episode(&mut env, &disc).expect("valid actions"));
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
