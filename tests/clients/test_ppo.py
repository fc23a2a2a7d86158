"""The learned baselines (baselines.ppo, baselines.sac): the observation a loaded policy
rebuilds from a world equals the training env's, a tiny training run writes a checkpoint and
TensorBoard scalars of every safety kind, loaded policies act deterministically, the same
seed trains the same weights, and a missing `rl` extra is named.

Runs in a venv with the `rl` extra (stable-baselines3, torch, tensorboard); the repository
root must be importable (it is put on sys.path here).
"""

from __future__ import annotations

import glob
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from swarmpc import _core  # noqa: E402
from swarmpc.config import load_config  # noqa: E402
from swarmpc.policies import learned as sb3_policy  # noqa: E402

from baselines import sb3_common  # noqa: E402
from baselines.ppo import load_policy  # noqa: E402

SCENARIOS = ["paper_unicycle", "rigid3d_swap4"]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_observer_rebuilds_the_training_observation(scenario: str) -> None:
    """WorldObserver (a world stepped by someone else) gives the Task's observation, bit for bit, along a
    random episode, last inputs and the unicycles' finite-difference velocities included."""
    cfg = load_config(sb3_common.resolve_scenario(scenario))
    settings = json.dumps(sb3_common.observation_settings(cfg, {}))
    world = _core.World(cfg)
    task = _core.Task(world, settings)
    obs = task.reset(world, 3)
    observer = sb3_policy.WorldObserver(world, settings)
    rng = np.random.default_rng(0)
    high = np.asarray(cfg.input_bounds)[:, None] * np.ones((cfg.n_agents, cfg.n_input))
    for _ in range(40):
        np.testing.assert_array_equal(observer.observe(), obs)
        a = rng.uniform(-1.5 * high, 1.5 * high)  # some beyond ‖u‖ ≤ ū: projected
        observer.record(a)
        obs = task.step(world, a)["obs"]
    assert np.abs(obs).max() > 0


def test_missing_extra_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    with pytest.raises(ImportError, match=r"swarmpc\[rl\]"):
        sb3_policy.require_sb3()
    assert sb3_common.main("ppo", ["evaluate", "--checkpoint", str(ROOT)]) == 2


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A PPO checkpoint from 2000 steps on the paper scenario, via the CLI."""
    out = tmp_path_factory.mktemp("ppo") / "tiny"
    args = ["train", "--config", "paper_unicycle", "--steps", "2000", "--seed", "1", "--out", str(out)]
    args += ["--eval-episodes", "1", "--set", "num_worlds=4", "--set", "ppo.n_steps=100", "--set", "ppo.batch_size=200"]
    assert sb3_common.main("ppo", args) == 0
    return out


def test_loaded_policy_acts_deterministically_on_both_inputs(tiny_checkpoint: Path) -> None:
    """Same observation → same action; the world's states (run_policy's input) give the
    same actions as the task observations along an episode."""
    folder = tiny_checkpoint
    card = json.loads((folder / "card.json").read_text())
    policy = sb3_policy.load_policy(folder)
    cfg = load_config(sb3_common.resolve_scenario(card["scenario"]))
    world = _core.World(cfg)
    task = _core.Task(world, sb3_common.evaluation_settings(card["observation_settings"]))
    obs = task.reset(world, 0)
    policy.reset(world, 0)
    twin = sb3_policy.load_policy(folder)
    twin.reset(world, 0)
    moved = 0.0
    for _ in range(25):
        a = policy.act(obs)
        b = twin.act(world.states)
        np.testing.assert_array_equal(a, b)
        assert a.shape == (cfg.n_agents, cfg.n_input) and a.dtype == np.float64
        moved += float(np.abs(a).sum())
        obs = task.step(world, a)["obs"]
    assert moved > 0
    fixed = np.asarray(obs)
    first = policy.model.predict(policy.normalize(fixed), deterministic=True)[0]
    again = policy.model.predict(policy.normalize(fixed), deterministic=True)[0]
    np.testing.assert_array_equal(first, again)


def test_tiny_training_run_writes_checkpoint_and_safety_scalars(tiny_checkpoint: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = tiny_checkpoint
    for name in ("model.zip", "normalization.json", "card.json", "card.md"):
        assert (out / name).is_file(), name
    card = json.loads((out / "card.json").read_text())
    assert card["steps"] >= 2000 and card["seed"] == 1 and card["num_worlds"] == 4
    assert set(card["evaluation"]["policies"]) == {"ppo", "zero", "random"}
    events = glob.glob(str(out / "tb" / "*" / "events.out.tfevents.*"))
    assert events
    acc = EventAccumulator(events[0])
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    expected = {"episode/return", "episode/success_rate"}
    for kind in _core.Task.kinds():
        expected |= {f"safety/{kind}/hard_violating_substeps", f"safety/{kind}/hard_violation_time"}
    assert expected <= tags, expected - tags
    assert "safety/obstacle/min_margin" in tags and "safety/collision/contact_substeps" in tags
    policy = load_policy(out)
    assert policy.obs_dim == len(json.loads((out / "normalization.json").read_text())["mean"])


def test_same_seed_trains_the_same_weights(tmp_path: Path) -> None:
    """Same machine, same seed: bit-identical parameters (torch on one thread)."""
    weights = []
    for run in ("a", "b"):
        out = tmp_path / run
        sb3_common.train(
            "ppo",
            "paper_unicycle",
            800,
            5,
            out,
            eval_episodes=0,
            overrides=["num_worlds=2", "ppo.n_steps=100", "ppo.batch_size=100"],
        )
        params = load_policy(out).model.policy.state_dict()
        weights.append({k: v.numpy().copy() for k, v in params.items()})
    assert weights[0].keys() == weights[1].keys()
    for k in weights[0]:
        np.testing.assert_array_equal(weights[0][k], weights[1][k], err_msg=k)


def test_sac_tiny_run_and_loader(tmp_path: Path) -> None:
    out = tmp_path / "sac"
    sb3_common.train(
        "sac", "paper_unicycle", 600, 2, out, eval_episodes=0, overrides=["num_worlds=2", "sac.learning_starts=200"]
    )
    policy = sb3_policy.load_policy(out)
    assert policy.algo == "sac"
    with pytest.raises(ValueError, match="sac"):
        load_policy(out)  # the PPO loader refuses a SAC checkpoint
    cfg = load_config(sb3_common.resolve_scenario("paper_unicycle"))
    world = _core.World(cfg)
    world.reset(0)
    policy.reset(world, 0)
    a = policy.act(world.states)
    assert a.shape == (3, 2) and np.all(np.abs(a) <= np.asarray(cfg.input_bounds)[:, None] + 1e-12)


def test_checkpoint_set_picks_the_checkpoint_of_the_world(tiny_checkpoint: Path, tmp_path: Path) -> None:
    """`ppo:DIR` over a folder of checkpoints: the scenario's own checkpoint, else one of the
    world's model; a world no checkpoint fits is refused with what the folder holds."""
    import shutil

    from swarmpc.policies import make_policy

    root = tmp_path / "set"
    shutil.copytree(tiny_checkpoint, root / "a_paper")
    sb3_common.train(
        "ppo",
        "rigid3d_swap4",
        400,
        3,
        root / "b_swap4",
        eval_episodes=0,
        overrides=["num_worlds=1", "ppo.n_steps=100", "ppo.batch_size=100"],
    )
    policy = make_policy(f"ppo:{root}")
    assert isinstance(policy, sb3_policy.CheckpointSet)
    for scenario, chosen in (
        ("paper_unicycle", "a_paper"),
        ("rigid3d_swap4", "b_swap4"),
        ("rigid3d_gravity_ring8", "b_swap4"),
    ):
        world = _core.World(load_config(sb3_common.resolve_scenario(scenario)))
        world.reset(0)
        policy.reset(world, 0)
        assert Path(policy.diagnostics()["checkpoint"]).name == chosen
        direct = sb3_policy.load_policy(root / chosen)
        direct.reset(world, 0)
        np.testing.assert_array_equal(policy.act(world.states), direct.act(world.states))
    shutil.rmtree(root / "b_swap4")
    world = _core.World(load_config(sb3_common.resolve_scenario("rigid3d_swap4")))
    world.reset(0)
    with pytest.raises(ValueError, match=r"no ppo checkpoint .* fits rigid3d_swap4 \(rigid_body\); it holds a_paper"):
        make_policy(f"ppo:{root}").reset(world, 0)
    with pytest.raises(FileNotFoundError, match="no sac checkpoint"):
        make_policy(f"sac:{root}")


@pytest.mark.parametrize(
    ("checkpoint", "min_noisy"),
    # measured with 20 seeds: 13/20 and 20/20 (bench/RESULTS.md, "Learned baselines")
    [("ppo_paper_unicycle", 4), ("ppo_rigid3d_swap4", 8)],
)
def test_shipped_checkpoint_beats_zero_and_random(checkpoint: str, min_noisy: int) -> None:
    """Each shipped PPO checkpoint solves its scenario as given and most of 10 seeded start
    perturbations (0.1 m, 0.05 rad), where `zero` and `random` solve none."""
    folder = ROOT / "baselines" / "checkpoints" / checkpoint
    nominal = sb3_common.evaluate_checkpoint(folder, None, 1, 0, ["zero", "random"])["policies"]
    assert nominal["ppo"]["successes"] == 1
    noisy = sb3_common.evaluate_checkpoint(folder, None, 10, 0, ["zero", "random"], (0.1, 0.05))["policies"]
    assert noisy["ppo"]["successes"] >= min_noisy, noisy["ppo"]
    assert noisy["zero"]["successes"] == 0 and noisy["random"]["successes"] == 0
