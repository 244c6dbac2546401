"""Where the evaluations of a batch run: here, in local processes, or on a Dask cluster.

Every executor has `completed(fn, problem, points)`, yielding (position in the batch, result) as
each evaluation finishes, so the run can log it at once; the run puts the results back in batch
order, so the optimizer sees the same values whichever executor ran them. An evaluation whose
worker is lost (killed, out of memory) is run again, up to `retries` times, never dropped.
"""
from __future__ import annotations

import os
import sys


class ExecutorError(ValueError):
    """Evaluations could not be run (a worker lost more often than retries allow, no scheduler)."""


class SerialExecutor:
    name = "serial"

    def __init__(self):
        self.workers = 1

    def completed(self, fn, problem, points):
        for i, p in enumerate(points):
            yield i, fn(problem, p)

    def close(self):
        pass


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class ProcessExecutor:
    name = "processes"

    def __init__(self, processes: int | None = None, retries: int = 3):
        self.workers = processes or _cores()
        self.retries = retries
        self._pool = None

    def _start(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # fork: the workers inherit the loaded model and kernels instead of importing them again
        context = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        self._pool = ProcessPoolExecutor(self.workers, mp_context=context)

    def completed(self, fn, problem, points):
        from concurrent.futures import as_completed
        from concurrent.futures.process import BrokenProcessPool

        left = dict(enumerate(points))
        for attempt in range(self.retries + 1):
            if self._pool is None:
                self._start()
            futures = {self._pool.submit(fn, problem, p): i for i, p in left.items()}
            try:
                for fut in as_completed(futures):
                    i = futures[fut]
                    result = fut.result()
                    del left[i]
                    yield i, result
                return
            except BrokenProcessPool:  # a worker died: the pool is unusable, its unfinished work is run again
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None
                print(f"gaitsim optimize: a worker process was lost; running its {len(left)} unfinished "
                      f"evaluation(s) again (attempt {attempt + 2} of {self.retries + 1})", file=sys.stderr)
        raise ExecutorError(f"worker processes were lost {self.retries + 1} times in one batch; "
                            f"{len(left)} evaluation(s) could not be run")

    def close(self):
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


class DaskExecutor:
    """dask.distributed: a scheduler at `address`, or a LocalCluster of `workers` single-threaded
    worker processes. Lost workers' tasks are rescheduled by the scheduler; `retries` reruns an
    evaluation that raised on a worker (e.g. a worker killed mid-task)."""
    name = "dask"

    def __init__(self, address: str | None = None, workers: int | None = None, retries: int = 3):
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - distributed is a dependency
            raise ExecutorError(f"the dask executor needs the 'distributed' package ({exc})") from None
        self.retries = retries
        self.cluster = None
        try:
            if address:
                self.client = Client(address, timeout=30)
            else:
                self.cluster = LocalCluster(n_workers=workers or _cores(), threads_per_worker=1, processes=True,
                                            dashboard_address=None)
                self.client = Client(self.cluster)
        except (OSError, TimeoutError) as exc:
            raise ExecutorError(f"cannot reach the Dask scheduler {address or '(local cluster)'}: {exc}") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def completed(self, fn, problem, points):
        from distributed import as_completed

        # A task per few walks, not per walk: the scheduler's round trip per task is milliseconds,
        # as much as a tenth of a walk; four tasks a worker still balance the load.
        size = max(1, -(-len(points) // (4 * self.workers)))
        chunks = [list(range(k, min(k + size, len(points)))) for k in range(0, len(points), size)]
        # The problem travels inside each task (a few kB): scattered once, it would live on workers,
        # and a worker lost before its copy was replicated would take it with it (measured: the
        # tasks then fail as "already forgotten" instead of running again).
        futures = {self.client.submit(_evaluate_chunk, fn, problem, [points[i] for i in chunk], pure=False,
                                      retries=self.retries): chunk for chunk in chunks}
        for fut in as_completed(list(futures)):
            yield from zip(futures[fut], fut.result())

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _evaluate_chunk(fn, problem, points):
    return [fn(problem, p) for p in points]


def make(kind: str, processes: int | None = None, scheduler: str | None = None):
    if kind == "serial":
        return SerialExecutor()
    if kind == "processes":
        return ProcessExecutor(processes)
    if kind == "dask":
        return DaskExecutor(scheduler, processes)
    raise ValueError(f"executor must be serial, processes or dask, got {kind!r}")
