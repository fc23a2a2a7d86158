"""``python -m baselines.shielded --inner SPEC --config FILE [--seed S] [--steps N]``:
one episode of any policy through the CBF-QP shield, its safety metrics as JSON."""

from __future__ import annotations

import sys

from ._episode import main

if __name__ == "__main__":
    sys.exit(main("shielded", None, __doc__ or ""))
