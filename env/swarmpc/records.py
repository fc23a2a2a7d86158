"""Recording closed-loop runs and writing them as standard JSON."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np


def to_jsonable(obj: Any) -> Any:
    """numpy arrays and scalars to lists and Python numbers; nan/inf to None.

    Standard JSON has no nan/inf; a margin that is undefined (no neighbour, no obstacle)
    is written as null.
    """
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(path: str | Path, obj: Any) -> Path:
    path = Path(path)
    path.write_text(json.dumps(to_jsonable(obj), allow_nan=False, indent=1) + "\n", encoding="utf-8")
    return path


class TrajectoryRecorder:
    """Times, positions, states and actions of one episode, sampled at control steps.

    ``times``/``positions``/``states`` have T + 1 entries (t = 0 included);
    ``actions`` (requested) and ``applied`` (after projection onto ‖u‖ <= u_bar) have T.
    """

    def __init__(self, world: Any) -> None:
        self.agent_names = list(world.config.agent_names)
        self.times: list[float] = [float(world.time)]
        self.positions: list[np.ndarray] = [np.array(world.positions, dtype=np.float64)]
        self.states: list[np.ndarray] = [np.array(world.states, dtype=np.float64)]
        self.actions: list[np.ndarray] = []
        self.applied: list[np.ndarray] = []
        self.saturated: list[np.ndarray] = []

    def record(self, world: Any, actions: np.ndarray, info: Mapping[str, Any]) -> None:
        self.times.append(float(info.get("time", world.time)))
        self.positions.append(np.array(world.positions, dtype=np.float64))
        self.states.append(np.array(world.states, dtype=np.float64))
        self.actions.append(np.array(actions, dtype=np.float64))
        self.applied.append(np.array(info["applied"], dtype=np.float64))
        self.saturated.append(np.array(info["saturated"], dtype=bool))

    def positions_array(self) -> np.ndarray:
        return np.stack(self.positions)

    def to_dict(self, **meta: Any) -> dict[str, Any]:
        return {
            **meta,
            "agents": self.agent_names,
            "times": self.times,
            "positions": self.positions,
            "states": self.states,
            "actions": self.actions,
            "applied": self.applied,
            "saturated": self.saturated,
        }
