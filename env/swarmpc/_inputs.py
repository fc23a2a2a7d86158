"""Checks of the inputs that the Python wrappers hand to the core: actions and seeds.

Accepted actions are real numeric arrays or array-likes: numpy float and integer dtypes,
Python floats and ints, and lists or tuples of them. Bool arrays are rejected (a truth
value is not a force or a velocity), as are complex, string, bytes, object, datetime64
and timedelta64 arrays and anything numpy cannot turn into one real numeric array; each
raises `ActionError` before anything is stepped.

Seeds are non-negative integers below 2**64 (the core's unsigned 64-bit seeds); anything
else raises `ValueError` (a negative or too large integer) or `TypeError` (not an integer).
"""

from __future__ import annotations

import operator
from typing import Any

import numpy as np
import numpy.typing as npt

from ._core import ActionError

#: numpy dtype kinds accepted as actions: float, signed and unsigned integer.
NUMERIC_KINDS = "fiu"
_KIND_NAMES = {
    "b": "bool",
    "c": "complex",
    "U": "string",
    "S": "bytes",
    "O": "object",
    "M": "datetime64",
    "m": "timedelta64",
    "V": "structured",
}
SEED_LIMIT = 2**64


def _describe(x: Any) -> str:
    text = repr(x)
    return text if len(text) <= 40 else text[:37] + "..."


def numeric_array(x: Any, what: str) -> npt.NDArray[Any]:
    """`x` as a real numeric (float or integer) ndarray, or `ActionError` naming `what`."""
    if isinstance(x, np.ndarray) and x.dtype.kind in NUMERIC_KINDS:
        return x
    if isinstance(x, (str, bytes)):
        raise ActionError(f"{what} must be real numbers, got {type(x).__name__} {_describe(x)}")
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError) as e:
        raise ActionError(f"{what} must be a real numeric array, got {type(x).__name__}: {e}") from None
    if arr.dtype.kind not in NUMERIC_KINDS:
        kind = _KIND_NAMES.get(arr.dtype.kind, str(arr.dtype))
        raise ActionError(
            f"{what} must be real numbers (float or integer), got {kind} values (dtype {arr.dtype}) from {_describe(x)}"
        )
    return arr


def check_agent_action(action: Any, agent: str, n_input: int) -> None:
    """The rules of the core for one agent's action, checked up front: None (zero input),
    or real numbers, finite, `n_input` of them (extra axes of length 1 are fine; a single
    number is not spread over several inputs). Raises `ActionError` naming `agent`."""
    if action is None:
        return
    what = f"the action of {agent!r}"
    arr = numeric_array(action, what)
    if not (arr.size == n_input and sum(k != 1 for k in arr.shape) <= 1):
        raise ActionError(f"{what} must have shape ({n_input},), got {arr.shape}")
    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise ActionError(f"{what} must be finite, got {_describe(action)}")


def check_seed(seed: Any, what: str = "seed") -> int | None:
    """None, or `seed` as an int in 0 .. 2**64 - 1; `ValueError` / `TypeError` otherwise."""
    if seed is None:
        return None
    try:
        s = operator.index(seed)
    except TypeError:
        raise TypeError(f"{what} must be a non-negative integer or None, got {type(seed).__name__}") from None
    if not 0 <= s < SEED_LIMIT:
        raise ValueError(f"{what} must be a non-negative integer below 2**64, got {s}")
    return s
