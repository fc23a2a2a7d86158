#!/usr/bin/env bash
# The format, lint and type gates (also run by .pre-commit-config.yaml and scripts/test.sh):
# rustfmt, clippy with warnings as errors (lints in Cargo.toml's [lints]), ruff (lint and
# format, config in pyproject.toml) and mypy on the package. Needs .venv with the `lint`
# extra (scripts/setup.sh test installs it).
set -euo pipefail
cd "$(dirname "$0")/.."

status=0
run() {
  echo "== $*"
  "$@" </dev/null || status=1
}
run cargo fmt --all --check
run cargo clippy --release --all-targets --all-features -- -D warnings
run .venv/bin/ruff check env tests/python tests/clients tests/package bench scripts baselines
run .venv/bin/ruff format --check env tests/python tests/clients tests/package bench scripts baselines
run .venv/bin/mypy
if [ "$status" -ne 0 ]; then
  echo "lint.sh: FAILED (see above)" >&2
fi
exit "$status"
