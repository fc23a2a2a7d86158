"""``python -m baselines.cbf_qp --config FILE [--seed S] [--steps N] [--options JSON]``:
one episode of the CBF-QP filter on goal_pd, its safety metrics as JSON."""

from __future__ import annotations

import sys

from ._episode import main

if __name__ == "__main__":
    sys.exit(main("cbf_qp", None, __doc__ or ""))
