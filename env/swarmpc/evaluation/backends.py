"""Where episodes run: in this process (``workers=1``), in spawned worker processes
(``local``, `concurrent.futures` with the spawn start method, safe on every platform and
with the Rust core's threads), or on a Ray cluster (``ray``; a local one unless
``RAY_ADDRESS`` or ``address`` names another). Every backend yields finished records in
completion order; the caller writes them as they come, so an interrupted sweep keeps
what it finished. Results do not depend on the backend: an episode is a pure function
of its task.

The progress bar (stderr) is tqdm's when tqdm is installed, else a small built-in one
with the rate and the ETA.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, TextIO

from .run import EpisodeTask, run_episode

BACKENDS = ("local", "ray")
RAY_INSTALL_HINT = (
    "the ray backend needs Ray, which is not installed here: pip install 'swarmpc[ray]' "
    "(or pip install 'ray>=2.60') into the environment that runs the sweep"
)


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


class Progress:
    """``done/total`` with rate and ETA on stderr; redraws in place on a terminal, and
    prints at most one line per 10 % elsewhere."""

    def __init__(self, total: int, desc: str = "episodes", stream: TextIO | None = None, enabled: bool = True) -> None:
        self.total, self.desc, self.done = total, desc, 0
        self.stream = stream or sys.stderr
        self.enabled = enabled and total > 0
        self.start = time.monotonic()
        self._tqdm: Any = None
        self._last_decile = -1
        if self.enabled:
            try:
                from tqdm import tqdm  # type: ignore[import-untyped,unused-ignore]

                self._tqdm = tqdm(total=total, desc=desc, unit="ep", file=self.stream, smoothing=0.1)
            except ImportError:
                self._draw()

    def update(self, n: int = 1) -> None:
        self.done += n
        if not self.enabled:
            return
        if self._tqdm is not None:
            self._tqdm.update(n)
        else:
            self._draw()

    def _draw(self) -> None:
        elapsed = time.monotonic() - self.start
        frac = self.done / self.total
        eta = elapsed / self.done * (self.total - self.done) if self.done else None
        width = 24
        bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
        text = (
            f"{self.desc} [{bar}] {self.done}/{self.total} {100 * frac:3.0f}%  elapsed {_clock(elapsed)}  "
            f"ETA {_clock(eta) if eta is not None else '?'}"
        )
        if self.stream.isatty():
            self.stream.write("\r" + text + ("\n" if self.done == self.total else ""))
        elif int(10 * frac) != self._last_decile:
            self._last_decile = int(10 * frac)
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self._tqdm is not None:
            self._tqdm.close()


def _clock(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


#: Thread pools of the math libraries a policy may bring (torch, NumPy's BLAS), pinned to one
#: thread in each spawned worker unless the caller set them: K workers then use K cores
#: instead of fighting over them (a learned policy's step got 5-10x slower that way).
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def _one_thread_per_worker() -> None:
    """Worker initializer: runs before the worker imports torch or NumPy's BLAS."""
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


def run_local(tasks: Sequence[EpisodeTask], workers: int) -> Iterator[dict[str, Any]]:
    """The tasks in this process (``workers`` 1) or in ``workers`` spawned processes."""
    if workers <= 1 or len(tasks) <= 1:
        for t in tasks:
            yield run_episode(t)
        return
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=min(workers, len(tasks)), mp_context=ctx, initializer=_one_thread_per_worker
    ) as pool:
        pending: set[Future[dict[str, Any]]] = {pool.submit(run_episode, t) for t in tasks}
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    yield f.result()
        finally:
            for f in pending:
                f.cancel()


def import_ray() -> Any:
    try:
        import ray  # type: ignore[import-not-found,unused-ignore]
    except ImportError:
        raise ImportError(RAY_INSTALL_HINT) from None
    return ray


def run_ray(tasks: Sequence[EpisodeTask], workers: int | None, address: str | None = None) -> Iterator[dict[str, Any]]:
    """The tasks as Ray tasks (one CPU each). Connects to ``address`` (else
    ``$RAY_ADDRESS``, else starts a local cluster of ``workers`` CPUs) unless Ray is
    already initialised; a cluster started here is shut down at the end."""
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        addr = address or os.environ.get("RAY_ADDRESS")
        if addr:
            kwargs["address"] = addr
        elif workers:
            kwargs["num_cpus"] = workers
        ray.init(**kwargs)
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_episode)
        pending = [remote.remote(t) for t in tasks]
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            for ref in finished:
                yield ray.get(ref)
    finally:
        if started:
            ray.shutdown()


def run_tasks(
    tasks: Sequence[EpisodeTask], backend: str = "local", workers: int | None = None, address: str | None = None
) -> Iterator[dict[str, Any]]:
    """Dispatch to a backend (see the module doc)."""
    if backend == "local":
        return run_local(tasks, default_workers() if workers is None else workers)
    if backend == "ray":
        return run_ray(tasks, workers, address)
    raise ValueError(f"unknown backend {backend!r}; expected one of: {', '.join(BACKENDS)}")


__all__ = ["BACKENDS", "Progress", "default_workers", "import_ray", "run_local", "run_ray", "run_tasks"]
