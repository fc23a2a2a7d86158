"""bench/robustness.py's case selection: held-out seeds (--first-seed), a controller
for every case (--controller), on one short case of the perturbation suite, and the
generated scenarios without their obstacles (--no-obstacles)."""

from __future__ import annotations

import importlib.util
import json
import sys

import pytest
from conftest import REPO


def robustness():
    path = REPO / "bench" / "robustness.py"
    spec = importlib.util.spec_from_file_location("robustness_bench", path)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(path.parent))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(path.parent))
    return module


def test_first_seed_and_controller_select_the_cases(tmp_path, capsys):
    rb = robustness()
    out = tmp_path / "r.json"
    args = ["--suite", "paper_perturbations", "--only", "start_shift_0", "--seeds", "2", "--first-seed", "4"]
    assert rb.main([*args, "--controller", "paper_guided", "--json", str(out)]) == 0
    cases = json.loads(out.read_text())["suites"]["paper_perturbations"]["cases"]
    assert [c["seed"] for c in cases] == [4, 5]
    assert {c["controller"] for c in cases} == {"paper_guided"}
    assert all(c["guided_steps"] > 0 for c in cases)
    # the suite's own controller (paper, no guidance) on the same cases
    assert rb.main([*args, "--json", str(out)]) == 0
    cases = json.loads(out.read_text())["suites"]["paper_perturbations"]["cases"]
    assert [c["seed"] for c in cases] == [4, 5] and all(c["guided_steps"] == 0 for c in cases)
    capsys.readouterr()


def test_a_replaced_controller_keeps_the_cases_fault_patch(tmp_path, capsys):
    # delay2_0's controller is {"base": "paper", "patch": {"communication": {"delay_steps": 2}}}:
    # --controller paper_guided must keep the delay, so it equals the suite's controller
    # patched into paper_guided (paper_guided = paper + the keys below)
    rb = robustness()
    guided = {
        "speed_limit": "sensing",
        "disturbance_estimate": 1.0,
        "guidance": {"mode": "visibility"},
        "solver": {"prefer_horizon_safe": True},
    }
    args = ["--suite", "paper_perturbations", "--only", "delay2_0", "--seeds", "1"]
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert rb.main([*args, "--controller", "paper_guided", "--json", str(a)]) == 0
    assert rb.main([*args, "--patch", json.dumps(guided), "--json", str(b)]) == 0
    ca, cb = (json.loads(f.read_text())["suites"]["paper_perturbations"]["cases"][0] for f in (a, b))
    assert ca["controller"] == "paper_guided (patched)"
    keys = ("success", "hard_violating_substeps", "min_margin", "fallbacks", "solver_status", "final_error_norms")
    assert {k: ca[k] for k in keys} == {k: cb[k] for k in keys}
    capsys.readouterr()


def test_no_obstacles_runs_the_same_cases_with_every_obstacle_removed(tmp_path, capsys):
    # unicycle_5 seed 0 without the suite's formation reference: five unicycles stall for
    # good against the obstacle on their way; the same starts and goals without it are
    # reached
    rb = robustness()
    args = ["--suite", "generated", "--only", "unicycle_5", "--seeds", "1", "--patch", '{"formation": null}']
    out = tmp_path / "r.json"
    assert rb.main([*args, "--json", str(out)]) == 0
    (with_obstacles,) = json.loads(out.read_text())["suites"]["generated"]["cases"]
    assert rb.main([*args, "--no-obstacles", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    (without,) = doc["suites"]["generated"]["cases"]
    assert doc["no_obstacles"] is True
    assert with_obstacles["obstacles"] >= 2 and without["obstacles"] == 0
    assert not with_obstacles["success"] and without["success"]
    capsys.readouterr()


@pytest.mark.parametrize("bad", [["--controller", "nosuch"], ["--first-seed", "-1"], ["--seeds", "0"]])
def test_bad_selections_are_refused_before_any_case_runs(bad, capsys):
    rb = robustness()
    with pytest.raises(SystemExit) as e:
        rb.main(["--suite", "paper_perturbations", "--only", "start_shift_0", *bad])
    assert e.value.code == 2
    assert bad[0] in capsys.readouterr().err
