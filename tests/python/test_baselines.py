"""The policy protocol of every registered policy, the registry's spec strings, and the
CBF-QP shield in closed loop on the world's exact metrics."""

from __future__ import annotations

import json
import numbers
import subprocess
import sys

import numpy as np
import pytest
import swarmpc
from conftest import REPO, SCENARIOS, rigid_config, unicycle_config
from swarmpc.policies import (
    LAZY_POLICIES,
    CbfQpPolicy,
    LazyPolicy,
    Policy,
    PolicyDependencyError,
    PolicySpecError,
    ShieldedPolicy,
    make_policy,
    parse_spec,
    policy_names,
)

SPECS = ["zero", "goal_pd", "random", "dnmpc", "dnmpc:paper", "cbf_qp", "shielded:goal_pd", "shielded:random"]


def _world(cfg_dict):
    world = swarmpc.World(swarmpc.load_config(cfg_dict))
    world.reset(0)
    return world


def _episode(policy, world, seed, steps):
    world.reset(seed)
    policy.reset(world, seed)
    out = []
    for _ in range(steps):
        u = policy.act(world.states)
        out.append(u)
        world.step(u)
    return np.stack(out)


@pytest.mark.parametrize("spec", SPECS)
def test_every_policy_follows_the_protocol(spec):
    # the paper controller orders three agents: the paper scenario
    cfg = SCENARIOS / "paper_unicycle.json" if spec.startswith("dnmpc") else rigid_config()
    world = _world(cfg)
    policy = make_policy(spec)
    assert isinstance(policy, Policy)
    a = _episode(policy, world, 5, 4)
    assert a.dtype == np.float64
    assert a.shape == (4, world.n_agents, world.n_input)
    assert np.all(np.isfinite(a))
    # same seed, same actions (bit for bit), from a fresh policy too
    np.testing.assert_array_equal(_episode(policy, world, 5, 4), a)
    np.testing.assert_array_equal(_episode(make_policy(spec), world, 5, 4), a)
    diag = policy.diagnostics()
    assert isinstance(diag, dict)
    for k, v in diag.items():
        assert isinstance(k, str)
        assert isinstance(v, numbers.Number), f"{spec}: {k} = {v!r} is not a number"
    if spec.startswith(("cbf_qp", "shielded")):
        assert {"shield_fallbacks", "shield_unsafe", "shield_solve_time_s", "shield_max_correction"} <= set(diag)
    if spec.startswith("dnmpc"):
        assert {"dnmpc_solve_time_s", "dnmpc_fallbacks"} <= set(diag)


def test_random_policy_is_seeded_and_stays_in_the_input_box():
    world = _world(rigid_config())
    p = make_policy("random")
    a, b = _episode(p, world, 1, 20), _episode(p, world, 2, 20)
    assert not np.array_equal(a, b)
    bounds = np.asarray(world.config.input_bounds)[None, :, None]
    assert np.all(np.abs(a) <= bounds)
    assert np.abs(a).max() > 0.5 * bounds.max()  # spread over the box, not near 0


def test_shielded_passes_options_to_the_filter_and_kwargs_to_the_inner_policy():
    p = make_policy("shielded:goal_pd", options={"gain": 3.0}, k_p=2.0)
    assert isinstance(p, ShieldedPolicy)
    assert p.inner.k_p == 2.0
    p.reset(_world(rigid_config()))
    assert p.filter is not None and p.filter.options["gain"] == 3.0
    assert isinstance(make_policy("cbf_qp"), CbfQpPolicy)
    assert isinstance(make_policy("shielded:shielded:zero").inner, ShieldedPolicy)


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("", "non-empty"),
        ("nope", "unknown policy 'nope'"),
        ("goal-pd", "did you mean 'goal_pd'"),
        ("zero:1", "takes no argument"),
        ("cbf_qp:x", "takes no argument"),
        ("shielded", "needs an argument: shielded:SPEC"),
        ("shielded:", "needs an argument"),
        ("shielded:nope", "unknown policy 'nope'"),
        ("dnmpc:", "empty CONTROLLER"),
        ("ppo", "needs an argument: ppo:PATH"),
    ],
)
def test_bad_specs_are_policy_spec_errors(spec, match):
    with pytest.raises(PolicySpecError, match=match):
        parse_spec(spec)
    with pytest.raises(ValueError, match=match):
        make_policy(spec)


def test_spec_arguments_keep_their_colons():
    assert parse_spec("shielded:ppo:C:/runs/a.zip") == ("shielded", "ppo:C:/runs/a.zip")
    assert parse_spec("dnmpc:configs/controllers/paper_dnmpc.json") == (
        "dnmpc",
        "configs/controllers/paper_dnmpc.json",
    )
    assert {"zero", "goal_pd", "random", "dnmpc", "cbf_qp", "shielded", "ppo", "sac"} <= set(policy_names())


def test_a_plug_in_with_a_missing_extra_names_the_extra(monkeypatch):
    monkeypatch.setitem(
        LAZY_POLICIES, "fake", LazyPolicy("swarmpc.policies.fake", "load", "fakeextra", ("swarmpc_no_such_dep",))
    )
    with pytest.raises(PolicyDependencyError, match=r"swarmpc_no_such_dep.*pip install 'swarmpc\[fakeextra\]'"):
        make_policy("fake:model.zip")
    # its dependencies present but the module missing from this install
    monkeypatch.setitem(LAZY_POLICIES, "fake", LazyPolicy("swarmpc.policies.fake", "load", "fakeextra", ("numpy",)))
    with pytest.raises(PolicyDependencyError, match=r"swarmpc\.policies\.fake"):
        make_policy("fake:model.zip")


def test_a_plug_in_is_built_from_its_module_with_the_spec_argument(monkeypatch):
    monkeypatch.setitem(LAZY_POLICIES, "fake", LazyPolicy("swarmpc.policies.simple", "ZeroPolicy", "x", ()))
    with pytest.raises(TypeError):  # ZeroPolicy takes no path: the argument reached it
        make_policy("fake:model.zip")


def test_cbf_filter_rejects_bad_options_and_inputs():
    cfg = swarmpc.load_config(rigid_config())
    with pytest.raises(swarmpc.ConfigError) as e:
        swarmpc._core.CbfFilter(cfg, json.dumps({"lookahead": -1, "slack_weights": {"boundary": 0}}))
    paths = [p for p, _ in e.value.issues]
    assert "lookahead" in paths and "slack_weights.boundary" in paths
    f = swarmpc._core.CbfFilter(cfg)
    world = swarmpc.World(cfg)
    with pytest.raises(swarmpc.ActionError):
        f.filter(world, np.zeros((2, 6)))
    bad = np.zeros((3, 6))
    bad[1, 2] = np.nan
    with pytest.raises(swarmpc.ActionError, match="agent 1 component 2"):
        f.filter(world, bad)
    other = swarmpc.World(swarmpc.load_config(unicycle_config()))
    with pytest.raises(swarmpc.SolverError):
        f.filter(other, np.zeros((2, 2)))


def _closed_loop(path, spec, seed, steps=None):
    cfg = swarmpc.load_config(path)
    world = swarmpc.World(cfg)
    policy = make_policy(spec)
    world.reset(seed)
    policy.reset(world, seed)
    unsafe = fallbacks = 0
    for _ in range(cfg.steps if steps is None else steps):
        world.step(policy.act(world.states))
        d = policy.diagnostics()
        unsafe += d["shield_unsafe"]
        fallbacks += d["shield_fallbacks"]
    return world.episode_metrics()["totals"], unsafe, fallbacks


@pytest.mark.slow
@pytest.mark.parametrize("spec", ["shielded:random", "cbf_qp"])
@pytest.mark.parametrize("scenario", ["paper_unicycle", "rigid3d_swap4"])
def test_shield_keeps_every_hard_limit_in_closed_loop(spec, scenario):
    totals, unsafe, fallbacks = _closed_loop(SCENARIOS / f"{scenario}.json", spec, seed=1)
    for kind in ("collision", "obstacle", "boundary", "connectivity"):
        assert totals[kind]["hard_violating_substeps"] == 0, (kind, totals[kind], unsafe, fallbacks)
    assert unsafe == 0


def test_goal_pd_alone_violates_where_the_shield_does_not():
    """The closed-loop test above can fail: unfiltered, the same law hits the obstacles."""
    cfg = swarmpc.load_config(SCENARIOS / "paper_unicycle.json")
    world = swarmpc.World(cfg)
    p = make_policy("goal_pd")
    _episode(p, world, 1, 60)
    assert world.episode_metrics()["totals"]["obstacle"]["hard_violating_substeps"] > 0


def test_baselines_entry_point_runs_from_the_repo_root(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "baselines.cbf_qp", "--config", str(SCENARIOS / "paper_unicycle.json"), "--steps", "5"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    )
    summary = json.loads(out.stdout)
    assert summary["policy"] == "cbf_qp" and summary["steps"] == 5
    assert summary["hard_violating_substeps"]["collision"] == 0
