"""The `swarmpc` command line: validate output and exit codes, simulate outputs."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import SCENARIOS, SHIPPED, rigid_config
from swarmpc.cli import main

PAPER = SCENARIOS / "paper_unicycle.json"


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "swarmpc.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


def test_validate_a_valid_config_prints_a_summary_and_exits_0():
    r = run_cli("validate", PAPER)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "paper_unicycle: valid" in out
    assert "agents: 3" in out and "unicycle" in out
    assert "N(agent_0) = {agent_1, agent_2}" in out
    assert "N(agent_1) = {agent_0}" in out
    assert "obstacles: 2" in out


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_validate_every_shipped_scenario(path, capsys):
    assert main(["validate", str(path)]) == 0
    assert "valid" in capsys.readouterr().out


def test_validate_an_invalid_config_lists_every_issue_and_exits_2(tmp_path, capsys):
    cfg = rigid_config()
    cfg["agents"][2]["radius"] = -1.0
    cfg["agents"][0]["detection_range"] = 0.1
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(cfg))
    assert main(["validate", str(path)]) == 2
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert "bad.json" in lines[0] and "invalid" in lines[0]
    assert any(line.strip().startswith("agents[2].radius:") for line in lines)
    assert any(line.strip().startswith("agents[0].detection_range:") for line in lines)


def test_validate_a_syntax_error_reports_line_and_column(tmp_path):
    path = tmp_path / "syntax.json"
    path.write_text('{\n "name": "x",\n "agents": [\n')
    r = run_cli("validate", path)
    assert r.returncode == 2
    assert "line" in r.stdout.lower() and "column" in r.stdout.lower()


def test_validate_a_missing_file_exits_2(tmp_path):
    r = run_cli("validate", tmp_path / "missing.json")
    assert r.returncode == 2
    assert "missing.json" in r.stdout


def test_usage_errors_exit_2():
    assert run_cli().returncode == 2
    assert run_cli("simulate", PAPER, "--policy", "nope", "--out", "x").returncode == 2


def test_console_script_is_installed():
    exe = shutil.which("swarmpc", path=str(Path(sys.executable).parent))
    assert exe, "the `swarmpc` console script is not installed next to this Python"
    r = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "validate" in r.stdout and "simulate" in r.stdout


@pytest.fixture(scope="module")
def paper_goal_pd(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_goal_pd")
    r = run_cli("simulate", PAPER, "--policy", "goal_pd", "--steps", "100", "--out", out, "--seed", "3")
    assert r.returncode == 0, r.stdout + r.stderr
    return out, r.stdout


def test_simulate_writes_trajectory_metrics_and_plot(paper_goal_pd):
    out, stdout = paper_goal_pd
    traj = json.loads((out / "trajectory.json").read_text())
    assert len(traj["times"]) == 101
    assert len(traj["positions"]) == 101 and len(traj["positions"][0]) == 3 and len(traj["positions"][0][0]) == 3
    assert len(traj["states"][0][0]) == 3
    assert len(traj["actions"]) == 100 and len(traj["actions"][0][0]) == 2
    assert traj["times"][-1] == pytest.approx(10.0)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["steps"] == 100
    assert len(metrics["agents"]) == 3
    png = (out / "trajectories.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert "obstacle" in stdout


def test_goal_pd_on_the_paper_scenario_collides_with_obstacles(paper_goal_pd):
    """The reference for how bad unsafe control looks: agents 2 and 3 (paper's numbering)
    drive straight through the obstacles."""
    out, _ = paper_goal_pd
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["totals"]["obstacle"]["hard_violating_substeps"] > 0
    assert metrics["totals"]["obstacle"]["min"] <= 0
    per_agent = [a["margins"]["obstacle"]["hard"]["violating_substeps"] for a in metrics["agents"]]
    assert per_agent[1] > 0 and per_agent[2] > 0


def test_simulate_zero_policy_on_a_3d_scenario(tmp_path):
    out = tmp_path / "zero"
    assert (
        main(["simulate", str(SCENARIOS / "rigid3d_swap4.json"), "--policy", "zero", "--steps", "5", "--out", str(out)])
        == 0
    )
    traj = json.loads((out / "trajectory.json").read_text())
    assert len(traj["times"]) == 6 and len(traj["states"][0][0]) == 12
    assert all(u == 0.0 for step in traj["applied"] for agent in step for u in agent)
    assert (out / "metrics.json").is_file() and (out / "trajectories.png").is_file()


def test_simulate_an_invalid_config_exits_2(tmp_path):
    cfg = rigid_config()
    cfg["epsilon"] = -1.0
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(cfg))
    r = run_cli("simulate", path, "--policy", "zero", "--out", tmp_path / "o")
    assert r.returncode == 2
    assert "epsilon" in r.stdout
