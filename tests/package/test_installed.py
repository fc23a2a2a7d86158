"""swarmpc as a user gets it from a wheel: run by scripts/test_wheel.sh in a fresh venv
that has only the wheel and its dependencies, from a directory outside the repository.

Every default that resolves a shipped file by name (the paper scenario, the `paper`
controller) must work from the package data alone, and the wheel must carry the type
information (py.typed, _core.pyi). Not collected by the main pytest run (testpaths).
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest

WHEEL = Path(os.environ["SWARMPC_WHEEL"])
REPO = Path(__file__).resolve().parents[2]


def test_swarmpc_is_imported_from_the_wheel_install_outside_the_repository():
    import swarmpc

    here = Path(swarmpc.__file__).resolve()
    assert here.is_relative_to(Path(sysconfig.get_paths()["purelib"]).resolve()), here
    assert not here.is_relative_to(REPO) and not Path.cwd().resolve().is_relative_to(REPO)


def test_the_wheel_ships_configs_stubs_and_marker():
    names = set(zipfile.ZipFile(WHEEL).namelist())
    for f in ("swarmpc/py.typed", "swarmpc/_core.pyi"):
        assert f in names, f
    for sub in ("scenarios", "controllers"):
        shipped = {p.name for p in (REPO / "configs" / sub).glob("*.json")}
        assert shipped and {f"swarmpc/data/{sub}/{n}" for n in shipped} <= names, sub


def test_defaults_resolve_from_the_package_data():
    import gymnasium
    import swarmpc  # registers swarmpc/Navigation-v0
    from pettingzoo.test import max_cycles_test
    from swarmpc import navigation_v0
    from swarmpc.vector import VectorEnv

    env = navigation_v0.parallel_env()
    obs, _ = env.reset(seed=0)
    assert env.unwrapped.world.config.name == "paper_unicycle" and len(obs) == 3
    aec = navigation_v0.env(max_cycles=3)
    aec.reset(seed=0)
    assert aec.agent_selection == "agent_2"  # the paper's order 3, 1, 2
    genv = gymnasium.make("swarmpc/Navigation-v0", max_cycles=3)
    o, _ = genv.reset(seed=0)
    assert o.shape == genv.observation_space.shape
    venv = VectorEnv(num_envs=2)
    o, _ = venv.reset()
    assert o.shape[:2] == (2, 3)
    max_cycles_test(navigation_v0)
    assert swarmpc.load_config("rigid3d_swap4").n_agents == 4  # a shipped scenario by name


def test_certify_finds_the_paper_controller_by_name():
    import swarmpc
    from swarmpc.controllers import available_controllers

    assert {"paper", "rigid3d", "rigid_body"} <= set(available_controllers())
    cert = swarmpc.certify("paper_unicycle", controller="paper")
    assert cert["controller"] and len(cert["agents"]) == 3


def test_cli_runs_the_paper_scenario_under_the_dnmpc(tmp_path):
    exe = Path(sys.executable).with_name("swarmpc")
    out = tmp_path / "run"
    r = subprocess.run(
        [
            str(exe),
            "run",
            "paper_unicycle",
            "--policy",
            "dnmpc",
            "--controller",
            "paper",
            "--steps",
            "5",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert (out / "trajectory.json").is_file() and (out / "metrics.json").is_file()


def test_type_checkers_see_the_installed_stubs(tmp_path):
    # mypy (run from .venv, checking against this venv's packages) resolves `swarmpc` from
    # the installed package (PEP 561: py.typed), and with it the compiled module's types
    # from _core.pyi: a wrong call is an error, not Any.
    snippet = tmp_path / "use_swarmpc.py"
    snippet.write_text(
        "import swarmpc\n"
        "cfg = swarmpc.load_config('paper_unicycle')\n"
        "world = swarmpc.World(cfg)\n"
        "reveal_type(world.step_count)\n"
        "world.reset(seed='zero')\n"
    )
    r = subprocess.run(
        [
            os.environ["SWARMPC_MYPY_PYTHON"],
            "-m",
            "mypy",
            "--python-executable",
            sys.executable,
            "--strict",
            "--no-incremental",
            str(snippet),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    out = r.stdout + r.stderr
    assert 'Revealed type is "int"' in out or 'Revealed type is "builtins.int"' in out, out
    assert 'incompatible type "str"' in out and "seed" in out, out
    assert "missing library stubs" not in out and "py.typed" not in out, out


@pytest.mark.parametrize("name", ["paper_unicycle", "rigid3d_swap4.json"])
def test_shipped_scenarios_load_by_name(name):
    import swarmpc

    cfg = swarmpc.load_config(name)
    world = swarmpc.World(cfg)
    world.reset(seed=0)
    world.step(np.zeros((cfg.n_agents, cfg.n_input)))
    assert world.step_count == 1
