"""The search that found the default walking gains and initial condition (DESIGN.md section 7).

The numbers in NAMES are searched: the set lean, the speed gain, the trunk gains, the swing-world
weight, the two balance gains, the starting speed, a common scale of the joint PD gains, the
starting penetration, the foot-placement gain, the phase-reset rate, the two speed-scaling
numbers and the speed integral gain. First a random search (uniform in the box below), then a compass pattern search from its
best point. Same seed, same result.

A candidate is scored on a *training set* of ten-step walks counted strictly (steps.py): the
default walk, walks asked for other speeds, walks with perturbed trajectories and walks pushed on
the trunk. Each walk scores its fraction of the steps asked for, +1 when clean, -0.1 per fault (at
most 5), and, where a speed was asked for (the default and the speed cases), -4 per m/s of speed
error beyond 0.03 m/s; such a walk more than 0.05 m/s off its target is not counted clean. Each walk
also pays for loading unlike a human's (human_likeness_penalty: issue 9's targets of peak, double
support and stance), so the search cannot buy robustness with a hopping gait. The candidate's score is the mean; the default
walk counts three times. The training cases are deliberately *not* those of `gaitsim study`
(speeds 0.75-1.65 m/s off the study's 0.8-1.6 grid points, eight perturbation draws from another
seed stream, pushes of 12 N s at three times; with `--training starts` also eight more draws and
starts of the default subject at 1.325, 0.95 and 1.45 m/s), so the studies measure how the
tuned controller generalizes rather than what it was fitted to.
"""
from __future__ import annotations

import json
from multiprocessing import Pool

import numpy as np

from .steps import FAULTS

NAMES = ("pitch_set0", "speed_gain", "trunk_kp", "trunk_kd", "swing_world", "balance_gain",
         "balance_rate_gain", "speed", "pd_scale", "penetration", "placement_gain", "reset_rate",
         "stride_exponent", "pitch_per_speed", "speed_integral_gain")
LOWER = np.array([-0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.8, 0.5, 0.0, -0.2, 0.0, 0.0, -0.3, 0.0])
UPPER = np.array([0.15, 0.5, 2000.0, 200.0, 1.0, 8.0, 1.0, 1.8, 2.0, 0.008, 0.3, 10.0, 1.2, 0.3, 0.3])
PD_BASE = {"kp": (1500.0, 1500.0, 1000.0), "kd": (60.0, 50.0, 30.0)}  # scaled by pd_scale
TRAINING_SPEEDS = (0.75, 0.95, 1.15, 1.45, 1.65)
TRAINING_PERTURBATIONS = tuple(range(1000, 1008))  # seeds
TRAINING_PERTURBATION_FRACTION = 0.10
TRAINING_PUSHES = ((12.0, 2.1), (-12.0, 2.4), (12.0, 2.6))  # (N s, onset s)
# `--training starts` adds starts from quiet standing (target speeds; None: the default, twice) and
# eight more perturbed draws: gains searched without them for the human-like gait made every start
# of it fall and walked 80 % of the perturb study cleanly (issue 9, stop 31's note).
TRAINING_STARTS = (None, None, 0.95, 1.45)
TRAINING_MORE_PERTURBATIONS = tuple(range(1008, 1016))  # seeds
TRAINING_SETS = ("default", "starts")
SPEED_BAND_M_S = 0.05


def overrides(x) -> dict:
    d = dict(zip(NAMES, (float(v) for v in x)))
    return {"velocity": {"pitch_set0": d["pitch_set0"], "gain": d["speed_gain"], "integral_gain": d["speed_integral_gain"]},
            "trunk": {"kp": d["trunk_kp"], "kd": d["trunk_kd"], "swing_world": d["swing_world"]},
            "balance": {"gain": d["balance_gain"], "rate_gain": d["balance_rate_gain"]},
            "initial": {"speed": d["speed"], "penetration": d["penetration"]},
            "joints": {k: [v * d["pd_scale"] for v in base] for k, base in PD_BASE.items()},
            "placement": {"gain": d["placement_gain"]}, "phase_reset": {"rate": d["reset_rate"]},
            "speed_scaling": {"stride_exponent": d["stride_exponent"], "pitch_per_speed": d["pitch_per_speed"]}}


def training_cases(training: str = "default") -> list:
    from .studies import Case

    if training not in TRAINING_SETS:
        raise ValueError(f"training set {training!r}: expected one of {', '.join(TRAINING_SETS)}")
    cases = [Case()] * 3
    cases += [Case(target_speed_m_s=v) for v in TRAINING_SPEEDS]
    cases += [Case(perturbation_seed=s, perturbation_fraction=TRAINING_PERTURBATION_FRACTION)
              for s in TRAINING_PERTURBATIONS]
    cases += [Case(push_impulse_Ns=j, push_onset_s=t) for j, t in TRAINING_PUSHES]
    if training == "starts":
        cases += [Case(perturbation_seed=s, perturbation_fraction=TRAINING_PERTURBATION_FRACTION)
                  for s in TRAINING_MORE_PERTURBATIONS]
        cases += [Case(from_standing=True, target_speed_m_s=v) for v in TRAINING_STARTS]
    return cases


def walk_score(row: dict) -> float:
    """One walk's score (module docstring). Speed counts where it was asked for: the default walk
    and the speed cases (a perturbed or pushed gait may go at its own speed; a start's mean holds
    the start)."""
    error = abs(row["speed_m_s"] - row["target_speed_m_s"]) if np.isfinite(row["speed_m_s"]) else 1.0
    if "perturbation_seed" in row or "push_impulse_Ns" in row or row.get("from_standing"):
        error = 0.0
    faults = sum(row[k] for k in FAULTS)
    clean = row["clean"] and error <= SPEED_BAND_M_S
    score = row["steps"] / 10 + (1.0 if clean else 0.0) - 0.1 * min(faults, 5) - 4.0 * max(0.0, error - 0.03)
    return score - human_likeness_penalty(row)


def human_likeness_penalty(row: dict) -> float:
    """Issue 9's loading targets, softly: 0.3 per body weight of first peak above 1.3 BW, 0.03 per
    percentage point of double support below 15 % and of stance below 58 % (a walk without a
    complete stride pays the most of each)."""
    def value(key, worst):
        v = row.get(key, float("nan"))
        return v if np.isfinite(v) else worst

    return (0.3 * max(0.0, value("first_peak_bw", 5.0) - 1.3) + 0.03 * max(0.0, 15.0 - value("double_support_pct", 0.0))
            + 0.03 * max(0.0, 58.0 - value("stance_pct", 40.0)))


def _walk(args) -> float:
    from .studies import run_case
    from .trajectories import load_trajectories
    from .walker import load_walk_settings

    x, case, gait = args
    try:
        # the gait (None: the committed one) passed in: walked alone at every speed, as when walk.toml
        # was found (None would blend the fast gait into the faster training walks)
        row = run_case(case, load_walk_settings(overrides=overrides(x)), load_trajectories(gait))
    except (ValueError, ArithmeticError):
        return -2.0
    return walk_score(row)


def score(pool, x, cases=None, trajectories_path=None) -> float:
    cases = cases or training_cases()
    return float(np.mean(pool.map(_walk, [(list(x), c, trajectories_path) for c in cases])))


def current_x() -> np.ndarray:
    """The defaults of data/walk.toml as a point of the search (pd_scale from the hip's kp)."""
    from .walker import load_walk_settings

    s = load_walk_settings()
    d = {"pitch_set0": s["velocity"]["pitch_set0"], "speed_gain": s["velocity"]["gain"], "trunk_kp": s["trunk"]["kp"],
         "trunk_kd": s["trunk"]["kd"], "swing_world": s["trunk"]["swing_world"], "balance_gain": s["balance"]["gain"],
         "balance_rate_gain": s["balance"]["rate_gain"], "speed": s["initial"]["speed"],
         "pd_scale": s["joints"]["kp"][0] / PD_BASE["kp"][0], "penetration": s["initial"]["penetration"],
         "placement_gain": s["placement"]["gain"], "reset_rate": s["phase_reset"]["rate"],
         "stride_exponent": s["speed_scaling"]["stride_exponent"], "pitch_per_speed": s["speed_scaling"]["pitch_per_speed"],
         "speed_integral_gain": s["velocity"]["integral_gain"]}
    return np.array([d[n] for n in NAMES])


# The start of the CMA-ES search: the defaults that the compass search of `gaitsim tune-walk --seed 2
# --samples 600 --iterations 10` had found for the loose step count (walk.toml until issue 9), with the
# mechanisms added since switched off. Written out, so that the search does not depend on walk.toml.
START = {"pitch_set0": -0.1, "speed_gain": 0.126725, "trunk_kp": 1243.6, "trunk_kd": 150.0, "swing_world": 0.24884,
         "balance_gain": 4.4847, "balance_rate_gain": 0.0, "speed": 1.44048, "pd_scale": 0.736134,
         "penetration": 0.00533447, "placement_gain": 0.0, "reset_rate": 0.0, "stride_exponent": 0.6,
         "pitch_per_speed": 0.0, "speed_integral_gain": 0.0}


def _scores(pool, X, cases, trajectories_path=None) -> list[float]:
    """The scores of the candidates X, all their walks in one parallel pass (order kept: same seed, same result)."""
    jobs = [(list(x), c, trajectories_path) for x in X for c in cases]
    per_walk = np.array(pool.map(_walk, jobs, chunksize=max(1, len(jobs) // 64))).reshape(len(X), len(cases))
    return per_walk.mean(axis=1).tolist()


def cma_over_cases(es, pool, score_one, cases, generations: int, best: tuple, progress, label: str = "",
                   t0: float | None = None) -> tuple[float, np.ndarray, int]:
    """`generations` of the CMA-ES `es` (minimizing), each candidate x scored by the mean of
    score_one((x, case)) over `cases`, all walks of a generation in one parallel pass of `pool`
    (order kept: same seed, same result). best: (score, x) so far; returns it improved, and the
    walks done. The searches of the start and stopping gaits run on it."""
    import time

    best_f, best_x = best
    t0 = time.perf_counter() if t0 is None else t0
    for gen in range(generations):
        X = es.ask()
        scores = pool.map(score_one, [(np.asarray(x), c) for x in X for c in cases])
        F = [float(np.mean(scores[i * len(cases):(i + 1) * len(cases)])) for i in range(len(X))]
        es.tell(X, F)
        i = int(np.argmin(F))
        if F[i] < best_f:
            best_f, best_x = F[i], np.asarray(X[i], dtype=float)
        progress(f"{label}generation {gen + 1}/{generations}: best {best_f:.4f} (this generation {min(F):.4f}), "
                 f"{time.perf_counter() - t0:.0f} s")
    return best_f, best_x, generations * es.popsize * len(cases)


def tune_cma(seed: int = 1, generations: int = 40, popsize: int = 12, sigma: float = 0.1,
             processes: int | None = None, progress=print, trajectories_path=None, training: str = "default") -> dict:
    """CMA-ES (Hansen's `cma` package) over the box scaled to [0, 1], from START; the best candidate
    seen, for the gait of trajectories_path (None: the committed one), scored on the training set
    `training` (training_cases). Same seed, same result."""
    import cma

    span = UPPER - LOWER
    z0 = np.clip((np.array([START[n] for n in NAMES]) - LOWER) / span, 0.0, 1.0)
    es = cma.CMAEvolutionStrategy(z0, sigma, {"bounds": [0.0, 1.0], "popsize": popsize, "seed": seed + 1,
                                              "verbose": -9})  # cma's seed 0 would mean "random"
    cases = training_cases(training)
    best_x, best_f = None, -np.inf
    with Pool(processes) as pool:
        for gen in range(generations):
            Z = es.ask()
            X = [LOWER + span * np.asarray(z) for z in Z]
            f = _scores(pool, X, cases, trajectories_path)
            es.tell(Z, [-v for v in f])
            k = int(np.argmax(f))
            if f[k] > best_f:
                best_x, best_f = X[k].copy(), float(f[k])
            progress(f"CMA-ES generation {gen + 1}/{generations}: best of generation {f[k]:.3f}, best so far "
                     f"{best_f:.3f} (of at most 2)")
    return {"score": best_f, "x": dict(zip(NAMES, best_x.tolist())), "overrides": overrides(best_x)}


def tune(seed: int = 2, samples: int = 600, iterations: int = 10, processes: int | None = None, progress=print,
         start_from_defaults: bool = True, trajectories_path=None) -> dict:
    """Random search (the defaults among the candidates when start_from_defaults), then a compass
    search from the best; returns the score, the point and its settings overrides."""
    rng = np.random.default_rng(seed)
    X = LOWER + (UPPER - LOWER) * rng.random((samples, len(NAMES)))
    if start_from_defaults:
        X = np.vstack([current_x(), X])
    cases = training_cases()
    with Pool(processes) as pool:
        # A cheap first pass on the default walk alone: only candidates that walk it get the whole set.
        first = pool.map(_walk, [(list(x), cases[0], trajectories_path) for x in X])
        order = np.argsort(first)[::-1][:max(8, len(X) // 20)]
        full = [score(pool, X[i], cases, trajectories_path) for i in order]
        best = int(order[int(np.argmax(full))])
        x, f = X[best].copy(), float(max(full))
        progress(f"random search: {sum(v >= 1.5 for v in first)} of {len(X)} walked the default cleanly; "
                 f"best score {f:.3f} (of at most 2)")
        step = (UPPER - LOWER) * 0.1
        for it in range(iterations):
            improved = False
            for i in range(len(x)):
                for sign in (1, -1):
                    trial = x.copy()
                    trial[i] = np.clip(trial[i] + sign * step[i], LOWER[i], UPPER[i])
                    ft = score(pool, trial, cases, trajectories_path)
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
