"""Bad input to the Python wrappers fails cleanly: the package's exception with a message
that names the problem, raised at the call that received the input, and nothing changed."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import swarmpc
from conftest import SCENARIOS, rigid_config
from swarmpc import navigation_v0
from swarmpc.cli import main
from swarmpc.vector import VectorEnv

PAPER = SCENARIOS / "paper_unicycle.json"
GOOD = np.array([1.0, 0.2], dtype=np.float32)

BAD_ACTIONS = [
    pytest.param(np.array([np.nan, 0.0]), "finite", id="nan"),
    pytest.param(np.array([np.inf, 0.0]), "finite", id="inf"),
    pytest.param(np.zeros(3), "shape", id="wrong-shape"),
    pytest.param("abc", "real numbers", id="string"),
    pytest.param(b"ab", "real numbers", id="bytes"),
    pytest.param(np.array([1.0 + 2.0j, 0.0]), "complex", id="complex"),
    pytest.param(np.array([True, False]), "bool", id="bool"),
    pytest.param(np.array(["1", "2"]), "string", id="string-array"),
    pytest.param(np.array([1.0, 0.0], dtype=object), "object", id="object-array"),
    pytest.param(np.zeros(2, dtype="datetime64[s]"), "datetime64", id="datetime64"),
    pytest.param([1.0, [2.0, 3.0]], "real numeric", id="ragged"),
]


def aec_snapshot(env):
    raw = env.unwrapped
    return (
        env.agent_selection,
        raw.world.time,
        raw.world.states.copy(),
        dict(raw._actions),
        {a: (i["round_actions"].copy(), i["round_acted"].copy()) for a, i in raw.infos.items()},
        dict(raw._cumulative_rewards),
    )


def assert_same(a, b):
    assert a[0] == b[0] and a[1] == b[1]
    np.testing.assert_array_equal(a[2], b[2])
    assert a[3].keys() == b[3].keys() and a[4].keys() == b[4].keys() and a[5] == b[5]
    for agent, (u, acted) in a[4].items():
        np.testing.assert_array_equal(u, b[4][agent][0])
        np.testing.assert_array_equal(acted, b[4][agent][1])


@pytest.mark.parametrize(("bad", "words"), BAD_ACTIONS)
def test_aec_bad_action_mid_round_raises_at_once_and_can_be_corrected(bad, words):
    env = navigation_v0.env(max_cycles=10)
    env.reset(seed=0)
    env.step(GOOD)  # the first agent of the round has acted
    agent = env.agent_selection
    before = aec_snapshot(env)
    with pytest.raises(swarmpc.ActionError, match=words) as err:
        env.step(bad)
    assert repr(agent) in str(err.value)
    assert_same(aec_snapshot(env), before)
    env.step(GOOD)  # the same agent, now with a good action
    env.step(GOOD)  # the last agent: the round completes
    assert env.unwrapped.world.step_count == 1
    clean = navigation_v0.env(max_cycles=10)
    clean.reset(seed=0)
    for _ in range(3):
        clean.step(GOOD)
    np.testing.assert_array_equal(env.unwrapped.world.states, clean.unwrapped.world.states)
    np.testing.assert_array_equal(env.unwrapped.state(), clean.unwrapped.state())
    for a in env.agents:
        np.testing.assert_array_equal(env.observe(a), clean.observe(a))
    assert env.rewards == clean.rewards and env.agent_selection == clean.agent_selection


def test_aec_bad_action_of_the_last_agent_leaves_the_round_open():
    env = navigation_v0.env(max_cycles=10)
    env.reset(seed=0)
    env.step(GOOD)
    env.step(GOOD)
    before = aec_snapshot(env)
    with pytest.raises(swarmpc.ActionError):
        env.step(np.array([np.nan, 0.0]))
    assert_same(aec_snapshot(env), before)
    env.step(GOOD)
    assert env.unwrapped.world.step_count == 1


def parallel_snapshot(env):
    return env.world.time, env.world.states.copy(), list(env.agents)


@pytest.mark.parametrize(
    ("drop", "extra", "words"),
    [
        pytest.param(["agent_1"], {}, r"agent_1", id="missing-one"),
        pytest.param(["agent_0", "agent_1", "agent_2"], {}, r"agent_0.*agent_1.*agent_2", id="empty"),
        pytest.param([], {"bogus": GOOD}, r"unknown agent.*bogus", id="extra-key"),
        pytest.param([], {"agent_9": GOOD}, r"agent_9", id="out-of-range-name"),
    ],
)
def test_parallel_action_dict_must_cover_exactly_the_live_agents(drop, extra, words):
    env = navigation_v0.parallel_env(max_cycles=10)
    env.reset(seed=0)
    actions = {a: GOOD for a in env.agents if a not in drop} | extra
    before = parallel_snapshot(env)
    with pytest.raises(swarmpc.ActionError, match=words):
        env.step(actions)
    after = parallel_snapshot(env)
    assert after[0] == before[0] and after[2] == before[2]
    np.testing.assert_array_equal(after[1], before[1])
    env.step({a: GOOD for a in env.agents})  # still steppable


@pytest.mark.parametrize(("bad", "words"), BAD_ACTIONS)
def test_parallel_bad_action_dtype_raises_and_steps_nothing(bad, words):
    env = navigation_v0.parallel_env(max_cycles=10)
    env.reset(seed=0)
    before = parallel_snapshot(env)
    with pytest.raises(swarmpc.ActionError):
        env.step({"agent_0": GOOD, "agent_1": bad, "agent_2": GOOD})
    after = parallel_snapshot(env)
    assert after[0] == before[0]
    np.testing.assert_array_equal(after[1], before[1])


@pytest.mark.parametrize(
    "bad",
    [
        pytest.param("abc", id="string"),
        pytest.param(b"abc", id="bytes"),
        pytest.param(np.zeros((2, 3, 2), dtype=complex), id="complex"),
        pytest.param(np.zeros((2, 3, 2), dtype=bool), id="bool"),
        pytest.param(np.zeros((2, 3, 2), dtype=object), id="object"),
        pytest.param(np.zeros((2, 3, 2), dtype="datetime64[s]"), id="datetime64"),
        pytest.param(np.full((2, 3, 2), "1"), id="string-array"),
        pytest.param(None, id="none"),
    ],
)
def test_vector_env_rejects_non_real_actions(bad):
    venv = VectorEnv(num_envs=2, max_cycles=10)
    venv.reset()
    counts = list(venv.batch.step_counts)
    with pytest.raises(swarmpc.ActionError, match="actions must be"):
        venv.step(bad)
    assert list(venv.batch.step_counts) == counts
    venv.step(np.zeros((2, 3, 2), dtype=np.int64))  # integers are real numbers
    venv.step(np.zeros((2, 3, 2), dtype=np.float32))


# -- configs ---------------------------------------------------------------------------


def test_a_config_file_that_is_not_utf8_is_a_config_error(tmp_path):
    path = tmp_path / "latin1.json"
    path.write_bytes(json.dumps(rigid_config()).replace('"a0"', '"caf\\u00e9"').encode().replace(b"\\u00e9", b"\xe9"))
    with pytest.raises(swarmpc.ConfigError, match="not UTF-8") as err:
        swarmpc.load_config(path)
    assert "latin1.json" in str(err.value) and err.value.issues[0][0] == ""


def test_validate_a_non_utf8_file_prints_one_line_and_exits_2(tmp_path, capsys):
    path = tmp_path / "binary.json"
    path.write_bytes(b"\xff\xfe{\x00}\x00")
    assert main(["validate", str(path)]) == 2
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert len(lines) == 1 and "binary.json" in lines[0] and "UTF-8" in lines[0]
    assert "Traceback" not in captured.err


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_config_dict_with_non_finite_numbers_names_each_field(value):
    cfg = rigid_config()
    cfg["agents"][1]["radius"] = value
    cfg["agents"][2]["initial"][3] = value
    with pytest.raises(swarmpc.ConfigError) as err:
        swarmpc.load_config(cfg)
    paths = [p for p, _ in err.value.issues]
    assert paths == ["agents[1].radius", "agents[2].initial[3]"]
    assert all("finite" in m for _, m in err.value.issues)


def test_a_config_dict_with_a_lone_surrogate_names_the_field():
    cfg = rigid_config()
    cfg["agents"][0]["name"] = "a\ud800"
    with pytest.raises(swarmpc.ConfigError) as err:
        swarmpc.load_config(cfg)
    assert [p for p, _ in err.value.issues] == ["agents[0].name"]
    assert "surrogate" in err.value.issues[0][1]


def test_controller_dicts_and_files_fail_the_same_way(tmp_path):
    from swarmpc.controllers import resolve_controller

    with pytest.raises(swarmpc.ConfigError) as err:
        resolve_controller({"name": "x", "horizon": math.nan})
    assert [p for p, _ in err.value.issues] == ["controller.horizon"]
    path = tmp_path / "c.json"
    path.write_bytes(b'{"name": "\xe9"}')
    with pytest.raises(swarmpc.ConfigError, match="not UTF-8"):
        resolve_controller(path)


@pytest.mark.parametrize("name", ["x" * 5000, "a\x00b", json.dumps({"name": "inline", "pad": "y" * 4000})])
def test_controller_names_no_file_can_have_are_unknown_controllers(name):
    # too long for a file name, or holding a NUL: reported as an unknown name, not an OSError
    from swarmpc.controllers import controller_dirs, resolve_controller

    with pytest.raises(swarmpc.ConfigError, match="unknown controller") as err:
        resolve_controller(name)
    assert [p for p, _ in err.value.issues] == ["controller"]
    # the message shows a long name by its start, not thousands of characters
    assert len(str(err.value)) < 1000 + len(" ".join(str(d) for d in controller_dirs()))


# -- command line ----------------------------------------------------------------------


@pytest.mark.parametrize("command", [["simulate", "--policy", "zero"], ["run", "--policy", "zero"]])
@pytest.mark.parametrize("under", [False, True], ids=["file", "under-a-file"])
def test_cli_out_on_an_existing_file_is_one_line_and_exit_2(tmp_path, command, under):
    taken = tmp_path / "taken.txt"
    taken.write_text("keep me\n")
    out = taken / "sub" if under else taken
    r = subprocess.run(
        [sys.executable, "-m", "swarmpc.cli", command[0], str(PAPER), *command[1:], "--steps", "2", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        stdin=subprocess.DEVNULL,
    )
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--out" in lines[0] and "not a directory" in lines[0]
    assert taken.read_text() == "keep me\n"


# -- seeds and indices -----------------------------------------------------------------

BAD_SEEDS = [pytest.param(-1, id="minus-one"), pytest.param(2**64, id="too-large"), pytest.param(np.int64(-5), id="np")]


@pytest.mark.parametrize("seed", BAD_SEEDS)
@pytest.mark.parametrize("make", [navigation_v0.parallel_env, navigation_v0.env], ids=["parallel", "aec"])
def test_negative_seeds_are_a_value_error_on_the_envs(make, seed):
    env = make(max_cycles=5)
    with pytest.raises(ValueError, match="non-negative integer"):
        env.reset(seed=seed)
    env.reset(seed=0)  # still usable


@pytest.mark.parametrize("seed", BAD_SEEDS)
def test_negative_seeds_are_a_value_error_on_the_vector_env(seed):
    with pytest.raises(ValueError, match="non-negative integer"):
        VectorEnv(num_envs=2, seed=seed)
    venv = VectorEnv(num_envs=2, max_cycles=5)
    with pytest.raises(ValueError, match="non-negative integer"):
        venv.reset(seed=seed)


def test_negative_reset_indices_are_a_config_error():
    venv = VectorEnv(num_envs=2, max_cycles=5)
    venv.reset(seed=0)
    with pytest.raises(swarmpc.ConfigError, match="non-negative") as err:
        venv.reset(indices=[0, -1])
    assert err.value.issues[0][0] == "indices"


def test_gymnasium_view_rejects_negative_seeds():
    import gymnasium

    env = gymnasium.make("swarmpc/Navigation-v0", max_cycles=5)
    with pytest.raises(ValueError, match="non-negative integer"):
        env.reset(seed=-1)
