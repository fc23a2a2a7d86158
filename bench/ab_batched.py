"""A/B of two swarmpc builds on the batched env, with VMAS in the same rounds.

Each round times, in a rotated order and each in a fresh subprocess: build A and build B
(`VectorEnv`, 1024 envs, N = 4, without and with 2 obstacles in reach) and VMAS's
`navigation` (its better thread count of 1 and 2). A build is a directory that holds the
`swarmpc` package (the checkout's `env/`, or an unpacked wheel). Ratios are taken within
each round, so that both builds and the peer see the same moment of a shared machine.

    python bench/ab_batched.py --a /tmp/old_pkg --b env --peer-python /path/to/venv/bin/python

Build a baseline from another commit with `git worktree add /tmp/wt <commit>`, then
`maturin build --release -o /tmp/whl` there and unzip the wheel into a directory.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent

OURS = """
import sys
sys.path.insert(0, {bench!r})
import swarmpc
from throughput import light, vector_runner, window_rate
cfg = light(swarmpc.scenarios.random_scenario(4, int(sys.argv[1]), seed=0, model="unicycle"))
run, _ = vector_runner(cfg, int(sys.argv[2]), 30)
print(max(window_rate(run, 1.0) for _ in range(3)))
"""

PEER = """
import sys, time
sys.path.insert(0, {bench!r})
from throughput import vmas_runner, window_rate
best = 0.0
for t in (1, 2):
    run = vmas_runner(4, int(sys.argv[1]), 30, t)
    best = max(best, max(window_rate(run, 1.0) for _ in range(2)))
    time.sleep(0.3)
print(best)
"""


def window(python: str, code: str, path: str, args: list[str]) -> float:
    """Best agent-steps/s of one subprocess (the last line it prints), with the swarmpc
    package found in `path`."""
    env = {
        "OPENBLAS_NUM_THREADS": "1",
        "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
        "PYTHONPATH": str(Path(path).resolve()),
    }
    out = subprocess.run([python, "-c", code.format(bench=str(BENCH)), *args], env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"a timing subprocess failed:\n{out.stderr}")
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--a", required=True, help="directory holding build A's swarmpc package")
    ap.add_argument("--b", required=True, help="directory holding build B's swarmpc package")
    ap.add_argument("--peer-python", default=None, help="a Python with vmas and torch (none: no peer)")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--num-envs", type=int, default=1024)
    args = ap.parse_args()
    keys: list[tuple[str, int]] = [("A", 0), ("B", 0), ("A", 2), ("B", 2)]
    if args.peer_python:
        keys.append(("VMAS", 0))
    rates: dict[tuple[str, int], list[float]] = {k: [] for k in keys}
    for r in range(args.rounds):
        for k in keys[r % len(keys) :] + keys[: r % len(keys)]:
            if k[0] == "VMAS":
                # throughput.py, which holds the peer's runner, imports swarmpc too
                rates[k].append(window(args.peer_python, PEER, args.b, [str(args.num_envs)]))
            else:
                path = args.a if k[0] == "A" else args.b
                rates[k].append(window(sys.executable, OURS, path, [str(k[1]), str(args.num_envs)]))
        print(
            f"round {r}: " + ", ".join(f"{a} obst {o}: {v[-1] / 1e6:.3f}M" for (a, o), v in rates.items()), flush=True
        )
    print(f"\n{args.rounds} rounds; best window, and the per-round median [min, max] of each ratio")
    for obst in (0, 2):
        a, b = rates[("A", obst)], rates[("B", obst)]
        ba = sorted(y / x for x, y in zip(a, b))
        line = f"obstacles {obst}: A best {max(a) / 1e6:.3f}M, B best {max(b) / 1e6:.3f}M, B / A {statistics.median(ba):.2f} [{ba[0]:.2f}, {ba[-1]:.2f}]"
        if args.peer_python:
            peer = rates[("VMAS", 0)]
            for name, xs in (("A", a), ("B", b)):
                rs = sorted(x / p for x, p in zip(xs, peer))
                line += f"; {name} / VMAS {statistics.median(rs):.2f} [{rs[0]:.2f}, {rs[-1]:.2f}]"
        print(line)
    if args.peer_python:
        print(f"VMAS best {max(rates[('VMAS', 0)]) / 1e6:.3f}M agent-steps/s")


if __name__ == "__main__":
    main()
