"""Reference outputs of OpenCV's colour functions for the colour tests.

Run: /work/pyenv/venv/bin/python crates/stereo-vision/tools/gen_colour_refs.py
Writes crates/stereo-vision/tests/data/colour/:
  rgb.png              a 96x64 RGB test image (random colours, blocks, all grey levels)
  hsv.png              cv2.cvtColor(rgb, COLOR_RGB2HSV), stored as a 3-channel PNG (H, S, V order)
  median{3,5,7}.png    cv2.medianBlur of the RGB image (RGB order)
  mask.png             a binary blob mask
  components.json      cv2.connectedComponentsWithStats(mask, 4 and 8): labels (run-length) and stats
"""
import json
import os

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "tests", "data", "colour")


def save_rgb(name, img):
    cv2.imwrite(os.path.join(OUT, name), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))


def main():
    os.makedirs(OUT, exist_ok=True)
    rng = np.random.default_rng(66)
    h, w = 64, 96
    rgb = rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
    # Saturated and grey patches, ties between channels, blocks of constant colour.
    rgb[0:8, 0:32] = [255, 0, 0]
    rgb[0:8, 32:64] = [0, 255, 0]
    rgb[0:8, 64:96] = [0, 0, 255]
    rgb[8, :] = np.stack([np.arange(96) * 2] * 3, axis=1).astype(np.uint8)
    rgb[9, :] = np.stack([np.arange(96) * 2, np.arange(96) * 2, 255 - np.arange(96)], axis=1).astype(np.uint8)
    rgb[20:40, 10:30] = [30, 200, 40]
    rgb[40:60, 50:80] = [200, 30, 40]
    save_rgb("rgb.png", rgb)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    save_rgb("hsv.png", hsv)
    for k in (3, 5, 7):
        save_rgb(f"median{k}.png", cv2.medianBlur(rgb, k))
    mask = np.zeros((h, w), np.uint8)
    mask[rng.random((h, w)) < 0.35] = 255
    mask[20:40, 10:30] = 255
    mask[5:7, 70:90] = 255
    mask[50, 0:96:2] = 255
    cv2.imwrite(os.path.join(OUT, "mask.png"), mask)
    comps = {}
    for conn in (4, 8):
        n, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=conn, ltype=cv2.CV_32S)
        comps[str(conn)] = {
            "n": int(n),
            "labels": labels.ravel().tolist(),
            "stats": stats.tolist(),
            "centroids": cents.tolist(),
        }
    with open(os.path.join(OUT, "components.json"), "w") as f:
        json.dump({"generator": "crates/stereo-vision/tools/gen_colour_refs.py", "opencv": cv2.__version__,
                   "width": w, "height": h, "components": comps}, f)
    print("ok", {k: v["n"] for k, v in comps.items()})


if __name__ == "__main__":
    main()
