"""The paper's section 5 figures of a closed-loop run, headless (matplotlib Agg).

One PNG per figure, each from a :class:`swarmpc.runs.RunResult`:

- ``trajectories.png``  x–y trajectories with obstacles, the sensed surface points,
  starts, goals and the agents' bodies at a few instants;
- ``error_norms.png``  ‖e_i(t)‖;
- ``neighbour_distances.png``  ‖p_i − p_j‖ with r_i + r_j + ε (1.01) and d_i − ε (1.99);
- ``obstacle_distances.png``  ‖p_i − p_O‖ with r_i + r_O + ε (1.51);
- ``input_norms.png``  ‖u_i(t)‖ with ū;
- ``lyapunov.png``  V_i(t) against ε_Ω, log scale.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

FIGURES = ("trajectories", "error_norms", "neighbour_distances", "obstacle_distances", "input_norms", "lyapunov")


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colour(i: int) -> Any:
    return _plt().get_cmap("tab10")(i % 10)


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, bbox_inches="tight")
    _plt().close(fig)
    return path


def _series_axes(title: str, ylabel: str) -> tuple[Any, Any]:
    fig, ax = _plt().subplots(figsize=(7, 3.6), dpi=120)
    ax.set_title(title)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.25)
    return fig, ax


def plot_trajectories(run: Any, path: str | Path, title: str | None = None, snapshots: int = 5) -> Path:
    """x–y trajectories, obstacles (their footprint), sensed surface points (all scans),
    starts (o), goals (x), and the agents' bodies at ``snapshots`` instants evenly spaced
    along the distance travelled."""
    from matplotlib.patches import Circle

    plt = _plt()
    cfg = run.config
    p = run.positions
    fig, ax = plt.subplots(figsize=(8, 5), dpi=120)
    for k, (cx, cy, _cz, r) in enumerate(run.obstacles):
        ax.add_patch(Circle((cx, cy), r, color="0.6", alpha=0.7, label="obstacle" if k == 0 else None))
    if run.sensed_points:
        pts = np.concatenate([np.asarray(s).reshape(-1, 3) for s in run.sensed_points], axis=0)
        if len(pts):
            pts = np.unique(np.round(pts[:, :2], 3), axis=0)
            ax.plot(pts[:, 0], pts[:, 1], ".", color="k", ms=1.5, alpha=0.6, label="sensed points")
    goals = np.asarray(cfg.goals, dtype=np.float64)
    # Snapshots evenly spaced along the distance travelled (all agents), not in time: a
    # run that settles early would otherwise draw most bodies on the goals.
    travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=2).sum(axis=1))])
    marks = np.linspace(0.0, travelled[-1], max(snapshots, 2))
    idx = np.unique(np.minimum(np.searchsorted(travelled, marks), len(p) - 1))
    for i, name in enumerate(cfg.agent_names):
        c = _colour(i)
        ax.plot(p[:, i, 0], p[:, i, 1], color=c, lw=1.4, label=name)
        ax.plot(p[0, i, 0], p[0, i, 1], "o", color=c, ms=5)
        ax.plot(goals[i, 0], goals[i, 1], "x", color=c, ms=8, mew=2)
        for k in idx:
            ax.add_patch(Circle(p[k, i, :2], cfg.radii[i], fill=False, color=c, lw=0.7, alpha=0.6))
    pad = 1.0 + float(np.max(cfg.radii))
    xs = np.concatenate(
        [p[:, :, 0].ravel(), run.obstacles[:, 0] - run.obstacles[:, 3], run.obstacles[:, 0] + run.obstacles[:, 3]]
    )
    ys = np.concatenate(
        [p[:, :, 1].ravel(), run.obstacles[:, 1] - run.obstacles[:, 3], run.obstacles[:, 1] + run.obstacles[:, 3]]
    )
    ax.set_xlim(xs.min() - pad, xs.max() + pad)
    ax.set_ylim(ys.min() - pad, ys.max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        title or f"{cfg.name}: trajectories (bodies at t = " + ", ".join(f"{run.times[k]:.1f}" for k in idx) + " s)"
    )
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7)
    ax.grid(alpha=0.2)
    return _save(fig, Path(path))


def plot_error_norms(run: Any, path: str | Path) -> Path:
    fig, ax = _series_axes(f"{run.config.name}: error norms", r"$\|e_i(t)\|$")
    for i, name in enumerate(run.config.agent_names):
        ax.plot(run.times, run.error_norms[:, i], color=_colour(i), label=name)
    ax.legend(fontsize=7)
    return _save(fig, Path(path))


def plot_neighbour_distances(run: Any, path: str | Path) -> Path:
    """Neighbour pairs solid with both bounds; other pairs dashed (only the collision
    bound applies to them)."""
    fig, ax = _series_axes(f"{run.config.name}: inter-agent distances", r"$\|p_i - p_j\|$ [m]")
    names = run.config.agent_names
    nbp = set(run.neighbour_pairs())
    for k, ((i, j), d) in enumerate(run.pair_distances().items()):
        ls = "-" if (i, j) in nbp else "--"
        kind = "neighbours" if (i, j) in nbp else "not neighbours"
        ax.plot(run.times, d, ls, color=_colour(k), label=f"{names[i]}–{names[j]} ({kind})")
    lows = sorted({round(run.collision_bound(i, j), 12) for i, j in run.pairs()})
    highs = sorted({round(run.connectivity_bound(i, j), 12) for i, j in nbp})
    for b in lows:
        ax.axhline(b, color="r", ls=":", lw=1.0, label=f"$r_i + r_j + \\varepsilon$ = {b:g}")
    for b in highs:
        ax.axhline(b, color="m", ls=":", lw=1.0, label=f"$d_i - \\varepsilon$ = {b:g}")
    ax.legend(fontsize=7, loc="best")
    return _save(fig, Path(path))


def plot_obstacle_distances(run: Any, path: str | Path) -> Path:
    fig, ax = _series_axes(f"{run.config.name}: obstacle centre distances", r"$\|p_i - p_O\|$ [m]")
    names = run.config.agent_names
    od = run.obstacle_distances()
    styles = ["-", "--", "-.", ":"]
    for i, name in enumerate(names):
        for o in range(od.shape[2]):
            ax.plot(run.times, od[:, i, o], styles[o % 4], color=_colour(i), label=f"{name}–O{o}")
    for b in sorted({round(float(x), 12) for x in run.obstacle_bounds().ravel()}):
        ax.axhline(b, color="r", ls=":", lw=1.0, label=f"$r_i + r_O + \\varepsilon$ = {b:g}")
    ax.legend(fontsize=7, ncol=2)
    return _save(fig, Path(path))


def plot_input_norms(run: Any, path: str | Path) -> Path:
    fig, ax = _series_axes(f"{run.config.name}: input norms", r"$\|u_i(t)\|$")
    t = run.times[:-1]
    for i, name in enumerate(run.config.agent_names):
        ax.step(t, run.input_norms[:, i], where="post", color=_colour(i), label=name)
    for b in sorted({round(float(x), 12) for x in run.config.input_bounds}):
        ax.axhline(b, color="r", ls=":", lw=1.0, label=f"$\\bar u$ = {b:.4g}")
    ax.legend(fontsize=7)
    return _save(fig, Path(path))


def plot_lyapunov(run: Any, path: str | Path) -> Path | None:
    """V_i(t) = e_iᵀ P e_i against ε_Ω on a log scale (None when the run has no V_i)."""
    if run.lyapunov is None:
        return None
    fig, ax = _series_axes(f"{run.config.name}: $V_i(t)$ against $\\varepsilon_\\Omega$", r"$V_i = e_i^\top P e_i$")
    floor = 1e-12
    for i, name in enumerate(run.config.agent_names):
        ax.plot(run.times, np.maximum(run.lyapunov[:, i], floor), color=_colour(i), label=name)
    for b in sorted({round(float(x), 12) for x in run.eps_omega}):
        ax.axhline(b, color="r", ls=":", lw=1.0, label=f"$\\varepsilon_\\Omega$ = {b:g}")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    return _save(fig, Path(path))


def plot_all(run: Any, out_dir: str | Path) -> list[Path]:
    """Every figure of :data:`FIGURES` that the run has data for, as ``<name>.png``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    made = [
        plot_trajectories(run, out / "trajectories.png"),
        plot_error_norms(run, out / "error_norms.png"),
        plot_neighbour_distances(run, out / "neighbour_distances.png"),
        plot_obstacle_distances(run, out / "obstacle_distances.png"),
        plot_input_norms(run, out / "input_norms.png"),
        plot_lyapunov(run, out / "lyapunov.png"),
    ]
    return [p for p in made if p is not None]
