"""Policies: the protocol, the reference laws, the DNMPC, the CBF-QP filter and the
shield, and a registry that builds any of them from a spec string (``make_policy``)."""

from __future__ import annotations

from .base import Diagnostics, Policy
from .dnmpc import DnmpcPolicy
from .random import RandomPolicy
from .registry import (
    ARGUMENTS,
    LAZY_POLICIES,
    POLICIES,
    LazyPolicy,
    PolicyDependencyError,
    PolicySpecError,
    make_policy,
    parse_spec,
    policy_names,
    register_lazy_policy,
)
from .shield import CbfQpPolicy, ShieldedPolicy
from .simple import GoalPDPolicy, ZeroPolicy

__all__ = [
    "ARGUMENTS",
    "LAZY_POLICIES",
    "POLICIES",
    "CbfQpPolicy",
    "Diagnostics",
    "DnmpcPolicy",
    "GoalPDPolicy",
    "LazyPolicy",
    "Policy",
    "PolicyDependencyError",
    "PolicySpecError",
    "RandomPolicy",
    "ShieldedPolicy",
    "ZeroPolicy",
    "make_policy",
    "parse_spec",
    "policy_names",
    "register_lazy_policy",
]
