#!/usr/bin/env bash
# Create .venv (if missing) and build + install swarmpc into it (release build, maturin).
# Usage: bash scripts/setup.sh [EXTRAS]   e.g. `bash scripts/setup.sh test`
# Idempotent: reruns reuse the venv and cargo's incremental build in target/
# (or $CARGO_TARGET_DIR). Needs Python >= 3.10 and a Rust toolchain (cargo).
set -euo pipefail
cd "$(dirname "$0")/.."

extras="${1:-}"
python="${PYTHON:-python3}"
export PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_INPUT=1

command -v cargo >/dev/null || { echo "setup: cargo not found; install Rust (https://rustup.rs)" >&2; exit 1; }
"$python" -c 'import sys; sys.exit(sys.version_info < (3, 10))' \
  || { echo "setup: $python is older than Python 3.10; set PYTHON=/path/to/python3.10+" >&2; exit 1; }

if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv with $("$python" --version)"
  "$python" -m venv .venv
fi
.venv/bin/python -m pip install -q "maturin>=1.5,<2"

# maturin develop builds the extension (feature "python") and installs the package with
# its dependencies (and extras) into the venv, in editable form pointing at env/.
VIRTUAL_ENV="$PWD/.venv" PATH="$PWD/.venv/bin:$PATH" \
  .venv/bin/maturin develop --release ${extras:+--extras "$extras"}
