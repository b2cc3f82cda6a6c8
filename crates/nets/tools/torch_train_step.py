"""Peer of `crates/nets/benches/train_step.rs`: times one training step (forward + MSE loss +
backward + Adam) per batch for the same five networks with PyTorch on CPU, one thread.

Run: /work/pyenv/venv/bin/python crates/nets/tools/torch_train_step.py [--cpu] [--json out.json]
Prints the median time per step (µs) over `--repeats` timed blocks of steps. With `--cpu` the clock
is the thread's CPU time (`time.thread_time`, as `NETS_BENCH_CPU=1` in the Rust bench), which is
robust on a machine shared with other jobs; otherwise wall time.
"""

import argparse
import json
import statistics
import time

import torch
from torch import nn


class LstmLast(nn.Module):
    def __init__(self, input_size, hidden_size):
        super().__init__()
        self.lstm = nn.LSTM(input_size, hidden_size, batch_first=True)

    def forward(self, x):
        out, _ = self.lstm(x)
        return out[:, -1, :]


def cases():
    return [
        ("mlp_3_10_3_b32", nn.Sequential(nn.Linear(3, 10), nn.ReLU(), nn.Linear(10, 3)), (32, 3)),
        (
            "mlp_5_128_3_dropout_b64",
            nn.Sequential(nn.Linear(5, 128), nn.ReLU(), nn.Dropout(0.2), nn.Linear(128, 3)),
            (64, 5),
        ),
        (
            "mlp_4_256_256_2_b64",
            nn.Sequential(nn.Linear(4, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, 2)),
            (64, 4),
        ),
        (
            "uav_cnn_b32",
            nn.Sequential(
                nn.Conv2d(1, 32, 8, stride=4),
                nn.ReLU(),
                nn.MaxPool2d(2, 2),
                nn.Conv2d(32, 64, 4, stride=2),
                nn.ReLU(),
                nn.Conv2d(64, 64, 3, stride=1, padding=1),
                nn.ReLU(),
                nn.Flatten(),
                nn.Linear(64 * 3 * 3, 512),
                nn.ReLU(),
                nn.Linear(512, 9),
            ),
            (32, 1, 81, 80),
        ),
        ("lstm_1_24_4_t8_b64", nn.Sequential(LstmLast(1, 24), nn.Linear(24, 4)), (64, 8, 1)),
    ]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--min-block-s", type=float, default=0.2)
    ap.add_argument("--json", default=None)
    ap.add_argument("--cpu", action="store_true", help="time thread CPU time instead of wall time")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    clock = time.thread_time if args.cpu else time.perf_counter
    results = {}
    for name, net, shape in cases():
        net.train()
        x = torch.rand(shape) * 2 - 1
        with torch.no_grad():
            target = torch.rand(net(x).shape) * 2 - 1
        opt = torch.optim.Adam(net.parameters(), lr=1e-3)

        def step():
            opt.zero_grad()
            loss = nn.functional.mse_loss(net(x), target)
            loss.backward()
            opt.step()
            return loss

        # warm up and size the block to at least min_block_s
        for _ in range(20):
            step()
        iters = 1
        while True:
            t0 = clock()
            for _ in range(iters):
                step()
            dt = clock() - t0
            if dt >= args.min_block_s:
                break
            iters *= 2
        per = []
        for _ in range(args.repeats):
            t0 = clock()
            for _ in range(iters):
                step()
            per.append((clock() - t0) / iters * 1e6)
        med = statistics.median(per)
        results[name] = med
        print(f"{name}: median {med:.2f} us/step ({args.repeats} blocks of {iters})", flush=True)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, clock {'thread cpu' if args.cpu else 'wall'}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"torch": torch.__version__, "cpu_clock": args.cpu, "us_per_step": results}, f, indent=1)


if __name__ == "__main__":
    main()
