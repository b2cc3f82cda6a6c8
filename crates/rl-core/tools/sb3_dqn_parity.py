"""Replays rl-core's DQN update inside Stable-Baselines3's own `DQN.train` and compares.

Reads the JSON written by `cargo run --release -p rl-core --example dqn_parity_dump -- OUT.json`: the
initial online weights, the replay batches of two bursts of gradient steps with a hard target update
between them, and rl-core's per-step losses and weights after each burst. Builds SB3's DQN with the
RL-Zoo CartPole-v1 settings, loads the weights into q_net and q_net_target, feeds the same batches
through `replay_buffer.sample`, and prints per-burst loss and weight differences as one JSON line.

usage: sb3_dqn_parity.py DUMP.json
"""
import json
import sys

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3 import DQN
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.type_aliases import ReplayBufferSamples
import stable_baselines3.dqn.dqn as dqn_mod

torch.set_num_threads(1)
doc = json.load(open(sys.argv[1]))
model = DQN("MlpPolicy", gym.make("CartPole-v1"), learning_rate=2.3e-3, batch_size=64, buffer_size=100_000,
            learning_starts=1000, gamma=0.99, target_update_interval=10, train_freq=256, gradient_steps=128,
            exploration_fraction=0.16, exploration_final_eps=0.04, policy_kwargs=dict(net_arch=[256, 256]),
            seed=0, verbose=0, device="cpu")
model.set_logger(Logger(folder=None, output_formats=[]))


def load(net, named):
    with torch.no_grad():
        for name, p in net.q_net.named_parameters():
            t = named[name]
            p.copy_(torch.tensor(t["data"], dtype=torch.float32).reshape(t["shape"]))


load(model.q_net, doc["params0"])
load(model.q_net_target, doc["params0"])

losses = []
orig = F.smooth_l1_loss


def spy(a, b, *args, **kw):
    loss = orig(a, b, *args, **kw)
    losses.append(loss.item())
    return loss


dqn_mod.F.smooth_l1_loss = spy
queue = []


def sample(batch_size, env=None):
    b = queue.pop(0)
    f = lambda v, shape: torch.tensor(np.asarray(v, dtype=np.float32).reshape(shape))
    n = len(b["actions"])
    return ReplayBufferSamples(
        observations=f(b["obs"], (n, 4)),
        actions=torch.tensor(np.asarray(b["actions"], dtype=np.int64).reshape(n, 1)),
        next_observations=f(b["next_obs"], (n, 4)),
        dones=f(b["terminated"], (n, 1)),
        rewards=f(b["rewards"], (n, 1)),
    )


model.replay_buffer.sample = sample
report = []
for k, burst in enumerate(doc["bursts"]):
    if k > 0:
        dqn_mod.polyak_update(model.q_net.parameters(), model.q_net_target.parameters(), 1.0)
    queue.extend(burst["batches"])
    losses.clear()
    model.train(gradient_steps=len(burst["batches"]), batch_size=64)
    ours = np.asarray(burst["losses"])
    theirs = np.asarray(losses)
    wdiff, wscale = 0.0, 0.0
    for name, p in model.q_net.q_net.named_parameters():
        t = np.asarray(burst["params_after"][name]["data"], dtype=np.float64)
        q = p.detach().numpy().astype(np.float64).ravel()
        wdiff = max(wdiff, float(np.abs(t - q).max()))
        wscale = max(wscale, float(np.abs(q).max()))
    report.append({
        "burst": k,
        "steps": len(theirs),
        "loss_first": [float(ours[0]), float(theirs[0])],
        "loss_last": [float(ours[-1]), float(theirs[-1])],
        "loss_max_rel_diff": float(np.max(np.abs(ours - theirs) / np.maximum(np.abs(theirs), 1e-6))),
        "weights_max_abs_diff": wdiff,
        "weights_max_abs": wscale,
    })
print(json.dumps(report))
