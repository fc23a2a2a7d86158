"""DnmpcPolicy: the policy protocol over the Rust DNMPC, with a World, the PettingZoo
parallel and AEC call patterns, and controller-config resolution."""

from __future__ import annotations

import json

import numpy as np
import pytest
import swarmpc
from conftest import REPO, SCENARIOS
from swarmpc import controllers
from swarmpc.policies import POLICIES, DnmpcPolicy, Policy, make_policy

PAPER = SCENARIOS / "paper_unicycle.json"
STEPS = 15


@pytest.fixture(scope="module")
def config():
    return swarmpc.load_config(PAPER)


def world_loop(config, policy, steps, seed=None):
    world = swarmpc.World(config)
    world.reset(seed)
    policy.reset(world, seed)
    inputs = []
    for _ in range(steps):
        u = policy.act(world.states)
        inputs.append(u)
        world.step(u)
    return world, np.stack(inputs)


def test_dnmpc_is_a_registered_policy_of_the_protocol(config):
    assert POLICIES["dnmpc"] is DnmpcPolicy
    policy = make_policy("dnmpc", controller="paper")
    assert isinstance(policy, Policy)
    with pytest.raises(RuntimeError, match="needs a world"):
        policy.act(None)


@pytest.mark.parametrize("seed", [None, 3])
def test_world_step_loop_gives_the_same_inputs_as_run_dnmpc(config, seed):
    policy = DnmpcPolicy(controller="paper")
    world, inputs = world_loop(config, policy, STEPS, seed)
    fast = swarmpc.run_dnmpc(config, controller="paper", steps=STEPS, seed=seed)
    np.testing.assert_array_equal(inputs, fast.inputs)
    np.testing.assert_array_equal(world.states, fast.states[-1])
    assert policy.lyapunov() == pytest.approx(fast.lyapunov[-1].tolist(), rel=0, abs=0)
    assert len(policy.history) == STEPS
    assert policy.last_diagnostics is policy.history[-1]
    assert [r["agent"] for r in policy.last_diagnostics["reports"]] == [0, 1, 2]


def test_diagnostics_carry_every_solve_report_field(config):
    policy = DnmpcPolicy(controller="paper")
    world_loop(config, policy, 2)
    d = policy.last_diagnostics
    assert set(d) >= {
        "time",
        "reports",
        "bytes_received",
        "paper_bandwidth_bits_per_s",
        "measured_bandwidth_bits_per_s",
        "dropped_messages",
        "detour",
        "guided",
    }
    # the paper controller has neither option on
    assert d["detour"] == [False] * 3 and d["guided"] == [False] * 3
    for r in d["reports"]:
        assert set(r) >= {
            "status",
            "qp_status",
            "scp_iterations",
            "wall_time_s",
            "max_slack",
            "fallback",
            "margins",
            "lyapunov",
            "qp_solver_fallbacks",
            "solver_rebuilds",
            "qp_screening_resolves",
            "qp_screened_rows",
            "qp_rows",
            "disturbance_estimate",
        }
        # the shipped controller's structured QP solver takes these QPs itself
        assert r["qp_solver_fallbacks"] == 0 and r["qp_status"] in {"Solved", "AlmostSolved"}
        # and screens rows: far-from-active ones are left out of its QPs
        assert r["qp_screened_rows"] > 0 and r["qp_screening_resolves"] >= 0


def test_reset_starts_a_fresh_episode(config):
    policy = DnmpcPolicy(controller="paper")
    _, first = world_loop(config, policy, 5)
    _, again = world_loop(config, policy, 5)
    np.testing.assert_array_equal(first, again)
    assert len(policy.history) == 5


def test_core_reset_alone_makes_episodes_bit_identical(config):
    text, _ = controllers.resolve_controller("paper")
    core = swarmpc._core.Dnmpc(config, text)
    episodes = []
    for _ in range(2):
        world = swarmpc.World(config)
        world.reset()
        core.reset()
        inputs = []
        for _ in range(5):
            u, _ = core.act(world)
            inputs.append(u)
            world.step(u)
        episodes.append(np.stack(inputs))
    np.testing.assert_array_equal(episodes[0], episodes[1])


def test_act_solves_once_per_sampling_time(config):
    world = swarmpc.World(config)
    world.reset()
    policy = DnmpcPolicy(world, controller="paper")
    policy.reset(world)
    u1 = policy.act()
    u2 = policy.act()
    np.testing.assert_array_equal(u1, u2)
    assert len(policy.history) == 1
    world.step(u1)
    policy.act()
    assert len(policy.history) == 2


class Wrapper:
    """A wrapper around an environment (PettingZoo wrappers expose `.unwrapped`)."""

    def __init__(self, env):
        self.env = env
        self.unwrapped = env.unwrapped
        self.possible_agents = env.possible_agents

    def __getattr__(self, name):
        return getattr(self.env, name)


@pytest.mark.parametrize("seed", [0, 5])
def test_pettingzoo_parallel_api_gives_the_same_inputs_as_run_dnmpc(config, seed):
    from swarmpc import navigation_v0

    env = Wrapper(navigation_v0.parallel_env(config=config))
    obs, _ = env.reset(seed=seed)
    policy = DnmpcPolicy(controller="paper")
    policy.reset(env, seed)
    rows = []
    for _ in range(5):
        actions = policy.act_dict(obs)
        assert set(actions) == set(env.possible_agents)
        rows.append(np.stack([actions[a] for a in env.possible_agents]))
        obs, *_ = env.step(actions)
    assert len(policy.history) == 5
    fast = swarmpc.run_dnmpc(config, controller="paper", steps=5, seed=seed)
    np.testing.assert_array_equal(np.stack(rows), fast.inputs)


def test_pettingzoo_aec_api_computes_each_round_once_and_hands_out_rows(config):
    from swarmpc import navigation_v0

    env = navigation_v0.env(config=config)  # OrderEnforcingWrapper around raw_env
    env.reset(seed=0)
    policy = DnmpcPolicy(env, controller="paper")
    policy.reset(env, 0)
    names = list(env.possible_agents)
    rounds, row = [], {}
    for agent in env.agent_iter(max_iter=5 * len(names)):
        _obs, _rew, term, trunc, _info = env.last()
        a = None if term or trunc else policy.action(agent)
        row[agent] = a
        if len(row) == len(names):
            rounds.append(np.stack([row[n] for n in names]))
            row = {}
        env.step(a)
    assert len(rounds) == 5
    assert len(policy.history) == 5  # one solve of all agents per round
    fast = swarmpc.run_dnmpc(config, controller="paper", steps=5, seed=0)
    np.testing.assert_array_equal(np.stack(rounds), fast.inputs)


# ----------------------------------------------------------------- controller configs


def test_controller_names_paths_and_dicts_resolve_to_the_same_config(config):
    path = REPO / "configs" / "controllers" / "paper_dnmpc.json"
    by_name, _ = controllers.resolve_controller("paper")
    assert json.loads(by_name) == json.loads(path.read_text())
    assert json.loads(controllers.resolve_controller("paper_dnmpc")[0]) == json.loads(by_name)
    assert json.loads(controllers.resolve_controller(str(path))[0]) == json.loads(by_name)
    assert json.loads(controllers.resolve_controller(path)[0]) == json.loads(by_name)
    assert json.loads(controllers.resolve_controller(json.loads(by_name))[0]) == json.loads(by_name)
    assert {"paper", "paper_dnmpc_authors_code", "rigid_body"} <= set(controllers.available_controllers())


def test_an_unknown_controller_name_is_a_config_error_listing_the_known_ones():
    with pytest.raises(swarmpc.ConfigError, match=r"unknown controller 'nope'.*known names: .*paper") as info:
        controllers.resolve_controller("nope")
    assert info.value.issues[0][0] == "controller"


def test_controllers_resolve_from_an_environment_folder(tmp_path, monkeypatch):
    text = (REPO / "configs" / "controllers" / "paper_dnmpc.json").read_text()
    (tmp_path / "mine_dnmpc.json").write_text(text)
    monkeypatch.setenv(controllers.CONTROLLERS_ENV, str(tmp_path))
    monkeypatch.chdir(tmp_path)
    assert json.loads(controllers.resolve_controller("mine")[0]) == json.loads(text)


def test_without_any_controller_folder_a_name_fails_clearly(monkeypatch):
    # An installed package away from the repository (no shipped controllers/ folder).
    monkeypatch.setattr(controllers, "controller_dirs", lambda: [])
    with pytest.raises(swarmpc.ConfigError, match=r"no folder found.*SWARMPC_CONTROLLERS"):
        controllers.resolve_controller("paper")
    path = REPO / "configs" / "controllers" / "paper_dnmpc.json"
    assert controllers.resolve_controller(path)[0] == path.read_text()  # paths and dicts still work


def test_an_invalid_controller_dict_is_a_config_error(config):
    with pytest.raises(swarmpc.ConfigError):
        swarmpc.certify(config, controller={"sample_period": -1.0})
    with pytest.raises(swarmpc.ConfigError):
        DnmpcPolicy(swarmpc.World(config), controller={"sample_period": 0.2, "prediction_horizon": 0.6})


def test_the_dnmpc_stub_matches_the_binding():
    import ast
    from pathlib import Path

    tree = ast.parse(Path(swarmpc.__file__).with_name("_core.pyi").read_text(encoding="utf-8"))
    (cls,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Dnmpc"]
    stub = {n.name for n in cls.body if isinstance(n, ast.FunctionDef) and not n.name.startswith("_")}
    runtime = {n for n in dir(swarmpc._core.Dnmpc) if not n.startswith("_")}
    assert stub == runtime


def _unicycle_rk4(z, u, dt):
    def f(x):
        return np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]])

    k1 = f(z)
    k2 = f(z + 0.5 * dt * k1)
    k3 = f(z + 0.5 * dt * k2)
    k4 = f(z + dt * k3)
    return z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_plans_are_the_published_positions_and_the_input_sequence_behind_them(config):
    world = swarmpc.World(config)
    world.reset()
    policy = DnmpcPolicy(world, controller="paper")
    policy.reset(world)
    assert policy.plans() == [None] * config.n_agents
    for _ in range(3):  # a few steps in, so that the plans use their neighbours' plans
        world.step(policy.act())
    states = np.array(world.states, dtype=float)
    u = policy.act()
    plans = policy.plans()
    n_steps, points = 6, 4  # paper controller: T_p / h = 6 intervals, 4 inter-sample points each
    for i, p in enumerate(plans):
        assert p["agent"] == i and p["step"] == 3
        assert p["start_time"] == pytest.approx(world.time)
        assert p["positions"].shape == (n_steps * points + 1, 2)
        assert p["times"].shape == (n_steps * points + 1,)
        assert p["times"][-1] - p["times"][0] == pytest.approx(0.6)
        assert p["inputs"].shape == (n_steps, 2)
        np.testing.assert_array_equal(p["inputs"][0], u[i])
        # the positions are the nominal RK4 rollout of the inputs from the measured state
        z = states[i].copy()
        np.testing.assert_allclose(p["positions"][0], z[:2], atol=1e-12)
        for k in range(n_steps):
            for s in range(points):
                z = _unicycle_rk4(z, p["inputs"][k], p["dt"])
                np.testing.assert_allclose(p["positions"][k * points + s + 1], z[:2], atol=1e-9)
        assert np.all(np.linalg.norm(p["inputs"], axis=1) <= 8 * np.sqrt(2) + 1e-9)
