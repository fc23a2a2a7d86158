"""The evaluation harness: policies against each other on a suite of scenarios and
seeds, with safety metrics side by side.

:func:`evaluate` (also `swarmpc.evaluate`, and ``swarmpc evaluate`` on the command line)
runs every (scenario, policy, seed) of a suite, resumably, and writes the per-episode
JSONL, the summary CSV, the Markdown table and the figures. The parts, in the order of
the data flow:

- `suite`: the suite JSON, validated (`ConfigError` with field paths);
- `instances`: the scenario instance and world seed of each (scenario, seed);
- `run`: one episode through `swarmpc.runs.run_policy`, and its record;
- `store`: the results folder (JSONL keyed by (scenario, policy, seed), manifest);
- `backends`: in-process, spawned processes, or Ray; the progress bar;
- `aggregate`, `report`, `figures`: bootstrap intervals, CSV and Markdown, PNGs.

>>> import swarmpc
>>> res = swarmpc.evaluate("smoke", ["zero", "goal_pd"], seeds=2, out="runs/smoke")  # doctest: +SKIP
>>> res.table.read_text()                                                          # doctest: +SKIP
"""

from __future__ import annotations

import importlib
import json
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._core import ConfigError
from ..config import _config_error
from .aggregate import Row, aggregate, bootstrap_ci
from .backends import BACKENDS, Progress, default_workers, import_ray, run_tasks
from .instances import Instance, build_instance, derive_seed
from .run import EpisodeTask, make_episode_policy, run_episode
from .store import ResultStore
from .suite import Suite, SuiteSource, load_suite

__all__ = [
    "BACKENDS",
    "EpisodeTask",
    "EvaluationResult",
    "Instance",
    "ResultStore",
    "Row",
    "Suite",
    "aggregate",
    "bootstrap_ci",
    "build_instance",
    "default_workers",
    "derive_seed",
    "evaluate",
    "load_suite",
    "run_episode",
]


@dataclass
class EvaluationResult:
    """What :func:`evaluate` did and wrote: the records of the requested policies and
    seeds (run now or found), the table rows, and the files."""

    out: Path
    suite: Suite
    policies: list[str]
    seeds: list[int]
    records: list[dict[str, Any]]
    rows: list[Row]
    ran: int
    skipped: int
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def table(self) -> Path:
        return self.files["table"]


def _seeds(seeds: int | Iterable[int]) -> list[int]:
    if isinstance(seeds, bool):
        raise TypeError("seeds must be a count or a list of integers")
    if isinstance(seeds, int):
        if seeds < 1:
            raise _config_error(f"seeds must be >= 1, got {seeds}", [("seeds", f"must be >= 1, got {seeds}")])
        return list(range(seeds))
    out = [int(s) for s in seeds]
    if not out or any(s < 0 for s in out) or len(set(out)) != len(out):
        msg = f"seeds must be distinct integers >= 0, got {out}"
        raise _config_error(msg, [("seeds", msg)])
    return out


def _policies(policies: str | Sequence[str]) -> list[str]:
    specs = [p.strip() for p in policies.split(",")] if isinstance(policies, str) else [str(p) for p in policies]
    if not specs or any(not p for p in specs) or len(set(specs)) != len(specs):
        msg = f"policies must be distinct non-empty specs, got {specs}"
        raise _config_error(msg, [("policies", msg)])
    return specs


def evaluate(
    suite: SuiteSource | Suite,
    policies: str | Sequence[str],
    seeds: int | Iterable[int] = 20,
    out: str | os.PathLike[str] = "runs/evaluate",
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    overwrite: bool = False,
    imports: Sequence[str] = (),
    progress: bool = True,
    figures: bool = True,
) -> EvaluationResult:
    """Run ``policies`` on every scenario of ``suite`` for ``seeds`` and write the results.

    ``suite``: a suite name (``configs/suites/<name>.json``), a path, a dict, or a
    loaded :class:`Suite`. ``policies``: registry specs (`swarmpc.policies.make_policy`),
    a list or a comma-separated string. ``seeds``: a count n (seeds 0..n−1) or a list.
    ``workers``: processes (default: the CPUs available; 1 runs in this process).
    ``backend``: ``"local"`` or ``"ray"`` (``address``: a Ray cluster; default a local
    one). Episodes already in ``out`` are not run again (``overwrite=True`` discards
    them). ``imports``: modules every worker imports first (to register policies).
    Raises `ConfigError` for an invalid suite, seeds or policies, or an ``out`` that
    holds results of another suite.
    """
    if backend not in BACKENDS:
        msg = f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}"
        raise _config_error(msg, [("backend", msg)])
    if workers is not None and workers < 1:
        raise _config_error(f"workers must be >= 1, got {workers}", [("workers", f"must be >= 1, got {workers}")])
    if backend == "ray":
        import_ray()  # a missing Ray fails here, before the results folder is touched
    for m in imports:
        importlib.import_module(m)
    s = suite if isinstance(suite, Suite) else load_suite(suite)
    specs = _policies(policies)
    seed_list = _seeds(seeds)
    for p in specs:
        # An unknown or unbuildable spec fails here, before any worker starts.
        try:
            make_episode_policy(p, s.scenarios[0].controller)
        except (ValueError, TypeError, KeyError, FileNotFoundError) as e:
            if isinstance(e, ConfigError):
                raise
            msg = f"policy {p!r}: {e}"
            raise _config_error(msg, [("policies", msg)]) from None
    store = ResultStore(out, s, overwrite=overwrite)
    instances: dict[tuple[str, int], Instance] = {}
    tasks: list[EpisodeTask] = []
    skipped = 0
    for entry in s.scenarios:
        for k in seed_list:
            inst = build_instance(entry, k)
            instances[(entry.id, k)] = inst
            for p in specs:
                if store.done((entry.id, p, k)):
                    skipped += 1
                    continue
                keep = entry.id == s.example and k == seed_list[0]
                tasks.append(
                    EpisodeTask(
                        scenario=entry.id,
                        policy=p,
                        seed=k,
                        config_json=inst.config_json,
                        world_seed=inst.world_seed,
                        steps=inst.steps,
                        controller=inst.controller,
                        controller_label=inst.controller_label,
                        suite_hash=s.hash,
                        keep_trajectory=keep,
                        imports=tuple(imports),
                    )
                )
    bar = Progress(len(tasks), desc=f"{s.name}", enabled=progress)
    ran = 0
    try:
        for record in run_tasks(tasks, backend=backend, workers=workers, address=address):
            store.add(record)
            ran += 1
            bar.update()
    finally:
        bar.close()
    records = store.select(specs, seed_list)
    rows = aggregate(records, [e.id for e in s.scenarios], specs)
    result = EvaluationResult(
        out=Path(out), suite=s, policies=specs, seeds=seed_list, records=records, rows=rows, ran=ran, skipped=skipped
    )
    result.files = write_outputs(result, store, instances[(s.example, seed_list[0])], figures=figures)
    return result


def write_outputs(
    result: EvaluationResult, store: ResultStore, example: Instance, figures: bool = True
) -> dict[str, Path]:
    """summary.csv, table.md and (with ``figures``) the PNGs of `evaluation.figures`."""
    from .report import write_csv, write_markdown

    out = result.out
    files = {"episodes": store.path, "csv": write_csv(result.rows, out / "summary.csv")}
    meta = {
        "suite": f"{result.suite.name} (hash {result.suite.hash})",
        "scenarios": ", ".join(e.id for e in result.suite.scenarios),
        "policies": ", ".join(f"`{p}`" for p in result.policies),
        "seeds": f"{len(result.seeds)} ({result.seeds[0]}..{result.seeds[-1]})",
        "episodes": len(result.records),
    }
    files["table"] = write_markdown(
        result.rows, result.policies, out / "table.md", f"Evaluation: {result.suite.name}", meta
    )
    if figures and result.records:
        from .figures import plot_example_trajectories, plot_margins, plot_success_vs_violations

        files["success_vs_violations"] = plot_success_vs_violations(
            result.rows, result.policies, out / "success_vs_violations.png"
        )
        files["margins"] = plot_margins(result.records, result.policies, out / "margins.png")
        trajectories = {}
        for p in result.policies:
            path = store.trajectory_path(example.scenario, p, example.seed)
            if path.exists():
                trajectories[p] = json.loads(path.read_text(encoding="utf-8"))
        if trajectories:
            files["example_trajectories"] = plot_example_trajectories(
                example.config,
                trajectories,
                out / "example_trajectories.png",
                f"{example.scenario}, seed {example.seed}: every policy from the same start",
            )
    return files
