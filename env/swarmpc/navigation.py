"""The PettingZoo navigation environment (parallel and AEC) on a `swarmpc.World`.

Use it through the versioned entry module::

    from swarmpc import navigation_v0
    env = navigation_v0.parallel_env(max_cycles=100)          # concurrent flow
    aec = navigation_v0.env(agent_order=[2, 0, 1])             # the paper's sequential flow

All options live in :class:`NavigationConfig` (one dataclass, documented per field); the
keyword arguments of `parallel_env`, `env` and `raw_env` are its fields. Observations,
rewards, costs and terminations are computed in Rust (src/task/),
the same code that `swarmpc.VectorEnv` runs in batches.

Infos are flat and keep one spec from `reset` on (libraries such as TorchRL build their
info spec from the reset infos and fail on a key or a nested dict they have not seen):
every agent's info, at reset and at every step, has exactly the keys of `INFO_KEYS`
(the AEC env adds `round_actions` and `round_acted`), with the same types and shapes:

- ``cost`` (float): how many of `cost_kinds` were hard-violated in the step;
- ``costs``, ``margins`` (float64 arrays of 5, in the order of `swarmpc.rewards.KINDS`):
  1.0 per hard-violated kind; the step's minimum margin per kind (+inf without a partner);
- ``contacts`` (int): contacts of this agent that started in the step (the events
  themselves are ``env.last_step["contacts"]``, tuples (kind, a, b, started, time);
  per-kind contact flags ``env.last_step["in_contact"]``);
- ``goal_reached`` (bool).

Reset infos carry the neutral values: 0.0, zeros, +inf margins, 0, False. The episode
metrics (a nested dict) are ``env.episode_metrics()``; with ``metrics_in_infos=True`` the
final infos also carry them as ``"episode_metrics"`` (for loops that reset on their own,
such as SuperSuit's vector envs; spec-inferring clients need it off).
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from gymnasium.spaces import Box
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils import AgentSelector, wrappers

from . import _core, spaces
from ._core import ActionError, Config, World
from ._inputs import check_agent_action, check_seed, numeric_array
from .config import ConfigSource, _config_error, load_config
from .observations import ObservationLayout
from .rewards import KINDS, RewardWeights
from .scenarios import find_scenario

if TYPE_CHECKING:
    from .render import Renderer

PAPER_SCENARIO = "paper_unicycle.json"
#: The paper's scenario acts in the order of its agents 3, 1, 2.
PAPER_ORDER = (2, 0, 1)

#: The keys of every agent's info (parallel and AEC), at reset and at every step.
INFO_KEYS = ("cost", "costs", "margins", "contacts", "goal_reached")
_N_KINDS = len(KINDS)

METADATA: dict[str, Any] = {
    "name": "swarmpc_navigation_v0",
    "render_modes": ["human", "rgb_array"],
    "render_fps": 10,
    "is_parallelizable": True,
}


@dataclass(frozen=True)
class NavigationConfig:
    """Every option of the navigation environment (all have defaults).

    config: scenario path, dict or `swarmpc.Config` (default: the paper's section 5
        scenario, configs/scenarios/paper_unicycle.json).
    max_cycles: truncation after this many control steps (default: the scenario's
        episode duration / h).
    render_mode: None, "rgb_array" or "human".
    agent_order: AEC round-robin order as agent indices or names (default: the paper's
        3, 1, 2 for the paper scenario, index order otherwise).
    reward: `RewardWeights` or a dict of its fields.
    max_neighbours, k_agents, k_obstacles: observation slot counts (default: every N_i of
        the scenario, the 4 nearest agents, up to 4 obstacles).
    terminate_on_goal: an agent terminates after `settle_time` s within its goal tolerances.
    terminate_on_violation: kinds whose hard violation terminates the agent (default none,
        so metrics keep counting).
    cost_kinds: kinds that count in `cost` (default all five).
    randomize: draw a fresh feasible scenario at each reset, seeded by the reset seed,
        with `randomize_obstacles` obstacles (default the config's count) and the
        generator's `randomize_ranges` (swarmpc.scenarios.RANGE_KEYS). The spaces fit
        every episode: action bounds are the generator's, and `state()` has room for
        max(config's, randomised) obstacles (empty slots are zeros, radius 0).
    start_perturbation: perturb every episode's starts, seeded by the episode's seed (the
        config's scenario, or the randomised one): a dict with `position_std` [m] and
        `angle_std` [rad] (Gaussian shifts of each position and wrapped-angle component),
        `toward_goal` ([lo, hi] in [0, 1]: every start first moves the same fraction,
        drawn uniformly in [lo, hi], of the way to its goal) and `max_tries` (draws until the
        scenario passes validation, default 100). A training curriculum
        (`{"toward_goal": [0, 0.9]}` starts many episodes near the goals) or robustness
        draws. Default None: the scenario's starts.
    reward_scale: every reward is multiplied by this positive finite factor (costs,
        margins and metrics are not): the default 1 leaves rewards as computed; ~1e-2
        brings the paper task's returns of order -10^3 per episode to order -10, which
        suits value losses that clip (RLlib's PPO).
    metrics_in_infos: the final infos of every agent also carry the episode metrics (a
        nested dict) under "episode_metrics". Off by default: the key appears only at an
        episode's end, which breaks clients that infer an info spec from reset (TorchRL).
    render_size: (width, height) of rgb_array frames in pixels.
    render_trail: trail length in control steps.
    render_view: (azimuth, elevation) in degrees of the projected view of 3D scenarios.
    """

    config: ConfigSource | None = None
    max_cycles: int | None = None
    render_mode: str | None = None
    agent_order: Sequence[int | str] | None = None
    reward: RewardWeights | Mapping[str, Any] = field(default_factory=RewardWeights)
    max_neighbours: int | None = None
    k_agents: int | None = None
    k_obstacles: int | None = None
    terminate_on_goal: bool = False
    settle_time: float = 0.0
    terminate_on_violation: Sequence[str] = ()
    cost_kinds: Sequence[str] | None = None
    randomize: bool = False
    randomize_obstacles: int | None = None
    randomize_ranges: Mapping[str, Any] | None = None
    start_perturbation: Mapping[str, Any] | None = None
    reward_scale: float = 1.0
    metrics_in_infos: bool = False
    render_size: tuple[int, int] = (480, 480)
    render_trail: int = 50
    render_view: tuple[float, float] = (-60.0, 30.0)

    @classmethod
    def from_kwargs(cls, **kw: Any) -> NavigationConfig:
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(kw) - names)
        if unknown:
            hints = []
            for k in unknown:
                close = difflib.get_close_matches(k, names, n=1)
                hints.append(repr(k) + (f" (did you mean {close[0]!r}?)" if close else ""))
            raise TypeError(f"unknown navigation option(s) {', '.join(hints)}; accepted: {', '.join(sorted(names))}")
        if kw.get("render_mode") not in (None, *METADATA["render_modes"]):
            raise ValueError(
                f"render_mode must be None or one of {METADATA['render_modes']}, got {kw['render_mode']!r}"
            )
        if "reward_scale" in kw:
            scale = kw["reward_scale"]
            ok = isinstance(scale, (int, float, np.integer, np.floating)) and not isinstance(scale, bool)
            if not ok or not np.isfinite(scale) or scale <= 0:
                message = f"reward_scale must be a positive finite number, got {scale!r}"
                raise _config_error(message, [("reward_scale", message)])
            kw["reward_scale"] = float(scale)
        return cls(**kw)

    def load(self) -> Config:
        return load_config(self.config if self.config is not None else find_scenario(PAPER_SCENARIO))

    def settings(self) -> dict[str, Any]:
        """The TaskSettings of the core (src/task/settings.rs) as a dict."""
        reward = self.reward if isinstance(self.reward, RewardWeights) else RewardWeights(**self.reward)
        s: dict[str, Any] = {
            "max_cycles": self.max_cycles,
            "observation": {
                "max_neighbours": self.max_neighbours,
                "k_agents": self.k_agents,
                "k_obstacles": self.k_obstacles,
            },
            "reward": reward.to_settings(),
            "terminate_on_goal": bool(self.terminate_on_goal),
            "settle_time": float(self.settle_time),
            "terminate_on_violation": list(self.terminate_on_violation),
            "cost_kinds": None if self.cost_kinds is None else list(self.cost_kinds),
        }
        if self.randomize:
            s["randomize"] = {
                "n_obstacles": self.randomize_obstacles,
                "ranges": dict(self.randomize_ranges) if self.randomize_ranges else None,
            }
        if self.start_perturbation is not None:
            s["start_perturbation"] = dict(self.start_perturbation)
        return s

    def settings_json(self) -> str:
        return json.dumps(self.settings())

    def episode_template(self, cfg: Config) -> Config:
        """A config with the facts every episode shares (agent and obstacle counts,
        input bounds): `cfg` itself, or under randomisation the generator's scenario for
        seed 0 with the same settings."""
        if not self.randomize:
            return cfg
        n_obstacles = len(cfg.obstacles) if self.randomize_obstacles is None else int(self.randomize_obstacles)
        ranges = {**dict(self.randomize_ranges or {}), "model": cfg.model}
        return _core.random_scenario(cfg.n_agents, n_obstacles, 0, json.dumps(ranges))


def reset_info() -> dict[str, Any]:
    """An info of `INFO_KEYS` with neutral values (no step measured yet)."""
    return {
        "cost": 0.0,
        "costs": np.zeros(_N_KINDS),
        "margins": np.full(_N_KINDS, np.inf),
        "contacts": 0,
        "goal_reached": False,
    }


def flatten_infos(infos: dict[str, dict[str, Any]]) -> None:
    """The core's step infos made flat in place: the per-kind dicts become rows of one
    (n, 2, 5) array per step (costs, margins; KINDS order; one numpy call for all
    agents), the contact events the number that started."""
    rows = np.array([[list(i["costs"].values()), list(i["margins"].values())] for i in infos.values()])
    for k, info in enumerate(infos.values()):
        info["costs"] = rows[k, 0]
        info["margins"] = rows[k, 1]
        contacts = info["contacts"]
        info["contacts"] = sum(1 for c in contacts if c["started"]) if contacts else 0


def agent_names(n: int) -> list[str]:
    return [f"agent_{i}" for i in range(n)]


def resolve_order(order: Sequence[int | str] | None, cfg: Config) -> list[int]:
    n = cfg.n_agents
    if order is None:
        return list(PAPER_ORDER) if cfg.name == "paper_unicycle" and n == 3 else list(range(n))
    names = agent_names(n)
    out = []
    for a in order:
        i = names.index(a) if isinstance(a, str) and a in names else a
        if not isinstance(i, (int, np.integer)) or not 0 <= int(i) < n:
            raise ValueError(f"agent_order entries must be agent indices 0..{n - 1} or names {names}, got {a!r}")
        out.append(int(i))
    if sorted(out) != list(range(n)):
        raise ValueError(f"agent_order must list every agent exactly once, got {list(order)}")
    return out


class NavigationParallelEnv(ParallelEnv):
    """Concurrent flow: every agent acts at once, then the world advances one period h.

    `step(actions)` takes a dict with exactly one entry per live agent (``env.agents``):
    a missing live agent, ``{}``, or a key that is not an agent name raises
    `swarmpc.ActionError` naming them. Each action is None (zero input) or real numbers
    (numpy float or integer arrays, Python floats, ints, lists of them): n_input finite
    values (extra axes of length 1 are fine) or one value for all inputs. Bool, complex,
    string, bytes, object and datetime64 arrays, NaN or inf, or a wrong shape raise
    `ActionError`; nothing is stepped then. Keys of agents already done are ignored.
    `reset(seed=s)` takes None or a non-negative integer below 2**64: a negative or too
    large one is a `ValueError`, a non-integer a `TypeError` (as for the AEC env).
    """

    metadata = METADATA

    def __init__(self, **kwargs: Any):
        self.options = NavigationConfig.from_kwargs(**kwargs)
        self.render_mode = self.options.render_mode
        cfg = self.options.load()
        self.world = World(cfg)
        self._task = _core.Task(self.world, self.options.settings_json())
        self.possible_agents = agent_names(cfg.n_agents)
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.layout = ObservationLayout(self._task.layout(self.world), 2 if cfg.planar else 3)
        obs_space = spaces.observation_space(self.layout)
        self._obs_spaces = {a: obs_space for a in self.possible_agents}
        template = self.options.episode_template(cfg)
        self._act_spaces = {
            a: spaces.action_space(float(template.input_bounds[i]), cfg.n_input) for a, i in self._index.items()
        }
        #: Obstacle rows of `state()`: room for the config's and every randomised episode's.
        self.state_obstacle_slots = max(len(cfg.obstacles), len(template.obstacles))
        self.state_space = spaces.state_space(len(self._state_vector()))
        self._reward_scale = self.options.reward_scale
        self.agent_order = [self.possible_agents[i] for i in resolve_order(self.options.agent_order, cfg)]
        self._obs = np.zeros((cfg.n_agents, self.layout.dim), dtype=np.float32)
        self._last_step: dict[str, Any] | None = None
        self._stepped = False
        self._renderer: Renderer | None = None

    def __reduce__(self) -> tuple[Callable[[dict[str, Any]], NavigationParallelEnv], tuple[dict[str, Any]]]:
        # Pickled as its options (the config as JSON): SuperSuit's concat_vec_envs copies
        # environments with cloudpickle. A copy starts unreset, like a new environment.
        options = dataclasses.replace(self.options, config=json.loads(self.options.load().to_json()))
        return (_rebuild_parallel, (dataclasses.asdict(options),))

    # -- spaces -------------------------------------------------------------------------
    def observation_space(self, agent: str) -> Box:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> Box:
        return self._act_spaces[agent]

    @property
    def max_cycles(self) -> int:
        return self._task.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        # Takes effect at the next reset (the task is rebuilt with the new limit).
        self.options = dataclasses.replace(self.options, max_cycles=int(value))
        self._task = _core.Task(self.world, self.options.settings_json())
        self.agents = []

    # -- episode ------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, npt.NDArray[np.float32]], dict[str, dict[str, Any]]]:
        self._obs = self._task.reset(self.world, check_seed(seed))
        self.agents = self.possible_agents[:]
        self._last_step = None
        self._stepped = False
        if self.render_mode is not None:
            renderer = self._get_renderer()
            renderer.reset()
            renderer.record(self.world)
        obs = {a: self._obs[i] for a, i in self._index.items()}
        infos: dict[str, dict[str, Any]] = {a: reset_info() for a in self.agents}
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, npt.NDArray[np.float32]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if not self.agents:
            raise RuntimeError("step() called on an environment with no live agents; call reset()")
        live = self.agents
        self._check_actions(actions, live)
        # One native call steps the world and builds every dict (rows of obs are views of
        # self._obs); the infos are then made flat (INFO_KEYS, as documented above).
        self._obs, obs, rewards, terminations, truncations, infos, self.agents = self._task.step_agents(
            self.world, actions, live
        )
        if infos:
            flatten_infos(infos)
        if self._reward_scale != 1.0:
            scale = self._reward_scale
            rewards = {a: r * scale for a, r in rewards.items()}
        self._last_step = None
        self._stepped = True
        if not self.agents and self.options.metrics_in_infos:
            metrics = self.world.episode_metrics()
            for a in live:
                infos[a]["episode_metrics"] = metrics
        if self.render_mode is not None:
            self._get_renderer().record(self.world)
            if self.render_mode == "human":
                self.render()
        return obs, rewards, terminations, truncations, infos

    def _check_actions(self, actions: Any, live: Sequence[str]) -> None:
        """ActionError unless `actions` maps every live agent (and only agent names) to
        a real numeric action or None; shape and finiteness are the core's to check."""
        if not isinstance(actions, Mapping):
            raise ActionError(
                f"actions must be a dict of agent name -> action for the live agents {list(live)}, "
                f"got {type(actions).__name__}"
            )
        missing = [a for a in live if a not in actions]
        unknown = [k for k in actions if k not in self._index]
        if missing or unknown:
            problems = []
            if missing:
                problems.append(f"no action for live agent(s) {missing}")
            if unknown:
                problems.append(f"unknown agent(s) {unknown}")
            raise ActionError(
                f"{'; '.join(problems)}: step() takes one action per live agent {list(live)} (None for zero input)"
            )
        for a in live:
            act = actions[a]
            if act is not None and not (isinstance(act, np.ndarray) and act.dtype.kind == "f"):
                numeric_array(act, f"the action of {a!r}")

    def check_action(self, agent: str, action: Any) -> None:
        """ActionError naming `agent` unless `action` is one the step accepts (see the
        class docstring); the AEC env checks each action when it is given."""
        check_agent_action(action, agent, self.world.config.n_input)

    def _state_vector(self) -> npt.NDArray[np.float32]:
        cfg = self.world.config
        obstacles = cfg.obstacles
        parts = [self.world.states.ravel(), cfg.goals.ravel(), obstacles.ravel()]
        empty = self.state_obstacle_slots - len(obstacles)
        if empty > 0:
            parts.append(np.zeros(empty * 4))
        return np.concatenate(parts).astype(np.float32)

    def state(self) -> npt.NDArray[np.float32]:
        """Global state for centralised critics, float32: every z_i, every z_i,des and
        `state_obstacle_slots` obstacle rows [c, r] (the true obstacles, then empty slots
        of zeros, radius 0, when an episode has fewer); one size for every episode."""
        return self._state_vector()

    def episode_metrics(self) -> dict[str, Any]:
        """The world's episode metrics so far (with ``metrics_in_infos=True`` the final
        infos also carry them as "episode_metrics")."""
        return self.world.episode_metrics()

    @property
    def last_step(self) -> dict[str, Any] | None:
        """The core's full output of the last step (arrays), for wrappers and rendering
        (built on first access after each step)."""
        if self._last_step is None and self._stepped:
            self._last_step = self._task.last_output(self.world)
        return self._last_step

    # -- rendering ----------------------------------------------------------------------
    def render(self) -> npt.NDArray[np.uint8] | None:
        if self.render_mode is None:
            warnings.warn(
                "render() called with render_mode=None; pass render_mode='rgb_array' or 'human'", stacklevel=2
            )
            return None
        renderer = self._get_renderer()
        frame = renderer.draw(self.world, self.last_step)
        if self.render_mode == "rgb_array":
            return frame
        renderer.show(frame, 1.0 / self.metadata["render_fps"])
        return None

    def _get_renderer(self) -> Renderer:
        if self._renderer is None:
            from .render import Renderer

            o = self.options
            self._renderer = Renderer(size=o.render_size, trail=o.render_trail, view=o.render_view)
        return self._renderer

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _rebuild_parallel(options: dict[str, Any]) -> NavigationParallelEnv:
    return NavigationParallelEnv(**options)


class raw_env(AECEnv):
    """Sequential flow (the paper's): agents act one at a time in `agent_order`; the world
    advances once per full round. Each agent sees the actions of those who already acted
    in this round, flat in its info (same shapes at every step, from reset on):
    ``infos[agent]["round_actions"]`` (float64, (n_agents, n_input): row j is agent j's
    input this round, zeros for those still to act; None counts as zeros) and
    ``["round_acted"]`` (bool, (n_agents,)); `round_actions()` gives the same as a dict
    {agent: action as given}.

    `step(action)` checks the action at once, by the parallel env's rules (None for zero
    input, or n_input finite real numbers; bool, complex, string, bytes, object and
    datetime64 arrays are rejected): a bad one raises `swarmpc.ActionError` naming the
    agent and leaves the env as it was, the same agent still to act, so a corrected
    action can follow. A done agent's step ignores its action (PettingZoo passes None).
    """

    metadata = METADATA

    def __init__(self, **kwargs: Any):
        super().__init__()
        self._par = NavigationParallelEnv(**kwargs)
        self.render_mode = self._par.render_mode
        self.possible_agents = self._par.possible_agents
        self.agent_order = self._par.agent_order
        self.state_space = self._par.state_space
        cfg = self._par.world.config
        self._shape = (cfg.n_agents, cfg.n_input)
        self._round_u = np.zeros(self._shape)
        self._round_acted = np.zeros(cfg.n_agents, dtype=bool)

    @property
    def world(self) -> World:
        return self._par.world

    @property
    def layout(self) -> ObservationLayout:
        return self._par.layout

    @property
    def max_cycles(self) -> int:
        return self._par.max_cycles

    def observation_space(self, agent: str) -> Box:
        return self._par.observation_space(agent)

    def action_space(self, agent: str) -> Box:
        return self._par.action_space(agent)

    def _order(self, live: Sequence[str]) -> list[str]:
        s = set(live)
        return [a for a in self.agent_order if a in s]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        _, self.infos = self._par.reset(seed=seed, options=options)
        self.agents = self._order(self._par.agents)
        self._actions: dict[str, Any] = {}
        self._agent_selector = AgentSelector(self.agents)
        self.agent_selection = self._agent_selector.reset()
        self.rewards = dict.fromkeys(self.agents, 0.0)
        self._cumulative_rewards = dict.fromkeys(self.agents, 0.0)
        self.terminations = dict.fromkeys(self.agents, False)
        self.truncations = dict.fromkeys(self.agents, False)
        self._round_u[:] = 0.0
        self._round_acted[:] = False
        for info in self.infos.values():
            self._set_round(info)

    def _set_round(self, info: dict[str, Any]) -> None:
        info["round_actions"] = self._round_u.copy()
        info["round_acted"] = self._round_acted.copy()

    def round_actions(self) -> dict[str, Any]:
        """The actions given so far in this round, by agent, as they were given."""
        return dict(self._actions)

    def observe(self, agent: str) -> npt.NDArray[np.float32]:
        # Every agent's row, a done agent's too (clients such as TorchRL observe them all).
        return self._par._obs[self._par._index[agent]]

    def state(self) -> npt.NDArray[np.float32]:
        return self._par.state()

    def episode_metrics(self) -> dict[str, Any]:
        return self._par.episode_metrics()

    def step(self, action: Any) -> None:
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            # A done agent's action is ignored, whatever it is (PettingZoo expects None;
            # TorchRL passes its batch's array for every agent it steps).
            self._actions.pop(agent, None)
            self._was_dead_step(None)
            return
        self._par.check_action(agent, action)
        if self._agent_selector.is_last():
            # A new dict: if the core still rejects the step, nothing here has changed.
            _, rew, term, trunc, infos = self._par.step({**self._actions, agent: action})
            self._cumulative_rewards[agent] = 0.0
            self.rewards = dict(rew)
            self.terminations = dict(term)
            self.truncations = dict(trunc)
            self.infos = infos
            self._actions = {}
            self._round_u[:] = 0.0
            self._round_acted[:] = False
            for a in self.agents:
                self._set_round(self.infos[a])
            self._accumulate_rewards()
            live = self._order(self._par.agents)
            if live:
                self._agent_selector = AgentSelector(live)
                self.agent_selection = self._agent_selector.reset()
            self._deads_step_first()
        else:
            self._actions[agent] = action
            i = self._par._index[agent]
            self._round_u[i] = 0.0 if action is None else np.asarray(action, dtype=np.float64).reshape(-1)
            self._round_acted[i] = True
            self._cumulative_rewards[agent] = 0.0
            self.agent_selection = self._agent_selector.next()
            self._set_round(self.infos[self.agent_selection])
            self._clear_rewards()

    def render(self) -> npt.NDArray[np.uint8] | None:
        return self._par.render()

    def close(self) -> None:
        self._par.close()


def parallel_env(**kwargs: Any) -> NavigationParallelEnv:
    """The concurrent-flow environment (keyword arguments: NavigationConfig's fields)."""
    return NavigationParallelEnv(**kwargs)


def env(**kwargs: Any) -> AECEnv:
    """The sequential-flow (AEC) environment with PettingZoo's order-enforcing wrapper."""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
