"""Random scenarios that pass validation, and the shipped scenarios by name.

The sampler runs in the core (rejection sampling: draw, validate, retry), so a returned
config satisfies exactly the checks `load_config` applies.

Shipped scenarios and controllers live in the package (``swarmpc/data/``, byte-identical
copies of the repository's ``configs/``, checked by tests/python/test_package_data.py), so
names resolve from a wheel install as from a checkout: :func:`find_scenario` searches
``$SWARMPC_SCENARIOS``, the package data, ``<repo>/configs/scenarios`` next to an editable
install and ``./configs/scenarios``, in that order.
"""

from __future__ import annotations

import difflib
import json
import os
from pathlib import Path
from typing import Any

from . import _core
from ._core import Config

#: The package's data folder: ``scenarios/`` and ``controllers/`` as shipped in configs/.
DATA_DIR = Path(__file__).resolve().parent / "data"
#: Environment variable naming an extra folder of scenario files (searched first).
SCENARIOS_ENV = "SWARMPC_SCENARIOS"


def search_dirs(env_var: str, sub: str) -> list[Path]:
    """Existing folders that hold shipped configs of kind `sub` ("scenarios" or
    "controllers"), in search order: ``$env_var``, the package data, the repository's
    ``configs/<sub>`` next to an editable install (``<repo>/env/swarmpc``), then
    ``./configs/<sub>``; duplicates removed."""
    candidates = []
    if os.environ.get(env_var):
        candidates.append(Path(os.environ[env_var]))
    candidates.append(DATA_DIR / sub)
    candidates.append(DATA_DIR.parents[2] / "configs" / sub)
    candidates.append(Path.cwd() / "configs" / sub)
    seen: list[Path] = []
    for c in candidates:
        if c.is_dir() and c.resolve() not in seen:
            seen.append(c.resolve())
    return seen


def scenario_dirs() -> list[Path]:
    """Folders searched for scenarios by name, in order (existing ones only)."""
    return search_dirs(SCENARIOS_ENV, "scenarios")


def available_scenarios() -> list[str]:
    """Names accepted by :func:`find_scenario` (file stems)."""
    return sorted({p.stem for d in scenario_dirs() for p in d.glob("*.json")})


def find_scenario(name: str) -> Path:
    """The file of a shipped scenario given by name, with or without ``.json``
    (``"paper_unicycle"``, ``"rigid3d_swap4.json"``); FileNotFoundError listing the known
    names when no folder of :func:`scenario_dirs` has it."""
    file = name if name.endswith(".json") else f"{name}.json"
    dirs = scenario_dirs()
    for d in dirs:
        p = d / file
        if p.is_file():
            return p
    where = ", ".join(str(d) for d in dirs) or "no folder found"
    raise FileNotFoundError(
        f"no shipped scenario {name!r} in {where}; known names: {', '.join(available_scenarios()) or 'none'} "
        f"(set ${SCENARIOS_ENV} to a folder of scenario files, or pass a path)"
    )


#: Accepted keyword ranges of :func:`random_scenario`, with what each means.
RANGE_KEYS: dict[str, str] = {
    "model": '"unicycle" (planar, kinematic) or "rigid_body" (3D, 6-DOF)',
    "workspace_radius": "r_W [m], a float",
    "agent_radius": "[lo, hi]: r_i drawn uniformly [m]",
    "obstacle_radius": "[lo, hi]: r_O drawn uniformly [m]",
    "sensing_factor": "[lo, hi]: d_i = factor * 2 * max_j r_j (Assumption 2 needs factor > 1)",
    "input_bound": "u_bar_i, a float",
    "max_tries": "rejection-sampling attempts before ConfigError, an int in 1..=100000",
    "obstacles_on_paths": "obstacles centred on the agents' straight start-goal segments, besides n_obstacles",
    "path_obstacle_radius": "[lo, hi]: radius of an obstacle on a path [m] (default [0.4, 0.8])",
}


def random_scenario(n_agents: int, n_obstacles: int, seed: int, **ranges: Any) -> Config:
    """A random scenario with ``n_agents`` agents and ``n_obstacles`` obstacles.

    Deterministic for a given ``seed`` and ranges. Keyword ranges (all optional; see
    :data:`RANGE_KEYS`): ``model``, ``workspace_radius``, ``agent_radius=(lo, hi)``,
    ``obstacle_radius=(lo, hi)``, ``sensing_factor=(lo, hi)``, ``input_bound``,
    ``max_tries``. Raises ``ConfigError`` when the ranges make a valid scenario
    (Definitions 1-2, Assumptions 2-3) impossible within ``max_tries`` draws.

    >>> cfg = random_scenario(4, 2, seed=1, model="rigid_body")  # doctest: +SKIP
    """
    unknown = sorted(set(ranges) - set(RANGE_KEYS))
    if unknown:
        hints = []
        for key in unknown:
            close = difflib.get_close_matches(key, RANGE_KEYS, n=1)
            hints.append(f"{key!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
        raise TypeError(f"random_scenario() got unknown range(s) {', '.join(hints)}; accepted: {', '.join(RANGE_KEYS)}")
    # Ranges go to the core as JSON (tuples become lists).
    return _core.random_scenario(int(n_agents), int(n_obstacles), int(seed), json.dumps(ranges))
