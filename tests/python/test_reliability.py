"""What the binding promises when things go wrong inside it: a panic in any entry point is
an `InternalError` with its message (forced here through `_core._debug_panic_next`), a
shared object used from two threads raises `BusyError`, Ctrl-C stops long native calls
within about a second, the batch's automatic resets are transactional, and out-of-range
integers are typed errors stating the range."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import swarmpc
from conftest import REPO, SCENARIOS, rigid_config, unicycle_config
from swarmpc import _core
from swarmpc.vector import VectorEnv

CONTROLLERS = REPO / "configs" / "controllers"
PAPER = (SCENARIOS / "paper_unicycle.json").read_text(encoding="utf-8")
PAPER_DNMPC = (CONTROLLERS / "paper_dnmpc.json").read_text(encoding="utf-8")


@pytest.fixture(autouse=True)
def _disarm():
    yield
    _core._debug_panic_next(None)


def paper() -> _core.Config:
    return _core.Config.from_json(PAPER)


def zeros(world: _core.World) -> np.ndarray:
    return np.zeros((world.n_agents, world.n_input))


# --- panics -------------------------------------------------------------------------


def _objects():
    cfg = paper()
    world = _core.World(cfg)
    task = _core.Task(world, "{}")
    task.reset(world, 1)
    batch = _core.Batch(cfg, 2, 0, "{}")
    dnmpc = _core.Dnmpc(cfg, PAPER_DNMPC)
    return cfg, world, task, batch, dnmpc


# (entry point, call) for a representative set; each call must work when not armed.
ENTRIES = [
    ("Config.from_json", lambda o: _core.Config.from_json(PAPER)),
    ("Config.n_agents", lambda o: o[0].n_agents),
    ("random_scenario", lambda o: _core.random_scenario(2, 0, 3)),
    ("World.__init__", lambda o: _core.World(o[0])),
    ("World.step", lambda o: o[1].step(zeros(o[1]))),
    ("World.reset", lambda o: o[1].reset(4)),
    ("World.local_view", lambda o: o[1].local_view(0)),
    ("World.positions", lambda o: o[1].positions),
    ("Task.observe", lambda o: o[2].observe(o[1])),
    ("Task.step", lambda o: o[2].step(o[1], zeros(o[1]))),
    ("Batch.__init__", lambda o: _core.Batch(o[0], 1, 0, "{}")),
    ("Batch.step", lambda o: o[3].step(np.zeros((2, o[3].n_agents, o[3].n_input)))),
    ("Batch.reset", lambda o: o[3].reset(5, None)),
    ("Batch.episode_metrics", lambda o: o[3].episode_metrics(0)),
    ("Dnmpc.__init__", lambda o: _core.Dnmpc(o[0], PAPER_DNMPC)),
    ("Dnmpc.act", lambda o: o[4].act(o[1])),
    ("Dnmpc.plans", lambda o: o[4].plans()),
    ("Dnmpc.reset", lambda o: o[4].reset(None)),
    ("certify", lambda o: _core.certify(o[0], PAPER_DNMPC)),
    ("controller_settings", lambda o: _core.controller_settings(PAPER_DNMPC)),
    ("kind_names", lambda o: _core.kind_names()),
]


@pytest.mark.parametrize("entry, call", ENTRIES, ids=[e for e, _ in ENTRIES])
def test_a_panic_at_any_entry_point_is_an_internal_error_and_the_object_still_works(entry, call):
    objects = _objects()
    _core._debug_panic_next(entry)
    with pytest.raises(swarmpc.InternalError, match=f"internal error in {re.escape(entry)}: forced panic"):
        call(objects)
    # Disarmed after one panic; the panic struck before the call changed anything.
    call(objects)
    call(objects)


CORE_ENTRIES = [
    ("World.step", lambda o: o[1].step(zeros(o[1])), lambda o: o[1].reset(), lambda o: [o[1]]),
    ("Task.step", lambda o: o[2].step(o[1], zeros(o[1])), lambda o: o[2].reset(o[1], 1), lambda o: [o[1], o[2]]),
    (
        "Batch.step",
        lambda o: o[3].step(np.zeros((2, o[3].n_agents, o[3].n_input))),
        lambda o: o[3].reset(0),
        lambda o: [o[3]],
    ),
    ("Dnmpc.act", lambda o: o[4].act(o[1]), lambda o: o[4].reset(), lambda o: [o[4]]),
]


@pytest.mark.parametrize("entry, call, reset, marked", CORE_ENTRIES, ids=[e[0] for e in CORE_ENTRIES])
def test_a_panic_inside_core_work_marks_the_object_until_it_is_reset(entry, call, reset, marked):
    objects = _objects()
    _core._debug_panic_next(entry, inside_core=True)
    with pytest.raises(swarmpc.InternalError, match="forced panic"):
        call(objects)
    with pytest.raises(swarmpc.StateError, match=f"must be reset first: {re.escape(entry)} failed inside the core"):
        call(objects)
    for obj in marked(objects):
        assert "must be reset" in repr(obj) or not isinstance(obj, _core.World)
    reset(objects)
    call(objects)


def test_a_batch_cut_short_needs_a_full_reset():
    cfg = paper()
    batch = _core.Batch(cfg, 3, 0, "{}")
    actions = np.zeros((3, batch.n_agents, batch.n_input))
    _core._debug_panic_next("Batch.step", inside_core=True)
    with pytest.raises(swarmpc.InternalError):
        batch.step(actions)
    with pytest.raises(swarmpc.StateError):
        batch.reset(1, [0])
    assert batch.num_envs == 3 and batch.obs_dim > 0  # size getters still answer
    batch.reset(1)
    assert batch.step(actions)["obs"].shape[0] == 3


def _run(code: str, **env: str) -> subprocess.CompletedProcess:
    full = {**os.environ, **env}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=full, timeout=120)


FORCED = f"""
import numpy as np, swarmpc
from swarmpc import _core
w = _core.World(_core.Config.from_json(open({str(SCENARIOS / "paper_unicycle.json")!r}).read()))
_core._debug_panic_next("World.step", inside_core=True)
try:
    w.step(np.zeros((w.n_agents, w.n_input)))
except swarmpc.InternalError as e:
    print("caught:", e)
"""


def test_caught_panics_print_nothing_even_with_rust_backtrace():
    r = _run(FORCED, RUST_BACKTRACE="1", SWARMPC_PANIC_TRACE="")
    assert "caught: internal error in World.step: forced panic" in r.stdout
    assert "src/python/guard.rs" in r.stdout, "the exception names where the panic happened"
    assert "panicked" not in r.stderr and "backtrace" not in r.stderr, r.stderr


def test_swarmpc_panic_trace_prints_caught_panics_for_debugging():
    r = _run(FORCED, RUST_BACKTRACE="1", SWARMPC_PANIC_TRACE="1")
    assert "caught:" in r.stdout
    assert "panicked" in r.stderr and "forced panic" in r.stderr


# --- threads ------------------------------------------------------------------------


def grid_config(k: int, substeps: int = 1000) -> dict:
    """k × k unicycles holding their places 1.5 m apart: 1000 substeps of a big world."""
    agents = []
    for i in range(k):
        for j in range(k):
            p = [1.5 * (i - (k - 1) / 2), 1.5 * (j - (k - 1) / 2), 0.0]
            agents.append(
                {
                    "name": f"a{i}_{j}",
                    "radius": 0.5,
                    "sensing_range": 2.0,
                    "detection_range": 3.0,
                    "dynamics": {"model": "unicycle"},
                    "input_bound": 8.0,
                    "initial": p,
                    "goal": p,
                }
            )
    return {
        "name": "grid",
        "workspace": {"center": [0.0, 0.0, 0.0], "radius": 1.5 * k + 2.0},
        "obstacles": [],
        "agents": agents,
        "timing": {"control_period": 0.1, "substeps": substeps},
        "episode": {"duration": 10.0},
    }


def slow_world(k: int = 64, substeps: int = 1000) -> _core.World:
    """A world whose step takes long (k = 64, 4096 agents: about 2 s on one core)."""
    return _core.World(_core.Config.from_json(json.dumps(grid_config(k, substeps))))


def _hammer(fns, seconds: float = 1.5):
    """Run each fn in its own thread in a loop; returns every exception raised."""
    errors: list[BaseException] = []
    stop = time.monotonic() + seconds

    def loop(fn):
        while time.monotonic() < stop:
            try:
                fn()
            except BaseException as e:  # collected for the assertions
                errors.append(e)

    threads = [threading.Thread(target=loop, args=(f,)) for f in fns]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return errors


def _only_busy(errors):
    others = [e for e in errors if not isinstance(e, swarmpc.BusyError)]
    assert others == [], f"unexpected errors: {others[:3]}"
    assert errors, "the threads never met: the test did not exercise concurrent use"
    e = errors[0]
    assert isinstance(e, swarmpc.SwarmpcError) and isinstance(e, RuntimeError)
    assert "another thread" in str(e) and "one per thread" in str(e)


def test_a_world_stepped_from_two_threads_raises_busy_error():
    world = slow_world(k=6, substeps=200)
    a = zeros(world)
    _only_busy(_hammer([lambda: world.step(a), lambda: world.step(a), lambda: world.positions]))
    world.step(a)  # still whole


def test_a_batch_stepped_from_two_threads_raises_busy_error():
    batch = _core.Batch(paper(), 64, 0, "{}")
    a = np.zeros((64, batch.n_agents, batch.n_input))
    _only_busy(_hammer([lambda: batch.step(a), lambda: batch.step(a), lambda: batch.step_counts]))
    batch.step(a)


def test_a_dnmpc_used_from_two_threads_raises_busy_error():
    cfg = paper()
    world = _core.World(cfg)
    dnmpc = _core.Dnmpc(cfg, PAPER_DNMPC)
    _only_busy(_hammer([lambda: dnmpc.act(world), lambda: dnmpc.act(world), lambda: world.step(zeros(world))]))
    dnmpc.act(world)


# --- Ctrl-C -------------------------------------------------------------------------


def _interrupted(call, after: float = 0.3) -> float:
    """Seconds from a simulated Ctrl-C (sent `after` s into `call`) to KeyboardInterrupt."""
    import _thread

    sent: list[float] = []

    def fire():
        time.sleep(after)
        sent.append(time.monotonic())
        _thread.interrupt_main()

    t = threading.Thread(target=fire)
    t.start()
    try:
        try:
            call()
        except KeyboardInterrupt:
            return time.monotonic() - sent[0]
        except Exception as e:  # reported below, once the interrupt is taken
            ended: BaseException | None = e
        else:
            ended = None
        try:  # the call ended first: take the interrupt here, then fail
            while True:
                time.sleep(0.01)
        except KeyboardInterrupt:
            pass
        pytest.fail(f"the call ended before the interrupt (with {ended!r}): it is too short to test")
    finally:
        t.join()


def test_ctrl_c_stops_a_long_world_step_and_the_world_must_be_reset():
    world = slow_world()
    a = zeros(world)
    dt = _interrupted(lambda: world.step(a))
    assert dt < 1.0
    # Interrupted inside the native call (not between calls): the world says so.
    with pytest.raises(swarmpc.StateError, match=r"World\.step was interrupted"):
        world.step(a)
    world.reset()
    assert world.step_count == 0


def test_ctrl_c_stops_a_long_batch_step():
    cfg = json.loads(PAPER)
    cfg["timing"]["substeps"] = 1000
    # ≈ 1.5 s a step on a quiet 2-core machine: well past the interrupt at 0.3 s.
    batch = _core.Batch(_core.Config.from_json(json.dumps(cfg)), 4096, 0, "{}")
    a = np.zeros((4096, batch.n_agents, batch.n_input))
    assert _interrupted(lambda: batch.step(a)) < 1.0
    with pytest.raises(swarmpc.StateError, match=r"Batch\.step was interrupted"):
        batch.step(a)
    batch.reset(0)
    batch.step(a)


def test_ctrl_c_stops_a_long_closed_loop_run():
    assert _interrupted(lambda: _core.run_dnmpc(paper(), PAPER_DNMPC, 100_000)) < 1.0


def test_ctrl_c_stops_a_long_dnmpc_act():
    cfg = json.loads(PAPER_DNMPC)
    cfg["prediction_horizon"] = 6.0  # 60 stages, 50 SCP iterations that never converge: seconds
    cfg["solver"].update(max_iterations=50, tolerance=1e-300, predicted_tolerance=1e-300, min_trust_region=1e-300)
    world = _core.World(paper())
    dnmpc = _core.Dnmpc(paper(), json.dumps(cfg))
    assert _interrupted(lambda: dnmpc.act(world)) < 1.0
    with pytest.raises(swarmpc.StateError, match=r"Dnmpc\.act was interrupted"):
        dnmpc.act(world)
    dnmpc.reset()
    assert dnmpc.plans() == [None] * world.n_agents


def test_ctrl_c_stops_a_long_certificate():
    ctrl = json.loads((CONTROLLERS / "rigid_body_dnmpc.json").read_text(encoding="utf-8"))
    ctrl["theory"]["samples"] = 10**6  # the L_g estimate's samples: about a minute
    cfg = _core.Config.from_json(json.dumps(rigid_config()))
    assert _interrupted(lambda: _core.certify(cfg, json.dumps(ctrl))) < 1.0


def test_ctrl_c_stops_a_hopeless_scenario_search():
    # The most tries allowed, on a draw costly enough to outlast the interrupt (≈ 4 s).
    ranges = json.dumps({"workspace_radius": 3.0, "obstacle_radius": [2.5, 2.9], "max_tries": 100_000})
    assert _interrupted(lambda: _core.random_scenario(50, 50, 0, ranges)) < 1.0


# --- transactional auto-reset -------------------------------------------------------

# Ranges that the generator meets for some seeds and not others (one try per seed).
TIGHT = {"randomize": {"n_obstacles": 2, "ranges": {"workspace_radius": 3.4, "max_tries": 1}}, "max_cycles": 2}


def _batch_whose_next_episode_fails(num_envs: int = 3):
    """A batch built fine whose first automatic reset meets a generator failure."""
    cfg = _core.Config.from_json(json.dumps(unicycle_config()))
    for seed in range(400):
        try:
            batch = _core.Batch(cfg, num_envs, seed, json.dumps(TIGHT))
        except swarmpc.ConfigError:
            continue
        a = np.zeros((num_envs, batch.n_agents, batch.n_input))
        try:
            # Each env's next scenario is generated when its episode starts; a failure
            # refuses every step until that env is reset with another seed.
            for _ in range(3):
                batch.step(a)
        except swarmpc.ConfigError as e:
            return batch, a, seed, e
    pytest.fail("no seed below 400 gives a failing next episode: the ranges are not tight")


def _snapshot(batch):
    return (
        batch.step_counts,
        [batch.positions(b).tolist() for b in range(batch.num_envs)],
        [json.dumps(batch.episode_metrics(b), default=str) for b in range(batch.num_envs)],
        batch.final_observation.tolist(),
    )


def test_a_failed_automatic_reset_refuses_the_whole_step_and_changes_no_env():
    batch, a, _, err = _batch_whose_next_episode_fails()
    msg = str(err)
    assert "no scenario for its next episode" in msg and "no env was stepped" in msg
    assert err.issues and err.issues[0][0] == "ranges"
    env = int(msg.split("env ")[1].split(":")[0])
    before = _snapshot(batch)
    assert len(set(before[0])) == 1  # the refused step moved no env
    with pytest.raises(swarmpc.ConfigError):
        batch.step(a)
    assert _snapshot(batch) == before
    # Resetting the failing env with other seeds makes the batch usable again.
    for other in range(1000, 1400):
        try:
            batch.reset(other, [env])
        except swarmpc.ConfigError:
            continue
        try:
            out = batch.step(a)
        except swarmpc.ConfigError:
            continue
        assert out["obs"].shape[0] == batch.num_envs
        return
    pytest.fail("no seed made the failing env usable again")


def test_a_reset_that_cannot_generate_changes_no_env():
    cfg = _core.Config.from_json(json.dumps(unicycle_config()))
    settings = json.dumps(TIGHT)
    batch = None
    for seed in range(400):
        try:
            batch = _core.Batch(cfg, 2, seed, settings)
            break
        except swarmpc.ConfigError:
            continue
    assert batch is not None
    failed = 0
    for s in range(400):
        before = _snapshot(batch)
        configs = [batch.config(b).to_json() for b in range(2)]
        try:
            batch.reset(10_000 + 2 * s, [0, 1])
        except swarmpc.ConfigError as e:
            assert "env " in str(e) and "episode seed" in str(e)
            assert _snapshot(batch) == before
            assert [batch.config(b).to_json() for b in range(2)] == configs
            failed += 1
            break
    assert failed > 0, "every reset succeeded: nothing was tested"


def test_a_failed_single_env_reset_leaves_task_and_world_unchanged():
    cfg = _core.Config.from_json(json.dumps(unicycle_config()))
    world = _core.World(cfg)
    task = _core.Task(world, json.dumps(TIGHT))
    for seed in range(400):
        try:
            task.reset(world, seed)
            task.reset(world)  # the sequence's next episode
        except swarmpc.ConfigError:
            break
    else:
        pytest.fail("no failing seed")
    pos, config = world.positions.tolist(), world.config.to_json()
    # A failed reset does not advance the seed sequence: the same episode fails again
    # (were it advanced, the next seeds would succeed about every other time).
    for _ in range(4):
        with pytest.raises(swarmpc.ConfigError, match="no valid scenario"):
            task.reset(world)
        assert world.positions.tolist() == pos and world.config.to_json() == config
    task.step(world, zeros(world))  # the running episode goes on


def test_vector_env_reports_the_failed_automatic_reset_as_config_error():
    for seed in range(400):
        try:
            env = VectorEnv(unicycle_config(), num_envs=2, seed=seed, **_tight_kwargs())
        except swarmpc.ConfigError:
            continue
        a = np.zeros((2, env.n_agents, env.n_input))
        try:
            for _ in range(3):
                counts = env.batch.step_counts
                env.step(a)
        except swarmpc.ConfigError as e:
            assert "no env was stepped" in str(e)
            assert env.batch.step_counts == counts
            return
    pytest.fail("no failing seed")


def _tight_kwargs():
    rz = TIGHT["randomize"]
    return {
        "randomize": True,
        "randomize_obstacles": rz["n_obstacles"],
        "randomize_ranges": rz["ranges"],
        "max_cycles": 2,
    }


# --- integers and actions -----------------------------------------------------------


@pytest.mark.parametrize("bad", [-1, 2**64])
def test_out_of_range_seeds_are_config_errors_stating_the_range(bad):
    cfg = paper()
    world = _core.World(cfg)
    task = _core.Task(world, "{}")
    batch = _core.Batch(cfg, 1, 0, "{}")
    dnmpc = _core.Dnmpc(cfg, PAPER_DNMPC)
    calls = [
        lambda: world.reset(bad),
        lambda: task.reset(world, bad),
        lambda: batch.reset(bad),
        lambda: _core.Batch(cfg, 1, bad, "{}"),
        lambda: dnmpc.reset(bad),
        lambda: _core.random_scenario(2, 0, bad),
        lambda: _core.run_dnmpc(cfg, PAPER_DNMPC, 1, bad),
        lambda: _core.RunRecorder(world, None, "p", None, bad),
    ]
    for call in calls:
        with pytest.raises(swarmpc.ConfigError, match=r"0 \.\.= 2\*\*64 - 1") as info:
            call()
        assert isinstance(info.value, ValueError) and info.value.issues[0][0] == "seed"
    world.step(zeros(world))  # nothing was changed


def test_out_of_range_counts_and_indices_are_typed_errors_stating_the_range():
    cfg = paper()
    world = _core.World(cfg)
    batch = _core.Batch(cfg, 2, 0, "{}")
    with pytest.raises(swarmpc.ConfigError, match="num_envs"):
        _core.Batch(cfg, -1, 0, "{}")
    with pytest.raises(swarmpc.ConfigError, match="n_agents"):
        _core.random_scenario(-3, 0, 0)
    with pytest.raises(swarmpc.ConfigError, match="n_obstacles"):
        _core.random_scenario(2, -1, 0)
    with pytest.raises(swarmpc.ConfigError, match="steps"):
        _core.run_dnmpc(cfg, PAPER_DNMPC, -5)
    with pytest.raises(swarmpc.ConfigError, match=r"indices.*-1 out of range 0\.\.2"):
        batch.reset(None, [-1])
    for call in [
        lambda: world.local_view(-1),
        lambda: world.sensed_points(2**70),
        lambda: batch.positions(-1),
        lambda: batch.final_metrics(-2),
        lambda: batch.episode_metrics(5),
    ]:
        with pytest.raises(IndexError, match="out of range"):
            call()
    with pytest.raises(TypeError):
        world.reset("7")


@pytest.mark.parametrize("bad", ["abc", b"ab", {"a": 1}, object(), [["x"]]])
def test_vector_env_step_with_non_numeric_actions_is_an_action_error(bad):
    env = VectorEnv(Path(SCENARIOS / "paper_unicycle.json"), num_envs=2, seed=0)
    before = env.batch.step_counts
    with pytest.raises(swarmpc.ActionError):
        env.step(bad)
    assert env.batch.step_counts == before
