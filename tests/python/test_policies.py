"""Reference policies: the protocol, and goal_pd reaching goals when nothing is in the way."""

from __future__ import annotations

import numpy as np
import pytest
import swarmpc
from conftest import SCENARIOS
from swarmpc.model import wrap_angle
from swarmpc.policies import POLICIES, GoalPDPolicy, Policy, ZeroPolicy, make_policy


def test_reference_policies_satisfy_the_protocol():
    for factory in POLICIES.values():
        assert isinstance(factory(), Policy)


def test_make_policy_rejects_unknown_names():
    with pytest.raises(ValueError, match="goal_pd"):
        make_policy("dnmpc_typo")


def test_wrap_angle_maps_to_half_open_interval():
    np.testing.assert_allclose(
        wrap_angle([0.3, 3 * np.pi, -np.pi, 2 * np.pi + 0.1, -2 * np.pi - 0.1]),
        [0.3, np.pi, np.pi, 0.1, -0.1],
        atol=1e-12,
    )


def _drive(cfg_dict, steps):
    world = swarmpc.World(swarmpc.load_config(cfg_dict))
    world.reset(0)
    policy = GoalPDPolicy()
    policy.reset(world)
    for _ in range(steps):
        world.step(policy.act(world.states))
    return world


def test_goal_pd_drives_unicycles_to_their_goals(unicycle):
    world = _drive(unicycle, 80)
    goals = world.config.goals
    np.testing.assert_allclose(world.states[:, :2], goals[:, :2], atol=0.1)


def test_goal_pd_drives_rigid_bodies_to_their_goals_against_gravity(rigid):
    rigid["obstacles"] = []
    for a in rigid["agents"]:
        a["dynamics"]["gravity"] = [0.0, 0.0, -9.81]
        a["input_bound"] = 30.0
    rigid["episode"]["duration"] = 10.0
    world = _drive(rigid, 100)
    np.testing.assert_allclose(world.positions, world.config.goals[:, :3], atol=0.1)


def test_zero_policy_returns_zeros_of_the_input_shape():
    world = swarmpc.World(swarmpc.load_config(SCENARIOS / "rigid3d_swap4.json"))
    p = ZeroPolicy()
    p.reset(world)
    np.testing.assert_array_equal(p.act(world.states), np.zeros((4, 6)))


def test_goal_pd_accepts_local_views_as_observations():
    world = swarmpc.World(swarmpc.load_config(SCENARIOS / "paper_unicycle.json"))
    world.reset(0)
    p = GoalPDPolicy()
    p.reset(world)
    from_states = p.act(world.states)
    from_views = p.act([world.local_view(i) for i in range(world.n_agents)])
    np.testing.assert_array_equal(from_states, from_views)


def test_reward_weight_defaults_are_the_cores():
    from swarmpc import _core
    from swarmpc.rewards import RewardWeights

    d = _core.reward_defaults()
    w = RewardWeights()
    assert [w.q] == d["q"] and w.r == d["r"]
    for kind in ("collision", "connectivity", "obstacle", "boundary", "singularity", "goal_bonus"):
        assert getattr(w, kind) == d[kind], kind
    assert w.to_settings() == d


def test_learned_action_maps_clip_square_and_scale_per_component():
    from swarmpc.policies.learned import map_actions

    a = np.array([[2.0, -0.5, 0.5, -3.0, 0.2, 1.0]])
    np.testing.assert_array_equal(map_actions(a, "linear"), [[1.0, -0.5, 0.5, -1.0, 0.2, 1.0]])
    np.testing.assert_allclose(map_actions(a, "signed_square"), [[1.0, -0.25, 0.25, -1.0, 0.04, 1.0]])
    scaled = map_actions(a, "linear", [1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
    np.testing.assert_allclose(scaled, [[1.0, -0.5, 0.5, -0.1, 0.02, 0.1]])
    with pytest.raises(ValueError, match="action_scale has 2 entries, the actions have 6"):
        map_actions(a, "linear", [1.0, 0.1])
    with pytest.raises(ValueError, match="unknown action_map"):
        map_actions(a, "cubic")
