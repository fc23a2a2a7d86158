"""The evaluation harness (swarmpc.evaluation, `swarmpc evaluate`): identical starts for
every policy, resumability, aggregation against hand-computed values, suite validation,
and the command end to end on the smoke suite."""

from __future__ import annotations

import copy
import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest
import swarmpc
from conftest import REPO
from swarmpc import ConfigError
from swarmpc.cli import main
from swarmpc.evaluation import aggregate, bootstrap_ci, build_instance, evaluate, load_suite
from swarmpc.evaluation.aggregate import ALL
from swarmpc.evaluation.report import cell
from swarmpc.policies import POLICIES

SMOKE = REPO / "configs" / "suites" / "smoke.json"


def tiny_suite(steps: int = 8) -> dict:
    """Two scenarios whose instances change with the seed: the paper scenario with shifted
    starts and a random phase, and a generated one with an obstacle on a path."""
    return {
        "name": "tiny",
        "episode": {"steps": steps},
        "scenarios": [
            {
                "id": "paper_shift",
                "file": "paper_unicycle",
                "perturb": {"start_shift": 0.2, "initial_heading": 0.2, "disturbance_phase": "random"},
            },
            {
                "id": "gen",
                "generate": {
                    "model": "unicycle",
                    "agents": 3,
                    "obstacles_on_paths": 1,
                    "ranges": {"workspace_radius": 6.0},
                },
            },
        ],
    }


@pytest.fixture
def hold_policy(monkeypatch):
    """The test policy of evaluate_policies.py, registered for this test only."""
    import evaluate_policies

    monkeypatch.setitem(POLICIES, evaluate_policies.NAME, evaluate_policies.HoldPolicy)
    return evaluate_policies.NAME


def strip_timing(record: dict) -> dict:
    r = copy.deepcopy(record)
    r.pop("timing")
    return r


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


# -- identical starts ------------------------------------------------------------------


def test_every_policy_starts_from_the_identical_state_of_its_scenario_and_seed(tmp_path, hold_policy):
    res = evaluate(
        tiny_suite(), ["zero", "goal_pd", hold_policy], seeds=2, out=tmp_path, workers=1, progress=False, figures=False
    )
    assert res.ran == 2 * 3 * 2 and len(res.records) == 12
    by_start: dict = {}
    for r in res.records:
        inst = r["instance"]
        by_start.setdefault((r["scenario"], r["seed"]), set()).add(
            (inst["config_sha256"], inst["initial_state_sha256"], inst["world_seed"])
        )
    assert all(len(v) == 1 for v in by_start.values()), by_start
    # The instances do change with the seed (the perturbations and the generator draw).
    for sid in ("paper_shift", "gen"):
        assert by_start[(sid, 0)] != by_start[(sid, 1)]
    # The hashes are the actual start: rebuilding the instance gives the same scenario
    # and the world's initial states hash to the recorded value.
    import hashlib

    suite = load_suite(tiny_suite())
    inst = build_instance(suite.scenario("gen"), 1)
    world = swarmpc.World(inst.config)
    world.reset(inst.world_seed)
    (cfg_hash, state_hash, wseed) = next(iter(by_start[("gen", 1)]))
    assert inst.config_sha256 == cfg_hash and inst.world_seed == wseed
    assert hashlib.sha256(np.ascontiguousarray(world.states).tobytes()).hexdigest()[:16] == state_hash
    # The registered policy's diagnostics() lands in the record.
    hold = [r for r in res.records if r["policy"] == hold_policy]
    assert all(r["diagnostics"]["policy"] == {"acts": 8} for r in hold)


def test_the_instance_is_a_function_of_scenario_and_seed_only():
    suite = load_suite(tiny_suite())
    for entry in suite.scenarios:
        a, b = build_instance(entry, 3), build_instance(entry, 3)
        assert a == b
        assert build_instance(entry, 4).config_json != a.config_json


def test_obstacles_on_paths_lie_on_a_start_to_goal_segment():
    suite = load_suite(tiny_suite())
    cfg = build_instance(suite.scenario("gen"), 0).config
    starts, goals = np.asarray(cfg.initial_states)[:, :2], np.asarray(cfg.goals)[:, :2]
    centre = np.asarray(cfg.obstacles).reshape(-1, 4)[-1, :2]
    # Distance of the placed obstacle's centre to the nearest agent's segment is ~0.
    d = []
    for s, g in zip(starts, goals):
        t = np.clip(np.dot(centre - s, g - s) / np.dot(g - s, g - s), 0, 1)
        d.append(np.linalg.norm(s + t * (g - s) - centre))
    assert min(d) < 1e-9


def test_disturbance_bound_in_multiples_of_the_certified_bound():
    doc = {
        "name": "w",
        "scenarios": [
            {"id": "w2", "file": "paper_unicycle", "perturb": {"disturbance_bound": {"certified": 2.0}}},
        ],
    }
    suite = load_suite(doc)
    entry = suite.scenarios[0]
    cert = swarmpc.certify(str(REPO / "configs" / "scenarios" / "paper_unicycle.json"), "paper")
    w_cert = min(a["largest_admissible_disturbance"] for a in cert["agents"])
    assert entry.certified_bound == pytest.approx(w_cert)
    assert build_instance(entry, 0).config.disturbance_bound == pytest.approx(2.0 * w_cert)


# -- resumability ----------------------------------------------------------------------


def test_a_rerun_runs_only_the_missing_episodes_and_tolerates_a_partial_line(tmp_path):
    kwargs = dict(seeds=2, out=tmp_path, workers=1, progress=False, figures=False)
    first = evaluate(tiny_suite(), ["zero", "goal_pd"], **kwargs)
    assert (first.ran, first.skipped) == (8, 0)
    path = tmp_path / "episodes.jsonl"
    lines = path.read_text().splitlines()
    # An interrupted sweep: 3 records missing and the last write cut short.
    path.write_text("\n".join(lines[:5]) + "\n" + lines[5][: len(lines[5]) // 2])
    second = evaluate(tiny_suite(), ["zero", "goal_pd"], **kwargs)
    assert (second.ran, second.skipped) == (3, 5)
    after = read_jsonl(path)
    assert len(after) == 8
    key = lambda r: (r["scenario"], r["policy"], r["seed"])  # noqa: E731
    assert sorted(map(key, after)) == sorted(map(key, first.records))
    # Rerun episodes are the same episodes (only timing differs).
    assert {key(r): strip_timing(r) for r in after} == {key(r): strip_timing(r) for r in first.records}
    third = evaluate(tiny_suite(), ["zero", "goal_pd"], **kwargs)
    assert (third.ran, third.skipped) == (0, 8)


def test_results_of_a_changed_suite_are_not_mixed_in(tmp_path):
    kwargs = dict(seeds=1, out=tmp_path, workers=1, progress=False, figures=False)
    evaluate(tiny_suite(), ["zero"], **kwargs)
    changed = tiny_suite(steps=9)
    with pytest.raises(ConfigError) as e:
        evaluate(changed, ["zero"], **kwargs)
    assert e.value.issues[0][0] == "out"
    res = evaluate(changed, ["zero"], overwrite=True, **kwargs)
    assert res.ran == 2 and all(r["instance"]["steps"] == 9 for r in read_jsonl(tmp_path / "episodes.jsonl"))


def test_spawned_workers_give_the_records_of_the_in_process_run(tmp_path, hold_policy):
    local = evaluate(
        tiny_suite(), ["goal_pd", hold_policy], seeds=1, out=tmp_path / "a", workers=1, progress=False, figures=False
    )
    spawned = evaluate(
        tiny_suite(),
        ["goal_pd", hold_policy],
        seeds=1,
        out=tmp_path / "b",
        workers=2,
        imports=["evaluate_policies"],
        progress=False,
        figures=False,
    )
    assert spawned.ran == 4
    assert [strip_timing(r) for r in local.records] == [strip_timing(r) for r in spawned.records]


def test_spawned_workers_pin_math_thread_pools_unless_the_caller_chose(monkeypatch):
    from swarmpc.evaluation.backends import THREAD_VARIABLES, _one_thread_per_worker

    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    env["MKL_NUM_THREADS"] = "3"
    monkeypatch.setattr(os, "environ", env)
    _one_thread_per_worker()
    assert os.environ["OMP_NUM_THREADS"] == "1" and os.environ["OPENBLAS_NUM_THREADS"] == "1"
    assert os.environ["MKL_NUM_THREADS"] == "3"


# -- aggregation -----------------------------------------------------------------------


def test_bootstrap_interval_against_the_exact_bootstrap_distribution():
    # [0, 1]: resampled means are 0, 1/2, 1 with probabilities 1/4, 1/2, 1/4, so the
    # 2.5 % and 97.5 % quantiles are 0 and 1.
    assert bootstrap_ci([0.0, 1.0], seed=7) == (0.5, 0.0, 1.0)
    # [0, 0, 0, 1]: the mean is k/4 with k ~ Binomial(4, 1/4): P(k = 0) = 81/256 > 2.5 %,
    # P(k >= 3) = 13/256 > 2.5 % > P(k = 4) = 1/256, so the interval is [0, 3/4].
    assert bootstrap_ci([0.0, 0.0, 0.0, 1.0], seed=7) == (0.25, 0.0, 0.75)
    # A constant sample has a point interval; one value too.
    assert bootstrap_ci([2.0, 2.0, 2.0], seed=1) == (2.0, 2.0, 2.0)
    assert bootstrap_ci([3.5], seed=1) == (3.5, 3.5, 3.5)
    # Seeded: the same seed gives the same interval.
    x = [0.3, 1.2, 0.7, 2.5, 0.1, 0.9]
    assert bootstrap_ci(x, seed=11) == bootstrap_ci(x, seed=11)
    m, lo, hi = bootstrap_ci(x, seed=11)
    assert m == pytest.approx(np.mean(x)) and lo < m < hi


def _record(scenario, policy, seed, success, ttg, coll_time, obst_time, coll_min, act):
    return {
        "scenario": scenario,
        "policy": policy,
        "seed": seed,
        "metrics": {
            "success": success,
            "time_to_goal": ttg,
            "hard_violation_time": coll_time + obst_time,
            "collision.hard_violation_time": coll_time,
            "collision.hard_violating_substeps": round(coll_time / 0.01),
            "collision.min_margin": coll_min,
            "obstacle.hard_violation_time": obst_time,
            "obstacle.hard_violating_substeps": round(obst_time / 0.01),
            "obstacle.min_margin": 0.5,
            "singularity.min_margin": None,
            "contacts": 2,
            "control_effort": 1.0,
            "deadlock": False,
        },
        "timing": {"act_mean_s": act, "act_p90_s": act},
    }


def test_aggregation_against_hand_computed_values():
    recs = [
        _record("s1", "a", 0, True, 2.0, 0.0, 0.1, 0.2, 0.001),
        _record("s1", "a", 1, True, 4.0, 0.2, 0.0, -0.1, 0.003),
        _record("s1", "a", 2, False, None, 0.4, 0.3, -0.3, 0.002),
        _record("s2", "a", 0, False, None, 0.0, 0.0, 0.4, 0.002),
        _record("s1", "b", 0, True, 1.0, 0.0, 0.0, 0.6, 0.010),
    ]
    rows = aggregate(recs, ["s1", "s2"], ["a", "b"])
    get = {(r.scenario, r.policy, r.metric.key): r for r in rows}
    assert get[("s1", "a", "success")].mean == pytest.approx(2 / 3)
    assert get[("s1", "a", "success")].n == 3
    assert get[(ALL, "a", "success")].mean == pytest.approx(2 / 4)
    # Time to goal: successful episodes only.
    ttg = get[("s1", "a", "time_to_goal")]
    assert (ttg.n, ttg.mean) == (2, pytest.approx(3.0))
    assert (ttg.low, ttg.high) == (pytest.approx(2.0), pytest.approx(4.0))
    # Per-kind sums: the all-kinds time is the mean of the per-episode sums.
    assert get[("s1", "a", "hard_violation_time")].mean == pytest.approx((0.1 + 0.2 + 0.7) / 3)
    assert get[("s1", "a", "collision.hard_violation_time")].mean == pytest.approx(0.2)
    assert get[("s1", "a", "obstacle.hard_violation_time")].mean == pytest.approx(0.4 / 3)
    assert get[("s1", "a", "collision.hard_violating_substeps")].mean == pytest.approx(20.0)
    assert get[("s1", "a", "collision.min_margin")].mean == pytest.approx(-0.2 / 3)
    # Compute per step in ms.
    assert get[("s1", "a", "act_mean")].mean == pytest.approx(2.0)
    # A kind no record evaluates has no rows; a policy without episodes has empty cells.
    assert not any(r.metric.kind == "singularity" for r in rows)
    assert get[("s2", "b", "success")].n == 0 and cell(get[("s2", "b", "success")]) == "–"
    # Deterministic: the same records in another order give the same rows.
    assert aggregate(list(reversed(recs)), ["s1", "s2"], ["a", "b"]) == rows


def test_episode_metrics_per_kind_in_the_record_sum_the_world_metrics(tmp_path):
    # goal_pd drives the paper's agents straight into the obstacles between them.
    doc = {"name": "hit", "episode": {"steps": 40}, "scenarios": [{"id": "paper", "file": "paper_unicycle"}]}
    res = evaluate(doc, ["goal_pd"], seeds=1, out=tmp_path, workers=1, progress=False, figures=False)
    (r,) = res.records
    m, agents = r["metrics"], r["episode_metrics"]["agents"]
    assert m["hard_violation_time"] > 0
    kinds = swarmpc._core.kind_names()
    assert m["hard_violation_time"] == pytest.approx(sum(m[f"{k}.hard_violation_time"] for k in kinds))
    for k in kinds:
        per_agent = sum(a["margins"][k]["hard"]["violation_time"] for a in agents)
        assert m[f"{k}.hard_violation_time"] == pytest.approx(per_agent)
        mins = [a["margins"][k]["min"] for a in agents if a["margins"][k]["min"] is not None]
        assert m[f"{k}.min_margin"] == (min(mins) if mins else None)
    assert m["contacts"] == sum(r["episode_metrics"]["contact_counts"].values())
    assert m["success"] is False and m["time_to_goal"] is None


def test_stall_metrics_of_the_world_reach_the_record(tmp_path):
    # The zero policy leaves every paper agent at its start (no disturbance), 12 m from
    # its goal: after the 2 s window all three are stalled and the episode ends in deadlock.
    still = {"id": "paper", "file": "paper_unicycle", "perturb": {"disturbance_bound": 0.0}}
    doc = {"name": "still", "episode": {"steps": 30}, "scenarios": [still]}
    res = evaluate(doc, ["zero"], seeds=1, out=tmp_path, workers=1, progress=False, figures=False)
    (r,) = res.records
    m, agents = r["metrics"], r["episode_metrics"]["agents"]
    assert (m["stalled_agents"], m["deadlock"]) == (3, True)
    assert all(a["stalled"] for a in agents)
    # stalled from t = 2.0 s (step 20) to 3.0 s: 11 control steps each
    assert m["stall_time"] == pytest.approx(3 * 1.1)
    assert [a["first_stall_time"] for a in agents] == [pytest.approx(2.0)] * 3


# -- suite validation ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("edit", "path"),
    [
        (lambda d: d.update(scenarios=[]), "scenarios"),
        (lambda d: d.pop("name"), "name"),
        (lambda d: d.update(colour=1), "colour"),
        (lambda d: d["scenarios"][0].pop("id"), "scenarios[0].id"),
        (lambda d: d["scenarios"][1].update(id="paper_shift"), "scenarios[1].id"),
        (lambda d: d["scenarios"][0].update(generate={"agents": 3}), "scenarios[0]"),
        (lambda d: d["scenarios"][0].update(file="no_such_scenario"), "scenarios[0].file"),
        (lambda d: d["scenarios"][0]["perturb"].update(start_shift=-1), "scenarios[0].perturb.start_shift"),
        (lambda d: d["scenarios"][0]["perturb"].update(wobble=1), "scenarios[0].perturb.wobble"),
        (
            lambda d: d["scenarios"][0]["perturb"].update(obstacle_radius_scale=[2, 1]),
            "scenarios[0].perturb.obstacle_radius_scale",
        ),
        (lambda d: d["scenarios"][1]["generate"].update(agents=1), "scenarios[1].generate.agents"),
        (lambda d: d["scenarios"][1]["generate"]["ranges"].update(radius=2), "scenarios[1].generate.ranges.radius"),
        (lambda d: d["scenarios"][1]["generate"].update(model="boat"), "scenarios[1].generate.model"),
        (lambda d: d.update(episode={"steps": 0}), "episode.steps"),
        (lambda d: d.update(episode={"steps": 3, "duration": 1.0}), "episode"),
        (lambda d: d.update(example="nope"), "example"),
        (lambda d: d["scenarios"][0].update(controller="no_such_controller"), "scenarios[0].controller"),
        (
            lambda d: d["scenarios"][0].update(controller={"base": "paper", "patch": {"flow": {"mode": "sideways"}}}),
            "scenarios[0].controller",
        ),
    ],
)
def test_suite_validation_names_the_field(edit, path):
    doc = tiny_suite()
    edit(doc)
    with pytest.raises(ConfigError) as e:
        load_suite(doc)
    assert any(p == path or p.startswith(path + ".") for p, _ in e.value.issues), e.value.issues


def test_a_patched_controller_is_the_base_document_with_the_merge_patch_applied():
    doc = tiny_suite()
    doc["scenarios"][1]["controller"] = {"base": "paper", "patch": {"flow": {"order": None}, "name": "p2"}}
    entry = load_suite(doc).scenario("gen")
    base = json.loads((REPO / "configs" / "controllers" / "paper_dnmpc.json").read_text())
    assert base["flow"]["order"] == [2, 0, 1]
    assert entry.controller["flow"] == {"mode": "sequential"} and entry.controller["name"] == "p2"
    assert {k: v for k, v in entry.controller.items() if k not in ("flow", "name")} == {
        k: v for k, v in base.items() if k not in ("flow", "name")
    }
    assert entry.controller_label == "paper (patched)"


def test_an_invalid_scenario_file_reports_its_own_issues(tmp_path):
    bad = json.loads((REPO / "configs" / "scenarios" / "paper_unicycle.json").read_text())
    bad["epsilon"] = -1
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    doc = {"name": "b", "scenarios": [{"id": "x", "file": str(tmp_path / "bad.json")}]}
    with pytest.raises(ConfigError) as e:
        load_suite(doc)
    assert any(p.startswith("scenarios[0].file") and "epsilon" in p for p, _ in e.value.issues), e.value.issues


def test_a_perturbation_no_draw_satisfies_is_a_config_error():
    # Starts shifted by up to 50 m leave the workspace in every draw.
    doc = {
        "name": "x",
        "scenarios": [{"id": "far", "file": "paper_unicycle", "perturb": {"start_shift": 50.0, "max_tries": 5}}],
    }
    entry = load_suite(doc).scenarios[0]
    with pytest.raises(ConfigError, match="no valid instance for seed 0 in 5 draws"):
        build_instance(entry, 0)


def test_unknown_policies_and_bad_seeds_fail_before_running(tmp_path):
    with pytest.raises(ConfigError, match="unknown policy"):
        evaluate(tiny_suite(), ["zero", "no_such_policy"], seeds=1, out=tmp_path, progress=False)
    with pytest.raises(ConfigError):
        evaluate(tiny_suite(), ["zero"], seeds=0, out=tmp_path, progress=False)
    with pytest.raises(ConfigError):
        evaluate(tiny_suite(), ["zero", "zero"], seeds=1, out=tmp_path, progress=False)
    assert not (tmp_path / "episodes.jsonl").exists()


def test_the_shipped_suites_validate():
    smoke, standard = load_suite("smoke"), load_suite("standard")
    assert {e.model for e in smoke.scenarios} == {"unicycle", "rigid_body"}
    ids = {e.id for e in standard.scenarios}
    assert {"paper", "swap4", "ring8", "gen3_paths", "gen8_paths", "gen16_paths"} <= ids
    multiples = sorted(
        e.perturb["disturbance_bound"]["certified"] for e in standard.scenarios if "disturbance_bound" in e.perturb
    )
    assert multiples[-1] > 1.0  # beyond the certified bound


@pytest.mark.parametrize("name", ["smoke", "standard", "generated"])
def test_every_shipped_suite_has_an_instance_for_twenty_seeds(name):
    """The documented sweeps use 20 seeds: no scenario of a shipped suite may run out of
    draws on one of them (crowded generated scenarios need many); `build_instance` raises
    a ConfigError naming the seed if one does."""
    for entry in load_suite(name).scenarios:
        for seed in range(20):
            build_instance(entry, seed)


# -- the command -----------------------------------------------------------------------


def test_cli_evaluates_the_smoke_suite_end_to_end(tmp_path, capsys):
    out = tmp_path / "smoke"
    rc = main(
        [
            "evaluate",
            "--suite",
            str(SMOKE),
            "--policies",
            "zero,goal_pd,dnmpc",
            "--seeds",
            "1",
            "--out",
            str(out),
            "--workers",
            "2",
        ]
    )
    assert rc == 0, capsys.readouterr()
    records = read_jsonl(out / "episodes.jsonl")
    assert len(records) == 3 * 3
    dnmpc = [r for r in records if r["policy"] == "dnmpc"]
    assert all("solver_status" in r["diagnostics"] and "fallbacks" in r["diagnostics"] for r in dnmpc)
    # The policy's wall-clock diagnostics go with the timing, the rest stays in diagnostics.
    assert all("dnmpc_scp_iterations" in r["diagnostics"]["policy"] for r in dnmpc)
    assert all(not any(k.endswith("_time_s") for k in r["diagnostics"]["policy"]) for r in dnmpc)
    assert all(r["timing"]["policy"]["dnmpc_solve_time_s"] > 0 for r in dnmpc)
    assert all(r["timing"]["act_max_s"] >= r["timing"]["act_p90_s"] >= r["timing"]["act_p50_s"] > 0 for r in records)
    with (out / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert {r["policy"] for r in rows} == {"zero", "goal_pd", "dnmpc"}
    assert {r["scenario"] for r in rows} == {"all", "paper_short", "swap4_short", "gen3_path"}
    table = (out / "table.md").read_text()
    assert "| success rate |" in table and "`dnmpc`" in table and "## All scenarios (3 episodes per policy)" in table
    for png in ("success_vs_violations.png", "margins.png", "example_trajectories.png"):
        assert (out / png).stat().st_size > 10_000, png
    assert len(list((out / "trajectories").glob("paper_short__*__0.json"))) == 3
    # A second run finds everything done and runs nothing.
    capsys.readouterr()
    assert (
        main(
            [
                "evaluate",
                "--suite",
                "smoke",
                "--policies",
                "zero,goal_pd,dnmpc",
                "--seeds",
                "1",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    assert "(0 run, 9 found" in capsys.readouterr().out


def test_the_ray_backend_without_ray_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'swarmpc\[ray\]'"):
        evaluate(tiny_suite(), ["zero"], seeds=1, out=tmp_path / "a", backend="ray", progress=False)
    assert not (tmp_path / "a").exists()
    rc = main(["evaluate", "--suite", "smoke", "--policies", "zero", "--out", str(tmp_path / "b"), "--backend", "ray"])
    assert rc == 1 and "swarmpc[ray]" in capsys.readouterr().err


def test_cli_rejects_an_unknown_policy_with_exit_2(tmp_path, capsys):
    rc = main(["evaluate", "--suite", "smoke", "--policies", "zero,nope", "--seeds", "1", "--out", str(tmp_path)])
    assert rc == 2
    assert "nope" in capsys.readouterr().err
