"""Cost of one world step, one task step and one DNMPC step against the number of agents N.

    python bench/scale.py                    # N = 3 ... 10,000, DNMPC 3 ... 64 (about 8 minutes on 2 cores)
    python bench/scale.py --quick            # fewer steps per N
    python bench/scale.py --part world --warm 160   # a later stretch of the episode
    python bench/scale.py --max-n 3000 --plot out/scale.png
    python bench/scale.py --part dnmpc       # the DNMPC section alone (about a minute; --quick: 15 s)

Scenarios are generated lattices with the same number of obstacles per agent at every N,
so that every agent meets the same local situation at every N (a swarm tiled, not a swarm
compressed):
  - unicycle: agents on a square lattice (spacing 1.5 m, r 0.5 m, d_i 2 m, b_i 3 m),
    round(N/16) obstacles (r 0.3 m) at centres of lattice squares, one in every 4 x 4
    block of squares first (`obstacle_centres`);
  - rigid body: agents on a cubic lattice (spacing 1.5 m, r 0.4 m, d_i 2 m, b_i 3 m, mass
    2 kg, no gravity), round(N/27) obstacles (r 0.3 m) at centres of lattice cubes, one
    in every 3 x 3 x 3 block first;
h = 0.1 s, 2 physics substeps, 12 rays, random actions in [-ū/5, ū/5] drawn up front.

Every N is timed over the same stretch of an episode: each timed segment resets the task
and world (seed 0), runs --warm steps (default 10) untimed and times the next --window
steps (default 40), with as many segments per window (at most 200) as make about 4e5
agent-steps, warm-up included (1e5 with --quick). The windows run in three interleaved
rounds (each round times every N once, in turn, so that every N sees the machine over the
whole run instead of during its own minute); an N's figure is its best window. A stretch
later in the episode (e.g. --warm 160) costs more per agent at every N, as contacts open
during the random walk.

Prints per N the seconds per `World.step` and per `Task.step` (world step plus
observations and rewards, arrays out), the cost per agent-step, and the log-log slope of
both from N = 100 to the largest N (least squares over the measured N in that range)
with the per-agent cost at the largest N against N = 100, and the slope of each round
alone (how much the machine moves it). Targets: slope <= 1.1 and the per-agent cost at
N = 10,000 within 1.5x of N = 100.

DNMPC section: the swarm scenarios of scripts/make_scenarios.py (`swarm`; the 16, 32 and
64 agent ones are configs/scenarios/{unicycle,rigid3d}_swarm*.json) at N = 3, 8, 16, 32,
64, each model with its default controller (`unicycle`, `rigid_body`; h = 0.1 s) in the
sequential flow it ships with and in the concurrent flow (rayon, all cores), in closed loop
with the world. The first step (cold start, no previous plan) is run untimed; the next
steps are timed. Prints per N the seconds per `Dnmpc.act` (all agents' solves, plan
exchange and diagnostics), the median and p90 of the per-agent solve times (each solve's
`wall_time_s`), their ratio to h/20, and the log-log slope of the per-agent solve median
from N = 8 to 64 (0: flat), with the mean QP rows per solve (the local problem's size)
and the solve median of the corner agents alone (fewest lattice neighbours: the same local
situations at every N >= 8, where the whole swarm's median also moves with the share of
agents on the lattice's border). A plot goes to --plot (matplotlib, Agg). This is a benchmark,
not a test: it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import swarmpc
from swarmpc import _core
from swarmpc.controllers import resolve_controller

SIZES = (3, 10, 30, 100, 300, 1000, 3000, 10000)
DNMPC_SIZES = (3, 8, 16, 32, 64)

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
from make_scenarios import swarm


def obstacle_centres(idx, n: int, cols: int, dims: int, spacing: float, centre) -> list[list[float]]:
    """round(n / 16) obstacles (2D; n / 27 in 3D) at centres of lattice squares (cubes)
    whose corners are all agents: the same number of obstacles per agent at every N. The
    squares (cubes) are taken in the order of the key (i + 4 j) mod 16 ((i + 3 j + 9 k)
    mod 27), each key's cells spread by a golden-ratio stride, so that every 4 x 4 block
    of squares (3 x 3 x 3 of cubes) holds one obstacle of the first key, the next keys
    fill in evenly, and nothing clusters at a corner of the lattice."""
    side = 4 if dims == 2 else 3
    per = side**dims
    sites = set(idx)
    corners = list(np.ndindex(*([2] * dims)))
    cells = []
    for cell in np.ndindex(*([cols - 1] * dims)):
        if all(tuple(cell[a] + d[a] if a < dims else 0 for a in range(3)) in sites for d in corners):
            cells.append(cell)
    keyed: dict[int, list[tuple]] = {}
    for cell in cells:
        keyed.setdefault(sum(c * side**a for a, c in enumerate(cell)) % per, []).append(cell)
    ordered = []
    phi = (math.sqrt(5) - 1) / 2
    # the first key is the one in the middle of a block; the others in order after it
    for k in sorted(keyed, key=lambda k: (k - per // 2) % per):
        group = keyed[k]
        ordered += [group[j] for j in sorted(range(len(group)), key=lambda j: (j * phi) % 1.0)]
    return [
        [spacing * (cell[a] + 0.5) - centre[a] if a < dims else 0.0 for a in range(3)]
        for cell in ordered[: round(n / per)]
    ]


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
    obstacles = [{"center": c, "radius": 0.3} for c in obstacle_centres(idx, n, cols, dims, spacing, centre)]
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


def lattice_neighbours(n: int, model: str) -> float:
    """Mean number of agents within d_i (2 m) of an agent of the lattice: its occupied
    axis neighbours (1.5 m; the diagonals are 2.12 m away). Lower at small N, where more
    of the agents lie on the lattice's border (in 3D most of them at N = 100)."""
    dims = 2 if model == "unicycle" else 3
    cols = math.ceil(n ** (1 / dims))
    sites = {(k % cols, (k // cols) % cols, k // (cols * cols)) for k in range(n)}
    steps = [tuple(int(a == b) * s for b in range(3)) for a in range(dims) for s in (-1, 1)]
    return sum((i + di, j + dj, k + dk) in sites for i, j, k in sites for di, dj, dk in steps) / n


ROUNDS = 3


class Case:
    """The lattice of n agents with its world, task and random actions, for timing windows
    of `World.step` and `Task.step`.

    Every timed segment starts from the same state: the task and world are reset (seed 0),
    `warm` steps run untimed, then `window` steps are timed, so that every N is measured
    over the same stretch of episode time (contacts open as the random walk goes on, so a
    later stretch costs more per agent at every N). A window is `reps` such segments."""

    def __init__(self, n: int, model: str, window: int, warm: int, reps: int):
        t0 = time.perf_counter()
        cfg = swarmpc.load_config(lattice(n, model))
        self.world = swarmpc.World(cfg)
        self.build_s = time.perf_counter() - t0
        self.task = _core.Task(self.world, json.dumps({"max_cycles": 10**6}))
        ubar = np.asarray(cfg.input_bounds)[:, None]
        rng = np.random.default_rng(0)
        self.plan = [rng.uniform(-0.2, 0.2, (n, self.world.n_input)) * ubar for _ in range(warm + window)]
        self.n, self.model, self.window, self.warm, self.reps = n, model, window, warm, reps

    def seconds_per_step(self, part: str) -> float:
        """One window's seconds per step of `part` ("world" or "task")."""
        world, task = self.world, self.task
        fn = world.step if part == "world" else (lambda a: task.step(world, a))
        spent = 0.0
        for _ in range(self.reps):
            task.reset(world, 0)
            for a in self.plan[: self.warm]:
                fn(a)
            t = time.perf_counter()
            for a in self.plan[self.warm :]:
                fn(a)
            spent += time.perf_counter() - t
        return spent / (self.reps * self.window)


def measure_all(cases: list[Case]) -> list[dict]:
    """Seconds per world and task step of every case, in ROUNDS interleaved rounds (each
    round times every N once, in turn), so that every N sees the machine over the whole
    run; a case's figure is its best window, and each round also gives its own slopes."""
    rounds: list[dict[int, dict[str, float]]] = []
    for _ in range(ROUNDS):
        rounds.append({c.n: {part: c.seconds_per_step(part) for part in ("world", "task")} for c in cases})
    rows = []
    for c in cases:
        rows.append(
            {
                "n": c.n,
                "model": c.model,
                "build_s": c.build_s,
                "world_s": min(r[c.n]["world"] for r in rounds),
                "task_s": min(r[c.n]["task"] for r in rounds),
                "rounds": [r[c.n] for r in rounds],
                "warm_steps": c.warm,
                "window_steps": c.window,
                "segments": c.reps,
            }
        )
    return rows


def measure_dnmpc(n: int, model: str, flow: str, steps: int) -> dict:
    """Closed-loop DNMPC steps on the swarm scenario of n agents (see the module doc)."""
    cfg = swarmpc.load_config(swarm(model, n))
    text, name = resolve_controller("auto", cfg)
    controller = json.loads(text)
    if flow == "concurrent":
        controller["flow"] = {"mode": "concurrent"}
    world = swarmpc.World(cfg)
    t0 = time.perf_counter()
    dnmpc = _core.Dnmpc(cfg, json.dumps(controller))
    t_build = time.perf_counter() - t0
    dnmpc.reset()
    u, _ = dnmpc.act(world)  # cold start: untimed
    world.step(u)
    # the corner agents (fewest lattice neighbours): the same local situations at every N >= 8
    fewest = min(len(nb) for nb in cfg.neighbours)
    corner = [len(nb) == fewest for nb in cfg.neighbours]
    step_s, solves, corner_solves, rows = [], [], [], []
    for _ in range(steps):
        t = time.perf_counter()
        u, diag = dnmpc.act(world)
        step_s.append(time.perf_counter() - t)
        for i, r in enumerate(diag["reports"]):
            solves.append(r["wall_time_s"])
            rows.append(r["qp_rows"])
            if corner[i]:
                corner_solves.append(r["wall_time_s"])
        world.step(u)
    h = cfg.control_period
    med = float(np.median(solves))
    return {
        "n": n,
        "model": model,
        "flow": flow,
        "controller": name,
        "obstacles": len(cfg.obstacles),
        "build_s": t_build,
        "step_s": float(np.median(step_s)),
        "solve_median_s": med,
        "solve_p90_s": float(np.percentile(solves, 90)),
        "solve_max_s": float(np.max(solves)),
        "corner_agents": sum(corner),
        "corner_solve_median_s": float(np.median(corner_solves)),
        "qp_rows_mean": float(np.mean(rows)),
        "per_agent_step_s": float(np.median(step_s)) / n,
        "h": h,
        "ratio_h20": med / (h / 20.0),
        "steps": steps,
    }


def slope(rows: list[dict], key: str, lo: int, hi: int | None = None) -> float | None:
    pts = [(math.log(r["n"]), math.log(r[key])) for r in rows if r["n"] >= lo and (hi is None or r["n"] <= hi)]
    if len(pts) < 2:
        return None
    x = np.array([p[0] for p in pts])
    y = np.array([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def segments_for(n: int, window: int, warm: int, quick: bool) -> int:
    """Segments per window: about `budget` agent-steps (warm-up and timed) per window at
    every N, at most 200 segments."""
    budget = 1.0e5 if quick else 4.0e5
    return max(1, min(200, round(budget / (n * (window + warm)))))


def plot(results: dict, dnmpc: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (2 if results else 0) + (1 if dnmpc else 0)
    fig, ax = plt.subplots(1, panels, figsize=(5 * panels, 4), squeeze=False)
    ax = ax[0]
    for model, rows in results.items():
        ns = [r["n"] for r in rows]
        for key, style in (("world_s", "-o"), ("task_s", "--s")):
            ax[0].loglog(ns, [r[key] * 1e3 for r in rows], style, label=f"{model} {key[:-2]}")
            ax[1].semilogx(ns, [r[key] * 1e6 / r["n"] for r in rows], style, label=f"{model} {key[:-2]}")
    if results:
        ax[0].set_xlabel("agents N")
        ax[0].set_ylabel("ms per step")
        ax[1].set_xlabel("agents N")
        ax[1].set_ylabel("µs per agent-step")
    if dnmpc:
        a = ax[-1]
        for (model, flow), rows in dnmpc.items():
            ns = [r["n"] for r in rows]
            style = "-o" if flow == "sequential" else "--s"
            (line,) = a.loglog(
                ns, [r["solve_median_s"] * 1e3 for r in rows], style, label=f"{model} {flow}: solve median"
            )
            a.loglog(
                ns,
                [r["per_agent_step_s"] * 1e3 for r in rows],
                style,
                color=line.get_color(),
                alpha=0.35,
                label=f"{model} {flow}: step / N",
            )
        a.set_xticks(DNMPC_SIZES, [str(n) for n in DNMPC_SIZES])
        a.minorticks_off()
        h = next(iter(dnmpc.values()))[0]["h"]
        a.axhline(h / 20 * 1e3, color="k", lw=0.8, ls=":", label="h/20")
        a.set_xlabel("agents N")
        a.set_ylabel("DNMPC ms per agent")
        a.set_title("DNMPC swarms")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle("swarmpc: one step against N (h 0.1 s)")
    fig.tight_layout()
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path, dpi=120)
    print(f"plot written to {path}")


def dnmpc_section(quick: bool, models: list[str], max_n: int) -> dict:
    steps = 3 if quick else 20
    print(
        f"\n## DNMPC step against N: swarm scenarios (scripts/make_scenarios.py), default controllers, "
        f"{steps} timed steps after an untimed first one"
    )
    out: dict = {}
    for model in models:
        for flow in ("sequential", "concurrent"):
            print(f"\n### {model}, {flow} flow")
            print(
                f"{'N':>4s} {'obst':>5s} {'step ms':>9s} {'step/N ms':>10s} {'solve med ms':>13s} {'p90 ms':>8s} "
                f"{'max ms':>8s} {'med/(h/20)':>11s} {'QP rows':>8s} {'corners':>8s} {'corner med ms':>14s}"
            )
            rows = []
            for n in (s for s in DNMPC_SIZES if s <= max_n):
                r = measure_dnmpc(n, model, flow, steps)
                rows.append(r)
                print(
                    f"{n:4d} {r['obstacles']:5d} {1e3 * r['step_s']:9.2f} {1e3 * r['per_agent_step_s']:10.3f} "
                    f"{1e3 * r['solve_median_s']:13.3f} {1e3 * r['solve_p90_s']:8.3f} {1e3 * r['solve_max_s']:8.2f} "
                    f"{r['ratio_h20']:11.2f} {r['qp_rows_mean']:8.0f} {r['corner_agents']:8d} "
                    f"{1e3 * r['corner_solve_median_s']:14.3f}",
                    flush=True,
                )
            out[(model, flow)] = rows
            s_med = slope(rows, "solve_median_s", 8, 64)
            s_step = slope(rows, "per_agent_step_s", 8, 64)
            s_corner = slope(rows, "corner_solve_median_s", 8, 64)
            s_rows = slope(rows, "qp_rows_mean", 8, 64)
            if s_med is not None and s_step is not None and s_corner is not None and s_rows is not None:
                big = rows[-1]
                print(
                    f"per-agent cost, log-log slope N = 8..{big['n']}: solve median {s_med:+.3f}, step / N {s_step:+.3f}, "
                    f"corner agents' solve median {s_corner:+.3f}, QP rows {s_rows:+.3f} "
                    f"(0: flat); solve median at N = {big['n']}: {1e3 * big['solve_median_s']:.2f} ms = "
                    f"{big['ratio_h20']:.2f} x h/20 (h/20 = {1e3 * big['h'] / 20:.1f} ms)"
                )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps per N")
    ap.add_argument("--max-n", type=int, default=max(SIZES))
    ap.add_argument("--models", default="unicycle,rigid_body")
    ap.add_argument("--plot", default="out/scale.png", help="where the plot goes ('' for none)")
    ap.add_argument("--json", default="", help="write the measured rows to this file")
    ap.add_argument("--part", choices=("all", "world", "dnmpc"), default="all", help="which sections to run")
    ap.add_argument("--warm", type=int, default=10, help="untimed steps after each reset (world and task step)")
    ap.add_argument("--window", type=int, default=40, help="timed steps per segment (world and task step)")
    args = ap.parse_args()
    print(
        f"# swarmpc {swarmpc.__version__} scale, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}, load average "
        + " ".join(f"{x:.2f}" for x in os.getloadavg())
    )
    results: dict[str, list[dict]] = {}
    for model in args.models.split(",") if args.part != "dnmpc" else []:
        print(
            f"\n## {model}: lattice swarm, h 0.1 s, 2 substeps, 12 rays; steps {args.warm + 1}..{args.warm + args.window} "
            "of an episode timed at every N"
        )
        print(
            f"{'N':>6s} {'obst':>5s} {'nbrs':>5s} {'build s':>8s} {'world ms':>10s} {'task ms':>10s} {'world us/ag':>12s} "
            f"{'task us/ag':>11s}"
        )
        sizes = [s for s in SIZES if s <= args.max_n]
        cases = [
            Case(n, model, args.window, args.warm, segments_for(n, args.window, args.warm, args.quick)) for n in sizes
        ]
        rows = measure_all(cases)
        for r in rows:
            n = r["n"]
            r["obstacles"] = len(lattice(n, model)["obstacles"])
            r["neighbours_per_agent"] = lattice_neighbours(n, model)
            print(
                f"{n:6d} {r['obstacles']:5d} {r['neighbours_per_agent']:5.2f} {r['build_s']:8.2f} {1e3 * r['world_s']:10.3f} {1e3 * r['task_s']:10.3f} "
                f"{1e6 * r['world_s'] / n:12.2f} {1e6 * r['task_s'] / n:11.2f}",
                flush=True,
            )
        del cases
        results[model] = rows
        big = rows[-1]
        base = next((r for r in rows if r["n"] == 100), None)
        for key, label in (("world_s", "world step"), ("task_s", "task step")):
            s = slope(rows, key, 100)
            if s is None or base is None:
                continue
            per = (big[key] / big["n"]) / (base[key] / base["n"])
            part = key.removesuffix("_s")
            by_round = [
                slope([{"n": r["n"], key: r["rounds"][k][part]} for r in rows], key, 100) for k in range(ROUNDS)
            ]
            print(
                f"{label}: log-log slope N = 100..{big['n']}: {s:.3f} (target <= 1.1: {'met' if s <= 1.1 else 'missed'}); "
                f"per-agent cost at N = {big['n']} / N = 100: {per:.2f}x (target <= 1.5x: {'met' if per <= 1.5 else 'missed'}); "
                f"slope of each round: " + ", ".join(f"{x:.3f}" for x in by_round if x is not None)
            )

    dnmpc = dnmpc_section(args.quick, args.models.split(","), args.max_n) if args.part != "world" else {}

    if args.json:
        os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
        with open(args.json, "w") as f:
            json.dump({"world": results, "dnmpc": {f"{m} {fl}": rows for (m, fl), rows in dnmpc.items()}}, f, indent=1)
    if args.plot:
        plot(results, dnmpc, args.plot)
    print("load average at the end: " + " ".join(f"{x:.2f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()
