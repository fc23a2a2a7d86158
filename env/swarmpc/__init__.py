"""swarmpc: multi-agent navigation among spherical obstacles with exact safety metrics.

The compiled core (`swarmpc._core`, Rust: Rapier physics, exact margins, DNMPC) does the
work; this package adds config loading, the scenario generator, reference policies,
plotting and the `swarmpc` command line; `swarmpc.certificate` and `swarmpc.runs` wrap the
DNMPC (certify, closed-loop runs; `swarmpc.mpc` gathers them) and `swarmpc.figures` draws
the paper's section 5 figures; `swarmpc.evaluate` (`swarmpc.evaluation`) compares policies
on suites of scenarios and seeds.

>>> import swarmpc
>>> cfg = swarmpc.load_config("configs/scenarios/paper_unicycle.json")  # doctest: +SKIP
>>> world = swarmpc.World(cfg)                                            # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any

from . import scenarios
from ._core import (
    ActionError,
    BusyError,
    Config,
    ConfigError,
    InternalError,
    NumericalError,
    SolverError,
    StateError,
    SwarmpcError,
    World,
)
from .certificate import certify
from .config import load_config
from .runs import RunResult, run_dnmpc, run_policy


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("swarmpc")
    except PackageNotFoundError:  # imported from a build tree, not an installed distribution
        return "0+unknown"


__version__ = _version()

__all__ = [
    "ActionError",
    "BusyError",
    "Config",
    "ConfigError",
    "InternalError",
    "NumericalError",
    "RunResult",
    "SolverError",
    "StateError",
    "SwarmpcError",
    "VectorEnv",
    "World",
    "__version__",
    "certify",
    "evaluate",
    "load_config",
    "navigation_v0",
    "run_dnmpc",
    "run_policy",
    "scenarios",
]


def __getattr__(name: str) -> Any:
    # The RL front (PettingZoo, Gymnasium) is imported on first use, not with the package.
    if name == "evaluate":
        # The evaluation harness (swarmpc.evaluation) is imported on first use too.
        from .evaluation import evaluate

        return evaluate
    if name == "VectorEnv":
        from .vector import VectorEnv

        return VectorEnv
    if name == "navigation_v0":
        import importlib

        return importlib.import_module(".navigation_v0", __name__)
    raise AttributeError(f"module 'swarmpc' has no attribute {name!r}")


def _register_gymnasium() -> None:
    """`gymnasium.make("swarmpc/Navigation-v0")`: the centralised single-agent view."""
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        return
    if "swarmpc/Navigation-v0" not in gymnasium.registry:
        gymnasium.register(id="swarmpc/Navigation-v0", entry_point="swarmpc.gym_env:NavigationGymEnv")


_register_gymnasium()
