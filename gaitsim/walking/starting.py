"""Getting up to speed from quiet standing: the start gait (issue 9's gait initiation).

A walk from standing grows the walking gait out of the standing posture (the walk ramp of
gaitsim_walk.h, with its backward shift of the centre of pressure before the first toe-off). On the
walking gait alone it gets to the target speed only by the fourth to seventh step (`gaitsim study
starts`, before the start gait), where humans are there by the end of the first stride: Breniere &
Do (1986, J. Biomech. 19:1035-1040) found the steady-state velocity reached at the end of the first
step, Jian, Winter, Ishac & Gilchrist (1993, Gait Posture 1:9-22) within the first stride. Humans
get there by a larger first push-off and longer first steps, not by the steady gait (Miller &
Verstraete 1996, Gait Posture 4:129-139: the first step's ankle plantarflexor work above the
steady state's).

So a walk from standing follows a *start gait*: the walking gait plus a change Delta in each
Fourier coefficient, at full weight up to the phase `[standing] start_gait_hold` (the second heel
strike) and fading out by `start_gait_fade` (the third), in the C right-hand side (gaitsim_walk.h).
Delta is the committed start gait (`gaitsim/data/trajectories_start.toml`) less the committed
walking gait; a subject of any size at any speed adds the same change to its own gait (joint angles
are dimensionless); the speed integral waits for the fade (its rate times 1 - the start gait's
weight), since the start's rise to speed is no lasting error. A start gait belongs to its walking
gait: the Winter fit's change (trajectories_winter_fit_start.toml) added to the three search results
found from the Winter fit (README) got 0, 3 and 19 of the 34 starts to the target within
three steps, so a gait of one's own gets its own with `gaitsim tune-start --trajectories FILE` and walks
with it by `gaitsim walk --trajectories FILE --start-gait START`. Delta is searched, not prescribed:
`gaitsim tune-start`, CMA-ES over its 33
coefficients from zero, scores each candidate on training starts that no study makes (other
subjects, speeds off the study grid) by how far steps 3 to 8 fall short of the target speed, so
`gaitsim study starts` measures how it generalizes.
"""
from __future__ import annotations

import time

import numpy as np

from .trajectories import START_FILE, Trajectories, load_trajectories

COEFFICIENT_SCALE = 0.02  # rad: the search's unit of a coefficient's change (as the stopping gait's)

# Training starts: none is a case of `gaitsim study starts` (its subjects are the 5 x 5 grid at
# their preferred speed, its speeds 0.8-1.6 m/s by 0.1 for the default subject)
TRAINING_SUBJECTS = ((60.0, 1.6), (95.0, 1.9), (55.0, 1.55), (105.0, 1.95))
TRAINING_SPEEDS = (0.85, 1.05, 1.25, 1.45, 1.65)
# Heavy subjects starting slowly scuffed (a first search without these: 11 of 80 random subjects and
# speeds, all of them 74-110 kg below 1.05 m/s)
TRAINING_SLOW_SUBJECTS = ((100.0, 1.6, 0.8), (85.0, 1.7, 0.9))
TRAINING_STEPS = 8      # steps walked by each training start; steps 3 to 8 are scored
SCORED_FROM_STEP = 3    # issue 9: the target speed within three steps
SPEED_MARGIN_M_S = 0.03  # inside the studies' 0.05 m/s tolerance, so that a near miss still pays
# Faster than the target pays only beyond OVERSHOOT_M_S: the slow walks settle 0.1 m/s above their
# target on the walking gait alone, after the start gait has faded (0.85 m/s walks 0.97, measured)
OVERSHOOT_M_S = 0.15
START_PEAK_BW = 2.5     # above the walk's own peaks (2.2 BW): a start that slams a foot down pays


def training_starts() -> list:
    """The studies.Case of every training start (from standing)."""
    from .studies import Case

    cases = [Case(from_standing=True)]
    cases += [Case(body_mass_kg=m, height_m=h, from_standing=True) for m, h in TRAINING_SUBJECTS]
    cases += [Case(target_speed_m_s=v, from_standing=True) for v in TRAINING_SPEEDS]
    cases += [Case(body_mass_kg=m, height_m=h, target_speed_m_s=v, from_standing=True)
              for m, h, v in TRAINING_SLOW_SUBJECTS]
    return cases


def start_traj_of(x, base: Trajectories) -> Trajectories:
    """The search's point x (33 coefficient changes in COEFFICIENT_SCALE, per joint C0, A1, B1, ...):
    the start gait base + change."""
    return base.changed(x, COEFFICIENT_SCALE)


def start_score(walker, walk) -> float:
    """Lower is better. A fall or a walk short of its steps: 200 to 300 (less the more steps it
    made); else 10 per m/s that each step from SCORED_FROM_STEP on is slower than the target speed
    less SPEED_MARGIN_M_S or faster than it plus OVERSHOOT_M_S, plus 1 per fault of the strict count
    (scuffs, stutters, ...), plus 1 per body weight of the walk's peak vertical ground reaction
    above START_PEAK_BW."""
    from .job import stride_table

    if walk.fell or walk.steps < TRAINING_STEPS:
        return 300.0 - 100.0 * walk.steps / TRAINING_STEPS
    target = walker.settings["velocity"]["speed_target"]
    speeds = [r["speed_m_s"] for r in stride_table(walker, walk)][SCORED_FROM_STEP - 1:TRAINING_STEPS]
    miss = sum(max(0.0, target - SPEED_MARGIN_M_S - v, v - target - OVERSHOOT_M_S) for v in speeds)
    w = walk.body_mass_kg * 9.81
    peak = max(float(np.max(walk.grf[s]["fy"], initial=0.0)) for s in ("r", "l")) / w
    return 10.0 * miss + float(sum(walk.gait.faults().values())) + max(0.0, peak - START_PEAK_BW)


def _training_score(args) -> float:
    from .studies import walker_for

    x, (case, gait, settings) = args  # the walking gait searched for and its settings; None: the committed ones
    walker = walker_for(case, settings, trajectories=gait, start_trajectories=start_traj_of(x, gait or load_trajectories()))
    try:
        return start_score(walker, walker.simulate(steps=TRAINING_STEPS, from_standing=True))
    except (ValueError, ArithmeticError):
        return 300.0


def search_start(generations: int = 30, popsize: int = 16, sigma: float = 3.0, seed: int = 1,
                 processes: int | None = None, progress=print, trajectories: Trajectories | None = None,
                 settings: dict | None = None) -> dict:
    """CMA-ES (the `cma` package) over the start gait's change from the walking gait
    (`trajectories`, None: the committed one) walked with `settings` (None: walk.toml's), from no
    change, each candidate scored by the mean of start_score over training_starts(). Same seed,
    same result."""
    import cma
    from multiprocessing import Pool

    from .tune import cma_over_cases

    gait = trajectories
    cases = [(c, gait, settings) for c in training_starts()]
    n = (gait or load_trajectories()).coefficient_count
    t0 = time.perf_counter()
    es = cma.CMAEvolutionStrategy(np.zeros(n), sigma, {"seed": seed, "popsize": popsize, "verbose": -9})
    with Pool(processes) as pool:
        baseline = float(np.mean(pool.map(_training_score, [(np.zeros(n), c) for c in cases])))
        progress(f"the walking gait alone (no change): score {baseline:.4f}")
        best_f, best_x, done = cma_over_cases(es, pool, _training_score, cases, generations, (baseline, np.zeros(n)),
                                              progress, t0=t0)
    return {"score": best_f, "baseline_score": baseline, "x": best_x.tolist(),
            "trajectories": start_traj_of(best_x, gait or load_trajectories()), "evaluations": done,
            "wall_s": time.perf_counter() - t0}


def load_start_trajectories(path=None) -> Trajectories:
    return load_trajectories(path or START_FILE)
