#!/usr/bin/env python3
"""Robustness of the DNMPC over the acceptance suites of configs/suites/: the paper
scenario under perturbations (``paper_perturbations``) and generated unicycle and
rigid-body scenarios with obstacles on the agents' paths (``generated``).

Each case (suite entry × seed) is the evaluation harness's instance (the same scenario,
perturbation draws and world seed as `swarmpc evaluate`), run with the entry's controller
by the Rust closed loop (`swarmpc.run_dnmpc`, the world as plant). Printed per suite:
success rate (every agent within its goal tolerances at the end), hard violating
substeps per kind (summed, and the cases with any), the cases whose colliding pair was
beyond sensing range at one of the three samples before the collision, deadlocks (episodes whose every
off-goal agent is stalled at the end) and stalled agents, fallbacks and unconverged
solves (per-agent solver reports whose fallback is not ``none`` / whose status is not
``converged``), deadlock-resolution detours and guidance steps, the inputs the shield moved
(controllers with ``shield`` on: per status, and those left outside the one-step rows),
and the per-agent solve time median / p90 /
max over every solve of the suite; then each failed case with what the run reports about
it. Each case's line goes to stderr as it finishes. ``--json OUT`` writes every number
and every case.

    nice -n 10 python bench/robustness.py [--suite NAME ...] [--seeds K] [--first-seed S]
        [--json OUT] [--only TEXT] [--controller NAME] [--patch JSON] [--no-obstacles]

``--only TEXT`` keeps the entries whose id contains TEXT; ``--patch JSON`` applies a JSON
merge patch to every case's controller (``'{"deadlock": {"resolution": "off"}}'``
measures the generated suite without the deadlock resolution). ``--first-seed S`` runs
seeds S..S+K-1 instead of 0..K-1 (held-out seeds for a setting chosen on the first ones).
``--no-obstacles`` removes every obstacle from every case's scenario (the same
starts, goals and controllers: what the obstacles cost). ``--controller NAME`` (a shipped name or a file) replaces every case's controller, keeping
the case's own patch on it (the flow, delays and drops of the fault cases) and applying
``--patch`` after (``--suite paper_perturbations --controller paper_guided``).

Defaults: both suites; seeds: 1 for ``paper_perturbations`` (one case per entry), 3 for
``generated``. Solve times are wall-clock (machine and load dependent); every other
number is deterministic.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import json
import platform
import sys
import time
from typing import Any

import numpy as np
import swarmpc
from swarmpc import _core
from swarmpc.controllers import resolve_controller
from swarmpc.evaluation.instances import build_instance
from swarmpc.evaluation.suite import load_suite, merge_patch

SUITES = {"paper_perturbations": 1, "generated": 3}


def run_case(
    entry: Any,
    seed: int,
    patch: dict[str, Any] | None = None,
    replacement: tuple[Any, str] | None = None,
    no_obstacles: bool = False,
) -> dict[str, Any]:
    """One case: its instance, the closed loop, and the numbers the report needs
    (``replacement``: the controller and label that replace the case's own;
    ``no_obstacles``: the instance's scenario with every obstacle removed)."""
    inst = build_instance(entry, seed)
    cfg = inst.config
    if no_obstacles:
        doc = json.loads(cfg.to_json())
        doc["obstacles"] = []
        cfg = swarmpc.Config.from_json(json.dumps(doc))
    controller, label = replacement if replacement is not None else (inst.controller, inst.controller_label)
    if patch:
        controller = merge_patch(json.loads(resolve_controller(controller, cfg)[0]), patch)
    t0 = time.perf_counter()
    run = swarmpc.run_dnmpc(cfg, controller, steps=inst.steps, seed=inst.world_seed)
    wall = time.perf_counter() - t0
    em = run.episode_metrics
    reports = [r for d in run.diagnostics for r in d.get("reports", [])]
    statuses: dict[str, int] = {}
    fallbacks: dict[str, int] = {}
    shield: dict[str, int] = {}
    shield_times: dict[str, list[float]] = {}
    shield_unsafe = 0
    for r in reports:
        if r.get("shield"):
            st = str(r["shield"]["status"])
            shield[st] = shield.get(st, 0) + 1
            shield_times.setdefault(st, []).append(float(r["shield"].get("wall_time_s", 0.0)))
            shield_unsafe += not r["shield"]["safe"]
        statuses[str(r.get("status"))] = statuses.get(str(r.get("status")), 0) + 1
        fb = str(r.get("fallback", "none"))
        if fb != "none":
            fallbacks[fb] = fallbacks.get(fb, 0) + 1
    hard = {k: int(em["totals"][k]["hard_violating_substeps"]) for k in _core.kind_names()}
    mins = {k: em["totals"][k]["min"] for k in _core.kind_names()}
    agents = em["agents"]
    return {
        "unsensed_encounters": unsensed_encounters(cfg, run),
        "suite_entry": entry.id,
        "seed": seed,
        "model": cfg.model,
        "agents": cfg.n_agents,
        "obstacles": int(np.asarray(cfg.obstacles).shape[0]),
        "steps": inst.steps,
        "controller": label,
        "success": bool(em["all_goals_reached"]),
        "goals_reached": sum(bool(a["goal_reached"]) for a in agents),
        "hard_violating_substeps": hard,
        "min_margin": mins,
        "deadlock": bool(em["deadlock"]),
        "stalled_agents": int(em["stalled_agents"]),
        "stall_time": float(sum(a["stall_time"] for a in agents)),
        "fallbacks": fallbacks,
        "shield": shield,
        "shield_times_s": shield_times,
        "shield_unsafe_inputs": shield_unsafe,
        "unconverged_solves": sum(v for k, v in statuses.items() if k != "converged"),
        "solver_status": statuses,
        "detour_steps": sum(int(x) for d in run.diagnostics for x in d.get("detour", [])),
        "guided_steps": sum(int(x) for d in run.diagnostics for x in d.get("guided", [])),
        "final_error_norms": [float(x) for x in run.core_summary.get("final_error_norms", [])],
        "solve_times_s": [float(r.get("wall_time_s", 0.0)) for r in reports],
        "wall_s": wall,
    }


def replaced_controller(suite: Any, entry: Any, name: str) -> tuple[Any, str]:
    """Controller ``name`` in place of ``entry``'s, with the entry's own patch on it (the
    flow, delays and drops of the perturbation suite's fault cases live in such patches)."""
    raw = suite.document["scenarios"][entry.index].get("controller")
    own = raw.get("patch") if isinstance(raw, dict) else None
    if not own:
        return name, name
    return merge_patch(json.loads(resolve_controller(name)[0]), own), f"{name} (patched)"


def unsensed_encounters(cfg: Any, run: Any) -> list[dict[str, Any]]:
    """Colliding pairs that were beyond each other's sensing range at one of the last three
    samples before their first hard collision substep (so that they were first sensed at
    most two periods before it): an agent beyond d_i is in none of i's constraints until
    the next sample (``certify``'s ``unsensed_encounter``)."""
    h = float(cfg.control_period)
    pos = np.asarray(run.states)[:, :, list(cfg.position_indices)]
    ranges = np.asarray(cfg.sensing_ranges, dtype=float)
    out = []
    for p in run.episode_metrics["pairs"]["collision"]:
        t = p["hard"]["first_violation_time"]
        if t is None:
            continue
        a, b = int(p["a"]), int(p["b"])
        k = min(int(np.floor(t / h + 1e-9)), pos.shape[0] - 1)
        for back in (0, 1, 2):
            j = k - back
            if j < 0:
                break
            d = float(np.linalg.norm(pos[j, a] - pos[j, b]))
            if d >= min(ranges[a], ranges[b]):
                out.append({"a": a, "b": b, "time": j * h, "distance": d, "collision_time": float(t)})
                break
    return out


def summarise(cases: list[dict[str, Any]]) -> dict[str, Any]:
    kinds = list(_core.kind_names())
    times = np.asarray([t for c in cases for t in c["solve_times_s"]])
    fallbacks: dict[str, int] = {}
    statuses: dict[str, int] = {}
    shield: dict[str, int] = {}
    shield_times: dict[str, list[float]] = {}
    for c in cases:
        for k, v in c["fallbacks"].items():
            fallbacks[k] = fallbacks.get(k, 0) + v
        for k, v in c.get("shield", {}).items():
            shield[k] = shield.get(k, 0) + v
        for k, v in c.get("shield_times_s", {}).items():
            shield_times.setdefault(k, []).extend(v)
        for k, v in c["solver_status"].items():
            statuses[k] = statuses.get(k, 0) + v
    return {
        "cases": len(cases),
        "success_rate": float(np.mean([c["success"] for c in cases])) if cases else 0.0,
        "successes": sum(c["success"] for c in cases),
        "hard_violating_substeps": {k: sum(c["hard_violating_substeps"][k] for c in cases) for k in kinds},
        "cases_with_hard_violations": {k: sum(c["hard_violating_substeps"][k] > 0 for c in cases) for k in kinds},
        "cases_without_hard_violations": sum(not any(c["hard_violating_substeps"].values()) for c in cases),
        "cases_with_unsensed_encounters": sum(bool(c["unsensed_encounters"]) for c in cases),
        "deadlocks": sum(c["deadlock"] for c in cases),
        "stalled_agents": sum(c["stalled_agents"] for c in cases),
        "fallbacks": fallbacks,
        "fallback_solves": sum(fallbacks.values()),
        "shield": shield,
        "shield_unsafe_inputs": sum(c.get("shield_unsafe_inputs", 0) for c in cases),
        "shield_time_s": {
            k: {"median": float(np.median(v)), "max": float(np.max(v))} for k, v in sorted(shield_times.items()) if v
        },
        "unconverged_solves": sum(c["unconverged_solves"] for c in cases),
        "solver_status": statuses,
        "solves": int(times.size),
        "detour_steps": sum(c["detour_steps"] for c in cases),
        "guided_steps": sum(c["guided_steps"] for c in cases),
        "solve_time_s": {
            "median": float(np.median(times)) if times.size else None,
            "p90": float(np.quantile(times, 0.9)) if times.size else None,
            "max": float(times.max()) if times.size else None,
        },
    }


def explain(c: dict[str, Any]) -> str:
    """What the run reports about a failed case."""
    parts = [f"goals {c['goals_reached']}/{c['agents']}"]
    bad = {k: v for k, v in c["hard_violating_substeps"].items() if v}
    if bad:
        parts.append("hard " + ", ".join(f"{k} {v} (min {c['min_margin'][k]:+.3f} m)" for k, v in bad.items()))
    for e in c.get("unsensed_encounters", []):
        parts.append(
            f"agents {e['a']}–{e['b']} {e['distance']:.2f} m apart (beyond sensing) at t = {e['time']:.1f} s, "
            f"colliding at {e['collision_time']:.2f} s"
        )
    if c["stalled_agents"]:
        parts.append(f"{'deadlock' if c['deadlock'] else 'stalled'}: {c['stalled_agents']} agents")
    if c["fallbacks"]:
        parts.append("fallbacks " + ", ".join(f"{k} {v}" for k, v in c["fallbacks"].items()))
    moved = {k: v for k, v in c.get("shield", {}).items() if k not in ("nominal", "projected")}
    if moved:
        parts.append("shield " + ", ".join(f"{k} {v}" for k, v in sorted(moved.items())))
    if c["unconverged_solves"]:
        parts.append(f"unconverged {c['unconverged_solves']}")
    errs = c["final_error_norms"]
    if errs and not bad and not c["stalled_agents"]:
        parts.append(f"max final error {max(errs):.3f}")
    return "; ".join(parts)


def report(name: str, s: dict[str, Any], cases: list[dict[str, Any]]) -> list[str]:
    t = s["solve_time_s"]
    kinds = ", ".join(
        f"{k} {s['hard_violating_substeps'][k]} ({s['cases_with_hard_violations'][k]} cases)"
        for k in s["hard_violating_substeps"]
    )
    fb = ", ".join(f"{k} {v}" for k, v in s["fallbacks"].items()) or "none"
    lines = [
        f"== {name}: {s['cases']} cases",
        f"  success rate           {s['success_rate']:.3f} ({s['successes']}/{s['cases']})",
        f"  hard violating substeps {kinds}",
        f"  cases without any      {s['cases_without_hard_violations']}/{s['cases']}",
        f"  collisions of pairs beyond sensing range ≤ 2 samples before: {s['cases_with_unsensed_encounters']} cases",
        f"  deadlocks              {s['deadlocks']} episodes, {s['stalled_agents']} stalled agents at the end",
        f"  fallbacks              {s['fallback_solves']} of {s['solves']} solves ({fb})",
        f"  unconverged solves     {s['unconverged_solves']} of {s['solves']} "
        f"({', '.join(f'{k} {v}' for k, v in sorted(s['solver_status'].items()))})",
        f"  detour steps           {s['detour_steps']}",
        *(
            [
                f"  shield                 {sum(v for k, v in s['shield'].items() if k != 'nominal')} of "
                f"{sum(s['shield'].values())} inputs moved "
                f"({', '.join(f'{k} {v}' for k, v in sorted(s['shield'].items()))}), "
                f"{s['shield_unsafe_inputs']} left outside the one-step rows",
                "  shield time per input  "
                + ", ".join(
                    f"{k} median {t['median'] * 1e6:.1f} / max {t['max'] * 1e6:.0f} µs"
                    for k, t in s["shield_time_s"].items()
                ),
            ]
            if s["shield"]
            else []
        ),
        f"  guided steps           {s['guided_steps']}",
    ]
    if t["median"] is not None:
        lines.append(
            f"  solve time             median {t['median'] * 1e3:.3f} ms, p90 {t['p90'] * 1e3:.3f} ms, "
            f"max {t['max'] * 1e3:.2f} ms"
        )
    failed = [c for c in cases if not c["success"] or any(c["hard_violating_substeps"].values())]
    for c in failed:
        lines.append(f"  - {c['suite_entry']} seed {c['seed']}: {explain(c)}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--suite", action="append", choices=sorted(SUITES), help="a suite (repeatable; default both)")
    ap.add_argument("--seeds", type=int, default=None, help="seeds 0..K-1 per entry (default per suite)")
    ap.add_argument("--first-seed", type=int, default=0, metavar="S", help="start the seeds at S (default 0)")
    ap.add_argument("--json", metavar="OUT", default=None, help="write every number and case as JSON")
    ap.add_argument("--only", metavar="TEXT", default=None, help="only the entries whose id contains TEXT")
    ap.add_argument("--controller", metavar="NAME", default=None, help="run every case with this controller")
    ap.add_argument("--patch", metavar="JSON", default=None, help="a JSON merge patch for every controller")
    ap.add_argument("--no-obstacles", action="store_true", help="remove every obstacle from every case's scenario")
    args = ap.parse_args(argv)
    if args.first_seed < 0:
        ap.error(f"--first-seed must be >= 0, got {args.first_seed}")
    if args.seeds is not None and args.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {args.seeds}")
    patch = json.loads(args.patch) if args.patch else None
    out_patch: dict[str, Any] = {"patch": patch} if patch else {}
    if args.controller:
        out_patch["controller"] = args.controller
    if args.no_obstacles:
        out_patch["no_obstacles"] = True
    out: dict[str, Any] = {"machine": platform.platform(), "python": platform.python_version(), "suites": {}}
    out.update(out_patch)
    for name in args.suite or list(SUITES):
        suite = load_suite(name)
        if args.controller:
            try:
                resolve_controller(args.controller)
            except swarmpc.ConfigError as e:
                ap.error(f"--controller: {e}")
        count = args.seeds if args.seeds is not None else SUITES[name]
        seeds = range(args.first_seed, args.first_seed + count)
        cases = []
        for entry in suite.scenarios:
            if args.only and args.only not in entry.id:
                continue
            for seed in seeds:
                swap = replaced_controller(suite, entry, args.controller) if args.controller else None
                c = run_case(entry, seed, patch, swap, args.no_obstacles)
                cases.append(c)
                ok = "ok" if c["success"] and not any(c["hard_violating_substeps"].values()) else explain(c)
                print(f"  [{name}] {entry.id} seed {seed} ({c['wall_s']:.1f} s): {ok}", file=sys.stderr, flush=True)
        s = summarise(cases)
        print("\n".join(report(name, s, cases)), flush=True)
        for c in cases:
            c.pop("solve_times_s")
            c.pop("shield_times_s", None)
        out["suites"][name] = {"hash": suite.hash, "summary": s, "cases": cases}
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=1, allow_nan=False)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
