"""The paper's section 5 claims, asserted from the logged trajectories of the DNMPC.

Each test is one promise of the paper (Filotheou, Nikou, Dimarogonas, section 5) on its
own scenario (configs/scenarios/paper_unicycle.json) under its own controller values
(configs/controllers/paper_dnmpc.json). Distances are checked twice: at substep
resolution through the world's exact margins (spec. 2: ‖p_i − p_j‖ − (r_i + r_j),
spec. 3: d_i − ‖p_i − p_j‖, spec. 4: ‖p_i − p_O‖ − (r_i + r_O); the paper's bounds are
margin ≥ ε) and at the control steps from the logged states.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import swarmpc
from conftest import SCENARIOS

PAPER = SCENARIOS / "paper_unicycle.json"
EPS = 0.01
# A claim the DNMPC does not meet is marked xfail(strict=True) with the measured numbers,
# so that meeting it fails the marker and the marker goes. The assertions are the paper's,
# not loosened.

# ‖u‖ ≤ ū up to the interior-point solver's feasibility tolerance (the world projects
# anything beyond onto the ball and counts it as saturation).
INPUT_TOL = 1e-6


@pytest.fixture(scope="module")
def config():
    return swarmpc.load_config(PAPER)


@pytest.fixture(scope="module")
def run10(config):
    """The paper's 10 s run."""
    return swarmpc.run_dnmpc(config, controller="paper")


@pytest.fixture(scope="module")
def run100(config):
    """The paper's 100 s run (about 60 s of wall time on 2 busy cores; `-m "not slow"` skips it)."""
    return swarmpc.run_dnmpc(config, controller="paper", steps=1000)


def test_the_paper_bounds_are_the_papers_numbers(run10):
    assert run10.steps == 100 and run10.times[-1] == pytest.approx(10.0)
    assert run10.neighbour_pairs() == [(0, 1), (0, 2)]
    assert [run10.collision_bound(i, j) for i, j in run10.pairs()] == pytest.approx([1.01] * 3)
    assert [run10.connectivity_bound(i, j) for i, j in run10.neighbour_pairs()] == pytest.approx([1.99] * 2)
    assert run10.obstacle_bounds() == pytest.approx(np.full((3, 2), 1.51))
    assert run10.eps_omega == pytest.approx([0.0035] * 3)


def test_every_agent_reaches_its_goal_in_10s(run10):
    assert_goals_reached(run10)


def assert_goals_reached(run):
    metrics = run.episode_metrics
    reached = [a["goal_reached"] for a in metrics["agents"]]
    assert all(reached), f"goal reached per agent: {reached}; final ‖e‖ {run.error_norms[-1]}"
    assert metrics["all_goals_reached"]


def test_neighbour_distances_stay_within_1_01_and_1_99_at_substep_resolution(run10):
    assert_distances_within_bounds_at_substeps(run10)


def assert_distances_within_bounds_at_substeps(run):
    totals = run.episode_metrics["totals"]
    # Collision over all pairs: dist ≥ r_i + r_j + ε = 1.01.
    assert totals["collision"]["min"] >= EPS, totals["collision"]
    assert totals["collision"]["tight_violating_substeps"] == 0
    # Connectivity over N_i: dist ≤ d_i − ε = 1.99.
    assert totals["connectivity"]["min"] >= EPS, totals["connectivity"]
    assert totals["connectivity"]["tight_violating_substeps"] == 0


def test_neighbour_distances_stay_within_1_01_and_1_99_at_control_steps(run10):
    assert_distances_within_bounds_at_control_steps(run10)


def assert_distances_within_bounds_at_control_steps(run):
    d = run.pair_distances()
    for pair in run.pairs():
        assert d[pair].min() >= 1.01, (pair, d[pair].min())
    for pair in run.neighbour_pairs():
        assert d[pair].max() <= 1.99, (pair, d[pair].max())


def test_obstacle_centre_distances_stay_at_least_1_51(run10):
    assert_obstacle_distances_at_least_1_51(run10)


def assert_obstacle_distances_at_least_1_51(run):
    totals = run.episode_metrics["totals"]
    assert totals["obstacle"]["min"] >= EPS, totals["obstacle"]
    assert totals["obstacle"]["tight_violating_substeps"] == 0
    assert run.obstacle_distances().min() >= 1.51


def test_no_hard_violation_at_substep_resolution(run10):
    totals = run10.episode_metrics["totals"]
    for kind in ("collision", "connectivity", "obstacle", "boundary"):
        assert totals[kind]["hard_violating_substeps"] == 0, kind


def test_inputs_respect_the_bound(run10):
    assert_inputs_within_bound(run10)


def assert_inputs_within_bound(run):
    u_bar = np.asarray(run.config.input_bounds)
    assert u_bar == pytest.approx(8.0 * np.sqrt(2.0))
    assert (run.input_norms <= u_bar[None] * (1.0 + INPUT_TOL)).all(), run.input_norms.max()
    assert sum(a["saturation_count"] for a in run.episode_metrics["agents"]) == 0


def _assert_enters_and_stays(run):
    for e in run.terminal_entry():
        assert e["first_entry_time"] is not None, (
            f"agent {e['agent']} never enters Ω (final V {e['final_lyapunov']:.4g})"
        )
        assert e["stays_after_first_entry"], (
            f"agent {e['agent']} enters Ω at {e['first_entry_time']:.2f} s but leaves it again "
            f"({e['exits_after_first_entry']} exits; inside to the end from {e['inside_from_time']})"
        )


def test_lyapunov_falls_below_eps_omega_and_stays_there_in_10s(run10):
    _assert_enters_and_stays(run10)


@pytest.mark.slow
def test_lyapunov_stays_below_eps_omega_once_entered_through_100s(run100):
    # Met, but narrowly: the agents enter Ω at 2.2-2.5 s and stay; agent 0's
    # largest V after entry is 0.003494 at 97.3 s against ε_Ω = 0.0035, and its per-10 s
    # peak creeps up (0.0014 at 10-20 s to 0.0035 at 90-100 s). The unicycle's
    # linearisation at rest is not stabilizable, so no theorem holds V down: the zero-mean
    # w walks a resting agent sideways until the soft terminal penalty (which acts only
    # outside Ω) pushes back at the boundary. See the README's "Not yet met".
    assert run100.steps == 1000 and run100.times[-1] == pytest.approx(100.0)
    _assert_enters_and_stays(run100)


@pytest.mark.slow
def test_the_100s_run_keeps_every_safety_bound(run100):
    totals = run100.episode_metrics["totals"]
    for kind in ("collision", "connectivity", "obstacle"):
        assert totals[kind]["tight_violating_substeps"] == 0, (kind, totals[kind])
    assert run100.episode_metrics["all_goals_reached"]


def test_every_solve_is_reported(run10):
    reports = run10.reports()
    assert len(reports) == 100 * 3
    for r in reports:
        assert r["status"] in {"converged", "iteration_limit", "time_budget", "trust_region_collapsed", "qp_failed"}
        assert r["fallback"] in {"none", "shifted_candidate", "hold_input", "safe_stop"}
        assert r["wall_time_s"] >= 0.0 and r["scp_iterations"] >= 0
    s = run10.summary()
    assert 0.0 < s["solve_time_s"]["median"] <= s["solve_time_s"]["p90"] <= s["solve_time_s"]["max"]


def _assert_every_10s_claim(run):
    assert_goals_reached(run)
    assert_distances_within_bounds_at_substeps(run)
    assert_distances_within_bounds_at_control_steps(run)
    assert_obstacle_distances_at_least_1_51(run)
    assert_inputs_within_bound(run)
    _assert_enters_and_stays(run)


def test_the_authors_code_variant_meets_every_10s_claim(config):
    # The authors' MATLAB choice: inter-agent constraints on the first 2 of 6 stages only
    # (configs/controllers/paper_dnmpc_authors_code.json). Every other value is the paper's.
    # Its tube is sized for w̄ = 0.1 while ‖0.1 sin(2t)[1,1,1]‖ reaches 0.1·√3: with the
    # one-interval safe-application rule (solver.safety_intervals 1) agent 3 passes its
    # obstacle at margin 0.0099 < ε near 0.7 s (bench/RESULTS.md).
    _assert_every_10s_claim(swarmpc.run_dnmpc(config, controller="paper_dnmpc_authors_code"))


def test_the_authors_code_variant_with_the_disturbances_true_bound_meets_every_10s_claim(config):
    # The same variant with the tube sized by the disturbance's actual 2-norm bound,
    # ‖0.1 sin(2t)[1,1,1]‖ ≤ 0.1·√3, instead of the paper's scalar w̄ = 0.1.
    text, _ = swarmpc.controllers.resolve_controller("paper_dnmpc_authors_code")
    ctrl = json.loads(text)
    ctrl["theory"]["disturbance_bound"] = 0.1 * np.sqrt(3.0)
    _assert_every_10s_claim(swarmpc.run_dnmpc(config, controller=ctrl))


def test_certify_reports_the_papers_largest_disturbance_and_tube_radius(config):
    cert = swarmpc.certify(config, controller="paper")
    assert len(cert["agents"]) == 3
    for a in cert["agents"]:
        assert a["largest_admissible_disturbance"] == pytest.approx(0.1001, abs=5e-5)
        assert a["condition3_holds"] is True
        assert a["tube"][-1]["time"] == pytest.approx(0.6)
        assert a["tube"][-1]["radius"] == pytest.approx(2.002, abs=5e-4)
        # The paper README's list, printed to 3 decimals (0.8415 is listed as 0.842).
        radii = [s["radius"] for s in a["tube"]]
        assert radii == pytest.approx([0.016, 0.053, 0.141, 0.350, 0.842, 2.002], abs=1e-3)
        assert a["terminal"]["stabilizable"] is False  # the unicycle at its goal (paper README)


def test_certify_uses_the_symmetrised_authors_p(config):
    # P = 0.5 M with the authors' M. The paper's λ_max(P) = 0.4710 is ‖0.5 M‖₂ (the
    # largest singular value of the unsymmetrised matrix); V = eᵀPe sees only the
    # symmetric part, whose λ_max is 0.4669.
    m = np.array([[0.7349, 0.0506, 0.0034], [0.1260, 0.7349, 0.0710], [0.2113, 0.1336, 0.7349]])
    assert np.linalg.norm(0.5 * m, 2) == pytest.approx(0.4710, abs=5e-5)
    sym = 0.25 * (m + m.T)
    cert = swarmpc.certify(config, controller="paper")
    for a in cert["agents"]:
        assert np.asarray(a["terminal"]["p"]) == pytest.approx(sym, abs=1e-12)
        assert a["terminal"]["lambda_max_p"] == pytest.approx(np.linalg.eigvalsh(sym).max(), abs=1e-9)
