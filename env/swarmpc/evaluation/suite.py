"""Evaluation suites: the JSON schema, its validation (every problem reported at once as
a `ConfigError` with its field path), and the suite's scenarios as typed entries.

A suite is a JSON object::

    {
      "name": "smoke",                       # required, a non-empty string
      "description": "...",                  # optional
      "episode": {"duration": 3.0},          # optional: {"duration": s} or {"steps": n};
                                             #   default each scenario's own length
      "example": "paper_short",              # optional: the scenario whose first seed is
                                             #   drawn per policy (default: the first one)
      "scenarios": [                         # required, non-empty
        {"id": "paper_short",                # required, unique: [A-Za-z0-9_.-]+
         "file": "paper_unicycle",           # a shipped scenario name or a path, or
         "generate": {...},                  #   generator settings (exactly one of both)
         "controller": "paper",              # DNMPC controller for this scenario: a name
                                             #   or path, or {"base": name, "patch": {...}}
                                             #   (a JSON merge patch); default: the shipped
                                             #   controller suited to the scenario
                                             #   (`swarmpc.controllers.default_controller`;
                                             #   generated: "unicycle" or "rigid_body")
         "episode": {"steps": 20},           # optional override of the suite's episode
         "perturb": {...}}                   # optional perturbations, see below
      ]
    }

``generate``: ``{"model": "unicycle"|"rigid_body", "agents": n >= 2, "obstacles": k >= 0,
"obstacles_on_paths": m >= 0, "path_obstacle_radius": [lo, hi], "ranges": {...}}``;
``ranges`` are the keyword ranges of `swarmpc.scenarios.random_scenario` (except
``model``); ``obstacles_on_paths`` obstacles are placed on the agents' straight
start→goal segments (see `swarmpc.evaluation.instances`).

``perturb`` (every field optional; draws are per seed): ``disturbance_bound`` w̄ [m/s²]
as a number or ``{"certified": k}`` (k × the certified largest admissible w̄ of the
scenario's controller, `swarmpc.certify`); ``disturbance_phase`` [rad] or ``"random"``;
``start_shift`` / ``goal_shift`` r [m] (each agent's start / goal moved uniformly within a
ball of radius r, a disc for planar models); ``initial_heading`` a [rad] (each agent's
initial heading offset uniformly in [−a, a]); ``obstacle_radius_scale`` s or [lo, hi]
(every obstacle radius times s, or times a factor drawn per obstacle); ``max_tries``
(draws until the instance passes the core's validation, default 100).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._core import ConfigError
from ..config import _config_error, load_config, not_utf8_message
from ..controllers import default_controller, resolve_controller
from ..scenarios import RANGE_KEYS

SuiteSource = str | os.PathLike[str] | Mapping[str, Any]

#: Fields of a suite, a scenario entry, its ``generate`` and ``perturb`` objects.
SUITE_KEYS = ("name", "description", "episode", "example", "scenarios")
SCENARIO_KEYS = ("id", "file", "generate", "controller", "episode", "perturb", "description")
GENERATE_KEYS = ("model", "agents", "obstacles", "obstacles_on_paths", "path_obstacle_radius", "ranges")
PERTURB_KEYS = (
    "disturbance_bound",
    "disturbance_phase",
    "start_shift",
    "goal_shift",
    "initial_heading",
    "obstacle_radius_scale",
    "max_tries",
)
EPISODE_KEYS = ("duration", "steps")
#: The controller of a generated scenario without one, by model (10 steps of h = 0.1 s,
#: any agent count; `swarmpc.controllers.default_controller`).
DEFAULT_CONTROLLERS: dict[str, Any] = {"unicycle": "unicycle", "rigid_body": "rigid_body"}
_ID = re.compile(r"^[A-Za-z0-9_.-]+$")


@dataclass(frozen=True)
class ScenarioEntry:
    """One scenario of a suite, validated. ``base`` is the scenario dict of a file entry
    (None for a generated one); ``certified_bound`` the certified w̄ when ``perturb``
    asks for a multiple of it."""

    id: str
    index: int
    controller: str | dict[str, Any]
    controller_label: str
    model: str
    episode: dict[str, float]
    perturb: dict[str, Any]
    base: dict[str, Any] | None = None
    source: str | None = None
    generate: dict[str, Any] | None = None
    certified_bound: float | None = None


@dataclass(frozen=True)
class Suite:
    """A validated suite; ``hash`` identifies its content (the scenarios' resolved files
    and certified bounds included), so results of another suite are never mixed in."""

    name: str
    description: str
    scenarios: list[ScenarioEntry]
    example: str
    document: dict[str, Any] = field(repr=False)
    hash: str = ""

    def scenario(self, scenario_id: str) -> ScenarioEntry:
        for s in self.scenarios:
            if s.id == scenario_id:
                return s
        raise KeyError(scenario_id)


def suite_dirs() -> list[Path]:
    """Folders searched for suites by name: the package's ``data/suites/`` (when a wheel
    ships one), the repository's ``configs/suites/`` (next to an editable install), and
    ``configs/suites/`` under the working directory."""
    return _dirs("suites")


def scenario_dirs() -> list[Path]:
    """Folders searched for scenario files by name (as :func:`suite_dirs`, ``scenarios/``)."""
    return _dirs("scenarios")


def _dirs(kind: str) -> list[Path]:
    here = Path(__file__).resolve().parent.parent  # the package, env/swarmpc
    out: list[Path] = []
    for c in (here / "data" / kind, here.parents[1] / "configs" / kind, Path.cwd() / "configs" / kind):
        if c.is_dir() and c.resolve() not in out:
            out.append(c.resolve())
    return out


def _read_json(path: Path, field_path: str) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise _config_error(f"cannot read {path}: {e.strerror or e}", [(field_path, f"cannot read {path}")]) from None
    except UnicodeDecodeError as e:
        msg = not_utf8_message(path, e)
        raise _config_error(msg, [(field_path, msg)]) from None
    except json.JSONDecodeError as e:
        msg = f"{path} is not valid JSON: {e.msg} at line {e.lineno}, column {e.colno}"
        raise _config_error(msg, [(field_path, msg)]) from None


def resolve_path(name: str, dirs: list[Path]) -> Path | None:
    """A path (an existing file, or a string ending in .json) or a name looked up as
    ``<name>.json`` in ``dirs``; None when nothing matches."""
    p = Path(name)
    if p.is_file():
        return p
    if name.endswith(".json") and not p.is_absolute():
        for d in dirs:
            if (d / p.name).is_file() and p.parent == Path("."):
                return d / p.name
        return None
    for d in dirs:
        if (d / f"{name}.json").is_file():
            return d / f"{name}.json"
    return None


class _Issues:
    def __init__(self) -> None:
        self.items: list[tuple[str, str]] = []

    def add(self, path: str, message: str) -> None:
        self.items.append((path, message))

    def unknown(self, obj: Mapping[str, Any], allowed: tuple[str, ...], path: str) -> None:
        for k in obj:
            if k not in allowed:
                self.add(f"{path}.{k}" if path else str(k), f"unknown field; expected one of: {', '.join(allowed)}")


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(float(x))


def _check_nonneg(issues: _Issues, path: str, x: Any) -> None:
    if not _number(x) or float(x) < 0:
        issues.add(path, f"must be a finite number >= 0, got {x!r}")


def _episode(issues: _Issues, obj: Any, path: str) -> dict[str, float]:
    if obj is None:
        return {}
    if not isinstance(obj, Mapping):
        issues.add(path, f"must be an object {{'duration': s}} or {{'steps': n}}, got {obj!r}")
        return {}
    issues.unknown(obj, EPISODE_KEYS, path)
    if "duration" in obj and "steps" in obj:
        issues.add(path, "give either duration or steps, not both")
    out: dict[str, float] = {}
    if "duration" in obj:
        if not _number(obj["duration"]) or float(obj["duration"]) <= 0:
            issues.add(f"{path}.duration", f"must be a number > 0 [s], got {obj['duration']!r}")
        else:
            out["duration"] = float(obj["duration"])
    if "steps" in obj:
        s = obj["steps"]
        if isinstance(s, bool) or not isinstance(s, int) or s < 1:
            issues.add(f"{path}.steps", f"must be an integer >= 1, got {s!r}")
        else:
            out["steps"] = int(s)
    return out


def _perturb(issues: _Issues, obj: Any, path: str) -> dict[str, Any]:
    if obj is None:
        return {}
    if not isinstance(obj, Mapping):
        issues.add(path, f"must be an object, got {obj!r}")
        return {}
    issues.unknown(obj, PERTURB_KEYS, path)
    out = dict(obj)
    if "disturbance_bound" in obj:
        v = obj["disturbance_bound"]
        if isinstance(v, Mapping):
            issues.unknown(v, ("certified",), f"{path}.disturbance_bound")
            if "certified" not in v:
                issues.add(f"{path}.disturbance_bound", "an object must be {'certified': k}")
            else:
                _check_nonneg(issues, f"{path}.disturbance_bound.certified", v["certified"])
        else:
            _check_nonneg(issues, f"{path}.disturbance_bound", v)
    if "disturbance_phase" in obj and obj["disturbance_phase"] != "random" and not _number(obj["disturbance_phase"]):
        issues.add(f"{path}.disturbance_phase", f"must be a number [rad] or 'random', got {obj['disturbance_phase']!r}")
    for key in ("start_shift", "goal_shift", "initial_heading"):
        if key in obj:
            _check_nonneg(issues, f"{path}.{key}", obj[key])
    if "obstacle_radius_scale" in obj:
        v = obj["obstacle_radius_scale"]
        ok = (_number(v) and float(v) > 0) or (
            isinstance(v, list) and len(v) == 2 and all(_number(x) and float(x) > 0 for x in v) and v[0] <= v[1]
        )
        if not ok:
            issues.add(
                f"{path}.obstacle_radius_scale", f"must be a number > 0 or [lo, hi] with 0 < lo <= hi, got {v!r}"
            )
    if "max_tries" in obj:
        m = obj["max_tries"]
        if isinstance(m, bool) or not isinstance(m, int) or m < 1:
            issues.add(f"{path}.max_tries", f"must be an integer >= 1, got {m!r}")
    return out


def _generate(issues: _Issues, obj: Any, path: str) -> dict[str, Any] | None:
    if not isinstance(obj, Mapping):
        issues.add(path, f"must be an object, got {obj!r}")
        return None
    issues.unknown(obj, GENERATE_KEYS, path)
    out = dict(obj)
    model = obj.get("model", "rigid_body")
    if model not in DEFAULT_CONTROLLERS:
        issues.add(f"{path}.model", f"must be 'unicycle' or 'rigid_body', got {model!r}")
    out["model"] = model
    for key, lo in (("agents", 2), ("obstacles", 0), ("obstacles_on_paths", 0)):
        v = obj.get(key, 0 if lo == 0 else None)
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            issues.add(f"{path}.{key}", f"must be an integer >= {lo}, got {v!r}")
        out[key] = v
    pr = obj.get("path_obstacle_radius", [0.4, 0.8])
    if not (isinstance(pr, list) and len(pr) == 2 and all(_number(x) and float(x) > 0 for x in pr) and pr[0] <= pr[1]):
        issues.add(f"{path}.path_obstacle_radius", f"must be [lo, hi] with 0 < lo <= hi [m], got {pr!r}")
    out["path_obstacle_radius"] = pr
    ranges = obj.get("ranges", {})
    if not isinstance(ranges, Mapping):
        issues.add(f"{path}.ranges", f"must be an object, got {ranges!r}")
        ranges = {}
    for k in ranges:
        if k not in RANGE_KEYS or k == "model":
            allowed = ", ".join(k2 for k2 in RANGE_KEYS if k2 != "model")
            issues.add(f"{path}.ranges.{k}", f"unknown range; expected one of: {allowed} (the model is generate.model)")
    out["ranges"] = dict(ranges)
    return out


def load_suite(source: SuiteSource) -> Suite:
    """A validated :class:`Suite` from a name (``configs/suites/<name>.json``), a path, or
    a dict. Raises `ConfigError` listing every problem with its field path (a scenario
    file that does not validate reports its issues under ``scenarios[i].file``)."""
    if isinstance(source, Mapping):
        doc: Any = copy.deepcopy(dict(source))
        where = "suite"
    else:
        given = os.fspath(source)
        path = resolve_path(given, suite_dirs())
        if path is None:
            known = sorted({p.stem for d in suite_dirs() for p in d.glob("*.json")})
            msg = f"unknown suite {given!r}: no such file and no {given}.json in configs/suites (known: {', '.join(known) or 'none'})"
            raise _config_error(msg, [("suite", msg)])
        doc = _read_json(path, "suite")
        where = str(path)
    issues = _Issues()
    if not isinstance(doc, Mapping):
        raise _config_error(f"{where}: a suite must be a JSON object", [("", "must be a JSON object")])
    issues.unknown(doc, SUITE_KEYS, "")
    name = doc.get("name")
    if not isinstance(name, str) or not name:
        issues.add("name", f"must be a non-empty string, got {name!r}")
    suite_episode = _episode(issues, doc.get("episode"), "episode")
    raw = doc.get("scenarios")
    entries: list[ScenarioEntry] = []
    resolved: list[Any] = []
    if not isinstance(raw, list) or not raw:
        issues.add("scenarios", "must be a non-empty list of scenario objects")
        raw = []
    seen: set[str] = set()
    for i, s in enumerate(raw):
        entry, res = _entry(issues, s, i, suite_episode, seen)
        if entry is not None:
            entries.append(entry)
            resolved.append(res)
    example = doc.get("example", entries[0].id if entries else "")
    if "example" in doc and example not in seen:
        issues.add("example", f"must be the id of one of the scenarios, got {example!r}")
    if issues.items:
        lines = "; ".join(f"{p}: {m}" if p else m for p, m in issues.items)
        raise _config_error(f"{where}: invalid suite, {lines}", issues.items)
    canon = {"name": name, "episode": suite_episode, "scenarios": resolved}
    digest = hashlib.sha256(json.dumps(canon, sort_keys=True, allow_nan=False).encode()).hexdigest()[:16]
    return Suite(
        name=str(name),
        description=str(doc.get("description", "")),
        scenarios=entries,
        example=str(example),
        document=dict(doc),
        hash=digest,
    )


def _entry(
    issues: _Issues, s: Any, i: int, suite_episode: dict[str, float], seen: set[str]
) -> tuple[ScenarioEntry | None, Any]:
    p = f"scenarios[{i}]"
    if not isinstance(s, Mapping):
        issues.add(p, f"must be an object, got {s!r}")
        return None, None
    issues.unknown(s, SCENARIO_KEYS, p)
    sid = s.get("id")
    if not isinstance(sid, str) or not _ID.match(sid):
        issues.add(f"{p}.id", f"must be a string of letters, digits, '_', '.', '-', got {sid!r}")
        sid = f"#{i}"
    elif sid in seen:
        issues.add(f"{p}.id", f"{sid!r} is used by another scenario")
    seen.add(sid)
    episode = {**suite_episode, **_episode(issues, s.get("episode"), f"{p}.episode")}
    if "episode" in s and "steps" in episode and "duration" in episode:
        # A scenario's own setting replaces the suite's of the other kind.
        own = s["episode"]
        episode = {k: v for k, v in episode.items() if k in own}
    perturb = _perturb(issues, s.get("perturb"), f"{p}.perturb")
    has_file, has_gen = "file" in s, "generate" in s
    if has_file == has_gen:
        issues.add(p, "give exactly one of 'file' (a scenario name or path) and 'generate' (generator settings)")
        return None, None
    base = source = generate = None
    if has_file:
        if not isinstance(s["file"], str) or not s["file"]:
            issues.add(f"{p}.file", f"must be a scenario name or path, got {s['file']!r}")
            return None, None
        path = resolve_path(s["file"], scenario_dirs())
        if path is None:
            issues.add(f"{p}.file", f"no scenario file {s['file']!r} (a path, or a name in configs/scenarios)")
            return None, None
        try:
            base = _read_json(path, f"{p}.file")
            base_cfg = load_config(base)
            model: str = base_cfg.model
            default = default_controller(base_cfg)
        except ConfigError as e:
            for q, m in getattr(e, "issues", None) or [("", str(e))]:
                issues.add(f"{p}.file" + (f" ({path}) {q}" if q else f" ({path})"), m)
            return None, None
        source = str(path)
    else:
        generate = _generate(issues, s["generate"], f"{p}.generate")
        if generate is None:
            return None, None
        model = str(generate["model"])
        default = DEFAULT_CONTROLLERS.get(model, "unicycle")
    controller, label, controller_json = _controller(issues, s.get("controller", default), p)
    if controller is None:
        return None, None
    certified = None
    wb = perturb.get("disturbance_bound")
    if isinstance(wb, Mapping) and base is not None:
        certified = _certified_bound(issues, base, controller, f"{p}.perturb.disturbance_bound")
    elif isinstance(wb, Mapping):
        issues.add(f"{p}.perturb.disturbance_bound", "{'certified': k} needs a 'file' scenario (one certificate)")
    entry = ScenarioEntry(
        id=sid,
        index=i,
        controller=controller,
        controller_label=label,
        model=model,
        episode=episode,
        perturb=perturb,
        base=base,
        source=source,
        generate=generate,
        certified_bound=certified,
    )
    resolved = {
        "id": sid,
        "base": base,
        "generate": generate,
        "controller": controller_json,
        "episode": episode,
        "perturb": perturb,
        "certified_bound": certified,
    }
    return entry, resolved


def merge_patch(target: Any, patch: Any) -> Any:
    """``patch`` applied to ``target`` as a JSON merge patch (RFC 7386): objects merge
    key by key, ``null`` removes a key, anything else replaces."""
    if not isinstance(patch, Mapping):
        return copy.deepcopy(patch)
    out = dict(target) if isinstance(target, Mapping) else {}
    for k, v in patch.items():
        if v is None:
            out.pop(k, None)
        else:
            out[k] = merge_patch(out.get(k), v)
    return out


def _controller(issues: _Issues, value: Any, p: str) -> tuple[str | dict[str, Any] | None, str, str]:
    """(what the policy gets, its label, its JSON text) of a scenario's ``controller``:
    a name or path, or ``{"base": name or path, "patch": {...}}`` (a JSON merge patch on
    the base's document); checked by the core's controller reader."""
    from .. import _core

    path = f"{p}.controller"
    try:
        if isinstance(value, str) and value:
            text, label = resolve_controller(value)
            out: str | dict[str, Any] = value
        elif isinstance(value, Mapping):
            issues.unknown(value, ("base", "patch"), path)
            base, patch = value.get("base"), value.get("patch", {})
            if not isinstance(base, str) or not isinstance(patch, Mapping):
                issues.add(path, "must be {'base': a controller name or path, 'patch': {...}}")
                return None, "", ""
            base_text, base_label = resolve_controller(base)
            out = merge_patch(json.loads(base_text), patch)
            text, label = json.dumps(out, sort_keys=True), f"{base_label} (patched)"
        else:
            issues.add(path, f"must be a controller name or path, or {{'base': ..., 'patch': ...}}, got {value!r}")
            return None, "", ""
        _core.controller_settings(text)
    except ConfigError as e:
        for q, m in getattr(e, "issues", None) or [("", str(e))]:
            issues.add(path if not q or q == "controller" else f"{path}.{q}", m)
        return None, "", ""
    return out, label, text


def _certified_bound(issues: _Issues, base: dict[str, Any], controller: Any, path: str) -> float | None:
    """The smallest over agents of the largest w̄ admissible by Theorem condition 3."""
    from ..certificate import certify

    try:
        cert = certify(base, controller)
    except ConfigError as e:
        issues.add(path, f"the certificate of controller {controller!r} failed: {e}")
        return None
    values = [a.get("largest_admissible_disturbance") for a in cert.get("agents", [])]
    values = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not values:
        issues.add(path, f"controller {controller!r} certifies no admissible w̄ for this scenario")
        return None
    return min(values)


__all__ = ["ScenarioEntry", "Suite", "load_suite", "resolve_path", "scenario_dirs", "suite_dirs"]
