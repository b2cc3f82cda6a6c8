"""Peer of `cargo xtask perf --peers`: pybullet's CPU TinyRenderer (what a pybullet user renders with
without a GPU), one thread, on a room like the MiRo study's: a 7 x 9 m floor, four 2.4 m walls and
ten boxes and cylinders (untextured). Two kinds of work, timed as perf times ours (one calibration
call, warm-up, repeats of at least a minimum length, the median per call):

- `stereo W H`: a stereo pair, two W x H images (RGB + depth, as TinyRenderer always renders
  both) from eye poses 8.6 cm apart, 84 deg horizontal field;
- `depth W H`: one W x H frame (90 deg field, segmentation mask off);
- `rgb W H`: one W x H colour frame (60 deg field, the UAV study's camera; segmentation mask off).

Prints one JSON line per item: {"kind", "width", "height", "median_s", "repeats", "calls"}. With
--serve (what perf uses: rounds paired with its own, see docs/PERFORMANCE.md) it serves the items
by kind instead (`serve.py`).

usage: pybullet_render.py stereo 640 360 [depth 84 84] [rgb 256 256 ...] [--quick] [--serve]
"""
import json
import sys
import time

import numpy as np
import pybullet as p
from serve import serve


def median(v):
    s = sorted(v)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def timed(f, warmup_s, repeats, min_repeat_s):
    t = time.perf_counter()
    f()
    first = max(time.perf_counter() - t, 1e-9)
    calls = max(1, int(min_repeat_s / first + 0.999))
    t = time.perf_counter()
    while time.perf_counter() - t < warmup_s:
        f()
    per = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(calls):
            f()
        per.append((time.perf_counter() - t) / calls)
    return median(per), repeats, calls


def room():
    def box(half, pos, rgba):
        c = p.createCollisionShape(p.GEOM_BOX, halfExtents=half)
        v = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        p.createMultiBody(0, c, v, pos)

    def cyl(r, h, pos, rgba):
        c = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=h)
        v = p.createVisualShape(p.GEOM_CYLINDER, radius=r, length=h, rgbaColor=rgba)
        p.createMultiBody(0, c, v, pos)

    box([3.5, 4.5, 0.01], [0, 0, -0.01], [0.6, 0.4, 0.2, 1])
    for half, pos in (([3.5, 0.05, 1.2], [0, 4.5, 1.2]), ([3.5, 0.05, 1.2], [0, -4.5, 1.2]),
                      ([0.05, 4.5, 1.2], [3.5, 0, 1.2]), ([0.05, 4.5, 1.2], [-3.5, 0, 1.2])):
        box(half, pos, [0.8, 0.8, 0.8, 1])
    rng = np.random.default_rng(0)
    for i in range(10):
        x, y = rng.uniform(-3, 3), rng.uniform(-4, 4)
        colour = [*rng.uniform(0, 1, 3), 1]
        if i % 2:
            box([0.4, 0.3, 0.4], [x, y, 0.4], colour)
        else:
            cyl(0.3, 0.8, [x, y, 0.4], colour)


def make_work(kind, w, h):
    """One item of `kind` at W x H as a function (its own camera, bound now)."""
    if kind == "stereo":
        proj = p.computeProjectionMatrixFOV(fov=84, aspect=w / h, nearVal=0.05, farVal=12)
        views = [p.computeViewMatrix([0, dy, 0.25], [1, dy * 10, 0.25], [0, 0, 1]) for dy in (-0.043, 0.043)]

        def work():
            for view in views:
                p.getCameraImage(w, h, view, proj, renderer=p.ER_TINY_RENDERER)
        return work
    if kind in ("depth", "rgb"):
        # depth: a 90-degree field; rgb: one colour image through 60 degrees (the UAV study's camera)
        proj = p.computeProjectionMatrixFOV(fov=90 if kind == "depth" else 60, aspect=w / h, nearVal=0.05,
                                            farVal=12)
        view = p.computeViewMatrix([0, 0, 0.25], [1, 0.3, 0.25], [0, 0, 1])

        def work():
            p.getCameraImage(w, h, view, proj, renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK)
        return work
    raise SystemExit(f"unknown kind {kind!r}; expected stereo, depth or rgb")


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    if len(args) < 3 or len(args) % 3:
        raise SystemExit(__doc__)
    quick = "--quick" in sys.argv[1:]
    plan = (0.05, 5, 0.02) if quick else (0.3, 15, 0.1)
    p.connect(p.DIRECT)
    room()
    items = [(args[k], int(args[k + 1]), int(args[k + 2])) for k in range(0, len(args), 3)]
    if "--serve" in sys.argv[1:]:
        serve({kind: make_work(kind, w, h) for kind, w, h in items}, plan[0])
        return
    for kind, w, h in items:
        s, repeats, calls = timed(make_work(kind, w, h), *plan)
        print(json.dumps({"kind": kind, "width": w, "height": h, "median_s": s, "repeats": repeats,
                          "calls": calls}), flush=True)


if __name__ == "__main__":
    main()
