"""TorchRL's PettingZooWrapper on both APIs: the specs it infers from reset hold at every
step (check_env_specs, rollouts across episode ends), the safety signal (cost, costs,
margins) reaches the tensordict, and return_state=True works on randomised scenarios whose
obstacle count differs from the config's."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import SCENARIOS
from swarmpc import navigation_v0
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import MarlGroupMapType, check_env_specs

RIGID = SCENARIOS / "rigid3d_swap4.json"


def wrap(env, **kw) -> PettingZooWrapper:
    # All agents in one group: one model shared by every agent, as the other clients do.
    return PettingZooWrapper(env=env, use_mask=True, seed=0, group_map=MarlGroupMapType.ALL_IN_ONE_GROUP, **kw)


def group_of(env: PettingZooWrapper) -> str:
    (group,) = env.group_map
    return group


def assert_safety_signal(td, group: str, n_agents: int) -> None:
    info = td["next", group, "info"]
    T = td.batch_size[0]
    assert info["cost"].shape == (T, n_agents)
    assert info["costs"].shape == (T, n_agents, 5) and info["margins"].shape == (T, n_agents, 5)
    margins = info["margins"]
    assert torch.all((margins > -10) | torch.isinf(margins)) and torch.isfinite(margins).any()
    assert torch.equal(info["cost"], info["costs"].sum(-1))


@pytest.mark.parametrize("parallel", [True, False], ids=["parallel", "aec"])
def test_check_env_specs_and_costs_in_the_tensordict(parallel):
    make = navigation_v0.parallel_env if parallel else navigation_v0.env
    env = wrap(make(max_cycles=4))
    check_env_specs(env)
    group = group_of(env)
    keys = set(env.observation_spec[group, "info"].keys())
    assert {"cost", "costs", "margins", "contacts", "goal_reached"} <= keys
    if not parallel:
        assert {"round_actions", "round_acted"} <= keys
    # Long enough to cross episode ends (4 control steps; AEC: one env step per agent).
    steps = 10 if parallel else 3 * 10
    td = env.rollout(steps, break_when_any_done=False)
    assert td.batch_size[0] == steps
    assert td["next", "done"].any()
    assert_safety_signal(td, group, 3)


def test_costs_are_the_envs_costs():
    # The same seed and actions in the wrapper and in the env give the same cost signal.
    env = wrap(navigation_v0.parallel_env(max_cycles=6))
    group = group_of(env)
    td = env.rollout(6, break_when_any_done=False)
    plain = navigation_v0.parallel_env(max_cycles=6)
    plain.reset(seed=0)
    actions = td[group, "action"].numpy()
    for t in range(6):
        _, _, _, _, infos = plain.step({f"agent_{i}": actions[t, i] for i in range(3)})
        for i in range(3):
            got = td["next", group, "info", "margins"][t, i].numpy()
            np.testing.assert_array_equal(got, infos[f"agent_{i}"]["margins"].astype(np.float32))


@pytest.mark.parametrize("parallel", [True, False], ids=["parallel", "aec"])
def test_return_state_under_randomisation_with_another_obstacle_count(parallel):
    make = navigation_v0.parallel_env if parallel else navigation_v0.env
    env = wrap(make(config=RIGID, randomize=True, randomize_obstacles=2, max_cycles=3), return_state=True)
    check_env_specs(env)
    td = env.rollout(8 if parallel else 4 * 8, break_when_any_done=False)
    assert td["next", "done"].any()
    assert td["state"].shape[-1] == env.observation_spec["state"].shape[-1]
