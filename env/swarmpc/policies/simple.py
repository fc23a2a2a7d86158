"""Reference laws with no collision avoidance: how unsafe control looks.

`GoalPDPolicy` drives every agent straight to its goal and ignores obstacles, other
agents and the workspace boundary; the safety metrics then show what Problem 1's
specifications cost when nobody enforces them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..model import wrap_angle
from .base import stack_states, world_of


class ZeroPolicy:
    """u = 0 for every agent (drifting under disturbances, falling under gravity)."""

    def __init__(self) -> None:
        self._shape: tuple[int, int] | None = None

    def reset(self, env_or_world: Any, seed: int | None = None) -> None:
        world = world_of(env_or_world)
        self._shape = (world.n_agents, world.n_input)

    def act(self, observations: Any) -> np.ndarray:
        if self._shape is None:
            raise RuntimeError("ZeroPolicy.act called before reset")
        return np.zeros(self._shape)

    def diagnostics(self) -> dict[str, float]:
        return {}


class GoalPDPolicy:
    """Go-to-goal proportional-derivative law, no avoidance.

    Unicycle (z = [x, y, theta], u = [v, omega]): v = k_v * dist * cos(e_heading),
    omega = k_omega * e_heading with e_heading the wrapped bearing-to-goal error, or the
    wrapped final-heading error once within ``close`` of the goal.

    Rigid body (z = [p, phi, theta, psi, p_dot, omega]): f = m (k_p (p_des - p) - k_d p_dot) - m g,
    tau = I (k_p_ang e_angles - k_d_ang omega) with wrapped Euler-angle errors (a small-angle
    approximation of the attitude error; good enough to reach a goal pose).

    The world projects inputs onto ‖u‖ <= u_bar, so large errors saturate.
    """

    def __init__(
        self,
        k_v: float = 1.0,
        k_omega: float = 2.0,
        close: float = 0.2,
        k_p: float = 1.0,
        k_d: float = 2.0,
        k_p_ang: float = 4.0,
        k_d_ang: float = 4.0,
    ) -> None:
        self.k_v, self.k_omega, self.close = k_v, k_omega, close
        self.k_p, self.k_d, self.k_p_ang, self.k_d_ang = k_p, k_d, k_p_ang, k_d_ang
        self._model: str | None = None

    def reset(self, env_or_world: Any, seed: int | None = None) -> None:
        cfg = world_of(env_or_world).config
        self._model = cfg.model
        self._goals = np.asarray(cfg.goals, dtype=np.float64)
        if self._model == "rigid_body":
            self._mass = np.asarray(cfg.masses, dtype=np.float64)[:, None]
            self._inertia = np.asarray(cfg.inertias, dtype=np.float64)
            self._gravity = np.asarray(cfg.gravity, dtype=np.float64)
        elif self._model != "unicycle":
            raise ValueError(f"GoalPDPolicy has no law for the `{self._model}` model")

    def act(self, observations: Any) -> np.ndarray:
        if self._model is None:
            raise RuntimeError("GoalPDPolicy.act called before reset")
        z = stack_states(observations)
        if self._model == "unicycle":
            return self._unicycle(z)
        return self._rigid_body(z)

    def diagnostics(self) -> dict[str, float]:
        return {}

    def _unicycle(self, z: np.ndarray) -> np.ndarray:
        g = self._goals
        d = g[:, :2] - z[:, :2]
        dist = np.hypot(d[:, 0], d[:, 1])
        bearing_error = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - z[:, 2])
        heading_error = np.where(dist > self.close, bearing_error, wrap_angle(g[:, 2] - z[:, 2]))
        v = self.k_v * dist * np.cos(bearing_error)
        omega = self.k_omega * heading_error
        return np.stack([v, omega], axis=1)

    def _rigid_body(self, z: np.ndarray) -> np.ndarray:
        g = self._goals
        accel = self.k_p * (g[:, 0:3] - z[:, 0:3]) - self.k_d * z[:, 6:9] - self._gravity
        force = self._mass * accel
        angle_error = wrap_angle(g[:, 3:6] - z[:, 3:6])
        torque = self._inertia * (self.k_p_ang * angle_error - self.k_d_ang * z[:, 9:12])
        return np.concatenate([force, torque], axis=1)
