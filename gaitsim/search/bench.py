"""`gaitsim bench-search`: what each executor costs per evaluation beyond the walk itself.

The same walks (the start of the default space, each nudged by a different tiny amount so that no
layer can cache a result) run serially, on local processes and on a Dask LocalCluster with as many
single-threaded workers; each executor's wall time is reported with its overhead per evaluation,
workers x wall / n - (the serial time of one walk), and the Dask / processes ratio."""
from __future__ import annotations

import time

import numpy as np


def bench_executors(evaluations: int = 1000, workers: int = 2, serial_evaluations: int = 40, progress=print) -> dict:
    from ..walking.trajectories import load_trajectories
    from ..walking.walker import load_walk_settings
    from .executors import DaskExecutor, ProcessExecutor, SerialExecutor
    from .objective import Problem, evaluate
    from .space import load_space

    traj, settings = load_trajectories(), load_walk_settings()
    problem = Problem(load_space(None, traj, settings), traj, settings)
    rng = np.random.default_rng(0)
    points = [problem.space.start + 1e-9 * problem.space.scale * rng.standard_normal(problem.space.size)
              for _ in range(evaluations)]
    out = {"evaluations": evaluations, "workers": workers}

    def timed(executor, pts):
        t0 = time.perf_counter()
        try:
            n = sum(1 for _ in executor.completed(evaluate, problem, pts))
        finally:
            executor.close()
        assert n == len(pts)
        return time.perf_counter() - t0

    evaluate(problem, points[0])  # the model's first load is not a walk's cost
    serial = timed(SerialExecutor(), points[:serial_evaluations]) / serial_evaluations
    out["serial_s_per_evaluation"] = serial
    progress(f"serial: {1e3 * serial:.1f} ms a walk ({serial_evaluations} walks)")
    for name, make in (("processes", lambda: ProcessExecutor(workers)), ("dask", lambda: DaskExecutor(workers=workers))):
        t_start = time.perf_counter()
        ex = make()
        startup = time.perf_counter() - t_start
        wall = timed(ex, points)
        out[f"{name}_s"] = wall
        out[f"{name}_startup_s"] = startup
        out[f"{name}_overhead_ms_per_evaluation"] = 1e3 * (workers * wall / evaluations - serial)
        progress(f"{name}: {evaluations} walks in {wall:.2f} s on {workers} workers (start-up {startup:.2f} s); "
                 f"overhead {out[f'{name}_overhead_ms_per_evaluation']:.2f} ms a walk")
    out["dask_vs_processes"] = out["dask_s"] / out["processes_s"]
    progress(f"dask / processes: {out['dask_vs_processes']:.3f}")
    return out
