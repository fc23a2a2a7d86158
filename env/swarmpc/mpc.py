"""The paper's decentralized NMPC (DNMPC) from Python, in one namespace: controller
configs (`swarmpc.controllers`), the theory certificate (`swarmpc.certificate`),
closed-loop runs (`swarmpc.runs`) and their output files (`swarmpc.runlog`).

The controller itself lives in the Rust core (src/mpc/), the closed loop and the run
summary too (src/rollout/).

>>> import swarmpc
>>> cfg = swarmpc.load_config("configs/scenarios/paper_unicycle.json")   # doctest: +SKIP
>>> cert = swarmpc.certify(cfg, controller="paper")                      # doctest: +SKIP
>>> run = swarmpc.run_dnmpc(cfg, controller="paper")                     # doctest: +SKIP
>>> run.summary()["goals_reached"]                                        # doctest: +SKIP
3
"""

from __future__ import annotations

from .certificate import certify, format_certificate
from .controllers import (
    CONTROLLERS_ENV,
    DEFAULT_CONTROLLER,
    available_controllers,
    controller_dirs,
    default_controller,
    resolve_controller,
)
from .runlog import format_summary, write_run
from .runs import RunResult, run_dnmpc, run_policy

__all__ = [
    "CONTROLLERS_ENV",
    "DEFAULT_CONTROLLER",
    "RunResult",
    "available_controllers",
    "certify",
    "controller_dirs",
    "default_controller",
    "format_certificate",
    "format_summary",
    "resolve_controller",
    "run_dnmpc",
    "run_policy",
    "write_run",
]
