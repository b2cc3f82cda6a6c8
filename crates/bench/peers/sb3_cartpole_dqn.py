"""Peer of `cargo xtask perf --peers`: Stable-Baselines3 DQN on Gymnasium CartPole-v1 with the RL-Zoo
settings of docs/INTERFACES.md,
one thread. Prints one JSON line: peer, seed, steps, train_s, steps_per_s, eval_mean, eval_std.

usage: sb3_cartpole_dqn.py [seed] [steps]
"""
import json
import sys
import time

import gymnasium as gym
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.evaluation import evaluate_policy

seed = int(sys.argv[1]) if len(sys.argv) > 1 else 0
steps = int(sys.argv[2]) if len(sys.argv) > 2 else 50_000
torch.set_num_threads(1)
env = gym.make("CartPole-v1")
model = DQN("MlpPolicy", env, learning_rate=2.3e-3, batch_size=64, buffer_size=100_000, learning_starts=1000,
            gamma=0.99, target_update_interval=10, train_freq=256, gradient_steps=128,
            exploration_fraction=0.16, exploration_final_eps=0.04, policy_kwargs=dict(net_arch=[256, 256]),
            seed=seed, verbose=0, device="cpu")
t = time.perf_counter()
model.learn(total_timesteps=steps)
dt = time.perf_counter() - t
mean, std = evaluate_policy(model, gym.make("CartPole-v1"), n_eval_episodes=20, deterministic=True)
print(json.dumps({"peer": "sb3-dqn", "seed": seed, "steps": steps, "train_s": round(dt, 2),
                  "steps_per_s": round(steps / dt, 1), "eval_mean": mean, "eval_std": std}))
