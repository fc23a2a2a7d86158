#!/usr/bin/env bash
# Setup (from a fresh clone, with the test extras) + every test: the Rust core
# (`cargo test --release`, no Python needed) and the Python package (pytest).
# Non-interactive (CI=true, no stdin) and idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh test
export MPLBACKEND=Agg

echo "== cargo test --release"
cargo test --release </dev/null
echo "== pytest tests/python"
.venv/bin/python -m pytest -q tests/python </dev/null
