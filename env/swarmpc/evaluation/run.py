"""One evaluation episode: build the policy by its spec, run it through the one Python
step loop (`swarmpc.runs.run_policy`) on the instance, and turn the run into the
per-episode record the JSONL holds.

The worker function :func:`run_episode` is a module-level function of plain, picklable
arguments (:class:`EpisodeTask`) so that spawned processes and Ray workers can run it.
Policies are made only through the registry (`swarmpc.policies.make_policy`) and driven
only through the protocol (``reset``, ``act``, optional ``diagnostics()``); a policy
that takes a ``controller`` argument gets the scenario's DNMPC controller.

Record fields (one JSON object per episode; all times in seconds):

- ``scenario``, ``policy``, ``seed``: the key; ``suite_hash``;
- ``instance``: name, model, agents, obstacles, steps, world seed, the scenario's and
  the initial state's SHA-256 (equal for every policy of a (scenario, seed));
- ``metrics``: flat scalars: ``success`` (all goals reached at the end),
  ``goals_reached`` (fraction), ``time_to_goal`` (the last agent's, successful episodes
  only), per kind ``<kind>.hard_violation_time``, ``.hard_violating_substeps``,
  ``.tight_violating_substeps``, ``.min_margin`` (null: never evaluated),
  ``.first_violation_time``, ``.contact_time`` (kinds with contacts), and
  ``hard_violation_time`` (the kinds' sum); ``contacts``
  (contact intervals), ``control_effort`` (Σ_i ∫‖u_i‖² dt), ``saturation_count``,
  ``stalled_agents`` and ``deadlock`` (the world's stall detection: an agent off its
  goal position that moved less than 0.1 r_i over the last 2 s is stalled; a deadlock
  is an episode whose every off-goal agent is stalled at the end), ``stall_time`` (the
  agents' summed time stalled);
- ``episode_metrics``: the world's record (`World.episode_metrics()`) without the
  per-pair lists, the contact list summarised to counts per kind;
- ``diagnostics``: the DNMPC's solver status, unconverged solves, fallbacks (by kind and
  by reason), applied inputs violating Z_i and the largest applied residual (from the
  core's run summary) and whatever the policy's ``diagnostics()`` returns;
- ``timing`` (machine-dependent, left out when results are compared): per-step ``act``
  time mean, p50, p90, max, and the episode's wall time.
"""

from __future__ import annotations

import inspect
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .._core import Config


@dataclass(frozen=True)
class EpisodeTask:
    """What a worker needs for one episode (plain data, picklable)."""

    scenario: str
    policy: str
    seed: int
    config_json: str
    world_seed: int
    steps: int
    controller: Any
    suite_hash: str
    controller_label: str = ""
    keep_trajectory: bool = False
    imports: tuple[str, ...] = ()


def make_episode_policy(spec: str, controller: Any) -> Any:
    """The policy of ``spec`` from the registry; a registered factory that takes a
    ``controller`` argument gets the scenario's controller."""
    from ..policies import POLICIES, make_policy

    factory = POLICIES.get(spec)
    if factory is not None:
        try:
            takes = "controller" in inspect.signature(factory).parameters
        except (TypeError, ValueError):
            takes = False
        return make_policy(spec, controller=controller) if takes else make_policy(spec)
    try:
        return make_policy(spec, controller=controller)
    except TypeError:
        return make_policy(spec)


class TimedPolicy:
    """A policy seen through the protocol, timing each ``act`` (perf_counter). The
    DNMPC's core (``core``, ``controller_label``) stays visible to the step loop, which
    logs its solver reports."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.act_times: list[float] = []

    @property
    def core(self) -> Any:
        return getattr(self.inner, "core", None)

    @property
    def controller_label(self) -> Any:
        return getattr(self.inner, "controller_label", None)

    def reset(self, env_or_world: Any, seed: int | None = None) -> None:
        self.act_times = []
        self.inner.reset(env_or_world, seed)

    def act(self, observations: Any) -> np.ndarray:
        t0 = time.perf_counter()
        u = self.inner.act(observations)
        self.act_times.append(time.perf_counter() - t0)
        return np.asarray(u, dtype=np.float64)


def run_episode(task: EpisodeTask) -> dict[str, Any]:
    """Run one episode and return its record (and, with ``keep_trajectory``, its
    positions under ``"trajectory"``, which the store writes apart from the JSONL)."""
    import importlib

    from ..runs import run_policy

    for module in task.imports:
        importlib.import_module(module)
    t0 = time.perf_counter()
    cfg = Config.from_json(task.config_json)
    policy = TimedPolicy(make_episode_policy(task.policy, task.controller))
    run = run_policy(
        cfg, policy, steps=task.steps, seed=task.world_seed, controller=None, name=task.policy, sensed_points=False
    )
    wall = time.perf_counter() - t0
    diag = getattr(policy.inner, "diagnostics", None)
    extra = diag() if callable(diag) else None
    record = episode_record(task, cfg, run, policy.act_times, wall, extra)
    if task.keep_trajectory:
        record["trajectory"] = {"times": run.times.tolist(), "positions": run.positions.tolist()}
    return record


def _quantile(x: np.ndarray, q: float) -> float | None:
    return float(np.quantile(x, q)) if len(x) else None


def episode_record(
    task: EpisodeTask,
    cfg: Config,
    run: Any,
    act_times: list[float],
    wall: float,
    policy_diagnostics: dict[str, Any] | None,
) -> dict[str, Any]:
    """The JSONL record of one episode (see the module doc)."""
    em = run.episode_metrics
    agents = em.get("agents", [])
    reached = [bool(a.get("goal_reached")) for a in agents]
    success = bool(em.get("all_goals_reached", all(reached)))
    ttg = [a.get("time_to_goal") for a in agents]
    metrics: dict[str, Any] = {
        "success": success,
        "goals_reached": float(np.mean(reached)) if reached else 0.0,
        "time_to_goal": max(float(t) for t in ttg) if success and ttg else None,
        "contacts": len(em.get("contacts", [])),
        "control_effort": float(sum(float(a.get("control_effort", 0.0)) for a in agents)),
        "saturation_count": int(sum(int(a.get("saturation_count", 0)) for a in agents)),
    }
    dt = cfg.control_period / cfg.substeps
    for kind, t in em.get("totals", {}).items():
        metrics[f"{kind}.hard_violation_time"] = float(t.get("hard_violation_time", 0.0))
        metrics[f"{kind}.hard_violating_substeps"] = int(t.get("hard_violating_substeps", 0))
        metrics[f"{kind}.tight_violating_substeps"] = int(t.get("tight_violating_substeps", 0))
        metrics[f"{kind}.min_margin"] = t.get("min")
        metrics[f"{kind}.first_violation_time"] = t.get("first_violation_time")
        if t.get("contact_substeps") is not None:
            metrics[f"{kind}.contact_time"] = float(t["contact_substeps"]) * dt
    metrics["hard_violation_time"] = float(sum(metrics[f"{k}.hard_violation_time"] for k in em.get("totals", {})))
    metrics["stalled_agents"] = int(em.get("stalled_agents", 0))
    metrics["deadlock"] = bool(em.get("deadlock", False))
    metrics["stall_time"] = float(sum(float(a.get("stall_time", 0.0)) for a in agents))

    contact_counts: dict[str, int] = {}
    for c in em.get("contacts", []):
        contact_counts[str(c.get("kind"))] = contact_counts.get(str(c.get("kind")), 0) + 1
    kept = {k: v for k, v in em.items() if k not in ("pairs", "contacts")}
    kept["contact_counts"] = contact_counts

    summary = run.summary()
    diagnostics: dict[str, Any] = {}
    if summary.get("solver_status"):
        diagnostics["solver_status"] = dict(summary["solver_status"])
        diagnostics["fallbacks"] = dict(summary.get("fallbacks") or {})
        diagnostics["unconverged_solves"] = int(sum(v for k, v in summary["solver_status"].items() if k != "converged"))
        diagnostics["fallback_solves"] = int(summary.get("fallback_solves", 0))
        diagnostics["fallback_reasons"] = dict(summary.get("fallback_reasons") or {})
        diagnostics["unsafe_applied_solves"] = int(summary.get("unsafe_applied_solves", 0))
        diagnostics["max_applied_violation"] = float(summary.get("max_applied_violation", 0.0))
        if "max_slack" in summary:
            diagnostics["max_slack"] = summary["max_slack"]
    # Wall-clock numbers a policy reports (keys ending in "_time_s") go with the timing,
    # so the rest of a record is a pure function of its task on every backend.
    policy_timing = {k: v for k, v in (policy_diagnostics or {}).items() if k.endswith("_time_s")}
    if policy_diagnostics:
        diagnostics["policy"] = {k: v for k, v in policy_diagnostics.items() if k not in policy_timing}

    at = np.asarray(act_times, dtype=np.float64)
    states0 = np.ascontiguousarray(run.states[0], dtype=np.float64)
    import hashlib

    return {
        "scenario": task.scenario,
        "policy": task.policy,
        "seed": task.seed,
        "suite_hash": task.suite_hash,
        "instance": {
            "name": cfg.name,
            "model": cfg.model,
            "n_agents": cfg.n_agents,
            "n_obstacles": len(np.asarray(cfg.obstacles).reshape(-1, 4)),
            "steps": task.steps,
            "control_period": cfg.control_period,
            "world_seed": task.world_seed,
            "controller": task.controller_label or str(task.controller),
            "config_sha256": hashlib.sha256(task.config_json.encode()).hexdigest()[:16],
            "initial_state_sha256": hashlib.sha256(states0.tobytes()).hexdigest()[:16],
        },
        "metrics": metrics,
        "episode_metrics": kept,
        "diagnostics": diagnostics,
        "timing": {
            "act_mean_s": float(at.mean()) if len(at) else None,
            "act_p50_s": _quantile(at, 0.5),
            "act_p90_s": _quantile(at, 0.9),
            "act_max_s": float(at.max()) if len(at) else None,
            "episode_wall_s": wall,
            **({"policy": policy_timing} if policy_timing else {}),
        },
    }


def task_dict(task: EpisodeTask) -> dict[str, Any]:
    """The task as a dict (Ray and logging)."""
    return asdict(task)


__all__ = ["EpisodeTask", "TimedPolicy", "episode_record", "make_episode_policy", "run_episode"]
