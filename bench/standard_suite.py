"""Learned against classical policies on the `standard` suite: a compact Markdown summary of
an evaluation folder (`swarmpc evaluate ... --out DIR`), or the evaluation and the summary.

    python bench/standard_suite.py --out runs/standard --seeds 5       # run, then summarise
    python bench/standard_suite.py --out runs/standard --summary-only  # summarise a finished run

The run is `swarmpc evaluate --suite standard --policies POLICIES --seeds K --out DIR`
(resumable: a re-run only adds missing episodes). The summary prints two tables from
`DIR/summary.csv`:
  1. per policy over all scenarios: success rate, hard-violation time of all kinds, hard
     violating substeps per kind, contacts, compute per control step (the mean act time
     of the policy), each mean with its 95 % bootstrap interval;
  2. per scenario, each policy's success rate.
This is a benchmark, not a test: it asserts nothing.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from pathlib import Path

POLICIES = "dnmpc,cbf_qp,goal_pd,zero,random,ppo:baselines/checkpoints,shielded:ppo:baselines/checkpoints"
KINDS = ("collision", "connectivity", "obstacle", "boundary")


def load(path: Path) -> dict[tuple[str, str, str], dict[str, str]]:
    rows: dict[tuple[str, str, str], dict[str, str]] = {}
    with path.open() as f:
        for r in csv.DictReader(f):
            rows[(r["scenario"], r["policy"], r["metric"])] = r
    return rows


def cell(r: dict[str, str] | None, digits: int = 2, scale: float = 1.0) -> str:
    if r is None or r["mean"] == "":
        return "–"
    m, lo, hi = (float(r[k]) * scale if r[k] != "" else float("nan") for k in ("mean", "ci_low", "ci_high"))
    if lo == hi == m:
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def summary(out: Path) -> str:
    rows = load(out / "summary.csv")
    policies = list(dict.fromkeys(p for (_, p, _) in rows))
    scenarios = [s for s in dict.fromkeys(s for (s, _, _) in rows) if s != "all"]
    n = rows.get(("all", policies[0], "success"), {}).get("n", "?")
    lines = [
        f"Over all {len(scenarios)} scenarios ({n} episodes per policy); mean [95 % bootstrap interval]:",
        "",
        "| policy | success | hard violation time [s] | "
        + " | ".join(f"{k} hard substeps" for k in KINDS)
        + " | contacts | compute per step [ms] |",
        "|---|" + "---|" * (4 + len(KINDS)),
    ]
    for p in policies:
        cells = [cell(rows.get(("all", p, "success"))), cell(rows.get(("all", p, "hard_violation_time")))]
        cells += [cell(rows.get(("all", p, f"{k}.hard_violating_substeps")), 1) for k in KINDS]
        cells += [cell(rows.get(("all", p, "contacts")), 1), cell(rows.get(("all", p, "act_mean")), 3)]
        lines.append(f"| `{p}` | " + " | ".join(cells) + " |")
    lines += ["", "Success rate per scenario:", "", "| scenario | " + " | ".join(f"`{p}`" for p in policies) + " |"]
    lines.append("|---|" + "---|" * len(policies))
    for s in scenarios:
        lines.append(f"| {s} | " + " | ".join(cell(rows.get((s, p, "success")), 2) for p in policies) + " |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("runs/standard"))
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--policies", default=POLICIES)
    ap.add_argument("--suite", default="standard")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--summary-only", action="store_true")
    args = ap.parse_args()
    if not args.summary_only:
        cmd = [sys.executable, "-m", "swarmpc", "evaluate", "--suite", args.suite, "--policies", args.policies]
        cmd += ["--seeds", str(args.seeds), "--out", str(args.out)]
        if args.workers:
            cmd += ["--workers", str(args.workers)]
        print("$", " ".join(cmd), flush=True)
        rc = subprocess.call(cmd)
        if rc != 0:
            return rc
    print(summary(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
