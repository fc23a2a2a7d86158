#!/usr/bin/env bash
# The package as a user installs it: build the wheel, install it into a fresh temporary
# venv (the wheel without dependencies, then numpy, matplotlib, pettingzoo, gymnasium,
# pytest and mypy at the versions .venv has, so pip's cache serves them) and run
# tests/package/ from a directory outside the repository. Usage: bash scripts/test_wheel.sh
# [WHEEL] (default: build one with scripts/build_wheel.sh). Needs .venv (scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
export PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_INPUT=1 MPLBACKEND=Agg

start=$SECONDS
wheel="${1:-$(bash scripts/build_wheel.sh)}"
echo "test_wheel: wheel $(basename "$wheel") ($((SECONDS - start)) s)"

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
start=$SECONDS
.venv/bin/python -m venv "$tmp/venv"
.venv/bin/python -m pip freeze --exclude-editable > "$tmp/constraints.txt"
"$tmp/venv/bin/python" -m pip install -q --no-deps "$wheel"
"$tmp/venv/bin/python" -m pip install -q -c "$tmp/constraints.txt" numpy matplotlib pettingzoo gymnasium pytest mypy
echo "test_wheel: fresh venv ready ($((SECONDS - start)) s)"

start=$SECONDS
mkdir "$tmp/work"
cd "$tmp/work"
status=0
SWARMPC_WHEEL="$wheel" "$tmp/venv/bin/python" -m pytest -q -p no:cacheprovider --rootdir "$tmp/work" \
  -c /dev/null "$repo/tests/package" </dev/null || status=$?
echo "test_wheel: tests ($((SECONDS - start)) s)"
exit "$status"
