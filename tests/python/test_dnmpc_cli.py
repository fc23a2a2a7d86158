"""`swarmpc certify` and `swarmpc run`: reports, exit codes and every output file."""

from __future__ import annotations

import csv
import json

import pytest
from conftest import SCENARIOS
from swarmpc.cli import main

PAPER = SCENARIOS / "paper_unicycle.json"

FIGURES = [
    "trajectories.png",
    "error_norms.png",
    "neighbour_distances.png",
    "obstacle_distances.png",
    "input_norms.png",
    "lyapunov.png",
]
DATA = ["trajectory.json", "trajectory.csv", "distances.csv", "metrics.json", "metrics.csv"]


def test_certify_prints_the_theorem_condition_and_the_tube(capsys):
    assert main(["certify", str(PAPER), "--controller", "paper"]) == 0
    out = capsys.readouterr().out
    assert "largest admissible w_bar = 0.1001" in out
    assert "tube radius at T_p: 2.002" in out
    assert "not stabilizable" in out.lower() or "no lqr" in out.lower()
    assert out.count("Theorem condition 3") == 3
    # ū = 8√2 m/s and d = 2 m: an agent beyond d closes 2.297 m per period against 0.99 m
    assert out.count("agents not yet sensed: FAILS") == 3
    assert "speed_limit of 4.7768 m/s" in out


def test_certify_json_is_standard_json(capsys):
    assert main(["certify", str(PAPER), "--json"]) == 0
    cert = json.loads(capsys.readouterr().out)
    assert [round(a["largest_admissible_disturbance"], 4) for a in cert["agents"]] == [0.1001] * 3


def test_certify_an_unknown_controller_exits_2(capsys):
    assert main(["certify", str(PAPER), "--controller", "nope"]) == 2
    assert "unknown controller" in capsys.readouterr().err


def test_a_controller_that_does_not_fit_the_scenario_exits_2_and_names_the_fields(tmp_path, capsys):
    assert (
        main(
            [
                "run",
                str(PAPER),
                "--policy",
                "dnmpc",
                "--controller",
                "rigid_body",
                "--steps",
                "2",
                "--out",
                str(tmp_path),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "controller 'rigid_body' rejected" in err
    assert "cost.Q:" in err and "3 states" in err


def test_run_dnmpc_writes_trajectories_diagnostics_metrics_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    assert (
        main(
            [
                "run",
                str(PAPER),
                "--policy",
                "dnmpc",
                "--controller",
                "paper",
                "--steps",
                "12",
                "--seed",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    for name in DATA + FIGURES + ["diagnostics.json", "diagnostics.csv", "certificate.json"]:
        path = out / name
        assert path.is_file() and path.stat().st_size > 0, name
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    for phrase in (
        "goals reached",
        "neighbour distance: min",
        "obstacle centre distance: min",
        "max |u|",
        "eps_Omega",
        "solve time [ms]: median",
        "fallbacks:",
        "hard",
        "tight",
    ):
        assert phrase in text, phrase
    traj = json.loads((out / "trajectory.json").read_text())
    assert len(traj["times"]) == 13 and len(traj["inputs"]) == 12 and traj["seed"] == 1
    with (out / "diagnostics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 12 * 3 and {
        "status",
        "wall_time_s",
        "fallback",
        "max_slack",
        "qp_solver_fallbacks",
        "qp_screening_resolves",
        "qp_screened_rows",
        "disturbance_estimate",
        "detour",
        "guided",
    } <= set(rows[0])
    assert {r["guided"] for r in rows} == {"false"}
    # the paper controller runs without the shield
    assert {r["shield_status"] for r in rows} == {"off"}
    with (out / "trajectory.csv").open() as f:
        assert len(list(csv.DictReader(f))) == 13 * 3
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["summary"]["steps"] == 12 and "totals" in metrics["episode_metrics"]


@pytest.mark.parametrize("policy", ["goal_pd", "zero"])
def test_run_a_reference_policy_writes_the_same_files(tmp_path, policy, capsys):
    out = tmp_path / policy
    assert main(["run", str(PAPER), "--policy", policy, "--duration", "0.5", "--out", str(out)]) == 0
    for name in DATA + FIGURES:
        assert (out / name).is_file(), name
    assert json.loads((out / "metrics.json").read_text())["summary"]["steps"] == 5
    assert "goals reached" in capsys.readouterr().out


def test_run_rejects_steps_and_duration_together_and_negative_lengths(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["run", str(PAPER), "--policy", "zero", "--steps", "3", "--duration", "1", "--out", str(tmp_path)])
    assert info.value.code == 2
    assert main(["run", str(PAPER), "--policy", "zero", "--steps", "-1", "--out", str(tmp_path)]) == 2
