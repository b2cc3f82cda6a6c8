"""Reference values for the rectification tests, computed by OpenCV.

Run: /work/pyenv/venv/bin/python crates/stereo-vision/tools/gen_rectify_refs.py
Writes crates/stereo-vision/tests/data/rectify_opencv.json: for each case the inputs (K, D, R, T, size,
alpha, flags), OpenCV's stereoRectify outputs (R1, R2, P1, P2, Q, roi1, roi2) and
initUndistortRectifyMap values (CV_32FC1) sampled on a grid of output pixels.
"""
import json
import os

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "tests", "data", "rectify_opencv.json")


def rot_y(deg):
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def k_from_hfov(w, h, hfov):
    f = w / 2 / np.tan(np.deg2rad(hfov) / 2)
    return np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])


def miro_pair(hfov, dist):
    """MiRo's eyes: at (0.0377, +-0.0431, 0.0568) m in the head (ROS axes), each turned 27 deg outward."""
    w, h = 640, 360
    K = k_from_hfov(w, h, hfov)
    # OpenCV optical axes from ROS axes.
    opt_from_ros = np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0.0]])

    def yaw(deg):
        a = np.deg2rad(deg)
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])

    # camera-to-head rotation: head_from_cam = yaw(+-27) * ros_from_opt
    ros_from_opt = opt_from_ros.T
    Rl = yaw(27.0) @ ros_from_opt
    Rr = yaw(-27.0) @ ros_from_opt
    tl = np.array([0.0377, 0.0431, 0.0568])
    tr = np.array([0.0377, -0.0431, 0.0568])
    # x_r = R x_l + T with x = head_from_cam^-1 (p - t)
    R = Rr.T @ Rl
    T = Rr.T @ (tl - tr)
    return K, dist, K.copy(), dist, R, T, (w, h), Rl, tl, Rr, tr


def main():
    rng = np.random.default_rng(6)
    cases = []
    w, h = 640, 360
    K1 = np.array([[520.0, 0, 318.5], [0, 515.0, 181.2], [0, 0, 1]])
    K2 = np.array([[530.0, 0, 322.0], [0, 528.0, 176.9], [0, 0, 1]])
    D1 = np.array([-0.28, 0.09, 0.0012, -0.0008, -0.012])
    D2 = np.array([-0.25, 0.07, -0.0009, 0.0011, -0.008])
    om = np.array([0.01, -0.02, 0.005])
    R, _ = cv2.Rodrigues(om)
    T = np.array([-0.12, 0.004, 0.002])
    setups = [("generic", K1, D1, K2, D2, R, T, (w, h))]
    for hfov in (62.0, 90.0):
        K, D, K2m, D2m, Rm, Tm, size, *_ = miro_pair(hfov, np.array([-0.05, 0.01, 0.0005, -0.0003, 0.0]))
        setups.append((f"miro_toed_out_hfov{int(hfov)}", K, D, K2m, D2m, Rm, Tm, size))
    # A vertical pair.
    Rv, _ = cv2.Rodrigues(np.array([0.003, 0.004, -0.002]))
    setups.append(("vertical", K1, D1 * 0.5, K2, D2 * 0.5, Rv, np.array([0.003, -0.1, 0.001]), (w, h)))
    for name, Ka, Da, Kb, Db, Ri, Ti, size in setups:
        for alpha in (-1.0, 0.0, 0.5, 1.0):
            for flags in (cv2.CALIB_ZERO_DISPARITY, 0):
                if name != "generic" and flags == 0 and alpha not in (-1.0, 0.0):
                    continue
                R1, R2, P1, P2, Q, roi1, roi2 = cv2.stereoRectify(
                    Ka, Da.reshape(1, 5), Kb, Db.reshape(1, 5), size, Ri, Ti.reshape(3, 1), flags=flags, alpha=alpha
                )
                m1x, m1y = cv2.initUndistortRectifyMap(Ka, Da, R1, P1, size, cv2.CV_32FC1)
                m2x, m2y = cv2.initUndistortRectifyMap(Kb, Db, R2, P2, size, cv2.CV_32FC1)
                ys = np.arange(0, size[1], 31)
                xs = np.arange(0, size[0], 41)
                samples = []
                for y in ys:
                    for x in xs:
                        samples.append(
                            [int(x), int(y), float(m1x[y, x]), float(m1y[y, x]), float(m2x[y, x]), float(m2y[y, x])]
                        )
                cases.append(
                    {
                        "name": f"{name}_alpha{alpha}_flags{flags}",
                        "size": list(size),
                        "k1": Ka.tolist(),
                        "d1": Da.tolist(),
                        "k2": Kb.tolist(),
                        "d2": Db.tolist(),
                        "r": Ri.tolist(),
                        "t": Ti.tolist(),
                        "alpha": alpha,
                        "zero_disparity": bool(flags & cv2.CALIB_ZERO_DISPARITY),
                        "R1": R1.tolist(),
                        "R2": R2.tolist(),
                        "P1": P1.tolist(),
                        "P2": P2.tolist(),
                        "Q": Q.tolist(),
                        "roi1": list(roi1),
                        "roi2": list(roi2),
                        "map_samples": samples,
                    }
                )
    # Undistort points reference (iterative, default criteria = 5 iterations) and projectPoints.
    pts = rng.uniform([0, 0], [w, h], size=(50, 2))
    und = cv2.undistortPoints(pts.reshape(-1, 1, 2), K1, D1).reshape(-1, 2)
    obj = np.column_stack([rng.uniform(-1, 1, 50), rng.uniform(-0.6, 0.6, 50), rng.uniform(1.5, 6, 50)])
    proj, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), K1, D1)
    data = {
        "generator": "crates/stereo-vision/tools/gen_rectify_refs.py",
        "opencv": cv2.__version__,
        "cases": cases,
        "undistort_points": {"k": K1.tolist(), "d": D1.tolist(), "pts": pts.tolist(), "out": und.tolist()},
        "project_points": {"k": K1.tolist(), "d": D1.tolist(), "obj": obj.tolist(), "out": proj.reshape(-1, 2).tolist()},
    }
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    tmp = OUT + ".tmp"
    with open(tmp, "w") as f:
        json.dump(data, f)
    os.replace(tmp, OUT)
    print(f"wrote {OUT}: {len(cases)} cases")


if __name__ == "__main__":
    main()
