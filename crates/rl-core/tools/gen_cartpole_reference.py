"""Regenerate a CartPole-v1 reference file in the format of shared/fixtures/cartpole (README there):
Gymnasium's CartPoleEnv unwrapped (no TimeLimit), random actions, float64 internal state.

    /work/pyenv/venv/bin/python tools/gen_cartpole_reference.py OUT.json [episodes] [seed]

The committed fixture tests/fixtures/gymnasium_cartpole_v1.json was produced by Gymnasium 1.4.0 the
same way; `CARTPOLE_REFERENCE=OUT.json cargo test -p rl-core --test cartpole_reference` checks a new file.
"""
import json, sys
import numpy as np
import gymnasium as gym

out = sys.argv[1]
episodes = int(sys.argv[2]) if len(sys.argv) > 2 else 50
seed = int(sys.argv[3]) if len(sys.argv) > 3 else 0
env = gym.make("CartPole-v1").unwrapped
rng = np.random.default_rng(seed)
transitions = []
for ep in range(episodes):
    env.reset(seed=seed + ep)
    while True:
        state = [float(v) for v in env.state]
        action = int(rng.integers(0, 2))
        obs, reward, terminated, truncated, _ = env.step(action)
        transitions.append({
            "state": state, "action": action,
            "next_state": [float(v) for v in env.state],
            "next_obs_f32": [float(v) for v in obs],
            "reward": float(reward), "terminated": bool(terminated),
        })
        if terminated:
            break
meta = {"source": f"gymnasium {gym.__version__} CartPole-v1 (unwrapped: no TimeLimit), random actions",
        "state_order": ["x", "x_dot", "theta", "theta_dot"], "state_dtype": "float64",
        "obs_dtype": "float32", "count": len(transitions)}
with open(out, "w") as f:
    json.dump({"meta": meta, "transitions": transitions}, f)
print(f"wrote {len(transitions)} transitions to {out}")
