"""Scenario instances: the concrete, validated scenario of one (suite scenario, seed).

Everything an episode starts from (the scenario, its perturbation draws, the world's
reset seed) is derived from the scenario's id and the seed only, never from the policy,
so every policy of a sweep starts from the identical initial state. Seeds are derived
with SHA-256 (:func:`derive_seed`), which is stable across processes, machines and
Python versions (Python's own ``hash`` is salted per process).

Perturbations edit the scenario's JSON and hand it to the core's validation
(`swarmpc.load_config`); a draw that fails validation (a shifted start inside an
obstacle, a goal out of a neighbour's range) is redrawn, up to ``max_tries`` times.
Obstacles on the straight lines to the goals are placed here, on the generated
scenario's start→goal segments, and validated the same way.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core import Config, ConfigError
from ..config import _config_error, load_config
from ..scenarios import random_scenario
from .suite import ScenarioEntry

#: How far along its start→goal segment an obstacle on an agent's path is centred.
PATH_FRACTION = (0.3, 0.7)
#: Draws of one obstacle on a path before the instance is redrawn.
PATH_TRIES = 50
DEFAULT_MAX_TRIES = 100


def derive_seed(*parts: Any) -> int:
    """A 63-bit seed from any printable parts (stable everywhere)."""
    text = "\x1f".join(str(p) for p in parts)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little") >> 1


@dataclass(frozen=True)
class Instance:
    """One (scenario, seed): the validated scenario as JSON, the world's reset seed, the
    episode length, and content hashes (for the records and the identical-start check)."""

    scenario: str
    seed: int
    config_json: str
    world_seed: int
    steps: int
    controller: Any
    controller_label: str
    attempts: int

    @property
    def config(self) -> Config:
        return Config.from_json(self.config_json)

    @property
    def config_sha256(self) -> str:
        return hashlib.sha256(self.config_json.encode()).hexdigest()[:16]


def build_instance(entry: ScenarioEntry, seed: int) -> Instance:
    """The instance of suite scenario ``entry`` for ``seed`` (see the module doc).

    Raises `ConfigError` (field ``scenarios[i]``) when no draw passes validation within
    ``perturb.max_tries`` attempts, with the last draw's problems."""
    tries = int(entry.perturb.get("max_tries", DEFAULT_MAX_TRIES))
    last: ConfigError | None = None
    for attempt in range(tries):
        rng = np.random.default_rng(derive_seed(entry.id, seed, "instance", attempt))
        try:
            doc = _draw(entry, seed, attempt, rng)
            cfg = load_config(doc)
        except ConfigError as e:
            last = e
            continue
        steps = _steps(entry, cfg)
        return Instance(
            scenario=entry.id,
            seed=int(seed),
            config_json=cfg.to_json(),
            world_seed=derive_seed(entry.id, seed, "world"),
            steps=steps,
            controller=entry.controller,
            controller_label=entry.controller_label,
            attempts=attempt + 1,
        )
    why = "; ".join(f"{p}: {m}" if p else m for p, m in (getattr(last, "issues", None) or [("", str(last))]))
    path = f"scenarios[{entry.index}]"
    msg = f"{path} ({entry.id}): no valid instance for seed {seed} in {tries} draws; the last one: {why}"
    raise _config_error(msg, [(path, msg)])


def _steps(entry: ScenarioEntry, cfg: Config) -> int:
    if "steps" in entry.episode:
        return int(entry.episode["steps"])
    if "duration" in entry.episode:
        return max(1, round(entry.episode["duration"] / cfg.control_period))
    return int(cfg.steps)


def _draw(entry: ScenarioEntry, seed: int, attempt: int, rng: np.random.Generator) -> dict[str, Any]:
    if entry.generate is not None:
        g = entry.generate
        cfg = random_scenario(
            int(g["agents"]),
            int(g["obstacles"]),
            seed=derive_seed(entry.id, seed, "generate", attempt),
            model=g["model"],
            **g["ranges"],
        )
        doc = json.loads(cfg.to_json())
        doc["name"] = entry.id
        if g["obstacles_on_paths"]:
            _obstacles_on_paths(doc, cfg, int(g["obstacles_on_paths"]), g["path_obstacle_radius"], rng)
    else:
        assert entry.base is not None
        doc = copy.deepcopy(entry.base)
    base_cfg = load_config(doc)
    _perturb(doc, base_cfg, entry, rng)
    h = base_cfg.control_period
    steps = entry.episode.get("steps")
    duration = steps * h if steps is not None else entry.episode.get("duration")
    if duration is not None:
        doc.setdefault("episode", {})["duration"] = float(duration)
    return doc


def _obstacles_on_paths(
    doc: dict[str, Any], cfg: Config, count: int, radius: list[float], rng: np.random.Generator
) -> None:
    """``count`` obstacles, each centred on an agent's start→goal segment (agents taken
    in a random order, round robin) at a random fraction of it. An obstacle is redrawn
    (at most ``PATH_TRIES`` times, then the whole instance is) until it keeps the
    clearance of Definitions 1–2 from every start and goal, r_i + r_O + ε; the
    instance is then validated by the core as a whole."""
    starts = _positions(cfg, np.asarray(cfg.initial_states))
    goals = _positions(cfg, np.asarray(cfg.goals))
    points = np.concatenate([starts, goals])
    need = np.concatenate([cfg.radii, cfg.radii]) + cfg.epsilon
    order = rng.permutation(cfg.n_agents)
    obstacles = doc.setdefault("obstacles", [])
    for k in range(count):
        for _ in range(PATH_TRIES):
            i = int(order[k % len(order)])
            t = rng.uniform(*PATH_FRACTION)
            centre = starts[i] + t * (goals[i] - starts[i])
            r = float(rng.uniform(radius[0], radius[1]))
            if np.all(np.linalg.norm(points - centre, axis=1) >= need + r):
                obstacles.append({"center": [float(x) for x in centre], "radius": r})
                break
        else:
            msg = f"no obstacle of radius {radius} fits on the agents' paths in {PATH_TRIES} draws"
            raise _config_error(msg, [("generate.obstacles_on_paths", msg)])


def _positions(cfg: Config, states: np.ndarray) -> np.ndarray:
    """(n, 3) positions of (n, n_state) states (z = 0 for planar models)."""
    idx = list(cfg.position_indices)
    out = np.zeros((states.shape[0], 3))
    out[:, : len(idx)] = states[:, idx]
    return out


def _ball(rng: np.random.Generator, radius: float, dim: int) -> np.ndarray:
    """A point uniform in the ball (disc for dim 2) of ``radius``."""
    v = rng.normal(size=dim)
    n = float(np.linalg.norm(v))
    v = v / n if n > 0 else np.zeros(dim)
    return v * radius * rng.uniform() ** (1.0 / dim)


def _perturb(doc: dict[str, Any], cfg: Config, entry: ScenarioEntry, rng: np.random.Generator) -> None:
    p = entry.perturb
    if "disturbance_bound" in p:
        v = p["disturbance_bound"]
        target = float(v) if not isinstance(v, dict) else float(v["certified"]) * float(entry.certified_bound or 0.0)
        _set_disturbance_bound(doc, cfg.disturbance_bound, target)
    if "disturbance_phase" in p:
        d = doc.get("disturbance")
        if not isinstance(d, dict) or d.get("model") != "sinusoidal":
            raise _config_error(
                "disturbance_phase needs a sinusoidal disturbance",
                [
                    (
                        f"scenarios[{entry.index}].perturb.disturbance_phase",
                        "the scenario's disturbance is not sinusoidal",
                    )
                ],
            )
        ph = p["disturbance_phase"]
        d["phase"] = float(rng.uniform(0.0, 2.0 * math.pi)) if ph == "random" else float(ph)
    idx = list(cfg.position_indices)
    names = list(cfg.state_names)
    heading = names.index("psi") if "psi" in names else names.index("theta") if "theta" in names else None
    for key, field in (("start_shift", "initial"), ("goal_shift", "goal")):
        r = float(p.get(key, 0.0))
        if r > 0:
            for a in doc["agents"]:
                shift = _ball(rng, r, len(idx))
                for j, k in enumerate(idx):
                    a[field][k] = float(a[field][k] + shift[j])
    a_max = float(p.get("initial_heading", 0.0))
    if a_max > 0 and heading is not None:
        for a in doc["agents"]:
            a["initial"][heading] = float(a["initial"][heading] + rng.uniform(-a_max, a_max))
    if "obstacle_radius_scale" in p:
        s = p["obstacle_radius_scale"]
        for o in doc.get("obstacles", []):
            factor = float(rng.uniform(s[0], s[1])) if isinstance(s, list) else float(s)
            o["radius"] = float(o["radius"] * factor)


def _set_disturbance_bound(doc: dict[str, Any], current: float, target: float) -> None:
    """Scale the scenario's disturbance so that its w̄ is ``target`` (a scenario without
    one gets a bounded uniform disturbance of that bound)."""
    d = doc.get("disturbance")
    if not isinstance(d, dict) or d.get("model", "none") == "none" or current <= 0:
        doc["disturbance"] = {"model": "uniform", "bound": target}
        return
    f = target / current
    if d["model"] == "sinusoidal":
        d["amplitude"] = float(d["amplitude"] * f)
    elif d["model"] == "uniform":
        d["bound"] = float(d["bound"] * f)
    elif d["model"] == "constant":
        d["value"] = [float(x * f) for x in d["value"]]


__all__ = ["Instance", "build_instance", "derive_seed"]
