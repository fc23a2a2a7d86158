"""RLlib PPO with one policy shared by every agent, on swarmpc through RLlib's own
PettingZoo wrappers: ParallelPettingZooEnv (the concurrent flow) and PettingZooEnv (the
AEC, sequential flow). Tiny batches, no remote workers: a training iteration must run end
to end and report finite losses and returns."""

from __future__ import annotations

import math

import pytest
import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv, PettingZooEnv
from ray.tune.registry import register_env
from swarmpc import navigation_v0

ENVS = {
    "swarmpc_parallel": lambda cfg: ParallelPettingZooEnv(navigation_v0.parallel_env(**cfg)),
    "swarmpc_aec": lambda cfg: PettingZooEnv(navigation_v0.env(**cfg)),
}


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    for name, make in ENVS.items():
        register_env(name, make)
    yield
    ray.shutdown()


def shared_policy_ppo(env: str) -> PPOConfig:
    return (
        PPOConfig()
        .environment(env, env_config={"max_cycles": 20, "reward_scale": 0.01})
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, *args, **kwargs: "shared")
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={"shared": RLModuleSpec()}))
        .env_runners(num_env_runners=0, rollout_fragment_length=40)
        .learners(num_learners=0)
        .training(train_batch_size_per_learner=120, minibatch_size=60, num_epochs=1)
        .debugging(seed=0)
    )


@pytest.mark.parametrize("env", sorted(ENVS))
def test_ppo_with_a_shared_policy_trains(env):
    algo = shared_policy_ppo(env).build_algo()
    try:
        results = [algo.train() for _ in range(2)]
    finally:
        algo.stop()
    last = results[-1]
    runners, learner = last["env_runners"], last["learners"]["shared"]
    assert runners["num_env_steps_sampled_lifetime"] >= 240
    # 20 control steps per episode: finished episodes, every agent on the shared policy.
    assert runners["num_episodes_lifetime"] >= 1 and math.isfinite(runners["episode_return_mean"])
    assert set(runners["agent_episode_returns_mean"]) == {"agent_0", "agent_1", "agent_2"}
    assert math.isfinite(learner["total_loss"]) and math.isfinite(learner["vf_loss"])
