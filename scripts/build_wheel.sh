#!/usr/bin/env bash
# Build the release wheel of swarmpc into target/wheels-ci/ (reusing cargo's build in
# target/) and print its path. Used by scripts/test_wheel.sh and scripts/test_clients.sh;
# needs .venv (scripts/setup.sh) for maturin.
set -euo pipefail
cd "$(dirname "$0")/.."

out=target/wheels-ci
rm -rf "$out"
mkdir -p "$out"
.venv/bin/python -m pip install -q "maturin>=1.5,<2" >&2
.venv/bin/python -m maturin build --release --quiet -o "$out" >&2
wheels=("$out"/swarmpc-*.whl)
[ "${#wheels[@]}" -eq 1 ] || { echo "build_wheel: expected one wheel in $out, got ${wheels[*]}" >&2; exit 1; }
echo "$PWD/${wheels[0]}"
