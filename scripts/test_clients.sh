#!/usr/bin/env bash
# The real RL libraries against the swarmpc wheel, each client in its own venv
# (.venv-clients/NAME, ignored by git) because their pins conflict:
#   torch  Stable-Baselines3 (SuperSuit's tutorial path, swarmpc.sb3, the PPO/SAC baselines) and TorchRL
#   rllib  RLlib and the evaluation harness's Ray backend (Ray 2.60 pins gymnasium 1.2.x)
# Each venv installs tests/clients/requirements-NAME.txt from PyPI (pip's cache makes
# reruns fast; a venv whose requirements are unchanged is not reinstalled), then the wheel
# (scripts/build_wheel.sh, or $SWARMPC_WHEEL), and runs its tests in tests/clients/ from
# the repository root (swarmpc is imported from the wheel, not from env/). Idempotent.
#
# Usage: bash scripts/test_clients.sh [NAME ...]   (default: all clients)
# For local work only, CLIENT_SITE_<NAME>=DIR (e.g. CLIENT_SITE_torch=/path/site-packages)
# makes a new venv see DIR's packages through a .pth file, so pip finds them installed.
set -euo pipefail
cd "$(dirname "$0")/.."
export PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_INPUT=1 MPLBACKEND=Agg
python="${PYTHON:-python3}"

declare -A TESTS=(
  [torch]="tests/clients/test_sb3.py tests/clients/test_torchrl.py tests/clients/test_ppo.py"
  [rllib]="tests/clients/test_rllib.py tests/clients/test_evaluate_ray.py"
)
clients=("$@")
[ "${#clients[@]}" -gt 0 ] || clients=(torch rllib)

start=$SECONDS
wheel="${SWARMPC_WHEEL:-$(bash scripts/build_wheel.sh)}"
echo "test_clients: wheel $(basename "$wheel") ($((SECONDS - start)) s)"

status=0
summary=()
for name in "${clients[@]}"; do
  [ -n "${TESTS[$name]:-}" ] || { echo "test_clients: unknown client $name (known: ${!TESTS[*]})" >&2; exit 2; }
  venv=".venv-clients/$name"
  req="tests/clients/requirements-$name.txt"
  start=$SECONDS
  if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
    site_var="CLIENT_SITE_$name"
    if [ -n "${!site_var:-}" ]; then
      "$venv/bin/python" -c 'import site, sys; open(site.getsitepackages()[0] + "/client_site.pth", "w").write(sys.argv[1] + "\n")' "${!site_var}"
    fi
  fi
  if ! cmp -s "$req" "$venv/.requirements"; then
    echo "test_clients: $name: installing $req"
    "$venv/bin/python" -m pip install -q -r "$req" "$wheel" pytest
    cp "$req" "$venv/.requirements"
  fi
  # The same version number on every build: replace the package itself each run.
  "$venv/bin/python" -m pip install -q --no-deps --force-reinstall "$wheel"
  setup=$((SECONDS - start))
  start=$SECONDS
  rc=0
  # shellcheck disable=SC2086
  SWARMPC_CLIENT="$name" "$venv/bin/python" -m pytest -q -p no:cacheprovider ${TESTS[$name]} </dev/null || rc=$?
  tests=$((SECONDS - start))
  [ "$rc" -eq 0 ] || status=1
  summary+=("$name: setup ${setup} s, tests ${tests} s, exit $rc")
done
for line in "${summary[@]}"; do echo "test_clients: $line"; done
exit "$status"
