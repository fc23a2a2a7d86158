"""The World as Python sees it: the step contract, ActionError, replay, saturation."""

from __future__ import annotations

import numpy as np
import pytest
import swarmpc
from conftest import SCENARIOS

KINDS = {"collision", "connectivity", "obstacle", "boundary", "singularity"}


@pytest.fixture
def paper_world():
    w = swarmpc.World(swarmpc.load_config(SCENARIOS / "paper_unicycle.json"))
    w.reset(0)
    return w


@pytest.fixture
def swap_world():
    w = swarmpc.World(swarmpc.load_config(SCENARIOS / "rigid3d_swap4.json"))
    w.reset(0)
    return w


def test_reset_puts_agents_at_their_initial_states(paper_world):
    cfg = paper_world.config
    assert paper_world.time == 0.0 and paper_world.step_count == 0
    np.testing.assert_array_equal(paper_world.states, cfg.initial_states)
    assert paper_world.positions.shape == (3, 3)
    np.testing.assert_array_equal(paper_world.positions[:, 2], 0.0)
    assert (paper_world.n_agents, paper_world.n_state, paper_world.n_input) == (3, 3, 2)


def test_step_returns_the_documented_fields(swap_world):
    info = swap_world.step(np.zeros((4, 6)))
    assert info["step"] == 1 and info["time"] == pytest.approx(swap_world.config.control_period)
    assert info["applied"].shape == (4, 6) and info["saturated"].shape == (4,)
    assert set(info["margins"]) == KINDS
    assert set(info["violations"]) == KINDS and set(info["violations_tight"]) == KINDS
    for kind in KINDS:
        assert info["margins"][kind].shape == (4,)
        assert info["violations"][kind].dtype == np.bool_
    assert isinstance(info["contacts"], list)
    assert swap_world.time == pytest.approx(swap_world.config.control_period) and swap_world.step_count == 1


@pytest.mark.parametrize("bad", [np.zeros((3, 6)), np.zeros((4, 5)), np.zeros(24), np.zeros((4, 6, 1))])
def test_wrong_action_shape_raises_action_error_and_leaves_the_world_unchanged(swap_world, bad):
    before = swap_world.states.copy()
    with pytest.raises(swarmpc.ActionError):
        swap_world.step(bad)
    assert swap_world.step_count == 0 and swap_world.time == 0.0
    np.testing.assert_array_equal(swap_world.states, before)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_raise_action_error(swap_world, value):
    u = np.zeros((4, 6))
    u[2, 3] = value
    with pytest.raises(swarmpc.ActionError):
        swap_world.step(u)
    assert swap_world.step_count == 0


def test_action_error_is_a_value_error(swap_world):
    with pytest.raises(ValueError):
        swap_world.step(np.zeros((1, 1)))


def test_non_contiguous_actions_are_accepted_and_mean_the_same(swap_world):
    rng = np.random.default_rng(0)
    u = rng.normal(size=(4, 6))
    swap_world.step(np.ascontiguousarray(u))
    a = swap_world.states.copy()
    swap_world.reset(0)
    swap_world.step(np.asfortranarray(u))
    b = swap_world.states.copy()
    swap_world.reset(0)
    big = np.zeros((4, 12))
    big[:, ::2] = u
    strided = big[:, ::2]
    assert not strided.flags.c_contiguous
    swap_world.step(strided)
    c = swap_world.states.copy()
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)


def test_requested_inputs_are_projected_onto_the_input_ball(paper_world):
    bound = paper_world.config.input_bounds
    info = paper_world.step(np.full((3, 2), 100.0))
    norms = np.linalg.norm(info["applied"], axis=1)
    np.testing.assert_allclose(norms, bound, rtol=1e-12)
    assert info["saturated"].all()
    info = paper_world.step(np.zeros((3, 2)))
    assert not info["saturated"].any()


def test_a_huge_input_request_saturates_along_its_direction_not_to_zero(paper_world):
    # ‖[1e300, 1e300]‖² overflows; the projection still lands on the bound at 45°
    actions = np.zeros((3, 2))
    actions[0] = [1e300, 1e300]
    actions[1] = [-np.finfo(float).max, 0.0]
    info = paper_world.step(actions)
    np.testing.assert_allclose(info["applied"][0], [8.0, 8.0], rtol=1e-12)
    np.testing.assert_allclose(info["applied"][1], [-8.0 * np.sqrt(2.0), 0.0], rtol=1e-12)
    assert info["saturated"][:2].all() and not info["saturated"][2]


def test_numerical_error_is_a_swarmpc_error_and_an_arithmetic_error():
    assert issubclass(swarmpc.NumericalError, swarmpc.SwarmpcError)
    assert issubclass(swarmpc.NumericalError, ArithmeticError)


def test_replay_with_the_same_seed_is_bit_identical(swap_world):
    rng = np.random.default_rng(1)
    actions = [rng.normal(scale=3.0, size=(4, 6)) for _ in range(20)]

    def run():
        swap_world.reset(42)
        for u in actions:
            swap_world.step(u)
        return swap_world.states.copy(), swap_world.episode_metrics()

    s1, m1 = run()
    s2, m2 = run()
    assert s1.tobytes() == s2.tobytes()
    assert m1 == m2


def test_episode_metrics_have_the_documented_keys(paper_world):
    for _ in range(3):
        paper_world.step(np.zeros((3, 2)))
    m = paper_world.episode_metrics()
    assert {"time", "steps", "substeps", "agents", "totals", "contacts"} <= set(m)
    assert m["steps"] == 3
    assert set(m["totals"]) == KINDS
    a = m["agents"][0]
    assert {"name", "goal_reached", "time_to_goal", "control_effort", "saturation_count", "margins"} <= set(a)
    assert set(a["margins"]) == KINDS
    hard = a["margins"]["obstacle"]["hard"]
    assert {"violating_substeps", "violation_time", "first_violation_time"} <= set(hard)


def test_local_view_and_sensed_points(paper_world):
    paper_world.step(np.zeros((3, 2)))
    view = paper_world.local_view(0)
    assert {"agent", "time", "state", "goal", "neighbours", "sensed", "obstacles", "workspace"} <= set(view)
    assert view["agent"] == 0 and list(view["neighbours"]) == [1, 2]
    pts = paper_world.sensed_points(0)
    assert pts.ndim == 2 and pts.shape[1] == 3
