"""The paper's decentralized NMPC as a policy of the project's protocol.

The controller runs in Rust (`swarmpc._core.Dnmpc`): at every sampling time it reads
each agent's *local view* from the world (own state, the agents within d_i and N_i
with their published plans, its reconstructed obstacles, the boundary), solves every
agent's FHOCP in the configured flow (sequential round robin or concurrent) and
returns all agents' inputs with per-agent solver reports. Observations passed to
``act`` are therefore not used to compute the inputs: the decentralised information
each agent may use is enforced by the core's types, not by what a caller hands in.

Use with a bare World::

    world = swarmpc.World(cfg); world.reset(seed)
    policy = DnmpcPolicy(world); policy.reset(world, seed)   # controller="auto"
    while ...:
        world.step(policy.act(world.states))
        policy.last_diagnostics["reports"][i]["status"]

With the PettingZoo parallel API (``policy.reset(env)``; the world is
``env.unwrapped.world``)::

    obs, infos = env.reset(seed=seed); policy.reset(env, seed)
    obs, rew, term, trunc, infos = env.step(policy.act_dict(obs))

With the AEC API, the round's inputs of all agents are computed once, at the first
agent's turn of a round (the world has not stepped since), and each agent gets its
row: a round is identified by the world's step count, so every agent of a round acts
on the same sampling time t_k, as in the paper::

    env.reset(seed=seed); policy.reset(env, seed)
    for agent in env.agent_iter():
        obs, rew, term, trunc, info = env.last()
        env.step(None if term or trunc else policy.action(agent))
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .._core import Dnmpc
from .base import world_behind


class DnmpcPolicy:
    """The DNMPC of all agents of one scenario (see the module docstring for usage).

    ``controller`` is a controller name (``"paper"`` → configs/controllers/paper_dnmpc.json),
    a path to a controller JSON file, or a dict in that schema; ``"auto"`` (the default)
    is the shipped controller suited to each world's scenario
    (`swarmpc.controllers.default_controller`: ``paper`` for the paper's scenario, one
    per model for every other scenario of any agent count). The Rust controller is
    built here when ``env_or_world`` is given and afresh at every ``reset`` (episodes
    are reproducible: the same seed gives the same inputs as :func:`swarmpc.run_dnmpc`).

    After each ``act``: ``last_diagnostics`` is the step's dict (``time``, ``reports``
    per agent: status, qp_status, scp_iterations, wall_time_s, max_slack, fallback,
    margins, lyapunov, …; ``bytes_received``, bandwidths, ``dropped_messages``), and
    ``history`` holds every step's since the last reset (``keep_history=False`` turns
    the history off); ``plans()`` gives each agent's published plan (predicted
    positions and the input sequence) of the last step.
    """

    def __init__(self, env_or_world: Any = None, controller: Any = "auto", keep_history: bool = True) -> None:
        from ..controllers import DEFAULT_CONTROLLER, resolve_controller

        self.controller = controller
        # "auto" is resolved against each scenario the policy is bound to.
        self._auto = isinstance(controller, str) and controller == DEFAULT_CONTROLLER
        self.controller_json, self.controller_label = (
            ("", DEFAULT_CONTROLLER) if self._auto else resolve_controller(controller)
        )
        self.keep_history = keep_history
        self.core: Dnmpc | None = None
        self._config_json: str | None = None
        self._world: Any = None
        self._agent_names: list[str] = []
        self.last_diagnostics: dict[str, Any] | None = None
        self.history: list[dict[str, Any]] = []
        self._round: tuple[int, float] | None = None
        self._round_actions: np.ndarray | None = None
        if env_or_world is not None:
            self._attach(env_or_world)
            self._bind(self._world)

    def _attach(self, env_or_world: Any) -> None:
        self._world = world_behind(env_or_world)
        # Agent keys: the environment's (PettingZoo `possible_agents`), else the config's names.
        names = getattr(env_or_world, "possible_agents", None)
        self._agent_names = list(names) if names else list(self._world.config.agent_names)

    def _bind(self, world: Any) -> Dnmpc:
        cfg = world.config
        if self._auto:
            from ..controllers import resolve_controller

            self.controller_json, self.controller_label = resolve_controller(self.controller, cfg)
        self.core = Dnmpc(cfg, self.controller_json)
        self._config_json = cfg.to_json()
        return self.core

    @property
    def world(self) -> Any:
        return self._world

    @property
    def eps_omega(self) -> list[float]:
        """ε_Ω of each agent's terminal set."""
        return list(self._require().eps_omega)

    def reset(self, env_or_world: Any = None, seed: int | None = None) -> None:
        """Start an episode: bind to the world (of ``env_or_world``, else the one given
        before), forget plans and warm starts, reseed the communication-fault draws
        (``seed=None``: the controller config's seed). Call after the world's reset."""
        if env_or_world is not None:
            self._attach(env_or_world)
        self._require_world()
        # A fresh core controller (~35 ms for the paper scenario) besides `Dnmpc.reset`:
        # an episode must not depend on the ones before it, whatever solver state the
        # core keeps (tests/python/test_dnmpc_policy.py checks that the core's reset alone
        # gives the same episodes too).
        self._bind(self._world).reset(seed)
        self.last_diagnostics = None
        self.history = []
        self._round = None
        self._round_actions = None

    def _require_world(self) -> None:
        if self._world is None:
            raise RuntimeError("DnmpcPolicy needs a world: pass it to the constructor or to reset(env_or_world)")

    def _require(self) -> Dnmpc:
        """The core controller (built with the world, so present once a world is bound)."""
        self._require_world()
        if self.core is None:
            raise RuntimeError("DnmpcPolicy has no controller: call reset(env_or_world) to build it")
        return self.core

    def _round_key(self) -> tuple[int, float]:
        return (int(self._world.step_count), float(self._world.time))

    def act(self, observations: Any = None) -> np.ndarray:
        """All agents' inputs at the world's current time, shape (n_agents, n_input).

        Solves once per sampling time: a second call before the world steps returns the
        same inputs (and does not advance the plans). ``observations`` are not read
        (see the module docstring).
        """
        core = self._require()
        key = self._round_key()
        if self._round == key and self._round_actions is not None:
            return self._round_actions.copy()
        actions, diag = core.act(self._world)
        self._round, self._round_actions = key, np.asarray(actions, dtype=np.float64)
        self.last_diagnostics = diag
        if self.keep_history:
            self.history.append(diag)
        return self._round_actions.copy()

    def diagnostics(self) -> dict[str, float | int | bool]:
        """The last step's solver summary as flat numbers (empty before the first ``act``):
        summed and largest per-agent wall time, SCP and QP iterations, the largest slack,
        how many agents used a fallback, did not converge or applied an input violating Z_i
        over the applied interval, the largest such violation, plan bytes received, dropped
        messages."""
        d = self.last_diagnostics
        if not d:
            return {}
        reports = d.get("reports", [])
        times = [float(r.get("wall_time_s", 0.0)) for r in reports]
        return {
            "dnmpc_solve_time_s": sum(times),
            "dnmpc_max_agent_solve_time_s": max(times, default=0.0),
            "dnmpc_scp_iterations": sum(int(r.get("scp_iterations", 0)) for r in reports),
            "dnmpc_qp_iterations": sum(int(r.get("qp_iterations", 0)) for r in reports),
            "dnmpc_max_slack": max((float(r.get("max_slack", 0.0)) for r in reports), default=0.0),
            "dnmpc_fallbacks": sum(r.get("fallback", "none") not in ("none", None) for r in reports),
            "dnmpc_unconverged": sum(r.get("status") != "converged" for r in reports),
            "dnmpc_unsafe_applied": sum(not r.get("applied_safe", True) for r in reports),
            "dnmpc_max_applied_violation": max(
                (float(r.get("applied_interval_violation", 0.0)) for r in reports), default=0.0
            ),
            "dnmpc_bytes_received": sum(int(b) for b in d.get("bytes_received", [])),
            "dnmpc_dropped_messages": int(d.get("dropped_messages", 0)),
        }

    def act_dict(self, observations: Any = None) -> dict[str, np.ndarray]:
        """``act`` as ``{agent: input row}`` for the PettingZoo parallel API (keys: the
        env's ``possible_agents``, or the config's agent names for a bare World)."""
        u = self.act(observations)
        return {name: u[i].copy() for i, name in enumerate(self._agent_names)}

    def action(self, agent: str | int, observation: Any = None) -> np.ndarray:
        """One agent's input for the AEC API: its row of the round's inputs, computed at
        the first call of the round (see the module docstring)."""
        u = self.act(observation)
        i = self._agent_names.index(agent) if isinstance(agent, str) else int(agent)
        return u[i].copy()

    def plans(self) -> list[dict[str, Any] | None]:
        """The plan each agent published at the last ``act`` (None before the first):
        ``times`` (P,), ``positions`` (P, dim) of the predicted trajectory its neighbours
        received, and ``inputs`` (N, n_input), the optimal input sequence whose first row
        was applied; plus ``agent``, ``step``, ``start_time``, ``dt``."""
        return self._require().plans()

    def lyapunov(self, world: Any = None) -> list[float]:
        """V_i = e_iᵀ P_i e_i of each agent in ``world`` (default: the bound world)."""
        return list(self._require().lyapunov(world_behind(world) if world is not None else self._world))

    def __call__(self, observations: Any) -> Any:
        """Mapping observations (parallel API) give a dict, anything else an array."""
        if isinstance(observations, Mapping) and set(observations) <= set(self._agent_names):
            return self.act_dict(observations)
        return self.act(observations)
