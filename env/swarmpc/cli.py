"""The `swarmpc` command line.

    swarmpc validate CONFIG
    swarmpc simulate CONFIG --policy SPEC [--steps N] --out DIR [--seed S]
    swarmpc certify CONFIG [--controller C] [--json]
    swarmpc run CONFIG --policy SPEC [--controller C] [--steps N | --duration S]
                [--seed S] --out DIR
    swarmpc evaluate --suite SUITE --policies P1,P2,... [--seeds N] --out DIR
                [--workers K] [--backend local|ray] [--overwrite]

Exit codes: 0 success, 2 invalid config or usage, 1 any other swarmpc error.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._core import Config, ConfigError, SwarmpcError
from .config import load_config
from .policies import PolicySpecError, make_policy, parse_spec, policy_names
from .records import write_json
from .rewards import KINDS

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_INVALID = 2


def format_issues(err: ConfigError) -> list[str]:
    """One line per issue, `path: message` (no path for syntax/I-O errors)."""
    issues = list(getattr(err, "issues", None) or [("", str(err))])
    return [f"{path}: {message}" if path else message for path, message in issues]


def describe(cfg: Config) -> list[str]:
    """A valid config summarised: agents, model, neighbour sets, obstacles."""
    names = list(cfg.agent_names)
    centre, radius = cfg.workspace
    lines = [
        f"{cfg.name}: valid",
        f"  agents: {cfg.n_agents} ({', '.join(names)}), model {cfg.model} (state {cfg.n_state}, input {cfg.n_input})",
        f"  timing: h = {cfg.control_period:g} s, {cfg.substeps} substeps, {cfg.steps} steps, epsilon = {cfg.epsilon:g}",
        f"  workspace: centre {_vec(centre)}, radius {radius:g}",
        "  neighbour sets:",
    ]
    for i, js in enumerate(cfg.neighbours):
        lines.append(f"    N({names[i]}) = {{{', '.join(names[j] for j in js)}}}")
    obstacles = np.asarray(cfg.obstacles).reshape(-1, 4)
    lines.append(f"  obstacles: {len(obstacles)}")
    for k, (cx, cy, cz, r) in enumerate(obstacles):
        lines.append(f"    [{k}] centre {_vec((cx, cy, cz))}, radius {r:g}")
    return lines


def _vec(v: Any) -> str:
    return "[" + ", ".join(f"{float(x):g}" for x in v) + "]"


def _load_or_report(path: str) -> Config | None:
    try:
        return load_config(path)
    except ConfigError as e:
        lines = format_issues(e)
        issues = list(getattr(e, "issues", None) or [])
        if len(issues) == 1 and not issues[0][0]:
            # A problem with the file as a whole (unreadable, not UTF-8, not JSON): one line.
            message = issues[0][1]
            print(message if path in message else f"{path}: invalid, {message}")
            return None
        print(f"{path}: invalid, {len(lines)} problem(s)")
        for line in lines:
            print(f"  {line}")
        return None


def _bad_out(out: Path) -> str | None:
    """Why `out` cannot be the output directory (it, or a folder above it, is an existing
    file that is not a directory), or None."""
    for p in (out, *out.parents):
        if p.exists() or p.is_symlink():
            if not p.is_dir():
                what = "is" if p == out else f"lies under {p}, which is"
                return f"swarmpc: --out {out} {what} an existing file, not a directory; pass a directory path"
            return None
    return None


def cmd_validate(args: argparse.Namespace) -> int:
    cfg = _load_or_report(args.config)
    if cfg is None:
        return EXIT_INVALID
    print("\n".join(describe(cfg)))
    return EXIT_OK


def violation_summary(metrics: dict[str, Any]) -> list[str]:
    """Per kind: hard and ε-tightened violating substeps and the minimum margin."""
    lines = []
    totals = metrics.get("totals", {})
    for kind in KINDS:
        t = totals.get(kind)
        if t is None:
            continue
        m = t.get("min")
        m_txt = "n/a" if m is None or not np.isfinite(m) else f"{m:+.6f}"
        lines.append(
            f"  {kind:<13} hard {t.get('hard_violating_substeps', 0):>6}  "
            f"tight {t.get('tight_violating_substeps', 0):>6}  min margin {m_txt}"
        )
    agents = metrics.get("agents", [])
    reached = sum(1 for a in agents if a.get("goal_reached"))
    lines.append(f"  goals reached: {reached}/{len(agents)}; contacts: {len(metrics.get('contacts', []))}")
    return lines


def cmd_simulate(args: argparse.Namespace) -> int:
    cfg = _load_or_report(args.config)
    if cfg is None:
        return EXIT_INVALID
    steps = cfg.steps if args.steps is None else args.steps
    if steps < 0:
        print(f"--steps must be >= 0, got {steps}", file=sys.stderr)
        return EXIT_INVALID
    out = Path(args.out)
    problem = _bad_out(out)
    if problem:
        print(problem, file=sys.stderr)
        return EXIT_INVALID
    out.mkdir(parents=True, exist_ok=True)

    from .runs import run_policy

    run = run_policy(
        cfg,
        make_policy(args.policy),
        steps=steps,
        seed=args.seed,
        controller=None,
        name=args.policy,
        sensed_points=False,
    )
    metrics = run.episode_metrics

    meta = {
        "scenario": cfg.name,
        "config": str(args.config),
        "policy": args.policy,
        "seed": args.seed,
        "control_period": cfg.control_period,
        "steps": steps,
    }
    trajectory = {
        "agents": list(cfg.agent_names),
        "times": run.times,
        "positions": run.positions,
        "states": run.states,
        "actions": run.inputs,
        "applied": run.applied,
        "saturated": run.saturated,
    }
    write_json(out / "trajectory.json", {**meta, **trajectory})
    write_json(out / "metrics.json", {**meta, **metrics})

    from .plotting import plot_top_view

    plot_top_view(
        cfg,
        run.positions,
        out / "trajectories.png",
        title=f"{cfg.name}: {args.policy}, {steps} steps ({steps * cfg.control_period:g} s), top view",
    )

    print(f"{cfg.name}: {args.policy}, {steps} steps, t = {run.times[-1]:g} s -> {out}/")
    print("\n".join(violation_summary(metrics)))
    return EXIT_OK


def _report_controller(args: argparse.Namespace, err: ConfigError) -> int:
    """A controller config that is unknown, invalid, or does not fit the scenario."""
    print(f"controller {args.controller!r} rejected for {args.config}:", file=sys.stderr)
    for line in format_issues(err):
        print(f"  {line}", file=sys.stderr)
    return EXIT_INVALID


def cmd_certify(args: argparse.Namespace) -> int:
    cfg = _load_or_report(args.config)
    if cfg is None:
        return EXIT_INVALID
    from .certificate import certify, format_certificate

    try:
        cert = certify(cfg, args.controller)
    except ConfigError as e:
        return _report_controller(args, e)
    if args.json:
        import json

        from .records import to_jsonable

        print(json.dumps(to_jsonable(cert), indent=1, allow_nan=False))
    else:
        print("\n".join(format_certificate(cert)))
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    cfg = _load_or_report(args.config)
    if cfg is None:
        return EXIT_INVALID
    if args.duration is not None:
        if not np.isfinite(args.duration) or args.duration < 0:
            print(f"--duration must be >= 0, got {args.duration}", file=sys.stderr)
            return EXIT_INVALID
        steps = round(args.duration / cfg.control_period)
    else:
        steps = cfg.steps if args.steps is None else args.steps
    if steps < 0:
        print(f"--steps must be >= 0, got {steps}", file=sys.stderr)
        return EXIT_INVALID
    from .certificate import certify
    from .figures import plot_all
    from .runlog import format_summary, write_run
    from .runs import run_dnmpc, run_policy

    out = Path(args.out)
    problem = _bad_out(out)
    if problem:
        print(problem, file=sys.stderr)
        return EXIT_INVALID
    certificate = None
    if args.policy == "dnmpc":
        # The fast path: the whole closed loop in Rust, logging the scans for the
        # trajectory figure.
        try:
            certificate = certify(cfg, args.controller)
        except ConfigError as e:
            return _report_controller(args, e)
        run = run_dnmpc(cfg, args.controller, steps=steps, seed=args.seed, sensed_points=True)
    else:
        run = run_policy(
            cfg, make_policy(args.policy), steps=steps, seed=args.seed, controller=args.controller, name=args.policy
        )
    written = write_run(run, out, certificate=certificate)
    written += plot_all(run, out)
    print("\n".join(format_summary(run.summary())))
    print(f"  wrote {len(written)} files to {out}/: {', '.join(p.name for p in written)}")
    return EXIT_OK


def cmd_evaluate(args: argparse.Namespace) -> int:
    out = Path(args.out)
    problem = _bad_out(out)
    if problem:
        print(problem, file=sys.stderr)
        return EXIT_INVALID
    from .evaluation import evaluate

    try:
        result = evaluate(
            args.suite,
            args.policies,
            seeds=args.seeds,
            out=out,
            workers=args.workers,
            backend=args.backend,
            address=args.address,
            overwrite=args.overwrite,
            imports=args.imports or (),
            progress=not args.no_progress,
            figures=not args.no_figures,
        )
    except ImportError as e:
        print(f"swarmpc: {e}", file=sys.stderr)
        return EXIT_ERROR
    print(
        f"{result.suite.name}: {len(result.records)} episodes ({result.ran} run, {result.skipped} found in {out}/), "
        f"{len(result.suite.scenarios)} scenarios x {len(result.policies)} policies x {len(result.seeds)} seeds"
    )
    print(f"  wrote {', '.join(str(p) for p in result.files.values())}")
    return EXIT_OK


def _policy_spec(text: str) -> str:
    """A policy spec checked against the registry (argparse reports the error, exit 2)."""
    try:
        parse_spec(text)
    except PolicySpecError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


_POLICY_HELP = (
    "policy spec NAME[:ARG]: " + ", ".join(policy_names()) + " (e.g. goal_pd, dnmpc:paper, cbf_qp, shielded:random)"
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swarmpc", description=__doc__.split("\n\n")[0])
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("validate", help="check a scenario config; print its problems or a summary")
    p.add_argument("config", metavar="CONFIG", help="scenario JSON file")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("simulate", help="run a reference policy in closed loop and write trajectory, metrics, plot")
    p.add_argument("config", metavar="CONFIG", help="scenario JSON file")
    p.add_argument("--policy", type=_policy_spec, required=True, metavar="SPEC", help=_POLICY_HELP)
    p.add_argument("--steps", type=int, default=None, help="control steps (default: the episode length)")
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output directory (created; an existing file there exits 2)"
    )
    p.add_argument("--seed", type=int, default=None, help="world seed (default: the config's)")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("certify", help="the DNMPC's theory certificate (terminal set, L_g, tube, Theorem condition 3)")
    p.add_argument("config", metavar="CONFIG", help="scenario JSON file")
    p.add_argument(
        "--controller",
        default="auto",
        metavar="C",
        help="controller name (configs/controllers/<C>_dnmpc.json), path or JSON file "
        "(default: auto, the shipped controller suited to the scenario's model and agents)",
    )
    p.add_argument("--json", action="store_true", help="print the certificate as JSON")
    p.set_defaults(func=cmd_certify)

    p = sub.add_parser(
        "run",
        help="closed-loop run (DNMPC in Rust, or a reference policy) with "
        "trajectories, solver diagnostics, metrics (JSON, CSV) and the paper's figures",
    )
    p.add_argument("config", metavar="CONFIG", help="scenario JSON file")
    p.add_argument("--policy", type=_policy_spec, required=True, metavar="SPEC", help=_POLICY_HELP)
    p.add_argument(
        "--controller",
        default="auto",
        metavar="C",
        help="DNMPC controller name or path (default: auto, the shipped controller suited to the "
        "scenario's model and agents); for other policies its P defines V_i",
    )
    length = p.add_mutually_exclusive_group()
    length.add_argument("--steps", type=int, default=None, help="control steps (default: the episode length)")
    length.add_argument("--duration", type=float, default=None, metavar="S", help="seconds (rounded to steps of h)")
    p.add_argument("--seed", type=int, default=None, help="world seed (default: the config's)")
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output directory (created; an existing file there exits 2)"
    )
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "evaluate",
        help="run policies on a suite of scenarios and seeds (resumable); write per-episode JSONL, "
        "summary CSV, Markdown table with bootstrap intervals, figures",
    )
    p.add_argument("--suite", required=True, metavar="SUITE", help="suite name (configs/suites/<SUITE>.json) or path")
    p.add_argument(
        "--policies",
        required=True,
        metavar="P1,P2",
        help="comma-separated policy specs of swarmpc.policies.make_policy (e.g. dnmpc,goal_pd,zero)",
    )
    p.add_argument("--seeds", type=int, default=20, metavar="N", help="seeds 0..N-1 per scenario (default 20)")
    p.add_argument("--out", required=True, metavar="DIR", help="results folder (a re-run skips finished episodes)")
    p.add_argument("--workers", type=int, default=None, metavar="K", help="parallel episodes (default: CPU count)")
    p.add_argument("--backend", choices=["local", "ray"], default="local", help="where episodes run (default local)")
    p.add_argument("--address", default=None, help="Ray cluster address (default: $RAY_ADDRESS, else a local one)")
    p.add_argument("--overwrite", action="store_true", help="discard the results already in --out")
    p.add_argument(
        "--import",
        dest="imports",
        action="append",
        metavar="MODULE",
        help="a module every worker imports first, e.g. one that registers a policy (repeatable)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--no-figures", action="store_true", help="tables only")
    p.set_defaults(func=cmd_evaluate)
    return parser


def _version() -> str:
    from . import __version__

    return __version__


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as e:
        for line in format_issues(e):
            print(line, file=sys.stderr)
        return EXIT_INVALID
    except SwarmpcError as e:
        print(f"swarmpc: {type(e).__name__}: {e}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
