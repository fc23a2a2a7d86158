#!/usr/bin/env python3
"""CBF-QP filter timing: per-agent filter wall time (the QP with Clarabel, the one-step
rows and the exact check) in closed loop, median / p90 / max, for `cbf_qp` (the filter
on goal_pd) and `shielded:random` on a scenario; plus how often each status occurred.

    .venv/bin/python bench/cbf_qp.py [--config configs/scenarios/paper_unicycle.json] [--seed 1] [--json OUT]
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import collections
import json
from pathlib import Path

import numpy as np
import swarmpc
from swarmpc.policies import make_policy

REPO = Path(__file__).resolve().parents[1]


def measure(config: Path, spec: str, seed: int) -> dict[str, object]:
    cfg = swarmpc.load_config(config)
    world = swarmpc.World(cfg)
    policy = make_policy(spec)
    world.reset(seed)
    policy.reset(world, seed)
    times: list[float] = []
    statuses: collections.Counter[str] = collections.Counter()
    rows: list[int] = []
    for _ in range(cfg.steps):
        world.step(policy.act(world.states))
        for r in policy.last_reports:  # type: ignore[attr-defined]
            times.append(r["solve_time_s"])
            statuses[r["status"]] += 1
            rows.append(r["soft_rows"] + r["hard_rows"])
    t = np.asarray(times) * 1e3
    m = world.episode_metrics()["totals"]
    return {
        "scenario": cfg.name,
        "policy": spec,
        "agent_solves": len(times),
        "median_ms": float(np.median(t)),
        "p90_ms": float(np.percentile(t, 90)),
        "max_ms": float(t.max()),
        "mean_rows": float(np.mean(rows)),
        "statuses": dict(statuses),
        "hard_violating_substeps": {
            k: m[k]["hard_violating_substeps"] for k in ("collision", "obstacle", "boundary", "connectivity")
        },
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", type=Path, default=REPO / "configs/scenarios/paper_unicycle.json")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args()
    load = os.getloadavg()[0]
    results = [measure(args.config, spec, args.seed) for spec in ("cbf_qp", "shielded:random")]
    for r in results:
        print(
            f"{r['scenario']} {r['policy']}: per-agent filter {r['median_ms']:.3f} ms median, "
            f"{r['p90_ms']:.3f} ms p90, {r['max_ms']:.3f} ms max over {r['agent_solves']} solves "
            f"({r['mean_rows']:.0f} rows on average); statuses {r['statuses']}; "
            f"hard violating substeps {r['hard_violating_substeps']}"
        )
    print(f"load average {load:.2f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"load": load, "results": results}, indent=2))


if __name__ == "__main__":
    main()
