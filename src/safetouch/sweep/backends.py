"""Where a sweep's cases run: a local process pool (default) or a Ray cluster.

Cases travel in batches (one task runs several, so the per-task overhead stays small
against the work, benchmarks/bench_sweep.py); each case returns its row
(:func:`~safetouch.sweep.case.run_case`). A task that dies with its process (a
segfault, an ``os._exit``, a killed worker) is rerun one case per task; a case that
takes its process down alone is recorded as ``crash`` — the sweep goes on.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from safetouch.errors import SweepError

Row = dict[str, Any]
#: A task's work: (case files, per-case timeout s) → their rows.
BatchFn = Callable[[Sequence[str], float | None], list[Row]]
BACKENDS = ("process", "ray")


def run_batch(paths: Sequence[str], timeout_s: float | None) -> list[Row]:
    """The rows of the case files ``paths``, run one after the other (a task's work)."""
    from safetouch.sweep.case import run_case

    return [run_case(p, timeout_s) for p in paths]


def crash_row(path: str, error: str) -> Row:
    """The row of a case whose process died under it."""
    from pathlib import Path

    return {
        "case": Path(path).stem,
        "seed": None,
        "status": "crash",
        "passed": False,
        "error": error,
    }


#: The automatic batch size's upper end: a case is ≥ 1 s of work against a task's ~1 ms
#: round trip (benchmarks/bench_sweep.py), so a few cases per task are plenty, and an
#: interrupted sweep loses at most the batches in flight.
MAX_BATCH = 4


def batches(paths: Sequence[str], workers: int, size: int | None = None) -> list[list[str]]:
    """``paths`` in batches of ``size`` (None: about eight batches per worker, at most
    :data:`MAX_BATCH` cases each, so the pool stays busy to the end)."""
    if size is None:
        size = max(1, min(MAX_BATCH, len(paths) // (8 * max(1, workers))))
    return [list(paths[i : i + size]) for i in range(0, len(paths), size)]


def _terminate(pool: cf.ProcessPoolExecutor) -> None:
    """Stop the pool's worker processes now (their running cases are lost)."""
    procs = getattr(pool, "_processes", None) or {}
    for proc in list(procs.values()):
        proc.terminate()


class ProcessBackend:
    """A pool of ``workers`` local processes (spawned: a clean interpreter each) running
    ``fn`` (a module-level function, :func:`run_batch` unless a test swaps it)."""

    def __init__(self, workers: int, fn: BatchFn = run_batch) -> None:
        self.workers = max(1, workers)
        self.fn = fn

    def _pool(self, workers: int) -> cf.ProcessPoolExecutor:
        ctx = multiprocessing.get_context("spawn")
        return cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx)

    def run(self, work: list[list[str]], timeout_s: float | None) -> Iterator[list[Row]]:
        """Yield each batch's rows as it completes (in completion order)."""
        pending = list(reversed(work))
        suspects: list[str] = []
        while pending:
            pool = self._pool(self.workers)
            futures: dict[cf.Future[list[Row]], list[str]] = {}
            try:
                window = 2 * self.workers
                while pending or futures:
                    while pending and len(futures) < window:
                        b = pending.pop()
                        futures[pool.submit(self.fn, b, timeout_s)] = b
                    done, _ = cf.wait(futures, return_when=cf.FIRST_COMPLETED)
                    for f in done:
                        b = futures.pop(f)
                        try:
                            yield f.result()
                        except cf.process.BrokenProcessPool:
                            suspects += b
                    if suspects:  # the pool is broken: every batch in it is a suspect
                        for b in futures.values():
                            suspects += b
                        futures.clear()
                        break
            except BaseException:  # interrupted (Ctrl-C, the consumer stopped): no waiting
                _terminate(pool)
                raise
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
            yield from self._isolate(suspects, timeout_s)
            suspects = []

    def _isolate(self, paths: list[str], timeout_s: float | None) -> Iterator[list[Row]]:
        """Run ``paths`` one at a time in a pool of one: the case that breaks it crashed."""
        pool = None
        try:
            for p in paths:
                pool = pool or self._pool(1)
                try:
                    yield pool.submit(self.fn, [p], timeout_s).result()
                except cf.process.BrokenProcessPool as e:
                    yield [crash_row(p, f"the worker process died: {e}")]
                    pool.shutdown(wait=True)
                    pool = None
        finally:
            if pool is not None:
                pool.shutdown(wait=True)


class RayBackend:
    """Ray tasks, one per batch, on the cluster at ``address`` (None: a local Ray of
    ``workers`` CPUs, or the one already initialised in this process)."""

    def __init__(self, workers: int, address: str | None = None, fn: BatchFn = run_batch) -> None:
        try:
            import ray
        except ImportError as e:
            raise SweepError(
                "--backend ray needs Ray: pip install 'safetouch[ray]' (or use --backend process)"
            ) from e
        self.ray = ray
        if not ray.is_initialized():
            path = os.environ.get("PYTHONPATH")
            env = {"env_vars": {"PYTHONPATH": path}} if path else None
            if address:
                ray.init(address=address, runtime_env=env, log_to_driver=False)
            else:
                ray.init(num_cpus=max(1, workers), runtime_env=env, log_to_driver=False)
        self.task = ray.remote(max_retries=0)(fn)

    def run(self, work: list[list[str]], timeout_s: float | None) -> Iterator[list[Row]]:
        """Yield each batch's rows as it completes."""
        ray = self.ray
        refs = {self.task.remote(b, timeout_s): b for b in work}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                b = refs.pop(ref)
                try:
                    yield ray.get(ref)
                except (ray.exceptions.WorkerCrashedError, ray.exceptions.RayTaskError) as e:
                    if len(b) > 1:  # rerun one case per task to find the one that crashed
                        refs.update({self.task.remote([p], timeout_s): [p] for p in b})
                    else:
                        yield [crash_row(b[0], f"the Ray worker died: {type(e).__name__}")]


def make_backend(name: str, workers: int, address: str | None = None) -> Any:
    """The backend ``name`` (``process`` or ``ray``).

    Raises:
        SweepError: an unknown name, or Ray missing.
    """
    makers: dict[str, Callable[[], Any]] = {
        "process": lambda: ProcessBackend(workers),
        "ray": lambda: RayBackend(workers, address),
    }
    if name not in makers:
        raise SweepError(f"backend {name!r}: expected one of {', '.join(BACKENDS)}")
    return makers[name]()
