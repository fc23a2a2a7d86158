"""A centralised single-agent view of the navigation task for Gymnasium
(``gymnasium.make("swarmpc/Navigation-v0", **navigation_options)``).

Observation: every agent's observation concatenated (n_agents * obs_dim, float32);
action: every agent's input concatenated (n_agents * n_input); reward: the sum of the
agents' rewards; ``info["cost"]`` the sum of their costs (``info["costs"]`` per agent and
kind, (n_agents, 5)). The episode terminates when every agent has terminated and is
truncated when the rest were truncated. Infos have the same keys and shapes from reset on
(``cost``, ``costs``, ``margins`` (+inf at reset), ``goal_reached``); final infos add
``"episode_metrics"`` (the world's episode metrics). `reward_scale` scales the summed
reward as it scales each agent's.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from ._core import World
from ._inputs import check_seed
from .navigation import METADATA, NavigationParallelEnv
from .rewards import KINDS


class NavigationGymEnv(gym.Env):
    # A class attribute, as Gymnasium's wrappers and registry read it from the class.
    metadata = {  # noqa: RUF012
        "name": METADATA["name"],
        "render_modes": METADATA["render_modes"],
        "render_fps": METADATA["render_fps"],
    }

    def __init__(self, **kwargs: Any):
        self.par = NavigationParallelEnv(**kwargs)
        self.render_mode = self.par.render_mode
        agents = self.par.possible_agents
        self.n = len(agents)
        obs_space = self.par.observation_space(agents[0])
        self.obs_dim = obs_space.shape[0]
        self.observation_space = gym.spaces.Box(
            np.tile(obs_space.low, self.n), np.tile(obs_space.high, self.n), dtype=np.float32
        )
        lows = np.concatenate([self.par.action_space(a).low for a in agents])
        highs = np.concatenate([self.par.action_space(a).high for a in agents])
        self.action_space = gym.spaces.Box(lows, highs, dtype=np.float32)
        self.m = self.par.action_space(agents[0]).shape[0]

    @property
    def world(self) -> World:
        return self.par.world

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        seed = check_seed(seed)  # None or 0 .. 2**64 - 1, else ValueError / TypeError
        super().reset(seed=seed)
        self.par.reset(seed=seed, options=options)
        info: dict[str, Any] = {
            "cost": 0.0,
            "costs": np.zeros((self.n, len(KINDS))),
            "margins": np.full((self.n, len(KINDS)), np.inf),
            "goal_reached": np.zeros(self.n, dtype=bool),
        }
        return self.par._obs.reshape(-1).copy(), info

    def step(self, action: npt.ArrayLike) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64).reshape(self.n, self.m)
        actions = {ag: a[self.par._index[ag]] for ag in self.par.agents}
        _, rew, term, _trunc, _infos = self.par.step(actions)
        out = self.par.last_step
        assert out is not None, "the parallel env has stepped, so its last step is recorded"
        done = not self.par.agents
        terminated = done and all(term.values())
        truncated = done and not terminated
        info: dict[str, Any] = {
            "cost": float(np.sum(out["cost"])),
            "costs": out["costs"],
            "margins": out["margins"],
            "goal_reached": out["goal_reached"],
        }
        if done:
            info["episode_metrics"] = self.par.episode_metrics()
        return out["obs"].reshape(-1).copy(), float(sum(rew.values())), terminated, truncated, info

    def render(self) -> npt.NDArray[np.uint8] | None:
        return self.par.render()

    def close(self) -> None:
        self.par.close()
