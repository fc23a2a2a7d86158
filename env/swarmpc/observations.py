"""The observation vector of an agent: layout and helpers to read it.

Observations are built in Rust (src/task/observation.rs) from the agent's local view only: its
own state and goal, the agents it senses (its neighbour set N_i and those within d_i),
the obstacles it has reconstructed from its own sensed points, and the workspace (known a
priori). Nothing else: an agent that agent i does not sense does not change i's
observation. float32; D = 2 for planar models (unicycle), 3 for rigid bodies. Blocks:

=============  ==============================  =============================================
block          size                            content
=============  ==============================  =============================================
error          n_state                         e = z_i - z_i,des, angles wrapped to (-pi, pi]
                                               (rigid bodies: the last 6 are the own
                                               velocities p_dot_i, omega_i)
last_input     n_input                         previous applied input / u_bar_i (unicycle:
                                               its own velocities v, omega)
neighbours     max_neighbours x (2 + 2D)       per j in N_i (N_i's order): mask, p_j - p_i,
                                               v_j - v_i, connectivity margin d_i - |p_j - p_i|
agents         k_agents x (2 + 2D)             the k nearest agents within d_i: mask,
                                               p_j - p_i, v_j - v_i, clearance
                                               |p_j - p_i| - r_i - r_j
obstacles      k_obstacles x (3 + D)           the k nearest reconstructed obstacles (by
                                               clearance): mask, c_hat - p_i, r_hat,
                                               clearance |c_hat - p_i| - r_i - r_hat
boundary       1 + D                           r_W - r_i - |p_i - p_W|, p_W - p_i
=============  ==============================  =============================================

Empty slots are all zeros (mask 0). v_j is the sensed velocity for rigid bodies; the
kinematic unicycle's state has none, so there it is the finite difference of p_j over the
last control period (zero at reset, Assumption 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Block:
    name: str
    offset: int
    length: int
    slot_size: int

    @property
    def slots(self) -> int:
        return self.length // self.slot_size if self.slot_size else 0

    @property
    def slice(self) -> slice:
        return slice(self.offset, self.offset + self.length)


class ObservationLayout:
    """Named blocks of the observation vector (from the core, for a config and settings)."""

    def __init__(self, blocks: list[tuple[str, int, int, int]], spatial_dim: int):
        self.blocks = {name: Block(name, off, length, size) for name, off, length, size in blocks}
        self.spatial_dim = spatial_dim
        self.dim = sum(b.length for b in self.blocks.values())

    def __getitem__(self, name: str) -> Block:
        return self.blocks[name]

    def view(self, obs: np.ndarray, name: str) -> np.ndarray:
        """The block `name` of `obs` (..., dim) as (..., slots, slot_size)."""
        b = self.blocks[name]
        return obs[..., b.slice].reshape(*obs.shape[:-1], b.slots, b.slot_size)

    def mask_indices(self) -> np.ndarray:
        """Indices of the mask entries (first entry of each padded slot)."""
        idx: list[int] = []
        for name in ("neighbours", "agents", "obstacles"):
            b = self.blocks[name]
            idx.extend(range(b.offset, b.offset + b.length, b.slot_size))
        return np.asarray(idx, dtype=np.int64)

    def __repr__(self) -> str:
        parts = ", ".join(f"{b.name}[{b.offset}:{b.offset + b.length}]" for b in self.blocks.values())
        return f"ObservationLayout(dim={self.dim}: {parts})"
