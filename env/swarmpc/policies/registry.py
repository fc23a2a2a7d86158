"""Policies by spec string: ``name[:argument]``, the one way the CLI, the evaluation and
scripts name a policy.

- ``zero``, ``goal_pd``, ``random``, ``cbf_qp``: no argument;
- ``dnmpc`` or ``dnmpc:CONTROLLER`` (a controller name or JSON path; default ``auto``,
  the shipped controller suited to the scenario);
- ``shielded:<spec>``: any other spec's actions through the CBF-QP filter
  (``shielded:goal_pd``, ``shielded:random``, ``shielded:ppo:PATH``);
- plug-ins (:data:`LAZY_POLICIES`): ``ppo:PATH``, ``sac:PATH``, imported only when named,
  so that their heavy dependencies stay an optional extra.

The argument is everything after the first colon (a path may hold colons). Keyword
arguments of :func:`make_policy` go to the named policy's factory (for ``shielded:``,
``options`` goes to the filter and the rest to the inner policy).
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .base import Policy
from .dnmpc import DnmpcPolicy
from .random import RandomPolicy
from .shield import CbfQpPolicy, ShieldedPolicy
from .simple import GoalPDPolicy, ZeroPolicy


class PolicySpecError(ValueError):
    """A policy spec that names no policy or gives it the wrong argument."""


class PolicyDependencyError(ImportError):
    """A plug-in policy whose optional dependencies are not installed."""


@dataclass(frozen=True)
class LazyPolicy:
    """A plug-in policy imported when named: ``module.attr(argument, **kwargs)`` builds
    it. ``requires`` are the top-level modules it needs, from the pip extra ``extra``."""

    module: str
    attr: str
    extra: str
    requires: tuple[str, ...]
    arg_name: str = "PATH"
    help: str = ""


#: Built-in policies by name: each class builds with keyword arguments only.
POLICIES: dict[str, Callable[..., Policy]] = {
    "zero": ZeroPolicy,
    "goal_pd": GoalPDPolicy,
    "random": RandomPolicy,
    "dnmpc": DnmpcPolicy,
    "cbf_qp": CbfQpPolicy,
}

#: Spec arguments of the built-ins: name → (whether the argument is "optional" or
#: "required", its placeholder). Names not listed take none. ``shielded`` is a prefix
#: (not a policy of its own): ``shielded:SPEC`` wraps SPEC's policy.
ARGUMENTS: dict[str, tuple[str, str]] = {"dnmpc": ("optional", "CONTROLLER"), "shielded": ("required", "SPEC")}

#: Plug-ins that import their module (and its optional dependencies) only when named.
#: A learned-policy module provides ``attr(path, **kwargs) -> Policy``; add an entry
#: here (or call :func:`register_lazy_policy`) to make ``name:PATH`` loadable.
LAZY_POLICIES: dict[str, LazyPolicy] = {
    "ppo": LazyPolicy(
        "swarmpc.policies.learned", "load_ppo", "rl", ("torch", "stable_baselines3"), help="a PPO checkpoint"
    ),
    "sac": LazyPolicy(
        "swarmpc.policies.learned", "load_sac", "rl", ("torch", "stable_baselines3"), help="a SAC checkpoint"
    ),
}


def register_lazy_policy(name: str, entry: LazyPolicy) -> None:
    """Make ``name[:ARG]`` loadable through ``entry`` (replacing an entry of that name)."""
    if name in POLICIES:
        raise PolicySpecError(f"{name!r} is a built-in policy")
    LAZY_POLICIES[name] = entry


def policy_names() -> list[str]:
    """Every name a spec may start with."""
    return [*POLICIES, "shielded", *LAZY_POLICIES]


def parse_spec(spec: str) -> tuple[str, str | None]:
    """``(name, argument)`` of a spec, checked against the registry (nothing is built or
    imported); PolicySpecError names what is wrong."""
    if not isinstance(spec, str) or not spec.strip():
        raise PolicySpecError(f"a policy spec must be a non-empty string, got {spec!r}")
    name, sep, arg = spec.strip().partition(":")
    argument = arg if sep else None
    if name in POLICIES or name == "shielded":
        mode, placeholder = ARGUMENTS.get(name, ("none", ""))
        if mode == "none" and argument is not None:
            raise PolicySpecError(f"policy {name!r} takes no argument, got {spec!r}")
        if mode == "required" and not argument:
            raise PolicySpecError(f"policy {name!r} needs an argument: {name}:{placeholder}")
        if mode == "optional" and argument == "":
            raise PolicySpecError(f"policy {name!r}: empty {placeholder} after the colon in {spec!r}")
        if name == "shielded":
            assert argument is not None
            parse_spec(argument)
        return name, argument
    if name in LAZY_POLICIES:
        if not argument:
            raise PolicySpecError(f"policy {name!r} needs an argument: {name}:{LAZY_POLICIES[name].arg_name}")
        return name, argument
    close = difflib.get_close_matches(name, policy_names(), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise PolicySpecError(f"unknown policy {name!r} in {spec!r}{hint} (known: {', '.join(policy_names())})")


def _load_lazy(name: str, entry: LazyPolicy) -> Callable[..., Policy]:
    missing = [m for m in entry.requires if importlib.util.find_spec(m) is None]
    if missing:
        raise PolicyDependencyError(
            f"policy {name!r} needs {', '.join(missing)}, which this install lacks: "
            f"pip install 'swarmpc[{entry.extra}]'"
        )
    try:
        module = importlib.import_module(entry.module)
    except ModuleNotFoundError as e:
        if e.name is not None and entry.module.startswith(e.name):
            raise PolicyDependencyError(
                f"policy {name!r} comes from {entry.module}, which this install does not have"
            ) from e
        raise
    factory: Callable[..., Policy] = getattr(module, entry.attr)
    return factory


def make_policy(spec: str, **kwargs: Any) -> Policy:
    """A new policy from a spec (see the module docstring); PolicySpecError for a bad
    spec, PolicyDependencyError when a plug-in's optional extra is missing."""
    name, argument = parse_spec(spec)
    if name == "shielded":
        assert argument is not None
        options = kwargs.pop("options", None)
        return ShieldedPolicy(make_policy(argument, **kwargs), options)
    if name == "dnmpc" and argument is not None:
        return DnmpcPolicy(controller=argument, **kwargs)
    if name in POLICIES:
        return POLICIES[name](**kwargs)
    return _load_lazy(name, LAZY_POLICIES[name])(argument, **kwargs)
