//! Q-learning and SARSA (one [`Tabular`] type) find the shortest path on the BRABO 7 × 10 grid
//! with obstacles (2,3), (4,8); through the one loop they equal the update formulas written out by
//! hand, bit for bit.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rl_core::Schedule;
use rl_core::agent::Transition;
use rl_core::envs::gridworld::{GridConfig, GridWorld, Shaping};
use rl_core::tabular::{Discretiser, Identity, Per, QTable, Tabular, TabularConfig, UniformBins, UpdateRule};
use rl_core::train::{
    Control, EvalHook, EvalPlan, EvalSeeds, Plan, RunSummary, TrainError, evaluate_with, train,
};
use rl_core::{Env, Step, TimeLimit};

fn grid(shaping: Shaping) -> GridWorld {
    GridWorld::new(GridConfig { shaping, ..seven_by_ten() }).unwrap()
}

fn train_tab(env: &mut GridWorld, cfg: TabularConfig) -> (Tabular<Identity>, RunSummary) {
    let mut agent = Tabular::new(Identity { n: env.n_states() }, 4, cfg.clone());
    let plan = Plan { budget: cfg.budget(), explore: cfg.explore(), reset_seed: Some(cfg.seed) };
    let r = train(&mut agent, env, &plan, &mut []).unwrap();
    (agent, r)
}

/// Records the greedy path (states after each step).
struct Path(Vec<usize>);
impl EvalHook<GridWorld> for Path {
    fn on_step(&mut self, _env: &GridWorld, t: &Transition<'_, usize>) -> Result<Control, TrainError> {
        self.0.push(*t.next_obs);
        Ok(Control::Continue)
    }
}

/// The greedy path from the start (at most 100 steps) and whether it reached the goal.
fn greedy_path(env: &mut GridWorld, agent: &mut Tabular<Identity>) -> (Vec<usize>, bool) {
    let mut p = Path(vec![env.start_index()]);
    let plan = EvalPlan { seeds: EvalSeeds::Continue(1), max_steps: 100 };
    let r = evaluate_with(agent, env, &plan, &mut p).unwrap();
    (p.0, r.terminated[0])
}

fn check_path(env: &mut GridWorld, agent: &mut Tabular<Identity>, label: &str) {
    let best = env.shortest_path_len().unwrap();
    let (path, reached) = greedy_path(env, agent);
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
        let cfg = TabularConfig {
            alpha: 0.5,
            gamma,
            epsilon: Schedule::linear(1.0, 0.01, 1500),
            epsilon_per: Per::Episode,
            episodes: 2000,
            max_steps_per_episode: 100,
            seed,
            ..TabularConfig::default()
        };
        let (mut agent, run) = train_tab(&mut env, cfg);
        assert_eq!(run.episodes, 2000);
        check_path(&mut env, &mut agent, &format!("q-learning {shaping:?}"));
    }
}

#[test]
fn sarsa_finds_the_shortest_path() {
    for seed in [1, 2, 5] {
        let mut env = grid(Shaping::Potential { gamma: 1.0 });
        let cfg = TabularConfig {
            rule: UpdateRule::Sarsa,
            alpha: 0.5,
            gamma: 0.9,
            epsilon: Schedule::linear(1.0, 0.0, 2500),
            epsilon_per: Per::Episode,
            episodes: 3000,
            max_steps_per_episode: 100,
            seed,
            ..TabularConfig::default()
        };
        let (mut agent, _) = train_tab(&mut env, cfg);
        check_path(&mut env, &mut agent, &format!("sarsa seed {seed}"));
    }
}

#[test]
fn the_papers_closer_reward_is_farmed_with_gamma_099() {
    // With the paper's "+5 closer" and γ 0.99, stepping back and forth (+5 every two steps) is worth
    // more than the goal, so greedy Q-learning never ends the episode: the reason for the potential
    // variant.
    let mut env = grid(Shaping::Closer);
    let cfg = TabularConfig {
        alpha: 0.5,
        gamma: 0.99,
        epsilon: Schedule::linear(1.0, 0.01, 1500),
        epsilon_per: Per::Episode,
        episodes: 2000,
        max_steps_per_episode: 100,
        seed: 3,
        ..TabularConfig::default()
    };
    let (mut agent, _) = train_tab(&mut env, cfg);
    assert!(!greedy_path(&mut env, &mut agent).1);
}

/// The two updates as the textbook writes them (and as rl-core's former separate Q-learning and
/// SARSA agents ran them): one episode at a time, ε-greedy from one ChaCha8 stream (coin first, no
/// draw at ε 0), SARSA drawing `a'` before its update, also on an episode's last step.
fn reference(env: &mut GridWorld, cfg: &TabularConfig) -> (QTable, Vec<(f64, u64)>) {
    let mut q = QTable::new(env.n_states(), 4, cfg.init_q);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let pick = |rng: &mut ChaCha8Rng, q: &QTable, s: usize, eps: f64| {
        if eps > 0.0 && rng.random::<f64>() < eps { rng.random_range(0..4) } else { q.greedy(s) }
    };
    let eps =
        |ep: u64, steps: u64| cfg.epsilon.value(if cfg.epsilon_per == Per::Episode { ep } else { steps });
    let (mut steps, mut episodes) = (0u64, Vec::new());
    for ep in 0..cfg.episodes {
        let mut s = env.reset(if ep == 0 { Some(cfg.seed) } else { None }).unwrap();
        // SARSA picks its first action at the reset, Q-learning at the top of each step
        let mut next_a = (cfg.rule == UpdateRule::Sarsa).then(|| pick(&mut rng, &q, s, eps(ep, steps)));
        let (mut ret, mut len) = (0.0, 0u64);
        while len < cfg.max_steps_per_episode {
            let a = next_a.take().unwrap_or_else(|| pick(&mut rng, &q, s, eps(ep, steps)));
            let Step { obs: s2, reward: r, terminated, truncated } = env.step(a).unwrap();
            steps += 1;
            len += 1;
            ret += r;
            let (next, a2) = match cfg.rule {
                UpdateRule::QLearning => (q.max(s2), None),
                UpdateRule::Sarsa => {
                    let a2 = pick(&mut rng, &q, s2, eps(ep, steps));
                    (q.get(s2, a2), Some(a2))
                }
            };
            let target = if terminated { r } else { r + cfg.gamma * next };
            let i = s * 4 + a;
            q.q[i] += cfg.alpha * (target - q.q[i]);
            if terminated || truncated {
                break;
            }
            s = s2;
            next_a = a2;
        }
        episodes.push((ret, len));
    }
    (q, episodes)
}

/// Each training episode's return and length.
#[derive(Default)]
struct Episodes(Vec<(f64, u64)>);
impl rl_core::train::Callback<usize> for Episodes {
    fn on_episode_end(
        &mut self,
        _cx: &mut rl_core::train::Ctx<'_, usize>,
        ep: &rl_core::train::EpisodeEnd,
    ) -> Result<(), TrainError> {
        self.0.push((ep.ret, ep.len));
        Ok(())
    }
}

#[test]
fn one_type_equals_the_hand_written_updates_bit_for_bit() {
    let small = GridConfig {
        rows: 4,
        cols: 5,
        start: (1, 1),
        goal: (4, 5),
        obstacles: vec![(2, 2), (3, 4)],
        shaping: Shaping::Closer,
        ..seven_by_ten()
    };
    for rule in [UpdateRule::QLearning, UpdateRule::Sarsa] {
        for (epsilon, per) in [
            (Schedule::linear(1.0, 0.05, 150), Per::Episode),
            (Schedule::linear(1.0, 0.0, 3000), Per::Step),
            (Schedule::constant(0.0), Per::Step),
        ] {
            let cfg = TabularConfig {
                rule,
                alpha: 0.3,
                gamma: 0.95,
                epsilon,
                epsilon_per: per,
                episodes: 200,
                max_steps_per_episode: 40,
                init_q: 0.25,
                seed: 11,
            };
            let (want_q, want_eps) = reference(&mut GridWorld::new(small.clone()).unwrap(), &cfg);
            let mut env = GridWorld::new(small.clone()).unwrap();
            let mut agent = Tabular::new(Identity { n: env.n_states() }, 4, cfg.clone());
            let plan = Plan { budget: cfg.budget(), explore: cfg.explore(), reset_seed: Some(cfg.seed) };
            let mut eps = Episodes::default();
            train(&mut agent, &mut env, &plan, &mut [&mut eps]).unwrap();
            let label = format!("{rule:?} {per:?} {epsilon:?}");
            assert_eq!(eps.0, want_eps, "{label}: episodes");
            let bits = |q: &QTable| q.q.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(agent.q()), bits(&want_q), "{label}: Q table");
        }
    }
}

#[test]
fn same_seed_same_table_and_epsilon_schedules() {
    let train_q = |seed| {
        let mut env = grid(Shaping::Closer);
        let cfg = TabularConfig { episodes: 50, max_steps_per_episode: 50, seed, ..TabularConfig::default() };
        train_tab(&mut env, cfg).0.q().clone()
    };
    assert_eq!(train_q(1), train_q(1));
    assert_ne!(train_q(1), train_q(2));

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

/// SARSA (with its pending next action) interrupted after a checkpoint and resumed through the
/// checkpoint callback ends with the same table as a run that was never interrupted.
#[test]
fn tabular_resume_from_the_checkpoint_callback_equals_the_uninterrupted_run() {
    use rl_core::callbacks::{Checkpointer, StopAt, load_run};
    use rl_core::train::{Budget, train_from};
    let cfg = TabularConfig {
        rule: UpdateRule::Sarsa,
        alpha: 0.5,
        gamma: 0.9,
        epsilon: Schedule::linear(1.0, 0.05, 4000),
        epsilon_per: Per::Step,
        seed: 7,
        ..TabularConfig::default()
    };
    let plan = Plan {
        budget: Budget::Steps { total: 5000, max_episode_steps: Some(60) },
        explore: cfg.explore(),
        reset_seed: Some(7),
    };
    let dir = std::env::temp_dir().join(format!("rl-core-tabular-resume-{}", std::process::id()));
    let ckpt = dir.join("checkpoint.bin");
    let run = |resume: bool, stop: u64| {
        let mut env = TimeLimit::new(grid(Shaping::Closer), 1000);
        let mut agent = Tabular::new(Identity { n: 70 }, 4, cfg.clone());
        let start = resume.then(|| load_run(&ckpt, &mut agent, &mut env, "sarsa").unwrap());
        let mut saver = Checkpointer { path: ckpt.clone(), every: 1234, fingerprint: "sarsa".into() };
        let mut stop = StopAt(stop);
        let r = train_from(&mut agent, &mut env, &plan, &mut [&mut saver, &mut stop], start).unwrap();
        (agent.q().clone(), r.steps, r.episodes)
    };
    let whole = run(false, u64::MAX);
    let cut = run(false, 3000);
    assert_eq!(cut.1, 3000);
    let resumed = run(true, u64::MAX);
    assert_eq!(resumed, whole);
    let _ = std::fs::remove_dir_all(dir);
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
