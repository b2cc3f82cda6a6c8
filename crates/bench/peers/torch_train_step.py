"""Peer of `cargo xtask perf --peers`: PyTorch train steps (forward + MSE + backward + Adam) for the
network shapes that perf writes to a JSON file (the `nets` crate's LayerSpec format), on the CPU with
one thread. Prints one JSON line per shape: {"name", "median_ms", "repeats", "calls"}.

With --serve (what perf uses: rounds paired with its own, see docs/PERFORMANCE.md) it builds every
shape's network and serves its train steps by name (`serve.py`).

usage: torch_train_step.py SHAPES.json [--quick] [--serve]
"""
import json
import sys
import time

import torch
import torch.nn as nn
from serve import serve

torch.set_num_threads(1)
torch.manual_seed(0)


class LstmLast(nn.Module):
    def __init__(self, input_size, hidden_size, last):
        super().__init__()
        self.lstm = nn.LSTM(input_size, hidden_size, batch_first=True)
        self.last = last

    def forward(self, x):
        y, _ = self.lstm(x)
        return y[:, -1, :] if self.last else y


class Dueling(nn.Module):
    def __init__(self, inputs, actions):
        super().__init__()
        self.value = nn.Linear(inputs, 1)
        self.advantage = nn.Linear(inputs, actions)

    def forward(self, x):
        a = self.advantage(x)
        return self.value(x) + a - a.mean(dim=1, keepdim=True)


def layer(spec):
    t = spec["type"]
    if t == "linear":
        return nn.Linear(spec["in"], spec["out"])
    if t == "relu":
        return nn.ReLU()
    if t == "tanh":
        return nn.Tanh()
    if t == "flatten":
        return nn.Flatten()
    if t == "dropout":
        return nn.Dropout(spec["p"])
    if t == "conv2d":
        return nn.Conv2d(spec["in_channels"], spec["out_channels"], tuple(spec["kernel"]),
                         stride=tuple(spec.get("stride", [1, 1])), padding=tuple(spec.get("padding", [0, 0])))
    if t == "maxpool2d":
        return nn.MaxPool2d(tuple(spec["kernel"]), stride=tuple(spec["stride"]))
    if t in ("lstm_last", "lstm"):
        return LstmLast(spec["input_size"], spec["hidden_size"], t == "lstm_last")
    if t == "dueling":
        return Dueling(spec["in"], spec["actions"])
    raise SystemExit(f"unknown layer type {t!r}")


def median(v):
    s = sorted(v)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def make_step(sh):
    """One train step of shape `sh` on a fixed batch (forward, MSE, zero_grad, backward, Adam)."""
    net = nn.Sequential(*[layer(s) for s in sh["layers"]])
    net.train()
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    x = torch.rand([sh["batch"], *sh["input"]]) * 2 - 1
    with torch.no_grad():
        y = torch.rand_like(net(x)) * 2 - 1

    def step():
        out = net(x)
        loss = nn.functional.mse_loss(out, y)
        opt.zero_grad()
        loss.backward()
        opt.step()

    return step


def main():
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    quick = "--quick" in sys.argv[2:]
    warmup_s, repeats, min_repeat_s = (0.05, 5, 0.02) if quick else (0.3, 15, 0.1)
    shapes = json.load(open(sys.argv[1]))
    if "--serve" in sys.argv[2:]:
        serve({sh["name"]: make_step(sh) for sh in shapes}, warmup_s)
        return
    for sh in shapes:
        step = make_step(sh)
        t = time.perf_counter()
        step()
        first = max(time.perf_counter() - t, 1e-9)
        calls = max(1, int(min_repeat_s / first + 0.999))
        t = time.perf_counter()
        while time.perf_counter() - t < warmup_s:
            step()
        per = []
        for _ in range(repeats):
            t = time.perf_counter()
            for _ in range(calls):
                step()
            per.append((time.perf_counter() - t) / calls)
        print(json.dumps({"name": sh["name"], "median_ms": median(per) * 1e3, "repeats": repeats, "calls": calls}),
              flush=True)


if __name__ == "__main__":
    main()
