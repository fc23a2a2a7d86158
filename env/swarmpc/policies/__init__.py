"""Policies: the protocol, the reference laws, the DNMPC, and a name registry for the CLI."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .base import Policy
from .dnmpc import DnmpcPolicy
from .simple import GoalPDPolicy, ZeroPolicy

#: Policy names accepted by `swarmpc simulate --policy` and :func:`make_policy`.
POLICIES: dict[str, Callable[..., Policy]] = {
    "zero": ZeroPolicy,
    "goal_pd": GoalPDPolicy,
    "dnmpc": DnmpcPolicy,
}


def make_policy(name: str, **kwargs: Any) -> Policy:
    """A new policy by registry name (see :data:`POLICIES`)."""
    try:
        factory = POLICIES[name]
    except KeyError:
        raise ValueError(f"unknown policy {name!r}; expected one of: {', '.join(POLICIES)}") from None
    return factory(**kwargs)


__all__ = ["POLICIES", "DnmpcPolicy", "GoalPDPolicy", "Policy", "ZeroPolicy", "make_policy"]
