"""``vision_avoid.vector.make(name, num_envs, **config)``: N worlds in one ``VectorEnv``.

The sub-environments are stepped in Rust (rayon threads, the GIL released, chosen by the measured
cost of a step: cheap worlds such as CartPole are stepped on the calling thread), and every step
returns four new NumPy arrays (observations, rewards, terminated, truncated) that no later step
writes to. Autoreset is Gymnasium 1.x's default
``AutoresetMode.NEXT_STEP``: when sub-env ``i`` terminates or truncates at step ``t``, step ``t``
returns its last observation; at step ``t + 1`` its action is ignored and it returns the first
observation of a new episode with reward 0 and both flags False.
"""

from __future__ import annotations

import json
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native
from .envs import to_space


class VisionAvoidVectorEnv(VectorEnv):
    """``num_envs`` copies of registry environment ``name``; sub-env ``i`` is built with seed
    ``seed + i`` and ``reset(seed=s)`` seeds it with ``s + i`` (as Gymnasium does).
    ``parallel``: ``None`` (default) chooses threads by the measured cost of a step, ``True``
    always uses rayon threads, ``False`` never."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}

    def __init__(
        self,
        name: str,
        num_envs: int,
        *,
        seed: int = 0,
        parallel: bool | None = None,
        render_mode: str | None = None,
        **config: Any,
    ):
        self.name = name
        self._raw = _native.VecEnv(name, json.dumps(config), int(num_envs), int(seed), parallel)
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.single_observation_space = to_space(self._raw.observation_space())
        self.single_action_space = to_space(self._raw.action_space())
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is None:
            seeds = None
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = [int(s) for s in seed]
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset got {len(seeds)} seeds for {self.num_envs} environments")
        if seed is not None:
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(
                seeds[0] if seeds else None
            )
        return self._raw.reset(seeds), {}

    def step(self, actions):
        # one call: Rust reads the actions (a contiguous int64 array in place, anything else
        # through numpy.ascontiguousarray) and builds the 5-tuple with four new arrays
        return self._raw.step(actions)

    def render(self):
        if self.render_mode is None:
            return None
        return tuple(self._raw.render(i) for i in range(self.num_envs))

    def close_extras(self, **kwargs):
        self._raw = None


def make(name: str, num_envs: int, **kwargs: Any) -> VisionAvoidVectorEnv:
    """A vector env of ``num_envs`` copies of registry environment ``name`` (the
    ``vision_avoid/`` prefix and Gymnasium ids are accepted); ``kwargs`` are its configuration
    keys plus ``seed``, ``parallel`` and ``render_mode``."""
    if name.startswith("vision_avoid/"):
        name = name[len("vision_avoid/"):]
    return VisionAvoidVectorEnv(name, num_envs, **kwargs)
