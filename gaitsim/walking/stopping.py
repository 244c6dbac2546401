"""Coming back to quiet standing: gait termination (issue 9).

A stop begins at a heel strike. From there the joints follow a *stopping gait*
(`gaitsim/data/trajectories_stop.toml`: Fourier series over the same phase as the walking gait, so
it takes over at either foot's strike), and the walk ramp runs back to 0 over `[stopping] ramp_s`:
the gait shrinks into the standing posture, the phase slows to its floor and the standing balance
(the ankle strategy of a start from standing) takes over. The walk is *at rest* from the first
moment after which the hip's forward speed stays below `[stopping] rest_speed_m_s`.

Why a gait of its own: shrinking the walking gait into the standing posture, holding the posture
at a heel strike, or slowing by foot placement first, all fell forward from 0.7 m/s and faster (the
notes of issue 9): the extrapolated centre of mass (Hof 2008) runs past the feet. Humans stop by
braking with the leading leg and withholding the trailing leg's push-off in the last step, then
bringing the trailing foot alongside (Jaeger & Vanitchatchavan 1992, J. Biomech. 25:1233-1236;
Hase & Stein 1998, J. Neurophysiol. 80:255-261). We do not prescribe that pattern: the stopping
gait is searched (`gaitsim tune-stop`, CMA-ES over its 33 Fourier coefficients and its ramp time,
from the walking gait) for stops that come to rest with both feet carrying weight, on training
stops that no study makes (other subjects, speeds off the study grid, other step counts and
perturbation draws), so `gaitsim study stops` measures how it generalizes.
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .trajectories import DEFAULT_FILE, Trajectories, load_trajectories
from .walker import fall_of

STOP_FILE = DEFAULT_FILE.with_name("trajectories_stop.toml")
# The search's unit of a coefficient's change (rad) and of the ramp time's (s), from the walking
# gait and the start's ramp
COEFFICIENT_SCALE = 0.02
RAMP_SCALE_S = 0.3
RAMP_START_S = 0.6


@dataclass
class StopResult:
    """The stretch after the last heel strike: its rows, and how the body came to rest."""
    time_s: np.ndarray
    states: np.ndarray
    fell: bool
    fall_reason: str
    at_rest_s: float | None  # from the stop's heel strike until the hip stays slower than rest_speed_m_s
    distance_m: float        # the hip's travel from the stop's heel strike to the end
    final_speed_m_s: float
    foot_loads_bw: dict      # the last row's vertical load on each foot, body weights
    feet_apart_m: float      # the ankles' fore-aft distance at the end
    hip_speed_m_s: np.ndarray  # the hip's forward speed along time_s
    peak_grf_y_bw: float = float("nan")  # the largest vertical ground reaction of the stop, both feet, body weights

    @property
    def at_rest(self) -> bool:
        return (not self.fell and self.at_rest_s is not None
                and min(self.foot_loads_bw.values()) >= MIN_FOOT_LOAD_BW)

    def summary(self) -> dict:
        return {"at_rest": self.at_rest, "fell": self.fell, "fall_reason": self.fall_reason,
                "at_rest_s": self.at_rest_s, "distance_m": self.distance_m, "final_speed_m_s": self.final_speed_m_s,
                "foot_loads_bw": self.foot_loads_bw, "feet_apart_m": self.feet_apart_m, "peak_grf_y_bw": self.peak_grf_y_bw}


MIN_FOOT_LOAD_BW = 0.1  # quiet standing is on both feet: each carries a tenth of the weight at least
REST_HOLD_S = 0.5  # and it lasts: the hip slow for half a second at least (times sqrt(L) for a subject)


def load_stop_trajectories(path: str | Path | None = None) -> Trajectories:
    return load_trajectories(path or STOP_FILE)


def stop_walker(walker, stop_traj: Trajectories | None = None, ramp_s: float | None = None):
    """A Walker that follows the stopping gait with the walking walker's subject, settings and
    period (so its phase runs on at the rate it had), its ramp going back over the stop's ramp time
    (scaled with the subject as every time is)."""
    from .walker import Walker

    traj = stop_traj or load_stop_trajectories()
    settings = copy.deepcopy(walker.settings)
    settings["standing"]["ramp_s"] = (settings["stopping"]["ramp_s"] if ramp_s is None
                                      else ramp_s * math.sqrt(walker.size_ratio))
    # walker.settings are already this subject's (their [subject] is the params'): nothing is scaled twice
    return Walker(settings, replace(traj, period_s=walker.traj.period_s), walker.params)


def stop_from(walker, t0: float, y0: np.ndarray, stop_traj: Trajectories | None = None, ramp_s: float | None = None,
              dt_out: float = 0.005, stopper=None, push=None) -> StopResult:
    """Integrate the stop from (t0, y0), the walk's row at its last heel strike (within an output
    step of it), for `[stopping] duration_s`. stopper: stop_walker(walker, ...) when built already;
    push: the walk's push pulse (onset, duration, peak fx, peak fy), which may reach into the stop."""
    ws = stopper or stop_walker(walker, stop_traj, ramp_s)
    st, ig = walker.settings["stopping"], walker.settings["integration"]
    t_out = t0 + np.arange(0.0, st["duration_s"] + 1e-12, dt_out)
    nc = len(walker.model.contact_names)
    terminal = np.ones(ws.kernel.nevents, dtype=int)
    terminal[:nc] = 0  # contacts are logged, falls end the run
    Y, stats, _ = ws.kernel.integrate(t0, y0, t_out, rtol=ig["rtol"], atol=ig["atol"], h_max=ig["h_max"],
                                      terminal=terminal, jacobian_max_age=ig["jacobian_max_age"],
                                      h_event=ig["h_event"], phase_stop=1e300, ramp_goal=0.0, push=push,
                                      max_wall_s=ig["max_wall_s"] or 10.0,
                                      analytic_jacobian=ig["jacobian"] == "analytic")
    n = int(stats["nout_filled"])
    fell, reason = fall_of(stats, walker.event_names())  # no phase stop here: every terminal event is a fall
    t, Y = t_out[:n], Y[:n]
    vx = Y[:, walker.state_names.index("hip_x_rate")]
    slow = np.abs(vx) < st["rest_speed_m_s"]
    # at rest from the first row after which every row is slow, held REST_HOLD_S at least (a body
    # swinging back through zero speed is slow for a row or two), and not ending in a fall
    moving = np.flatnonzero(~slow)
    first = 0 if len(moving) == 0 else int(moving[-1]) + 1
    held = first < n and t[-1] - t[first] >= REST_HOLD_S * math.sqrt(walker.size_ratio)
    at_rest_s = float(t[first] - t0) if held and not fell else None
    out = walker.system.contact_outputs(Y[:, :walker.system.ny])
    weight = walker.model.body_mass(walker.params) * 9.81
    contacts = list(walker.model.contact_names)
    loads = {side: float(sum(out["fy"][-1, i] for i, c in enumerate(contacts) if c.endswith(f"_{side}")) / weight)
             for side in ("r", "l")}
    peak = float(np.max(out["fy"].sum(axis=1))) / weight if n else float("nan")
    pts = walker.model.points(Y[-1, :walker.model.nx], walker.params)
    names_p = list(walker.model.point_names)
    apart = float(abs(pts[names_p.index("ankle_r")][0] - pts[names_p.index("ankle_l")][0]))
    return StopResult(t, Y, fell, reason, at_rest_s, float(Y[-1, 0] - y0[0]), float(vx[-1]), loads, apart, vx, peak)


# --- the search that found the stopping gait ------------------------------------------------------

# Training stops: none is a case of `gaitsim study stops` (other subjects, speeds off its grid, a
# step count of 5 and 7 as well as the study's 6, perturbation draws from another seed stream).
TRAINING_SUBJECTS = ((60.0, 1.6), (95.0, 1.9), (55.0, 1.55), (105.0, 1.95))
# Off the speeds study's 0.1 m/s grid. 0.75 and 0.85 since the human-like gait became the default:
# searched without them, its stopping gait fell backwards at 0.8 m/s (where the walk is its slow
# companion) and 32 of 34 stops were at rest; with 0.85 alone, the same
TRAINING_SPEEDS = (0.75, 0.85, 0.95, 1.15, 1.45)
TRAINING_STEPS = (5, 7)
TRAINING_PERTURBATIONS = (2000, 2001)
TRAINING_PERTURBATION_FRACTION = 0.05
# Short walks from quiet standing, on the start gait (starting.py): without them, stops after the
# third and fourth step from standing landed on one foot (searched before the start gait existed)
TRAINING_STEPS_FROM_STANDING = (2, 3, 4)


def training_stops() -> list[tuple]:
    """(steps before the stop, the walk's studies.Case) of every training stop."""
    from .studies import Case

    cases = [(s, Case()) for s in TRAINING_STEPS]
    cases += [(6, Case(body_mass_kg=m, height_m=h)) for m, h in TRAINING_SUBJECTS]
    cases += [(6, Case(target_speed_m_s=v)) for v in TRAINING_SPEEDS]
    cases += [(6, Case(perturbation_seed=s, perturbation_fraction=TRAINING_PERTURBATION_FRACTION))
              for s in TRAINING_PERTURBATIONS]
    cases += [(s, Case(from_standing=True)) for s in TRAINING_STEPS_FROM_STANDING]
    return cases


def stop_traj_of(x, base: Trajectories) -> tuple[Trajectories, float]:
    """The search's point x (33 coefficient changes in COEFFICIENT_SCALE, then the ramp time's in
    RAMP_SCALE_S from RAMP_START_S): the stopping gait and its ramp time."""
    n = base.coefficient_count
    return base.changed(x, COEFFICIENT_SCALE), float(np.clip(RAMP_START_S + RAMP_SCALE_S * x[n], 0.15, 3.0))


# A stop that slams the feet down is no quiet stop: the search pays per body weight of the stop's peak
# vertical ground reaction above STOP_PEAK_BW (without it the found stops peaked at 4.4-6.7 BW,
# measured; the walk itself peaks at 2.2)
STOP_PEAK_BW = 1.5
STOP_PEAK_WEIGHT = 0.5


def stop_score(result: StopResult | None) -> float:
    """Lower is better. A walk that did not reach its stop: 300; a fall during the stop: 100 to
    200 (less the later it falls); else the hip's RMS speed over the stop's last second (m/s)
    times 10, plus 5 per body weight that the less loaded foot carries below a quarter, plus
    STOP_PEAK_WEIGHT per body weight of peak vertical ground reaction above STOP_PEAK_BW."""
    if result is None:
        return 300.0
    if result.fell:
        return 100.0 + 100.0 * (1.0 - (result.time_s[-1] - result.time_s[0]) / 3.0 if len(result.time_s) else 1.0)
    last = result.time_s >= result.time_s[-1] - 1.0
    rms = float(np.sqrt(np.mean(result.hip_speed_m_s[last] ** 2)))
    return (10.0 * rms + 5.0 * max(0.0, 0.25 - min(result.foot_loads_bw.values()))
            + STOP_PEAK_WEIGHT * max(0.0, result.peak_grf_y_bw - STOP_PEAK_BW))


def _training_score(args) -> float:
    from .studies import walker_for

    x, (steps, case) = args
    traj, ramp_s = stop_traj_of(x, load_trajectories())
    walker = walker_for(case)
    walk = walker.simulate(steps=steps, from_standing=bool(case.from_standing))
    if walk.fell or len(walk.gait.steps) < steps:
        return stop_score(None)
    try:
        return stop_score(stop_from(walker, float(walk.time_s[-1]), walk.states[-1].copy(), traj, ramp_s))
    except (ValueError, ArithmeticError):
        return 300.0


def search_stop(generations: int = 40, popsize: int = 16, sigma: float = 3.0, seed: int = 1,
                processes: int | None = None, progress=print) -> dict:
    """CMA-ES (the `cma` package) over the stopping gait, from the walking gait, in two stages: a
    quarter of the generations on one stop (the default subject after six steps: from the walking
    gait nearly every stop falls, and one stop finds a stopping gait quickly), then the rest from
    its best with a third of the step, each candidate scored by the mean of stop_score over
    training_stops(). Same seed, same result."""
    import cma
    from multiprocessing import Pool

    if generations < 2:
        raise ValueError(f"generations must be 2 or more (a quarter on one stop, the rest on all), got {generations}")
    first = max(1, generations // 4)
    from .studies import Case
    from .tune import cma_over_cases

    stages = (([(6, Case())], first, sigma), (training_stops(), generations - first, sigma / 3.0))
    best_f, best_x, t0, done = math.inf, np.zeros(34), time.perf_counter(), 0
    with Pool(processes) as pool:
        for k, (cases, gens, step) in enumerate(stages):
            es = cma.CMAEvolutionStrategy(best_x, step, {"seed": seed + k, "popsize": popsize, "verbose": -9})
            # each stage's own score
            best_f, best_x, walks = cma_over_cases(es, pool, _training_score, cases, gens, (math.inf, best_x), progress,
                                                   f"stage {k + 1} ({len(cases)} stops), ", t0)
            done += walks
    traj, ramp_s = stop_traj_of(best_x, load_trajectories())
    return {"score": best_f, "x": best_x.tolist(), "trajectories": traj, "ramp_s": ramp_s,
            "evaluations": done, "wall_s": time.perf_counter() - t0}
