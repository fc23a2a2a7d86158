"""Stable-Baselines3 adapter for `VectorEnv` with parameter sharing: every agent of every
world is one SB3 env (num_envs * n_agents of them), stepped in one Rust call, with no
SuperSuit Python loop. Needs stable-baselines3 (`pip install swarmpc[sb3]`).

>>> from stable_baselines3 import PPO                                        # doctest: +SKIP
>>> venv = SB3VecEnv(num_envs=16, seed=0, max_cycles=100)                    # doctest: +SKIP
>>> PPO("MlpPolicy", VecMonitor(venv)).learn(10_000)                          # doctest: +SKIP

Episodes of all agents of one world end together (the world resets when all its agents
are done), so ``dones`` is the world's flag repeated per agent; an agent that terminated
earlier gets zero reward and keeps observing until then. ``infos[k]`` carries "cost",
"costs" (per kind), "terminal_observation" and "TimeLimit.truncated" on episode ends, and
"episode_metrics" (the world's metrics) on the first agent of a world that ended.
`render_mode` is None (a batch does not render); `reward_scale` scales the rewards as in
`VectorEnv`.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium import Wrapper
from gymnasium import spaces as gym_spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .rewards import KINDS
from .vector import VectorEnv

#: Which envs a VecEnv method addresses (SB3's VecEnvIndices): all (None), one, or several.
_Indices = int | Iterable[int] | None


class SB3VecEnv(VecEnv):
    # Read by SB3's VecEnv.__init__ through get_attr (it warns when there is none).
    render_mode = None

    def __init__(self, config: Any = None, num_envs: int = 1, seed: int = 0, **kwargs: Any):
        self.venv = VectorEnv(config, num_envs=num_envs, seed=seed, **kwargs)
        self.n_worlds, self.n_agents = self.venv.num_envs, self.venv.n_agents
        bound = float(np.max(self.venv.action_space.high))
        action_space = gym_spaces.Box(-bound, bound, shape=(self.venv.n_input,), dtype=np.float32)
        super().__init__(self.n_worlds * self.n_agents, self.venv.single_observation_space, action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None

    def _flat(self, x: np.ndarray) -> np.ndarray:
        return x.reshape(self.num_envs, *x.shape[2:])

    def reset(self) -> np.ndarray:
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed = None
        return self._flat(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.n_worlds, self.n_agents, -1)

    def step_wait(
        self,
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.bool_], list[dict[str, Any]]]:
        assert self._actions is not None, "step_wait() called before step_async()"
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        done_world = info["done"]
        dones = np.repeat(done_world, self.n_agents)
        flat_obs = self._flat(obs)
        cost = info["cost"].ravel()
        costs = info["costs"].reshape(self.num_envs, len(KINDS))
        infos: list[dict[str, Any]] = [
            {"cost": float(cost[k]), "costs": dict(zip(KINDS, costs[k].tolist()))} for k in range(self.num_envs)
        ]
        if done_world.any():
            final = self._flat(info["final_observation"])
            t, tr = term.ravel(), trunc.ravel()
            for b in np.flatnonzero(done_world):
                for i in range(self.n_agents):
                    k = b * self.n_agents + i
                    infos[k]["terminal_observation"] = final[k]
                    infos[k]["TimeLimit.truncated"] = bool(tr[k] and not t[k])
                infos[b * self.n_agents]["episode_metrics"] = info["final_metrics"][b]
        return flat_obs, rew.ravel().astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def seed(self, seed: int | None = None) -> list[int | None]:
        self._seed = None if seed is None else VectorEnv._check_seed(seed)
        return [None if seed is None else seed + b for b in range(self.n_worlds) for _ in range(self.n_agents)]

    def get_attr(self, attr_name: str, indices: _Indices = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices: _Indices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: _Indices = None, **kwargs: Any) -> list[Any]:
        raise NotImplementedError("SB3VecEnv has no per-env Python objects; use .venv")

    def env_is_wrapped(self, wrapper_class: type[Wrapper], indices: _Indices = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))
