"""Writing a run's files (trajectories, distances, solver diagnostics, metrics as JSON
and CSV) and the summary lines `swarmpc run` prints."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .runs import RunResult


def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return "" if not math.isfinite(float(v)) else repr(float(v))
    return str(v)


def _write_csv(path: Path, header: Sequence[str], rows: Any) -> Path:
    with path.open("w", encoding="utf-8", newline="") as f:
        f.write(",".join(header) + "\n")
        for row in rows:
            f.write(",".join(_csv_value(v) for v in row) + "\n")
    return path


REPORT_FIELDS = (
    "status",
    "qp_status",
    "scp_iterations",
    "qp_iterations",
    "wall_time_s",
    "max_slack",
    "max_nominal_slack",
    "max_tightened_violation",
    "terminal_slack",
    "terminal_softened",
    "applied_interval_violation",
    "applied_safe",
    "stationarity",
    "step_norm",
    "safety_iterations",
    "candidate_violation",
    "disturbance_estimate",
    "fallback",
    "fallback_reason",
    "cost",
    "merit",
    "lyapunov",
    "solver_rebuilds",
    "qp_solver_fallbacks",
    "qp_screening_resolves",
    "qp_screened_rows",
)
MARGIN_FIELDS = ("inter_agent", "connectivity", "obstacle", "workspace", "pitch", "terminal")


def write_run(run: RunResult, out_dir: str | Path, certificate: Mapping[str, Any] | None = None) -> list[Path]:
    """Write a run's trajectories, solver diagnostics and metrics as JSON and CSV.

    ``trajectory.json``/``.csv`` (per step and agent: state, input, ‖e‖, ‖u‖, V),
    ``distances.csv`` (pair and obstacle centre distances at t_k),
    ``diagnostics.json``/``.csv`` (per step and agent: the solver report; DNMPC only),
    ``metrics.json`` (summary + the world's episode metrics) and ``metrics.csv``
    (the summary's scalars), ``certificate.json`` when given.
    """
    from .records import to_jsonable, write_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg = run.config
    names = list(cfg.agent_names)
    sn, un = list(cfg.state_names), list(cfg.input_names)
    written = [write_json(out / "trajectory.json", run.to_dict())]

    en, unorm = run.error_norms, run.input_norms

    def traj_rows() -> Any:
        for k in range(len(run.times)):
            for i in range(run.n_agents):
                u = run.inputs[k, i] if k < run.steps else [None] * len(un)
                yield [
                    k,
                    run.times[k],
                    names[i],
                    *run.states[k, i],
                    *u,
                    en[k, i],
                    unorm[k, i] if k < run.steps else None,
                    run.lyapunov[k, i] if run.lyapunov is not None else None,
                ]

    written.append(
        _write_csv(
            out / "trajectory.csv",
            ["step", "time", "agent", *sn, *un, "error_norm", "input_norm", "lyapunov"],
            traj_rows(),
        )
    )

    pd = run.pair_distances()
    od = run.obstacle_distances()
    header = (
        ["step", "time"]
        + [f"d_{names[i]}_{names[j]}" for i, j in pd]
        + [f"d_{names[i]}_O{o}" for i in range(run.n_agents) for o in range(od.shape[2])]
    )
    rows = ([k, run.times[k], *(d[k] for d in pd.values()), *od[k].ravel()] for k in range(len(run.times)))
    written.append(_write_csv(out / "distances.csv", header, rows))

    if run.diagnostics:
        written.append(
            write_json(
                out / "diagnostics.json", {"scenario": cfg.name, "controller": run.controller, "steps": run.diagnostics}
            )
        )

        def diag_rows() -> Any:
            for k, d in enumerate(run.diagnostics):
                for i, r in enumerate(d.get("reports", [])):
                    m = r.get("margins") or {}
                    extra = [
                        d.get(key, [None] * run.n_agents)[i] if i < len(d.get(key, [])) else None
                        for key in (
                            "bytes_received",
                            "paper_bandwidth_bits_per_s",
                            "measured_bandwidth_bits_per_s",
                            "detour",
                            "guided",
                        )
                    ]
                    sh = r.get("shield") or {}
                    yield [
                        k,
                        d.get("time"),
                        names[r.get("agent", i)],
                        *(r.get(f) for f in REPORT_FIELDS),
                        *(m.get(f) for f in MARGIN_FIELDS),
                        *extra,
                        d.get("dropped_messages"),
                        sh.get("status", "off"),
                        sh.get("correction"),
                        sh.get("one_step_margin"),
                    ]

        written.append(
            _write_csv(
                out / "diagnostics.csv",
                [
                    "step",
                    "time",
                    "agent",
                    *REPORT_FIELDS,
                    *(f"margin_{f}" for f in MARGIN_FIELDS),
                    "bytes_received",
                    "paper_bandwidth_bits_per_s",
                    "measured_bandwidth_bits_per_s",
                    "detour",
                    "guided",
                    "dropped_messages",
                    "shield_status",
                    "shield_correction",
                    "shield_one_step_margin",
                ],
                diag_rows(),
            )
        )

    summary = run.summary()
    written.append(write_json(out / "metrics.json", {"summary": summary, "episode_metrics": run.episode_metrics}))
    flat = _flatten(to_jsonable(summary))
    written.append(_write_csv(out / "metrics.csv", ["key", "value"], sorted(flat.items())))
    if certificate is not None:
        written.append(write_json(out / "certificate.json", certificate))
    return written


def _flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            out.update(_flatten(v, f"{prefix}{k}."))
    elif isinstance(obj, list):
        for k, v in enumerate(obj):
            out.update(_flatten(v, f"{prefix}{k}."))
    else:
        out[prefix[:-1]] = obj
    return out


def format_summary(s: Mapping[str, Any]) -> list[str]:
    """The run summary as the lines `swarmpc run` prints."""

    def f(x: Any, fmt: str = ".4f") -> str:
        return "n/a" if x is None else format(float(x), fmt)

    lines = [
        f"{s['scenario']}: {s['policy']}"
        + (f" (controller {s['controller']})" if s.get("controller") else "")
        + f", {s['steps']} steps ({s['duration']:g} s), seed {s['seed']}",
        f"  goals reached: {s['goals_reached']}/{s['n_agents']}"
        + (
            "  (time to goal: " + ", ".join(f(t, ".2f") for t in s["time_to_goal"]) + " s)"
            if s.get("time_to_goal")
            else ""
        ),
        f"  neighbour distance: min {f(s['min_neighbour_distance'])}  max {f(s['max_neighbour_distance'])}"
        f"  (bounds {f(s['collision_bound'], 'g')}, {f(s['connectivity_bound'], 'g')}); min over all pairs {f(s['min_pair_distance'])}",
        f"  obstacle centre distance: min {f(s['min_obstacle_centre_distance'])}  (bound {f(s['obstacle_bound'], 'g')})",
        f"  max |u|: {f(s['max_input_norm'])}  (u_bar {f(s['input_bound'])})",
    ]
    if "all_inside_terminal_set_from" in s:
        parts = []
        for e in s["terminal_set"]:
            if e["inside_from_time"] is not None:
                parts.append(f"from {e['inside_from_time']:.2f} s")
            else:
                parts.append(f"no (final V {e['final_lyapunov']:.3g})")
        entries = s["terminal_set"]
        if any(e["first_entry_time"] is None for e in entries):
            stay = f"{sum(e['first_entry_time'] is None for e in entries)} agent(s) never enter"
        elif s["all_stay_after_first_entry"]:
            stay = "each stays after its first entry"
        else:
            stay = "some leave again after their first entry"
        lines.append(
            f"  V_i <= eps_Omega ({f(s['terminal_set'][0]['eps_omega'], 'g')}) to the end: "
            + "; ".join(parts)
            + f"  ({stay})"
        )
    if "solve_time_s" in s:
        t = s["solve_time_s"]
        lines.append(
            f"  solve time [ms]: median {t['median'] * 1e3:.3f}  p90 {t['p90'] * 1e3:.3f}  max {t['max'] * 1e3:.3f}"
        )
        fb = s.get("fallbacks") or {}
        lines.append(
            "  fallbacks: "
            + (", ".join(f"{k} {v}" for k, v in sorted(fb.items())) or "none")
            + "; solver status: "
            + ", ".join(f"{k} {v}" for k, v in sorted(s.get("solver_status", {}).items()))
            + f"; max slack {s.get('max_slack', 0.0):.3g}"
        )
        reasons = s.get("fallback_reasons") or {}
        lines.append(
            f"  unconverged solves {s.get('unconverged_solves', 0)}; fallback solves {s.get('fallback_solves', 0)}"
            + (" (" + ", ".join(f"{k} {v}" for k, v in sorted(reasons.items())) + ")" if reasons else "")
            + f"; applied inputs violating Z_i {s.get('unsafe_applied_solves', 0)}"
            + f"; max applied residual {s.get('max_applied_violation', 0.0):.3g}"
        )
        shield = s.get("shield_status")
        if shield:
            lines.append(
                "  shield: "
                + ", ".join(f"{k} {v}" for k, v in sorted(shield.items()))
                + f"; inputs left outside the one-step rows {s.get('shield_unsafe_inputs', 0)}"
            )
    lines.append(
        "  substep-resolution margins and violating substeps (hard: margin <= 0, tight: margin < eps = "
        f"{s['epsilon']:g}):"
    )
    mins = {
        "collision": s["min_collision_margin_substep"],
        "connectivity": s["min_connectivity_margin_substep"],
        "obstacle": s["min_obstacle_margin_substep"],
        "boundary": s["min_boundary_margin_substep"],
        "singularity": s.get("min_singularity_margin_substep"),
    }
    for kind, v in s["violations_substep"].items():
        m = mins.get(kind)
        if m is None and v["hard"] == 0 and v["tight"] == 0:
            continue  # a kind this scenario does not have (no obstacles, no pitch)
        lines.append(f"    {kind:<13} hard {v['hard']:>6}  tight {v['tight']:>6}  min margin {f(m, '+.6f')}")
    lines.append(f"  contacts: {s['contacts']}")
    return lines


__all__ = ["MARGIN_FIELDS", "REPORT_FIELDS", "format_summary", "write_run"]
