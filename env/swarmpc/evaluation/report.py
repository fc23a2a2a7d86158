"""The sweep's tables: ``summary.csv`` (one row per scenario, policy and metric, with the
mean, the 95 % bootstrap interval and n) and ``table.md`` (per group, one Markdown table
with a row per metric and a column per policy, each cell ``mean [low, high]``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .aggregate import ALL, LEVEL, Row

CSV_HEADER = ("scenario", "policy", "metric", "unit", "n", "mean", "ci_low", "ci_high")


def _num(x: float | None) -> str:
    return "" if x is None or not math.isfinite(x) else repr(float(x))


def write_csv(rows: Sequence[Row], path: str | Path) -> Path:
    path = Path(path)
    with path.open("w", encoding="utf-8", newline="") as f:
        f.write(",".join(CSV_HEADER) + "\n")
        for r in rows:
            cells = [
                r.scenario,
                r.policy,
                r.metric.key,
                r.metric.unit,
                str(r.n),
                _num(r.mean),
                _num(r.low),
                _num(r.high),
            ]
            f.write(",".join(_csv_cell(c) for c in cells) + "\n")
    return path


def _csv_cell(c: str) -> str:
    return f'"{c.replace(chr(34), chr(34) * 2)}"' if any(ch in c for ch in ',"\n') else c


def _fmt(x: float) -> str:
    a = abs(x)
    if a == 0:
        return "0"
    if a >= 1000:
        return f"{x:.0f}"
    if a >= 1:
        return f"{x:.3g}" if a < 100 else f"{x:.1f}"
    if a >= 1e-3:
        return f"{x:.3f}"
    return f"{x:.2e}"


def cell(r: Row) -> str:
    """``mean [low, high]``; one number where the interval is a point; ``–`` without data."""
    if r.mean is None or r.low is None or r.high is None:
        return "–"
    if r.low == r.high:
        return _fmt(r.mean)
    return f"{_fmt(r.mean)} [{_fmt(r.low)}, {_fmt(r.high)}]"


def markdown(rows: Sequence[Row], policies: Sequence[str], title: str, meta: dict[str, Any]) -> str:
    """The Markdown report: a header with the sweep's facts, then one table per group
    (all scenarios first)."""
    groups: list[str] = []
    for r in rows:
        if r.scenario not in groups:
            groups.append(r.scenario)
    groups.sort(key=lambda g: g != ALL)
    lines = [f"# {title}", ""]
    for k, v in meta.items():
        lines.append(f"- {k}: {v}")
    lines += [
        f"- cells: mean [{100 * LEVEL:.0f} % bootstrap interval of the mean]; n episodes per cell unless a value"
        " is undefined (time to goal of a failure, a clearance never evaluated)",
        "",
    ]
    for g in groups:
        by = {(r.policy, r.metric.key): r for r in rows if r.scenario == g}
        keys: list[str] = []
        labels: dict[str, str] = {}
        for r in rows:
            if r.scenario == g and r.metric.key not in keys:
                keys.append(r.metric.key)
                labels[r.metric.key] = r.metric.label + (f" [{r.metric.unit}]" if r.metric.unit else "")
        n = max((by[(p, "success")].n for p in policies if (p, "success") in by), default=0)
        lines.append(f"## {'All scenarios' if g == ALL else g} ({n} episodes per policy)")
        lines.append("")
        lines.append("| metric | " + " | ".join(f"`{p}`" for p in policies) + " |")
        lines.append("|---|" + "---|" * len(policies))
        for key in keys:
            cells = [cell(by[(p, key)]) if (p, key) in by else "–" for p in policies]
            lines.append(f"| {labels[key]} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def write_markdown(
    rows: Sequence[Row], policies: Sequence[str], path: str | Path, title: str, meta: dict[str, Any]
) -> Path:
    path = Path(path)
    path.write_text(markdown(rows, policies, title, meta), encoding="utf-8")
    return path


__all__ = ["CSV_HEADER", "cell", "markdown", "write_csv", "write_markdown"]
