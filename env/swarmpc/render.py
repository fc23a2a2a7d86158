"""Frames of a `swarmpc.World`: a top view (x-y) for planar scenarios, an orthographic
projected view for 3D ones. Headless: drawn with matplotlib's Agg canvas (no display, no
pyplot); "human" mode shows the frames in a pyplot window when a display exists.

Drawn: the workspace boundary, every obstacle's true outline (grey) with each agent's
reconstruction (dashed, the agent's colour) and the sensed surface points, the agents
with their sensing ranges (dotted), neighbour links (red when the connectivity margin is
below 10% of d_i), goals (crosses), trails, and agents with a hard violation this step
drawn with a thick red edge. Spheres project to circles under an orthographic projection,
so the 3D view is exact in outline; farther objects are drawn first.

Video: collect ``env.render()`` frames (render_mode="rgb_array") and write them with
``imageio.mimsave("run.mp4", frames, fps=env.metadata["render_fps"])`` (needs imageio and
imageio-ffmpeg), or wrap the Gymnasium env in ``gymnasium.wrappers.RecordVideo``.
"""

from __future__ import annotations

import math
import os
import sys
from collections import deque
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from matplotlib.image import AxesImage

_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22"]


def _xy(p: npt.NDArray[np.float64]) -> tuple[float, float]:
    """The first two coordinates of `p` (screen x, y of a projected point) as a patch centre."""
    return (float(p[0]), float(p[1]))


def has_display() -> bool:
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


class Projection:
    """Orthographic view: azimuth/elevation in degrees (planar scenarios: top view)."""

    def __init__(self, planar: bool, view: tuple[float, float]):
        if planar:
            self.r = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        else:
            az, el = (math.radians(v) for v in view)
            right = np.array([-math.sin(az), math.cos(az), 0.0])
            toward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
            up = np.cross(toward, right)
            self.r = np.stack([right, up, toward])

    def __call__(self, p: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(..., 3) -> (..., 3): screen x, screen y, depth (larger is nearer)."""
        return np.asarray(p, dtype=float) @ self.r.T


class Renderer:
    def __init__(self, size: tuple[int, int] = (480, 480), trail: int = 50, view: tuple[float, float] = (-60.0, 30.0)):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        w, h = size
        self.dpi = 100
        self.fig = Figure(figsize=(w / self.dpi, h / self.dpi), dpi=self.dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))
        self.size = (w, h)
        self.trail_len = trail
        self.view = view
        self.trails: list[deque[npt.NDArray[np.float64]]] = []
        self._recorded_step = -1
        # None: not shown yet; False: no display (warned once); else the pyplot window.
        self._window: Literal[False] | tuple[Figure, AxesImage] | None = None

    def reset(self) -> None:
        self.trails = []
        self._recorded_step = -1

    def record(self, world: Any) -> None:
        """Append the current positions to the trails (the env calls it every step)."""
        pos = world.positions
        if len(self.trails) != len(pos):
            self.trails = [deque(maxlen=max(self.trail_len, 1)) for _ in range(len(pos))]
        for i, p in enumerate(pos):
            self.trails[i].append(p.copy())
        self._recorded_step = world.step_count

    def draw(self, world: Any, last_step: dict[str, Any] | None = None) -> npt.NDArray[np.uint8]:
        from matplotlib.patches import Circle

        cfg = world.config
        planar = cfg.planar
        proj = Projection(planar, self.view)
        n = world.n_agents
        pos = world.positions
        if self._recorded_step != world.step_count or len(self.trails) != n:
            self.record(world)
        ax = self.ax
        ax.clear()
        ax.set_axis_off()
        ax.set_aspect("equal")
        centre, r_w = cfg.workspace
        c2 = proj(centre)
        pad = 0.05 * r_w
        ax.set_xlim(c2[0] - r_w - pad, c2[0] + r_w + pad)
        ax.set_ylim(c2[1] - r_w - pad, c2[1] + r_w + pad)
        ax.add_patch(Circle(_xy(c2), r_w, fill=False, lw=1.5, ec="black"))
        violated = np.zeros(n, dtype=bool)
        conn = None
        if last_step is not None:
            violated = np.asarray(last_step["cost"]) > 0
            conn = np.asarray(last_step["margins"])[:, 1]

        # Depth-sorted items: (depth, kind, payload).
        items: list[tuple[float, str, Any]] = []
        for o in cfg.obstacles:
            q = proj(o[:3])
            items.append((q[2], "obstacle", (q, o[3])))
        radii = cfg.radii
        for i in range(n):
            q = proj(pos[i])
            items.append((q[2], "agent", (i, q, radii[i])))
        items.sort(key=lambda t: t[0])

        # Sensing ranges, goals, trails and links beneath the bodies.
        goals = cfg.goals
        for i in range(n):
            col = _COLOURS[i % len(_COLOURS)]
            q = proj(pos[i])
            ax.add_patch(Circle(_xy(q), cfg.sensing_ranges[i], fill=False, ls=":", lw=0.8, ec=col, alpha=0.6))
            g = proj(np.array([goals[i][0], goals[i][1], 0.0 if planar else goals[i][2]]))
            ax.plot([g[0]], [g[1]], marker="x", ms=8, mew=2, color=col)
            tr = proj(np.array(self.trails[i]))
            if len(tr) > 1:
                ax.plot(tr[:, 0], tr[:, 1], lw=1.0, color=col, alpha=0.7)
        for i, nbrs in enumerate(cfg.neighbours):
            for j in nbrs:
                if j < i and i in cfg.neighbours[j]:
                    continue  # draw each mutual link once
                a, b = proj(pos[i]), proj(pos[j])
                small = conn is not None and conn[i] < 0.1 * cfg.sensing_ranges[i]
                ax.plot([a[0], b[0]], [a[1], b[1]], lw=1.2, color="red" if small else "0.4", ls="-" if small else "--")

        for _, kind, payload in items:
            if kind == "obstacle":
                q, r = payload
                ax.add_patch(Circle(_xy(q), r, fc="0.75", ec="0.3", lw=1.0))
            else:
                i, q, r = payload
                col = _COLOURS[i % len(_COLOURS)]
                ec, lw = ("red", 3.0) if violated[i] else ("black", 1.0)
                ax.add_patch(Circle(_xy(q), r, fc=col, ec=ec, lw=lw, alpha=0.9))

        # What each agent sensed: points of its last scan and its reconstructions.
        for i in range(n):
            col = _COLOURS[i % len(_COLOURS)]
            pts = world.sensed_points(i)
            if len(pts):
                s = proj(pts)
                ax.plot(s[:, 0], s[:, 1], ".", ms=2, color=col)
            for o in world.local_view(i)["obstacles"]:
                q = proj(o["center"])
                ax.add_patch(Circle(_xy(q), o["radius"], fill=False, ls="--", lw=1.0, ec=col))
        ax.text(0.01, 0.99, f"t = {world.time:.1f} s", transform=ax.transAxes, va="top", fontsize=9)

        self.canvas.draw()
        buf = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[..., :3])

    def show(self, frame: npt.NDArray[np.uint8], pause: float) -> None:
        if not has_display():
            if self._window is None:
                import warnings

                warnings.warn("render_mode='human' but no display is available; frames are not shown", stacklevel=2)
                self._window = False
            return
        import matplotlib.pyplot as plt

        if not self._window:
            plt.ion()
            fig, ax = plt.subplots(figsize=(self.size[0] / self.dpi, self.size[1] / self.dpi))
            ax.set_axis_off()
            self._window = (fig, ax.imshow(frame))
        else:
            self._window[1].set_data(frame)
        plt.pause(pause)

    def close(self) -> None:
        if self._window:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
        self._window = None
