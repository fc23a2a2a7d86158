"""Cost of one world step and one task step against the number of agents N, for both models.

    python bench/scale.py                    # N = 3 ... 10,000 (about 3-5 minutes on 2 cores)
    python bench/scale.py --quick            # fewer steps per N
    python bench/scale.py --max-n 3000 --plot out/scale.png

Scenarios are generated lattices with obstacles at a fixed density, so that every agent
meets the same local situation at every N (a swarm tiled, not a swarm compressed):
  - unicycle: agents on a square lattice (spacing 1.5 m, r 0.5 m, d_i 2 m, b_i 3 m), one
    obstacle (r 0.3 m) in every 16th lattice square;
  - rigid body: agents on a cubic lattice (spacing 1.5 m, r 0.4 m, d_i 2 m, b_i 3 m, mass
    2 kg, no gravity), one obstacle (r 0.3 m) in every 27th lattice cube;
h = 0.1 s, 2 physics substeps, 12 rays, random actions in [-ū/5, ū/5] drawn up front.

Prints per N the seconds per `World.step` and per `Task.step` (world step plus
observations and rewards, arrays out), the cost per agent-step, and the log-log slope of
both from N = 100 to the largest N (least squares over the measured N in that range)
with the per-agent cost at the largest N against N = 100. Targets: slope <= 1.1 and the
per-agent cost at N = 10,000 within 1.5x of N = 100. A plot goes to --plot (matplotlib,
Agg). This is a benchmark, not a test: it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

import numpy as np
import swarmpc
from swarmpc import _core

SIZES = (3, 10, 30, 100, 300, 1000, 3000, 10000)


def lattice(n: int, model: str) -> dict:
    """The scenario of n agents of `model` (see the module doc)."""
    planar = model == "unicycle"
    dims = 2 if planar else 3
    cols = math.ceil(n ** (1 / dims))
    spacing = 1.5
    idx = [(k % cols, (k // cols) % cols, k // (cols * cols)) for k in range(n)]
    pts = [tuple(spacing * c for c in ijk) for ijk in idx]
    centre = [sum(p[a] for p in pts) / n for a in range(3)]
    pts = [[p[a] - centre[a] for a in range(3)] for p in pts]
    if planar:
        pts = [[x, y, 0.0] for x, y, _ in pts]
    # obstacles at the centres of every 4th square (3rd cube) between lattice points
    every = 4 if planar else 3
    obstacles = []
    for ijk in idx:
        if all(c % every == every - 1 for c in ijk[:dims]) and all(c + 1 < cols for c in ijk[:dims]):
            base = [spacing * c - centre[a] for a, c in enumerate(ijk)]
            c = [base[a] + (spacing / 2 if a < dims else 0.0) for a in range(3)]
            obstacles.append({"center": c, "radius": 0.3})
    extent = max(math.sqrt(sum(x * x for x in p)) for p in pts)
    shift = 2 * spacing  # goals two lattice columns ahead: lattice points again
    agents = []
    for k, p in enumerate(pts):
        goal = [p[0] + shift, p[1], p[2]]
        if planar:
            dyn = {"model": "unicycle"}
            z0, zg, r, ubar = [p[0], p[1], 0.0], [goal[0], goal[1], 0.0], 0.5, 5.0
        else:
            dyn = {"model": "rigid_body", "mass": 2.0, "inertia": [0.128] * 3, "gravity": [0.0, 0.0, 0.0]}
            z0, zg, r, ubar = p + [0.0] * 3, goal + [0.0] * 3, 0.4, 10.0
        agents.append(
            {
                "name": f"agent_{k}",
                "radius": r,
                "sensing_range": 2.0,
                "detection_range": 3.0,
                "dynamics": dyn,
                "input_bound": ubar,
                "initial": z0,
                "goal": zg,
            }
        )
    return {
        "name": f"lattice_{model}_{n}",
        "workspace": {"center": [0.0, 0.0, 0.0], "radius": extent + shift + 5.0},
        "obstacles": obstacles,
        "agents": agents,
        "epsilon": 0.01,
        "timing": {"control_period": 0.1, "substeps": 2},
        "sensing": {"rays": 12},
        "episode": {"duration": 1000.0},
    }


def measure(n: int, model: str, steps: int) -> dict:
    t0 = time.perf_counter()
    cfg = swarmpc.load_config(lattice(n, model))
    world = swarmpc.World(cfg)
    t_build = time.perf_counter() - t0
    task = _core.Task(world, json.dumps({"max_cycles": 10**6}))
    task.reset(world, 0)
    ubar = np.asarray(cfg.input_bounds)[:, None]
    m = world.n_input
    rng = np.random.default_rng(0)
    plan = [rng.uniform(-0.2, 0.2, (n, m)) * ubar for _ in range(steps)]

    def rate(fn) -> float:
        fn(plan[0])  # warm-up
        best = math.inf
        for _ in range(3):  # best of three windows: the least disturbed by other load
            t = time.perf_counter()
            for a in plan:
                fn(a)
            best = min(best, (time.perf_counter() - t) / len(plan))
        return best

    t_world = rate(world.step)
    t_task = rate(lambda a: task.step(world, a))
    return {
        "n": n,
        "model": model,
        "build_s": t_build,
        "world_s": t_world,
        "task_s": t_task,
    }


def slope(rows: list[dict], key: str, lo: int) -> float | None:
    pts = [(math.log(r["n"]), math.log(r[key])) for r in rows if r["n"] >= lo]
    if len(pts) < 2:
        return None
    x = np.array([p[0] for p in pts])
    y = np.array([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def steps_for(n: int, quick: bool) -> int:
    budget = 1.0e5 if quick else 4.0e5  # agent-steps per window
    return max(3, min(400, int(budget / n)))


def plot(results: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for model, rows in results.items():
        ns = [r["n"] for r in rows]
        for key, style in (("world_s", "-o"), ("task_s", "--s")):
            ax[0].loglog(ns, [r[key] * 1e3 for r in rows], style, label=f"{model} {key[:-2]}")
            ax[1].semilogx(ns, [r[key] * 1e6 / r["n"] for r in rows], style, label=f"{model} {key[:-2]}")
    ax[0].set_xlabel("agents N")
    ax[0].set_ylabel("ms per step")
    ax[1].set_xlabel("agents N")
    ax[1].set_ylabel("µs per agent-step")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend()
    fig.suptitle("swarmpc: one step against N (h 0.1 s, 2 substeps, 12 rays)")
    fig.tight_layout()
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path, dpi=120)
    print(f"plot written to {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps per N")
    ap.add_argument("--max-n", type=int, default=max(SIZES))
    ap.add_argument("--models", default="unicycle,rigid_body")
    ap.add_argument("--plot", default="out/scale.png", help="where the plot goes ('' for none)")
    ap.add_argument("--json", default="", help="write the measured rows to this file")
    args = ap.parse_args()
    print(
        f"# swarmpc {swarmpc.__version__} scale, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}, load average "
        + " ".join(f"{x:.2f}" for x in os.getloadavg())
    )
    results: dict[str, list[dict]] = {}
    for model in args.models.split(","):
        print(f"\n## {model}: lattice swarm, h 0.1 s, 2 substeps, 12 rays")
        print(
            f"{'N':>6s} {'obst':>5s} {'build s':>8s} {'world ms':>10s} {'task ms':>10s} {'world us/ag':>12s} {'task us/ag':>11s}"
        )
        rows = []
        for n in (s for s in SIZES if s <= args.max_n):
            r = measure(n, model, steps_for(n, args.quick))
            r["obstacles"] = len(lattice(n, model)["obstacles"])
            rows.append(r)
            print(
                f"{n:6d} {r['obstacles']:5d} {r['build_s']:8.2f} {1e3 * r['world_s']:10.3f} {1e3 * r['task_s']:10.3f} "
                f"{1e6 * r['world_s'] / n:12.2f} {1e6 * r['task_s'] / n:11.2f}",
                flush=True,
            )
        results[model] = rows
        big = rows[-1]
        base = next((r for r in rows if r["n"] == 100), None)
        for key, label in (("world_s", "world step"), ("task_s", "task step")):
            s = slope(rows, key, 100)
            if s is None or base is None:
                continue
            per = (big[key] / big["n"]) / (base[key] / base["n"])
            print(
                f"{label}: log-log slope N = 100..{big['n']}: {s:.3f} (target <= 1.1: {'met' if s <= 1.1 else 'missed'}); "
                f"per-agent cost at N = {big['n']} / N = 100: {per:.2f}x (target <= 1.5x: {'met' if per <= 1.5 else 'missed'})"
            )

    # ---------------------------------------------------------------------------------
    # DNMPC step against N (3 ... 64 agents, per-agent solve cost, concurrent flow):
    # its measurement and rows belong in this section, beside the world and task steps.
    # ---------------------------------------------------------------------------------
    print("\n## DNMPC step against N (3 ... 64 agents): not measured by this script")

    if args.json:
        os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    if args.plot:
        plot(results, args.plot)


if __name__ == "__main__":
    main()
