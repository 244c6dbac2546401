"""The objective of the gait search: the cost of transport of a ten-step walk, held to its purpose.

An evaluation walks the point's gait and records its outcome. It is **feasible** when the walk is
clean (steps.py: the steps asked for, no fall, no scuff, bounce, stutter, flight or shuffle) and its
mean speed lies in the band (default 1.2-1.45 m/s); then the objective is the cost of transport
(cost.py; Margaria + basal by default) in J/(kg m), plus soft terms (a cheap gait that slaps the
floor or walks unlike a human is worth less, not infeasible): `peak_weight` per BW of peak
vertical ground reaction above 1.25 BW (a margin below issue 10's 1.3 BW target), `angle_weight`
per degree of joint-angle RMS from Winter's above 8 deg, and `speed_margin_weight` per m/s closer
than `speed_margin_m_s` to an edge of the band; when asked (`loading_limit_bw_s`, `gaitsim
optimize --loading-limit`), `loading_weight` per BW/s of the heel strikes' mean peak loading rate
above it (job.stride_table: the steepest 10 ms rise; issue 9's heel strike: at most 30 BW/s), and
(`--stance-min`, `--double-support-min`) `timing_weight` per percentage point of the strides' mean
stance and double support below theirs (issue 9: stance 58-64 %, double support at least 15 %).
Otherwise the objective is a graded penalty, always above any feasible gait's cost, so that the
search can climb out of what fails:

- a fall (or an integrator failure): FELL + (1 - d / d_asked) FELL,
  with d the distance walked before it and d_asked the distance of the steps asked for at the
  target speed: a walk that falls later is better than one that falls at once (a refused gait: 2 FELL);
- a walk that stays up but is not clean or leaves the band: UNFIT + min(cost, UNFIT) + FAULT per
  fault (at most 10) + SPEED per m/s outside the band.

With robustness walks (`robust_walks`, `gaitsim optimize --robust`), a gait is feasible only when
those walks (other speeds, pushes, perturbed trajectories, a start from standing) are clean too;
one that fails k of them scores UNFIT + cost + 5 FAULT k, and its reason names them.

Nothing here raises for a gait that fails: every outcome is a record with its reason.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..walking.steps import FAULTS

FELL = 100.0    # J/(kg m): the penalty floor of a fall (a good gait costs 3-8)
UNFIT = 20.0    # and of a walk that stands but is not clean or outside the speed band
FAULT = 2.0     # per fault
SPEED = 40.0    # per m/s outside the band
SPEED_BAND_M_S = (1.2, 1.45)


@dataclass
class Problem:
    """What an evaluation needs, all of it picklable (it travels to worker processes and Dask)."""
    space: object                       # SearchSpace
    trajectories: object                # the base Trajectories
    settings: dict                      # the base walk settings
    cost: str = "margaria"
    speed_band_m_s: tuple = SPEED_BAND_M_S
    steps: int = 10
    cost_options: dict = field(default_factory=dict)
    # Realism, held softly (issue 10's targets): J/(kg m) per BW of peak vertical ground reaction
    # above peak_limit_bw, and per degree of joint-angle RMS from Winter's above angle_limit_deg.
    # The peak's limit lies a margin below the 1.3 BW target: a soft term's optimum sits on its
    # limit (a search of 4000 walks held at 1.3 BW ended at 1.303).
    peak_limit_bw: float = 1.25
    peak_weight: float = 4.0
    angle_limit_deg: float = 8.0
    angle_weight: float = 0.2
    reference_angles: object = None     # Winter's (3, 101) right-leg angles in rad (None: not held)
    # Inside the band, near its edges: J/(kg m) per m/s closer than speed_margin_m_s to an edge, so
    # that the optimum sits inside the band and the search's probes around it rarely leave it.
    speed_margin_m_s: float = 0.05
    speed_margin_weight: float = 40.0
    # The heel strikes' mean peak loading rate (the steepest 10 ms rise of the vertical ground
    # reaction to its first peak, job.stride_table), held only when asked: the committed search
    # results from the fit were found without it, and their reproduce commands must still give them.
    # Not the 20-80 % average rate: a search held to it kept the heel transient just under 80 % of
    # the first peak, where the average does not see it (6 BW/s on paper, 60 in the transient).
    loading_limit_bw_s: float | None = None
    loading_weight: float = 0.05
    # The gait's timing (issue 9: stance 58-64 % of the stride, double support at least 15 %), held
    # only when asked, for the same reason: J/(kg m) per percentage point of the strides' mean stance
    # below stance_limit_pct and of their mean double support below double_support_limit_pct.
    stance_limit_pct: float | None = None
    double_support_limit_pct: float | None = None
    timing_weight: float = 0.2
    # Robustness walks (`gaitsim optimize --robust`): RobustWalks that must also be clean for the
    # gait to be feasible.
    robust_walks: tuple = ()

    def walker(self, x, speed_m_s: float | None = None):
        from ..walking.walker import Walker

        traj, settings = self.space.apply(x, self.trajectories, self.settings)
        return Walker(settings, traj, speed_m_s=speed_m_s)


@dataclass(frozen=True)
class RobustWalk:
    """A walk a robust gait must also make cleanly: at another speed, pushed on the trunk, with its
    trajectories perturbed (studies.perturbed: every coefficient times 1 + U(-f, f)), or started
    from quiet standing."""
    name: str
    speed_m_s: float | None = None
    push_Ns: float | None = None
    push_onset_s: float | None = None
    perturbation_seed: int | None = None
    perturbation_fraction: float = 0.10
    from_standing: bool = False


# Robustness walks that no study walks (tune.py's training kind: speeds off the studies' 0.8-1.6
# grid, pushes of 12 N s at times the push study does not use, perturbation draws from tune.py's
# seeds, not the perturb study's), so the studies still measure how a gait found with them
# generalizes. `--robust` takes the first four, `--robust all` all seven; `--robust start-pushes` (for
# a gait searched at another speed with --speed, where the 0.95 and 1.45 m/s walks would scale it far
# from where it walks) the start from standing and the two pushes.
PUSHES = (RobustWalk("pushed forward 12 N s at 2.1 s", push_Ns=12.0, push_onset_s=2.1),
          RobustWalk("pushed backward 12 N s at 2.4 s", push_Ns=-12.0, push_onset_s=2.4))
SPEEDS_AND_PUSHES = (RobustWalk("slower, 0.95 m/s", speed_m_s=0.95), RobustWalk("faster, 1.45 m/s", speed_m_s=1.45),
                     *PUSHES)
PERTURBED_DRAWS = tuple(RobustWalk(f"perturbed 10 % (draw {s})", perturbation_seed=s) for s in (1000, 1001))
FROM_STANDING = RobustWalk("from quiet standing", from_standing=True)
ROBUST_SETS = {"speeds-pushes": SPEEDS_AND_PUSHES,
               "start-pushes": (FROM_STANDING, *PUSHES),
               "all": SPEEDS_AND_PUSHES + PERTURBED_DRAWS + (FROM_STANDING,)}
# 'perturbed': 'all' with four more perturbed draws. A gait searched on 'all' for its loading lost
# what its gains had bought of the perturb study (94 % -> 82 %; issue 9, stop 31's note).
ROBUST_SETS["perturbed"] = ROBUST_SETS["all"] + tuple(
    RobustWalk(f"perturbed 10 % (draw {s})", perturbation_seed=s) for s in range(1002, 1006))
# 'pushes-perturbed' (for --speed, a companion of a gait that starts on a start gait of its own):
# the two pushes and two perturbed draws. Not from standing: a gait file walks from standing without
# a start gait, and the human-like gait alone falls from standing (0 of 3000 candidates feasible
# with 'start-pushes'); its starts are studied with its start gait afterwards.
ROBUST_SETS["pushes-perturbed"] = PUSHES + PERTURBED_DRAWS

def evaluate(problem: Problem, x) -> dict:
    """One walk of the point x (a record: the objective, its reason and the gait's figures)."""
    from ..walking.cost import cost_of_walk

    x = [float(v) for v in x]
    t0 = time.perf_counter()
    record = {"params": x, "objective": math.nan, "feasible": False, "fell": True, "clean": False, "reason": "",
              "cost_J_kg_m": math.nan, "speed_m_s": math.nan, "distance_m": 0.0, "steps": 0, "faults": 0,
              "peak_grf_y_bw": math.nan, "stance_pct": math.nan, "loading_rate_bw_s": math.nan,
              "peak_loading_rate_bw_s": math.nan, "stride_stance_pct": math.nan, "double_support_pct": math.nan,
              "angle_rms_deg": math.nan, "realism_penalty": 0.0}
    try:
        walker = problem.walker(x)
        result = walker.simulate(steps=problem.steps)
    except (ValueError, ArithmeticError) as exc:  # a gait the walker refuses is an outcome, not the end of the search
        record.update(objective=2 * FELL, reason=f"refused: {exc}", wall_s=time.perf_counter() - t0)
        return record
    record.update(outcome(problem, walker, result, cost_of_walk))
    if problem.robust_walks and record["feasible"]:
        failed = robustness_failures(problem, x)
        record["robust_failed"] = failed
        if failed:
            record["feasible"] = False
            record["objective"] = UNFIT + min(record["cost_J_kg_m"], UNFIT) + FAULT * 5 * len(failed)
            record["reason"] = "not robust: " + "; ".join(failed)
    record["wall_s"] = time.perf_counter() - t0
    return record


def robustness_failures(problem: Problem, x) -> list[str]:
    """The robustness walks of the point x that are not clean, each with its reasons."""
    from ..walking.studies import perturbed
    from ..walking.walker import Push, Walker

    failed = []
    traj, settings = problem.space.apply(x, problem.trajectories, problem.settings)
    for w in problem.robust_walks:
        try:
            walk_traj = traj if w.perturbation_seed is None else perturbed(traj, w.perturbation_seed, w.perturbation_fraction)
            push = None if w.push_Ns is None else Push(w.push_Ns, w.push_onset_s)
            r = Walker(settings, walk_traj, speed_m_s=w.speed_m_s).simulate(steps=problem.steps, push=push,
                                                                            from_standing=w.from_standing)
        except (ValueError, ArithmeticError) as exc:
            failed.append(f"{w.name}: refused ({exc})")
            continue
        if not r.clean:
            failed.append(f"{w.name}: {', '.join(r.not_clean_because())}")
    return failed


def outcome(problem: Problem, walker, result, cost_of_walk) -> dict:
    lo, hi = problem.speed_band_m_s
    faults = int(sum(len(getattr(result.gait, k)) for k in FAULTS))
    distance = float(result.distance_m())
    speed = float(result.speed_m_s())
    weight = result.body_mass_kg * 9.81
    peak = max((float(np.max(g["fy"], initial=0.0)) for g in result.grf.values()), default=0.0) / weight
    cost = cost_of_walk(result, problem.cost, **problem.cost_options)["cost_of_transport_J_kg_m"] if distance > 0 else math.nan
    rec = {"fell": bool(result.fell), "clean": bool(result.clean), "steps": int(result.steps), "faults": faults,
           "distance_m": distance, "speed_m_s": speed, "cost_J_kg_m": float(cost), "peak_grf_y_bw": peak,
           "stance_pct": stance_pct(result), **stride_figures(walker, result)}
    target = walker.settings["velocity"]["speed_target"]
    asked = problem.steps * target * walker.traj.period_s / 2
    if result.fell or not math.isfinite(cost):
        rec["objective"] = FELL + FELL * (1.0 - min(distance / asked, 1.0))
        rec["reason"] = f"fell: {result.fall_reason}" if result.fell else "walked no distance"
        return rec
    excess = max(lo - speed, speed - hi, 0.0) if math.isfinite(speed) else 1.0
    rec["feasible"] = bool(result.clean and excess == 0.0)
    rec["angle_rms_deg"] = angle_rms(result, problem.reference_angles)
    angle_excess = rec["angle_rms_deg"] - problem.angle_limit_deg if math.isfinite(rec["angle_rms_deg"]) else 0.0
    near_edge = max(0.0, problem.speed_margin_m_s - min(speed - lo, hi - speed))
    loading_excess = 0.0
    if problem.loading_limit_bw_s is not None and math.isfinite(rec["peak_loading_rate_bw_s"]):
        loading_excess = max(0.0, rec["peak_loading_rate_bw_s"] - problem.loading_limit_bw_s)
    realism = (problem.peak_weight * max(0.0, peak - problem.peak_limit_bw)
               + problem.angle_weight * max(0.0, angle_excess) + problem.speed_margin_weight * near_edge
               + problem.loading_weight * loading_excess + problem.timing_weight * timing_shortfall(problem, rec))
    rec["realism_penalty"] = float(realism)
    if rec["feasible"]:
        rec["objective"], rec["reason"] = float(cost) + realism, "feasible"
        return rec
    rec["objective"] = UNFIT + min(cost, UNFIT) + FAULT * min(faults, 10) + SPEED * excess
    why = list(result.not_clean_because())
    if excess > 0:
        why.append(f"speed {speed:.3f} m/s outside {lo:g}-{hi:g} m/s")
    rec["reason"] = "; ".join(why)
    return rec


def timing_shortfall(problem: Problem, rec: dict) -> float:
    """Percentage points of mean stance and double support below their limits (those asked for); a
    walk without a complete stride falls short by the whole limit."""
    short = 0.0
    for limit, key in ((problem.stance_limit_pct, "stride_stance_pct"),
                       (problem.double_support_limit_pct, "double_support_pct")):
        if limit is not None:
            value = rec.get(key, math.nan)
            short += max(0.0, limit - (value if math.isfinite(value) else 0.0))
    return short


def reference_angles():
    """Winter's right hip, knee and ankle over one cycle on 101 points (rad), for angle_rms."""
    from ..walking.trajectories import JOINTS, load_reference

    ref = load_reference("winter-normative-gait")
    grid = np.linspace(0, 1, 101)
    return np.array([np.interp(grid, np.asarray(ref.phase), np.asarray(ref.angles[j])) for j in JOINTS])


def angle_rms(result, reference) -> float:
    """RMS (deg) of the right leg's stride-averaged hip, knee and ankle from `reference` (nan without it)."""
    from ..walking.job import _normalized, _strides

    if reference is None:
        return math.nan
    names = list(result.state_names)
    strides = [(a, b) for a, b in _strides(result, "r") if b - a > 10]
    if not strides:
        return math.nan
    d = [np.mean([_normalized(result.states[:, names.index(f"{j}_r")], a, b) for a, b in strides], axis=0) - ref
         for j, ref in zip(("hip", "knee", "ankle"), reference)]
    return float(np.degrees(np.sqrt(np.mean(np.square(d)))))


def stride_figures(walker, result) -> dict:
    """The heel strikes' mean average and peak loading rates, BW/s, and the strides' mean stance
    (`stride_stance_pct`) and double support, % (job.stride_table; nan without one)."""
    from ..walking.job import stride_means, stride_table

    means = stride_means(stride_table(walker, result), ("loading_rate_bw_s", "peak_loading_rate_bw_s",
                                                        "stance_pct", "double_support_pct"))
    means["stride_stance_pct"] = means.pop("stance_pct")
    return means


def stance_pct(result) -> float:
    """The right foot's stance as a percentage of its strides (heel strike to heel strike)."""
    from ..walking.job import _strides

    on = result.grf["r"]["fy"] > 1.0
    values = [100.0 * float(np.mean(on[a:b])) for a, b in _strides(result, "r") if b - a > 2]
    return float(np.mean(values)) if values else math.nan
