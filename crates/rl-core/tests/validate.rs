//! Bad config values refused before work starts (each bound of `DqnConfig`, `TabularConfig`,
//! `GridConfig`, a run's `Budget`), a non-finite update stopping the run with the step named, and
//! property tests that arbitrary TOML configs and arbitrary or mutated checkpoint bytes give a
//! clear error or a valid value, never a panic.
//!
//! The property tests run `PROPTEST_CASES` cases (64 by default); a longer run:
//! `PROPTEST_CASES=10000 cargo test -p rl-core --test validate --release`.

use proptest::prelude::*;
use rl_core::bounds::{ConfigError, MAX_TOTAL_STEPS};
use rl_core::checkpoint::Sections;
use rl_core::dqn::{Dqn, DqnConfig, DqnError};
use rl_core::envs::{CartPole, GridConfig, GridError, GridWorld};
use rl_core::tabular::{Identity, Tabular, TabularConfig, UniformBins};
use rl_core::train::{Budget, Explore, Plan, TrainError, evaluate, train};
use rl_core::{Env, Schedule, TimeLimit};
use std::path::Path;

fn adam(lr: f32) -> nets::OptimizerConfig {
    nets::OptimizerConfig::Adam(nets::AdamConfig { lr, ..Default::default() })
}

fn dqn_err(cfg: DqnConfig) -> String {
    match Dqn::new(4, 2, cfg, 0) {
        Ok(_) => panic!("accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn dqn_values_out_of_range_are_refused_naming_the_key() {
    let d = DqnConfig::default;
    for (cfg, key) in [
        (DqnConfig { optimizer: adam(f32::NAN), ..d() }, "optimizer.lr"),
        (DqnConfig { optimizer: adam(-5.0), ..d() }, "optimizer.lr"),
        (DqnConfig { gamma: f32::NAN, ..d() }, "gamma"),
        (DqnConfig { gamma: 1.5, ..d() }, "gamma"),
        (DqnConfig { exploration_final_eps: 2.0, ..d() }, "exploration_final_eps"),
        (DqnConfig { buffer_size: 0, ..d() }, "buffer_size"),
        (DqnConfig { batch_size: 0, ..d() }, "batch_size"),
        (DqnConfig { hidden: vec![0], ..d() }, "hidden[0]"),
        (DqnConfig { max_grad_norm: Some(f32::NAN), ..d() }, "max_grad_norm"),
        (DqnConfig { epsilon: Some(Schedule::constant(-0.1)), ..d() }, "epsilon.value"),
        (DqnConfig { eval_max_steps: 0, ..d() }, "eval_max_steps"),
    ] {
        let e = dqn_err(cfg);
        assert!(e.contains(&format!("{key} = ")), "{key}: {e}");
    }
}

#[test]
fn huge_sizes_are_refused_with_the_estimate() {
    let e = dqn_err(DqnConfig { buffer_size: 1 << 40, ..DqnConfig::default() });
    assert!(e.contains("buffer_size") && e.contains("needs ~") && e.contains("this machine has"), "{e}");
    let e = dqn_err(DqnConfig { batch_size: 1 << 30, ..DqnConfig::default() });
    assert!(e.contains("batch_size = "), "{e}");
    let e = dqn_err(DqnConfig { hidden: vec![1 << 24, 1 << 24], ..DqnConfig::default() });
    assert!(e.contains("needs ~"), "{e}");
    let e = UniformBins::new(vec![0.0; 4], vec![1.0; 4], vec![1 << 15; 4]).unwrap_err();
    assert!(e.to_string().contains("needs ~"), "{e}");
}

#[test]
fn grid_layouts_refused() {
    let g = GridConfig { start: (2, 2), goal: (2, 2), ..GridConfig::default() };
    assert!(matches!(GridWorld::new(g), Err(GridError::StartIsGoal { .. })));
    let g = GridConfig { rows: 1 << 31, cols: 1 << 31, ..GridConfig::default() };
    assert!(GridWorld::new(g).unwrap_err().to_string().contains("needs ~"));
    let mut g = GridConfig::default();
    g.rewards.goal = f64::NAN;
    assert!(GridWorld::new(g).unwrap_err().to_string().contains("rewards.goal"));
}

#[test]
fn zero_episode_limit_is_refused_at_reset() {
    let mut env = TimeLimit::new(GridWorld::new(GridConfig::default()).unwrap(), 0);
    assert!(env.reset(Some(0)).unwrap_err().to_string().contains("max_steps = 0"));
}

fn plan(budget: Budget) -> Plan {
    Plan { budget, explore: Explore::per_step(Schedule::constant(0.1)), reset_seed: Some(0) }
}

#[test]
fn budgets_and_tabular_configs_are_checked_at_the_loop_entry() {
    let mut env = TimeLimit::new(GridWorld::new(GridConfig::default()).unwrap(), 50);
    let mut agent = Tabular::new(Identity { n: 25 }, 4, TabularConfig::default());
    for (b, key) in [
        (Budget::steps(0), "steps = 0"),
        (Budget::steps(u64::MAX), "steps = 18446744073709551615"),
        (Budget::Steps { total: 10, max_episode_steps: Some(0) }, "max_episode_steps = 0"),
        (Budget::Episodes { episodes: 0, max_episode_steps: 5 }, "episodes = 0"),
    ] {
        let e = train(&mut agent, &mut env, &plan(b), &mut []).unwrap_err();
        assert!(matches!(e, TrainError::Bounds(_)) && e.to_string().contains(key), "{e}");
    }
    assert!(Budget::steps(MAX_TOTAL_STEPS).validate().is_ok());
    let mut bad =
        Tabular::new(Identity { n: 25 }, 4, TabularConfig { alpha: f64::NAN, ..Default::default() });
    let e = train(&mut bad, &mut env, &plan(Budget::steps(10)), &mut []).unwrap_err();
    assert!(e.to_string().contains("alpha = NaN"), "{e}");
    let e = evaluate(&mut agent, &mut env, 0, 0).unwrap_err();
    assert!(e.to_string().contains("eval_episodes = 0"), "{e}");
    let cfg = TabularConfig { epsilon: Schedule::constant(2.0), ..Default::default() };
    assert!(matches!(cfg.validate(), Err(ConfigError::OutOfRange { .. })));
    assert!(Tabular::try_new(Identity { n: 25 }, 4, cfg).is_err());
}

#[test]
fn a_non_finite_update_stops_the_run_naming_the_step_unless_allowed() {
    let cfg = DqnConfig {
        hidden: vec![8],
        learning_starts: 10,
        train_freq: 1,
        gradient_steps: 1,
        optimizer: adam(10.0),
        ..DqnConfig::default()
    };
    let run = |cfg: DqnConfig| {
        let mut agent = Dqn::new(4, 2, cfg, 0).unwrap();
        // Poison the weights: the first update's loss is NaN.
        agent.online.params_mut()[0] = f32::NAN;
        agent.target.params_mut()[0] = f32::NAN;
        let mut env = CartPole::v1();
        train(&mut agent, &mut env, &plan(Budget::steps(40)), &mut [])
    };
    let e = run(cfg.clone()).unwrap_err();
    let m = e.to_string();
    assert!(m.contains("non-finite") && m.contains("at gradient step 1 (environment step 11)"), "{m}");
    assert!(matches!(e, TrainError::Agent(rl_core::agent::AgentError::Dqn(DqnError::NonFinite { .. }))));
    assert!(run(DqnConfig { continue_on_non_finite: true, ..cfg }).is_ok());
}

/// A one-state env paying NaN on its third step.
struct NanReward(u64);

impl Env for NanReward {
    type Obs = usize;
    type Action = usize;
    fn observation_space(&self) -> rl_core::Space {
        rl_core::Space::Discrete(1)
    }
    fn action_space(&self) -> rl_core::Space {
        rl_core::Space::Discrete(2)
    }
    fn reset(&mut self, _seed: Option<u64>) -> Result<usize, rl_core::EnvError> {
        Ok(0)
    }
    fn step(&mut self, _a: usize) -> Result<rl_core::Step<usize>, rl_core::EnvError> {
        self.0 += 1;
        let reward = if self.0 == 3 { f64::NAN } else { 1.0 };
        Ok(rl_core::Step { obs: 0, reward, terminated: false, truncated: false })
    }
}

#[test]
fn a_non_finite_reward_stops_the_run_naming_the_step() {
    let mut agent = Tabular::new(Identity { n: 1 }, 2, TabularConfig::default());
    let e = train(&mut agent, &mut NanReward(0), &plan(Budget::steps(10)), &mut []).unwrap_err();
    assert_eq!(e.to_string(), "environment step 3: non-finite reward NaN");
}

fn cases() -> ProptestConfig {
    ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(64),
    )
}

/// TOML lines of keys the configs have, with arbitrary values.
fn toml_text() -> impl Strategy<Value = String> {
    let keys = prop::sample::select(vec![
        "gamma",
        "batch_size",
        "buffer_size",
        "hidden",
        "tau",
        "exploration_final_eps",
        "alpha",
        "episodes",
        "max_steps_per_episode",
        "eval_max_steps",
        "rows",
        "cols",
        "start",
        "goal",
        "obstacles",
        "epsilon",
        "optimizer",
    ]);
    let vals = prop::sample::select(vec![
        "nan",
        "-5",
        "0",
        "1",
        "2.5",
        "1e300",
        "-inf",
        "18446744073709551615",
        "[0]",
        "[1, 1]",
        "[[1, 2]]",
        "\"x\"",
        "{ type = \"adam\", lr = nan }",
        "{ kind = \"constant\", value = 3 }",
        "{ type = \"sgd\", lr = 0.1, momentum = 0, dampening = 0, weight_decay = 0, nesterov = false }",
    ]);
    proptest::collection::vec((keys, vals), 0..6)
        .prop_map(|kv| kv.into_iter().map(|(k, v)| format!("{k} = {v}\n")).collect())
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn toml_configs_error_or_validate(text in toml_text(), noise in "\\PC{0,40}") {
        for t in [text.clone(), format!("{text}{noise}")] {
            if let Ok(c) = toml::from_str::<DqnConfig>(&t)
                && c.validate().is_ok()
            {
                prop_assert!(c.gamma.is_finite() && c.buffer_size >= 1);
            }
            if let Ok(c) = toml::from_str::<TabularConfig>(&t)
                && c.validate().is_ok()
            {
                prop_assert!(c.alpha > 0.0 && c.episodes >= 1);
            }
            if let Ok(c) = toml::from_str::<GridConfig>(&t) {
                let _ = GridWorld::new(c);
            }
        }
    }

    #[test]
    fn checkpoint_bytes_error_or_load(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
        let _ = Sections::from_bytes(Path::new("fuzz.bin"), &bytes);
    }

    #[test]
    fn mutated_checkpoints_error_or_load(flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..6), cut in any::<usize>()) {
        let mut agent = Dqn::new(4, 2, DqnConfig { hidden: vec![4], ..DqnConfig::default() }, 0).unwrap();
        let mut s = Sections::default();
        rl_core::Agent::<Vec<f32>>::save(&agent, &mut s).unwrap();
        let mut bytes = s.to_bytes();
        for (i, v) in flips {
            let k = i % bytes.len();
            bytes[k] = v;
        }
        if cut.is_multiple_of(3) {
            bytes.truncate(cut % (bytes.len() + 1));
        }
        if let Ok(s) = Sections::from_bytes(Path::new("fuzz.bin"), &bytes) {
            let _ = rl_core::Agent::<Vec<f32>>::load(&mut agent, &s, Path::new("fuzz.bin"));
        }
    }
}
