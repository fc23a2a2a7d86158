"""Run data as standard JSON (numpy arrays to lists, nan/inf to null)."""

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
