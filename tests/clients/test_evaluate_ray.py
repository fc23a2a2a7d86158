"""The evaluation harness's Ray backend (`swarmpc evaluate --backend ray`) on a local
Ray cluster gives the local backend's results for the same seeds: the same JSONL
records except their timing fields, the same summary rows except compute per step.

Needs Ray (the "rllib" client venv of scripts/test_clients.sh has it); `import ray` is at
module level, so a missing Ray is an error, never a skip.
"""

from __future__ import annotations

import copy
import csv
import json
from pathlib import Path

import ray
from swarmpc.cli import main

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "configs" / "suites" / "smoke.json"
POLICIES = "zero,goal_pd,dnmpc"
TIMING_METRICS = {"act_mean", "act_p90"}


def _records(out: Path) -> dict:
    recs = {}
    for line in (out / "episodes.jsonl").read_text().splitlines():
        r = json.loads(line)
        r = copy.deepcopy(r)
        r.pop("timing")
        recs[(r["scenario"], r["policy"], r["seed"])] = r
    return recs


def _summary(out: Path) -> list[dict]:
    with (out / "summary.csv").open() as f:
        return [r for r in csv.DictReader(f) if r["metric"] not in TIMING_METRICS]


def test_the_ray_backend_gives_the_local_backends_results(tmp_path):
    common = ["evaluate", "--suite", str(SMOKE), "--policies", POLICIES, "--seeds", "2", "--no-progress"]
    assert main([*common, "--out", str(tmp_path / "local"), "--workers", "2"]) == 0
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        assert main([*common, "--out", str(tmp_path / "ray"), "--backend", "ray"]) == 0
    finally:
        ray.shutdown()
    local, remote = _records(tmp_path / "local"), _records(tmp_path / "ray")
    assert len(local) == 3 * 3 * 2
    assert local == remote
    assert _summary(tmp_path / "local") == _summary(tmp_path / "ray")
    assert (tmp_path / "ray" / "example_trajectories.png").is_file()


def test_the_ray_backend_starts_and_stops_its_own_local_cluster(tmp_path):
    assert not ray.is_initialized()
    args = ["evaluate", "--suite", str(SMOKE), "--policies", "zero", "--seeds", "1", "--no-progress", "--no-figures"]
    rc = main([*args, "--out", str(tmp_path), "--backend", "ray", "--workers", "2"])
    assert rc == 0
    assert not ray.is_initialized()
    assert len((tmp_path / "episodes.jsonl").read_text().splitlines()) == 3
