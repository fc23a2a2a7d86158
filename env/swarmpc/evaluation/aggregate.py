"""Aggregating episode records: per (scenario, policy) and per policy over all
scenarios, every table metric's mean with a 95 % percentile-bootstrap interval.

The bootstrap resamples the episodes of a group with replacement (``BOOTSTRAP_SAMPLES``
resamples) from a generator seeded by the group, the metric and a base seed, so a table
is the same every time it is written and does not depend on the order of the records.
An episode without a value (time to goal of a failed episode, the clearance of a kind
that was never evaluated) does not enter that metric's mean; ``n`` counts those that do.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core import kind_names
from .instances import derive_seed

BOOTSTRAP_SAMPLES = 2000
LEVEL = 0.95
ALL = "all"


@dataclass(frozen=True)
class Metric:
    """A table row: ``key`` names it in the CSV; ``get`` reads one record's value (None:
    no value); ``scale`` converts to the printed unit."""

    key: str
    label: str
    unit: str
    get: Callable[[dict[str, Any]], Any]
    scale: float = 1.0
    kind: str | None = None


def _m(name: str) -> Callable[[dict[str, Any]], Any]:
    return lambda r: r.get("metrics", {}).get(name)


def _t(name: str) -> Callable[[dict[str, Any]], Any]:
    return lambda r: r.get("timing", {}).get(name)


def table_metrics() -> list[Metric]:
    """The rows of the table, in order."""
    return list(_TABLE)


def _table() -> list[Metric]:
    out = [
        Metric("success", "success rate", "", _m("success")),
        Metric("time_to_goal", "time to goal (successes)", "s", _m("time_to_goal")),
        Metric("hard_violation_time", "hard violation time, all kinds", "s", _m("hard_violation_time")),
    ]
    for k in kind_names():
        out.append(
            Metric(
                f"{k}.hard_violating_substeps",
                f"{k}: hard violations",
                "substeps",
                _m(f"{k}.hard_violating_substeps"),
                kind=k,
            )
        )
        out.append(
            Metric(f"{k}.hard_violation_time", f"{k}: violation time", "s", _m(f"{k}.hard_violation_time"), kind=k)
        )
        out.append(Metric(f"{k}.min_margin", f"{k}: min clearance", "m", _m(f"{k}.min_margin"), kind=k))
    out += [
        Metric("contacts", "contacts", "intervals", _m("contacts")),
        Metric("control_effort", "control effort Σ∫‖u‖²dt", "", _m("control_effort")),
        Metric("act_mean", "compute per step (mean)", "ms", _t("act_mean_s"), scale=1e3),
        Metric("act_p90", "compute per step (p90)", "ms", _t("act_p90_s"), scale=1e3),
        Metric("deadlock", "deadlock rate", "", _m("deadlock")),
    ]
    return out


_TABLE = _table()


def bootstrap_ci(
    values: Sequence[float], seed: int, samples: int = BOOTSTRAP_SAMPLES, level: float = LEVEL
) -> tuple[float, float, float]:
    """(mean, low, high): the sample mean and the percentile-bootstrap interval of the
    mean at ``level``, from ``samples`` resamples drawn by ``numpy.random.default_rng(seed)``."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        raise ValueError("bootstrap_ci needs at least one value")
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(samples, x.size))].mean(axis=1)
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return float(x.mean()), float(lo), float(hi)


@dataclass(frozen=True)
class Row:
    scenario: str
    policy: str
    metric: Metric
    n: int
    mean: float | None
    low: float | None
    high: float | None


def _value(x: Any) -> float | None:
    if x is None:
        return None
    if isinstance(x, bool):
        return 1.0 if x else 0.0
    v = float(x)
    return v if np.isfinite(v) else None


def aggregate(
    records: Sequence[dict[str, Any]], scenarios: Sequence[str], policies: Sequence[str], base_seed: int = 0
) -> list[Row]:
    """Rows for every scenario and for all scenarios together (scenario ``"all"``),
    every policy and every table metric; a kind's rows only where some record of the
    group has that kind's clearance (a kind the scenario does not have is left out)."""
    metrics = table_metrics()
    rows: list[Row] = []
    groups = [*scenarios, ALL]
    for g in groups:
        members = [r for r in records if g == ALL or r["scenario"] == g]
        present = {
            k
            for k in kind_names()
            if any(_value(r.get("metrics", {}).get(f"{k}.min_margin")) is not None for r in members)
        }
        for p in policies:
            recs = [r for r in members if r["policy"] == p]
            for m in metrics:
                if m.kind is not None and m.kind not in present:
                    continue
                # Sorted: the resamples then do not depend on the order of the records.
                vals = sorted(v for v in (_value(m.get(r)) for r in recs) if v is not None)
                if not vals:
                    rows.append(Row(g, p, m, 0, None, None, None))
                    continue
                mean, lo, hi = bootstrap_ci(vals, derive_seed("bootstrap", base_seed, g, p, m.key))
                rows.append(Row(g, p, m, len(vals), mean * m.scale, lo * m.scale, hi * m.scale))
    return rows


__all__ = ["ALL", "BOOTSTRAP_SAMPLES", "LEVEL", "Metric", "Row", "aggregate", "bootstrap_ci", "table_metrics"]
