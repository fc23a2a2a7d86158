"""VectorEnv (Rust batch) equals N single environments with the same seeds, bit for bit,
including automatic resets; subset resets; the SuperSuit path (SB3 itself: tests/clients/)."""

from __future__ import annotations

import numpy as np
import pytest
import swarmpc
from conftest import SCENARIOS, rigid_config
from swarmpc import navigation_v0
from swarmpc.vector import VectorEnv


def noisy_rigid() -> dict:
    cfg = rigid_config()
    cfg["disturbance"] = {"model": "uniform", "bound": 0.5}
    cfg["sensing"] = {"noise_std": 0.01}
    return cfg


@pytest.mark.parametrize("config", [noisy_rigid(), SCENARIOS / "paper_unicycle.json"], ids=["rigid_noisy", "paper"])
def test_vector_env_equals_single_envs_bit_for_bit(config):
    B, T, seed = 3, 14, 7
    venv = VectorEnv(config, num_envs=B, seed=seed, max_cycles=5)
    singles = [navigation_v0.parallel_env(config=config, max_cycles=5, metrics_in_infos=True) for _ in range(B)]
    obs_v, _ = venv.reset()
    for b, e in enumerate(singles):
        o, _ = e.reset(seed=seed + b)
        np.testing.assert_array_equal(obs_v[b], np.stack([o[a] for a in e.possible_agents]))
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(T):
        actions = venv.sample_actions(rng)
        obs_v, rew_v, _term_v, trunc_v, info = venv.step(actions)
        for b, e in enumerate(singles):
            o, r, _te, tr, inf = e.step({a: actions[b, i] for i, a in enumerate(e.possible_agents)})
            names = e.possible_agents
            np.testing.assert_array_equal(rew_v[b], [r[a] for a in names])
            np.testing.assert_array_equal(trunc_v[b], [tr[a] for a in names])
            np.testing.assert_array_equal(info["cost"][b], [inf[a]["cost"] for a in names])
            last = np.stack([o[a] for a in names])
            if info["done"][b]:
                resets += 1
                np.testing.assert_array_equal(info["final_observation"][b], last)
                assert info["final_metrics"][b] == inf[names[0]]["episode_metrics"]
                o, _ = e.reset()  # next seed of the sequence, as the batch did
                last = np.stack([o[a] for a in names])
            np.testing.assert_array_equal(obs_v[b], last)
    assert resets == B * (T // 5)


def test_subset_reset_and_seeded_reset():
    assert swarmpc.VectorEnv is VectorEnv and swarmpc.navigation_v0 is navigation_v0
    venv = VectorEnv(noisy_rigid(), num_envs=4, seed=0, max_cycles=50)
    venv.reset()
    for _ in range(3):
        obs, *_ = venv.step(venv.sample_actions(np.random.default_rng(1)))
    assert venv.batch.step_counts == [3, 3, 3, 3]
    obs2, _ = venv.reset(indices=[1, 3])
    assert venv.batch.step_counts == [3, 0, 3, 0]
    np.testing.assert_array_equal(obs2[0], obs[0])
    np.testing.assert_array_equal(obs2[2], obs[2])
    a, _ = venv.reset(seed=11)
    b, _ = VectorEnv(noisy_rigid(), num_envs=4, seed=11).reset()
    np.testing.assert_array_equal(a, b)
    with pytest.raises(swarmpc.ActionError, match="shape"):
        venv.step(np.zeros((4, 3, 5)))
    with pytest.raises(swarmpc.ActionError):
        venv.step(np.full((4, 3, 6), np.nan))


def test_randomised_batch_matches_randomised_singles():
    kw = dict(randomize=True, randomize_obstacles=2, max_cycles=3)
    venv = VectorEnv(None, num_envs=2, seed=5, **kw)
    obs, _ = venv.reset()
    assert venv.batch.config(0).to_json() != venv.batch.config(1).to_json()
    for b in range(2):
        e = navigation_v0.parallel_env(**kw)
        o, _ = e.reset(seed=5 + b)
        assert e.unwrapped.world.config.to_json() == venv.batch.config(b).to_json()
        np.testing.assert_array_equal(obs[b], np.stack([o[a] for a in e.possible_agents]))


def test_start_perturbation_is_seeded_valid_and_the_same_in_batch_and_singles():
    sp = {"toward_goal": [0.5, 0.9], "position_std": 0.1, "angle_std": 0.1}
    kw = dict(start_perturbation=sp, max_cycles=3)
    venv = VectorEnv(None, num_envs=2, seed=5, **kw)
    obs, _ = venv.reset()
    base = swarmpc.load_config(SCENARIOS / "paper_unicycle.json")
    starts = [np.asarray(venv.batch.config(b).initial_states) for b in range(2)]
    assert not np.array_equal(starts[0], starts[1])
    goals = np.asarray(base.goals)
    for b, z in enumerate(starts):
        # α ∈ [0.5, 0.9] of the 12 m to the goals, σ = 0.1 m of noise: 0.6 .. 6.0 m ± noise
        left = goals[:, 0] - z[:, 0]
        assert np.all((left > 0.2) & (left < 6.5)), left
        swarmpc.Config.from_json(venv.batch.config(b).to_json())  # the draw passes validation
    for b in range(2):
        e = navigation_v0.parallel_env(**kw)
        o, _ = e.reset(seed=5 + b)
        assert e.unwrapped.world.config.to_json() == venv.batch.config(b).to_json()
        np.testing.assert_array_equal(obs[b], np.stack([o[a] for a in e.possible_agents]))
    # the next episode draws again, from the scenario's starts (not from the last draw)
    for _ in range(3):
        venv.step(np.zeros((2, 3, 2)))
    again = np.asarray(venv.batch.config(0).initial_states)
    assert not np.array_equal(again, starts[0])
    assert np.all(goals[:, 0] - again[:, 0] < 6.5)
    with pytest.raises(swarmpc.ConfigError, match=r"start_perturbation\.toward_goal"):
        VectorEnv(None, num_envs=1, start_perturbation={"toward_goal": [0.9, 0.1]})
    with pytest.raises(swarmpc.ConfigError, match="no valid perturbation"):
        VectorEnv(None, num_envs=1, start_perturbation={"position_std": 1000.0, "max_tries": 3})


def test_supersuit_tutorial_path():
    import supersuit as ss

    env = navigation_v0.parallel_env(max_cycles=5)
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    venv = ss.concat_vec_envs_v1(venv, 2, num_cpus=0, base_class="gymnasium")
    obs, _ = venv.reset(seed=0)
    assert obs.shape[0] == 6
    for _ in range(6):
        obs, _rew, _term, _trunc, _infos = venv.step(np.stack([venv.action_space.sample() for _ in range(6)]))
    assert obs.shape == (6, env.observation_space("agent_0").shape[0])


def test_gymnasium_registration_and_checker():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    env = gym.make("swarmpc/Navigation-v0", max_cycles=10)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    n = env.unwrapped.n
    assert obs.shape == (n * env.unwrapped.obs_dim,)
    total = 0
    while True:
        obs, _r, te, tr, info = env.step(env.action_space.sample())
        total += 1
        if te or tr:
            break
    assert tr and total == 10 and "episode_metrics" in info
