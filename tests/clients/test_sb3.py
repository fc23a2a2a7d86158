"""Stable-Baselines3 on swarmpc, both ways a user takes: PettingZoo's tutorial path
(SuperSuit's pettingzoo_env_to_vec_env_v1 + concat_vec_envs_v1 + VecMonitor) and the native
batched adapter swarmpc.sb3.SB3VecEnv; each trains PPO for a few thousand steps with the
logger dumping (where a reserved info key such as "episode" would break it)."""

from __future__ import annotations

import csv
import warnings

import gymnasium
import numpy as np
import supersuit as ss
import swarmpc
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecMonitor
from swarmpc import navigation_v0
from swarmpc.sb3 import SB3VecEnv

PPO_KW = dict(n_steps=128, batch_size=128, n_epochs=2, seed=0, device="cpu", verbose=0)


def progress(model: PPO) -> list[dict[str, str]]:
    with open(model.logger.dir + "/progress.csv") as f:
        return list(csv.DictReader(f))


def test_ppo_through_supersuit_with_metrics_in_final_infos(tmp_path):
    env = navigation_v0.parallel_env(max_cycles=40, reward_scale=0.01, metrics_in_infos=True)
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    venv = ss.concat_vec_envs_v1(venv, 2, num_cpus=0, base_class="stable_baselines3")
    venv = VecMonitor(venv)
    # No seed: SuperSuit's SB3VecEnvWrapper.seed calls a method its ConcatVecEnv lacks.
    model = PPO("MlpPolicy", venv, **{**PPO_KW, "seed": None})
    model.set_logger(configure(str(tmp_path), ["stdout", "csv"]))
    model.learn(total_timesteps=2_000)
    assert model.num_timesteps >= 2_000
    rows = progress(model)
    # Every rollout dumped its episode statistics (VecMonitor's {r, l, t}).
    assert len(rows) >= 2 and all(r["rollout/ep_len_mean"] == "40.0" for r in rows)
    assert all(np.isfinite(float(r["rollout/ep_rew_mean"])) for r in rows)
    assert len(model.ep_info_buffer) > 0 and all({"r", "l", "t"} <= set(e) for e in model.ep_info_buffer)


def test_supersuit_final_infos_carry_metrics_under_their_own_key():
    env = navigation_v0.parallel_env(max_cycles=5, metrics_in_infos=True)
    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 1, num_cpus=0, base_class="stable_baselines3")
    venv.reset()
    for _t in range(5):
        _, _, dones, infos = venv.step(np.stack([venv.action_space.sample() for _ in range(venv.num_envs)]))
        assert not any("episode" in i for i in infos)  # SB3's key, left to VecMonitor
    assert dones.all()
    m = infos[0]["episode_metrics"]
    assert m["steps"] == 5 and set(m["totals"]) == set(swarmpc.rewards.KINDS)
    assert infos[0]["costs"].shape == (5,) and infos[0]["margins"].shape == (5,)


def test_ppo_on_sb3vecenv_without_render_mode_warning(tmp_path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        venv = VecMonitor(SB3VecEnv(num_envs=4, seed=0, max_cycles=30, reward_scale=0.01))
        model = PPO("MlpPolicy", venv, **PPO_KW)
        model.set_logger(configure(str(tmp_path), ["csv"]))
        model.learn(total_timesteps=2_000)
    assert not [w for w in caught if "render_mode" in str(w.message)], [str(w.message) for w in caught]
    assert venv.render_mode is None and venv.metadata["render_modes"] == []
    rows = progress(model)
    assert rows and all(r["rollout/ep_len_mean"] == "30.0" for r in rows)


def test_sb3vecenv_scales_rewards():
    actions = np.random.default_rng(0).uniform(-1, 1, (12, 2))
    plain, scaled = (
        SB3VecEnv(num_envs=4, seed=3, max_cycles=5),
        SB3VecEnv(num_envs=4, seed=3, max_cycles=5, reward_scale=0.01),
    )
    plain.reset(), scaled.reset()
    for _ in range(6):
        plain.step_async(actions), scaled.step_async(actions)
        r1, r2 = plain.step_wait()[1], scaled.step_wait()[1]
        np.testing.assert_allclose(r2, r1 * 0.01, rtol=1e-6)
        assert np.any(r1 != 0)


def test_sb3_env_checker_passes_on_the_gymnasium_view():
    env = gymnasium.make("swarmpc/Navigation-v0", max_cycles=10)
    check_env(env.unwrapped)


def test_sb3vecenv_shares_one_policy_over_every_agent_of_every_world():
    venv = SB3VecEnv(num_envs=4, seed=0, max_cycles=4)
    assert venv.num_envs == 12
    obs = venv.reset()
    assert obs.shape == (12, venv.observation_space.shape[0])
    mon = VecMonitor(venv)
    mon.reset()
    for _t in range(4):
        obs, _rew, dones, infos = mon.step(np.stack([venv.action_space.sample() for _ in range(12)]))
    assert dones.all() and all("terminal_observation" in i and i["TimeLimit.truncated"] for i in infos)
    assert "episode" in infos[0] and infos[0]["episode"]["l"] == 4
    assert "episode_metrics" in infos[0] and infos[0]["episode_metrics"]["steps"] == 4
