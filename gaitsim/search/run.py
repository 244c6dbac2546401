"""A search run: nothing lost, resumable (`gaitsim optimize`).

The run folder holds, while the search goes on:
- `search.json`: what is searched (method, seed, budget, space, objective); a resume must match it;
- `evaluations.jsonl`: one line per evaluation, appended and synced to disk as each finishes
  (index, parameters by name, objective, cost, fell, feasible, reason, speed, wall time);
- `checkpoint.pkl`: the optimizer's state after every iteration (written beside and renamed over,
  so it is the old or the new one, never half).

`resume=True` loads the checkpoint and goes on; the evaluations of the batch that was running when
the run was killed are taken from the log (a walk is deterministic: the same point gives the same
record), so a killed and resumed search ends where an uninterrupted one does. At the end the run
writes the best gait as files `gaitsim walk` takes (`best_trajectories.toml`, `best_settings.toml`),
`result.json`, the figure of cost against evaluation, and the best gait walked (`best_walk/`, with
its joint angles and ground reactions against Winter's).
"""
from __future__ import annotations

import json
import math
import os
import pickle
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from . import optimizers
from .objective import Problem, evaluate

SEARCH_FILE, LOG_FILE, CHECKPOINT_FILE = "search.json", "evaluations.jsonl", "checkpoint.pkl"
SOFT_TERMS = ("peak_limit_bw", "peak_weight", "angle_limit_deg", "angle_weight", "speed_margin_m_s",
              "speed_margin_weight", "loading_limit_bw_s", "loading_weight", "stance_limit_pct",
              "double_support_limit_pct", "timing_weight")


class SearchRunError(ValueError):
    """A run folder cannot be used as asked (not a search's, a different search, no checkpoint)."""


@dataclass
class SearchResult:
    method: str
    evaluations: list            # every record, in index order
    best: dict                   # the best record (feasible first)
    out: Path | None
    wall_s: float
    stopped_because: str

    @property
    def failed(self) -> int:
        return sum(not r["feasible"] for r in self.evaluations)

    @property
    def fell(self) -> int:
        return sum(bool(r["fell"]) for r in self.evaluations)


def best_of(records) -> dict | None:
    """The feasible record of least objective, else the least objective of all (first on ties)."""
    pool = [r for r in records if r["feasible"]] or list(records)
    return min(pool, key=lambda r: (r["objective"], r["index"])) if pool else None


def _config(problem: Problem, method: str, seed: int, budget: int, options: dict) -> dict:
    s = problem.space
    return {"method": method, "seed": int(seed), "budget": int(budget), "options": options,
            "cost": problem.cost, "speed_band_m_s": list(problem.speed_band_m_s), "steps": problem.steps,
            "robust_walks": [asdict(w) for w in problem.robust_walks],
            # the soft terms too: a resume with another --peak-weight or --loading-limit is another search
            "soft_terms": {k: getattr(problem, k) for k in SOFT_TERMS},
            "space": {"names": list(s.names), "lower": s.lower.tolist(), "upper": s.upper.tolist(),
                      "scale": s.scale.tolist(), "start": s.start.tolist()}}


def _write_atomic_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _read_log(path: Path) -> list[dict]:
    """The complete lines of the log (a line cut by a kill is dropped)."""
    records = []
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                break
    return records


def _prepare(out: Path, config: dict, resume: bool):
    """The checkpoint to go on from (or None) and the logged records past it, by index."""
    search = out / SEARCH_FILE
    if out.exists() and not out.is_dir():
        raise SearchRunError(f"{out}: is a file, not a folder; give --out a folder")
    if resume:
        if not search.is_file():
            raise SearchRunError(f"{out}: no {SEARCH_FILE}: there is no search here to resume")
        old = json.loads(search.read_text())
        differs = [k for k in config if k != "budget" and old.get(k) != config[k]]
        if differs:
            raise SearchRunError(f"{search}: field '{differs[0]}': the search in this folder differs from the one asked "
                                 f"for ({old.get(differs[0])!r} there, {config[differs[0]]!r} now); resume it with its "
                                 "own settings or choose a new folder")
    elif out.is_dir() and any(out.iterdir()):
        what = "a search" if search.is_file() else "files that no search wrote"
        raise SearchRunError(f"{out}: holds {what}; pass --resume to continue it, or choose a new or empty folder")
    out.mkdir(parents=True, exist_ok=True)
    _write_atomic_bytes(search, json.dumps(config, indent=1).encode())
    checkpoint = None
    if resume and (out / CHECKPOINT_FILE).is_file():
        with open(out / CHECKPOINT_FILE, "rb") as f:
            checkpoint = pickle.load(f)
    done = checkpoint["evaluations"] if checkpoint else 0
    logged = _read_log(out / LOG_FILE)
    kept = sorted((r for r in logged if r["index"] < done), key=lambda r: r["index"])  # the log is in finishing order
    if len(kept) != done:
        raise SearchRunError(f"{out / LOG_FILE}: holds {len(kept)} evaluations before the checkpoint's {done}; "
                             "the log and the checkpoint do not belong together")
    after = {r["index"]: r for r in logged if r["index"] >= done}
    _write_atomic_bytes(out / LOG_FILE, "".join(json.dumps(r) + "\n" for r in kept).encode())
    return checkpoint, kept, after


def optimize(problem: Problem, method: str = "greedy", budget: int = 700, out=None, executor=None, seed: int = 1,
             resume: bool = False, progress: bool = True, options: dict | None = None,
             write_outputs: bool = True) -> SearchResult:
    """Search the space of `problem` for the least objective in at most `budget` evaluations.

    out: the run folder (None: nothing written, nothing resumable). executor: executors.*
    (default serial). options: the optimizer's (pattern/greedy: delta, tolerance in scales; cma:
    sigma, popsize)."""
    from tqdm import tqdm

    from .executors import SerialExecutor

    options = dict(options or {})
    executor = executor or SerialExecutor()
    space = problem.space
    lower, upper = space.z_bounds()
    config = _config(problem, method, seed, budget, options)
    out = Path(out) if out is not None else None
    checkpoint, records, cached = (None, [], {}) if out is None else _prepare(out, config, resume)
    if checkpoint:
        opt = checkpoint["optimizer"]
        np.random.set_state(checkpoint["np_random"])
    else:
        np.random.seed(seed)  # cma draws from numpy's global generator (seeded again by its own seed option)
        opt = optimizers.make(method, np.zeros(space.size), lower, upper, seed=seed, **options)
    t0 = time.perf_counter()
    log = open(out / LOG_FILE, "a") if out is not None else None
    bar = tqdm(total=budget, initial=len(records), desc=f"{method} search", unit="walk", file=sys.stderr,
               disable=not progress or None, leave=False)

    def show():
        best = best_of(records)
        fails = sum(not r["feasible"] for r in records)
        bar.set_postfix_str(f"best {best['objective']:.3f} J/(kg m), {fails} failed, "
                            f"{sum(r['fell'] for r in records)} fell" if best else "")

    stopped = "budget"
    try:
        while True:
            if len(records) >= budget:
                break
            if opt.done:
                stopped = f"converged ({opt.status()})"
                break
            Z = opt.ask()
            X = [space.to_x(z) for z in Z]
            room = budget - len(records)
            partial = len(X) > room  # the budget ends inside this batch: its points are walked, not told
            X = X[:room]
            base = len(records)
            batch: list = [None] * len(X)
            todo = []
            for j, x in enumerate(X):
                old = cached.pop(base + j, None)
                if old is not None and old["params_vector"] == [float(v) for v in x]:
                    batch[j] = old
                else:
                    todo.append(j)
            for j in [j for j in range(len(X)) if batch[j] is not None]:
                _log(log, batch[j])
            for k, rec in executor.completed(evaluate, problem, [X[j] for j in todo]):
                j = todo[k]
                batch[j] = _record(rec, base + j, space)
                _log(log, batch[j])
                bar.update()
            bar.update(len(X) - len(todo))
            records.extend(batch)
            show()
            if partial:
                break
            opt.tell([r["objective"] for r in batch])
            if out is not None:
                state = {"optimizer": opt, "evaluations": len(records), "np_random": np.random.get_state()}
                _write_atomic_bytes(out / CHECKPOINT_FILE, pickle.dumps(state))
    finally:
        bar.close()
        if log is not None:
            log.close()
    result = SearchResult(method, records, best_of(records), out, time.perf_counter() - t0, stopped)
    if out is not None and write_outputs:
        write_result(problem, result)
    return result


def _record(rec: dict, index: int, space) -> dict:
    rec = dict(rec)
    rec["index"] = index
    rec["params_vector"] = rec.pop("params")
    rec["params"] = space.as_dict(rec["params_vector"])
    return rec


def _log(log, record: dict) -> None:
    if log is None:
        return
    log.write(json.dumps(record, allow_nan=True) + "\n")
    log.flush()
    os.fsync(log.fileno())


# --- outputs -------------------------------------------------------------------------------------

def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v) if isinstance(v, float) else str(v)


def settings_difference(settings: dict, defaults: dict) -> dict:
    """The tables and fields of `settings` that differ from `defaults` (a settings file overlays the defaults)."""
    diff = {}
    for table, values in settings.items():
        if not isinstance(values, dict):
            continue
        changed = {k: v for k, v in values.items() if defaults.get(table, {}).get(k) != v}
        if changed:
            diff[table] = changed
    return diff


def write_best_files(problem: Problem, best: dict, out: Path, command: str) -> tuple[Path, Path]:
    from ..core.outputs import write_file_atomically
    from ..walking.walker import load_walk_settings

    traj, settings = problem.space.apply(best["params_vector"], problem.trajectories, problem.settings)
    tpath = traj.write(out / "best_trajectories.toml", command, digits=17)  # exactly the point walked
    diff = settings_difference(settings, load_walk_settings())
    lines = [f"# The walk settings of the best gait of: {command}",
             f"# (objective {best['objective']:.6g}; what differs from gaitsim/data/walk.toml)", ""]
    for table, values in diff.items():
        lines += [f"[{table}]", *(f"{k} = {_toml_value(v)}" for k, v in values.items()), ""]
    spath = write_file_atomically(out / "best_settings.toml", "\n".join(lines))
    return tpath, spath


def cost_figure(result: SearchResult, path: Path, title: str = "") -> Path:
    from ..plots import save, use_agg

    plt = use_agg()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    idx = np.array([r["index"] for r in result.evaluations])
    obj = np.array([r["objective"] for r in result.evaluations])
    ok = np.array([r["feasible"] for r in result.evaluations], bool)
    fell = np.array([r["fell"] for r in result.evaluations], bool)
    if ok.any():
        ax.plot(idx[ok], obj[ok], ".", color="tab:blue", ms=4, label=f"feasible ({ok.sum()})")
        running = np.minimum.accumulate(np.where(ok, obj, np.inf))
        ax.step(idx, running, where="post", color="k", lw=1.5, label="best so far")
        top = float(np.percentile(obj[ok], 95)) * 1.05
        bottom = float(obj[ok].min()) * 0.97
    else:
        top, bottom = 12.0, 0.0
    ax.set_ylim(bottom, top)
    for mask, colour, label in ((fell, "tab:red", "fell"), (~ok & ~fell, "tab:orange", "not clean or out of the speed band")):
        if mask.any():
            ax.plot(idx[mask], np.full(mask.sum(), top), "|", color=colour, ms=10, label=f"{label} ({mask.sum()})",
                    clip_on=False)
    ax.set(xlabel="evaluation", ylabel="objective (J/(kg m)):\ncost of transport + realism term",
           title=title or f"{result.method} search: {len(result.evaluations)} walks")
    ax.legend(fontsize=8, loc="upper right", bbox_to_anchor=(1.0, 0.93))
    save(fig, path)
    return path


def write_result(problem: Problem, result: SearchResult, walk_best: bool = True) -> dict:
    import contextlib

    from ..core.outputs import write_file_atomically, _invocation
    from .report import gait_report

    out = result.out
    command = _invocation.get("command") or f"gaitsim.search.run.optimize(method={result.method!r})"
    summary = summarize(result)
    if result.best is not None:
        tpath, spath = write_best_files(problem, result.best, out, command)
        summary["files"] = {"trajectories": str(tpath), "settings": str(spath)}
        if walk_best:
            with contextlib.redirect_stdout(sys.stderr):
                summary["best_gait"] = gait_report(spath, tpath, out / "best_walk")
    cost_figure(result, out / "cost_history.png")
    write_file_atomically(out / "result.json", json.dumps(_json_safe(summary), indent=1))
    return summary


def summarize(result: SearchResult) -> dict:
    n = len(result.evaluations)
    first = result.evaluations[0] if n else None
    best = result.best
    reduction = (100.0 * (1 - best["cost_J_kg_m"] / first["cost_J_kg_m"])
                 if best and first and first["feasible"] and best["feasible"] else math.nan)
    return {"method": result.method, "evaluations": n, "stopped_because": result.stopped_because,
            "failed": result.failed, "fell": result.fell, "fail_fraction": result.failed / n if n else math.nan,
            "fall_fraction": result.fell / n if n else math.nan,
            "start_cost_J_kg_m": first["cost_J_kg_m"] if first and first["feasible"] else math.nan,
            "best_cost_J_kg_m": best["cost_J_kg_m"] if best and best["feasible"] else math.nan,
            "best_objective": best["objective"] if best else math.nan,
            "cost_reduction_pct": reduction, "evaluations_to_best": best["index"] + 1 if best else 0,
            "best": best, "wall_s": result.wall_s,
            "mean_wall_s_per_evaluation": float(np.mean([r["wall_s"] for r in result.evaluations])) if n else math.nan}


def _json_safe(v):
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, (np.integer, np.bool_)):
        return v.item()
    return v
