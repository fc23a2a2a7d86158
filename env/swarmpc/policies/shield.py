"""The CBF-QP safety filter as a policy: ``shielded:<inner>`` passes any policy's
actions through the decentralised control-barrier-function filter of the core
(`swarmpc._core.CbfFilter`) before they reach the world; ``cbf_qp`` is that filter on
the go-to-goal law, the classical reactive baseline.

The filter reads each agent's local view from the world the policy was reset with (own
state, sensed agents, reconstructed obstacles, the workspace) and static scenario data.
Its guarantee, for every agent whose report says ``safe``: the one-step prediction of its
input (held over the control period, at every physics substep, under the disturbance
bound w̄) keeps its share of every hard limit (collision, obstacle, boundary,
connectivity), so the joint filtered input keeps the limits themselves. Construction,
fallbacks and limits: DEVELOPERS.md, "The CBF filter".
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from .._core import CbfFilter
from .base import Policy, world_behind
from .simple import GoalPDPolicy


def _options_json(options: Mapping[str, Any] | str | None) -> str:
    if options is None:
        return ""
    if isinstance(options, str):
        return options
    return json.dumps(dict(options))


class ShieldedPolicy:
    """``inner``'s actions filtered by the CBF-QP (see the module docstring).

    ``options``: the filter's options (a dict or JSON text; gains, margins, slack
    weights; see ``CbfFilter.options`` for every field and its default). After each
    ``act``, ``last_reports`` holds one report dict per agent (status, safe,
    one_step_margin, correction, qp_iterations, solve_time_s, …) and ``diagnostics()``
    their flat summary.
    """

    def __init__(self, inner: Policy, options: Mapping[str, Any] | str | None = None) -> None:
        self.inner = inner
        self.options_json = _options_json(options)
        self.filter: CbfFilter | None = None
        self._world: Any = None
        self.last_reports: list[dict[str, Any]] = []

    def reset(self, env_or_world: Any, seed: int | None = None) -> None:
        self.inner.reset(env_or_world, seed)
        self._world = world_behind(env_or_world)
        self.filter = CbfFilter(self._world.config, self.options_json)
        self.last_reports = []

    def act(self, observations: Any) -> np.ndarray:
        if self.filter is None:
            raise RuntimeError(f"{type(self).__name__}.act called before reset")
        u_nom = np.asarray(self.inner.act(observations), dtype=np.float64)
        u, reports = self.filter.filter(self._world, u_nom)
        self.last_reports = reports
        return np.asarray(u, dtype=np.float64)

    def diagnostics(self) -> dict[str, float | int | bool]:
        """The last step's filter summary, plus the inner policy's own diagnostics under
        ``inner/`` keys."""
        r = self.last_reports
        out: dict[str, float | int | bool] = {}
        if r:
            corrections = [x["correction"] for x in r]
            times = [x["solve_time_s"] for x in r]
            out = {
                "shield_fallbacks": sum(bool(x["fallback"]) for x in r),
                "shield_unsafe": sum(not x["safe"] for x in r),
                "shield_projected": sum(x["status"] == "projected" for x in r),
                "shield_modified": sum(x["correction"] > 0.0 for x in r),
                "shield_max_correction": max(corrections),
                "shield_mean_correction": float(np.mean(corrections)),
                "shield_min_one_step_margin": min(x["one_step_margin"] for x in r),
                "shield_max_slack": max(x["max_slack"] for x in r),
                "shield_qp_iterations": sum(x["qp_iterations"] for x in r),
                "shield_solve_time_s": sum(times),
                "shield_max_agent_solve_time_s": max(times),
            }
        inner = getattr(self.inner, "diagnostics", None)
        if callable(inner):
            for k, v in inner().items():
                out[f"inner/{k}"] = v
        return out


class CbfQpPolicy(ShieldedPolicy):
    """The CBF-QP filter on :class:`GoalPDPolicy` (``goal_pd_kwargs`` are its gains)."""

    def __init__(self, options: Mapping[str, Any] | str | None = None, **goal_pd_kwargs: float) -> None:
        super().__init__(GoalPDPolicy(**goal_pd_kwargs), options)
