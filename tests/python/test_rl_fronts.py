"""What RL libraries rely on in the envs' contract: infos with one flat spec from reset
on, spaces that fit every randomised episode, the reward scale, render_mode and metadata
on every front. (The libraries themselves run in tests/clients/.)"""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import swarmpc
from conftest import SCENARIOS
from pettingzoo.test import parallel_api_test, state_test
from swarmpc import navigation_v0
from swarmpc.navigation import INFO_KEYS
from swarmpc.rewards import KINDS
from swarmpc.vector import VectorEnv

RIGID = SCENARIOS / "rigid3d_swap4.json"
AEC_KEYS = (*INFO_KEYS, "round_actions", "round_acted")


def signature(info: dict) -> dict:
    """Key -> (type, shape) of an info; fails on anything a tensor cannot hold."""
    out = {}
    for k, v in info.items():
        assert not isinstance(v, (dict, list, tuple, str)), (k, v)
        out[k] = (type(v), np.shape(v), np.asarray(v).dtype)
    return out


def test_parallel_infos_keep_the_reset_spec_at_every_step_and_episode_end():
    env = navigation_v0.parallel_env(max_cycles=4)
    _, infos = env.reset(seed=0)
    spec = {a: signature(i) for a, i in infos.items()}
    assert all(tuple(i) == INFO_KEYS for i in infos.values())
    assert set(spec["agent_0"]) == set(INFO_KEYS) and spec["agent_0"]["costs"][1] == (len(KINDS),)
    for _ in range(2):  # two episodes
        env.reset()
        while env.agents:
            *_, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
            assert {a: signature(i) for a, i in infos.items()} == {a: spec[a] for a in infos}
    reset = navigation_v0.parallel_env().reset(seed=0)[1]["agent_0"]
    assert reset["cost"] == 0.0 and not reset["costs"].any() and np.isinf(reset["margins"]).all()
    assert reset["contacts"] == 0 and reset["goal_reached"] is False


def test_aec_infos_keep_the_reset_spec_and_carry_the_round_flat():
    env = navigation_v0.env(max_cycles=3)
    env.reset(seed=0)
    raw = env.unwrapped
    spec = {a: signature(i) for a, i in env.infos.items()}
    assert all(tuple(i) == AEC_KEYS for i in env.infos.values())
    assert spec["agent_0"]["round_actions"][1] == (3, 2) and spec["agent_0"]["round_acted"][1] == (3,)
    u = {"agent_2": np.array([1.0, -0.5], dtype=np.float32), "agent_0": None}
    for agent in env.agent_iter():
        obs, _r, term, trunc, info = env.last()
        assert {a: signature(i) for a, i in env.infos.items()} == {a: spec[a] for a in env.infos}
        assert obs.shape == env.observation_space(agent).shape
        done_before = set(raw.round_actions())
        np.testing.assert_array_equal(info["round_acted"], [f"agent_{i}" in done_before for i in range(3)])
        for a in done_before:
            want = np.zeros(2) if u.get(a) is None else u[a]
            np.testing.assert_array_equal(info["round_actions"][int(a[-1])], want)
        env.step(None if term or trunc else u.get(agent, np.array([0.3, 0.1])))


def test_aec_observes_every_agent_and_steps_a_done_agent_whatever_it_is_given():
    # TorchRL observes every possible agent after each step and passes an array to a done
    # agent: both must work once an agent has terminated before the others.
    cfg = {
        "workspace": {"center": [0.0, 0.0, 0.0], "radius": 6.0},
        "agents": [
            {
                "radius": 0.3,
                "sensing_range": 4.0,
                "dynamics": {"model": "unicycle"},
                "input_bound": 3.0,
                "initial": [x, 0.0, th],
                "goal": [-x, 0.0, th],
            }
            for x, th in [(-1.2, 0.0), (1.2, np.pi)]
        ],
    }
    env = navigation_v0.env(config=cfg, max_cycles=30, terminate_on_violation=["collision"])
    env.reset(seed=0)
    stepped_dead = False
    for _agent in env.agent_iter(100):
        _, _, term, trunc, _ = env.last()
        for a in env.possible_agents:
            assert env.unwrapped.observe(a).shape == env.observation_space(a).shape
        stepped_dead |= term or trunc
        env.step(np.array([2.0, 0.0]))
    assert stepped_dead and not env.agents


def test_metrics_in_final_infos_only_when_asked():
    def final_infos(**kw):
        env = navigation_v0.parallel_env(max_cycles=3, **kw)
        env.reset(seed=0)
        while env.agents:
            *_, infos = env.step({a: None for a in env.agents})
        return env, infos

    env, infos = final_infos()
    assert all(tuple(i) == INFO_KEYS for i in infos.values())
    env, infos = final_infos(metrics_in_infos=True)
    assert infos["agent_1"]["episode_metrics"] == env.episode_metrics() and "episode" not in infos["agent_1"]
    assert infos["agent_1"]["episode_metrics"]["steps"] == 3


@pytest.mark.parametrize("parallel", [True, False], ids=["parallel", "aec"])
def test_state_fits_every_randomised_episode(parallel):
    # rigid3d_swap4 has 4 obstacles, the randomised episodes 2: one state size for all.
    make = navigation_v0.parallel_env if parallel else navigation_v0.env
    env = make(config=RIGID, randomize=True, randomize_obstacles=2, max_cycles=5)
    raw = env.unwrapped
    par = raw if parallel else raw._par
    assert par.state_obstacle_slots == 4
    before = raw.state()  # the config's world, 4 obstacles (the AEC wrapper needs a reset first)
    assert before.shape == env.state_space.shape and before[-4:].any()
    for seed in range(3):
        env.reset(seed=seed)
        s = env.state()
        assert s.shape == env.state_space.shape and env.state_space.contains(s)
        rows = s[-4 * 4 :].reshape(4, 4)
        np.testing.assert_array_equal(rows[:2], raw.world.config.obstacles.astype(np.float32))
        assert not rows[2:].any()  # empty slots: zeros, radius 0
    wide = make(config=RIGID, randomize=True, randomize_obstacles=6, max_cycles=5)
    wide.reset(seed=0)
    assert wide.state().shape == wide.state_space.shape == (96 + 6 * 4,)


def test_pettingzoo_state_and_api_tests_pass_under_randomisation():
    env = navigation_v0.parallel_env(config=RIGID, randomize=True, randomize_obstacles=2, max_cycles=10)
    parallel_api_test(env, num_cycles=20)
    state_test(
        navigation_v0.env(config=RIGID, randomize=True, randomize_obstacles=2, max_cycles=10),
        navigation_v0.parallel_env(config=RIGID, randomize=True, randomize_obstacles=2, max_cycles=10),
    )


def test_action_bounds_are_those_of_the_randomised_episodes():
    # The paper's agents have u_bar = 8 sqrt 2; the generator's unicycles 5 (or as asked).
    for ranges, bound in [(None, 5.0), ({"input_bound": 7.5}, 7.5)]:
        env = navigation_v0.parallel_env(randomize=True, randomize_obstacles=1, randomize_ranges=ranges)
        env.reset(seed=3)
        np.testing.assert_array_equal(env.unwrapped.world.config.input_bounds, bound)
        assert all(env.action_space(a).high[0] == np.float32(bound) for a in env.possible_agents)
        venv = VectorEnv(num_envs=2, randomize=True, randomize_obstacles=1, randomize_ranges=ranges)
        assert np.all(venv.action_space.high == np.float32(bound))


def test_reward_scale_multiplies_every_reward_and_nothing_else():
    def rollout(make, **kw):
        env = make(max_cycles=6, **kw)
        env.reset(seed=1)
        out = []
        rng = np.random.default_rng(0)
        while env.agents:
            u = {a: rng.uniform(-8, 8, 2) for a in env.agents}
            _, r, _, _, i = env.step(u)
            out.append((r, i))
        return out

    plain, scaled = rollout(navigation_v0.parallel_env), rollout(navigation_v0.parallel_env, reward_scale=0.01)
    for (r1, i1), (r2, i2) in zip(plain, scaled):
        assert r2 == {a: r * 0.01 for a, r in r1.items()} and any(r1.values())
        np.testing.assert_array_equal(i1["agent_0"]["margins"], i2["agent_0"]["margins"])
    unit = rollout(navigation_v0.parallel_env, reward_scale=1.0)
    assert [r for r, _ in unit] == [r for r, _ in plain]  # the default scale leaves rewards as they are
    a = VectorEnv(num_envs=2, seed=4, max_cycles=5)
    b = VectorEnv(num_envs=2, seed=4, max_cycles=5, reward_scale=1e-3)
    a.reset(), b.reset()
    for _ in range(7):
        u = a.sample_actions(np.random.default_rng(2))
        ra, rb = a.step(u)[1], b.step(u)[1]
        np.testing.assert_array_equal(rb, ra * 1e-3)
    g1 = gymnasium.make("swarmpc/Navigation-v0", max_cycles=3)
    g2 = gymnasium.make("swarmpc/Navigation-v0", max_cycles=3, reward_scale=0.5)
    g1.reset(seed=0), g2.reset(seed=0)
    act = np.ones(g1.action_space.shape)
    assert g2.step(act)[1] == pytest.approx(0.5 * g1.step(act)[1], rel=1e-12)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "0.1", True])
def test_a_bad_reward_scale_is_a_config_error_naming_it(bad):
    with pytest.raises(swarmpc.ConfigError, match="reward_scale") as e:
        navigation_v0.parallel_env(reward_scale=bad)
    assert e.value.issues[0][0] == "reward_scale"
    with pytest.raises(swarmpc.ConfigError, match="reward_scale"):
        VectorEnv(num_envs=1, reward_scale=bad)


def test_every_front_has_render_mode_and_consistent_metadata():
    par = navigation_v0.parallel_env()
    aec = navigation_v0.env()
    gym_env = gymnasium.make("swarmpc/Navigation-v0").unwrapped
    venv = VectorEnv(num_envs=1)
    for e in (par, aec.unwrapped, gym_env, venv):
        assert e.render_mode is None and e.metadata["name"] == "swarmpc_navigation_v0"
    assert par.metadata["render_modes"] == gym_env.metadata["render_modes"] == aec.metadata["render_modes"]
    assert venv.metadata["render_modes"] == []
    with pytest.raises(ValueError, match="does not render"):
        VectorEnv(num_envs=1, render_mode="rgb_array")
    assert navigation_v0.parallel_env(render_mode="rgb_array").render_mode == "rgb_array"
