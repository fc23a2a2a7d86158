"""One closed-loop episode of a policy spec on a scenario, summarised as JSON: the
shared body of the single-policy entry points."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import swarmpc
from swarmpc.policies import make_policy

KINDS = ("collision", "obstacle", "boundary", "connectivity")


def run_episode(config: str, spec: str, seed: int | None, steps: int | None, **kwargs: Any) -> dict[str, Any]:
    """Run ``spec`` for ``steps`` control steps (default: the episode) from ``reset(seed)``."""
    cfg = swarmpc.load_config(config)
    world = swarmpc.World(cfg)
    policy = make_policy(spec, **kwargs)
    world.reset(seed)
    policy.reset(world, seed)
    n = cfg.steps if steps is None else steps
    totals: dict[str, float] = {}
    wall = 0.0
    for _ in range(n):
        start = time.perf_counter()
        u = policy.act(world.states)
        wall += time.perf_counter() - start
        world.step(np.asarray(u, dtype=np.float64))
        diagnostics = getattr(policy, "diagnostics", None)
        diag: dict[str, Any] = diagnostics() if callable(diagnostics) else {}
        for k, v in diag.items():
            if (
                not k.endswith("_s")
                and isinstance(v, (int, float))
                and k.endswith(("fallbacks", "unsafe", "projected"))
            ):
                totals[k] = totals.get(k, 0) + v
    m = world.episode_metrics()
    return {
        "scenario": cfg.name,
        "policy": spec,
        "seed": seed,
        "steps": n,
        "all_goals_reached": m["all_goals_reached"],
        "hard_violating_substeps": {k: m["totals"][k]["hard_violating_substeps"] for k in KINDS},
        "min_margin": {k: m["totals"][k]["min"] for k in KINDS},
        "act_wall_time_per_step_s": wall / max(n, 1),
        "diagnostics_totals": totals,
    }


def main(spec: str, argv: Sequence[str] | None, description: str) -> int:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--config", required=True, help="scenario JSON file")
    p.add_argument("--seed", type=int, default=None, help="world and policy seed (default: the config's)")
    p.add_argument("--steps", type=int, default=None, help="control steps (default: the episode length)")
    p.add_argument("--options", default=None, help="CBF filter options as JSON (gains, margins, slack weights)")
    p.add_argument("--inner", default=None, help="the inner policy spec (shielded only)")
    args = p.parse_args(argv)
    if args.inner is not None:
        spec = f"{spec}:{args.inner}"
    kwargs = {} if args.options is None else {"options": json.loads(args.options)}
    print(json.dumps(run_episode(args.config, spec, args.seed, args.steps, **kwargs), indent=2))
    return 0
