#!/usr/bin/env bash
# Setup (from a fresh clone) + the main job: the paper's section 5 scenario under the
# go-to-goal PD reference law (no avoidance), written to out/paper_goal_pd/.
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh
export MPLBACKEND=Agg
.venv/bin/swarmpc simulate configs/scenarios/paper_unicycle.json --policy goal_pd --steps 100 --out out/paper_goal_pd
