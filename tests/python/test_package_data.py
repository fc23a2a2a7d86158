"""The package ships the repository's configs: env/swarmpc/data/ holds byte-identical
copies of configs/scenarios and configs/controllers (scripts/sync_package_data.py), and
names resolve to them."""

from __future__ import annotations

import pytest
import swarmpc
from conftest import REPO, load_script
from swarmpc.controllers import available_controllers, resolve_controller
from swarmpc.scenarios import DATA_DIR, available_scenarios, find_scenario


def test_package_data_is_identical_to_configs():
    sync = load_script("sync_package_data")
    assert sync.differences() == [], "run: python scripts/sync_package_data.py"
    for sub in sync.MIRRORED:
        assert sorted(p.name for p in (REPO / "configs" / sub).glob("*.json")), sub


def test_the_check_sees_a_changed_copy(tmp_path, monkeypatch):
    sync = load_script("sync_package_data")
    for sub in sync.MIRRORED:
        (tmp_path / "src" / sub).mkdir(parents=True)
        (tmp_path / "dst" / sub).mkdir(parents=True)
    (tmp_path / "src" / "scenarios" / "a.json").write_text("{}")
    (tmp_path / "dst" / "scenarios" / "a.json").write_text("{ }")
    (tmp_path / "src" / "controllers" / "b.json").write_text("{}")
    (tmp_path / "dst" / "controllers" / "c.json").write_text("{}")
    monkeypatch.setattr(sync, "SOURCE", tmp_path / "src")
    monkeypatch.setattr(sync, "TARGET", tmp_path / "dst")
    assert len(sync.differences()) == 3
    sync.sync()
    assert sync.differences() == []


def test_names_resolve_to_the_package_data_first():
    assert find_scenario("paper_unicycle") == (DATA_DIR / "scenarios" / "paper_unicycle.json").resolve()
    assert find_scenario("rigid3d_swap4.json").parent == (DATA_DIR / "scenarios").resolve()
    assert {"paper_unicycle", "rigid3d_swap4", "rigid3d_gravity_ring8"} <= set(available_scenarios())
    assert {"paper", "rigid3d", "rigid_body", "paper_dnmpc_authors_code"} <= set(available_controllers())
    text, label = resolve_controller("paper")
    assert label == "paper" and text == (REPO / "configs" / "controllers" / "paper_dnmpc.json").read_text()
    cfg = swarmpc.load_config("paper_unicycle")
    assert cfg.to_json() == swarmpc.load_config(REPO / "configs" / "scenarios" / "paper_unicycle.json").to_json()


def test_an_unknown_name_lists_the_shipped_ones(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(FileNotFoundError, match="paper_unicycle"):
        find_scenario("paper_unicyle")
    with pytest.raises(swarmpc.ConfigError, match=r"cannot read paper_unicyle.*shipped scenario.*paper_unicycle"):
        swarmpc.load_config("paper_unicyle")
    # A path with a folder part is never looked up by name.
    with pytest.raises(swarmpc.ConfigError, match="cannot read"):
        swarmpc.load_config("nowhere/paper_unicycle.json")


def test_a_file_in_the_working_directory_wins_over_the_shipped_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper_unicycle").write_text("{")
    with pytest.raises(swarmpc.ConfigError, match="paper_unicycle"):
        swarmpc.load_config("paper_unicycle")


def test_scenario_folder_from_the_environment(tmp_path, monkeypatch):
    src = REPO / "configs" / "scenarios" / "rigid3d_swap4.json"
    (tmp_path / "mine.json").write_text(src.read_text())
    monkeypatch.setenv("SWARMPC_SCENARIOS", str(tmp_path))
    assert find_scenario("mine") == (tmp_path / "mine.json").resolve()
    assert swarmpc.load_config("mine").n_agents == 4
