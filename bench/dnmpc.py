#!/usr/bin/env python3
"""DNMPC benchmark: the Rust controller (SCP; its QPs solved by the stage-structured
interior point of src/mpc/qp/, Clarabel as the fallback) against the same
FHOCP formulated in CasADi and solved by IPOPT (bench/casadi_fhocp.py).

Both controllers drive the same plant (a `swarmpc.World`: Rapier, same disturbance,
same seed) in the paper's sequential flow, each agent reading only its local view and
the plans its predecessors published. Printed: per-solve wall time (median, p90, max)
for the paper scenario and a 6-DOF scenario with horizon 10 (the two-sphere scenario of
tests/mpc_timing.rs with configs/controllers/rigid_body_dnmpc.json), the whole paper
closed loop, the speed-up ratios, both controllers' violation counts at substep
resolution and whether goals were reached, and the issue's targets.

    PYTHONPATH=env OPENBLAS_NUM_THREADS=1 python bench/dnmpc.py [--quick] [--check] [--json OUT]

Without casadi installed it prints that and the Rust numbers only (exit 0).
"""

from __future__ import annotations

import os

# One thread for both controllers (set before numpy / casadi / swarmpc load).
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import swarmpc
from swarmpc import _core
from swarmpc.rewards import KINDS

ROOT = Path(__file__).resolve().parent.parent
PAPER_SCENARIO = ROOT / "configs" / "scenarios" / "paper_unicycle.json"
PAPER_CONTROLLER = ROOT / "configs" / "controllers" / "paper_dnmpc.json"
RIGID_CONTROLLER = ROOT / "configs" / "controllers" / "rigid_body_dnmpc.json"
# The 6-DOF timing scenario of tests/mpc_timing.rs (two spheres, one obstacle).
RIGID_SCENARIO = """{"name": "two_spheres", "workspace": {"center": [0, 0, 0], "radius": 10},
  "agents": [
    {"radius": 0.5, "sensing_range": 3.0, "input_bound": 10, "initial": [-2, 0, 0, 0, 0, 0], "goal": [2, 0.5, 0.3, 0, 0, 0.2]},
    {"radius": 0.5, "sensing_range": 3.0, "input_bound": 10, "initial": [-0.8, 0, 0, 0, 0, 0], "goal": [3.2, 0.5, 0, 0, 0, 0]}
  ],
  "obstacles": [{"center": [0.5, 0.2, 0], "radius": 0.4}],
  "disturbance": {"model": "uniform", "bound": 0.0001},
  "timing": {"control_period": 0.1, "substeps": 10}}"""
PAPER_MATLAB_SECONDS = 1340.0

IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.linear_solver": "mumps",
    "ipopt.tol": 1e-6,
    "ipopt.acceptable_tol": 1e-4,
    "ipopt.max_iter": 200,
}
IPOPT_WARM = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-4,
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
}

try:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import casadi  # noqa: F401
    from casadi_fhocp import CasadiAgent

    CASADI_ERROR = None
except ImportError as exc:  # pragma: no cover - depends on the environment
    CasadiAgent = None  # type: ignore[assignment,misc]
    CASADI_ERROR = str(exc)


# --------------------------------------------------------------------------- helpers


def pct(values: list[float]) -> dict[str, float]:
    """Median, p90, max with the rule of src/rollout/ (sorted, index round((n−1)q))."""
    t = sorted(values)
    if not t:
        return {"median": float("nan"), "p90": float("nan"), "max": float("nan"), "n": 0}

    def pick(q):
        return t[round((len(t) - 1) * q)]

    return {"median": pick(0.5), "p90": pick(0.9), "max": t[-1], "n": len(t)}


def violations(metrics: dict) -> dict[str, dict[str, int]]:
    tot = metrics["totals"]
    return {
        k: {"hard": int(tot[k]["hard_violating_substeps"]), "tight": int(tot[k]["tight_violating_substeps"])}
        for k in KINDS
        if k in tot
    }


def goals(metrics: dict) -> list[bool]:
    return [bool(a["goal_reached"]) for a in metrics["agents"]]


def controller_text(path: Path, steps_override: dict | None = None) -> str:
    c = json.loads(path.read_text())
    if steps_override:
        c["solver"] = dict(c.get("solver", {}), **steps_override)
    return json.dumps(c)


# --------------------------------------------------------------------------- the two controllers


def run_rust(cfg: Any, controller: Path, steps: int, seed: int | None) -> dict:
    """The Rust DNMPC closed loop via the Python API, timed as the whole call."""
    t0 = time.perf_counter()
    run = swarmpc.run_dnmpc(cfg, str(controller), steps=steps, seed=seed)
    wall = time.perf_counter() - t0
    solves = [float(r["wall_time_s"]) for r in run.reports()]
    m = run.episode_metrics
    status: dict[str, int] = {}
    for r in run.reports():
        status[r["status"]] = status.get(r["status"], 0) + 1
    return {
        "closed_loop_s": wall,
        "solve_s": pct(solves),
        "solves": solves,
        "violations": violations(m),
        "goals": goals(m),
        "all_goals": bool(m["all_goals_reached"]),
        "status": status,
        "fallbacks": run.fallback_counts(),
        "steps": steps,
    }


def build_casadi(cfg: Any, controller: Path, dual: bool, jit: bool, guard: bool = True) -> tuple[list, dict, float]:
    text = controller.read_text()
    ctrl = _core.controller_settings(text)  # every default as the core fills it in
    t0 = time.perf_counter()
    cert = _core.certify(cfg, text)
    opts = dict(IPOPT_OPTIONS, **(IPOPT_WARM if dual else {}))
    n_obs = max(1, int(np.asarray(cfg.obstacles).reshape(-1, 4).shape[0]))
    agents = [
        CasadiAgent(cfg, ctrl, cert, i, n_obs, opts, dual_warm_start=dual, jit=jit, guard=guard)
        for i in range(cfg.n_agents)
    ]
    return agents, ctrl, time.perf_counter() - t0


def order_of(ctrl: dict, n: int) -> list[int]:
    flow = ctrl.get("flow", {})
    return list(flow.get("order") or range(n))


class CasadiPolicy:
    """The CasADi/IPOPT agents as a policy: sequential flow over the world's local views,
    each agent's plan published at once (later agents of the step use it)."""

    def __init__(self, agents: list, order: list[int]) -> None:
        self.agents, self.order = agents, order
        self.infos: list[dict] = []

    def reset(self, world: Any, seed: int | None = None) -> None:
        self.world = world
        self.plans: list = [None] * len(self.agents)

    def act(self, observations: Any = None) -> np.ndarray:
        u = np.zeros((self.world.n_agents, self.world.n_input))
        for i in self.order:
            ui, plan, info = self.agents[i].solve(self.world.local_view(i), self.plans)
            self.plans[i] = plan
            u[i] = ui
            self.infos.append(info)
        return u


def run_casadi(
    cfg: Any, controller: Path, steps: int, seed: int | None, dual: bool, jit: bool, guard: bool = True
) -> dict:
    """The CasADi/IPOPT DNMPC closed loop on a World: sequential flow, local views."""
    t0 = time.perf_counter()
    agents, ctrl, build = build_casadi(cfg, controller, dual, jit, guard)
    policy = CasadiPolicy(agents, order_of(ctrl, cfg.n_agents))
    run = swarmpc.run_policy(cfg, policy, steps=steps, seed=seed, controller=None, name="casadi", sensed_points=False)
    wall = time.perf_counter() - t0
    infos = policy.infos
    m = run.episode_metrics
    status: dict[str, int] = {}
    for r in infos:
        status[r["status"]] = status.get(r["status"], 0) + 1
    return {
        "closed_loop_s": wall,
        "build_s": build,
        "solve_s": pct([r["wall_time_s"] for r in infos]),
        "solver_call_s": pct([r["solver_call_s"] for r in infos]),
        "iterations": pct([float(r["iterations"]) for r in infos]),
        "solves": [r["wall_time_s"] for r in infos],
        "violations": violations(m),
        "goals": goals(m),
        "all_goals": bool(m["all_goals_reached"]),
        "status": status,
        "fallbacks": {k: sum(r["fallback"] == k for r in infos) for k in ("kept_candidate", "solver_failed")},
        "max_first_interval_slack": max(
            (r["max_first_interval_slack"] for r in infos if r["max_first_interval_slack"] is not None), default=0.0
        ),
        "solves_with_dropped_obstacles": sum(r["dropped_obstacles"] > 0 for r in infos),
        "steps": steps,
        "nlp_size": {"variables": agents[0].n_x, "constraints": agents[0].n_g, "parameters": agents[0].n_p},
    }


# --------------------------------------------------------------------------- agreement check


def check(cfg: Any, controller: Path, seed: int | None, dual: bool, label: str, later_step: int) -> list[dict]:
    """One control step from the same state, Rust against IPOPT.

    - t = 0, the Rust controller as configured (sequential flow: each controller passes
      its own fresh plans on);
    - t = 0 and t = later_step·h with a converged SCP (200 iterations) and the concurrent
      flow from a fresh controller (no previous solution, no plans: every agent of both
      controllers sees exactly the same information). The later state is reached by
      replaying the Rust closed loop's inputs in a fresh World (deterministic), so that
      obstacles are in the local views.
    """
    rows = []
    agents, ctrl, _ = build_casadi(cfg, controller, dual, False)
    order = order_of(ctrl, cfg.n_agents)
    replay = swarmpc.run_dnmpc(cfg, str(controller), steps=later_step, seed=seed).inputs
    variants = [
        ("t=0, as configured", False),
        ("t=0, converged, concurrent", False),
        (f"t={later_step * cfg.control_period:g}s, converged, concurrent", True),
    ]
    for variant, later in variants:
        c = json.loads(controller.read_text())
        if "converged" in variant:
            c["solver"] = dict(c.get("solver", {}), max_iterations=200, time_budget=100.0, tolerance=1e-10)
            c["flow"] = {"mode": "concurrent"}
        world = _core.World(cfg)
        world.reset(seed)
        if later:
            for u in replay:
                world.step(np.ascontiguousarray(u, dtype=np.float64))
        rust = _core.Dnmpc(cfg, json.dumps(c))
        rust.reset(seed)
        ur, diag = rust.act(world)
        for a in agents:
            a.prev = None
        plans: list = [None] * cfg.n_agents
        for i in order:
            view = world.local_view(i)
            ui, plan, info = agents[i].solve(view, plans)
            if variant == "t=0, as configured":
                plans[i] = plan
            rep = diag["reports"][i]
            rows.append(
                {
                    "case": label,
                    "variant": variant,
                    "agent": i,
                    "obstacles_in_view": len(view["obstacles"]),
                    "u_rust": [float(x) for x in ur[i]],
                    "u_casadi": [float(x) for x in ui],
                    "du_norm": float(np.linalg.norm(ur[i] - ui)),
                    "du_rel": float(np.linalg.norm(ur[i] - ui) / max(np.linalg.norm(ui), 1e-12)),
                    "cost_rust": float(rep["cost"]),
                    "cost_casadi": info["cost"],
                    "merit_rust": float(rep["merit"]),
                    "merit_casadi": info["merit"],
                    "rust_status": rep["status"],
                    "rust_scp_iterations": int(rep["scp_iterations"]),
                    "ipopt_status": info["status"] + (f" ({info['fallback']})" if info["fallback"] else ""),
                }
            )
    return rows


# --------------------------------------------------------------------------- output


def ms(x: float) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{1e3 * x:.3f}"


def print_report(res: dict) -> None:
    print()
    print("== per-solve wall time [ms] (one agent's FHOCP, whole solve call) ==")
    print(f"{'case':<34}{'controller':<16}{'n':>6}{'median':>11}{'p90':>11}{'max':>11}")
    for case in ("paper", "rigid"):
        for ctl in ("rust", "casadi"):
            r = res.get(case, {}).get(ctl)
            if not r:
                continue
            s = r["solve_s"]
            name = res[case]["label"]
            print(f"{name:<34}{ctl:<16}{s['n']:>6}{ms(s['median']):>11}{ms(s['p90']):>11}{ms(s['max']):>11}")
            if ctl == "casadi":
                c = r["solver_call_s"]
                print(
                    f"{'':<34}{'  nlpsol call':<16}{c['n']:>6}{ms(c['median']):>11}{ms(c['p90']):>11}{ms(c['max']):>11}"
                    f"   (IPOPT iterations median {r['iterations']['median']:.0f}, max {r['iterations']['max']:.0f})"
                )
    print()
    print("== closed loop (whole call, one core; CasADi: incl. certificate + NLP build) ==")
    for case in ("paper", "rigid"):
        d = res.get(case, {})
        for ctl in ("rust", "casadi"):
            r = d.get(ctl)
            if not r:
                continue
            extra = f" (build {r['build_s']:.3f} s)" if ctl == "casadi" else ""
            reps = ""
            if r.get("repeats"):
                reps = "  (median of runs " + ", ".join(f"{x:.3f}" for x in r["repeats"]) + " s)"
            print(f"{d['label']:<34}{ctl:<8}{r['closed_loop_s']:>9.3f} s{extra}{reps}")
    print()
    print("== speed-ups (CasADi/IPOPT time ÷ Rust time) ==")
    for case in ("paper", "rigid"):
        d = res.get(case, {})
        if d.get("rust") and d.get("casadi"):
            r, c = d["rust"], d["casadi"]
            print(
                f"{d['label']:<34}solve median {c['solve_s']['median'] / r['solve_s']['median']:8.1f}x   "
                f"p90 {c['solve_s']['p90'] / r['solve_s']['p90']:8.1f}x   "
                f"closed loop {c['closed_loop_s'] / r['closed_loop_s']:8.1f}x"
            )
    print()
    print("== violating substeps (hard: margin <= 0 / tight: margin < eps) and goals ==")
    for case in ("paper", "rigid"):
        d = res.get(case, {})
        for ctl in ("rust", "casadi"):
            r = d.get(ctl)
            if not r:
                continue
            v = r["violations"]
            cells = "  ".join(f"{k} {v[k]['hard']}/{v[k]['tight']}" for k in KINDS if k in v)
            print(f"{d['label']:<34}{ctl:<8}{cells}  goals {sum(r['goals'])}/{len(r['goals'])}")
        for ctl in ("rust", "casadi"):
            r = d.get(ctl)
            if r:
                fb = r["fallbacks"]
                extra = ""
                if ctl == "casadi":
                    extra = (
                        f"  max first-interval slack {r['max_first_interval_slack']:.3g} m"
                        f"  solves with more obstacle estimates than slots {r['solves_with_dropped_obstacles']}"
                    )
                print(f"{'':<34}{ctl:<8}status {r['status']}  fallbacks {fb}{extra}")
    print()
    print("== targets ==")
    for t in res["targets"]:
        print(f"  [{'met' if t['met'] else 'MISSED' if t['met'] is not None else 'n/a'}] {t['name']}: {t['value']}")


def print_check(rows: list[dict]) -> None:
    print()
    print("== agreement at the first control step (same state, same information) ==")
    print(
        f"{'case':<8}{'variant':<32}{'obs':>4}{'agent':>6}  {'u_rust':<26}{'u_casadi':<26}{'|du|':>9}{'J_rust':>10}{'J_ipopt':>10}"
        f"{'merit_rust':>12}{'merit_ipopt':>12}  rust status (SCP its) / ipopt"
    )
    for r in rows:

        def fu(u):
            return "[" + ", ".join(f"{x:+.4f}" for x in u[:3]) + (", …]" if len(u) > 3 else "]")

        print(
            f"{r['case']:<8}{r['variant']:<32}{r['obstacles_in_view']:>4}{r['agent']:>6}  {fu(r['u_rust']):<26}{fu(r['u_casadi']):<26}"
            f"{r['du_norm']:>9.2e}{r['cost_rust']:>10.4f}{r['cost_casadi']:>10.4f}{r['merit_rust']:>12.4f}"
            f"{r['merit_casadi']:>12.4f}  {r['rust_status']} ({r['rust_scp_iterations']}) / {r['ipopt_status']}"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="short runs (paper 3 s, 6-DOF 15 steps)")
    ap.add_argument("--duration", type=float, default=None, help="paper closed loop length [s] (default 10)")
    ap.add_argument("--rigid-steps", type=int, default=None, help="6-DOF closed-loop steps (default 50)")
    ap.add_argument(
        "--repeat",
        type=int,
        default=3,
        help="paper closed-loop runs of each controller, alternating (the medians are compared)",
    )
    ap.add_argument("--seed", type=int, default=None, help="world seed (default: the scenario's)")
    ap.add_argument("--check", action="store_true", help="print the first-step agreement check")
    ap.add_argument("--primal-only", action="store_true", help="IPOPT warm start without multipliers")
    ap.add_argument(
        "--no-guard",
        action="store_true",
        help="apply IPOPT's solution even where its merit is worse than the shifted candidate's",
    )
    ap.add_argument("--jit", action="store_true", help="JIT-compile the CasADi functions (needs a C compiler)")
    ap.add_argument("--no-casadi", action="store_true", help="Rust numbers only (as without casadi installed)")
    ap.add_argument("--json", metavar="OUT", help="write the numbers as JSON")
    args = ap.parse_args(argv)
    global CASADI_ERROR
    if args.no_casadi and CASADI_ERROR is None:
        CASADI_ERROR = "--no-casadi"
    duration = args.duration if args.duration is not None else (3.0 if args.quick else 10.0)
    rigid_steps = args.rigid_steps if args.rigid_steps is not None else (15 if args.quick else 50)
    dual = not args.primal_only

    paper_cfg = swarmpc.load_config(PAPER_SCENARIO)
    rigid_cfg = _core.Config.from_json(RIGID_SCENARIO)
    paper_steps = round(duration / paper_cfg.control_period)
    res: dict[str, Any] = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "threads": {v: os.environ.get(v) for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "RAYON_NUM_THREADS")},
        },
        "paper": {"label": f"paper unicycles ({duration:g} s, N=6)"},
        "rigid": {"label": f"6-DOF two spheres ({rigid_steps} steps, N=10)"},
    }
    res["machine"]["loadavg_start"] = list(os.getloadavg())
    print(
        f"swarmpc DNMPC benchmark: Rust SCP (structured IPM, Clarabel fallback) vs CasADi/IPOPT; {res['machine']['platform']}, "
        f"{os.cpu_count()} CPUs visible, load average {os.getloadavg()[0]:.2f}; threads {res['machine']['threads']} "
        "(both controllers single-threaded: Rust sequential flow, IPOPT/MUMPS with one BLAS thread)"
    )
    if CASADI_ERROR is None:
        import casadi as ca

        res["casadi_version"] = ca.__version__
        opts = dict(IPOPT_OPTIONS, **(IPOPT_WARM if dual else {}))
        print(
            f"casadi {ca.__version__}; IPOPT options {opts}; "
            f"warm start: shifted primal{' + shifted multipliers (lam_g, lam_x)' if dual else ''}; "
            f"jit {'on' if args.jit else 'off'}; "
            + (
                "IPOPT's solution applied as returned"
                if args.no_guard
                else "IPOPT's solution applied unless the shifted candidate has a lower merit"
            )
        )
        res["ipopt_options"] = opts
    else:
        print(
            f"casadi is not installed ({CASADI_ERROR}): printing the Rust numbers only "
            "(pip install 'swarmpc[bench]' or pip install casadi)"
        )

    # Both controllers drive a World, whose boundary tiles are built once per process and
    # shared: build them before any timing, so that neither side pays for it (it used to
    # fall in the first Rust run only).
    for c in (paper_cfg, rigid_cfg):
        _core.World(c)
    # The paper closed loop, timed as the whole call, R times with the two controllers
    # alternating so that both see the same machine load; the ratio is that of the
    # medians (one run of each moves by ±20 % on this shared machine). The tables of
    # solve times and violations come from the first run of each.
    rust_reps: list[float] = []
    casadi_reps: list[float] = []
    for rep in range(max(1, args.repeat)):
        print(
            f"running Rust paper closed loop ({paper_steps} steps), run {rep + 1}/{max(1, args.repeat)} ...", flush=True
        )
        r = run_rust(paper_cfg, PAPER_CONTROLLER, paper_steps, args.seed)
        rust_reps.append(r["closed_loop_s"])
        res["paper"].setdefault("rust", r)
        if CASADI_ERROR is None:
            print(f"running CasADi/IPOPT paper closed loop ({paper_steps} steps), run {rep + 1} ...", flush=True)
            c = run_casadi(paper_cfg, PAPER_CONTROLLER, paper_steps, args.seed, dual, args.jit, not args.no_guard)
            casadi_reps.append(c["closed_loop_s"])
            res["paper"].setdefault("casadi", c)
    res["paper"]["rust"]["repeats"] = rust_reps
    res["paper"]["rust"]["closed_loop_s"] = float(np.median(rust_reps))
    if casadi_reps:
        res["paper"]["casadi"]["repeats"] = casadi_reps
        res["paper"]["casadi"]["closed_loop_s"] = float(np.median(casadi_reps))
    print(f"running Rust 6-DOF closed loop ({rigid_steps} steps) ...", flush=True)
    res["rigid"]["rust"] = run_rust(rigid_cfg, RIGID_CONTROLLER, rigid_steps, args.seed)
    if CASADI_ERROR is None:
        print(f"running CasADi/IPOPT 6-DOF closed loop ({rigid_steps} steps) ...", flush=True)
        res["rigid"]["casadi"] = run_casadi(
            rigid_cfg, RIGID_CONTROLLER, rigid_steps, args.seed, dual, args.jit, not args.no_guard
        )

    rp, rr = res["paper"]["rust"], res["rigid"]["rust"]
    cp = res["paper"].get("casadi")
    targets = [
        {
            "name": "paper closed loop >= 20x faster than CasADi/IPOPT (same process, whole call, medians)",
            "value": f"{cp['closed_loop_s'] / rp['closed_loop_s']:.1f}x" if cp else "n/a (no casadi)",
            "met": (cp["closed_loop_s"] / rp["closed_loop_s"] >= 20.0) if cp else None,
        },
        {
            "name": f"paper closed loop ({duration:g} s) near 0.134 s on one core (10,000x the paper's 1340 s)",
            "value": f"{rp['closed_loop_s']:.3f} s = {PAPER_MATLAB_SECONDS / rp['closed_loop_s']:.0f}x the paper's 1340 s"
            + ("" if duration == 10.0 else " (not the 10 s run)"),
            "met": (rp["closed_loop_s"] <= 0.134) if duration == 10.0 else None,
        },
        {
            "name": "unicycle solve median <= 0.5 ms",
            "value": f"{ms(rp['solve_s']['median'])} ms",
            "met": rp["solve_s"]["median"] <= 0.5e-3,
        },
        {
            "name": "6-DOF solve median <= 2 ms",
            "value": f"{ms(rr['solve_s']['median'])} ms",
            "met": rr["solve_s"]["median"] <= 2e-3,
        },
    ]
    res["targets"] = targets
    res["machine"]["loadavg_end"] = list(os.getloadavg())
    print_report(res)
    print(
        f"\nload average (1 min) at start {res['machine']['loadavg_start'][0]:.2f}, at end "
        f"{res['machine']['loadavg_end'][0]:.2f} on {os.cpu_count()} CPUs (timings are noisy on a shared machine)"
    )

    if args.check:
        if CASADI_ERROR is None:
            rows = check(paper_cfg, PAPER_CONTROLLER, args.seed, dual, "paper", 6)
            rows += check(rigid_cfg, RIGID_CONTROLLER, args.seed, dual, "6-DOF", 10)
            res["check"] = rows
            print_check(rows)
        else:
            print("\n--check needs casadi")

    if args.json:
        out = {k: v for k, v in res.items()}
        for case in ("paper", "rigid"):
            for ctl in ("rust", "casadi"):
                if ctl in out[case]:
                    out[case][ctl] = {k: v for k, v in out[case][ctl].items()}
        Path(args.json).write_text(json.dumps(out, indent=1, default=float))
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
