"""Stable-Baselines3's DQN on our CartPole-v1, with the RL-Zoo CartPole-v1 settings.

    pip install ./python stable-baselines3
    python python/examples/sb3_dqn_cartpole.py [--steps 50000] [--seed 0] [--env-id CartPole-v1]

Trains on one CPU thread, then prints one JSON line: the env id, seed, training seconds and the
mean and standard deviation of the greedy return over `--eval-episodes` episodes (seeded
10 000, 10 001, ...). `--env-id CartPole-v1` runs Gymnasium's own CartPole under the same script
(the control); the default is ours, `vision_avoid/CartPole-v1`.
"""

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN

RL_ZOO = dict(
    learning_rate=2.3e-3,
    batch_size=64,
    buffer_size=100_000,
    learning_starts=1000,
    gamma=0.99,
    target_update_interval=10,
    train_freq=256,
    gradient_steps=128,
    exploration_fraction=0.16,
    exploration_final_eps=0.04,
    policy_kwargs=dict(net_arch=[256, 256]),
)


def evaluate(model, env, episodes, seed):
    """The greedy returns of `episodes` episodes, reset with seeds `seed`, `seed + 1`, ..."""
    returns = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        done, ret = False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(int(action))
            ret += r
            done = term or trunc
        returns.append(ret)
    return np.array(returns)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--env-id", default="vision_avoid/CartPole-v1")
    p.add_argument("--steps", type=int, default=50_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-episodes", type=int, default=20)
    a = p.parse_args()
    if a.env_id.startswith("vision_avoid/"):
        import vision_avoid  # noqa: F401  (registers vision_avoid/*)
    torch.set_num_threads(1)
    model = DQN("MlpPolicy", gym.make(a.env_id), seed=a.seed, verbose=0, device="cpu", **RL_ZOO)
    t0 = time.perf_counter()
    model.learn(total_timesteps=a.steps)
    train_s = time.perf_counter() - t0
    returns = evaluate(model, gym.make(a.env_id), a.eval_episodes, 10_000)
    print(json.dumps({"env_id": a.env_id, "seed": a.seed, "steps": a.steps, "train_s": round(train_s, 1),
                      "eval_episodes": a.eval_episodes, "greedy_mean": float(returns.mean()),
                      "greedy_std": float(returns.std()), "greedy_min": float(returns.min())}))


if __name__ == "__main__":
    main()
