"""Model facts of a scenario's dynamics, applied to arrays. The facts themselves (which
state entries are positions and which angles wrap, planar or spatial, the names of z and
u) come from the core's model (`Config.position_indices`, `Config.wrapped_angle_indices`,
`Config.planar`, `Config.state_names`, `Config.input_names`)."""

from __future__ import annotations

import numpy as np

from ._core import Config


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=np.float64), 2.0 * np.pi)


def state_errors(config: Config, states: np.ndarray) -> np.ndarray:
    """e_i = z_i - z_i,des for states of shape (..., n_agents, n_state), with the model's
    wrapped angles mapped to (-pi, pi]."""
    e = np.asarray(states, dtype=np.float64) - np.asarray(config.goals, dtype=np.float64)
    for k in config.wrapped_angle_indices:
        e[..., k] = wrap_angle(e[..., k])
    return e


def positions(config: Config, states: np.ndarray) -> np.ndarray:
    """p_i as 3-vectors for states of shape (..., n_state): shape (..., 3), z = 0 for
    planar models."""
    z = np.asarray(states, dtype=np.float64)
    idx = list(config.position_indices)
    p = np.zeros((*z.shape[:-1], 3))
    p[..., : len(idx)] = z[..., idx]
    return p
