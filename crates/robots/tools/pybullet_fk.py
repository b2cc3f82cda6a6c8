#!/usr/bin/env python3
"""Reference forward kinematics from pybullet for tests/pybullet_fk.rs.

Writes tests/fixtures/pybullet_fk.json: for each URDF, random joint configurations and every link's
URDF link frame (getLinkState(..., computeForwardKinematics=True) indices 4 and 5) expressed in the
root link's frame. The root link frame in the world is recovered from the base's centre-of-mass pose
(getBasePositionAndOrientation) and the base's local inertial frame (getDynamicsInfo indices 3, 4),
so the result does not depend on where pybullet puts the base.

Mimic joints (<mimic>) are set from their leader (pybullet itself ignores mimic tags).

Run: /work/pyenv/venv/bin/python crates/robots/tools/pybullet_fk.py   (pybullet 3.2.7)
"""
import filecmp
import json
import math
import os
import random
import sys
import xml.etree.ElementTree as ET

import pybullet as p
import pybullet_data

HERE = os.path.dirname(os.path.abspath(__file__))
CRATE = os.path.dirname(HERE)
ROOT = os.path.dirname(os.path.dirname(CRATE))
DATA = pybullet_data.getDataPath()
SEED = 20251213
CONFIGS = 25

# (path used by the Rust test relative to the crate, path pybullet loads)
ROBOTS = [
    ("tests/fixtures/pybullet_data/kuka_iiwa_model.urdf", os.path.join(DATA, "kuka_iiwa/model.urdf")),
    ("tests/fixtures/pybullet_data/r2d2.urdf", os.path.join(DATA, "r2d2.urdf")),
    ("tests/fixtures/pybullet_data/panda.urdf", os.path.join(DATA, "franka_panda/panda.urdf")),
    ("tests/fixtures/pybullet_data/a1.urdf", os.path.join(DATA, "a1/a1.urdf")),
    ("../../assets/robots/miro.urdf", os.path.join(ROOT, "assets/robots/miro.urdf")),
    ("../../assets/robots/tal_brabo.urdf", os.path.join(ROOT, "assets/robots/tal_brabo.urdf")),
    ("../../assets/robots/robobo.urdf", os.path.join(ROOT, "assets/robots/robobo.urdf")),
    ("../../assets/robots/quadrotor.urdf", os.path.join(ROOT, "assets/robots/quadrotor.urdf")),
]


def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def qconj(a):
    return (-a[0], -a[1], -a[2], a[3])


def qrot(q, v):
    x, y, z, w = qmul(qmul(q, (v[0], v[1], v[2], 0.0)), qconj(q))
    return (x, y, z)


def inverse(pos, orn):
    ci = qconj(orn)
    r = qrot(ci, pos)
    return ((-r[0], -r[1], -r[2]), ci)


def compose(a, b):
    (pa, qa), (pb, qb) = a, b
    r = qrot(qa, pb)
    return ((pa[0] + r[0], pa[1] + r[1], pa[2] + r[2]), qmul(qa, qb))


def mimics(path):
    out = {}
    for j in ET.parse(path).getroot().findall("joint"):
        m = j.find("mimic")
        if m is not None:
            out[j.get("name")] = (m.get("joint"), float(m.get("multiplier", 1.0)), float(m.get("offset", 0.0)))
    return out


def root_name(path):
    root = ET.parse(path).getroot()
    children = {j.find("child").get("link") for j in root.findall("joint")}
    roots = [l.get("name") for l in root.findall("link") if l.get("name") not in children]
    assert len(roots) == 1, roots
    return roots[0]


def main():
    rng = random.Random(SEED)
    p.connect(p.DIRECT)
    out = {
        "generator": "crates/robots/tools/pybullet_fk.py",
        "pybullet_version": p.getAPIVersion(),
        "seed": SEED,
        "robots": [],
    }
    for rel, load in ROBOTS:
        fixture = os.path.normpath(os.path.join(CRATE, rel))
        if not os.path.exists(load):
            print(f"skip {rel}: {load} missing", file=sys.stderr)
            continue
        if fixture != os.path.normpath(load) and not filecmp.cmp(fixture, load, shallow=False):
            sys.exit(f"{fixture} differs from {load}; copy it again")
        body = p.loadURDF(load, useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE)
        mim = mimics(load)
        n = p.getNumJoints(body)
        info = [p.getJointInfo(body, j) for j in range(n)]
        names = [i[1].decode() for i in info]
        links = [i[12].decode() for i in info]
        index = {nm: j for j, nm in enumerate(names)}
        base_name = root_name(load)
        configs = []
        for _ in range(CONFIGS):
            values = {}
            for j, i in enumerate(info):
                kind, lo, hi = i[2], i[8], i[9]
                if kind == p.JOINT_FIXED or names[j] in mim:
                    continue
                if lo < hi:
                    v = rng.uniform(lo, hi)
                elif kind == p.JOINT_PRISMATIC:
                    v = rng.uniform(-0.5, 0.5)
                else:
                    v = rng.uniform(-math.pi, math.pi)
                values[names[j]] = v
            for nm, (lead, mult, off) in mim.items():
                values[nm] = mult * values[lead] + off
            for nm, v in values.items():
                p.resetJointState(body, index[nm], v)
            base_pos, base_orn = p.getBasePositionAndOrientation(body)
            dyn = p.getDynamicsInfo(body, -1)
            root = compose((base_pos, base_orn), inverse(dyn[3], dyn[4]))
            root_inv = inverse(*root)
            frames = {base_name: {"xyz": [0.0, 0.0, 0.0], "quat_xyzw": [0.0, 0.0, 0.0, 1.0]}}
            frames[base_name] = {
                "xyz": list(compose(root_inv, root)[0]),
                "quat_xyzw": list(compose(root_inv, root)[1]),
            }
            for j in range(n):
                s = p.getLinkState(body, j, computeForwardKinematics=True)
                pos, orn = compose(root_inv, (s[4], s[5]))
                frames[links[j]] = {"xyz": list(pos), "quat_xyzw": list(orn)}
            configs.append({"joints": values, "links": frames})
        out["robots"].append({"urdf": rel, "configs": configs})
        p.removeBody(body)
        print(f"{rel}: {n} joints, {len(configs)} configurations", file=sys.stderr)
    dest = os.path.join(CRATE, "tests/fixtures/pybullet_fk.json")
    tmp = dest + ".tmp"
    with open(tmp, "w") as f:
        json.dump(out, f)
        f.write("\n")
    os.replace(tmp, dest)
    print(f"wrote {dest}", file=sys.stderr)


if __name__ == "__main__":
    main()
