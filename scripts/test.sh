#!/usr/bin/env bash
# Setup (from a fresh clone, with the test extras) + the gates + every test: format, lint
# and type checks (scripts/lint.sh), the Rust core (`cargo test --release`, no Python
# needed), the Python package (pytest), the built wheel in a fresh venv
# (scripts/test_wheel.sh) and the RL libraries in venvs of their own
# (scripts/test_clients.sh). Non-interactive (CI=true, no stdin) and idempotent. Every
# part always runs; the script fails if any fails.
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh test
export MPLBACKEND=Agg

status=0
bash scripts/lint.sh || status=1
echo "== cargo test --release"
cargo test --release </dev/null || status=1
# the fixtures again on one thread: no trajectory may depend on the rayon pool's size
echo "== RAYON_NUM_THREADS=1 cargo test --release --test bit_identity"
RAYON_NUM_THREADS=1 cargo test --release --test bit_identity </dev/null || status=1
echo "== pytest tests/python"
.venv/bin/python -m pytest -q tests/python </dev/null || status=1
# The wheel as users install it, then the real RL libraries against it (own venvs).
echo "== package install (scripts/test_wheel.sh)"
wheel=$(bash scripts/build_wheel.sh) || { status=1; wheel=""; }
if [ -n "$wheel" ]; then
  bash scripts/test_wheel.sh "$wheel" </dev/null || status=1
  echo "== RL clients (scripts/test_clients.sh)"
  SWARMPC_WHEEL="$wheel" bash scripts/test_clients.sh </dev/null || status=1
fi
if [ "$status" -ne 0 ]; then
  echo "test.sh: FAILED (see the suite output above)" >&2
fi
exit "$status"
