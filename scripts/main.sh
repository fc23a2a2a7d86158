#!/usr/bin/env bash
# Setup (from a fresh clone) + the main job: the paper's section 5 scenario under the
# paper's decentralized NMPC (closed loop in Rust), written to out/paper_dnmpc/:
# trajectories, solver diagnostics and metrics (JSON, CSV) and the section 5 figures.
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh
export MPLBACKEND=Agg
.venv/bin/swarmpc run configs/scenarios/paper_unicycle.json --policy dnmpc --controller paper --out out/paper_dnmpc
