"""Random scenarios that pass validation, and the scenarios shipped in configs/.

The sampler runs in the core (rejection sampling: draw, validate, retry), so a returned
config satisfies exactly the checks `load_config` applies.
"""

from __future__ import annotations

import difflib
import json
from typing import Any

from . import _core
from ._core import Config

#: Accepted keyword ranges of :func:`random_scenario`, with what each means.
RANGE_KEYS: dict[str, str] = {
    "model": '"unicycle" (planar, kinematic) or "rigid_body" (3D, 6-DOF)',
    "workspace_radius": "r_W [m], a float",
    "agent_radius": "[lo, hi]: r_i drawn uniformly [m]",
    "obstacle_radius": "[lo, hi]: r_O drawn uniformly [m]",
    "sensing_factor": "[lo, hi]: d_i = factor * 2 * max_j r_j (Assumption 2 needs factor > 1)",
    "input_bound": "u_bar_i, a float",
    "max_tries": "rejection-sampling attempts before ConfigError, an int in 1..=100000",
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
