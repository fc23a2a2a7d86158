"""Goal convergence without disturbance: agents settle near the edge of the soft terminal
set Ω = {eᵀPe ≤ ε_Ω}, so Ω must lie inside the goal tolerances. The paper's ε_Ω = 0.0035
reaches 0.104 m in position (outside 0.1 m): with that controller the agents of a
generated scenario park just outside their goals; the `unicycle` controller's ε_Ω keeps
Ω inside them and every agent ends within its tolerances."""

from __future__ import annotations

import json

import numpy as np
import swarmpc
from swarmpc import _core
from swarmpc.controllers import resolve_controller
from swarmpc.scenarios import random_scenario


def omega_reach(controller: str | dict) -> tuple[float, float]:
    """(largest position error, largest heading error) inside Ω of a unicycle controller:
    max over eᵀPe ≤ ε of ‖e_pos‖ = sqrt(ε λ_max((P⁻¹)_pos)), of |e_θ| = sqrt(ε (P⁻¹)_θθ)."""
    text = json.dumps(controller) if isinstance(controller, dict) else resolve_controller(controller)[0]
    s = _core.controller_settings(text)
    p_inv = np.linalg.inv(np.asarray(s["cost"]["P"]))
    eps = float(s["terminal"]["eps_omega"])
    return float(np.sqrt(eps * np.linalg.eigvalsh(p_inv[:2, :2]).max())), float(np.sqrt(eps * p_inv[2, 2]))


def tolerances(cfg: swarmpc.Config) -> tuple[float, float]:
    episode = json.loads(cfg.to_json())["episode"]
    return float(episode["goal_position_tolerance"]), float(episode["goal_angle_tolerance"])


def test_the_unicycle_controllers_terminal_set_lies_inside_the_default_goal_tolerances():
    tol_pos, tol_ang = tolerances(random_scenario(3, 0, seed=0, model="unicycle"))
    pos, ang = omega_reach("unicycle")
    assert pos < tol_pos and ang < tol_ang, (pos, ang)
    # the paper's Ω reaches past the position tolerance
    assert omega_reach("paper")[0] > tol_pos


def test_agents_of_a_generated_scenario_end_inside_their_goal_tolerances():
    cfg = random_scenario(3, 0, seed=0, model="unicycle")
    assert cfg.disturbance_bound == 0.0
    paper = json.loads(resolve_controller("paper")[0])
    paper["flow"]["order"] = None
    parked = swarmpc.run_dnmpc(cfg, paper, steps=200, seed=0)
    run = swarmpc.run_dnmpc(cfg, "unicycle", steps=200, seed=0)
    # the paper's ε_Ω: no agent diverges, yet not every one ends inside 0.1 m
    errors = np.asarray(parked.core_summary["final_error_norms"])
    assert not parked.episode_metrics["all_goals_reached"] and errors.max() < 0.2, errors
    assert run.episode_metrics["all_goals_reached"], run.core_summary["final_error_norms"]
    assert run.episode_metrics["stalled_agents"] == 0
    assert max(run.core_summary["final_error_norms"]) < tolerances(cfg)[0]
