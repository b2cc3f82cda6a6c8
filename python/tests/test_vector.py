"""vision_avoid.vector: N worlds stepped in Rust equal N single environments stepped in a loop
with Gymnasium 1.x's next-step autoreset, bit for bit, in the calling thread and on rayon threads."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import vision_avoid
from vision_avoid import vector

from conftest import SMALL


def loop_reference(name, config, n, seed, actions):
    """N single envs with next-step autoreset, the way Gymnasium 1.x defines it."""
    envs = [gym.make(f"vision_avoid/{name}", **config).unwrapped for _ in range(n)]
    first = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(envs)])
    auto = [False] * n
    out = []
    for acts in actions:
        step = []
        for i, (e, a) in enumerate(zip(envs, acts)):
            if auto[i]:
                obs, _ = e.reset()
                step.append((obs, 0.0, False, False))
                auto[i] = False
            else:
                obs, r, term, trunc, _ = e.step(int(a))
                step.append((obs, r, term, trunc))
                auto[i] = term or trunc
        out.append(step)
    return first, out


CASES = [
    ("CartPole-v1", 4, 400, None),
    ("CartPole-v1", 3, 200, True),
    ("BraboGrid-v0", 2, 150, False),
    ("SimnavCorridor-v0", 3, 60, True),
    ("RoboboAvoid-v0", 2, 60, None),
    ("MiroRoom-v0", 2, 30, True),
]
# short episodes, so that the autoreset path runs within the test's steps
EXTRA = {"MiroRoom-v0": {"max_steps": 12}}


@pytest.mark.parametrize("name,n,steps,parallel", CASES)
def test_vector_equals_single_envs_in_a_loop(name, n, steps, parallel):
    config = {**SMALL[name], **EXTRA.get(name, {})}
    venv = vector.make(name, n, parallel=parallel, **config)
    assert isinstance(venv, gym.vector.VectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    k = venv.single_action_space.n
    actions = np.random.default_rng(5).integers(0, k, size=(steps, n))
    first, ref = loop_reference(name, config, n, 100, actions)
    obs, infos = venv.reset(seed=100)
    assert obs.shape == (n, *venv.single_observation_space.shape) and obs.dtype == np.float32
    assert np.array_equal(obs, first)
    assert venv.observation_space.contains(obs)
    ended = 0
    for t, acts in enumerate(actions):
        obs, rew, term, trunc, infos = venv.step(acts)
        assert rew.dtype == np.float64 and term.dtype == np.bool_ and trunc.dtype == np.bool_
        for i, (r_obs, r_rew, r_term, r_trunc) in enumerate(ref[t]):
            assert np.array_equal(obs[i], r_obs), (t, i)
            assert (rew[i], term[i], trunc[i]) == (r_rew, r_term, r_trunc), (t, i)
        ended += int(term.sum() + trunc.sum())
    if name != "BraboGrid-v0":
        assert ended > 0, "no episode ended: the autoreset path was not exercised"
    venv.close()


def test_next_step_autoreset_semantics():
    n = 3
    venv = vector.make("CartPole-v1", n)
    single = [gym.make("vision_avoid/CartPole-v1").unwrapped for _ in range(n)]
    obs, _ = venv.reset(seed=0)
    for i, e in enumerate(single):
        assert np.array_equal(obs[i], e.reset(seed=i)[0])
    # push every cart right until each pole falls; check the step after each end
    done_at = {}
    for t in range(200):
        obs, rew, term, trunc, _ = venv.step(np.ones(n, dtype=np.int64))
        for i in range(n):
            if i in done_at and done_at[i] == t - 1:
                # the step after the end: a reset, action ignored, reward 0, both flags false
                assert rew[i] == 0.0 and not term[i] and not trunc[i]
                assert np.array_equal(obs[i], single[i].reset()[0])
            elif i not in done_at:
                s_obs, s_rew, s_term, s_trunc, _ = single[i].step(1)
                assert np.array_equal(obs[i], s_obs) and rew[i] == 1.0
                if s_term or s_trunc:
                    assert term[i] and not trunc[i]
                    done_at[i] = t
        if len(done_at) == n and all(t > d for d in done_at.values()):
            break
    assert len(done_at) == n


def test_each_step_returns_a_fresh_array():
    venv = vector.make("CartPole-v1", 2)
    a, _ = venv.reset(seed=0)
    b, *_ = venv.step(np.zeros(2, dtype=np.int64))
    assert not np.shares_memory(a, b)
    keep = b.copy()
    _, r1, te1, tr1, info1 = venv.step(np.zeros(2, dtype=np.int64))
    assert np.array_equal(b, keep), "a returned observation array was written again"
    _, r2, te2, tr2, info2 = venv.step(np.zeros(2, dtype=np.int64))
    for x, y in ((r1, r2), (te1, te2), (tr1, tr2)):
        assert not np.shares_memory(x, y)
    assert info1 == {} and info1 is not info2


def test_actions_in_any_array_like_form():
    """A list, a strided view, another integer dtype and a column give the same steps as a
    contiguous int64 array (the path Rust reads in place)."""
    forms = [
        lambda a: a,
        lambda a: a.tolist(),
        lambda a: np.repeat(a, 2)[::2],
        lambda a: a.astype(np.int32),
        lambda a: a.reshape(-1, 1),
    ]
    actions = np.random.default_rng(3).integers(0, 2, size=(60, 3)).astype(np.int64)
    runs = []
    for form in forms:
        venv = vector.make("CartPole-v1", 3)
        out = [venv.reset(seed=5)[0]]
        for a in actions:
            obs, rew, term, trunc, _ = venv.step(form(a))
            out += [obs, rew, term, trunc]
        runs.append(out)
    for run in runs[1:]:
        assert all(np.array_equal(x, y) for x, y in zip(runs[0], run))


def test_vector_errors():
    venv = vector.make("CartPole-v1", 2)
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        venv.step(np.zeros(2, dtype=np.int64))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"step got 3 actions for 2 environments"):
        venv.step(np.zeros(3, dtype=np.int64))
    with pytest.raises(ValueError, match=r"action 7 is outside the action space Discrete\(2\)"):
        venv.step(np.array([0, 7]))
    with pytest.raises(ValueError, match=r"num_envs = 0"):
        vector.make("CartPole-v1", 0)
    with pytest.raises(ValueError, match=r"MiroRoom-v0: unknown configuration key `colour`"):
        vector.make("MiroRoom-v0", 2, colour="red")


def test_vector_render_gives_one_frame_per_env():
    venv = vector.make("CartPole-v1", 2, render_mode="rgb_array")
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2 and frames[0].shape == (400, 600, 3)
