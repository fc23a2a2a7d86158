#!/usr/bin/env python3
"""DNMPC safety on small changes of the paper scenario: how often the closed loop (the
Rapier world, substep-resolution margins) violates the untightened constraints, how
often the solver falls back or does not converge, and whether the goals are reached.

Cases (each run deterministic; the shifted starts and goals are drawn from a seeded
generator and redrawn while the scenario fails validation):
- ``phase``: w(t) = a sin(2t + phi) [1, 1, 1] for phi = 0, pi/4, ..., 7pi/4 and
  a = 0.05, 0.1, 0.15 (the certified w_bar is 0.1);
- ``start``: every start shifted by up to 0.3 m (10 draws);
- ``goal``: every goal shifted by up to 0.5 m (10 draws);
- ``heading``: every initial heading +0.6 rad or -0.6 rad.

Printed per case: hard-violating substeps per kind, fallbacks, unconverged solves,
applied inputs that violate Z_i over their interval (no safe input found), the largest
applied-interval residual, goals reached; then per family the cases with hard
violations and with all goals reached.

    PYTHONPATH=env python bench/dnmpc_safety.py [--controller PATH] [--only FAMILY] [--json OUT]
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import copy
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import swarmpc
from swarmpc.rewards import KINDS

ROOT = Path(__file__).resolve().parent.parent
PAPER_SCENARIO = ROOT / "configs" / "scenarios" / "paper_unicycle.json"
PAPER_CONTROLLER = ROOT / "configs" / "controllers" / "paper_dnmpc.json"
FAMILIES = ("phase", "start", "goal", "heading")


def _disc(rng: np.random.Generator, radius: float) -> tuple[float, float]:
    """A point drawn uniformly from the disc of `radius`."""
    r = radius * math.sqrt(rng.uniform())
    a = rng.uniform(0.0, 2.0 * math.pi)
    return r * math.cos(a), r * math.sin(a)


def _valid(scenario: dict) -> bool:
    try:
        swarmpc.load_config(scenario)
    except swarmpc.ConfigError:
        return False
    return True


def _shifted(base: dict, field: str, radius: float, seed: int) -> dict:
    """`base` with every agent's `field` (initial or goal) shifted in the plane by up
    to `radius`, redrawn until the scenario validates."""
    rng = np.random.default_rng(seed)
    for _ in range(1000):
        s = copy.deepcopy(base)
        for a in s["agents"]:
            dx, dy = _disc(rng, radius)
            a[field][0] += dx
            a[field][1] += dy
        if _valid(s):
            return s
    raise RuntimeError(f"no valid draw for {field} shifts of {radius} m (seed {seed})")


def cases(base: dict) -> list[tuple[str, str, dict]]:
    """(family, label, scenario) for every case."""
    out = []
    for amp in (0.05, 0.1, 0.15):
        for k in range(8):
            s = copy.deepcopy(base)
            s["disturbance"].update(amplitude=amp, phase=k * math.pi / 4)
            out.append(("phase", f"a={amp:.2f} phi={k}pi/4", s))
    for seed in range(10):
        out.append(("start", f"seed {seed}", _shifted(base, "initial", 0.3, seed)))
    for seed in range(10):
        out.append(("goal", f"seed {seed}", _shifted(base, "goal", 0.5, 100 + seed)))
    for sign in (1.0, -1.0):
        s = copy.deepcopy(base)
        for a in s["agents"]:
            a["initial"][2] = sign * 0.6
        out.append(("heading", f"theta0={sign * 0.6:+.1f}", s))
    return out


def run_case(scenario: dict, controller: str) -> dict[str, Any]:
    run = swarmpc.run_dnmpc(scenario, controller)
    m = run.episode_metrics
    s = run.summary()
    hard = {k: int(m["totals"][k]["hard_violating_substeps"]) for k in KINDS if k in m["totals"]}
    status = run.status_counts()
    reports = run.reports()
    residual = max((float(r.get("applied_interval_violation", 0.0)) for r in reports), default=0.0)
    return {
        "hard": hard,
        "unsafe_applied": int(s.get("unsafe_applied_solves", 0)),
        "fallback_reasons": dict(s.get("fallback_reasons") or {}),
        "fallbacks": run.fallback_counts(),
        "unconverged": int(sum(v for k, v in status.items() if k != "converged")),
        "status": status,
        "max_applied_residual": residual,
        "goals": int(s["goals_reached"]),
        "agents": int(s["n_agents"]),
        "solve_median_s": float(s["solve_time_s"]["median"]),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--controller", default=str(PAPER_CONTROLLER))
    ap.add_argument("--only", choices=FAMILIES, help="run one family of cases")
    ap.add_argument("--json", type=Path, help="write every case's numbers here")
    args = ap.parse_args(argv)
    base = json.loads(PAPER_SCENARIO.read_text())
    rows = []
    print(f"controller {args.controller}")
    print(f"{'family':8} {'case':18} {'hard substeps per kind':44} {'fallbacks':36} unconv unsafe residual goals")
    for family, label, scenario in cases(base):
        if args.only and family != args.only:
            continue
        r = run_case(scenario, args.controller)
        rows.append({"family": family, "case": label, **r})
        hard = " ".join(f"{k[:4]} {v}" for k, v in r["hard"].items())
        fb = ", ".join(f"{k} {v}" for k, v in sorted(r["fallbacks"].items())) or "-"
        print(
            f"{family:8} {label:18} {hard:44} {fb:36} {r['unconverged']:6d} {r['unsafe_applied']:6d}"
            f" {r['max_applied_residual']:8.2g}"
            f" {r['goals']}/{r['agents']}",
            flush=True,
        )
    print()
    for family in FAMILIES:
        fam = [r for r in rows if r["family"] == family]
        if not fam:
            continue
        bad = sum(any(v > 0 for v in r["hard"].values()) for r in fam)
        per_kind = {k: sum(r["hard"].get(k, 0) for r in fam) for k in KINDS}
        goals = sum(r["goals"] == r["agents"] for r in fam)
        fbs = sum(sum(r["fallbacks"].values()) for r in fam)
        unconv = sum(r["unconverged"] for r in fam)
        unsafe = sum(r["unsafe_applied"] for r in fam)
        kinds = " ".join(f"{k} {v}" for k, v in per_kind.items() if v)
        print(
            f"{family:8} cases {len(fam):2d}: with hard violations {bad:2d} ({kinds or 'none'}); all goals {goals:2d};"
            f" fallbacks {fbs}; unconverged solves {unconv}; applied inputs violating Z_i {unsafe}"
        )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
