//! Replays Gymnasium 1.4.0 CartPole-v1 transitions (file from `CARTPOLE_REFERENCE`, default the crate's
//! copy of `shared/fixtures/cartpole/gymnasium_cartpole_v1.json`, generated with Gymnasium's
//! `CartPoleEnv` unwrapped and random actions; `tools/gen_cartpole_reference.py` regenerates such a
//! file) through [`rl_core::envs::CartPole`].

use rl_core::Env;
use rl_core::envs::CartPole;
use serde::Deserialize;
use std::path::PathBuf;

#[derive(Deserialize)]
struct Transition {
    state: [f64; 4],
    action: usize,
    next_state: [f64; 4],
    next_obs_f32: [f32; 4],
    reward: f64,
    terminated: bool,
}

#[derive(Deserialize)]
struct File {
    transitions: Vec<Transition>,
}

#[test]
#[allow(clippy::needless_range_loop)]
fn cartpole_reference() {
    let path = std::env::var_os("CARTPOLE_REFERENCE").map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/gymnasium_cartpole_v1.json")
    });
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    let file: File =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("parsing {}: {e}", path.display()));
    assert!(!file.transitions.is_empty(), "{} holds no transitions", path.display());
    let mut env = CartPole::new();
    let mut terminations = 0;
    for (i, t) in file.transitions.iter().enumerate() {
        env.set_state(t.state);
        let s = env.step(t.action).unwrap_or_else(|e| panic!("transition {i}: {e}"));
        let got = env.state();
        for k in 0..4 {
            let err = (got[k] - t.next_state[k]).abs();
            assert!(
                err <= 1e-12 * (1.0 + t.next_state[k].abs()),
                "transition {i} component {k}: got {} want {} (err {err:e})",
                got[k],
                t.next_state[k]
            );
        }
        assert_eq!(s.terminated, t.terminated, "transition {i}: terminated");
        assert!(!s.truncated, "transition {i}: the unwrapped env never truncates");
        assert_eq!(s.reward, t.reward, "transition {i}: reward");
        for k in 0..4 {
            assert!(
                (s.obs[k] - t.next_obs_f32[k]).abs() <= f32::EPSILON * (1.0 + t.next_obs_f32[k].abs()),
                "transition {i}: obs {k} {} vs {}",
                s.obs[k],
                t.next_obs_f32[k]
            );
        }
        terminations += t.terminated as usize;
    }
    assert!(terminations > 0, "the reference should include terminal transitions");
    println!("cartpole reference ok: {} transitions", file.transitions.len());
}
