"""The sweep's figures, headless (matplotlib Agg), one PNG each:

- ``success_vs_violations.png``: per policy, the success rate against the hard
  violation time (all kinds, per episode), both with their 95 % bootstrap intervals,
  over all scenarios;
- ``margins.png``: per kind, the distribution of every agent's episode-minimum margin,
  one box per policy, with the hard limit 0 (margins are clipped below at −1 m);
- ``example_trajectories.png``: one top view per policy of the example scenario on
  one seed (all policies start from the same state).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._core import Config, kind_names
from .aggregate import ALL, Row

MARGIN_FLOOR = -1.0


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, bbox_inches="tight")
    _plt().close(fig)
    return path


def plot_success_vs_violations(rows: Sequence[Row], policies: Sequence[str], path: str | Path) -> Path:
    plt = _plt()
    by = {(r.policy, r.metric.key): r for r in rows if r.scenario == ALL}
    fig, ax = plt.subplots(figsize=(6, 4.2), dpi=120)
    cmap = plt.get_cmap("tab10")
    for i, p in enumerate(policies):
        s, v = by.get((p, "success")), by.get((p, "hard_violation_time"))
        if s is None or v is None or s.mean is None or v.mean is None:
            continue
        assert s.low is not None and s.high is not None and v.low is not None and v.high is not None
        ax.errorbar(
            [v.mean],
            [s.mean],
            xerr=[[v.mean - v.low], [v.high - v.mean]],
            yerr=[[s.mean - s.low], [s.high - s.mean]],
            fmt="o",
            color=cmap(i % 10),
            capsize=3,
            label=p,
        )
    ax.set_xlabel("hard violation time per episode, all kinds [s]")
    ax.set_ylabel("success rate (all goals reached)")
    ax.set_ylim(-0.05, 1.05)
    ax.set_xscale("symlog", linthresh=1e-2)
    ax.set_xlim(left=0.0)
    ax.grid(alpha=0.3)
    ax.set_title("success against safety violations (95 % bootstrap intervals)")
    ax.legend(fontsize=8, loc="best")
    return _save(fig, Path(path))


def plot_margins(records: Sequence[dict[str, Any]], policies: Sequence[str], path: str | Path) -> Path:
    plt = _plt()
    data: dict[str, dict[str, list[float]]] = {k: {p: [] for p in policies} for k in kind_names()}
    for r in records:
        if r["policy"] not in policies:
            continue
        for a in r.get("episode_metrics", {}).get("agents", []):
            for k, m in a.get("margins", {}).items():
                if k in data and m.get("min") is not None:
                    data[k][r["policy"]].append(max(float(m["min"]), MARGIN_FLOOR))
    kinds = [k for k in kind_names() if any(data[k][p] for p in policies)]
    fig, axes = plt.subplots(1, max(len(kinds), 1), figsize=(3.2 * max(len(kinds), 1), 3.8), dpi=120, squeeze=False)
    for ax, k in zip(axes[0], kinds):
        vals = [data[k][p] if data[k][p] else [np.nan] for p in policies]
        ax.boxplot(vals, showfliers=True, flierprops={"markersize": 2})
        ax.set_xticks(range(1, len(policies) + 1), policies, rotation=45, ha="right", fontsize=7)
        ax.axhline(0.0, color="r", ls=":", lw=1.0)
        ax.set_title(k, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].set_ylabel("episode min margin per agent [m] (0: hard limit)")
    fig.suptitle("margin distributions per kind", fontsize=10)
    return _save(fig, Path(path))


def plot_example_trajectories(
    config: Config, trajectories: dict[str, dict[str, Any]], path: str | Path, title: str
) -> Path:
    """``trajectories``: policy → {"positions": (T+1, n, 3)} on one (scenario, seed)."""
    from matplotlib.patches import Circle

    plt = _plt()
    policies = list(trajectories)
    cols = min(len(policies), 3) or 1
    rows = (len(policies) + cols - 1) // cols or 1
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.0 * rows), dpi=120, squeeze=False)
    centre, r_w = config.workspace
    obstacles = np.asarray(config.obstacles).reshape(-1, 4)
    goals = np.asarray(config.goals)[:, list(config.position_indices)[:2]]
    cmap = plt.get_cmap("tab10")
    for ax, p in zip(axes.ravel(), policies):
        pos = np.asarray(trajectories[p]["positions"], dtype=np.float64)
        ax.add_patch(Circle((centre[0], centre[1]), r_w, fill=False, color="0.4", lw=1.0))
        for cx, cy, _cz, r in obstacles:
            ax.add_patch(Circle((cx, cy), r, color="0.6", alpha=0.7))
        for i in range(pos.shape[1]):
            c = cmap(i % 10)
            ax.plot(pos[:, i, 0], pos[:, i, 1], color=c, lw=1.2)
            ax.plot(pos[0, i, 0], pos[0, i, 1], "o", color=c, ms=4)
            ax.plot(goals[i, 0], goals[i, 1], "x", color=c, ms=6, mew=1.5)
            ax.add_patch(Circle((pos[-1, i, 0], pos[-1, i, 1]), config.radii[i], color=c, alpha=0.3))
        pts = (
            np.concatenate([pos[:, :, :2].reshape(-1, 2), goals, obstacles[:, :2]])
            if len(obstacles)
            else pos[:, :, :2].reshape(-1, 2)
        )
        pad = 1.0 + float(np.max(config.radii))
        ax.set_xlim(pts[:, 0].min() - pad, pts[:, 0].max() + pad)
        ax.set_ylim(pts[:, 1].min() - pad, pts[:, 1].max() + pad)
        ax.set_aspect("equal")
        ax.set_title(p, fontsize=9)
        ax.grid(alpha=0.2)
    for ax in axes.ravel()[len(policies) :]:
        ax.axis("off")
    fig.suptitle(title, fontsize=10)
    return _save(fig, Path(path))


__all__ = ["plot_example_trajectories", "plot_margins", "plot_success_vs_violations"]
