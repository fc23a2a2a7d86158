"""Throughput of swarmpc's RL front against peers measured in the same run, same machine.

    python bench/throughput.py            # everything (about 2-3 minutes on 2 cores)
    python bench/throughput.py --quick    # shorter timings

Prints agent-steps per second of
  1. swarmpc's parallel PettingZoo API (N = 3 and 10, random actions sampled up front)
     against MPE2's simple_spread_v3.parallel_env with the same N (continuous actions);
  2. swarmpc.VectorEnv with 1024 envs against VMAS's `navigation` scenario on CPU with 1024
     envs: same N (4, VMAS's default), control period 0.1 s, 2 physics substeps, 12 lidar
     rays, no obstacles (VMAS's navigation has none);
and the ratio swarmpc / peer (with the memory per world of the VectorEnv), then a scaling
table of the cost of one world step for N = 3, 10, 100, 1000 agents, split into the world
(plant integration, exact margins, contacts, sensing) and the task (observations +
rewards); bench/scale.py measures N up to 10,000.

A peer that is not installed is reported as such (install the `bench` extra: mpe2, vmas);
no number is ever made up. This is a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

import numpy as np
import swarmpc
from swarmpc import _core, navigation_v0


def light(cfg: swarmpc.Config, substeps: int = 2, rays: int = 12) -> dict:
    """The config with VMAS-like timing: h = 0.1 s, `substeps` physics steps, `rays` rays."""
    d = json.loads(cfg.to_json())
    d["timing"] = {"control_period": 0.1, "substeps": substeps}
    d["sensing"] = dict(d.get("sensing", {}), rays=rays)
    return d


def grid_scenario(n: int, substeps: int = 2, rays: int = 12) -> dict:
    """n unicycles on a square grid (spacing 1.5 m, r 0.5, d 2.0: every agent has grid
    neighbours), each driving 3 m along +x; for the scaling table (the random generator's
    rejection sampling is slow at n = 1000)."""
    cols = math.ceil(math.sqrt(n))
    pts = [((k % cols) * 1.5, (k // cols) * 1.5) for k in range(n)]
    cx = sum(p[0] for p in pts) / n
    cy = sum(p[1] for p in pts) / n
    agents = [
        {
            "name": f"agent_{k}",
            "radius": 0.5,
            "sensing_range": 2.0,
            "detection_range": 4.0,
            "dynamics": {"model": "unicycle"},
            "input_bound": 5.0,
            "initial": [x - cx - 1.5, y - cy, 0.0],
            "goal": [x - cx + 1.5, y - cy, 0.0],
        }
        for k, (x, y) in enumerate(pts)
    ]
    radius = math.hypot(cols * 1.5 / 2 + 3.0, cols * 1.5 / 2) + 3.0
    return {
        "name": f"grid{n}",
        "workspace": {"center": [0.0, 0.0, 0.0], "radius": radius},
        "obstacles": [],
        "agents": agents,
        "timing": {"control_period": 0.1, "substeps": substeps},
        "sensing": {"rays": rays},
        "episode": {"duration": 1000.0},
    }


def timed(fn, min_time: float, windows: int = 3) -> tuple[float, int]:
    """Best rate over `windows` windows of at least min_time / windows s each, fn()
    returning the agent-steps it did. The best window is the least disturbed by other
    load on the machine (this benchmark is meant for shared 2-core machines too)."""
    fn()  # warm-up
    best, total = 0.0, 0
    for _ in range(windows):
        done, t0 = 0, time.perf_counter()
        while True:
            done += fn()
            dt = time.perf_counter() - t0
            if dt >= min_time / windows:
                break
        best, total = max(best, done / dt), total + done
    return best, total


def bench_parallel_api(make_env, steps: int, min_time: float) -> float:
    env = make_env()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    agents = env.possible_agents
    spaces = {a: env.action_space(a) for a in agents}
    plan = [
        {a: rng.uniform(spaces[a].low, spaces[a].high).astype(spaces[a].dtype) for a in agents} for _ in range(steps)
    ]

    def run():
        n = 0
        for actions in plan:
            if not env.agents:
                env.reset()
            live = env.agents
            env.step({a: actions[a] for a in live})
            n += len(live)
        return n

    return timed(run, min_time)[0]


def swarmpc_parallel(cfg, max_cycles: int):
    return lambda: navigation_v0.parallel_env(config=cfg, max_cycles=max_cycles)


def mpe2_parallel(n: int, max_cycles: int):
    # mpe2 1.2 ships simple_spread as v4, earlier releases as v3 (same task and API).
    try:
        from mpe2 import simple_spread_v4 as simple_spread
    except ImportError:
        from mpe2 import simple_spread_v3 as simple_spread

    return lambda: simple_spread.parallel_env(N=n, max_cycles=max_cycles, continuous_actions=True)


def rss_bytes() -> int | None:
    """Resident set size of this process (Linux /proc), None elsewhere."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return None


def vector_runner(cfg, num_envs: int, steps: int):
    """(run, bytes per world): run() steps a VectorEnv through `steps` sampled actions and
    returns the agent-steps done; the memory is the growth of the resident set from before
    the VectorEnv's construction to after a first run, divided by num_envs."""
    before = rss_bytes()
    venv = swarmpc.VectorEnv(cfg, num_envs=num_envs, seed=0, max_cycles=100)
    venv.reset()
    rng = np.random.default_rng(0)
    plan = [venv.sample_actions(rng) for _ in range(steps)]
    n = venv.num_envs * venv.n_agents

    def run():
        for a in plan:
            venv.step(a)
        return len(plan) * n

    run()  # warm-up
    after = rss_bytes()
    plan_bytes = sum(a.nbytes for a in plan)
    per_world = (after - before - plan_bytes) / num_envs if before is not None and after is not None else None
    return run, per_world


def window_rate(fn, seconds: float) -> float:
    """Rate of fn() (which returns the agent-steps it did) over one window of at least
    `seconds`."""
    done, t0 = 0, time.perf_counter()
    while True:
        done += fn()
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return done / dt


def kib(x: float | None) -> str:
    return "n/a" if x is None else f"{x / 1024:.1f} KiB"


def vmas_runner(n_agents: int, num_envs: int, steps: int, threads: int):
    """run() steps VMAS's navigation through `steps` sampled actions with `threads` torch
    threads and returns the agent-steps done."""
    import torch
    import vmas

    # Flush denormals (VMAS's damped velocities decay into them, slowing CPU math
    # many-fold) and pin the thread count per window: both in the peer's favour.
    torch.set_flush_denormal(True)
    env = vmas.make_env(
        "navigation",
        num_envs=num_envs,
        device="cpu",
        continuous_actions=True,
        seed=0,
        n_agents=n_agents,
        n_lidar_rays=12,
        max_steps=100,
    )
    env.reset()
    g = torch.Generator().manual_seed(0)
    plan = [[torch.rand((num_envs, 2), generator=g) * 2 - 1 for _ in range(n_agents)] for _ in range(steps)]

    def run():
        torch.set_num_threads(threads)
        for actions in plan:
            _, _, dones, _ = env.step(actions)
            if dones.all():
                env.reset()
            elif dones.any():
                for i in torch.nonzero(dones).flatten().tolist():
                    env.reset_at(i)
        return len(plan) * num_envs * n_agents

    assert env.world.dt == 0.1 and env.world._substeps == 2, "VMAS navigation: dt 0.1, 2 substeps"
    run()  # warm-up
    return run


def scaling_row(n: int, steps: int) -> dict:
    cfg = swarmpc.load_config(grid_scenario(n))
    world = swarmpc.World(cfg)
    task = _core.Task(world, json.dumps({"max_cycles": 10**6}))
    task.reset(world, 0)
    rng = np.random.default_rng(0)
    u = [rng.uniform(-1, 1, (n, 2)) for _ in range(steps)]
    world.step(u[0])
    t0 = time.perf_counter()
    for a in u:
        world.step(a)
    t_world = (time.perf_counter() - t0) / steps
    task.step(world, u[0])
    t0 = time.perf_counter()
    for a in u:
        task.step(world, a)
    t_task = (time.perf_counter() - t0) / steps
    return {"n": n, "world_ms": 1e3 * t_world, "task_ms": 1e3 * t_task, "us_per_agent_step": 1e6 * t_task / n}


def step_time(cfg: dict, steps: int, observe_only: bool = False) -> float:
    """Seconds per Task.step (or per Task.observe) of one world."""
    world = swarmpc.World(swarmpc.load_config(cfg))
    task = _core.Task(world, json.dumps({"max_cycles": 10**6}))
    task.reset(world, 0)
    n = world.n_agents
    u = np.random.default_rng(0).uniform(-1, 1, (steps, n, 2))
    task.step(world, u[0])
    t0 = time.perf_counter()
    for a in u:
        task.observe(world) if observe_only else task.step(world, a)
    return (time.perf_counter() - t0) / steps


def breakdown(n: int, steps: int) -> dict:
    """Where a step's time goes, by difference: one physics substep (plant integration +
    the exact margins), the observations (local views), and the rest (fixed per control
    step: rewards, report, conversion)."""
    total = step_time(grid_scenario(n, 2, 12), steps)
    one_sub = step_time(grid_scenario(n, 1, 12), steps)
    obs = step_time(grid_scenario(n, 2, 12), steps, observe_only=True)
    sub = total - one_sub
    return {"total": total, "substep": sub, "observe": obs, "rest": total - 2 * sub - obs}


def ratio(a: float | None, b: float | None) -> str:
    return f"{a / b:.2f}x" if a and b else "n/a"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter timings")
    ap.add_argument("--num-envs", type=int, default=1024)
    args = ap.parse_args()
    t_min = 0.5 if args.quick else 2.0
    steps = 100 if args.quick else 300

    print(
        f"# swarmpc {swarmpc.__version__} throughput, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}"
    )
    peers = {}
    for name in ("mpe2", "vmas", "torch"):
        try:
            mod = __import__(name)
            peers[name] = getattr(mod, "__version__", "?")
        except Exception as e:
            peers[name] = None
            print(f"# peer {name} not available ({type(e).__name__}: {e}); its rows print n/a")
    print("# peers: " + ", ".join(f"{k} {v}" for k, v in peers.items() if v))

    paper = swarmpc.load_config(navigation_v0.NavigationConfig().load())
    n10 = swarmpc.scenarios.random_scenario(10, 2, seed=0, model="unicycle")
    print("\n## 1. single-env parallel API, agent-steps/s (random actions sampled up front)")
    print(f"{'case':44s} {'swarmpc':>12s} {'MPE2':>12s} {'ratio':>8s}")
    for label, n, cfgs in [
        ("N=3 paper scenario (10 substeps, 64 rays)", 3, paper),
        ("N=3 paper scenario (2 substeps, 12 rays)", 3, light(paper)),
        ("N=10 random scenario (10 substeps, 64 rays)", 10, n10),
        ("N=10 random scenario (2 substeps, 12 rays)", 10, light(n10)),
    ]:
        ours = bench_parallel_api(swarmpc_parallel(cfgs, 100), steps, t_min)
        peer = bench_parallel_api(mpe2_parallel(n, 25), steps, t_min) if peers["mpe2"] else None
        print(f"{label:44s} {ours:12.0f} {peer if peer is None else round(peer):>12} {ratio(ours, peer):>8s}")

    print(f"\n## 2. batched, {args.num_envs} envs, N=4, h 0.1 s, 2 substeps, 12 rays, agent-steps/s")
    b_steps = 10 if args.quick else 30
    nav4 = light(swarmpc.scenarios.random_scenario(4, 0, seed=0, model="unicycle"))
    # swarmpc's rays sense obstacles only and are skipped when none is within reach, while
    # VMAS's lidar senses agents: the same with 2 obstacles, so that rays do work.
    nav4o = light(swarmpc.scenarios.random_scenario(4, 2, seed=0, model="unicycle"))
    run_ours, mem = vector_runner(nav4, args.num_envs, b_steps)
    run_obst, mem_o = vector_runner(nav4o, args.num_envs, b_steps)
    contenders = {"ours": run_ours, "obstacles": run_obst}
    # torch's OpenMP threads spin at barriers: on a loaded machine one thread can beat
    # all cores, so both are measured and the better one is the peer's figure.
    threads = sorted({1, os.cpu_count() or 1})
    if peers["vmas"]:
        for t in threads:
            contenders[f"vmas{t}"] = vmas_runner(4, args.num_envs, b_steps, t)
    # Interleaved windows: every round times each contender once (in a rotated order), so
    # that swarmpc and VMAS see the same machine; a ratio is taken within each round.
    rounds = 3 if args.quick else 7
    seconds = 0.4 if args.quick else 1.0
    rates: dict[str, list[float]] = {k: [] for k in contenders}
    keys = list(contenders)
    for r in range(rounds):
        for k in keys[r % len(keys) :] + keys[: r % len(keys)]:
            rates[k].append(window_rate(contenders[k], seconds))
            if k.startswith("vmas"):
                time.sleep(0.3)  # let torch's spinning OpenMP threads park before the next window
    print(f"{rounds} rounds of interleaved {seconds:.1f} s windows; best window, and median [min, max] over the rounds")
    print(f"{'swarmpc.VectorEnv, no obstacles (rayon)':44s} {max(rates['ours']):12.0f}   memory per world {kib(mem)}")
    print(
        f"{'swarmpc.VectorEnv, 2 obstacles (rays cast)':44s} {max(rates['obstacles']):12.0f}   memory per world {kib(mem_o)}"
    )
    if peers["vmas"]:
        for t in threads:
            print(f"{f'VMAS navigation (CPU, torch, {t} thread(s))':44s} {max(rates[f'vmas{t}']):12.0f}")
        peer = [max(rates[f"vmas{t}"][r] for t in threads) for r in range(rounds)]
        for key, label, target in (("ours", "", 8.0), ("obstacles", " (2 obstacles)", 5.0)):
            per_round = sorted(o / p for o, p in zip(rates[key], peer))
            med = float(np.median(per_round))
            print(
                f"{f'ratio swarmpc{label} / best VMAS':44s} {med:11.2f}x   [{per_round[0]:.2f}, {per_round[-1]:.2f}] "
                f"(target >= {target:.0f}x: {'met' if med >= target else 'missed'})"
            )
    else:
        print(f"{'VMAS navigation':44s} {'n/a':>12s}")

    print("\n## 3. scaling: one world step (grid of unicycles, 2 substeps, 12 rays)")
    print(f"{'N':>6s} {'world ms':>10s} {'world+task ms':>14s} {'us/agent-step':>14s}")
    for n in (3, 10, 100, 1000):
        r = scaling_row(n, 200 if n <= 10 else (50 if n <= 100 else 5))
        print(f"{r['n']:6d} {r['world_ms']:10.3f} {r['task_ms']:14.3f} {r['us_per_agent_step']:14.2f}")
    print(
        "(world ms: World.step through the binding, which also builds its report dict; "
        "world+task ms: Task.step, world step plus observations and rewards, arrays out)"
    )

    print(
        "\n## 4. where a step goes (by difference; grid of unicycles, 2 substeps, no obstacles "
        "in reach so no rays are cast), ms"
    )
    print(f"{'N':>6s} {'total':>8s} {'1 substep':>10s} {'observations':>13s} {'rest':>8s}")
    for n in (4, 100, 1000):
        b = breakdown(n, 300 if n <= 10 else (40 if n <= 100 else 4))
        print(
            f"{n:6d} "
            + " ".join(f"{1e3 * b[k]:{w}.3f}" for k, w in (("total", 8), ("substep", 10), ("observe", 13), ("rest", 8)))
        )


if __name__ == "__main__":
    main()
