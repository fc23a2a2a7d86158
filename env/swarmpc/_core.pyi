"""Type stubs for the compiled core `swarmpc._core` (src/python/ in the Rust crate).

Units are SI, angles radians. States are in the paper's coordinates:
unicycle z = [x, y, theta], u = [v, omega]; rigid body z = [p(3), phi, theta, psi,
p_dot(3), omega(3)], u = [force(3, world frame), torque(3, body frame)].
"""

from typing import Any, Literal

import numpy as np
import numpy.typing as npt

_F64 = npt.NDArray[np.float64]
_Bool = npt.NDArray[np.bool_]

# Safety-metric kinds used as keys of margins / violations / totals.
_Kind = Literal["collision", "connectivity", "obstacle", "boundary", "singularity"]

class SwarmpcError(Exception):
    """Base class of every error raised by swarmpc."""

class ConfigError(SwarmpcError, ValueError):
    """A scenario config was rejected; `issues` lists every (field path, message)."""

    issues: list[tuple[str, str]]

class ActionError(SwarmpcError, ValueError):
    """An action array had the wrong shape or non-finite values (the world is unchanged)."""

class SolverError(SwarmpcError, RuntimeError):
    """An optimisation solver failed in a way the caller must handle."""

class NumericalError(SwarmpcError, ArithmeticError):
    """The world produced a non-finite state (named agent); it stopped there and needs reset()."""

class InternalError(SwarmpcError, RuntimeError):
    """A broken invariant inside the core (a bug: please report it)."""

class BusyError(SwarmpcError, RuntimeError):
    """The object is in use by another thread: swarmpc objects are not thread-safe, use
    one per thread."""

class StateError(SwarmpcError, RuntimeError):
    """The object must be reset first: a call on it was interrupted (KeyboardInterrupt)
    or failed inside the core (InternalError) partway. Every method but `reset()` and the
    size getters raises this until a reset succeeds (a Batch needs `reset()` of all envs;
    a RunRecorder cannot be reset)."""

def _debug_panic_next(entry: str | None, inside_core: bool = False) -> None:
    """For tests: the next call of entry point `entry` ("World.step", "certify", ...)
    panics at its start or, with `inside_core`, in its core work; None disarms."""

class Config:
    """A validated scenario (see configs/scenarios/ and the README's config reference)."""

    @staticmethod
    def from_json(text: str) -> Config:
        """Parse and validate JSON text; raises ConfigError listing every violation."""
    def to_json(self) -> str:
        """The scenario as JSON in the schema `from_json` reads (round-trips)."""
    def summary(self) -> str:
        """A short human-readable description (agents, model, neighbour sets, obstacles)."""
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def n_agents(self) -> int: ...
    @property
    def agent_names(self) -> list[str]: ...
    @property
    def model(self) -> Literal["unicycle", "rigid_body"]: ...
    @property
    def n_state(self) -> int: ...
    @property
    def n_input(self) -> int: ...
    @property
    def state_names(self) -> list[str]:
        """Names of z's components (unicycle: x, y, theta; rigid body: px, ..., wz)."""
    @property
    def input_names(self) -> list[str]:
        """Names of u's components (unicycle: v, omega; rigid body: fx, ..., tz)."""
    @property
    def position_indices(self) -> list[int]:
        """Indices of the position p in z (2 for planar models, 3 otherwise)."""
    @property
    def wrapped_angle_indices(self) -> list[int]:
        """Indices of the angles wrapped to (-pi, pi] in errors z - z_des."""
    @property
    def planar(self) -> bool:
        """True when the model lives in the plane z = 0 (positions have z = 0)."""
    @property
    def control_period(self) -> float:
        """h [s], the zero-order-hold period of one `World.step`."""
    @property
    def substeps(self) -> int:
        """Physics substeps per control period (metrics are evaluated at each)."""
    @property
    def steps(self) -> int:
        """Episode length in control steps (duration / h, rounded)."""
    @property
    def epsilon(self) -> float:
        """The margin ε of the constraint set Z_i."""
    @property
    def seed(self) -> int:
        """Default seed of `World.reset()` without a seed."""
    @property
    def neighbours(self) -> list[list[int]]:
        """N_i as agent indices (fixed from t = 0)."""
    @property
    def radii(self) -> _F64:
        """r_i, shape (n_agents,)."""
    @property
    def input_bounds(self) -> _F64:
        """ū_i, shape (n_agents,)."""
    @property
    def sensing_ranges(self) -> _F64:
        """d_i, shape (n_agents,)."""
    @property
    def detection_ranges(self) -> _F64:
        """b_i, shape (n_agents,)."""
    @property
    def initial_states(self) -> _F64:
        """z_i(0), shape (n_agents, n_state)."""
    @property
    def goals(self) -> _F64:
        """z_i,des, shape (n_agents, n_state)."""
    @property
    def workspace(self) -> tuple[_F64, float]:
        """(centre p_W shape (3,), radius r_W)."""
    @property
    def obstacles(self) -> _F64:
        """Shape (n_obstacles, 4): rows [cx, cy, cz, r]."""
    @property
    def masses(self) -> _F64:
        """Nominal masses, shape (n_agents,); nan for kinematic models (unicycle)."""
    @property
    def inertias(self) -> _F64:
        """Nominal principal inertias, shape (n_agents, 3); nan for kinematic models."""
    @property
    def gravity(self) -> _F64:
        """Gravitational acceleration per agent, shape (n_agents, 3)."""
    @property
    def disturbance_bound(self) -> float:
        """w̄ = sup_t ‖w(t)‖ of the scenario's disturbance."""

def kind_names() -> list[str]:
    """The safety kinds ("collision", "connectivity", "obstacle", "boundary",
    "singularity"), in the order of every per-kind array of the core."""

def reward_defaults() -> dict[str, Any]:
    """The reward weights a task uses when its settings name none (keys q, r, the five
    kinds, goal_bonus); the defaults of `swarmpc.rewards.RewardWeights`."""

def random_scenario(n_agents: int, n_obstacles: int, seed: int, ranges_json: str = "{}") -> Config:
    """A random scenario that passes validation (rejection sampling).

    `ranges_json` is a JSON object with optional keys: model ("unicycle" | "rigid_body"),
    workspace_radius (float), agent_radius [lo, hi], obstacle_radius [lo, hi],
    sensing_factor [lo, hi] (d_i = factor · 2 · max r), input_bound (float), max_tries (int).
    Raises ConfigError when no valid scenario is found within max_tries.
    """

class World:
    """The simulated world of one scenario: Rapier plant, sensing and exact safety metrics."""

    def __init__(self, config: Config) -> None: ...
    def reset(self, seed: int | None = None) -> None:
        """Back to t = 0 (initial states); `None` uses the config's seed."""
    def step(self, actions: npt.ArrayLike) -> dict[str, Any]:
        """Apply float64 actions of shape (n_agents, n_input) for one control period.

        Inputs outside ‖u‖ ≤ ū are projected onto the ball (counted as saturation).
        Raises ActionError on a wrong shape, non-finite values, or values that are not
        real numbers (bool, complex, string, bytes, object, datetime64), leaving the
        world unchanged. Returns {"time", "step", "applied", "saturated", "margins",
        "violations", "violations_tight", "in_contact", "contacts"}; margins are minima
        over the step's substeps, per kind ("collision", "connectivity", "obstacle",
        "boundary", "singularity") and agent; "contacts" lists contact events
        {"kind", "a", "b", "started", "time"}.
        """
    def episode_metrics(self) -> dict[str, Any]:
        """Episode aggregates: {"time", "steps", "substeps", "agents", "totals", "contacts"}."""
    def local_view(self, i: int) -> dict[str, Any]:
        """What agent i knows: {"agent", "time", "state", "goal", "radius",
        "sensing_range", "detection_range", "input_bound", "epsilon", "neighbours",
        "sensed", "obstacles", "workspace"}. Raises IndexError for a bad index."""
    def sensed_points(self, i: int) -> _F64:
        """Surface points of agent i's last scan, shape (k, 3)."""
    @property
    def time(self) -> float: ...
    @property
    def step_count(self) -> int: ...
    @property
    def n_agents(self) -> int: ...
    @property
    def n_state(self) -> int: ...
    @property
    def n_input(self) -> int: ...
    @property
    def seed(self) -> int:
        """The seed of the last reset."""
    @property
    def boundary_inset(self) -> float:
        """How far inside r_W the physical (tiled) wall may lie [m]; rigid-body boundary
        contacts can start this much before the exact boundary margin reaches 0
        (kinematic unicycles' boundary contacts are judged on the exact sphere)."""
    @property
    def positions(self) -> _F64:
        """p_i(t), shape (n_agents, 3) (z = 0 for planar models)."""
    @property
    def states(self) -> _F64:
        """z_i(t) in the paper's coordinates, shape (n_agents, n_state)."""
    @property
    def config(self) -> Config: ...

# The DNMPC (src/mpc/, binding src/python/mpc.rs). `controller_json` is the text of a
# controller config (configs/controllers/*.json); `swarmpc.controllers` resolves names and paths.

def run_dnmpc(
    config: Config,
    controller_json: str,
    steps: int | None = None,
    seed: int | None = None,
    scans: bool = False,
    label: str | None = None,
) -> dict[str, Any]:
    """Run the DNMPC in closed loop with the world, entirely in Rust (GIL released).

    Returns the run log (src/rollout/): {"scenario", "policy" ("dnmpc"), "controller"
    (`label`, default the config's name), "seed", "n_agents", "n_state", "n_input",
    "control_period", "times" (k = 0..steps), "states" (per step, flattened
    n_agents × n_state), "inputs" (per step), "applied" and "saturated" (per step, what
    the world applied), "lyapunov" (V_i per step), "eps_omega" (per agent), "diagnostics"
    (per step: {"time", "reports" (per agent), "bytes_received",
    "paper_bandwidth_bits_per_s", "measured_bandwidth_bits_per_s", "dropped_messages",
    "detour" and "guided" (per agent: solved for a deadlock detour goal / a guidance goal)}),
    "scans" (with `scans`: per step and agent, the sensed points of the last scan; else
    None), "episode_metrics" (the world's, substep resolution), "nominal_metrics" (None),
    "solve_time_median_s", "solve_time_p90_s", "solve_time_max_s", "summary" (the run
    summary, see `swarmpc.RunResult.summary`)}. Raises ConfigError for an invalid
    controller config or one that does not fit the scenario, SolverError when the loop
    cannot go on.
    """

class RunRecorder:
    """The core's run log for a policy stepped from Python: `step` steps the world and
    logs the step as `run_dnmpc` does; V_i and ε_Ω come from `meter`, the solver
    diagnostics from `meter`'s last `act` (when the policy is that DNMPC)."""

    def __init__(
        self,
        world: World,
        meter: Dnmpc | None = None,
        policy: str = "policy",
        controller: str | None = None,
        seed: int | None = None,
        scans: bool = False,
    ) -> None: ...
    def step(self, actions: npt.ArrayLike) -> dict[str, Any]:
        """`World.step(actions)` on the recorder's world, logged; returns its dict."""
    def finish(self) -> dict[str, Any]:
        """The run log with the episode metrics and the summary, as `run_dnmpc` returns it."""
    @property
    def steps(self) -> int:
        """Control steps logged so far."""

def certify(config: Config, controller_json: str) -> dict[str, Any]:
    """The theory certificate: {"controller", "scenario", "sample_period",
    "prediction_horizon", "agents" (per agent: terminal ingredients, lipschitz_g,
    lipschitz_v, eps_psi, eps_omega, disturbance_bound (each {"value", "source"}),
    "tightening" (the option's name), "tightening_guarantee" (what its radius guarantees),
    "tube" (per stage {"time", "radius", "tightened_set_empty", "empty_because"}),
    "tightened_sets_empty_at_any_stage", "first_empty_stage",
    "largest_admissible_disturbance", "condition3_holds", "ultimate_bound",
    "unsensed_encounter" ({"speed_bound", "closing_per_period", "room", "holds",
    "speed_limit_that_holds", "statement"}: whether an agent beyond the sensing range can
    reach the collision distance within one period)), "notes"}."""

def controller_settings(controller_json: str) -> dict[str, Any]:
    """The controller config as the core reads it: every default filled in, matrices
    written out as rows, "sample_period" and "prediction_horizon" None where the
    scenario gives them. Raises ConfigError for an invalid config."""

class Dnmpc:
    """The DNMPC of all agents of one scenario, stepped from Python."""

    def __init__(self, config: Config, controller_json: str) -> None: ...
    def reset(self, seed: int | None = None) -> None:
        """Forget plans and warm starts; reseed the communication-fault draws."""
    def act(self, world: World) -> tuple[_F64, dict[str, Any]]:
        """Solve every agent's FHOCP on its local view of `world` (in the configured flow):
        (inputs of shape (n_agents, n_input), the step's diagnostics dict). With the
        controller's `shield` on, the inputs are the shielded ones and each report holds
        "shield": {"status", "correction", "one_step_margin", "safe", "wall_time_s"}."""
    def plans(self) -> list[dict[str, Any] | None]:
        """The plan each agent published at the last `act` (None before): `agent`,
        `step`, `start_time`, `dt`, `times` (P,), `positions` (P, dim), `inputs`
        (N, n_input), the input sequence whose rollout the positions are."""
    def lyapunov(self, world: World) -> list[float]:
        """V_i = e_iᵀ P_i e_i of each agent in `world`."""
    @property
    def eps_omega(self) -> list[float]:
        """ε_Ω of each agent's terminal set."""

# --- The CBF-QP safety filter (src/cbf/) ---

class CbfFilter:
    """The decentralised CBF-QP safety filter of all agents of one scenario: per agent one
    small Clarabel QP on its local view (collision, obstacle, boundary and connectivity
    barriers, ‖u‖ ≤ ū), exact one-step rows, documented fallbacks. `options_json`: gains,
    margins, slack weights ("" or "{}": the defaults); ConfigError with field paths."""

    def __init__(self, config: Config, options_json: str = "") -> None: ...
    @property
    def options(self) -> dict[str, Any]:
        """The options as read, every default filled in."""
    def filter(self, world: World, u_nom: npt.ArrayLike) -> tuple[_F64, list[dict[str, Any]]]:
        """Filter the nominal inputs (n_agents, n_input) on each agent's local view of
        `world`: (inputs, one report per agent: status "qp" | "nominal" (soft_barriers
        off: kept as it is) | "projected" | "turned" | "relaxed" | "brake" | "stop",
        fallback, safe, one_step_margin, qp_status, qp_iterations, qp_solves, soft_rows,
        hard_rows, max_slack, correction, solve_time_s)."""
    def one_step_margins(self, world: World, u: npt.ArrayLike) -> list[float]:
        """Each agent's smallest slack of its one-step rows (no margin) for the inputs `u`:
        >= 0 where its share of every hard limit holds over the coming control period."""

# --- The learning task and batched worlds (src/task/) ---

_F32 = npt.NDArray[np.float32]

def observation_layout(config: Config, settings_json: str = "{}") -> list[tuple[str, int, int, int]]:
    """(name, offset, length, slot_size) of each observation block for a config and task
    settings: "error", "last_input", "neighbours", "agents", "obstacles", "boundary"."""

class Task:
    """Observations, rewards, costs, terminations, episode seeds and scenario
    randomisation of one world; the world is passed to each call. `settings_json` is a
    JSON object of TaskSettings (see swarmpc.navigation_v0.NavigationConfig)."""

    def __init__(self, world: World, settings_json: str = "{}") -> None: ...
    def reset(self, world: World, seed: int | None = None) -> _F32:
        """Start an episode; seed None takes the next seed of the current sequence.
        With randomisation the world is rebuilt in place. Returns (n_agents, obs_dim)."""
    def step(self, world: World, actions: npt.ArrayLike) -> dict[str, Any]:
        """One control step; agents already done get zero input. Returns {"obs" (n, d)
        float32, "reward" (n,), "cost" (n,), "costs" (n, 5), "margins" (n, 5),
        "terminated" (n,), "truncated" (n,), "goal_reached" (n,), "violations_tight"
        (n, 5), "in_contact" (n, 5), "saturated" (n,), "applied" (n, m), "time", "step",
        "contacts" [(kind, a, b, started, time)]}; columns of 5 follow `Task.kinds()`."""
    def step_agents(
        self, world: World, actions: dict[str, Any], live: list[str]
    ) -> tuple[
        _F32, dict[str, _F32], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict[str, Any]], list[str]
    ]:
        """The parallel env's whole step in one call: `actions` maps names "agent_i" to
        actions (None: zero input), `live` lists the live agents. Returns (obs (n, d),
        {name: obs row (a view)}, rewards, terminations, truncations, infos {"cost",
        "costs", "margins", "contacts", "goal_reached"}, names still live), dicts over
        `live` in its order. Unknown names raise KeyError; bad actions ActionError."""
    def last_output(self, world: World) -> dict[str, Any] | None:
        """The last step's full output, as `step` returns it (None before the first)."""
    def observe(self, world: World) -> _F32:
        """Current observations (n_agents, obs_dim) without stepping."""
    def obs_dim(self, world: World) -> int: ...
    def layout(self, world: World) -> list[tuple[str, int, int, int]]: ...
    @property
    def max_cycles(self) -> int: ...
    @property
    def randomized(self) -> bool: ...
    @property
    def done(self) -> _Bool:
        """Agents terminated or truncated in the running episode, (n_agents,)."""
    @staticmethod
    def kinds() -> list[str]:
        """Order of the kinds in the columns of `costs` and `margins`."""

class Batch:
    """`num_envs` worlds stepped in parallel in Rust (rayon); env b's seed sequence
    starts at seed + b; an env whose agents are all done is reset at once."""

    def __init__(self, config: Config, num_envs: int, seed: int = 0, settings_json: str = "{}") -> None: ...
    def reset(self, seed: int | None = None, indices: list[int] | None = None) -> _F32:
        """Reset the envs in `indices` (all when None); returns (num_envs, n_agents, obs_dim).
        ConfigError (a bad index, or no scenario for a selected env's episode under
        randomisation) leaves every env unchanged."""
    def step(self, actions: npt.ArrayLike) -> dict[str, Any]:
        """Step with float64 actions (num_envs, n_agents, n_input). Returns arrays of shape
        (num_envs, n_agents, ...): "obs", "reward", "cost", "costs", "margins",
        "terminated", "truncated", "goal_reached", and "done" (num_envs,); for a done env
        "obs" is already the first observation of its next episode. Raises ActionError for
        bad actions and, under randomisation, ConfigError while some env's next episode
        has no scenario (generated when its current episode starts); either way no env
        is stepped."""
    @property
    def final_observation(self) -> _F32:
        """Last observations of each env's previous episode, (num_envs, n_agents, obs_dim)."""
    def final_metrics(self, b: int) -> dict[str, Any] | None:
        """Episode metrics of env b's previous episode (None before one has ended)."""
    def final_record(self, b: int) -> EpisodeRecord | None:
        """Env b's previous episode as a record that later episodes leave unchanged
        (None before one has ended); `.metrics()` builds the dict."""
    def episode_metrics(self, b: int) -> dict[str, Any]: ...
    def config(self, b: int) -> Config:
        """The scenario env b runs now (changes per episode with randomisation)."""
    def positions(self, b: int) -> _F64: ...
    def states(self, b: int) -> _F64: ...
    @property
    def step_counts(self) -> list[int]: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def n_agents(self) -> int: ...
    @property
    def n_input(self) -> int: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def max_cycles(self) -> int: ...
    def __len__(self) -> int: ...

class EpisodeRecord:
    """One finished episode of a batch env; the metrics dict is built on demand."""

    def metrics(self) -> dict[str, Any]:
        """The episode metrics, as `World.episode_metrics()` gave them at the episode's end."""
