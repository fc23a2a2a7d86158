"""The policy protocol shared by reference laws, learned policies and the DNMPC."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """Maps observations to actions for all agents of one world.

    ``reset`` is called once per episode with the world (or the environment wrapping
    it) before the first ``act``; a policy reads static data there (goals, masses,
    bounds). ``act`` returns a float64 array of shape (n_agents, n_input).

    ``observations`` is what the caller's loop has: ``world.states`` in
    :func:`swarmpc.run_policy`, the env's observations in an env loop. Policies that
    need more than that (the DNMPC, the CBF filter) read the agents' local views from
    the world they were reset with, never global state beyond it.

    Optional: ``diagnostics()`` returns :data:`Diagnostics` of the last ``act``.
    """

    def reset(self, env_or_world: Any, seed: int | None = None) -> None: ...

    def act(self, observations: Any) -> np.ndarray: ...


#: A policy's ``diagnostics()`` (optional): per-step numbers of the last ``act``, one flat
#: level of string keys (no nesting), so that loggers and the evaluation store them as
#: columns.
Diagnostics = dict[str, float | int | bool]


def world_of(env_or_world: Any) -> Any:
    """The `swarmpc.World` behind a World or an environment exposing `.world`."""
    return getattr(env_or_world, "world", env_or_world)


def world_behind(env_or_world: Any) -> Any:
    """The `swarmpc.World` behind a World, an env exposing ``.world``, or a wrapped env
    (``env.unwrapped.world``)."""
    unwrapped = getattr(env_or_world, "unwrapped", None)
    if unwrapped is not None and hasattr(unwrapped, "world"):
        return unwrapped.world
    return world_of(env_or_world)


def stack_states(observations: Any) -> np.ndarray:
    """Agent states as an (n_agents, n_state) array.

    Accepts the states array itself (``world.states``), a sequence of local views
    (dicts with a ``"state"`` entry, ``world.local_view(i)``), or a mapping of agent name
    to such a view (in agent order).
    """
    if isinstance(observations, Mapping):
        observations = list(observations.values())
    if isinstance(observations, Sequence) and observations and isinstance(observations[0], Mapping):
        return np.asarray([np.asarray(v["state"], dtype=np.float64) for v in observations])
    return np.asarray(observations, dtype=np.float64)
