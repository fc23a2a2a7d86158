"""Property-based tests (hypothesis) of the Python API's promises on arbitrary input.

- Mutated configs (shipped scenarios and the test configs with fields set to extremes,
  NaN, inf, huge integers, strings, lists, or removed) load, or raise `ConfigError`
  whose issues each name a field path; nothing else.
- Random action arrays (any shape, dtype, non-finite or huge values) on `World.step`,
  the parallel env, the AEC env and `VectorEnv`: accepted exactly when the documented
  rules accept them, with finite states afterwards, or `ActionError` with the world
  unchanged.
- Random call sequences on the envs (reset, step, bad step, observe, state, close, in
  any order, before reset and after the episode ends) behave as documented: only
  `SwarmpcError` subclasses, or the PettingZoo / Gymnasium conventions named here.

Profiles: `SWARMPC_HYPOTHESIS_PROFILE=ci` (default: derandomized, a few hundred examples
in all) or `long` (randomized, over 10^5 examples in all; see DEVELOPERS.md). The number
of examples each property ran is printed at the end of the module (``pytest -s``).
"""

from __future__ import annotations

import collections
import contextlib
import copy
import json
import math
import os
import warnings
from typing import Any

import numpy as np
import pytest
import swarmpc
from conftest import SHIPPED, rigid_config, unicycle_config
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from swarmpc import navigation_v0
from swarmpc.vector import VectorEnv

PROFILE = os.environ.get("SWARMPC_HYPOTHESIS_PROFILE", "ci")
if PROFILE not in ("ci", "long"):
    raise ValueError(f"SWARMPC_HYPOTHESIS_PROFILE must be `ci` or `long`, got {PROFILE!r}")
_COMMON: dict[str, Any] = {
    "deadline": None,
    "database": None,
    "print_blob": True,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
}
settings.register_profile("swarmpc-ci", derandomize=True, **_COMMON)
settings.register_profile("swarmpc-long", derandomize=False, **_COMMON)
COUNTS: collections.Counter[str] = collections.Counter()


def budget(ci: int, long: int) -> settings:
    """This property's example count under the active profile."""
    return settings(settings.get_profile(f"swarmpc-{PROFILE}"), max_examples=ci if PROFILE == "ci" else long)


@pytest.fixture(scope="module", autouse=True)
def _report_counts():
    yield
    total = sum(COUNTS.values())
    lines = ", ".join(f"{k} {v}" for k, v in sorted(COUNTS.items()))
    print(f"\nhypothesis profile {PROFILE}: {total} examples ({lines})")


# -- values --------------------------------------------------------------------------

EDGE_FLOATS = [
    math.nan,
    math.inf,
    -math.inf,
    0.0,
    -0.0,
    5e-324,
    2.2250738585072014e-308,
    1e-300,
    1.0,
    -1.0,
    8.0,
    -20.0,
    1e154,
    1.4e154,
    1e200,
    1e300,
    -1e300,
    1.7976931348623157e308,
]
HUGE_INTS = [2**31, 2**32 - 1, 2**32, 2**53 + 1, 2**63, 2**64 - 1, 2**64, -(2**63) - 1, 10**30, 10**400]
WEIRD = st.one_of(
    st.sampled_from(EDGE_FLOATS),
    st.sampled_from(HUGE_INTS),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
    st.sampled_from([True, False, None, "", "x", "nan", "1e999", "unicycle", "rigid_body", [], {}, [1.0], [[]]]),
    st.sampled_from([np.float64(0.5), np.float32(1.5), np.int64(3), b"ab", (1.0, 2.0), {1.0}]),
    st.text(max_size=6),
    st.lists(st.one_of(st.floats(), st.integers()), max_size=4),
)


# -- mutated configs -----------------------------------------------------------------

BASES = [json.loads(p.read_text()) for p in SHIPPED] + [rigid_config(), unicycle_config()]


def _paths(obj: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out += _paths(v, (*prefix, i))
    return out


def _at(obj: Any, path: tuple) -> Any:
    for k in path:
        obj = obj[k]
    return obj


@st.composite
def mutated_configs(draw: st.DrawFn) -> dict:
    cfg = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 4))):
        paths = _paths(cfg)[1:]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = _at(cfg, path[:-1]), path[-1]
        op = draw(st.sampled_from(["replace", "replace", "replace", "scale", "delete", "extra"]))
        if op == "delete":
            del parent[key]
        elif op == "scale" and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            factor = draw(st.sampled_from([-1, 0, 1e-9, 1e6, 1e300, 2**40]))
            with contextlib.suppress(OverflowError):  # a huge int times a float
                parent[key] = parent[key] * factor
        elif op == "extra" and isinstance(parent, dict):
            parent[draw(st.sampled_from(["colour", "radius ", "Radius"]))] = copy.deepcopy(draw(WEIRD))
        else:
            # a copy: sampled containers are shared between examples
            parent[key] = copy.deepcopy(draw(WEIRD))
    return cfg


@budget(ci=80, long=30_000)
@given(mutated_configs())
def test_mutated_configs_load_or_raise_config_error_naming_fields(cfg):
    COUNTS["configs"] += 1
    try:
        swarmpc.load_config(cfg)
    except swarmpc.ConfigError as e:
        assert e.issues, "a ConfigError carries at least one issue"
        for path, message in e.issues:
            assert path, f"an issue without a field path: {message}"
            assert message


@pytest.mark.parametrize(
    ("value", "words"),
    [
        pytest.param(10**400, "beyond the float range", id="huge-int"),
        pytest.param(np.float32(0.5), "float32", id="numpy-float32"),
        pytest.param(np.int64(3), "int64", id="numpy-int64"),
        pytest.param(b"ab", "bytes", id="bytes"),
        pytest.param({0.5}, "set", id="set"),
    ],
)
def test_config_dict_values_json_cannot_hold_name_their_field(value, words):
    cfg = rigid_config()
    cfg["agents"][1]["radius"] = value
    with pytest.raises(swarmpc.ConfigError, match=words) as err:
        swarmpc.load_config(cfg)
    assert [p for p, _ in err.value.issues] == ["agents[1].radius"]


def test_an_unknown_empty_key_has_a_field_path():
    cfg = rigid_config()
    cfg[""] = 1
    with pytest.raises(swarmpc.ConfigError) as err:
        swarmpc.load_config(cfg)
    assert all(p for p, _ in err.value.issues), err.value.issues


# -- actions -------------------------------------------------------------------------

ELEMENT = st.one_of(st.sampled_from(EDGE_FLOATS), st.floats(allow_nan=True, allow_infinity=True), st.floats(-30, 30))
REAL_DTYPES = [np.float64, np.float32, np.float16, np.int64, np.int32, np.uint8, np.uint64]
BAD_DTYPES = [np.bool_, np.complex128, "U3", "S3", object, "datetime64[s]", "timedelta64[s]"]


def _cast(values: np.ndarray, dtype: Any) -> np.ndarray:
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kind = np.dtype(dtype).kind
        if kind in "iu":
            info = np.iinfo(dtype)
            clean = np.nan_to_num(values, nan=0.0, posinf=info.max, neginf=info.min)
            return np.clip(clean, info.min, info.max).astype(dtype)
        if kind in "US":
            return values.astype(str).astype(dtype)
        if kind in "mM":
            return np.nan_to_num(values).clip(-1e9, 1e9).astype(np.int64).astype(dtype)
        return values.astype(dtype)


@st.composite
def action_likes(draw: st.DrawFn, shape: tuple[int, ...]) -> Any:
    """Something passed as actions: mostly numpy arrays of `shape` or of another shape,
    of real, bool, complex, string, object or time dtypes; sometimes nested lists,
    scalars, strings, bytes, None, ragged lists."""
    kind = draw(st.integers(0, 9))
    if kind == 9:
        return draw(st.sampled_from([None, "abc", b"ab", {}, [1.0, [2.0, 3.0]], 1.5, 7, [], ()]))
    if kind == 8:
        return draw(st.lists(st.one_of(ELEMENT, st.integers(-(2**70), 2**70)), max_size=6))
    s = draw(hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)) if kind >= 5 else shape
    values = draw(hnp.arrays(np.float64, s, elements=ELEMENT))
    dtype = draw(st.sampled_from(REAL_DTYPES + REAL_DTYPES + BAD_DTYPES))
    arr = _cast(values, dtype)
    if kind == 4:
        return arr.tolist()
    return arr


def _as_real(x: Any) -> np.ndarray | None:
    """`x` as a float64 array when it is real numbers (float or integer, not bool), else None."""
    if isinstance(x, (str, bytes)):
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            arr = np.asarray(x)
    except (TypeError, ValueError):
        return None
    if arr.dtype.kind not in "fiu":
        return None
    return arr.astype(np.float64)


def env_action_accepted(x: Any, n_input: int) -> bool:
    """The envs' documented rule for one agent's action: None, or real numbers, finite,
    n_input of them (extra axes of length 1 are fine) or one value for all inputs."""
    if x is None:
        return True
    arr = _as_real(x)
    if arr is None:
        return False
    shape_ok = arr.size == n_input and sum(k != 1 for k in arr.shape) <= 1
    return shape_ok and bool(np.isfinite(arr).all())


def _norm_ok(u: np.ndarray) -> bool:
    """‖u‖² has no overflow (beyond that the projection has its own property below)."""
    return bool(np.all(np.abs(u) < 1e150))


def check_projection(actions: np.ndarray, applied: np.ndarray, saturated: np.ndarray, bounds: np.ndarray) -> None:
    for i, (u, a, b) in enumerate(zip(actions, applied, bounds)):
        norm = float(np.linalg.norm(u))
        if norm > b * (1 + 1e-12):
            assert saturated[i], f"agent {i}: ‖u‖ = {norm} > ū = {b} but not saturated"
            assert abs(np.linalg.norm(a) - b) <= 1e-9 * b, f"agent {i}: {u} (‖u‖ > ū = {b}) applied as {a}"
        elif norm < b * (1 - 1e-12):
            assert not saturated[i]
            np.testing.assert_array_equal(a, u)


PAPER = swarmpc.load_config(SHIPPED[[p.name for p in SHIPPED].index("paper_unicycle.json")])
WORLD_CONFIGS = {"paper": PAPER, "rigid": swarmpc.load_config(rigid_config())}
_WORLDS: dict[str, swarmpc.World] = {}


def world_of(name: str) -> swarmpc.World:
    if name not in _WORLDS:
        _WORLDS[name] = swarmpc.World(WORLD_CONFIGS[name])
    return _WORLDS[name]


def world_snapshot(w: swarmpc.World) -> tuple:
    return (w.time, w.step_count, w.states.tobytes(), w.positions.tobytes(), json.dumps(w.episode_metrics()))


@st.composite
def world_cases(draw: st.DrawFn, huge: bool = False) -> tuple[str, int, list]:
    name = draw(st.sampled_from(sorted(WORLD_CONFIGS)))
    cfg = WORLD_CONFIGS[name]
    shape = (cfg.n_agents, cfg.n_input)
    if huge:
        mags = st.sampled_from([1e154, 1.4e154, 1e200, 1e300, 1.7976931348623157e308])
        signs = st.sampled_from([1.0, -1.0])
        big = st.builds(lambda m, s: m * s, mags, signs)
        steps = [draw(hnp.arrays(np.float64, shape, elements=big))]
    else:
        steps = draw(st.lists(action_likes(shape), min_size=1, max_size=3))
    return name, draw(st.integers(0, 2**64 - 1)), steps


@budget(ci=60, long=25_000)
@given(world_cases())
def test_world_step_accepts_valid_actions_and_refuses_the_rest_unchanged(case):
    COUNTS["world"] += 1
    name, seed, steps = case
    w = world_of(name)
    w.reset(seed)
    n, m = w.n_agents, w.n_input
    bounds = np.asarray(w.config.input_bounds, dtype=np.float64)
    for actions in steps:
        arr = _as_real(actions)
        valid = arr is not None and arr.shape == (n, m) and bool(np.isfinite(arr).all())
        before = world_snapshot(w)
        try:
            out = w.step(actions)
        except swarmpc.ActionError as e:
            assert str(e)
            assert world_snapshot(w) == before, "a refused step changed the world"
            assert not valid, f"valid actions refused: {e}"
            continue
        assert valid, f"accepted actions the docs reject: {actions!r}"
        assert np.isfinite(w.states).all(), f"non-finite states after {actions!r}"
        if _norm_ok(arr):
            check_projection(arr, np.asarray(out["applied"]), np.asarray(out["saturated"]), bounds)


@budget(ci=20, long=2_000)
@given(world_cases(huge=True))
def test_world_step_projects_huge_inputs_onto_the_input_ball(case):
    COUNTS["world-huge"] += 1
    name, seed, (actions,) = case
    w = world_of(name)
    w.reset(seed)
    out = w.step(actions)
    bounds = np.asarray(w.config.input_bounds, dtype=np.float64)
    for i, (u, a) in enumerate(zip(actions, np.asarray(out["applied"]))):
        scale = np.max(np.abs(u))
        direction = u / scale / np.linalg.norm(u / scale)
        np.testing.assert_allclose(a, bounds[i] * direction, rtol=1e-9, err_msg=f"agent {i}: {u}")


# -- the envs ------------------------------------------------------------------------

N_INPUT = PAPER.n_input
AGENTS = [f"agent_{i}" for i in range(PAPER.n_agents)]
_ENVS: dict[str, Any] = {}


def cached(name: str, make: Any) -> Any:
    if name not in _ENVS:
        _ENVS[name] = make()
    return _ENVS[name]


def agent_action_likes() -> st.SearchStrategy:
    return st.one_of(action_likes((N_INPUT,)), action_likes((1, N_INPUT)), st.none(), st.floats(-10, 10))


@st.composite
def action_dicts(draw: st.DrawFn) -> dict[str, Any]:
    d = {a: draw(agent_action_likes()) for a in AGENTS if draw(st.integers(0, 14))}
    if not draw(st.integers(0, 14)):
        d[draw(st.sampled_from(["bogus", "agent_9", ""]))] = np.zeros(N_INPUT)
    return d


def parallel_snapshot(env: Any) -> tuple:
    return (env.world.time, env.world.states.tobytes(), list(env.agents))


def assert_finite_outputs(*arrays: Any) -> None:
    for a in arrays:
        assert np.isfinite(np.asarray(a, dtype=np.float64)).all(), f"non-finite output {a!r}"


@budget(ci=50, long=15_000)
@given(st.integers(0, 2**64 - 1), st.lists(action_dicts(), min_size=1, max_size=3))
def test_parallel_env_accepts_valid_action_dicts_and_refuses_the_rest_unchanged(seed, steps):
    COUNTS["parallel"] += 1
    env = cached("parallel", lambda: navigation_v0.parallel_env(max_cycles=50))
    env.reset(seed=seed)
    for actions in steps:
        valid = set(actions) == set(env.agents) and all(env_action_accepted(actions[a], N_INPUT) for a in env.agents)
        before = parallel_snapshot(env)
        try:
            obs, rew, _term, _trunc, _infos = env.step(actions)
        except swarmpc.ActionError as e:
            assert str(e)
            assert parallel_snapshot(env) == before, "a refused step changed the env"
            assert not valid, f"valid actions refused: {e}"
            continue
        assert valid, f"accepted actions the docs reject: {actions!r}"
        assert_finite_outputs(env.world.states, *obs.values(), list(rew.values()))


def aec_snapshot(env: Any) -> tuple:
    raw = env.unwrapped
    return (
        env.agent_selection,
        raw.world.time,
        raw.world.states.tobytes(),
        repr(raw._actions),
        repr({a: i.get("round_actions", {}) for a, i in raw.infos.items()}),
        dict(raw._cumulative_rewards),
    )


@budget(ci=50, long=15_000)
@given(st.integers(0, 2**64 - 1), st.lists(agent_action_likes(), min_size=1, max_size=8))
def test_aec_env_accepts_each_valid_action_and_refuses_the_rest_unchanged(seed, actions):
    COUNTS["aec"] += 1
    env = cached("aec", lambda: navigation_v0.env(max_cycles=50))
    env.reset(seed=seed)
    for action in actions:
        valid = env_action_accepted(action, N_INPUT)
        before = aec_snapshot(env)
        try:
            env.step(action)
        except swarmpc.ActionError as e:
            assert env.agent_selection in str(e), f"the error names another agent: {e}"
            assert aec_snapshot(env) == before, "a refused step changed the env"
            assert not valid, f"valid action refused: {e}"
            continue
        assert valid, f"accepted an action the docs reject: {action!r}"
        assert_finite_outputs(env.unwrapped.world.states, *(env.observe(a) for a in env.agents))


def vector_snapshot(venv: VectorEnv) -> tuple:
    b = venv.batch
    return (list(b.step_counts), *(b.states(i).tobytes() for i in range(venv.num_envs)))


def vector_accepted(x: Any, shape: tuple[int, ...]) -> bool:
    arr = _as_real(x)
    return arr is not None and arr.shape == shape and bool(np.isfinite(arr).all())


@budget(ci=50, long=10_000)
@given(
    st.integers(0, 2**64 - 1),
    st.lists(action_likes((2, PAPER.n_agents, N_INPUT)), min_size=1, max_size=3),
)
def test_vector_env_accepts_valid_batches_and_refuses_the_rest_unchanged(seed, steps):
    COUNTS["vector"] += 1
    venv = cached("vector", lambda: VectorEnv(num_envs=2, max_cycles=50))
    venv.reset(seed=seed)
    shape = (venv.num_envs, venv.n_agents, venv.n_input)
    for actions in steps:
        valid = vector_accepted(actions, shape)
        before = vector_snapshot(venv)
        try:
            obs, rew, _term, _trunc, infos = venv.step(actions)
        except swarmpc.ActionError as e:
            assert str(e)
            assert vector_snapshot(venv) == before, "a refused step changed the batch"
            assert not valid, f"valid actions refused: {e}"
            continue
        assert valid, f"accepted actions the docs reject: {actions!r}"
        assert_finite_outputs(obs, rew, infos["cost"], *(venv.batch.states(b) for b in range(venv.num_envs)))


# -- call sequences ------------------------------------------------------------------

OPS = st.lists(
    st.sampled_from(
        ["reset", "reset_seed", "step", "step", "step", "step_bad", "observe", "state", "metrics", "close"]
    ),
    max_size=25,
)
GOOD = np.array([1.0, 0.2])
BAD = np.array([np.nan, 0.0])


@budget(ci=30, long=10_000)
@given(OPS, st.integers(0, 2**32))
def test_parallel_env_call_sequences_behave_as_documented(ops, seed):
    COUNTS["parallel-sequence"] += 1
    env = navigation_v0.parallel_env(max_cycles=3)
    for op in ops:
        live = list(env.agents)
        if op in ("reset", "reset_seed"):
            obs, infos = env.reset(seed=seed if op == "reset_seed" else None)
            reset_keys = set(next(iter(infos.values())))
            assert sorted(obs) == sorted(env.possible_agents) and env.agents == env.possible_agents
            assert_finite_outputs(*obs.values())
        elif op in ("step", "step_bad"):
            actions = {a: (BAD if op == "step_bad" else GOOD) for a in live}
            if not live:
                # no live agents (before the first reset, after the episode): the env says
                # to reset, as PettingZoo's parallel API expects
                with pytest.raises(RuntimeError, match="reset"):
                    env.step(actions)
            elif op == "step_bad":
                before = parallel_snapshot(env)
                with pytest.raises(swarmpc.ActionError):
                    env.step(actions)
                assert parallel_snapshot(env) == before
            else:
                obs, rew, term, trunc, infos = env.step(actions)
                assert_finite_outputs(*obs.values(), list(rew.values()))
                assert set(env.agents) == {a for a in live if not (term[a] or trunc[a])}
                # Final infos keep the per-step keys only (metrics: env.episode_metrics(),
                # or metrics_in_infos=True), so no key an RL library reserves appears.
                assert all(set(infos[a]) == set(reset_keys) for a in live)
                if not env.agents:
                    assert env.episode_metrics()["steps"] == 3
        elif op == "observe":
            assert env.last_step is None or isinstance(env.last_step, dict)
        elif op == "state":
            assert_finite_outputs(env.state())
        elif op == "metrics":
            assert isinstance(env.episode_metrics(), dict)
        else:
            env.close()


@budget(ci=30, long=10_000)
@given(OPS, st.integers(0, 2**32))
def test_aec_env_call_sequences_behave_as_documented(ops, seed):
    COUNTS["aec-sequence"] += 1
    env = navigation_v0.env(max_cycles=2)
    has_reset = False
    for op in ops:
        if op in ("reset", "reset_seed"):
            env.reset(seed=seed if op == "reset_seed" else None)
            has_reset = True
            assert env.agent_selection in env.possible_agents
        elif not has_reset and op in ("step", "step_bad", "observe", "state"):
            # PettingZoo's order-enforcing wrapper: these need a reset first
            with pytest.raises(AssertionError, match="reset"):
                if op == "observe":
                    env.observe("agent_0")
                elif op == "state":
                    env.state()
                else:
                    env.step(GOOD)
        elif op in ("step", "step_bad"):
            if not env.agents:
                # PettingZoo: a step after every agent is done only warns
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    env.step(None)
                continue
            agent = env.agent_selection
            dead = env.terminations[agent] or env.truncations[agent]
            if dead:
                # PettingZoo: a done agent's only valid action is None
                if op == "step_bad":
                    with pytest.raises(ValueError, match="None"):
                        env.step(BAD)
                env.step(None)
            elif op == "step_bad":
                before = aec_snapshot(env)
                with pytest.raises(swarmpc.ActionError, match=agent):
                    env.step(BAD)
                assert aec_snapshot(env) == before
            else:
                env.step(GOOD)
                assert_finite_outputs(*(env.observe(a) for a in env.agents))
        elif op == "observe":
            for a in env.agents:
                assert_finite_outputs(env.observe(a))
        elif op == "state":
            assert_finite_outputs(env.state())
        elif op == "metrics":
            if has_reset:
                assert isinstance(env.unwrapped.episode_metrics(), dict)
        else:
            env.close()


VECTOR_OPS = st.lists(
    st.sampled_from(["reset", "reset_seed", "reset_some", "reset_bad_index", "step", "step", "step_bad", "close"]),
    max_size=25,
)


@budget(ci=30, long=10_000)
@given(VECTOR_OPS, st.integers(0, 2**32), st.booleans())
def test_vector_env_call_sequences_behave_as_documented(ops, seed, randomize):
    COUNTS["vector-sequence"] += 1
    key = f"vector-seq-{randomize}"
    venv = cached(key, lambda: VectorEnv(num_envs=3, max_cycles=2, seed=0, randomize=randomize))
    venv.reset(seed=seed)
    shape = (venv.num_envs, venv.n_agents, venv.n_input)
    for op in ops:
        if op == "reset":
            obs, _ = venv.reset()
            assert_finite_outputs(obs)
        elif op == "reset_seed":
            obs, _ = venv.reset(seed=seed)
            assert_finite_outputs(obs)
        elif op == "reset_some":
            obs, _ = venv.reset(indices=[0, 2])
            assert_finite_outputs(obs)
            assert venv.batch.step_counts[0] == 0 and venv.batch.step_counts[2] == 0
        elif op == "reset_bad_index":
            before = vector_snapshot(venv)
            with pytest.raises(swarmpc.ConfigError):
                venv.reset(indices=[venv.num_envs])
            assert vector_snapshot(venv) == before
        elif op == "step":
            counts = list(venv.batch.step_counts)
            obs, rew, _term, _trunc, infos = venv.step(np.full(shape, 0.5))
            assert_finite_outputs(obs, rew, infos["cost"])
            for b, done in enumerate(infos["done"]):
                # a finished env resets itself inside the step
                assert venv.batch.step_counts[b] == (0 if done else counts[b] + 1)
                if done:
                    assert infos["final_metrics"][b] is not None
        elif op == "step_bad":
            before = vector_snapshot(venv)
            with pytest.raises(swarmpc.ActionError):
                venv.step(np.full(shape, np.inf))
            assert vector_snapshot(venv) == before
        else:
            venv.close()
