"""Soak run: resident memory stays flat over long batched and DNMPC runs.

Two phases in one process:

1. `VectorEnv` with `randomize=True` (a fresh random scenario at every reset) and a short
   `max_cycles`, so envs finish and reset themselves inside `step()` all the time, plus an
   explicit `reset(indices=...)` of half the envs every 100 calls: `--batched-steps`
   env-steps in all (num_envs per `step()` call).
2. The DNMPC (`_core.Dnmpc`, the paper controller) on the paper scenario's `World`:
   `--dnmpc-steps` steps in episodes of `--episode` steps, world and controller reset
   between episodes.

Resident memory (VmRSS from /proc/self/status) is printed at intervals and at the end
of each phase. After a warm-up (the first `--warmup` fraction of each phase: allocator
pools, the boundary shape, solver buffers growing to their size), the growth to the
phase's end must stay below `--threshold-mb`; otherwise the script exits with status 1.

    python scripts/soak.py                      # 10^6 batched steps, 10^4 DNMPC steps
    python scripts/soak.py --batched-steps 20000 --dnmpc-steps 500   # a quick check
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import swarmpc
from swarmpc import _core
from swarmpc.vector import VectorEnv

REPO = Path(__file__).resolve().parents[1]


def rss_mb() -> float:
    """Resident set size of this process [MiB]."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status (Linux only)")


class Tracker:
    """RSS samples of one phase; the baseline is taken once the warm-up is over."""

    def __init__(self, name: str, total: int, warmup: float, samples: int = 10):
        self.name, self.total = name, total
        self.warmup_at = max(1, int(total * warmup))
        self.every = max(1, total // samples)
        self.next = self.every
        self.baseline: float | None = None
        self.peak = 0.0
        self.t0 = time.perf_counter()
        print(f"[{self.name}] start: {total} steps, RSS {rss_mb():.1f} MiB", flush=True)

    def update(self, done: int) -> None:
        if self.baseline is None and done >= self.warmup_at:
            self.baseline = rss_mb()
            print(f"[{self.name}] after warm-up ({done} steps): RSS {self.baseline:.1f} MiB", flush=True)
        if done >= self.next:
            self.next += self.every
            r = rss_mb()
            self.peak = max(self.peak, r)
            rate = done / (time.perf_counter() - self.t0)
            print(f"[{self.name}] {done:>9} steps  RSS {r:8.1f} MiB  ({rate:,.0f} steps/s)", flush=True)

    def finish(self) -> float:
        end = rss_mb()
        base = self.baseline if self.baseline is not None else end
        growth = end - base
        print(
            f"[{self.name}] end: RSS {end:.1f} MiB, after warm-up {base:.1f} MiB, growth {growth:+.1f} MiB, "
            f"peak {max(self.peak, end):.1f} MiB, {time.perf_counter() - self.t0:.0f} s",
            flush=True,
        )
        return growth


def batched(total: int, num_envs: int, max_cycles: int, warmup: float, seed: int) -> float:
    venv = VectorEnv(num_envs=num_envs, max_cycles=max_cycles, seed=seed, randomize=True)
    venv.reset(seed=seed)
    rng = np.random.default_rng(seed)
    calls = max(1, total // num_envs)
    track = Tracker("batched", calls * num_envs, warmup)
    half = list(range(0, num_envs, 2))
    resets = 0
    for k in range(calls):
        _obs, _rew, _term, _trunc, infos = venv.step(venv.sample_actions(rng))
        resets += int(infos["done"].sum())
        if k % 100 == 99:
            venv.reset(indices=half)
            resets += len(half)
        track.update((k + 1) * num_envs)
    print(f"[batched] {resets} env resets", flush=True)
    return track.finish()


def dnmpc(total: int, episode: int, warmup: float, seed: int) -> float:
    cfg = swarmpc.load_config(REPO / "configs" / "scenarios" / "paper_unicycle.json")
    controller = (REPO / "configs" / "controllers" / "paper_dnmpc.json").read_text()
    world = swarmpc.World(cfg)
    dn = _core.Dnmpc(cfg, controller)
    track = Tracker("dnmpc", total, warmup)
    done, ep = 0, 0
    while done < total:
        world.reset(seed + ep)
        dn.reset(seed + ep)
        for _ in range(min(episode, total - done)):
            u, _diag = dn.act(world)
            world.step(u)
            done += 1
            track.update(done)
        ep += 1
    print(f"[dnmpc] {ep} episodes", flush=True)
    return track.finish()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batched-steps", type=int, default=1_000_000, help="env-steps of the VectorEnv phase")
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--max-cycles", type=int, default=50, help="episode length of the batched envs")
    p.add_argument("--dnmpc-steps", type=int, default=10_000)
    p.add_argument("--episode", type=int, default=100, help="DNMPC episode length in steps")
    p.add_argument("--warmup", type=float, default=0.1, help="fraction of each phase before the baseline")
    p.add_argument("--threshold-mb", type=float, default=8.0, help="largest growth after warm-up [MiB]")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    print(f"swarmpc {swarmpc.__version__}, start RSS {rss_mb():.1f} MiB", flush=True)
    growth = {}
    if a.batched_steps > 0:
        growth["batched"] = batched(a.batched_steps, a.num_envs, a.max_cycles, a.warmup, a.seed)
    if a.dnmpc_steps > 0:
        growth["dnmpc"] = dnmpc(a.dnmpc_steps, a.episode, a.warmup, a.seed)
    bad = {k: g for k, g in growth.items() if g > a.threshold_mb}
    for k, g in growth.items():
        print(f"{k}: growth after warm-up {g:+.1f} MiB (limit {a.threshold_mb} MiB)")
    if bad:
        print(f"FAIL: memory grew beyond {a.threshold_mb} MiB in {', '.join(bad)}", file=sys.stderr)
        return 1
    print("OK: resident memory flat after warm-up")
    return 0


if __name__ == "__main__":
    sys.exit(main())
