"""Loading scenario configs: a file path, a dict, or an already validated Config.

Validation itself lives in the core (src/config/): the paper's Definition 1 at t = 0,
Definition 2 for the goals, Assumptions 2-3, types and ranges, all reported at once in
`ConfigError.issues` as (field path, message) pairs.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Union

from ._core import Config, ConfigError

ConfigSource = Union[str, "os.PathLike[str]", Mapping[str, Any], Config]


def _config_error(message: str, issues: list[tuple[str, str]]) -> ConfigError:
    err = ConfigError(message)
    err.issues = issues
    return err


def load_config(source: ConfigSource) -> Config:
    """Return a validated :class:`Config` or raise :class:`ConfigError`.

    ``source`` is a path to a JSON scenario file (``str`` or ``os.PathLike``), a dict in
    the same schema, or a ``Config`` (returned as is). A string is always a path; use
    ``Config.from_json(text)`` for JSON text. Errors from a file name the file.
    """
    if isinstance(source, Config):
        return source
    if isinstance(source, Mapping):
        try:
            text = json.dumps(source, allow_nan=False)
        except (TypeError, ValueError) as e:
            raise _config_error(f"config dict is not JSON-serialisable: {e}", [("", str(e))]) from None
        return Config.from_json(text)
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            message = f"cannot read {path}: {e.strerror or e}"
            raise _config_error(message, [("", message)]) from None
        try:
            return Config.from_json(text)
        except ConfigError as e:
            issues = list(getattr(e, "issues", []) or [("", str(e))])
            raise _config_error(f"{path}: {e}", issues) from None
    raise TypeError(f"load_config expects a path, a dict or a Config, got {type(source).__name__}")
