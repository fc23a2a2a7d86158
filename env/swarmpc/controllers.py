"""Controller configs of the DNMPC by name, path or dict.

Controller names resolve, in order, against ``$SWARMPC_CONTROLLERS``, the package's
``data/controllers/`` (shipped in the wheel and present in a checkout: copies of
``configs/controllers/``) and the repository's ``configs/controllers/`` (next to an
editable install, or under the working directory): ``"paper"`` is ``paper_dnmpc.json``,
``"paper_dnmpc_authors_code"`` is that file.

``"auto"`` (the default everywhere a controller is taken) picks the shipped controller
that suits the scenario, by :func:`default_controller`: the paper's for the paper's
scenario, one per model for every other scenario of any agent count.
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

#: The controller name that stands for "the shipped controller suited to the scenario"
#: (:func:`default_controller`).
DEFAULT_CONTROLLER = "auto"

#: The name and agent count of the paper's section 5 scenario (configs/scenarios/
#: paper_unicycle.json), whose controller is ``paper`` (its ``flow.order`` names 3 agents).
PAPER_SCENARIO = ("paper_unicycle", 3)


def default_controller(config: Any) -> str:
    """The shipped controller for a scenario when none is named (``"auto"``):

    - ``paper`` for the paper's scenario: a unicycle scenario named ``paper_unicycle`` with
      3 agents (the shipped file and the evaluation suites' perturbations of it);
    - ``unicycle`` for every other unicycle scenario (any agent count, index order,
      Ω inside the default goal tolerance);
    - ``rigid3d`` for rigid bodies at h <= 0.05 s and ``rigid_body`` otherwise: both
      have a horizon of 10 steps (0.5 s at h = 0.05 s, 1 s at h = 0.1 s).

    ``config`` is a `Config` or anything `swarmpc.load_config` takes.
    """
    from .config import load_config

    cfg = load_config(config)
    if cfg.model == "unicycle":
        return "paper" if (cfg.name, cfg.n_agents) == PAPER_SCENARIO else "unicycle"
    return "rigid3d" if cfg.control_period <= 0.05 + 1e-12 else "rigid_body"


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


def _is_file(path: Path) -> bool:
    """Whether `path` names a file; False where the name cannot be one at all (too long
    for the file system, or holding a NUL), so that such a string is reported as an
    unknown controller rather than as an OSError."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def resolve_controller(controller: ControllerSource = DEFAULT_CONTROLLER, config: Any = None) -> tuple[str, str]:
    """``(json_text, label)`` of a controller config given by name, path or dict.

    ``"auto"`` is :func:`default_controller` of ``config`` (required then; the label is
    the chosen name).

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
        isinstance(controller, str) and (controller.endswith(".json") or _is_file(Path(controller)))
    ):
        path = Path(controller)
        return _read(path, str(path))
    if not isinstance(controller, str):
        raise TypeError(f"controller must be a name, a path or a dict, got {type(controller).__name__}")
    if controller == DEFAULT_CONTROLLER:
        if config is None:
            raise _controller_error(
                f"controller {DEFAULT_CONTROLLER!r} is chosen by the scenario: pass the scenario (config=...) "
                "or name a controller"
            )
        controller = default_controller(config)
    dirs = controller_dirs()
    for d in dirs:
        for stem in (f"{controller}_dnmpc", controller):
            path = d / f"{stem}.json"
            if _is_file(path):
                return _read(path, controller)
    where = ", ".join(str(d) for d in dirs) or "no folder found"
    # a long "name" (JSON text passed as a string, say) is shown by its start only
    name = controller if len(controller) <= 60 else controller[:57] + "..."
    raise _controller_error(
        f"unknown controller {name!r}: no {name}_dnmpc.json or {name}.json in {where}; "
        f"known names: {', '.join(available_controllers()) or 'none'} "
        f"(set ${CONTROLLERS_ENV} to a folder of controller configs, or pass a path or a dict)"
    )


__all__ = [
    "CONTROLLERS_ENV",
    "DEFAULT_CONTROLLER",
    "PAPER_SCENARIO",
    "ControllerSource",
    "available_controllers",
    "controller_dirs",
    "default_controller",
    "resolve_controller",
]
