"""Peer of `cargo xtask perf --peers`: OpenCV StereoBM / StereoSGBM on the image pairs that perf writes
as PNG, one thread (cv2.setNumThreads(1)), with the parameters of the stereo benchmark: 64 disparities,
BM block 15 (OpenCV defaults otherwise), SGBM MODE_SGBM block 5 P1 = 8*3*25 P2 = 32*3*25.
Prints one JSON line per (algo, pair): {"algo", "name", "width", "height", "median_ms", "valid"}.

usage: opencv_stereo.py NAME=LEFT.png,RIGHT.png [NAME=...] [--quick]
"""
import json
import sys
import time

import cv2
import numpy as np

cv2.setNumThreads(1)


def median(v):
    s = sorted(v)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def timed(f, warmup_s, repeats, min_repeat_s):
    t = time.perf_counter()
    out = f()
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
    return median(per), out


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    if not args:
        raise SystemExit(__doc__)
    quick = "--quick" in sys.argv[1:]
    plan = (0.05, 5, 0.02) if quick else (0.3, 15, 0.1)
    bm = cv2.StereoBM_create(numDisparities=64, blockSize=15)
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=64, blockSize=5, P1=8 * 3 * 25, P2=32 * 3 * 25,
                                 mode=cv2.STEREO_SGBM_MODE_SGBM)
    for a in args:
        name, paths = a.split("=", 1)
        lp, rp = paths.split(",")
        left = cv2.imread(lp, cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(rp, cv2.IMREAD_GRAYSCALE)
        if left is None or right is None:
            raise SystemExit(f"cannot read {lp} or {rp}")
        for algo, m in (("bm", bm), ("sgbm", sgbm)):
            med, disp = timed(lambda: m.compute(left, right), *plan)
            valid = int(np.count_nonzero(disp >= 0))
            print(json.dumps({"algo": algo, "name": name, "width": left.shape[1], "height": left.shape[0],
                              "median_ms": med * 1e3, "valid": valid}), flush=True)


if __name__ == "__main__":
    main()
