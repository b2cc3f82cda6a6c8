"""A CleanRL-style single-file DQN (PyTorch) on any vision_avoid environment, through the Rust
vector env. Follows CleanRL's dqn.py: linear ε decay, a replay buffer, a target network, and
Gymnasium 1.x next-step autoreset handled by skipping the transition out of an ended episode.

    pip install ./python torch
    python python/examples/cleanrl_dqn.py --env-id CartPole-v1 --num-envs 4 --total-timesteps 50000
    python python/examples/cleanrl_dqn.py --env-id MiroRoom-v0 --config '{"obs": "depth", "width": 160, "height": 90}'
"""

import argparse
import json
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from vision_avoid import vector


def parse():
    p = argparse.ArgumentParser()
    p.add_argument("--env-id", default="CartPole-v1")
    p.add_argument("--config", default="{}", help="the environment's configuration keys as JSON")
    p.add_argument("--num-envs", type=int, default=4)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--total-timesteps", type=int, default=50_000)
    p.add_argument("--learning-rate", type=float, default=2.5e-4)
    p.add_argument("--buffer-size", type=int, default=10_000)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--tau", type=float, default=1.0)
    p.add_argument("--target-network-frequency", type=int, default=500)
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--start-e", type=float, default=1.0)
    p.add_argument("--end-e", type=float, default=0.05)
    p.add_argument("--exploration-fraction", type=float, default=0.5)
    p.add_argument("--learning-starts", type=int, default=10_000)
    p.add_argument("--train-frequency", type=int, default=10)
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch's intra-op threads (one: the net is small, and more threads than free cores stall)")
    return p.parse_args()


class QNetwork(nn.Module):
    def __init__(self, obs_dim, n_actions):
        super().__init__()
        self.network = nn.Sequential(
            nn.Linear(obs_dim, 120), nn.ReLU(), nn.Linear(120, 84), nn.ReLU(), nn.Linear(84, n_actions)
        )

    def forward(self, x):
        return self.network(x.flatten(1))


def linear_schedule(start_e, end_e, duration, t):
    return max(start_e + (end_e - start_e) / duration * t, end_e)


def main():
    args = parse()
    rng = np.random.default_rng(args.seed)
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.torch_threads)
    envs = vector.make(args.env_id, args.num_envs, seed=args.seed, **json.loads(args.config))
    obs_shape = envs.single_observation_space.shape
    obs_dim = int(np.prod(obs_shape))
    n_actions = envs.single_action_space.n
    q = QNetwork(obs_dim, n_actions)
    target = QNetwork(obs_dim, n_actions)
    target.load_state_dict(q.state_dict())
    opt = torch.optim.Adam(q.parameters(), lr=args.learning_rate)

    size, pos, full = args.buffer_size, 0, False
    buf_obs = np.zeros((size, obs_dim), np.float32)
    buf_next = np.zeros((size, obs_dim), np.float32)
    buf_act = np.zeros(size, np.int64)
    buf_rew = np.zeros(size, np.float32)
    buf_done = np.zeros(size, np.float32)

    obs, _ = envs.reset(seed=args.seed)
    ended = np.zeros(args.num_envs, bool)  # next-step autoreset: the next step is a reset
    returns, ep_ret = [], np.zeros(args.num_envs)
    start = time.time()
    for step in range(0, args.total_timesteps, args.num_envs):
        eps = linear_schedule(args.start_e, args.end_e, args.exploration_fraction * args.total_timesteps, step)
        if rng.random() < eps:
            actions = rng.integers(0, n_actions, size=args.num_envs)
        else:
            with torch.no_grad():
                actions = q(torch.as_tensor(obs)).argmax(1).numpy()
        next_obs, rew, term, trunc, _ = envs.step(actions)
        for i in range(args.num_envs):
            if ended[i]:  # this step was the reset of sub-env i: no transition
                continue
            buf_obs[pos], buf_next[pos] = obs[i].reshape(-1), next_obs[i].reshape(-1)
            buf_act[pos], buf_rew[pos], buf_done[pos] = actions[i], rew[i], float(term[i])
            pos = (pos + 1) % size
            full |= pos == 0
            ep_ret[i] += rew[i]
            if term[i] or trunc[i]:
                returns.append(ep_ret[i])
                ep_ret[i] = 0.0
        ended = term | trunc
        obs = next_obs

        if step > args.learning_starts and step % args.train_frequency < args.num_envs:
            idx = rng.integers(0, size if full else pos, size=args.batch_size)
            o, n_o = torch.as_tensor(buf_obs[idx]), torch.as_tensor(buf_next[idx])
            with torch.no_grad():
                td = torch.as_tensor(buf_rew[idx]) + args.gamma * target(n_o).max(1).values * (
                    1 - torch.as_tensor(buf_done[idx])
                )
            old = q(o).gather(1, torch.as_tensor(buf_act[idx]).unsqueeze(1)).squeeze(1)
            loss = F.mse_loss(td, old)
            opt.zero_grad()
            loss.backward()
            opt.step()
        if step % args.target_network_frequency < args.num_envs:
            for tp, qp in zip(target.parameters(), q.parameters()):
                tp.data.copy_(args.tau * qp.data + (1.0 - args.tau) * tp.data)
        if returns and step % 5000 < args.num_envs:
            print(f"step {step}: mean return of the last 20 episodes {np.mean(returns[-20:]):.1f}, "
                  f"{int(step / (time.time() - start))} steps/s")
    envs.close()
    print(f"episodes {len(returns)}, mean return of the last 20: {np.mean(returns[-20:]):.1f}")
    greedy = evaluate(q, args, 20)
    print(f"greedy mean return over {len(greedy)} episodes: {np.mean(greedy):.1f} (min {np.min(greedy):.0f})")


def evaluate(q, args, episodes):
    """The returns of `episodes` episodes in turn under the greedy policy of `q`, in a new
    one-env vector env seeded apart from the training one (one env: taking the first episodes to
    end among several would favour the short ones)."""
    envs = vector.make(args.env_id, 1, seed=args.seed + 10_000, **json.loads(args.config))
    obs, _ = envs.reset(seed=args.seed + 10_000)
    ended = np.zeros(1, bool)
    done, ep_ret = [], np.zeros(1)
    while len(done) < episodes:
        with torch.no_grad():
            actions = q(torch.as_tensor(obs)).argmax(1).numpy()
        obs, rew, term, trunc, _ = envs.step(actions)
        ep_ret[~ended] += rew[~ended]
        for i in np.flatnonzero((term | trunc) & ~ended):
            done.append(ep_ret[i])
            ep_ret[i] = 0.0
        ended = term | trunc
    envs.close()
    return np.array(done[:episodes])


if __name__ == "__main__":
    main()
