"""Closed-loop runs and their logged trajectories: the DNMPC entirely in Rust
(:func:`run_dnmpc`), or any policy stepped from Python (:func:`run_policy`, the one
Python step loop). Both return a :class:`RunResult` built from the core's run log
(src/rollout/), whose summary the core computes too (src/rollout/summary.rs).

>>> import swarmpc
>>> cfg = swarmpc.load_config("configs/scenarios/paper_unicycle.json")   # doctest: +SKIP
>>> run = swarmpc.run_dnmpc(cfg, controller="paper")                     # doctest: +SKIP
>>> run.summary()["goals_reached"]                                        # doctest: +SKIP
3
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _core
from ._core import Config, ConfigError
from .config import ConfigSource, load_config
from .controllers import DEFAULT_CONTROLLER, ControllerSource, resolve_controller
from .model import positions, state_errors


@dataclass
class RunResult:
    """One closed-loop episode, sampled at the control steps t_k = k h.

    ``states`` (T+1, n, n_state), ``inputs`` (T, n, n_input): what the controller asked
    for at t_k; ``applied`` (T, n, n_input) what the world applied (it projects onto
    ‖u‖ ≤ ū; a DNMPC input already satisfies it) and ``saturated`` (T, n) where it did;
    ``lyapunov`` (T+1, n): V_i = e_iᵀ P_i e_i, or None without a controller to define P;
    ``diagnostics``: per step, the solver reports of all agents (DNMPC only);
    ``episode_metrics``: the world's safety metrics at substep resolution;
    ``sensed_points``: per t_k, every agent's sensed surface points stacked, (k, 3)
    (None unless asked for).
    """

    config: Config
    policy: str
    controller: str | None
    seed: int | None
    times: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    lyapunov: np.ndarray | None
    eps_omega: np.ndarray | None
    diagnostics: list[dict[str, Any]]
    episode_metrics: dict[str, Any]
    solve_times: dict[str, float] | None = None
    sensed_points: list[np.ndarray] | None = field(default=None, repr=False)
    applied: np.ndarray | None = field(default=None, repr=False)
    saturated: np.ndarray | None = field(default=None, repr=False)
    core_summary: dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def from_log(cls, config: Config, log: Mapping[str, Any]) -> RunResult:
        """From the dict `_core.run_dnmpc` or `_core.RunRecorder.finish` returns (the
        RunLog of src/rollout/ with its summary)."""
        n, ns, ni = int(log["n_agents"]), int(log["n_state"]), int(log["n_input"])
        steps = len(log["inputs"])
        with_v = bool(log["lyapunov"])
        scans = log.get("scans")
        return cls(
            config=config,
            policy=str(log["policy"]),
            controller=log.get("controller"),
            seed=log.get("seed"),
            times=np.asarray(log["times"], dtype=np.float64),
            states=np.asarray(log["states"], dtype=np.float64).reshape(steps + 1, n, ns),
            inputs=np.asarray(log["inputs"], dtype=np.float64).reshape(steps, n, ni),
            lyapunov=np.asarray(log["lyapunov"], dtype=np.float64).reshape(steps + 1, n) if with_v else None,
            eps_omega=np.asarray(log["eps_omega"], dtype=np.float64) if with_v else None,
            diagnostics=list(log["diagnostics"]),
            episode_metrics=dict(log["episode_metrics"] or {}),
            solve_times={
                "median": float(log["solve_time_median_s"]),
                "p90": float(log["solve_time_p90_s"]),
                "max": float(log["solve_time_max_s"]),
            }
            if log["diagnostics"]
            else None,
            sensed_points=None if scans is None else [_stacked(step) for step in scans],
            applied=np.asarray(log["applied"], dtype=np.float64).reshape(steps, n, ni),
            saturated=np.asarray(log["saturated"], dtype=bool).reshape(steps, n),
            core_summary=dict(log["summary"]),
        )

    # -- shapes and geometry -------------------------------------------------------

    @property
    def n_agents(self) -> int:
        return int(self.states.shape[1])

    @property
    def steps(self) -> int:
        return int(self.inputs.shape[0])

    @property
    def positions(self) -> np.ndarray:
        """p_i(t_k), shape (T+1, n, 3) (z = 0 for planar models)."""
        return positions(self.config, self.states)

    @property
    def errors(self) -> np.ndarray:
        """e_i = z_i − z_i,des with the model's angles wrapped to (−π, π], (T+1, n, n_state)."""
        return state_errors(self.config, self.states)

    @property
    def error_norms(self) -> np.ndarray:
        """‖e_i(t_k)‖, shape (T+1, n)."""
        return np.linalg.norm(self.errors, axis=2)

    @property
    def input_norms(self) -> np.ndarray:
        """‖u_i(t_k)‖, shape (T, n)."""
        return np.linalg.norm(self.inputs, axis=2)

    def pairs(self) -> list[tuple[int, int]]:
        """All agent pairs (i < j)."""
        n = self.n_agents
        return [(i, j) for i in range(n) for j in range(i + 1, n)]

    def neighbour_pairs(self) -> list[tuple[int, int]]:
        """Pairs (i < j) with j ∈ N_i or i ∈ N_j (connectivity must hold for them)."""
        nb = self.config.neighbours
        return [(i, j) for i, j in self.pairs() if j in nb[i] or i in nb[j]]

    def pair_distances(self) -> dict[tuple[int, int], np.ndarray]:
        """‖p_i − p_j‖ at t_k for every pair (i < j)."""
        p = self.positions
        return {(i, j): np.linalg.norm(p[:, i] - p[:, j], axis=1) for i, j in self.pairs()}

    def collision_bound(self, i: int, j: int) -> float:
        """r_i + r_j + ε (the paper's 1.01)."""
        r = self.config.radii
        return float(r[i] + r[j] + self.config.epsilon)

    def connectivity_bound(self, i: int, j: int) -> float:
        """d − ε for the pair, with the tighter of both agents' d when both have the other in N (1.99)."""
        d = self.config.sensing_ranges
        nb = self.config.neighbours
        ds = [float(d[a]) for a, b in ((i, j), (j, i)) if b in nb[a]]
        return min(ds) - self.config.epsilon

    @property
    def obstacles(self) -> np.ndarray:
        """(n_obstacles, 4) rows [cx, cy, cz, r]."""
        return np.asarray(self.config.obstacles, dtype=np.float64).reshape(-1, 4)

    def obstacle_distances(self) -> np.ndarray:
        """‖p_i − p_O‖ (centre distances) at t_k, shape (T+1, n, n_obstacles)."""
        o = self.obstacles
        return np.linalg.norm(self.positions[:, :, None, :] - o[None, None, :, :3], axis=3)

    def obstacle_bounds(self) -> np.ndarray:
        """r_i + r_O + ε (the paper's 1.51), shape (n, n_obstacles)."""
        return np.asarray(self.config.radii)[:, None] + self.obstacles[None, :, 3] + self.config.epsilon

    # -- the core's summary ------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        """The section 5 quantities of this run, as the core computed them from its log
        (src/rollout/summary.rs): distances at control steps unless named ``*_substep``
        (those come from the world's substep-resolution margins)."""
        return copy.deepcopy(self.core_summary)

    def terminal_entry(self) -> list[dict[str, Any]]:
        """Per agent, when V_i first fell to ≤ ε_Ω, whether it stayed there through the
        end of the run, and from which time on V_i ≤ ε_Ω holds to the end (if ever)."""
        return copy.deepcopy(self.core_summary.get("terminal_set", []))

    # -- solver diagnostics ----------------------------------------------------------

    def reports(self) -> list[dict[str, Any]]:
        """Every solver report, flattened over steps and agents (each with its `step`)."""
        out = []
        for k, d in enumerate(self.diagnostics):
            for r in d.get("reports", []):
                out.append({"step": k, **r})
        return out

    def status_counts(self) -> dict[str, int]:
        """How often each solver status was reported."""
        return dict(self.core_summary.get("solver_status", {}))

    def fallback_counts(self) -> dict[str, int]:
        """How often each fallback was applied (``none`` excluded)."""
        return dict(self.core_summary.get("fallbacks", {}))

    def to_dict(self) -> dict[str, Any]:
        """Trajectories as plain lists (JSON-ready through `records.to_jsonable`)."""
        return {
            "scenario": self.config.name,
            "policy": self.policy,
            "controller": self.controller,
            "seed": self.seed,
            "agents": list(self.config.agent_names),
            "model": self.config.model,
            "control_period": self.config.control_period,
            "times": self.times,
            "states": self.states,
            "positions": self.positions,
            "inputs": self.inputs,
            "error_norms": self.error_norms,
            "input_norms": self.input_norms,
            "lyapunov": self.lyapunov,
            "eps_omega": self.eps_omega,
        }


def _stacked(scan: list[Any]) -> np.ndarray:
    """One step's scans of all agents as one (k, 3) array."""
    pts = [np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in scan]
    return np.concatenate(pts, axis=0) if pts else np.zeros((0, 3))


def run_dnmpc(
    config: ConfigSource,
    controller: ControllerSource = DEFAULT_CONTROLLER,
    steps: int | None = None,
    seed: int | None = None,
    sensed_points: bool = False,
) -> RunResult:
    """Run the DNMPC in closed loop with the world, entirely in Rust (the fast path).

    ``steps`` defaults to the scenario's episode length, ``seed`` to the config's.
    With ``sensed_points=True`` each step's scans are logged too (for the trajectory
    figure). ``controller="auto"``: the shipped controller suited to the scenario
    (`swarmpc.controllers.default_controller`).
    """
    cfg = load_config(config)
    text, label = resolve_controller(controller, cfg)
    if steps is not None and steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    log = _core.run_dnmpc(cfg, text, steps, seed, scans=sensed_points, label=label)
    return RunResult.from_log(cfg, log)


def run_policy(
    config: ConfigSource,
    policy: Any,
    steps: int | None = None,
    seed: int | None = None,
    controller: ControllerSource | None = DEFAULT_CONTROLLER,
    name: str | None = None,
    sensed_points: bool = True,
) -> RunResult:
    """Run any policy (the protocol of `swarmpc.policies`) in a Python step loop.

    V_i is evaluated with ``controller``'s P (None: not logged; a controller that does
    not fit the scenario is skipped). A policy exposing a core DNMPC (``policy.core``,
    the DNMPC) has its per-step solver reports logged. ``sensed_points``: log each
    step's scans.
    """
    cfg = load_config(config)
    steps = cfg.steps if steps is None else int(steps)
    if steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    world = _core.World(cfg)
    world.reset(seed)
    policy.reset(world, seed)
    meter = getattr(policy, "core", None)
    label = getattr(policy, "controller_label", None)
    if meter is None and controller is not None:
        try:
            text, label = resolve_controller(controller, cfg)
            meter = _core.Dnmpc(cfg, text)
        except ConfigError:
            meter, label = None, None
    recorder = _core.RunRecorder(
        world, meter, policy=name or type(policy).__name__, controller=label, seed=seed, scans=sensed_points
    )
    for _ in range(steps):
        recorder.step(np.asarray(policy.act(world.states), dtype=np.float64))
    return RunResult.from_log(cfg, recorder.finish())


__all__ = ["RunResult", "run_dnmpc", "run_policy"]
