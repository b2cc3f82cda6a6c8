"""Stable-Baselines3's DQN learns our CartPole through gymnasium.make: a smoke run of the RL-Zoo
settings at 10 000 steps (one torch thread, seed 0; 35–45 CPU-s here), whose greedy policy must then
balance for a mean of at least 60 steps over 5 episodes. What the bar separates, measured on
Gymnasium's own CartPole-v1 with the same settings: the untrained greedy policy scores 9–18, a
uniformly random one 22.7 on average (the best block of 5 episodes in 200: 39.6); 10 000 steps of
training score 99–178 over seeds 0–4. The full-length run (50 000 steps, the ≥ 475 target) is
`python/examples/sb3_dqn_cartpole.py`.

Skipped where SB3 is not installed, unless VISION_AVOID_SB3=1 (set by .ci/run, whose venv installs
it) makes a missing SB3 a failure."""

import os
import pathlib
import sys

import gymnasium as gym
import pytest

import vision_avoid  # noqa: F401

if os.environ.get("VISION_AVOID_SB3") == "1":
    import stable_baselines3 as sb3
    import torch
else:
    sb3 = pytest.importorskip("stable_baselines3")
    torch = pytest.importorskip("torch")

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "examples"))
from sb3_dqn_cartpole import RL_ZOO, evaluate  # noqa: E402


def test_sb3_dqn_learns_our_cartpole():
    torch.set_num_threads(1)
    model = sb3.DQN("MlpPolicy", gym.make("vision_avoid/CartPole-v1"), seed=0, verbose=0, device="cpu", **RL_ZOO)
    untrained = evaluate(model, gym.make("vision_avoid/CartPole-v1"), 5, 10_000).mean()
    model.learn(total_timesteps=10_000)
    trained = evaluate(model, gym.make("vision_avoid/CartPole-v1"), 5, 10_000).mean()
    assert untrained < 30, f"the untrained greedy policy already scores {untrained}"
    assert trained >= 60, f"after 10 000 steps the greedy mean return is {trained} (bar 60; untrained {untrained})"
