"""The DNMPC on a battery of random unicycle scenarios with no obstacle placed on purpose:
`swarmpc.scenarios.random_scenario(n, m, seed, model="unicycle")` for n in {3, 5, 8}
agents, m in {2, 4} obstacles and seeds 0..K-1 (default 10: 60 runs), 30 s each, the
`unicycle` controller (or a JSON merge patch of it), world plant.

Prints one line per run with a hard violation or a missed goal, then the totals: runs
with every goal reached and no hard violating substep, runs without one, goals reached by
agents, hard violating substeps per kind. Deterministic; about 2 minutes on 2 cores.

    .venv/bin/python bench/random_battery.py
    .venv/bin/python bench/random_battery.py --patch '{"solver": {"trust_region_retries": 0}}'
"""

from __future__ import annotations

import argparse
import json

import swarmpc
from swarmpc.controllers import resolve_controller
from swarmpc.evaluation.suite import merge_patch


def run_one(n: int, m: int, seed: int, patch: dict, duration: float) -> dict:
    cfg = swarmpc.scenarios.random_scenario(n, m, seed=seed, model="unicycle")
    d = json.loads(cfg.to_json())
    d["episode"] = dict(d.get("episode", {}), duration=duration)
    cfg = swarmpc.load_config(d)
    controller = merge_patch(json.loads(resolve_controller("unicycle", cfg)[0]), patch)
    em = swarmpc.run_dnmpc(cfg, controller).episode_metrics
    hard = {k: int(v["hard_violating_substeps"]) for k, v in em["totals"].items()}
    mins = {k: float(v["min"]) for k, v in em["totals"].items() if hard[k]}
    goals = sum(bool(a["goal_reached"]) for a in em["agents"])
    return {"n": n, "m": m, "seed": seed, "goals": goals, "hard": hard, "min": mins}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds 0..K-1 per (n, m)")
    ap.add_argument("--patch", default="{}", help="JSON merge patch of the unicycle controller")
    ap.add_argument("--duration", type=float, default=30.0, help="episode length [s]")
    args = ap.parse_args(argv)
    patch = json.loads(args.patch)
    runs = [run_one(n, m, s, patch, args.duration) for n in (3, 5, 8) for m in (2, 4) for s in range(args.seeds)]
    for r in runs:
        bad = {k: v for k, v in r["hard"].items() if v}
        if bad or r["goals"] < r["n"]:
            mins = ", ".join(f"{k} {v} (min {r['min'][k]:.3f} m)" for k, v in bad.items())
            print(
                f"  n {r['n']} m {r['m']} seed {r['seed']}: goals {r['goals']}/{r['n']}"
                + (f"; hard {mins}" if bad else "")
            )
    clean = [r for r in runs if not any(r["hard"].values())]
    ok = [r for r in clean if r["goals"] == r["n"]]
    totals = {k: sum(r["hard"][k] for r in runs) for k in runs[0]["hard"]}
    print(f"== random unicycle battery, patch {json.dumps(patch)}: {len(runs)} runs")
    print(f"  every goal and no hard violation  {len(ok)}/{len(runs)}")
    print(f"  no hard violating substep         {len(clean)}/{len(runs)}")
    print(f"  goals reached by agents           {sum(r['goals'] for r in runs)}/{sum(r['n'] for r in runs)}")
    print("  hard violating substeps           " + ", ".join(f"{k} {v}" for k, v in totals.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
