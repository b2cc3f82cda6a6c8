"""The installed package stands alone: every world's built-in scenes and robot models are compiled
into the extension, so nothing is read from the source checkout it was built from.

`.ci/run` builds the package from a copy of the sources, removes the copy, and names it in
``VISION_AVOID_BUILT_FROM``; these tests then check that the copy is gone and that every registered
environment still resets and steps. Without that variable (a developer's ``pip install ./python``)
they still step every world, but cannot prove the sources are out of reach, so the proof is skipped.
"""

import os
import pathlib

import gymnasium as gym
import numpy as np
import pytest

import vision_avoid

from conftest import SMALL


def test_the_package_is_not_imported_from_the_sources():
    path = pathlib.Path(vision_avoid.__file__).resolve()
    assert "site-packages" in path.parts, f"vision_avoid imported from {path}, not an installed copy"


def test_the_sources_it_was_built_from_are_gone():
    built_from = os.environ.get("VISION_AVOID_BUILT_FROM")
    if not built_from:
        pytest.skip("VISION_AVOID_BUILT_FROM is not set: the package was built from sources still present")
    assert not pathlib.Path(built_from).exists(), f"{built_from} still exists: the check proves nothing"


@pytest.mark.parametrize("name", list(SMALL))
def test_every_world_resets_and_steps_from_the_installed_package(name, tmp_path, monkeypatch):
    # run from an empty directory, so that no relative path to assets/ can resolve either
    monkeypatch.chdir(tmp_path)
    env = gym.make(f"vision_avoid/{name}", **SMALL[name])
    obs, _ = env.reset(seed=0)
    assert np.isfinite(obs).all()
    for _ in range(3):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert np.isfinite(obs).all() and np.isfinite(reward)
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()
