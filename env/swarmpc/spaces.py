"""Gymnasium spaces of the navigation task.

Action of agent i: ``Box(-u_bar_i, u_bar_i, (n_input,), float32)`` per component; the world
projects a requested input onto the ball ||u|| <= u_bar_i (counted as saturation), so the
corners of the box act like points on the sphere. Observation: ``Box`` float32 of the
documented layout (swarmpc.observations); masks lie in [0, 1], the last input in [-1, 1],
the other entries are unbounded (relative positions and margins depend on the scenario).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from .observations import ObservationLayout

# Projection onto the input ball is exact in f64; f32 rounding of u / u_bar may exceed 1.
_SLACK = 1e-5


def observation_space(layout: ObservationLayout) -> spaces.Box:
    low = np.full(layout.dim, -np.inf, dtype=np.float32)
    high = np.full(layout.dim, np.inf, dtype=np.float32)
    m = layout.mask_indices()
    low[m], high[m] = 0.0, 1.0
    b = layout["last_input"]
    low[b.slice], high[b.slice] = -1.0 - _SLACK, 1.0 + _SLACK
    return spaces.Box(low, high, dtype=np.float32)


def action_space(input_bound: float, n_input: int) -> spaces.Box:
    u = np.float32(input_bound)
    return spaces.Box(-u, u, shape=(n_input,), dtype=np.float32)


def state_space(dim: int) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)
