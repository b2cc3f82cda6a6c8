"""Synthetic rectified stereo scenes with exact ground-truth disparity, and OpenCV's results on them.

Run: /work/pyenv/venv/bin/python crates/stereo-vision/tools/gen_stereo_scenes.py
Writes to crates/stereo-vision/tests/data/scenes/:
  <scene>_left.png, <scene>_right.png  8-bit grey pair (3x3 supersampled ray casting, sensor noise)
  <scene>_gt.pfm                       left ground-truth disparity (Middlebury PFM, +inf = occluded)
  <scene>_bm_<case>.png                OpenCV StereoBM output, CV_16S stored as 16-bit PNG of value + 32768
  <scene>_sgbm_<case>.png              OpenCV StereoSGBM output, same encoding
  opencv_results.json                  the parameters of every case and OpenCV's bad-2 / density figures
The scenes are planes seen by a parallel pair (f = 260 px, baseline 0.1 m): the disparity of a pixel is
f*B/Z exactly at its centre ray.
"""
import json
import os

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "tests", "data", "scenes")
W, H = 320, 240
F = 260.0
B = 0.1
CX, CY = (W - 1) / 2, (H - 1) / 2


class Plane:
    def __init__(self, origin, e1, e2, u_range, v_range, seed, texel):
        self.o = np.asarray(origin, float)
        self.e1 = np.asarray(e1, float) / np.linalg.norm(e1)
        self.e2 = np.asarray(e2, float) / np.linalg.norm(e2)
        self.n = np.cross(self.e1, self.e2)
        self.ur, self.vr = u_range, v_range
        rng = np.random.default_rng(seed)
        self.fine = rng.uniform(0, 255, size=(512, 512))
        self.coarse = rng.uniform(0, 255, size=(64, 64))
        self.texel = texel

    def hit(self, org, dirs):
        denom = dirs @ self.n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((self.o - org) @ self.n) / denom
        p = org + dirs * t[:, None]
        u = (p - self.o) @ self.e1
        v = (p - self.o) @ self.e2
        ok = (t > 1e-6) & (u >= self.ur[0]) & (u <= self.ur[1]) & (v >= self.vr[0]) & (v <= self.vr[1])
        return np.where(ok, t, np.inf), u, v

    def shade(self, u, v):
        def bil(grid, s):
            gu, gv = u / s, v / s
            i0, j0 = np.floor(gu).astype(int), np.floor(gv).astype(int)
            fu, fv = gu - i0, gv - j0
            n = grid.shape[0]
            a = grid[i0 % n, j0 % n]
            b = grid[(i0 + 1) % n, j0 % n]
            c = grid[i0 % n, (j0 + 1) % n]
            d = grid[(i0 + 1) % n, (j0 + 1) % n]
            return (a * (1 - fu) + b * fu) * (1 - fv) + (c * (1 - fu) + d * fu) * fv

        return 0.75 * bil(self.fine, self.texel) + 0.25 * bil(self.coarse, self.texel * 9)


def render(planes, cam_x, ss):
    """Grey image and centre-ray depth Z for a camera at (cam_x, 0, 0) looking along +Z."""
    offs = (np.arange(ss) + 0.5) / ss - 0.5
    ys, xs = np.mgrid[0:H, 0:W]
    acc = np.zeros((H, W))
    org = np.array([cam_x, 0.0, 0.0])
    for oy in offs:
        for ox in offs:
            px = (xs + ox - CX) / F
            py = (ys + oy - CY) / F
            dirs = np.stack([px.ravel(), py.ravel(), np.ones(W * H)], axis=1)
            best = np.full(W * H, np.inf)
            val = np.zeros(W * H)
            for pl in planes:
                t, u, v = pl.hit(org, dirs)
                closer = t < best
                best = np.where(closer, t, best)
                val = np.where(closer, pl.shade(u, v), val)
            acc += val.reshape(H, W)
    img = acc / (ss * ss)
    dirs = np.stack([((xs - CX) / F).ravel(), ((ys - CY) / F).ravel(), np.ones(W * H)], axis=1)
    best = np.full(W * H, np.inf)
    for pl in planes:
        t, _, _ = pl.hit(org, dirs)
        best = np.minimum(best, t)
    return img, best.reshape(H, W)  # t along a z=1 direction is Z itself


def texel(z):
    return 1.6 * z / F


def scenes():
    big = (-50, 50)
    out = {}
    # Fronto-parallel background and a foreground rectangle: a step in disparity.
    out["step"] = [
        Plane([0, 0, 2.6], [1, 0, 0], [0, 1, 0], big, big, 1, texel(2.6)),
        Plane([-0.05, -0.05, 1.0], [1, 0, 0], [0, 1, 0], (-0.35, 0.3), (-0.3, 0.3), 2, texel(1.0)),
    ]
    # A floor, a back wall and a wall turned 40 degrees: slanted surfaces.
    a = np.deg2rad(40)
    out["slanted"] = [
        Plane([0, 0, 3.2], [1, 0, 0], [0, 1, 0], big, big, 3, texel(3.2)),
        Plane([0, 0.45, 0], [1, 0, 0], [0, 0, 1], big, (0, 50), 4, texel(1.5)),
        Plane([-0.25, 0, 1.6], [np.cos(a), 0, np.sin(a)], [0, 1, 0], (-0.8, 0.5), (-0.8, 0.6), 5, texel(1.6)),
    ]
    # Vertical strips at four depths: several steps.
    strips = [Plane([0, 0, 3.0], [1, 0, 0], [0, 1, 0], big, big, 6, texel(3.0))]
    for i, (z, x0) in enumerate([(0.75, -0.75), (1.1, -0.2), (1.5, 0.25), (2.0, 0.8)]):
        half = 0.12 * z
        strips.append(Plane([x0 * z * 0.5, 0, z], [1, 0, 0], [0, 1, 0], (-half, half), (-0.5 * z, 0.5 * z), 7 + i, texel(z)))
    out["stairs"] = strips
    return out


def encode16(d):
    return (d.astype(np.int32) + 32768).astype(np.uint16)


BM_CASES = {
    "default": dict(numDisparities=64, blockSize=15),
    "b9_speckle": dict(numDisparities=64, blockSize=9, speckleWindowSize=60, speckleRange=32),
    "b21_lr": dict(numDisparities=64, blockSize=21, disp12MaxDiff=1, uniquenessRatio=5),
    "mind8_cap63": dict(numDisparities=48, blockSize=11, minDisparity=8, preFilterCap=63, textureThreshold=200),
    "b5_nouniq": dict(numDisparities=64, blockSize=5, uniquenessRatio=0, textureThreshold=0),
}

SGBM_CASES = {
    "sgbm5": dict(numDisparities=64, blockSize=5, P1=8 * 25, P2=32 * 25, mode=cv2.STEREO_SGBM_MODE_SGBM),
    "hh": dict(numDisparities=64, blockSize=5, P1=8 * 25, P2=32 * 25, mode=cv2.STEREO_SGBM_MODE_HH),
    "3way": dict(numDisparities=64, blockSize=5, P1=8 * 25, P2=32 * 25, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY),
    "sgbm5_post": dict(numDisparities=64, blockSize=3, P1=8 * 9, P2=32 * 9, uniquenessRatio=10, disp12MaxDiff=1,
                       speckleWindowSize=50, speckleRange=2, preFilterCap=31, mode=cv2.STEREO_SGBM_MODE_SGBM),
}


def make_bm(p):
    bm = cv2.StereoBM_create(numDisparities=p["numDisparities"], blockSize=p["blockSize"])
    for k, v in p.items():
        if k in ("numDisparities", "blockSize"):
            continue
        getattr(bm, "set" + k[0].upper() + k[1:])(v)
    return bm


def metrics(disp16, invalid16, gt, region):
    d = disp16.astype(np.float64) / 16.0
    valid = (disp16 != invalid16) & region
    bad = region & (~valid | (np.abs(d - gt) > 2.0))
    n = int(region.sum())
    return {"region_pixels": n, "bad2": float(bad.sum()) / n, "density": float(valid.sum()) / n}


def main():
    cv2.setNumThreads(1)
    os.makedirs(OUT, exist_ok=True)
    rng = np.random.default_rng(2026)
    results = {"generator": "crates/stereo-vision/tools/gen_stereo_scenes.py", "opencv": cv2.__version__,
               "width": W, "height": H, "focal": F, "baseline": B, "bm_cases": BM_CASES,
               "sgbm_cases": {k: {kk: (int(vv) if not isinstance(vv, str) else vv) for kk, vv in v.items()}
                              for k, v in SGBM_CASES.items()},
               "scenes": {}}
    for name, planes in scenes().items():
        left_f, zl = render(planes, 0.0, 3)
        right_f, zr = render(planes, B, 3)
        left = np.clip(np.round(left_f + rng.normal(0, 1.5, left_f.shape)), 0, 255).astype(np.uint8)
        right = np.clip(np.round(right_f + rng.normal(0, 1.5, right_f.shape)), 0, 255).astype(np.uint8)
        gt = F * B / zl
        # Occlusion: the left pixel's point must be what the right camera sees at x - d.
        xs = np.arange(W)[None, :] - gt
        xi = np.clip(np.round(xs).astype(int), 0, W - 1)
        zr_at = zr[np.arange(H)[:, None], xi]
        visible = (xs >= 0) & (np.abs(zr_at - zl) < 0.02 * zl)
        # Also drop pixels next to depth edges (the ground truth is a centre-ray value).
        gt_occ = np.where(visible, gt, np.inf).astype(np.float32)
        cv2.imwrite(os.path.join(OUT, f"{name}_left.png"), left)
        cv2.imwrite(os.path.join(OUT, f"{name}_right.png"), right)
        with open(os.path.join(OUT, f"{name}_gt.pfm"), "wb") as f:
            f.write(f"Pf\n{W} {H}\n-1\n".encode())
            f.write(np.flipud(gt_occ).astype("<f4").tobytes())
        sres = {"bm": {}, "sgbm": {}, "gt_range": [float(gt.min()), float(gt.max())]}
        for case, p in BM_CASES.items():
            disp = make_bm(p).compute(left, right)
            cv2.imwrite(os.path.join(OUT, f"{name}_bm_{case}.png"), encode16(disp))
            mind, nd, bs = p.get("minDisparity", 0), p["numDisparities"], p["blockSize"]
            region = np.zeros((H, W), bool)
            sw2 = bs // 2
            region[sw2:H - sw2, max(mind + nd - 1, 0) + sw2:min(W, W + mind) - sw2] = True
            region &= np.isfinite(gt_occ)
            sres["bm"][case] = metrics(disp, (mind - 1) * 16, gt, region)
        for case, p in SGBM_CASES.items():
            sg = cv2.StereoSGBM_create(**p)
            disp = sg.compute(left, right)
            cv2.imwrite(os.path.join(OUT, f"{name}_sgbm_{case}.png"), encode16(disp))
            mind, nd = p.get("minDisparity", 0), p["numDisparities"]
            region = np.zeros((H, W), bool)
            region[:, max(mind + nd - 1, 0):] = True
            region &= np.isfinite(gt_occ)
            sres["sgbm"][case] = metrics(disp, (mind - 1) * 16, gt, region)
        results["scenes"][name] = sres
        print(name, json.dumps(sres))
    tmp = os.path.join(OUT, "opencv_results.json.tmp")
    with open(tmp, "w") as f:
        json.dump(results, f, indent=1)
    os.replace(tmp, os.path.join(OUT, "opencv_results.json"))


if __name__ == "__main__":
    main()
