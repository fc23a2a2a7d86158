#!/usr/bin/env bash
# Setup (from a fresh clone, with the test extras) + the gates + every test: format, lint
# and type checks (scripts/lint.sh), the Rust core (`cargo test --release`, no Python
# needed) and the Python package (pytest). Non-interactive (CI=true, no stdin) and
# idempotent. Every part always runs; the script fails if any fails.
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh test
export MPLBACKEND=Agg

status=0
bash scripts/lint.sh || status=1
echo "== cargo test --release"
cargo test --release </dev/null || status=1
echo "== pytest tests/python"
.venv/bin/python -m pytest -q tests/python </dev/null || status=1
if [ "$status" -ne 0 ]; then
  echo "test.sh: FAILED (see the suite output above)" >&2
fi
exit "$status"
