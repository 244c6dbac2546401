"""The search that found the default walking gains and initial condition (DESIGN.md section 7).

Ten numbers are searched: the set lean, the speed gain, the trunk gains, the swing-world weight,
the two balance gains, the starting speed, a common scale of the joint PD gains and the starting
penetration. First a random search (uniform in the box below), then a compass pattern search from
its best point. A candidate's score is the mean over three starting speeds (its own, and 0.15 m/s
slower and faster) of: 10 - 5 |speed - 1.3 m/s| - 0.5 (stuttering steps) for a walk that lasts
10 s, else (time walked - 10). Same seed, same result.
"""
from __future__ import annotations

import json
from multiprocessing import Pool

import numpy as np

NAMES = ("pitch_set0", "speed_gain", "trunk_kp", "trunk_kd", "swing_world", "balance_gain",
         "balance_rate_gain", "speed", "pd_scale", "penetration")
LOWER = np.array([-0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.9, 0.5, 0.0])
UPPER = np.array([0.15, 0.3, 1500.0, 150.0, 1.0, 5.0, 1.0, 1.6, 2.0, 0.006])
PD_BASE = {"kp": (1500.0, 1500.0, 1000.0), "kd": (60.0, 50.0, 30.0)}  # scaled by pd_scale
TARGET_SPEED = 1.3
DURATION_S = 10.0
SPEED_SPREAD = (-0.15, 0.0, 0.15)


def overrides(x) -> dict:
    d = dict(zip(NAMES, (float(v) for v in x)))
    return {"velocity": {"pitch_set0": d["pitch_set0"], "gain": d["speed_gain"]},
            "trunk": {"kp": d["trunk_kp"], "kd": d["trunk_kd"], "swing_world": d["swing_world"]},
            "balance": {"gain": d["balance_gain"], "rate_gain": d["balance_rate_gain"]},
            "initial": {"speed": d["speed"], "penetration": d["penetration"]},
            "joints": {k: [v * d["pd_scale"] for v in base] for k, base in PD_BASE.items()}}


def _score(args) -> float:
    from .walker import Walker, load_walk_settings

    x, dv = args
    x = np.array(x, dtype=float)
    x[NAMES.index("speed")] += dv
    try:
        r = Walker(load_walk_settings(overrides=overrides(x))).simulate(duration_s=DURATION_S)
    except (ValueError, ArithmeticError):
        return -100.0
    t = float(r.time_s[-1]) if len(r.time_s) else 0.0
    if t < DURATION_S - 1e-6:
        return t - DURATION_S
    sides = [s for _, s in r.heel_strikes]
    stutter = sum(a == b for a, b in zip(sides, sides[1:]))
    return 10.0 - 5.0 * abs(r.speed_m_s() - TARGET_SPEED) - 0.5 * stutter


def robust_score(pool, x) -> float:
    return float(np.mean(pool.map(_score, [(list(x), dv) for dv in SPEED_SPREAD])))


def tune(seed: int = 2, samples: int = 600, iterations: int = 10, processes: int | None = None, progress=print) -> dict:
    rng = np.random.default_rng(seed)
    X = LOWER + (UPPER - LOWER) * rng.random((samples, len(NAMES)))
    with Pool(processes) as pool:
        first = pool.map(_score, [(list(x), 0.0) for x in X])
        x = X[int(np.argmax(first))].copy()
        f = robust_score(pool, x)
        progress(f"random search: {sum(v >= 0 for v in first)} of {samples} walked {DURATION_S:g} s; "
                 f"best robust score {f:.3f}")
        step = (UPPER - LOWER) * 0.1
        for it in range(iterations):
            improved = False
            for i in range(len(x)):
                for sign in (1, -1):
                    trial = x.copy()
                    trial[i] = np.clip(trial[i] + sign * step[i], LOWER[i], UPPER[i])
                    ft = robust_score(pool, trial)
                    if ft > f + 1e-9:
                        x, f, improved = trial, ft, True
                        break
            if not improved:
                step *= 0.5
            progress(f"pattern search {it + 1}/{iterations}: score {f:.3f}, " + json.dumps(dict(zip(NAMES, np.round(x, 4).tolist()))))
    return {"score": f, "x": dict(zip(NAMES, x.tolist())), "overrides": overrides(x)}


def settings_text(result: dict, command: str) -> str:
    # The defaults in data/walk.toml are this file's values copied over (the search reads every
    # other field from data/walk.toml, so the same command gives the same file).
    """The result as a walk settings file (tables that override data/walk.toml)."""
    lines = [f"# Found by: {command} (score {result['score']:.3f})", ""]
    for table, values in result["overrides"].items():
        lines.append(f"[{table}]")
        for k, v in values.items():
            lines.append(f"{k} = [{', '.join(f'{x:.6g}' for x in v)}]" if isinstance(v, list) else f"{k} = {v:.6g}")
        lines.append("")
    return "\n".join(lines)
