"""`VectorEnv`: many navigation worlds stepped in Rust in parallel (rayon), one call per step.

Arrays in and out have shape (num_envs, n_agents, ...). An env whose agents are all done
(terminated or truncated) is reset inside the same step: the returned observation is
then the first of its next episode, and ``infos["final_observation"]`` /
``infos["final_metrics"]`` keep the last observation and the episode metrics. Env b's
seed sequence starts at ``seed + b``, exactly as a single ``navigation_v0.parallel_env``
reset with ``seed + b`` and then reset without a seed at each episode end: the two are
equal bit for bit (tests/python/test_vector.py).

>>> venv = VectorEnv(num_envs=64, seed=0, max_cycles=100)        # doctest: +SKIP
>>> obs, infos = venv.reset()                                    # (64, 3, obs_dim) float32
>>> obs, rew, term, trunc, infos = venv.step(actions)            # actions (64, 3, n_input)
"""

from __future__ import annotations

import operator
from collections.abc import Sequence
from typing import Any, ClassVar, SupportsIndex, overload

import numpy as np
import numpy.typing as npt
from gymnasium import spaces as gym_spaces

from . import _core, spaces
from ._inputs import check_seed, numeric_array
from .config import _config_error
from .navigation import METADATA, NavigationConfig, agent_names
from .observations import ObservationLayout
from .rewards import KINDS


class FinalMetrics(Sequence[dict[str, Any] | None]):
    """``infos["final_metrics"]``: per env, the metrics dict of the episode that ended in
    this step, or None. A read-only sequence (index, iterate, compare with a list) whose
    dicts are built on first access: most steps' consumers read few or none of them, and
    building all of a large batch's dicts cost more than the step itself."""

    def __init__(self, records: list[_core.EpisodeRecord | None]):
        self._records = records
        self._built: dict[int, dict[str, Any]] = {}

    def __len__(self) -> int:
        return len(self._records)

    @overload
    def __getitem__(self, b: SupportsIndex) -> dict[str, Any] | None: ...
    @overload
    def __getitem__(self, b: slice) -> list[dict[str, Any] | None]: ...
    def __getitem__(self, b: SupportsIndex | slice) -> dict[str, Any] | list[dict[str, Any] | None] | None:
        if isinstance(b, slice):
            return [self[i] for i in range(*b.indices(len(self)))]
        b = operator.index(b)
        if b < 0:
            b += len(self)
        record = self._records[b]
        if record is None:
            return None
        if b not in self._built:
            self._built[b] = record.metrics()
        return self._built[b]

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Sequence) and not isinstance(other, (str, bytes)):
            return list(self) == list(other)
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"FinalMetrics({len(self)} envs, {sum(r is not None for r in self._records)} finished)"


class VectorEnv:
    """`num_envs` copies of one scenario (or randomised ones) stepped together.

    Keyword arguments are NavigationConfig's fields. A batch does not render:
    `render_mode` must be None (the attribute is None; render one world with
    `navigation_v0.parallel_env(render_mode=...)`), the other render options are ignored.
    `reward_scale` multiplies the rewards as in the parallel env. Seeds (here and in
    `reset`) are non-negative integers below 2**64 (env b uses seed + b, modulo 2**64); a
    negative or too large one raises `ValueError`, a non-integer `TypeError`.
    """

    #: Rendering: none. Episodes reset inside the step that ends them (Gymnasium's
    #: same-step autoreset).
    metadata: ClassVar[dict[str, Any]] = {"name": METADATA["name"], "render_modes": [], "autoreset_mode": "SameStep"}
    render_mode = None

    def __init__(self, config: Any = None, num_envs: int = 1, seed: int = 0, **kwargs: Any):
        seed = self._check_seed(int(seed))
        if kwargs.get("render_mode") is not None:
            raise ValueError(
                f"VectorEnv does not render (render_mode must be None, got {kwargs['render_mode']!r}); "
                "render one world with navigation_v0.parallel_env(render_mode=...)"
            )
        self.options = NavigationConfig.from_kwargs(config=config, **kwargs)
        cfg = self.options.load()
        self._batch = _core.Batch(cfg, int(num_envs), int(seed), self.options.settings_json())
        self._reward_scale = self.options.reward_scale
        self.config = cfg
        self.num_envs = self._batch.num_envs
        self.n_agents = self._batch.n_agents
        self.n_input = self._batch.n_input
        self.possible_agents = agent_names(self.n_agents)
        self.layout = ObservationLayout(
            _core.observation_layout(cfg, self.options.settings_json()), 2 if cfg.planar else 3
        )
        #: Per-agent spaces (identical across envs; under randomisation the generator's bounds).
        self.single_observation_space = spaces.observation_space(self.layout)
        bounds = np.asarray(self.options.episode_template(cfg).input_bounds, dtype=np.float32)
        self.single_action_spaces = [spaces.action_space(float(b), self.n_input) for b in bounds]
        high = np.broadcast_to(bounds[None, :, None], (self.num_envs, self.n_agents, self.n_input)).copy()
        self.action_space = gym_spaces.Box(-high, high, dtype=np.float32)
        obs_low = np.broadcast_to(self.single_observation_space.low, (self.num_envs, self.n_agents, self.layout.dim))
        obs_high = np.broadcast_to(self.single_observation_space.high, obs_low.shape)
        self.observation_space = gym_spaces.Box(obs_low.copy(), obs_high.copy(), dtype=np.float32)
        self._fresh = True
        self._obs = self._batch.reset(None, list(range(0)))  # current observations, no reset

    @staticmethod
    def _check_seed(seed: Any) -> int:
        s = check_seed(seed)
        if s is None:
            raise TypeError("seed must be a non-negative integer, got None")
        return s

    @property
    def max_cycles(self) -> int:
        return self._batch.max_cycles

    @property
    def batch(self) -> _core.Batch:
        """The core batch (positions(b), states(b), config(b), episode_metrics(b), ...)."""
        return self._batch

    def reset(
        self, seed: int | None = None, indices: list[int] | np.ndarray | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        """Reset all envs or those in `indices`. With a seed, env b restarts its sequence at
        seed + b; without, each takes its next seed. The first call without a seed returns
        the observations of the reset done at construction (no episode is skipped).

        `seed` is None or as in the constructor; `indices` are integers in 0 .. num_envs - 1
        (a negative or too large one is a `ConfigError`, field "indices")."""
        if seed is not None:
            seed = self._check_seed(seed)
        if seed is None and indices is None and self._fresh:
            obs = self._obs
        else:
            ix = None if indices is None else [int(i) for i in np.asarray(indices).ravel()]
            bad = [i for i in ix or [] if i < 0]
            if bad:
                message = f"env index {bad[0]} out of range 0..{self.num_envs}: indices must be non-negative integers"
                raise _config_error(message, [("indices", message)])
            obs = self._batch.reset(seed, ix)
        self._fresh = False
        self._obs = obs
        return obs, {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[
        npt.NDArray[np.float32], npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.bool_], dict[str, Any]
    ]:
        """Returns obs (B, N, d) float32, rewards (B, N), terminated (B, N), truncated (B, N),
        infos {"cost" (B, N), "costs" (B, N, 5), "margins" (B, N, 5), "goal_reached" (B, N),
        "done" (B,), "final_observation" (B, N, d), "final_metrics" (a sequence of B
        dict | None, see `FinalMetrics`)}, where the final entries are meaningful for
        envs with done[b].

        `actions`: real numbers of shape (num_envs, n_agents, n_input), finite: a numpy
        float or integer array or nested lists of floats and ints. Bool, complex, string,
        bytes, object and datetime64 arrays, anything else that is not such an array
        (e.g. "abc"), NaN or inf, or a wrong shape raise `swarmpc.ActionError`, and no env
        is stepped."""
        if not (isinstance(actions, np.ndarray) and actions.dtype.kind == "f"):
            actions = numeric_array(actions, "actions")
        self._fresh = False
        out = self._batch.step(np.asarray(actions, dtype=np.float64))
        done = out["done"]
        infos: dict[str, Any] = {
            "cost": out["cost"],
            "costs": out["costs"],
            "margins": out["margins"],
            "goal_reached": out["goal_reached"],
            "done": done,
            "kinds": KINDS,
        }
        if done.any():
            infos["final_observation"] = self._batch.final_observation
            infos["final_metrics"] = FinalMetrics(
                [self._batch.final_record(b) if d else None for b, d in enumerate(done)]
            )
        self._obs = out["obs"]
        reward = out["reward"] if self._reward_scale == 1.0 else out["reward"] * self._reward_scale
        return out["obs"], reward, out["terminated"], out["truncated"], infos

    def sample_actions(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """Uniform random actions in the box, (B, N, n_input) float64."""
        rng = rng or np.random.default_rng()
        high = self.action_space.high.astype(np.float64)
        return rng.uniform(-high, high)

    def close(self) -> None:
        pass
