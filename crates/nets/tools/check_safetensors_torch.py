"""One-off check that weights written by `nets` load into the equivalent PyTorch modules.

For every `<name>.safetensors` + `<name>.json` pair written by
`cargo run -p nets --example export_check -- <dir>`, builds the `nn.Sequential` described by the
layer spec, loads the file with `safetensors.torch.load_file` and `load_state_dict(strict=True)`
(names and shapes must match exactly), runs the stored input in eval mode and compares with the
output computed by `nets`.

Run: /work/pyenv/venv/bin/python crates/nets/tools/check_safetensors_torch.py <dir>
"""

import glob
import json
import os
import sys

import torch
from safetensors import safe_open
from safetensors.torch import load_file
from torch import nn


class Dueling(nn.Module):
    def __init__(self, inputs, actions):
        super().__init__()
        self.value = nn.Linear(inputs, 1)
        self.advantage = nn.Linear(inputs, actions)

    def forward(self, x):
        a = self.advantage(x)
        return self.value(x) + a - a.mean(dim=1, keepdim=True)


class Lstm(nn.Module):
    def __init__(self, input_size, hidden_size, last):
        super().__init__()
        self.lstm = nn.LSTM(input_size, hidden_size, batch_first=True)
        self.last = last

    def forward(self, x):
        out, _ = self.lstm(x)
        return out[:, -1, :] if self.last else out


def build(layers):
    mods = []
    for s in layers:
        t = s["type"]
        if t == "linear":
            mods.append(nn.Linear(s["in"], s["out"]))
        elif t == "relu":
            mods.append(nn.ReLU())
        elif t == "tanh":
            mods.append(nn.Tanh())
        elif t == "flatten":
            mods.append(nn.Flatten())
        elif t == "conv2d":
            mods.append(
                nn.Conv2d(s["in_channels"], s["out_channels"], tuple(s["kernel"]), tuple(s["stride"]), tuple(s["padding"]))
            )
        elif t == "maxpool2d":
            mods.append(nn.MaxPool2d(tuple(s["kernel"]), tuple(s["stride"])))
        elif t == "dropout":
            mods.append(nn.Dropout(s["p"]))
        elif t == "dueling":
            mods.append(Dueling(s["in"], s["actions"]))
        elif t in ("lstm", "lstm_last"):
            mods.append(Lstm(s["input_size"], s["hidden_size"], t == "lstm_last"))
        else:
            raise ValueError(f"unknown layer type {t}")
    return nn.Sequential(*mods)


def main():
    d = sys.argv[1] if len(sys.argv) > 1 else "."
    files = sorted(glob.glob(os.path.join(d, "*.safetensors")))
    if not files:
        sys.exit(f"no .safetensors files in {d}")
    worst_all = 0.0
    for f in files:
        io = json.load(open(f[: -len(".safetensors")] + ".json"))
        with safe_open(f, "pt") as h:
            meta_layers = json.loads(h.metadata()["layers"])
        assert [l["type"] for l in meta_layers] == [l["type"] for l in io["layers"]], "metadata spec differs"
        net = build(meta_layers).double()
        state = {k: v.double() for k, v in load_file(f).items()}
        net.load_state_dict(state, strict=True)
        net.eval()
        x = torch.tensor(io["input"]["data"], dtype=torch.float64).reshape(io["input"]["shape"])
        want = torch.tensor(io["output"]["data"], dtype=torch.float64).reshape(io["output"]["shape"])
        with torch.no_grad():
            got = net(x)
        assert list(got.shape) == list(want.shape), (got.shape, want.shape)
        err = (got - want).abs().max().item()
        scale = want.abs().max().item()
        worst_all = max(worst_all, err / scale)
        print(f"{os.path.basename(f)}: {len(state)} tensors loaded strictly; max |torch - nets| = {err:.3e} (scale {scale:.3f})")
        assert err <= 1e-5 * max(scale, 1.0), "outputs differ"
    print(f"all ok; worst relative error {worst_all:.2e} (torch {torch.__version__})")


if __name__ == "__main__":
    main()
