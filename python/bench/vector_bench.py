"""Steps per second of CartPole-v1 vector envs, side by side in one run: vision_avoid.vector
(Rust), EnvPool, Gymnasium's SyncVectorEnv and AsyncVectorEnv; and the MiRo depth env stepped
through Python (gymnasium.make) against the same env stepped from Rust alone.

    pip install ./python envpool
    python python/bench/vector_bench.py [--sizes 1,2,4,8] [--steps 20000] [--repeats 5] [--out FILE.jsonl]

Every CartPole figure is the median over `--repeats` timed runs of `--steps` vector steps (after a
warm-up of 200), counted in environment steps (vector steps × N); the runs of all implementations
are interleaved (round k runs each once). Peers that are not installed are left out and
named. The MiRo figures are per CPU second of the process (all threads), measured alternately.
Actions are drawn once from a seeded generator and replayed to every implementation.
"""

import argparse
import json
import statistics
import sys
import time

import gymnasium as gym
import numpy as np


def warm(step, actions):
    for a in actions[: min(200, len(actions))]:
        step(a)


def rate(step, actions):
    """Env steps/s of `step(actions[k])` over the rows of `actions`."""
    t0 = time.perf_counter()
    for a in actions:
        step(a)
    return len(actions) * actions.shape[1] / (time.perf_counter() - t0)


def ours(n):
    from vision_avoid import vector

    env = vector.make("CartPole-v1", n)
    env.reset(seed=0)
    return env.step, env.close


def envpool_env(threads=None):
    def make(n):
        import envpool

        extra = {} if threads is None else {"num_threads": threads}
        env = envpool.make("CartPole-v1", env_type="gymnasium", num_envs=n, seed=0, **extra)
        env.reset()
        return env.step, env.close

    return make


def gym_vec(mode):
    def make(n):
        env = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode=mode)
        env.reset(seed=0)
        return env.step, env.close

    return make


def cartpole(sizes, steps, repeats, emit):
    """Per size, every implementation is built once, then timed in `repeats` rounds, each round
    running every implementation once in turn (interleaved, so a change of the machine's load
    falls on all of them alike)."""
    peers = [("vision_avoid", ours), ("envpool", envpool_env()), ("envpool-1thread", envpool_env(1)),
             ("gymnasium-sync", gym_vec("sync")),
             ("gymnasium-async", gym_vec("async"))]
    table = {}
    for n in sizes:
        actions = np.random.default_rng(n).integers(0, 2, size=(steps, n)).astype(np.int64)
        live = []
        for name, make in peers:
            try:
                step, close = make(n)
            except ImportError as e:
                print(f"# {name}: not installed ({e}); left out", file=sys.stderr)
                continue
            k = actions if name != "gymnasium-async" else actions[: max(steps // 40, 200)]
            warm(step, k)
            live.append((name, step, close, k, []))
        for _ in range(repeats):
            for name, step, _, k, rates in live:
                rates.append(rate(step, k))
        for name, _, close, k, rates in live:
            close()
            med = statistics.median(rates)
            table[(name, n)] = med
            emit({"bench": "cartpole-vector", "impl": name, "num_envs": n, "steps_per_s": med,
                  "runs": rates, "vector_steps": len(k)})
    return table


def miro_depth(steps, repeats, emit):
    import vision_avoid  # noqa: F401
    from vision_avoid import _native

    config = {"obs": "depth"}
    env = gym.make("vision_avoid/MiroRoom-v0", **config)
    actions = np.random.default_rng(0).integers(0, 3, size=steps)
    # CPU seconds of the process (every thread), not wall time: on a shared, loaded machine the
    # wall time of a 10 ms step swings by 3x between runs, the CPU time much less.
    py, rs = [], []
    for _ in range(repeats):
        # building the env (scene, cameras) is not stepping: its CPU time, measured by a
        # zero-step call, is taken off
        c0 = time.process_time()
        _native.rust_step_seconds("MiroRoom-v0", json.dumps(config), [], 0)
        c1 = time.process_time()
        _native.rust_step_seconds("MiroRoom-v0", json.dumps(config), actions.tolist(), 0)
        rs.append(steps / (time.process_time() - c1 - (c1 - c0)))
        c0 = time.process_time()
        env.reset(seed=0)
        for a in actions:
            _, _, term, trunc, _ = env.step(int(a))
            if term or trunc:
                env.reset()
        py.append(steps / (time.process_time() - c0))
    out = {"bench": "miro-room-depth-single", "clock": "process CPU time", "python_steps_per_s": statistics.median(py),
           "rust_steps_per_s": statistics.median(rs), "ratio": statistics.median(py) / statistics.median(rs),
           "python_runs": py, "rust_runs": rs, "steps": steps, "config": config}
    emit(out)
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--sizes", default="1,2,4,8")
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--miro-steps", type=int, default=300)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    sink = open(a.out, "w") if a.out else None

    def emit(obj):
        line = json.dumps(obj)
        print(line)
        if sink:
            sink.write(line + "\n")
            sink.flush()

    sizes = [int(s) for s in a.sizes.split(",")]
    table = cartpole(sizes, a.steps, a.repeats, emit)
    miro = miro_depth(a.miro_steps, a.repeats, emit) if a.miro_steps > 0 else None
    print("\n| N | vision_avoid | envpool | ratio | envpool 1 thread | ratio | sync | ratio | async | ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in sizes:
        o = table.get(("vision_avoid", n))
        cells = [f"{o:,.0f}" if o else "—"]
        for peer in ("envpool", "envpool-1thread", "gymnasium-sync", "gymnasium-async"):
            v = table.get((peer, n))
            cells += [f"{v:,.0f}", f"{o / v:.2f}×"] if v and o else ["—", "—"]
        print(f"| {n} | " + " | ".join(cells) + " |")
    if miro:
        print(f"\nMiRo room, depth, one env (per CPU second): Python {miro['python_steps_per_s']:.1f} "
              f"steps/s, Rust {miro['rust_steps_per_s']:.1f} steps/s, ratio {miro['ratio']:.3f}")


if __name__ == "__main__":
    main()
