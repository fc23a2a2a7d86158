"""Shared fixtures: small valid configs as dicts, and a helper that collects issues."""

from __future__ import annotations

import copy
import importlib.util
import math
from pathlib import Path
from types import ModuleType

import pytest

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "configs" / "scenarios"
SHIPPED = sorted(SCENARIOS.glob("*.json"))


def rigid_config() -> dict:
    """3 rigid bodies in a row (N = [[1], [0, 2], [1]] by R_i(0)), goals 3 m to -y, one obstacle."""
    agents = []
    for i, x in enumerate([0.0, 1.5, 3.0]):
        agents.append(
            {
                "name": f"a{i}",
                "radius": 0.5,
                "sensing_range": 2.0,
                "detection_range": 3.0,
                "dynamics": {"model": "rigid_body", "mass": 1.0},
                "input_bound": 10.0,
                "initial": [x, 0.0, 0.0, 0.0, 0.0, 0.0],
                "goal": [x, -3.0, 0.0, 0.0, 0.0, 0.0],
            }
        )
    return {
        "name": "row3",
        "workspace": {"center": [0.0, 0.0, 0.0], "radius": 10.0},
        "obstacles": [{"center": [0.0, 3.0, 0.0], "radius": 1.0}],
        "agents": agents,
        "epsilon": 0.01,
        "timing": {"control_period": 0.1, "substeps": 10},
        "episode": {"duration": 5.0},
    }


def unicycle_config() -> dict:
    """2 unicycles side by side driving 4 m along +x, nothing in the way."""
    agents = [
        {
            "name": f"u{i}",
            "radius": 0.5,
            "sensing_range": 2.0,
            "detection_range": 4.0,
            "dynamics": {"model": "unicycle"},
            "input_bound": 8.0 * math.sqrt(2.0),
            "initial": [-2.0, y, 0.0],
            "goal": [2.0, y, 0.0],
        }
        for i, y in enumerate([0.0, 1.2])
    ]
    return {
        "name": "pair",
        "workspace": {"center": [0.0, 0.5, 0.0], "radius": 6.0},
        "obstacles": [],
        "agents": agents,
        "timing": {"control_period": 0.1, "substeps": 10},
        "episode": {"duration": 8.0},
    }


@pytest.fixture
def rigid() -> dict:
    return copy.deepcopy(rigid_config())


@pytest.fixture
def unicycle() -> dict:
    return copy.deepcopy(unicycle_config())


def issues_of(cfg) -> list[tuple[str, str]]:
    """The (path, message) issues of an invalid config (fails if it is valid)."""
    import swarmpc

    with pytest.raises(swarmpc.ConfigError) as info:
        swarmpc.load_config(cfg)
    issues = info.value.issues
    assert issues, "a ConfigError must carry at least one issue"
    return [(str(p), str(m)) for p, m in issues]


def has_issue(issues, path: str, *words: str) -> bool:
    """True when some issue is at exactly `path` and its message contains every word."""
    return any(p == path and all(w.lower() in m.lower() for w in words) for p, m in issues)


def load_script(name: str) -> ModuleType:
    """scripts/NAME.py as a module (the scripts are not a package)."""
    spec = importlib.util.spec_from_file_location(name, REPO / "scripts" / f"{name}.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
