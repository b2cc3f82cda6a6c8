//! Helpers shared by the environment tests.

use rl_core::Env;

/// Step `env` through `actions` (resetting after each episode's end; `live` says whether an
/// episode is running), recording every observation and reward as bits.
pub fn drive<E: Env<Obs = Vec<f32>, Action = usize>>(
    env: &mut E,
    actions: &[usize],
    live: &mut bool,
) -> Vec<u64> {
    let mut out = Vec::new();
    for &a in actions {
        if !*live {
            out.extend(env.reset(None).expect("reset").iter().map(|v| u64::from(v.to_bits())));
            *live = true;
        }
        let s = env.step(a).expect("step");
        out.extend(s.obs.iter().map(|v| u64::from(v.to_bits())));
        out.push(s.reward.to_bits());
        *live = !(s.terminated || s.truncated);
    }
    out
}
