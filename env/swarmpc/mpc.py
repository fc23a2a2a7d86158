"""The paper's decentralized NMPC (DNMPC) from Python: controller configs, the theory
certificate, and closed-loop runs with their logged trajectories.

The controller itself lives in the Rust core (src/mpc/); this module resolves
controller configs, calls the binding and turns its logs into arrays with the
quantities the paper's section 5 reports (error norms, neighbour and obstacle
distances, input norms, V_i against ε_Ω).

>>> import swarmpc
>>> cfg = swarmpc.load_config("configs/scenarios/paper_unicycle.json")   # doctest: +SKIP
>>> cert = swarmpc.certify(cfg, controller="paper")                      # doctest: +SKIP
>>> run = swarmpc.run_dnmpc(cfg, controller="paper")                     # doctest: +SKIP
>>> run.summary()["goals_reached"]                                        # doctest: +SKIP
3

Controller names resolve, in order, against ``$SWARMPC_CONTROLLERS``, the package's
``controllers/`` data folder (when a wheel ships one) and the repository's
``configs/controllers/`` (next to an editable install, or under the working directory):
``"paper"`` is ``paper_dnmpc.json``, ``"paper_dnmpc_authors_code"`` is that file.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

import numpy as np

from . import _core
from ._core import Config, ConfigError
from .config import ConfigSource, load_config

ControllerSource = Union[str, "os.PathLike[str]", Mapping[str, Any]]

#: Environment variable naming an extra folder of controller configs (searched first).
CONTROLLERS_ENV = "SWARMPC_CONTROLLERS"

DEFAULT_CONTROLLER = "paper"


# --------------------------------------------------------------------------- controllers


def controller_dirs() -> list[Path]:
    """Folders searched for controller configs by name, in order (existing ones only)."""
    candidates = []
    if os.environ.get(CONTROLLERS_ENV):
        candidates.append(Path(os.environ[CONTROLLERS_ENV]))
    here = Path(__file__).resolve().parent
    candidates.append(here / "controllers")  # package data, when a wheel ships it
    candidates.append(here.parents[1] / "configs" / "controllers")  # editable install: <repo>/env/swarmpc
    candidates.append(Path.cwd() / "configs" / "controllers")
    seen: list[Path] = []
    for c in candidates:
        if c.is_dir() and c.resolve() not in seen:
            seen.append(c.resolve())
    return seen


def available_controllers() -> list[str]:
    """Names accepted by :func:`resolve_controller` (file stems without ``_dnmpc``)."""
    names: set[str] = set()
    for d in controller_dirs():
        for p in d.glob("*.json"):
            names.add(p.stem[: -len("_dnmpc")] if p.stem.endswith("_dnmpc") else p.stem)
    return sorted(names)


def _controller_error(message: str) -> ConfigError:
    err = ConfigError(message)
    err.issues = [("controller", message)]
    return err


def resolve_controller(controller: ControllerSource = DEFAULT_CONTROLLER) -> tuple[str, str]:
    """``(json_text, label)`` of a controller config given by name, path or dict.

    A dict is serialised as is; a path (``os.PathLike``, or a string that ends in
    ``.json`` or names an existing file) is read; any other string is a name looked up
    as ``<name>_dnmpc.json`` and then ``<name>.json`` in :func:`controller_dirs`.
    Raises :class:`ConfigError` (field ``controller``) when nothing matches; the config's
    content is validated by the core when it is used.
    """
    if isinstance(controller, Mapping):
        try:
            text = json.dumps(controller, allow_nan=False)
        except (TypeError, ValueError) as e:
            raise _controller_error(f"controller dict is not JSON-serialisable: {e}") from None
        return text, str(controller.get("name", "<dict>"))
    if isinstance(controller, os.PathLike) or (
        isinstance(controller, str) and (controller.endswith(".json") or Path(controller).is_file())
    ):
        path = Path(controller)
        try:
            return path.read_text(encoding="utf-8"), str(path)
        except OSError as e:
            raise _controller_error(f"cannot read controller config {path}: {e.strerror or e}") from None
    if not isinstance(controller, str):
        raise TypeError(f"controller must be a name, a path or a dict, got {type(controller).__name__}")
    dirs = controller_dirs()
    for d in dirs:
        for stem in (f"{controller}_dnmpc", controller):
            path = d / f"{stem}.json"
            if path.is_file():
                return path.read_text(encoding="utf-8"), controller
    where = ", ".join(str(d) for d in dirs) or "no folder found"
    raise _controller_error(
        f"unknown controller {controller!r}: no {controller}_dnmpc.json or {controller}.json in {where}; "
        f"known names: {', '.join(available_controllers()) or 'none'} "
        f"(set ${CONTROLLERS_ENV} to a folder of controller configs, or pass a path or a dict)"
    )


# --------------------------------------------------------------------------- certify


def certify(config: ConfigSource, controller: ControllerSource = DEFAULT_CONTROLLER) -> dict[str, Any]:
    """The theory certificate of ``controller`` on scenario ``config``.

    Per agent: terminal ingredients (LQR when the linearisation at the goal is
    stabilizable, else a statement that it is not and that user values are used),
    L_g, L_V, ε_Ψ, ε_Ω (each with its source), the tube radius ρ(s) per stage and
    whether the tightened sets are empty, Theorem condition 3 (the largest admissible
    w̄ and whether the configured w̄ satisfies it) and the ultimate error bound.
    """
    cfg = load_config(config)
    text, _ = resolve_controller(controller)
    return _core.certify(cfg, text)


def format_certificate(cert: Mapping[str, Any]) -> list[str]:
    """The certificate as human-readable lines."""

    def num(x: Any, fmt: str = ".4g") -> str:
        return "n/a" if x is None else format(float(x), fmt)

    lines = [
        f"certificate: controller {cert.get('controller')}, scenario {cert.get('scenario')}",
        f"  h = {num(cert.get('sample_period'))} s, T_p = {num(cert.get('prediction_horizon'))} s",
    ]
    for a in cert.get("agents", []):
        term = a["terminal"]
        lines.append(f"  agent {a['agent']} ({a['name']}, {a['model']}):")
        lines.append(f"    terminal ingredients: {term['method']}; {term['statement']}")
        lines.append(f"      lambda_max(P) = {num(term['lambda_max_p'])}, lambda_min(P) = {num(term['lambda_min_p'])}")
        for key, label in (("lipschitz_g", "L_g"), ("lipschitz_v", "L_V"), ("eps_psi", "eps_Psi"),
                           ("eps_omega", "eps_Omega"), ("disturbance_bound", "w_bar")):
            v = a[key]
            lines.append(f"    {label:<10} = {num(v['value']):>10}   ({v['source']})")
        tube = a.get("tube", [])
        radii = ", ".join(f"{s['radius']:.4g}" for s in tube)
        lines.append(f"    tube radius rho(s) at s = h..T_p: {radii}")
        if tube:
            lines.append(f"    tube radius at T_p: {tube[-1]['radius']:.4g}")
        if a.get("tightened_sets_empty_at_any_stage"):
            stage = a.get("first_empty_stage")
            why = "; ".join(tube[stage - 1]["empty_because"]) if stage and stage <= len(tube) else ""
            lines.append(f"    tightened sets EMPTY from stage {stage}{': ' + why if why else ''}")
        else:
            lines.append("    tightened sets non-empty at every stage")
        holds = a.get("condition3_holds")
        verdict = "n/a" if holds is None else ("holds" if holds else "FAILS")
        lines.append(f"    Theorem condition 3: largest admissible w_bar = {num(a.get('largest_admissible_disturbance'))}, "
                     f"configured {num(a['disturbance_bound']['value'])}: {verdict}")
        lines.append(f"    ultimate error bound sqrt(eps_Omega / lambda_max(P)) = {num(a.get('ultimate_bound'))} "
                     "(the paper's Remark; the radius of the largest ball inside Omega)")
        lam_min = term.get("lambda_min_p")
        eps_omega = a["eps_omega"]["value"]
        if lam_min and eps_omega is not None and lam_min > 0:
            # V = eᵀPe ≤ ε_Ω implies ‖e‖² ≤ ε_Ω / λ_min(P) (Rayleigh): the bound on ‖e‖ itself.
            lines.append(f"    V <= eps_Omega implies |e| <= sqrt(eps_Omega / lambda_min(P)) = {math.sqrt(eps_omega / lam_min):.4g}")
    for note in cert.get("notes", []):
        lines.append(f"  note: {note}")
    return lines


# --------------------------------------------------------------------------- runs


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=np.float64), 2.0 * np.pi)


def _wrapped_indices(model: str) -> tuple[int, ...]:
    # Unicycle z = [x, y, theta]; rigid body z = [p, phi, theta, psi, ...]: phi and psi
    # wrap (the pitch theta is kept inside (-pi/2, pi/2) by Problem 1's spec. 6).
    return (2,) if model == "unicycle" else (3, 5)


@dataclass
class RunResult:
    """One closed-loop episode, sampled at the control steps t_k = k h.

    ``states`` (T+1, n, n_state), ``inputs`` (T, n, n_input): what the controller asked
    for at t_k (the world projects onto ‖u‖ ≤ ū; a DNMPC input already satisfies it),
    ``lyapunov`` (T+1, n): V_i = e_iᵀ P_i e_i, or None without a controller to define P;
    ``diagnostics``: per step, the solver reports of all agents (DNMPC only);
    ``episode_metrics``: the world's safety metrics at substep resolution.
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

    @classmethod
    def from_log(cls, config: Config, log: Mapping[str, Any], seed: int | None = None) -> RunResult:
        """From the dict `_core.run_dnmpc` returns (the RunLog of src/mpc/closed_loop.rs)."""
        n, ns, ni = int(log["n_agents"]), int(log["n_state"]), int(log["n_input"])
        steps = len(log["inputs"])
        return cls(
            config=config,
            policy="dnmpc",
            controller=str(log.get("controller")),
            seed=seed,
            times=np.asarray(log["times"], dtype=np.float64),
            states=np.asarray(log["states"], dtype=np.float64).reshape(steps + 1, n, ns),
            inputs=np.asarray(log["inputs"], dtype=np.float64).reshape(steps, n, ni),
            lyapunov=np.asarray(log["lyapunov"], dtype=np.float64).reshape(steps + 1, n),
            eps_omega=np.asarray(log["eps_omega"], dtype=np.float64),
            diagnostics=list(log["diagnostics"]),
            episode_metrics=dict(log["episode_metrics"]),
            solve_times={"median": float(log["solve_time_median_s"]), "p90": float(log["solve_time_p90_s"]),
                         "max": float(log["solve_time_max_s"])},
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
        """p_i(t_k), shape (T+1, n, 3) (z = 0 for the planar unicycle)."""
        if self.config.model == "unicycle":
            xy = self.states[:, :, :2]
            return np.concatenate([xy, np.zeros(xy.shape[:2] + (1,))], axis=2)
        return self.states[:, :, :3]

    @property
    def errors(self) -> np.ndarray:
        """e_i = z_i − z_i,des with the Euler angles wrapped to (−π, π], (T+1, n, n_state)."""
        e = self.states - np.asarray(self.config.goals, dtype=np.float64)[None]
        for k in _wrapped_indices(self.config.model):
            e[:, :, k] = wrap_angle(e[:, :, k])
        return e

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

    # -- the terminal set --------------------------------------------------------------

    def terminal_entry(self) -> list[dict[str, Any]]:
        """Per agent, when V_i first fell to ≤ ε_Ω, whether it stayed there through the
        end of the run, and from which time on V_i ≤ ε_Ω holds to the end (if ever)."""
        if self.lyapunov is None or self.eps_omega is None:
            return []
        out = []
        for i in range(self.n_agents):
            inside = self.lyapunov[:, i] <= self.eps_omega[i]
            first = int(np.argmax(inside)) if inside.any() else None
            # last index outside Ω; everything after it stays inside
            outside = np.flatnonzero(~inside)
            settled = 0 if outside.size == 0 else (int(outside[-1]) + 1 if outside[-1] + 1 < inside.size else None)
            out.append({
                "agent": i,
                "first_entry_time": None if first is None else float(self.times[first]),
                "stays_after_first_entry": bool(first is not None and inside[first:].all()),
                "inside_from_time": None if settled is None else float(self.times[settled]),
                "exits_after_first_entry": int(np.count_nonzero(np.diff(inside[first:].astype(int)) < 0)) if first is not None else 0,
                "final_lyapunov": float(self.lyapunov[-1, i]),
                "eps_omega": float(self.eps_omega[i]),
            })
        return out

    # -- solver diagnostics ----------------------------------------------------------

    def reports(self) -> list[dict[str, Any]]:
        """Every solver report, flattened over steps and agents (each with its `step`)."""
        out = []
        for k, d in enumerate(self.diagnostics):
            for r in d.get("reports", []):
                out.append({"step": k, **r})
        return out

    def status_counts(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for r in self.reports():
            counts[str(r.get("status"))] = counts.get(str(r.get("status")), 0) + 1
        return counts

    def fallback_counts(self) -> dict[str, int]:
        """How often each fallback was applied (``none`` excluded)."""
        counts: dict[str, int] = {}
        for r in self.reports():
            fb = str(r.get("fallback", "none"))
            if fb != "none":
                counts[fb] = counts.get(fb, 0) + 1
        return counts

    # -- summary ---------------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        """The section 5 quantities of this run (all distances at control steps unless
        named ``*_substep``: those come from the world's substep-resolution margins)."""
        m = self.episode_metrics
        totals = m.get("totals", {})
        agents = m.get("agents", [])
        eps = self.config.epsilon
        dists = self.pair_distances()
        nbp = self.neighbour_pairs()
        od = self.obstacle_distances()
        u_norm = self.input_norms
        u_bar = np.asarray(self.config.input_bounds, dtype=np.float64)

        def tot_min(kind: str) -> float | None:
            v = totals.get(kind, {}).get("min")
            return None if v is None else float(v)

        def opt(x: float) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)

        s: dict[str, Any] = {
            "scenario": self.config.name,
            "policy": self.policy,
            "controller": self.controller,
            "seed": self.seed,
            "steps": self.steps,
            "duration": float(self.times[-1] - self.times[0]),
            "goals_reached": sum(1 for a in agents if a.get("goal_reached")),
            "n_agents": self.n_agents,
            "time_to_goal": [a.get("time_to_goal") for a in agents],
            "final_error_norms": self.error_norms[-1].tolist(),
            "min_pair_distance": opt(min((float(d.min()) for d in dists.values()), default=math.inf)),
            "min_neighbour_distance": opt(min((float(dists[p].min()) for p in nbp), default=math.inf)),
            "max_neighbour_distance": opt(max((float(dists[p].max()) for p in nbp), default=-math.inf)),
            "collision_bound": min((self.collision_bound(i, j) for i, j in self.pairs()), default=None),
            "connectivity_bound": min((self.connectivity_bound(i, j) for i, j in nbp), default=None),
            "min_obstacle_centre_distance": opt(float(od.min())) if od.size else None,
            "obstacle_bound": float(self.obstacle_bounds().min()) if od.size else None,
            "max_input_norm": float(u_norm.max()) if u_norm.size else 0.0,
            "max_input_norm_over_bound": float((u_norm / u_bar[None]).max()) if u_norm.size else 0.0,
            "input_bound": float(u_bar.min()),
            # Substep resolution (the world's margins): spec. 2 dist − (r_i + r_j), spec. 3
            # d_i − dist, spec. 4 dist − (r_i + r_O); the paper's bounds are margin ≥ ε.
            "min_collision_margin_substep": tot_min("collision"),
            "min_connectivity_margin_substep": tot_min("connectivity"),
            "min_obstacle_margin_substep": tot_min("obstacle"),
            "min_boundary_margin_substep": tot_min("boundary"),
            "min_singularity_margin_substep": tot_min("singularity"),  # None: no pitch (unicycle)
            "epsilon": eps,
            "violations_substep": {
                kind: {"hard": int(t.get("hard_violating_substeps", 0)), "tight": int(t.get("tight_violating_substeps", 0))}
                for kind, t in totals.items()
            },
            "contacts": len(m.get("contacts", [])),
            "terminal_set": self.terminal_entry(),
        }
        if self.lyapunov is not None:
            entries = s["terminal_set"]
            s["all_inside_terminal_set_from"] = (
                max(e["inside_from_time"] for e in entries) if all(e["inside_from_time"] is not None for e in entries) else None
            )
            s["all_stay_after_first_entry"] = all(e["stays_after_first_entry"] for e in entries)
        if self.diagnostics:
            s["solve_time_s"] = self.solve_times or _percentiles([r["wall_time_s"] for r in self.reports()])
            s["solver_status"] = self.status_counts()
            s["fallbacks"] = self.fallback_counts()
            s["max_slack"] = max((float(r.get("max_slack", 0.0)) for r in self.reports()), default=0.0)
            s["max_nominal_slack"] = max((float(r.get("max_nominal_slack", 0.0)) for r in self.reports()), default=0.0)
        return s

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


def _percentiles(values: Sequence[float]) -> dict[str, float]:
    # Same rule as closed_loop.rs: sorted, index round((n − 1) q).
    t = sorted(float(v) for v in values)
    if not t:
        return {"median": 0.0, "p90": 0.0, "max": 0.0}
    pick = lambda q: t[int(round((len(t) - 1) * q))]  # noqa: E731
    return {"median": pick(0.5), "p90": pick(0.9), "max": t[-1]}


def run_dnmpc(
    config: ConfigSource,
    controller: ControllerSource = DEFAULT_CONTROLLER,
    steps: int | None = None,
    seed: int | None = None,
    sensed_points: bool = False,
) -> RunResult:
    """Run the DNMPC in closed loop with the world, entirely in Rust (the fast path).

    ``steps`` defaults to the scenario's episode length, ``seed`` to the config's.
    With ``sensed_points=True`` the logged inputs are replayed in a Python ``World``
    (deterministic: same seed, same inputs, same states) to collect each step's scan
    for the trajectory figure.
    """
    cfg = load_config(config)
    text, label = resolve_controller(controller)
    if steps is not None and steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    log = _core.run_dnmpc(cfg, text, steps, seed)
    result = RunResult.from_log(cfg, log, seed=seed)
    result.controller = label
    if sensed_points:
        result.sensed_points = replay_sensed_points(cfg, result.inputs, seed)
    return result


def replay_sensed_points(config: Config, inputs: np.ndarray, seed: int | None = None) -> list[np.ndarray]:
    """Each step's sensed obstacle surface points (all agents stacked, (k, 3)) when
    ``inputs`` (T, n, n_input) are replayed in a fresh world from the same seed."""
    world = _core.World(config)
    world.reset(seed)
    points = [_scan(world)]
    for u in inputs:
        world.step(np.ascontiguousarray(u, dtype=np.float64))
        points.append(_scan(world))
    return points


def _scan(world: Any) -> np.ndarray:
    pts = [np.asarray(world.sensed_points(i), dtype=np.float64).reshape(-1, 3) for i in range(world.n_agents)]
    return np.concatenate(pts, axis=0) if pts else np.zeros((0, 3))


def run_policy(
    config: ConfigSource,
    policy: Any,
    steps: int | None = None,
    seed: int | None = None,
    controller: ControllerSource | None = DEFAULT_CONTROLLER,
    name: str | None = None,
) -> RunResult:
    """Run any policy (the protocol of `swarmpc.policies`) in a Python step loop.

    V_i is evaluated with ``controller``'s P (None: not logged; a controller that does
    not fit the scenario is skipped). A policy exposing ``last_diagnostics`` (the
    DNMPC) has its per-step solver reports logged.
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
            text, label = resolve_controller(controller)
            meter = _core.Dnmpc(cfg, text)
        except ConfigError:
            meter, label = None, None
    lyap = [] if meter is not None else None

    times = [float(world.time)]
    states = [np.array(world.states, dtype=np.float64)]
    inputs: list[np.ndarray] = []
    diagnostics: list[dict[str, Any]] = []
    sensed = [_scan(world)]
    if lyap is not None:
        lyap.append(np.asarray(meter.lyapunov(world), dtype=np.float64))
    for _ in range(steps):
        u = np.asarray(policy.act(world.states), dtype=np.float64)
        info = world.step(u)
        d = getattr(policy, "last_diagnostics", None)
        if d is not None:
            diagnostics.append(d)
        inputs.append(u.reshape(world.n_agents, world.n_input))
        times.append(float(info.get("time", world.time)))
        states.append(np.array(world.states, dtype=np.float64))
        sensed.append(_scan(world))
        if lyap is not None:
            lyap.append(np.asarray(meter.lyapunov(world), dtype=np.float64))
    n, ni = world.n_agents, world.n_input
    return RunResult(
        config=cfg,
        policy=name or type(policy).__name__,
        controller=label,
        seed=seed,
        times=np.asarray(times),
        states=np.stack(states),
        inputs=np.stack(inputs) if inputs else np.zeros((0, n, ni)),
        lyapunov=np.stack(lyap) if lyap is not None else None,
        eps_omega=np.asarray(meter.eps_omega, dtype=np.float64) if meter is not None else None,
        diagnostics=diagnostics,
        episode_metrics=world.episode_metrics(),
        sensed_points=sensed,
    )


# --------------------------------------------------------------------------- output files


def _state_names(model: str, n_state: int) -> list[str]:
    if model == "unicycle":
        return ["x", "y", "theta"]
    if n_state == 12:
        return ["px", "py", "pz", "phi", "theta", "psi", "vx", "vy", "vz", "wx", "wy", "wz"]
    return [f"z{k}" for k in range(n_state)]


def _input_names(model: str, n_input: int) -> list[str]:
    if model == "unicycle":
        return ["v", "omega"]
    if n_input == 6:
        return ["fx", "fy", "fz", "tx", "ty", "tz"]
    return [f"u{k}" for k in range(n_input)]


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


REPORT_FIELDS = ("status", "qp_status", "scp_iterations", "qp_iterations", "wall_time_s", "max_slack",
                 "max_nominal_slack", "max_tightened_violation", "terminal_slack", "terminal_softened",
                 "fallback", "cost", "merit", "lyapunov", "solver_rebuilds", "qp_solver_fallbacks",
                 "qp_screening_resolves", "qp_screened_rows")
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
    sn, un = _state_names(cfg.model, run.states.shape[2]), _input_names(cfg.model, run.inputs.shape[2])
    written = [write_json(out / "trajectory.json", run.to_dict())]

    en, unorm = run.error_norms, run.input_norms
    def traj_rows() -> Any:
        for k in range(len(run.times)):
            for i in range(run.n_agents):
                u = run.inputs[k, i] if k < run.steps else [None] * len(un)
                yield [k, run.times[k], names[i], *run.states[k, i], *u, en[k, i],
                       unorm[k, i] if k < run.steps else None,
                       run.lyapunov[k, i] if run.lyapunov is not None else None]
    written.append(_write_csv(out / "trajectory.csv",
                              ["step", "time", "agent", *sn, *un, "error_norm", "input_norm", "lyapunov"], traj_rows()))

    pd = run.pair_distances()
    od = run.obstacle_distances()
    header = ["step", "time"] + [f"d_{names[i]}_{names[j]}" for i, j in pd] + [
        f"d_{names[i]}_O{o}" for i in range(run.n_agents) for o in range(od.shape[2])]
    rows = ([k, run.times[k], *(d[k] for d in pd.values()), *od[k].ravel()] for k in range(len(run.times)))
    written.append(_write_csv(out / "distances.csv", header, rows))

    if run.diagnostics:
        written.append(write_json(out / "diagnostics.json", {"scenario": cfg.name, "controller": run.controller,
                                                           "steps": run.diagnostics}))
        def diag_rows() -> Any:
            for k, d in enumerate(run.diagnostics):
                for i, r in enumerate(d.get("reports", [])):
                    m = r.get("margins") or {}
                    extra = [d.get(key, [None] * run.n_agents)[i] if i < len(d.get(key, [])) else None
                             for key in ("bytes_received", "paper_bandwidth_bits_per_s", "measured_bandwidth_bits_per_s")]
                    yield [k, d.get("time"), names[r.get("agent", i)], *(r.get(f) for f in REPORT_FIELDS),
                           *(m.get(f) for f in MARGIN_FIELDS), *extra, d.get("dropped_messages")]
        written.append(_write_csv(
            out / "diagnostics.csv",
            ["step", "time", "agent", *REPORT_FIELDS, *(f"margin_{f}" for f in MARGIN_FIELDS),
             "bytes_received", "paper_bandwidth_bits_per_s", "measured_bandwidth_bits_per_s", "dropped_messages"],
            diag_rows()))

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
        f"{s['scenario']}: {s['policy']}" + (f" (controller {s['controller']})" if s.get("controller") else "")
        + f", {s['steps']} steps ({s['duration']:g} s), seed {s['seed']}",
        f"  goals reached: {s['goals_reached']}/{s['n_agents']}"
        + ("  (time to goal: " + ", ".join(f(t, ".2f") for t in s["time_to_goal"]) + " s)" if s.get("time_to_goal") else ""),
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
        lines.append(f"  V_i <= eps_Omega ({f(s['terminal_set'][0]['eps_omega'], 'g')}) to the end: "
                     + "; ".join(parts) + f"  ({stay})")
    if "solve_time_s" in s:
        t = s["solve_time_s"]
        lines.append(f"  solve time [ms]: median {t['median'] * 1e3:.3f}  p90 {t['p90'] * 1e3:.3f}  max {t['max'] * 1e3:.3f}")
        fb = s.get("fallbacks") or {}
        lines.append("  fallbacks: " + (", ".join(f"{k} {v}" for k, v in sorted(fb.items())) or "none")
                     + "; solver status: " + ", ".join(f"{k} {v}" for k, v in sorted(s.get("solver_status", {}).items()))
                     + f"; max slack {s.get('max_slack', 0.0):.3g}")
    lines.append("  substep-resolution margins and violating substeps (hard: margin <= 0, tight: margin < eps = "
                 f"{s['epsilon']:g}):")
    mins = {"collision": s["min_collision_margin_substep"], "connectivity": s["min_connectivity_margin_substep"],
            "obstacle": s["min_obstacle_margin_substep"], "boundary": s["min_boundary_margin_substep"],
            "singularity": s.get("min_singularity_margin_substep")}
    for kind, v in s["violations_substep"].items():
        m = mins.get(kind)
        if m is None and v["hard"] == 0 and v["tight"] == 0:
            continue  # a kind this scenario does not have (no obstacles, no pitch)
        lines.append(f"    {kind:<13} hard {v['hard']:>6}  tight {v['tight']:>6}  min margin {f(m, '+.6f')}")
    lines.append(f"  contacts: {s['contacts']}")
    return lines


__all__ = [
    "CONTROLLERS_ENV",
    "RunResult",
    "available_controllers",
    "certify",
    "controller_dirs",
    "format_certificate",
    "format_summary",
    "replay_sensed_points",
    "resolve_controller",
    "run_dnmpc",
    "run_policy",
    "write_run",
]
