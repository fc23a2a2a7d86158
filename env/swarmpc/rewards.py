"""Rewards and Safety-Gymnasium-style costs of the navigation task.

The reward of agent i at each control step (computed in Rust, src/task/task.rs) is

    r_i = -(e' Q e + u' R u) * h  -  sum_kind penalty_kind * [hard limit of kind violated]
          + goal_bonus * [the agent reached its goal for the first time this step]

with e = z_i - z_i,des (angles wrapped), u the applied input (after projection onto
||u|| <= u_bar), h the control period, Q = diag(q), R = diag(r): the paper's running cost
plus penalties. Costs are kept apart from the reward (Safety-Gymnasium convention):
``infos[agent]["costs"][k]`` is 1.0 when the hard limit of kind ``KINDS[k]`` (Problem 1)
was violated at any physics substep of the step, and ``infos[agent]["cost"]`` their sum
over ``cost_kinds``. The env option ``reward_scale`` multiplies the reward after it is
computed (costs are not scaled).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from ._core import kind_names, reward_defaults

#: The safety kinds, in the core's order: the margin/cost columns of `swarmpc.VectorEnv`
#: (last axis of 5) and every per-kind array.
KINDS: tuple[str, ...] = tuple(kind_names())

Weights = float | Sequence[float]

# The core's defaults (src/task/settings.rs), read once: the one place they are stated.
_DEFAULTS: dict[str, Any] = reward_defaults()


def _scalar_or_list(v: Sequence[float]) -> Weights:
    return float(v[0]) if len(v) == 1 else tuple(float(x) for x in v)


_DEFAULT_Q = _scalar_or_list(_DEFAULTS["q"])
_DEFAULT_R = None if _DEFAULTS["r"] is None else _scalar_or_list(_DEFAULTS["r"])


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward; every field has a default.

    q: diagonal of Q, one value or n_state values (default 0.5, about the diagonal of the
       paper's Q = 0.7 M). r: diagonal of R, one value or n_input values (default None:
       the paper's 0.005 diag(5, 1) for unicycles, 0.005 for rigid bodies). The five kind
       fields are penalties per step with a hard violation of that kind. goal_bonus is
       paid once, on the step an agent first reaches its goal tolerances.
    """

    q: Weights = _DEFAULT_Q
    r: Weights | None = _DEFAULT_R
    collision: float = float(_DEFAULTS["collision"])
    connectivity: float = float(_DEFAULTS["connectivity"])
    obstacle: float = float(_DEFAULTS["obstacle"])
    boundary: float = float(_DEFAULTS["boundary"])
    singularity: float = float(_DEFAULTS["singularity"])
    goal_bonus: float = float(_DEFAULTS["goal_bonus"])

    def to_settings(self) -> dict[str, Any]:
        d = asdict(self)
        d["q"] = _as_list(self.q)
        d["r"] = None if self.r is None else _as_list(self.r)
        return d


def _as_list(w: Weights) -> list[float]:
    if isinstance(w, (int, float)):
        return [float(w)]
    return [float(x) for x in w]


def contacts_of(events: list[tuple[str, int, int, bool, float]], i: int) -> list[dict[str, Any]]:
    """This step's contact events that involve agent i, as dicts {kind, a, b, started, time}."""
    return [
        {"kind": k, "a": a, "b": b, "started": s, "time": t}
        for (k, a, b, s, t) in events
        if a == i or (k == "agent" and b == i)
    ]
