"""Peer timing: OpenCV StereoBM / StereoSGBM on the benchmark pairs, one thread.

Run: /work/pyenv/venv/bin/python crates/stereo-vision/tools/peer_opencv_bench.py [--runs N]
Renders the 640x360 and 741x500 pairs into crates/stereo-vision/benches/data/ if they are missing
(same ray caster as gen_stereo_scenes.py, "slanted" scene), then times
  BM:   numDisparities 64, blockSize 15, OpenCV defaults otherwise
  SGBM: numDisparities 64, blockSize 5, P1 = 8*3*25, P2 = 32*3*25, MODE_SGBM
with cv2.setNumThreads(1), median over N runs after a warm-up, and prints one JSON line per case
(also written to benches/data/opencv_times.json) with bad-2 on the ground truth.
"""
import argparse
import json
import os
import sys
import time

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "benches", "data")
sys.path.insert(0, HERE)
import gen_stereo_scenes as gs  # noqa: E402

SIZES = [(640, 360), (741, 500)]


def render_pair(w, h):
    gs.W, gs.H = w, h
    gs.CX, gs.CY = (w - 1) / 2, (h - 1) / 2
    gs.F = 260.0 * w / 320.0
    planes = gs.scenes()["slanted"]
    left, zl = gs.render(planes, 0.0, 2)
    right, _ = gs.render(planes, gs.B, 2)
    rng = np.random.default_rng(w * 1000 + h)
    left = np.clip(np.round(left + rng.normal(0, 1.5, left.shape)), 0, 255).astype(np.uint8)
    right = np.clip(np.round(right + rng.normal(0, 1.5, right.shape)), 0, 255).astype(np.uint8)
    gt = (gs.F * gs.B / zl).astype(np.float32)
    return left, right, gt


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=15)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    os.makedirs(DATA, exist_ok=True)
    out = []
    for w, h in SIZES:
        lp, rp, gp = (os.path.join(DATA, f"{w}x{h}_{s}") for s in ("left.png", "right.png", "gt.pfm"))
        if not (os.path.exists(lp) and os.path.exists(gp)):
            left, right, gt = render_pair(w, h)
            cv2.imwrite(lp, left)
            cv2.imwrite(rp, right)
            with open(gp, "wb") as f:
                f.write(f"Pf\n{w} {h}\n-1\n".encode())
                f.write(np.flipud(gt).astype("<f4").tobytes())
        left = cv2.imread(lp, cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(rp, cv2.IMREAD_GRAYSCALE)
        with open(gp, "rb") as f:
            f.readline(); f.readline(); f.readline()
            gt = np.flipud(np.frombuffer(f.read(), "<f4").reshape(h, w))
        matchers = {
            "bm": cv2.StereoBM_create(numDisparities=64, blockSize=15),
            "sgbm": cv2.StereoSGBM_create(minDisparity=0, numDisparities=64, blockSize=5, P1=8 * 3 * 25,
                                          P2=32 * 3 * 25, mode=cv2.STEREO_SGBM_MODE_SGBM),
        }
        for name, m in matchers.items():
            disp = m.compute(left, right)
            times = []
            for _ in range(args.runs):
                t = time.perf_counter()
                disp = m.compute(left, right)
                times.append((time.perf_counter() - t) * 1e3)
            region = np.zeros((h, w), bool)
            region[:, 63:] = True
            d = disp.astype(np.float64) / 16
            valid = disp != -16
            bad = region & (~valid | (np.abs(d - gt) > 2))
            rec = {"algo": name, "width": w, "height": h, "median_ms": float(np.median(times)), "threads": 1,
                   "bad2": float(bad.sum() / region.sum()), "opencv": cv2.__version__}
            print(json.dumps(rec))
            out.append(rec)
    with open(os.path.join(DATA, "opencv_times.json"), "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
