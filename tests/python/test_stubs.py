"""The stubs are part of the build: `_core.pyi` names exactly what `_core` exports."""

from __future__ import annotations

import ast
from pathlib import Path

import swarmpc
from swarmpc import _core

STUB = Path(swarmpc.__file__).with_name("_core.pyi")


def _stub_tree() -> ast.Module:
    return ast.parse(STUB.read_text(encoding="utf-8"))


def _public(names):
    return {n for n in names if not n.startswith("_")}


def _stub_module_names(tree: ast.Module) -> set[str]:
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    return _public(names)


def _stub_class_members(tree: ast.Module, name: str) -> set[str]:
    (cls,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == name]
    names = set()
    for node in cls.body:
        if isinstance(node, ast.FunctionDef):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return _public(names)


def test_stub_and_marker_ship_in_the_package():
    assert STUB.is_file()
    assert STUB.with_name("py.typed").is_file()


def test_every_public_name_of_core_is_in_the_stub_and_vice_versa():
    runtime = _public(dir(_core))
    stub = _stub_module_names(_stub_tree())
    assert runtime - stub == set(), "in _core but missing from _core.pyi"
    assert stub - runtime == set(), "in _core.pyi but missing from _core"


def test_class_members_match_the_stub():
    tree = _stub_tree()
    for name in ("Config", "World"):
        runtime = _public(dir(getattr(_core, name))) - set(dir(object))
        stub = _stub_class_members(tree, name)
        assert runtime - stub == set(), f"{name}: in _core but missing from the stub"
        assert stub - runtime == set(), f"{name}: in the stub but missing from _core"


def test_package_exports():
    for name in ["load_config", "Config", "World", "ConfigError", "ActionError", "SwarmpcError",
                 "scenarios", "__version__"]:
        assert hasattr(swarmpc, name), name
    assert isinstance(swarmpc.__version__, str) and swarmpc.__version__
