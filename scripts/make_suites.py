"""Write the robustness suites of configs/suites/ (run from the repository root):

- ``paper_perturbations.json``: the paper scenario under perturbations, one case per
  entry: the disturbance phase in steps of pi/4 at half and the whole certified w_bar,
  and (each at the certified w_bar with a random phase) shifted starts and goals,
  initial headings, scaled obstacle radii, the concurrent flow, delayed and dropped
  plans;
- ``generated.json``: generated unicycle and rigid-body scenarios with 3 to 16 agents and
  obstacles placed on the agents' straight lines to their goals, with the deadlock
  resolution and the guidance on.

Then run ``python scripts/sync_package_data.py`` to mirror them into the package.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
PAPER = "paper_unicycle"


def _paper(sid: str, perturb: dict[str, Any], controller: Any = "paper") -> dict[str, Any]:
    return {"id": sid, "file": PAPER, "controller": controller, "perturb": perturb}


def paper_perturbations() -> dict[str, Any]:
    cases: list[dict[str, Any]] = []
    for scale in (0.5, 1.0):
        for k in range(8):
            phase = k * math.pi / 4
            cases.append(
                _paper(
                    f"phase{k}pi4_w{scale:g}",
                    {"disturbance_bound": {"certified": scale}, "disturbance_phase": round(phase, 12)},
                )
            )
    certified = {"disturbance_bound": {"certified": 1.0}, "disturbance_phase": "random"}
    single = [
        ("start_shift", {"start_shift": 0.3}),
        ("goal_shift", {"goal_shift": 0.5}),
        ("heading", {"initial_heading": 0.6}),
        ("obstacle_radius", {"obstacle_radius_scale": [0.8, 1.15]}),
    ]
    for name, p in single:
        for j in range(4):
            cases.append(_paper(f"{name}_{j}", {**certified, **p}))
    faults = [
        ("concurrent", {"flow": {"mode": "concurrent", "order": None}}, 4),
        ("delay1", {"communication": {"delay_steps": 1}}, 2),
        ("delay2", {"communication": {"delay_steps": 2}}, 2),
        ("drop0.1", {"communication": {"drop_probability": 0.1}}, 2),
        ("drop0.3", {"communication": {"drop_probability": 0.3}}, 2),
    ]
    for name, patch, count in faults:
        for j in range(count):
            cases.append(_paper(f"{name}_{j}", dict(certified), {"base": "paper", "patch": patch}))
    return {
        "name": "paper_perturbations",
        "description": (
            "The paper scenario (10 s) with the paper controller under perturbations within the certified "
            "disturbance bound w_bar of the controller (swarmpc certify): disturbance phases k pi/4 at 0.5 and "
            "1.0 w_bar; at w_bar with a random phase: starts shifted by up to 0.3 m, goals by up to 0.5 m, "
            "initial headings up to 0.6 rad, obstacle radii scaled by 0.8-1.15, the concurrent flow, plans "
            "delayed by 1 or 2 steps, plans dropped with probability 0.1 or 0.3. One case per entry (seed 0)."
        ),
        "example": "phase0pi4_w1",
        "scenarios": cases,
    }


def generated() -> dict[str, Any]:
    cases: list[dict[str, Any]] = []
    resolution = {
        "deadlock": {"resolution": "rotate_goal"},
        "guidance": {"mode": "visibility"},
        "formation": {"mode": "rigid_motion", "path": "map"},
    }
    for model, base in (("unicycle", "unicycle"), ("rigid_body", "rigid_body")):
        for n in (3, 5, 8, 12, 16):
            radius = {3: 8.0, 5: 9.0, 8: 10.0, 12: 12.0, 16: 13.0}[n]
            cases.append(
                {
                    "id": f"{model}_{n}",
                    "controller": {"base": base, "patch": resolution},
                    "generate": {
                        "model": model,
                        "agents": n,
                        "obstacles": 1,
                        "obstacles_on_paths": max(1, n // 3),
                        "path_obstacle_radius": [0.4, 0.8],
                        "ranges": {"workspace_radius": radius},
                    },
                    # 16 unicycles with 5 path obstacles: about 1 draw in 30 fits
                    "perturb": {"max_tries": 1000},
                    "episode": {"duration": 30.0},
                }
            )
    return {
        "name": "generated",
        "description": (
            "Generated scenarios (random_scenario, no disturbance) of unicycles and 6-DOF rigid bodies with 3, 5, "
            "8, 12 and 16 agents, one free obstacle and n/3 (at least 1) obstacles centred on the agents' straight "
            "start-goal segments, 30 s; the per-model controllers (unicycle, rigid_body) with the deadlock "
            "resolution (rotate_goal), the guidance around reconstructed obstacles (visibility) and the formation "
            "reference (rigid_motion, its centroid's path planned on the scenario's obstacle map, its points "
            "deflected off reconstructed obstacles) on. Cases: entries x seeds."
        ),
        "example": "unicycle_5",
        "scenarios": cases,
    }


def main() -> None:
    out = ROOT / "configs" / "suites"
    for doc in (paper_perturbations(), generated()):
        path = out / f"{doc['name']}.json"
        path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        print(f"wrote {path.relative_to(ROOT)} ({len(doc['scenarios'])} entries)")


if __name__ == "__main__":
    main()
