"""Tests of swarmpc under the real RL libraries, run by scripts/test_clients.sh in one venv
per client (.venv-clients/NAME, with the swarmpc wheel and that client's pinned
libraries; it sets SWARMPC_CLIENT=NAME).

Outside those venvs (no SWARMPC_CLIENT) nothing here is collected: the main venv has
none of these libraries. Inside, every file named for the client is collected and imports
its library at module level, so a missing library is an error, never a skip.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

CLIENT = os.environ.get("SWARMPC_CLIENT")
if CLIENT is None:
    collect_ignore_glob = ["test_*.py"]

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "configs" / "scenarios"


@pytest.fixture(autouse=True)
def _swarmpc_is_the_installed_wheel():
    # The clients must exercise the package as installed, not the checkout's env/.
    import swarmpc

    assert not Path(swarmpc.__file__).resolve().is_relative_to(REPO / "env"), swarmpc.__file__
