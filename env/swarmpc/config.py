"""Loading scenario configs: a file path, a dict, or an already validated Config.

Validation itself lives in the core (src/config/): the paper's Definition 1 at t = 0,
Definition 2 for the goals, Assumptions 2-3, types and ranges, all reported at once in
`ConfigError.issues` as (field path, message) pairs.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, Union

from ._core import Config, ConfigError

ConfigSource = Union[str, "os.PathLike[str]", Mapping[str, Any], Config]


def _config_error(message: str, issues: list[tuple[str, str]]) -> ConfigError:
    err = ConfigError(message)
    err.issues = issues
    return err


def _path(prefix: str, key: object) -> str:
    return f"{prefix}[{key}]" if isinstance(key, int) else (f"{prefix}.{key}" if prefix else str(key))


def _has_lone_surrogate(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return True
    return False


def not_utf8_message(path: Path, e: UnicodeDecodeError) -> str:
    """One line saying that `path` is not UTF-8 text, and where it first fails."""
    return f"{path} is not UTF-8 text (byte 0x{e.object[e.start]:02x} at offset {e.start}); configs are UTF-8 JSON"


def json_issues(value: Any, prefix: str = "") -> Iterator[tuple[str, str]]:
    """(field path, message) for every value JSON cannot carry faithfully: a non-finite
    float, an integer beyond the float range (no JSON reader holds it as a number), a
    string (or key) with a lone surrogate (not valid Unicode), or a value of a type that
    is not JSON (a numpy scalar, bytes, a set, ...)."""
    if value is None or isinstance(value, bool):
        return
    if isinstance(value, float):
        if not math.isfinite(value):
            yield (prefix, f"must be a finite number, got {value}")
    elif isinstance(value, int):
        if abs(value) > sys.float_info.max:
            yield (prefix, f"is an integer beyond the float range (about ±1.8e308), {len(str(abs(value)))} digits")
    elif isinstance(value, str):
        if _has_lone_surrogate(value):
            yield (prefix, f"is not valid Unicode (a lone surrogate): {value!r}")
    elif isinstance(value, Mapping):
        for k, v in value.items():
            if isinstance(k, str) and _has_lone_surrogate(k):
                yield (prefix, f"key {k!r} is not valid Unicode (a lone surrogate)")
            yield from json_issues(v, _path(prefix, k))
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            yield from json_issues(v, _path(prefix, i))
    else:
        yield (prefix, f"is not a JSON value (a {type(value).__name__}); use numbers, strings, lists and dicts")


def _shipped_or_path(source: str | os.PathLike[str]) -> Path:
    """`source` as a path, or the shipped scenario it names when it is a bare name and no
    such file exists (an unreadable path is reported by the caller, naming the path)."""
    path = Path(source)
    if isinstance(source, str) and not path.exists() and path.name == source and source not in ("", ".", ".."):
        from .scenarios import find_scenario

        try:
            return find_scenario(source)
        except FileNotFoundError:
            return path
    return path


def load_config(source: ConfigSource) -> Config:
    """Return a validated :class:`Config` or raise :class:`ConfigError`.

    ``source`` is a path to a JSON scenario file (``str`` or ``os.PathLike``), a dict in
    the same schema, or a ``Config`` (returned as is). A string is a path; when no such
    file exists and it is a bare name (no folder part, e.g. ``"paper_unicycle"`` or
    ``"rigid3d_swap4.json"``), the shipped scenario of that name
    (:func:`swarmpc.scenarios.find_scenario`). Use ``Config.from_json(text)`` for JSON
    text. Errors from a file name the file.

    Files must be UTF-8 JSON (anything else is a ``ConfigError``, not a
    ``UnicodeDecodeError``). A dict may hold only what JSON carries: finite numbers
    (NaN and inf are a ``ConfigError`` whose issues name each field, e.g.
    ``agents[0].radius``; so is an integer beyond the float range), valid Unicode strings
    (a lone surrogate likewise), lists, dicts, bools and None (a numpy scalar other than
    float64, bytes or a set likewise).
    """
    if isinstance(source, Config):
        return source
    if isinstance(source, Mapping):
        issues = list(json_issues(source))
        if issues:
            lines = "; ".join(f"{p}: {m}" if p else m for p, m in issues)
            raise _config_error(f"config dict has values JSON cannot hold: {lines}", issues)
        try:
            text = json.dumps(source, allow_nan=False)
        except (TypeError, ValueError) as e:
            raise _config_error(f"config dict is not JSON-serialisable: {e}", [("", str(e))]) from None
        return Config.from_json(text)
    if isinstance(source, (str, os.PathLike)):
        path = _shipped_or_path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            message = f"cannot read {path}: {e.strerror or e}"
            if isinstance(source, str) and Path(source).name == source and not path.exists():
                from .scenarios import available_scenarios

                message += f" (nor is it a shipped scenario: {', '.join(available_scenarios()) or 'none found'})"
            raise _config_error(message, [("", message)]) from None
        except UnicodeDecodeError as e:
            message = not_utf8_message(path, e)
            raise _config_error(message, [("", message)]) from None
        try:
            return Config.from_json(text)
        except ConfigError as e:
            issues = list(getattr(e, "issues", []) or [("", str(e))])
            raise _config_error(f"{path}: {e}", issues) from None
    raise TypeError(f"load_config expects a path, a dict or a Config, got {type(source).__name__}")
