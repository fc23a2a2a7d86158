"""Uniform random inputs: the adversarial baseline and the shield's test input."""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import world_behind


class RandomPolicy:
    """u_i uniform in the box [−ū_i, ū_i]^n_input (the env's action space; the world
    projects onto the ball ‖u_i‖ ≤ ū_i), drawn from a generator seeded by ``reset``'s
    seed (``None``: the world's seed), so episodes replay exactly."""

    def __init__(self) -> None:
        self._rng: np.random.Generator | None = None
        self._bounds: np.ndarray | None = None
        self._n_input = 0

    def reset(self, env_or_world: Any, seed: int | None = None) -> None:
        world = world_behind(env_or_world)
        self._bounds = np.asarray(world.config.input_bounds, dtype=np.float64)
        self._n_input = int(world.n_input)
        self._rng = np.random.default_rng(int(world.seed) if seed is None else int(seed))

    def act(self, observations: Any) -> np.ndarray:
        if self._rng is None or self._bounds is None:
            raise RuntimeError("RandomPolicy.act called before reset")
        b = self._bounds[:, None]
        return self._rng.uniform(-1.0, 1.0, size=(len(self._bounds), self._n_input)) * b

    def diagnostics(self) -> dict[str, float]:
        return {}
