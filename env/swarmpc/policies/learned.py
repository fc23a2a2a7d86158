"""A trained Stable-Baselines3 checkpoint (PPO or SAC) as a swarmpc policy.

A checkpoint is a folder holding ``model.zip`` (SB3), ``normalization.json`` (the frozen
observation statistics of training's VecNormalize) and ``card.json`` (how it was trained,
the task settings its observations were built with, its evaluation numbers).
`load_policy(path)` returns an `SB3Policy`; it implements the policy protocol of
`swarmpc.policies`: ``reset(env_or_world, seed)``, ``act(observations)`` returning
(n_agents, n_input) float64, ``diagnostics()``.

``act`` takes the observation each agent gets in the training env: the task's
observation array (n_agents, obs_dim), or the parallel env's dict of agent name to
observation. Given anything else (``world.states``, what `swarmpc.runs.run_policy` and the
reference laws use) it builds that observation itself from the world passed to ``reset``
(`WorldObserver`), so the same policy runs in every step loop. One parameter set acts for
every agent (parameter sharing).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import _core

EXTRA_HINT = "the learned baselines need the `rl` extra: pip install 'swarmpc[rl]' (stable-baselines3, tensorboard)"


def require_sb3() -> Any:
    """The stable_baselines3 module, or an ImportError naming the extra to install."""
    try:
        import stable_baselines3
    except ImportError as e:
        raise ImportError(f"{EXTRA_HINT}; importing stable_baselines3 failed: {e}") from e
    return stable_baselines3


def map_actions(a: np.ndarray, action_map: str, action_scale: Sequence[float] | None = None) -> np.ndarray:
    """Policy outputs (clipped to [-1, 1]) as fractions of ū: "linear" or "signed_square",
    then times `action_scale` per input component (last axis) when given."""
    a = np.clip(a, -1.0, 1.0)
    if action_map == "linear":
        out = a
    elif action_map == "signed_square":
        out = a * np.abs(a)
    else:
        raise ValueError(f"unknown action_map {action_map!r}; expected linear or signed_square")
    if action_scale is None:
        return out
    scale = np.asarray(action_scale, dtype=np.float64)
    if scale.ndim != 1 or scale.shape[0] != out.shape[-1]:
        raise ValueError(f"action_scale has {scale.size} entries, the actions have {out.shape[-1]} components")
    return out * scale


def world_behind(env_or_world: Any) -> Any:
    """The `swarmpc.World` of a World, a PettingZoo env (possibly wrapped) or a Gymnasium env."""
    obj = env_or_world
    for _ in range(8):
        if isinstance(obj, _core.World):
            return obj
        inner = getattr(obj, "world", None)
        if inner is None:
            inner = getattr(obj, "unwrapped", None)
            if inner is obj:
                inner = None
        if inner is None:
            break
        obj = inner
    raise TypeError(f"expected a swarmpc.World or an env exposing .world, got {type(env_or_world).__name__}")


class WorldObserver:
    """The training env's observations, rebuilt from a world stepped by someone else.

    `_core.Task.observe` gives every block from the world's local views; what it cannot
    know without stepping the world itself are the inputs applied in the previous step
    (`last_input`) and, for kinematic unicycles, the finite-difference velocities in the
    neighbour and agent slots. This class keeps both from the actions it is told about
    and the positions it sees, with the core's arithmetic (src/task/observation.rs).
    """

    def __init__(self, world: Any, settings_json: str):
        self.world = world
        self.task = _core.Task(world, settings_json)
        cfg = world.config
        self.layout = {name: (off, length, size) for name, off, length, size in self.task.layout(world)}
        self.n, self.m = world.n_agents, world.n_input
        self.bounds = np.asarray(cfg.input_bounds, dtype=np.float64)
        self.kinematic = cfg.model == "unicycle"
        self.d = 2 if cfg.planar else 3
        self.h = float(cfg.control_period)
        self.neighbours = cfg.neighbours
        self.reset()

    def reset(self) -> None:
        self.last_applied = np.zeros((self.n, self.m))
        self.velocities = np.zeros((self.n, 3))
        self._positions = np.asarray(self.world.positions, dtype=np.float64).copy()
        self._steps = self.world.step_count

    def applied(self, actions: np.ndarray) -> np.ndarray:
        """The world's projection of `actions` onto ‖u_i‖ ≤ ū_i (same operations)."""
        out = np.array(actions, dtype=np.float64)
        for i in range(self.n):
            norm = math.sqrt(sum(x * x for x in out[i].tolist()))
            if norm > self.bounds[i]:
                s = self.bounds[i] / norm
                out[i] = [x * s for x in out[i].tolist()]
        return out

    def observe(self) -> np.ndarray:
        """(n_agents, obs_dim) float32, as the training env would return now."""
        world = self.world
        if world.step_count != self._steps:
            p = np.asarray(world.positions, dtype=np.float64)
            if world.step_count == self._steps + 1:
                self.velocities = (p - self._positions) / self.h
            else:  # the world was reset or stepped more than once between two calls
                self.velocities = np.zeros((self.n, 3))
                self.last_applied = np.zeros((self.n, self.m))
            self._positions, self._steps = p.copy(), world.step_count
        obs = np.array(self.task.observe(world), dtype=np.float32)
        off, length, _ = self.layout["last_input"]
        obs[:, off : off + length] = (self.last_applied / self.bounds[:, None]).astype(np.float32)
        if self.kinematic:
            self._patch_velocities(obs)
        return obs

    def _patch_velocities(self, obs: np.ndarray) -> None:
        d, v, p = self.d, self.velocities, self._positions
        off, length, size = self.layout["neighbours"]
        for i in range(self.n):
            for slot, j in enumerate(self.neighbours[i][: length // size]):
                o = obs[i, off + slot * size : off + (slot + 1) * size]
                if o[0] == 1.0:
                    o[1 + d : 1 + 2 * d] = (v[j] - v[i])[:d].astype(np.float32)
        off, length, size = self.layout["agents"]
        for i in range(self.n):
            for slot in range(length // size):
                o = obs[i, off + slot * size : off + (slot + 1) * size]
                if o[0] != 1.0:
                    continue
                rel = p[:, :d] - p[i, :d]
                j = int(np.argmin(np.sum((rel - o[1 : 1 + d]) ** 2, axis=1) + np.where(np.arange(self.n) == i, 1e9, 0)))
                o[1 + d : 1 + 2 * d] = (v[j] - v[i])[:d].astype(np.float32)

    def record(self, actions: np.ndarray) -> None:
        """The actions about to be applied (their projection becomes next `last_input`)."""
        self.last_applied = self.applied(actions)


class SB3Policy:
    """A trained SB3 model acting for every agent of a world (deterministic actions).

    ``observation_settings`` are the task settings (JSON object) training built its
    observations with; the policy's observation size must match the world's under them.
    """

    def __init__(self, model: Any, normalization: Mapping[str, Any], card: Mapping[str, Any], path: str = ""):
        self.model = model
        self.card = dict(card)
        self.path = path
        self.algo = str(card.get("algo", "sb3"))
        self.action_map = str(card.get("action_map", "linear"))
        scale = card.get("action_scale")
        self.action_scale = None if scale is None else [float(x) for x in scale]
        self.settings_json = json.dumps(card["observation_settings"])
        self.obs_mean = np.asarray(normalization["mean"], dtype=np.float64)
        self.obs_var = np.asarray(normalization["var"], dtype=np.float64)
        self.clip_obs = float(normalization["clip_obs"])
        self.epsilon = float(normalization["epsilon"])
        self.obs_dim = int(self.obs_mean.shape[0])
        self._observer: WorldObserver | None = None
        self._bounds: np.ndarray | None = None
        self._agents: list[str] = []
        self._calls = 0

    def reset(self, env_or_world: Any, seed: int | None = None) -> None:
        world = world_behind(env_or_world)
        self._observer = WorldObserver(world, self.settings_json)
        dim = self._observer.task.obs_dim(world)
        if dim != self.obs_dim:
            raise ValueError(
                f"{self.algo} checkpoint {self.path!r} was trained on observations of size {self.obs_dim}, "
                f"this world gives {dim} under its observation settings {self.settings_json}"
            )
        cfg = world.config
        if cfg.model != self.card.get("model", cfg.model):
            raise ValueError(
                f"checkpoint {self.path!r} is for the {self.card['model']} model, the world is {cfg.model}"
            )
        self._bounds = np.asarray(cfg.input_bounds, dtype=np.float64)
        self._agents = list(getattr(env_or_world, "possible_agents", None) or cfg.agent_names)
        self._calls = 0

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """VecNormalize's observation transform with the frozen training statistics."""
        z = (np.asarray(obs, dtype=np.float64) - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def _observations(self, observations: Any) -> np.ndarray:
        assert self._observer is not None
        if isinstance(observations, Mapping) and observations:
            first = next(iter(observations.values()))
            if not isinstance(first, Mapping):
                return np.stack([np.asarray(observations[a], dtype=np.float32) for a in self._agents])
        arr = None
        if isinstance(observations, np.ndarray) and observations.dtype != object:
            arr = observations
        if arr is not None and arr.ndim == 2 and arr.shape == (self._observer.n, self.obs_dim):
            return arr.astype(np.float32, copy=False)
        return self._observer.observe()

    def act(self, observations: Any) -> np.ndarray:
        if self._observer is None or self._bounds is None:
            raise RuntimeError(f"{type(self).__name__}.act called before reset")
        obs = self._observations(observations)
        a, _ = self.model.predict(self.normalize(obs), deterministic=True)
        actions = (
            map_actions(np.asarray(a, dtype=np.float64), self.action_map, self.action_scale) * self._bounds[:, None]
        )
        self._observer.record(actions)
        self._calls += 1
        return actions

    def diagnostics(self) -> dict[str, Any]:
        return {"algo": self.algo, "checkpoint": self.path, "steps_acted": self._calls}


def checkpoint_dir(path: str | Path) -> Path:
    """The checkpoint folder of a folder, its model.zip or its card.json."""
    p = Path(path)
    if p.is_file():
        p = p.parent
    if not (p / "model.zip").is_file():
        raise FileNotFoundError(
            f"no checkpoint at {path!s}: expected a folder with model.zip, normalization.json, card.json"
        )
    return p


def load_policy(path: str | Path, algo: str | None = None) -> SB3Policy:
    """An `SB3Policy` from a checkpoint folder (or its model.zip / card.json)."""
    sb3 = require_sb3()
    folder = checkpoint_dir(path)
    card = json.loads((folder / "card.json").read_text())
    algo = algo or card["algo"]
    if algo != card["algo"]:
        raise ValueError(f"checkpoint {folder} holds a {card['algo']} model, not {algo}")
    cls = {"ppo": sb3.PPO, "sac": sb3.SAC}[algo]
    model = cls.load(folder / "model.zip", device="cpu")
    normalization = json.loads((folder / "normalization.json").read_text())
    return SB3Policy(model, normalization, card, str(folder))


class CheckpointSet:
    """A folder of checkpoint folders (one per scenario or model) acting as one policy: at
    each ``reset`` it picks the checkpoint trained on the world's scenario (the card's
    ``scenario`` equals the config's name), else the first, in name order, trained on the
    world's model whose observation size fits, so one spec (``ppo:DIR``) covers a suite
    of mixed models. Checkpoints load on first use."""

    def __init__(self, folder: str | Path, algo: str):
        self.folder = Path(folder)
        self.algo = algo
        self.cards: dict[Path, dict[str, Any]] = {}
        for child in sorted(p for p in self.folder.iterdir() if (p / "model.zip").is_file()):
            card = json.loads((child / "card.json").read_text())
            if card.get("algo") == algo:
                self.cards[child] = card
        if not self.cards:
            raise FileNotFoundError(f"no {algo} checkpoint in {self.folder} or its subfolders")
        self._loaded: dict[Path, SB3Policy] = {}
        self.current: SB3Policy | None = None

    def _candidates(self, cfg: Any) -> list[Path]:
        same = [p for p, c in self.cards.items() if c.get("scenario") == cfg.name]
        return same + [p for p, c in self.cards.items() if c.get("model") == cfg.model and p not in same]

    def reset(self, env_or_world: Any, seed: int | None = None) -> None:
        cfg = world_behind(env_or_world).config
        problems = []
        for folder in self._candidates(cfg):
            if folder not in self._loaded:
                self._loaded[folder] = load_policy(folder, algo=self.algo)
            policy = self._loaded[folder]
            try:
                policy.reset(env_or_world, seed)
            except ValueError as e:
                problems.append(str(e))
                continue
            self.current = policy
            return
        known = ", ".join(f"{p.name} ({c.get('model')}, {c.get('scenario')})" for p, c in self.cards.items())
        raise ValueError(
            f"no {self.algo} checkpoint in {self.folder} fits {cfg.name} ({cfg.model}); it holds {known}"
            + (f"; {'; '.join(problems)}" if problems else "")
        )

    def act(self, observations: Any) -> np.ndarray:
        if self.current is None:
            raise RuntimeError(f"{type(self).__name__}.act called before reset")
        return self.current.act(observations)

    def diagnostics(self) -> dict[str, Any]:
        return {} if self.current is None else self.current.diagnostics()


def load_learned(path: str | Path, algo: str) -> SB3Policy | CheckpointSet:
    """A checkpoint folder (or its model.zip) as an `SB3Policy`, or a folder of checkpoint
    folders as a `CheckpointSet`."""
    p = Path(path)
    if p.is_dir() and not (p / "model.zip").is_file() and any((c / "model.zip").is_file() for c in p.iterdir()):
        return CheckpointSet(p, algo)
    return load_policy(path, algo=algo)


def load_ppo(path: str | Path, **kwargs: Any) -> SB3Policy | CheckpointSet:
    """The PPO checkpoint folder `path` (or its model.zip, or a folder of checkpoint
    folders) as a policy (spec ``ppo:PATH``)."""
    if kwargs:
        raise TypeError(f"ppo:PATH takes no options, got {sorted(kwargs)}")
    return load_learned(path, "ppo")


def load_sac(path: str | Path, **kwargs: Any) -> SB3Policy | CheckpointSet:
    """The SAC checkpoint folder `path` (or its model.zip, or a folder of checkpoint
    folders) as a policy (spec ``sac:PATH``)."""
    if kwargs:
        raise TypeError(f"sac:PATH takes no options, got {sorted(kwargs)}")
    return load_learned(path, "sac")
