//! Q-learning and SARSA find the shortest path on the BRABO 7 × 10 grid with obstacles (2,3), (4,8).

use rl_core::Schedule;
use rl_core::envs::gridworld::{GridConfig, GridWorld, Shaping};
use rl_core::tabular::{
    Discretiser, Identity, Per, QLearning, QLearningConfig, Sarsa, SarsaConfig, UniformBins, greedy_rollout,
};

fn grid(shaping: Shaping) -> GridWorld {
    GridWorld::new(GridConfig { shaping, ..GridConfig::brabo() }).unwrap()
}

fn check_path(env: &mut GridWorld, q: &rl_core::tabular::QTable, label: &str) {
    let disc = Identity { n: env.n_states() };
    let best = env.shortest_path_len().unwrap();
    let (path, _ret, reached) = greedy_rollout(env, &disc, q, None, 100).unwrap();
    assert!(reached, "{label}: greedy path does not reach the goal: {path:?}");
    assert_eq!(
        path.len() - 1,
        best,
        "{label}: path {:?}",
        path.iter().map(|&c| env.cell_rc(c)).collect::<Vec<_>>()
    );
    assert_eq!(*path.last().unwrap(), env.goal_index());
}

#[test]
fn q_learning_finds_the_shortest_path() {
    for (shaping, gamma, seed) in [
        (Shaping::Potential { gamma: 1.0 }, 0.9, 3),
        (Shaping::Potential { gamma: 1.0 }, 0.9, 4),
        (Shaping::Closer, 0.5, 3),
    ] {
        let mut env = grid(shaping);
        let cfg = QLearningConfig {
            alpha: 0.5,
            gamma,
            epsilon: Schedule::linear(1.0, 0.01, 1500),
            epsilon_per: Per::Episode,
            episodes: 2000,
            max_steps_per_episode: 100,
            seed,
            ..QLearningConfig::default()
        };
        let mut agent = QLearning::new(env.n_states(), 4, cfg);
        let run = agent.train(&mut env, &Identity { n: 70 }).unwrap();
        assert_eq!(run.episodes.len(), 2000);
        assert_eq!(run.total_steps, run.episodes.iter().map(|e| e.steps).sum::<u64>());
        check_path(&mut env, agent.q(), &format!("q-learning {shaping:?}"));
    }
}

#[test]
fn sarsa_finds_the_shortest_path() {
    for seed in [1, 2, 5] {
        let mut env = grid(Shaping::Potential { gamma: 1.0 });
        let cfg = SarsaConfig {
            alpha: 0.5,
            gamma: 0.9,
            epsilon: Schedule::linear(1.0, 0.0, 2500),
            episodes: 3000,
            max_steps_per_episode: 100,
            seed,
            ..SarsaConfig::default()
        };
        let mut agent = Sarsa::new(env.n_states(), 4, cfg);
        agent.train(&mut env, &Identity { n: 70 }).unwrap();
        check_path(&mut env, agent.q(), &format!("sarsa seed {seed}"));
    }
}

#[test]
fn the_papers_closer_reward_is_farmed_with_gamma_099() {
    // With the paper's "+5 closer" and γ 0.99, stepping back and forth (+5 every two steps) is worth
    // more than the goal, so greedy Q-learning never ends the episode: the reason for the potential
    // variant.
    let mut env = grid(Shaping::Closer);
    let cfg = QLearningConfig {
        alpha: 0.5,
        gamma: 0.99,
        epsilon: Schedule::linear(1.0, 0.01, 1500),
        epsilon_per: Per::Episode,
        episodes: 2000,
        max_steps_per_episode: 100,
        seed: 3,
        ..QLearningConfig::default()
    };
    let mut agent = QLearning::new(70, 4, cfg);
    agent.train(&mut env, &Identity { n: 70 }).unwrap();
    let (_, _, reached) = greedy_rollout(&mut env, &Identity { n: 70 }, agent.q(), None, 100).unwrap();
    assert!(!reached);
}

#[test]
fn same_seed_same_table_and_epsilon_schedules() {
    let train = |seed| {
        let mut env = grid(Shaping::Closer);
        let cfg =
            QLearningConfig { episodes: 50, max_steps_per_episode: 50, seed, ..QLearningConfig::default() };
        let mut a = QLearning::new(70, 4, cfg);
        a.train(&mut env, &Identity { n: 70 }).unwrap();
        a.q().clone()
    };
    assert_eq!(train(1), train(1));
    assert_ne!(train(1), train(2));

    assert_eq!(Schedule::constant(0.1).value(1_000_000), 0.1);
    let l = Schedule::linear(1.0, 0.04, 8000);
    assert_eq!(l.value(0), 1.0);
    assert!((l.value(4000) - 0.52).abs() < 1e-12);
    assert_eq!(l.value(8000), 0.04);
    assert_eq!(l.value(100_000), 0.04);
    let e = Schedule::Exponential { start: 1.0, end: 0.05, decay: 0.5 };
    assert_eq!(e.value(2), 0.25);
    assert_eq!(e.value(10), 0.05);
    let inv = Schedule::InverseStep { start: 0.9, end: 0.1, n: 100 };
    assert!((inv.value(10) - 0.8).abs() < 1e-12);
    assert_eq!(inv.value(1000), 0.1);
    let parsed: Schedule =
        toml::from_str("kind = \"linear\"\nstart = 1.0\nend = 0.01\nduration = 10\n").unwrap();
    assert_eq!(parsed, Schedule::linear(1.0, 0.01, 10));
}

#[test]
fn uniform_bins_match_the_q_vs_dqn_quantisation() {
    let d = UniformBins::new(vec![140.0; 3], vec![440.0; 3], vec![60; 3]).unwrap();
    assert_eq!(d.n_states(), 216_000);
    assert_eq!(d.index(&vec![140.0, 140.0, 140.0]), 0);
    assert_eq!(d.index(&vec![100.0, 144.9, 145.0]), 1);
    assert_eq!(d.index(&vec![500.0, 440.0, 439.9]), 216_000 - 1);
    assert_eq!(d.index(&vec![145.0, 140.0, 140.0]), 3600);
    assert!(UniformBins::new(vec![1.0], vec![1.0], vec![3]).is_err());
}
