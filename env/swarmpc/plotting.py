"""Top-view (x-y) plot of a closed-loop run, headless (matplotlib Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def plot_top_view(
    config: Any,
    positions: np.ndarray,
    path: str | Path,
    title: str | None = None,
) -> Path:
    """Write a PNG of the trajectories seen from above.

    Draws the workspace circle (the sphere's equator), obstacles (their x-y footprint),
    each agent's trajectory with start (o) and goal (x) markers, its body and sensing
    circle of radius d_i at the final position, and the neighbour links N_i at t = 0.
    ``positions`` has shape (T + 1, n_agents, 3).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    positions = np.asarray(positions, dtype=np.float64)
    goals_xy = _goal_positions(config)
    centre, r_w = config.workspace
    centre = np.asarray(centre, dtype=np.float64)
    fig, ax = plt.subplots(figsize=(7, 7), dpi=120)
    ax.add_patch(Circle((float(centre[0]), float(centre[1])), r_w, fill=False, color="0.3", lw=1.2, label="workspace"))
    for k, (cx, cy, _cz, r) in enumerate(np.asarray(config.obstacles).reshape(-1, 4)):
        ax.add_patch(Circle((cx, cy), r, color="0.55", alpha=0.8, label="obstacle" if k == 0 else None))

    start = positions[0]
    for i, js in enumerate(config.neighbours):
        for j in js:
            if j > i or i not in config.neighbours[j]:
                ax.plot(
                    *zip(start[i, :2], start[j, :2]),
                    color="k",
                    lw=0.7,
                    alpha=0.4,
                    label="neighbour link (t=0)" if (i, j) == _first_link(config) else None,
                )

    colours = plt.get_cmap("tab10")
    final = positions[-1]
    for i, name in enumerate(config.agent_names):
        c = colours(i % 10)
        ax.plot(positions[:, i, 0], positions[:, i, 1], color=c, lw=1.5, label=name)
        ax.plot(*start[i, :2], "o", color=c, ms=6)
        ax.plot(*goals_xy[i], "x", color=c, ms=9, mew=2)
        ax.add_patch(Circle(final[i, :2], config.radii[i], color=c, alpha=0.35))
        ax.add_patch(Circle(final[i, :2], config.sensing_ranges[i], fill=False, color=c, ls="--", lw=0.8))

    ax.set_aspect("equal")
    ax.set_xlim(centre[0] - 1.05 * r_w, centre[0] + 1.05 * r_w)
    ax.set_ylim(centre[1] - 1.05 * r_w, centre[1] + 1.05 * r_w)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or config.name)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, framealpha=0.8)
    ax.grid(alpha=0.2)
    path = Path(path)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def _goal_positions(config: Any) -> np.ndarray:
    # Positions are the first 2 (unicycle) or 3 (rigid body) entries of a state.
    return np.asarray(config.goals, dtype=np.float64)[:, :2]


def _first_link(config: Any) -> tuple[int, int] | None:
    for i, js in enumerate(config.neighbours):
        for j in js:
            if j > i or i not in config.neighbours[j]:
                return (i, j)
    return None
