"""The stubs are part of the build: `_core.pyi` names exactly what `_core` exports."""

from __future__ import annotations

import ast
import inspect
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


def _stub_classes(tree: ast.Module) -> dict[str, ast.ClassDef]:
    return {n.name: n for n in tree.body if isinstance(n, ast.ClassDef) and not n.name.startswith("_")}


def _base_members(obj: type) -> set[str]:
    base = BaseException if issubclass(obj, BaseException) else object
    return set(dir(base))


def _raised_config_error() -> BaseException:
    try:
        _core.Config.from_json("{")
    except _core.ConfigError as e:
        return e
    raise AssertionError("a malformed config was accepted")


# Exceptions whose attributes are set on the instance when the core raises them.
RAISED = {"ConfigError": _raised_config_error}


def test_every_class_has_exactly_the_stub_members():
    tree = _stub_tree()
    classes = _stub_classes(tree)
    runtime_classes = {n for n in _public(dir(_core)) if isinstance(getattr(_core, n), type)}
    assert set(classes) == runtime_classes
    for name in sorted(classes):
        obj = getattr(_core, name)
        runtime = _public(dir(RAISED[name]() if name in RAISED else obj)) - _base_members(obj)
        stub = _stub_class_members(tree, name)
        assert runtime - stub == set(), f"{name}: in _core but missing from the stub"
        assert stub - runtime == set(), f"{name}: in the stub but missing from _core"


def _stub_params(fn: ast.FunctionDef) -> list[str]:
    a = fn.args
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
    return [n for n in names if n not in ("self", "cls")]


def _runtime_params(obj: object) -> list[str] | None:
    text = getattr(obj, "__text_signature__", None)
    if not text:
        return None
    sig = inspect.signature(obj)  # type: ignore[arg-type]
    return [p for p in sig.parameters if p not in ("self", "cls", "$self", "$cls")]


def test_every_function_and_method_has_the_stub_parameters():
    tree = _stub_tree()
    checked = 0
    targets: list[tuple[str, object, ast.FunctionDef]] = []
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and not node.name.startswith("_"):
            targets.append((node.name, getattr(_core, node.name), node))
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            cls = getattr(_core, node.name)
            for item in node.body:
                if isinstance(item, ast.FunctionDef) and (not item.name.startswith("_") or item.name == "__init__"):
                    decorators = {d.id for d in item.decorator_list if isinstance(d, ast.Name)}
                    if "property" in decorators:
                        continue
                    target = cls if item.name == "__init__" else inspect.getattr_static(cls, item.name)
                    target = getattr(target, "__func__", target)
                    targets.append((f"{node.name}.{item.name}", target, item))
    for label, obj, fn in targets:
        runtime = _runtime_params(obj)
        if runtime is None:
            continue
        assert runtime == _stub_params(fn), f"{label}: _core takes {runtime}, the stub says {_stub_params(fn)}"
        checked += 1
    assert checked >= 20, f"only {checked} signatures could be compared"


def test_package_exports():
    for name in [
        "load_config",
        "Config",
        "World",
        "ConfigError",
        "ActionError",
        "SwarmpcError",
        "scenarios",
        "__version__",
    ]:
        assert hasattr(swarmpc, name), name
    assert isinstance(swarmpc.__version__, str) and swarmpc.__version__
