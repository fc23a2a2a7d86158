"""Controller configs of the DNMPC by name, path or dict.

Controller names resolve, in order, against ``$SWARMPC_CONTROLLERS``, the package's
``data/controllers/`` (shipped in the wheel and present in a checkout: copies of
``configs/controllers/``) and the repository's ``configs/controllers/`` (next to an
editable install, or under the working directory): ``"paper"`` is ``paper_dnmpc.json``,
``"paper_dnmpc_authors_code"`` is that file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Union

from ._core import ConfigError
from .config import json_issues, not_utf8_message
from .scenarios import search_dirs

ControllerSource = Union[str, "os.PathLike[str]", Mapping[str, Any]]

#: Environment variable naming an extra folder of controller configs (searched first).
CONTROLLERS_ENV = "SWARMPC_CONTROLLERS"

DEFAULT_CONTROLLER = "paper"


def controller_dirs() -> list[Path]:
    """Folders searched for controller configs by name, in order (existing ones only)."""
    return search_dirs(CONTROLLERS_ENV, "controllers")


def available_controllers() -> list[str]:
    """Names accepted by :func:`resolve_controller` (file stems without ``_dnmpc``)."""
    names: set[str] = set()
    for d in controller_dirs():
        for p in d.glob("*.json"):
            names.add(p.stem[: -len("_dnmpc")] if p.stem.endswith("_dnmpc") else p.stem)
    return sorted(names)


def _controller_error(message: str, issues: list[tuple[str, str]] | None = None) -> ConfigError:
    err = ConfigError(message)
    err.issues = issues or [("controller", message)]
    return err


def _read(path: Path, label: str) -> tuple[str, str]:
    try:
        return path.read_text(encoding="utf-8"), label
    except OSError as e:
        raise _controller_error(f"cannot read controller config {path}: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise _controller_error(not_utf8_message(path, e)) from None


def resolve_controller(controller: ControllerSource = DEFAULT_CONTROLLER) -> tuple[str, str]:
    """``(json_text, label)`` of a controller config given by name, path or dict.

    A dict is serialised as is; a path (``os.PathLike``, or a string that ends in
    ``.json`` or names an existing file) is read; any other string is a name looked up
    as ``<name>_dnmpc.json`` and then ``<name>.json`` in :func:`controller_dirs`.
    Raises :class:`ConfigError` (field ``controller``) when nothing matches, when a file
    is not UTF-8 text, or when a dict holds a value JSON cannot hold (NaN, inf, a lone
    surrogate, a numpy scalar, ...; issues named ``controller.<field path>``); the config's content is validated by the core when it
    is used.
    """
    if isinstance(controller, Mapping):
        issues = [(f"controller.{p}" if p else "controller", m) for p, m in json_issues(controller)]
        if issues:
            lines = "; ".join(f"{p}: {m}" for p, m in issues)
            raise _controller_error(f"controller dict has values JSON cannot hold: {lines}", issues)
        try:
            text = json.dumps(controller, allow_nan=False)
        except (TypeError, ValueError) as e:
            raise _controller_error(f"controller dict is not JSON-serialisable: {e}") from None
        return text, str(controller.get("name", "<dict>"))
    if isinstance(controller, os.PathLike) or (
        isinstance(controller, str) and (controller.endswith(".json") or Path(controller).is_file())
    ):
        path = Path(controller)
        return _read(path, str(path))
    if not isinstance(controller, str):
        raise TypeError(f"controller must be a name, a path or a dict, got {type(controller).__name__}")
    dirs = controller_dirs()
    for d in dirs:
        for stem in (f"{controller}_dnmpc", controller):
            path = d / f"{stem}.json"
            if path.is_file():
                return _read(path, controller)
    where = ", ".join(str(d) for d in dirs) or "no folder found"
    raise _controller_error(
        f"unknown controller {controller!r}: no {controller}_dnmpc.json or {controller}.json in {where}; "
        f"known names: {', '.join(available_controllers()) or 'none'} "
        f"(set ${CONTROLLERS_ENV} to a folder of controller configs, or pass a path or a dict)"
    )


__all__ = [
    "CONTROLLERS_ENV",
    "DEFAULT_CONTROLLER",
    "ControllerSource",
    "available_controllers",
    "controller_dirs",
    "resolve_controller",
]
