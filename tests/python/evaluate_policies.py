"""A policy registered through the registry's public API (`swarmpc.policies.POLICIES`),
for tests/python/test_evaluate.py: spawned workers import this module (``imports=``)
to see it. It holds every agent still and reports how often it acted."""

from __future__ import annotations

from typing import Any

import numpy as np
from swarmpc.policies import POLICIES

NAME = "eval_hold"


class HoldPolicy:
    """u = 0, with ``diagnostics()`` counting the calls of ``act`` since ``reset``."""

    def __init__(self) -> None:
        self.shape: tuple[int, int] | None = None
        self.acts = 0

    def reset(self, env_or_world: Any, seed: int | None = None) -> None:
        world = getattr(env_or_world, "world", env_or_world)
        self.shape = (world.n_agents, world.n_input)
        self.acts = 0

    def act(self, observations: Any) -> np.ndarray:
        assert self.shape is not None
        self.acts += 1
        return np.zeros(self.shape)

    def diagnostics(self) -> dict[str, Any]:
        return {"acts": self.acts}


POLICIES.setdefault(NAME, HoldPolicy)
