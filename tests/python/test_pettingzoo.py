"""navigation_v0 is a first-class PettingZoo environment: the ecosystem's own test
utilities pass, replay is deterministic, observations stay in their space and carry
nothing an agent cannot sense."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import swarmpc
from conftest import SCENARIOS, rigid_config
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)
from swarmpc import navigation_v0
from swarmpc.rewards import KINDS

PAPER = SCENARIOS / "paper_unicycle.json"
RIGID = SCENARIOS / "rigid3d_swap4.json"


def random_rollout(env, steps, seed):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    for a in env.possible_agents:
        env.action_space(a).seed(int(rng.integers(1 << 31)))
    trace = []
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rew, term, trunc, _infos = env.step(actions)
        trace.append((copy.deepcopy(obs), dict(rew), dict(term), dict(trunc)))
    return trace


@pytest.mark.parametrize("config", [PAPER, RIGID], ids=["paper", "rigid3d"])
def test_parallel_api_test_passes(config):
    parallel_api_test(navigation_v0.parallel_env(config=config), num_cycles=60)


@pytest.mark.parametrize("config", [PAPER, RIGID], ids=["paper", "rigid3d"])
def test_aec_api_test_passes(config):
    api_test(navigation_v0.env(config=config), num_cycles=60)


def test_max_cycles_test_passes_on_the_module():
    max_cycles_test(navigation_v0)


def test_seed_tests_pass():
    # A noisy scenario so that the seed matters (uniform disturbance, sensing noise).
    cfg = rigid_config()
    cfg["disturbance"] = {"model": "uniform", "bound": 0.5}
    cfg["sensing"] = {"noise_std": 0.01}
    parallel_seed_test(lambda: navigation_v0.parallel_env(config=cfg), num_cycles=40)
    seed_test(lambda: navigation_v0.env(config=cfg), num_cycles=40)


def test_render_test_passes():
    render_test(lambda render_mode=None: navigation_v0.env(render_mode=render_mode, max_cycles=10))


def test_multi_step_replay_is_bit_identical_and_seed_dependent():
    cfg = rigid_config()
    cfg["disturbance"] = {"model": "uniform", "bound": 0.5}
    a = random_rollout(navigation_v0.parallel_env(config=cfg, max_cycles=30), 30, seed=4)
    b = random_rollout(navigation_v0.parallel_env(config=cfg, max_cycles=30), 30, seed=4)
    c = random_rollout(navigation_v0.parallel_env(config=cfg, max_cycles=30), 30, seed=5)
    assert len(a) == 30
    for (oa, ra, ta, ua), (ob, rb, tb, ub) in zip(a, b):
        assert ra == rb and ta == tb and ua == ub
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
    assert any(not np.array_equal(x[0]["agent_0"], y[0]["agent_0"]) for x, y in zip(a, c))


@pytest.mark.parametrize("config", [PAPER, RIGID], ids=["paper", "rigid3d"])
def test_observations_stay_in_their_space_on_long_random_rollouts(config):
    env = navigation_v0.parallel_env(config=config, max_cycles=150)
    for seed in range(2):
        obs, _ = env.reset(seed=seed)
        steps = 0
        while env.agents:
            for a, o in obs.items():
                space = env.observation_space(a)
                assert o.dtype == np.float32 and o.shape == space.shape
                assert np.all(np.isfinite(o)), (a, o)
                assert space.contains(o), (a, o)
            obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
            steps += 1
        assert steps == 150


def test_observation_layout_is_documented_and_fixed():
    env = navigation_v0.parallel_env()
    lay = env.layout
    assert list(lay.blocks) == ["error", "last_input", "neighbours", "agents", "obstacles", "boundary"]
    assert lay.dim == env.observation_space("agent_0").shape[0]
    obs, _ = env.reset(seed=0)
    o = obs["agent_0"]
    w = env.unwrapped.world
    # error block: z - z_des; boundary clearance: r_W - r - |p - p_W|
    np.testing.assert_allclose(o[lay["error"].slice], (w.states[0] - w.config.goals[0]).astype(np.float32), atol=1e-6)
    centre, r_w = w.config.workspace
    expect = r_w - w.config.radii[0] - np.linalg.norm(w.positions[0] - centre)
    assert o[lay["boundary"].offset] == pytest.approx(expect, abs=1e-5)
    # agent_0 of the paper has N = {1, 2}: both neighbour slots filled with the right offsets
    nb = lay.view(o, "neighbours")
    assert nb[:, 0].tolist() == [1.0, 1.0]
    np.testing.assert_allclose(nb[0, 1:3], (w.positions[1] - w.positions[0])[:2], atol=1e-6)


def test_an_unsensed_agent_does_not_change_the_observation():
    """No global leak: agents 2 and 3 are neither within d_0 of agent 0 nor in N_0; moving
    them (another start, other actions) leaves agent 0's observations exactly the same,
    while agent 3's neighbour, agent 2, does see the difference."""
    agents = []
    for i, (x, y) in enumerate([(-4.0, 0.0), (-2.5, 0.0), (3.0, 0.0), (4.5, 0.0)]):
        agents.append(
            {
                "name": f"a{i}",
                "radius": 0.5,
                "sensing_range": 2.0,
                "detection_range": 3.0,
                "dynamics": {"model": "unicycle"},
                "input_bound": 5.0,
                "initial": [x, y, 0.0],
                "goal": [x, y + 1.0, 0.0],
            }
        )
    base = {"workspace": {"center": [0.0, 0.0, 0.0], "radius": 8.0}, "obstacles": [], "agents": agents}
    moved = copy.deepcopy(base)
    moved["agents"][3]["initial"] = [4.0, 1.0, 1.0]
    runs = []
    for cfg, push in ((base, 0.0), (moved, 2.0)):
        env = navigation_v0.parallel_env(config=cfg, max_cycles=20)
        o, _ = env.reset(seed=0)
        seq = [(o["agent_0"], o["agent_2"])]
        for _ in range(5):
            acts = {
                "agent_0": np.array([0.3, 0.1]),
                "agent_1": np.array([0.2, -0.1]),
                "agent_2": np.array([0.1, 0.0]),
                "agent_3": np.array([push, push]),
            }
            o, *_ = env.step(acts)
            seq.append((o["agent_0"], o["agent_2"]))
        runs.append(seq)
    for (a0, _), (b0, _) in zip(*runs):
        np.testing.assert_array_equal(a0, b0)
    assert any(not np.array_equal(a2, b2) for (_, a2), (_, b2) in zip(*runs))


def head_on_pair() -> dict:
    agents = [
        {
            "name": f"u{i}",
            "radius": 0.5,
            "sensing_range": 3.0,
            "detection_range": 4.0,
            "dynamics": {"model": "unicycle"},
            "input_bound": 5.0,
            "initial": [x, 0.0, th],
            "goal": [-x, 0.0, th],
        }
        for i, (x, th) in enumerate([(-1.2, 0.0), (1.2, np.pi)])
    ]
    return {"workspace": {"center": [0.0, 0.0, 0.0], "radius": 6.0}, "obstacles": [], "agents": agents}


def test_costs_margins_contacts_and_episode_summary_in_infos():
    # Two unicycles driven head-on into each other.
    cfg = head_on_pair()
    env = navigation_v0.parallel_env(config=cfg, max_cycles=15, metrics_in_infos=True)
    env.reset(seed=0)
    hit = contacts = 0
    collision = KINDS.index("collision")
    while env.agents:
        _, rew, term, trunc, infos = env.step({a: np.array([2.0, 0.0]) for a in env.agents})
        events = env.last_step["contacts"]  # (kind, a, b, started, time)
        for a, info in infos.items():
            i = int(a[-1])
            mine = [e for e in events if e[1] == i or (e[0] == "agent" and e[2] == i)]
            assert info["contacts"] == sum(e[3] for e in mine)
            contacts += info["contacts"]
            assert info["costs"].shape == info["margins"].shape == (len(KINDS),)
            assert info["cost"] == info["costs"].sum()
            np.testing.assert_array_equal(info["margins"], env.last_step["margins"][int(a[-1])])
            if info["costs"][collision]:
                hit = True
                assert info["margins"][collision] <= 0.0
                assert rew[a] < -9.0  # the collision penalty
    assert hit and contacts >= 1
    assert all(trunc.values()) and not any(term.values())
    summary = infos["agent_0"]["episode_metrics"]
    assert summary == env.unwrapped.episode_metrics()
    assert summary["totals"]["collision"]["hard_violating_substeps"] > 0
    assert any(c["kind"] == "agent" for c in summary["contacts"])


def test_termination_on_violation_removes_the_agent():
    cfg = head_on_pair()
    env = navigation_v0.parallel_env(config=cfg, max_cycles=30, terminate_on_violation=["collision"])
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, term, _trunc, _ = env.step({a: np.array([2.0, 0.0]) for a in env.agents})
        steps += 1
    assert all(term.values()) and steps < 30


def test_aec_order_and_round_actions_follow_the_paper():
    env = navigation_v0.env()
    env.reset(seed=0)
    assert env.unwrapped.agent_order == ["agent_2", "agent_0", "agent_1"]
    world = env.unwrapped.world
    assert isinstance(world, swarmpc.World)
    seen = []
    for k in range(3):
        a = env.agent_selection
        info = env.infos[a]
        seen.append((a, sorted(env.unwrapped.round_actions()), np.flatnonzero(info["round_acted"]).tolist()))
        round_u = info["round_actions"].copy()
        t0 = world.step_count
        env.step(np.array([1.0, k], dtype=np.float32))
    assert [s[0] for s in seen] == ["agent_2", "agent_0", "agent_1"]
    assert seen[1][1] == ["agent_2"] and seen[2][1] == ["agent_0", "agent_2"]
    assert seen[1][2] == [2] and seen[2][2] == [0, 2]
    np.testing.assert_array_equal(round_u, [[1.0, 1.0], [0.0, 0.0], [1.0, 0.0]])  # agent_1's view, rows by index
    assert not any(i["round_acted"].any() for i in env.infos.values())  # a new round
    # physics advanced once, after the last agent of the round
    assert world.step_count == 1 and t0 == 0
    custom = navigation_v0.env(agent_order=["agent_1", 0, 2])
    custom.reset()
    assert custom.agent_selection == "agent_1"
    with pytest.raises(ValueError):
        navigation_v0.env(agent_order=[0, 0, 1])


def test_metadata_state_and_world():
    env = navigation_v0.parallel_env(config=RIGID)
    md = env.metadata
    assert md["name"] == "swarmpc_navigation_v0" and md["is_parallelizable"] is True
    assert set(md["render_modes"]) == {"human", "rgb_array"} and md["render_fps"] > 0
    env.reset(seed=0)
    s = env.state()
    assert s.dtype == np.float32 and env.state_space.contains(s)
    assert env.unwrapped.world.n_agents == len(env.possible_agents)
    assert env.action_space("agent_0").shape == (6,)
    with pytest.raises(TypeError, match="max_cycle"):
        navigation_v0.parallel_env(max_cycle=3)


def test_scenario_randomisation_is_seeded():
    def starts(seed):
        env = navigation_v0.parallel_env(randomize=True, randomize_obstacles=2)
        env.reset(seed=seed)
        return env.unwrapped.world.positions.copy(), env.unwrapped.world.config.to_json()

    a, b, c = starts(1), starts(1), starts(2)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1] and a[1] != c[1]


def test_goal_termination_and_bonus():
    cfg = rigid_config()
    for a in cfg["agents"]:
        a["goal"] = a["initial"]  # already at the goal
    env = navigation_v0.parallel_env(config=cfg, terminate_on_goal=True, reward={"goal_bonus": 5.0})
    env.reset(seed=0)
    _, rew, term, _, infos = env.step({a: np.zeros(6) for a in env.agents})
    assert all(term.values()) and not env.agents
    assert all(infos[a]["goal_reached"] for a in infos)
    assert all(r == pytest.approx(5.0) for r in rew.values())


def test_bad_actions_raise_and_leave_the_world_unchanged():
    env = navigation_v0.parallel_env(max_cycles=20)
    env.reset(seed=0)
    ok = {a: np.array([1.0, 0.2], dtype=np.float32) for a in env.agents}
    env.step(ok)
    before = (env.world.time, env.world.states.copy(), list(env.agents))
    bad_cases = [
        ({**ok, "agent_1": np.array([np.nan, 0.0])}, swarmpc.ActionError),
        ({**ok, "agent_1": np.zeros(3)}, swarmpc.ActionError),
        ({**ok, "agent_1": "fast"}, swarmpc.ActionError),
        ({**ok, "agent_9": np.zeros(2)}, swarmpc.ActionError),
        ({**ok, "agent_01": np.zeros(2)}, swarmpc.ActionError),
    ]
    for actions, error in bad_cases:
        with pytest.raises(error):
            env.step(actions)
        assert env.world.time == before[0] and env.agents == before[2]
        assert np.array_equal(env.world.states, before[1])
    # A single number is not spread over the agent's two inputs
    for one in (np.float64(0.5), 0.5, [0.5]):
        with pytest.raises(swarmpc.ActionError, match=r"shape \(2,\)"):
            env.step({**ok, "agent_2": one})
        assert env.world.time == before[0] and np.array_equal(env.world.states, before[1])
    # None gets zero input; lists, float64 arrays and (1, 2) arrays are accepted
    env.step({"agent_0": None, "agent_1": [1.0, 0.0], "agent_2": np.array([[0.5, 0.25]])})
    applied = env.last_step["applied"]
    assert np.array_equal(applied[0], [0.0, 0.0])
    assert np.array_equal(applied[1], [1.0, 0.0]) and np.array_equal(applied[2], [0.5, 0.25])
