#!/usr/bin/env bash
# The package as a user installs it: build the wheel, install it into a fresh temporary
# venv (the wheel without dependencies, then numpy, matplotlib, pettingzoo, gymnasium and
# pytest at the versions .venv has, so pip's cache serves them) and run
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
# Without pip of its own (ensurepip is slow): .venv's pip installs into it (--python).
.venv/bin/python -m venv --without-pip "$tmp/venv"
.venv/bin/python -m pip freeze --exclude-editable > "$tmp/constraints.txt"
pip=(.venv/bin/python -m pip --python "$tmp/venv/bin/python" install -q)
"${pip[@]}" --no-deps "$wheel"
"${pip[@]}" -c "$tmp/constraints.txt" numpy matplotlib pettingzoo gymnasium pytest
echo "test_wheel: fresh venv ready ($((SECONDS - start)) s)"

start=$SECONDS
mkdir "$tmp/work"
cd "$tmp/work"
status=0
# .venv's mypy type-checks a snippet against the fresh venv (--python-executable).
SWARMPC_WHEEL="$wheel" SWARMPC_MYPY_PYTHON="$repo/.venv/bin/python" "$tmp/venv/bin/python" -m pytest -q -p no:cacheprovider --rootdir "$tmp/work" \
  -c /dev/null "$repo/tests/package" </dev/null || status=$?
echo "test_wheel: tests ($((SECONDS - start)) s)"
exit "$status"
