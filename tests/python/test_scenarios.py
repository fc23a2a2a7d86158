"""The shipped scenarios are valid and say what the issue asks; the generator only
returns valid configs, is deterministic per seed, and fails clearly when it cannot."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import swarmpc
from conftest import SCENARIOS, SHIPPED, load_script
from hypothesis import given, settings
from hypothesis import strategies as st
from swarmpc.scenarios import random_scenario


def test_three_or_more_scenarios_are_shipped():
    names = {p.name for p in SHIPPED}
    assert {"paper_unicycle.json", "rigid3d_swap4.json"} <= names
    assert len(names) >= 3


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_scenario_validates(path):
    cfg = swarmpc.load_config(path)
    assert cfg.name == path.stem
    assert cfg.description
    assert all(cfg.neighbours), "Assumption 3: every N_i non-empty"


def test_paper_scenario_matches_section_5():
    cfg = swarmpc.load_config(SCENARIOS / "paper_unicycle.json")
    assert cfg.model == "unicycle" and cfg.n_agents == 3
    assert cfg.agent_names == ["agent_0", "agent_1", "agent_2"]
    np.testing.assert_array_equal(cfg.radii, [0.5] * 3)
    np.testing.assert_array_equal(cfg.sensing_ranges, [2.0] * 3)
    np.testing.assert_array_equal(cfg.detection_ranges, [4.0] * 3)
    np.testing.assert_allclose(cfg.input_bounds, [8.0 * math.sqrt(2.0)] * 3, rtol=0, atol=1e-15)
    assert cfg.epsilon == 0.01
    assert cfg.control_period == 0.1 and cfg.steps == 100
    assert cfg.neighbours == [[1, 2], [0], [0]]  # N_1 = {2, 3}, N_2 = N_3 = {1}
    np.testing.assert_array_equal(cfg.initial_states, [[-6, 3.5, 0], [-6, 2.3, 0], [-6, 4.7, 0]])
    np.testing.assert_array_equal(cfg.goals, [[6, 3.5, 0], [6, 2.3, 0], [6, 4.7, 0]])
    np.testing.assert_array_equal(cfg.obstacles, [[0, 2.0, 0, 1.0], [0, 5.5, 0, 1.0]])
    raw = json.loads((SCENARIOS / "paper_unicycle.json").read_text())
    assert raw["disturbance"] == {
        "model": "sinusoidal",
        "amplitude": 0.1,
        "frequency": 2.0,
        "phase": 0.0,
        "direction": [1.0, 1.0, 1.0],
    }
    assert "workspace" in raw["description"].lower()


def test_swap4_pairs_fly_in_file_past_each_other_with_mass_mismatch():
    cfg = swarmpc.load_config(SCENARIOS / "rigid3d_swap4.json")
    assert cfg.model == "rigid_body" and cfg.n_agents == 4
    assert len(cfg.obstacles) >= 3
    p0, g = cfg.initial_states[:, :3], cfg.goals[:, :3]
    # pair 0/1 travels +x, pair 2/3 travels -x, each by the same translation
    np.testing.assert_allclose(g - p0, [[9.7, 0, 0]] * 2 + [[-9.7, 0, 0]] * 2, atol=1e-12)
    assert cfg.neighbours == [[1], [0], [3], [2]]
    # in file: the pair's members share the line of travel, the leader ahead
    np.testing.assert_array_equal(p0[0, 1:], p0[1, 1:])
    assert p0[0, 0] > p0[1, 0] and p0[2, 0] < p0[3, 0]
    # the central obstacle sits on both lines (a controller without avoidance hits it)
    c, r = cfg.obstacles[0, :3], cfg.obstacles[0, 3]
    for i in (0, 2):
        assert np.linalg.norm((p0[i] - c)[1:]) < r + cfg.radii[i]
    raw = json.loads((SCENARIOS / "rigid3d_swap4.json").read_text())
    assert raw["disturbance"]["model"] == "uniform" and raw["disturbance"]["bound"] > 0
    scales = sorted(a["mismatch"]["mass_scale"] for a in raw["agents"])
    assert scales == [0.9, 0.9, 1.1, 1.1]


def test_a_3d_scenario_with_eight_agents_and_gravity_is_shipped():
    found = []
    for path in SHIPPED:
        cfg = swarmpc.load_config(path)
        if cfg.model == "rigid_body" and cfg.n_agents >= 8 and np.allclose(cfg.gravity, [0, 0, -9.81]):
            found.append(path.name)
            # hovering must be possible within the input bound
            assert np.all(cfg.input_bounds > cfg.masses * 9.81)
    assert found


def test_the_shipped_scenarios_are_what_make_scenarios_writes():
    gen = load_script("make_scenarios")
    swarms = [gen.swarm(model, n) for model in gen.SWARM_SHAPES for n in gen.SHIPPED_SWARMS]
    for scenario in (gen.swap4(), gen.gravity_ring8(), *swarms):
        path = SCENARIOS / f"{scenario['name']}.json"
        assert path.read_text() == gen.dumps(scenario) + "\n", path.name


@pytest.mark.parametrize("model", ["unicycle", "rigid_body"])
def test_swarm_scenarios_keep_each_agents_local_situation_at_every_size(model):
    gen = load_script("make_scenarios")
    for n in gen.SWARM_SHAPES[model]:
        cfg = swarmpc.load_config(gen.swarm(model, n))
        assert cfg.n_agents == n
        # one obstacle per four agents on lattices of even sides (all but the 3 in a row)
        assert n == 3 or 4 * len(cfg.obstacles) == n
        dim = 2 if model == "unicycle" else 3
        # N_i = R_i(0) are lattice neighbours 1.5 m away
        p = cfg.initial_states[:, :dim]
        for i, nb in enumerate(cfg.neighbours):
            assert 1 <= len(nb) <= 2 * dim
            np.testing.assert_allclose(np.linalg.norm(p[nb] - p[i], axis=1), 1.5)
        # every agent passes one obstacle 0.75 m beside its straight path, closer than
        # r_i + r_O + eps, and no start or goal is that close to an obstacle
        goals = cfg.goals[:, :dim]
        obs, r_o = cfg.obstacles[:, :dim], cfg.obstacles[:, 3]
        need = cfg.radii[0] + r_o + cfg.epsilon
        for i in range(n):
            t = np.clip(((obs - p[i]) @ (goals[i] - p[i])) / np.sum((goals[i] - p[i]) ** 2), 0.0, 1.0)
            closest = np.linalg.norm(p[i] + t[:, None] * (goals[i] - p[i]) - obs, axis=1)
            assert np.sum(closest < need) == 1, (n, i)
            assert np.all(np.linalg.norm(obs - p[i], axis=1) > need)
            assert np.all(np.linalg.norm(obs - goals[i], axis=1) > need)


# --- the generator -----------------------------------------------------------------


@pytest.mark.parametrize("model", ["unicycle", "rigid_body"])
def test_random_scenario_returns_a_valid_config(model):
    cfg = random_scenario(5, 3, seed=7, model=model)
    assert isinstance(cfg, swarmpc.Config)
    assert cfg.n_agents == 5 and len(cfg.obstacles) == 3 and cfg.model == model
    # valid when re-read through the public validation path
    again = swarmpc.load_config(json.loads(cfg.to_json()))
    assert again.to_json() == cfg.to_json()


def test_random_scenario_is_deterministic_per_seed():
    a = random_scenario(4, 2, seed=123, model="rigid_body")
    b = random_scenario(4, 2, seed=123, model="rigid_body")
    c = random_scenario(4, 2, seed=124, model="rigid_body")
    assert a.to_json() == b.to_json()
    assert a.to_json() != c.to_json()


def test_random_scenario_honours_ranges():
    cfg = random_scenario(
        3,
        2,
        seed=5,
        model="rigid_body",
        workspace_radius=9.0,
        agent_radius=(0.3, 0.4),
        obstacle_radius=[0.5, 0.6],
        sensing_factor=(1.5, 2.0),
        input_bound=12.0,
    )
    _, r_w = cfg.workspace
    assert r_w == 9.0
    assert np.all((cfg.radii >= 0.3) & (cfg.radii <= 0.4))
    assert np.all((cfg.obstacles[:, 3] >= 0.5) & (cfg.obstacles[:, 3] <= 0.6))
    np.testing.assert_array_equal(cfg.input_bounds, 12.0)


def test_random_scenario_raises_a_clear_config_error_when_impossible():
    with pytest.raises(swarmpc.ConfigError) as info:
        random_scenario(12, 4, seed=0, workspace_radius=1.5, agent_radius=(0.5, 0.6), max_tries=50)
    assert len(str(info.value)) > 20


def test_random_scenario_bounds_max_tries_and_the_counts():
    # a huge max_tries with impossible ranges would never return: the limit is stated
    with pytest.raises(swarmpc.ConfigError, match=r"max_tries: must be in 1..=100000"):
        random_scenario(12, 4, seed=0, workspace_radius=1.5, max_tries=10**12)
    with pytest.raises(swarmpc.ConfigError, match=r"n_agents: must be in 2..=1000"):
        random_scenario(5000, 0, seed=0)


def test_random_scenario_rejects_unknown_ranges_with_a_suggestion():
    with pytest.raises(TypeError, match="agent_radius"):
        random_scenario(3, 1, seed=0, agent_radiuses=(0.3, 0.4))


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(min_value=0, max_value=2**32 - 1),
    n_agents=st.integers(min_value=2, max_value=6),
    n_obstacles=st.integers(min_value=0, max_value=4),
    model=st.sampled_from(["unicycle", "rigid_body"]),
)
def test_generated_scenarios_always_validate(seed, n_agents, n_obstacles, model):
    cfg = random_scenario(n_agents, n_obstacles, seed, model=model)
    assert cfg.n_agents == n_agents
    assert all(cfg.neighbours)
    swarmpc.load_config(json.loads(cfg.to_json()))
