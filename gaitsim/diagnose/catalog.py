"""The catalog of the diagnosis: model transformations the errors-in-variables fit can carry,
each with its physical (or measurement) explanation and the signature it leaves in the base's
residual, and how each is fitted from the current model's solution."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..foot import eiv

QUICK_NFEV = 30  # each start of an entry's quick refit
LAG_START_S = 0.010  # the plate lag's fits start this far on either side of zero
# The toe's starts: its sphere's stiffness (N/m^3) and the MTP joint's (N m/rad), from the current
# solution and staged from the recorded path
TOE_STARTS = ((1e7, 3.0), (3e7, 10.0))
TOE_STAGED_STARTS = ((1e8, 10.0), (3e8, 30.0))


@dataclass(frozen=True)
class Entry:
    """One model transformation of the catalog."""
    name: str
    kind: str  # "physics" or "measurement"
    explanation: str
    signature: str  # what it leaves in the base's residual
    parameters: tuple  # (name, lower, upper, unit)
    excludes: tuple = ()  # entries it cannot be combined with (no generated model has both)


CATALOG = (
    Entry("midfoot", "physics",
          "a third contact sphere under the lateral arch (foot_rigid3): a low arch or a soft mid-foot carries load in "
          "mid-stance that the heel and metatarsal spheres must otherwise carry",
          "in mid-stance the base's normal force misses while the COP is under the mid-foot, and its COP is pulled "
          "towards the heel or the metatarsal head",
          (("k_mid", 1e5, 1e10, "N/m^3"), ("mid_x", eiv.MID_LOWER[1], eiv.MID_UPPER[1], "m, foot frame"),
           ("mid_y", eiv.MID_LOWER[2], eiv.MID_UPPER[2], "m, foot frame")), ("toe",)),
    Entry("toe", "physics",
          "a toe segment on a spring-damper MTP joint at the metatarsal head (foot_toe): the toes carry load in "
          "push-off and hold the COP ahead of the metatarsal head after the heel rises",
          "in push-off and toe-off the base's COP lags behind the recorded one (the recorded COP ahead of the "
          "metatarsal head) and its normal force ends early",
          (("k_toe", 1e5, 1e10, "N/m^3"), ("k_mtp", 0.01, 500.0, "N m/rad"),
           ("toe_x", eiv.TOE_LOWER[2], eiv.TOE_UPPER[2], "m from the MTP joint"),
           ("toe_y", eiv.TOE_LOWER[3], eiv.TOE_UPPER[3], "m from the MTP joint")), ("midfoot",)),
    Entry("damping_asymmetry", "physics",
          "the contact's damping differs between compression and recovery (the volumetric law's restitution "
          "option): heel-pad and plantar tissue dissipate more energy on the way back than on the way in (or less), "
          "which a law with one damping cannot hold",
          "normal-force errors of opposite sign where a sphere is compressed (heel strike, loading) and where it "
          "recovers (push-off, toe-off), largest where the penetration changes fastest",
          (("restitution_damping_ratio", float(np.exp(eiv.RESTITUTION_LOWER[0])), float(np.exp(eiv.RESTITUTION_UPPER[0])),
            "x the compressing damping"),)),
    Entry("rolling_resistance", "physics",
          "a rolling-resistance moment at every sphere (the volumetric law's rolling option): a soft layer (heel "
          "pad, shoe sole) deforms ahead of a rolling contact and shifts its pressure forward, beyond what the "
          "law's damping gives",
          "a COP error in the direction of the foot's rotation while it rolls (heel rocker after heel strike, "
          "forefoot rocker in push-off), none in flat-foot mid-stance; the normal force barely changes",
          (("rolling_arm", eiv.ROLLING_LOWER[0], eiv.ROLLING_UPPER[0], "m"),)),
    Entry("plate_lag", "measurement",
          "a time lag between the force plate and the motion capture (unsynchronised clocks or a filter's delay): "
          "the plate's record at t holds the force of t - lag",
          "errors of opposite sign where the force rises and where it falls (heel strike against push-off), a COP "
          "error that follows the COP's speed",
          (("plate_lag", eiv.LAG_LOWER[0], eiv.LAG_UPPER[0], "s"),)),
)
BY_NAME = {e.name: e for e in CATALOG}
FIT_ORDER = ("plate_lag", "rolling_resistance", "damping_asymmetry", "midfoot", "toe")  # cheapest first: a better valley an entry shows is found early
# What would tell two entries apart when the data cannot
SEPARATES = {frozenset(("midfoot", "toe")): "a pressure insole or a plate under the forefoot alone (where the load is "
                                             "carried), or a marker on the hallux (the toe's angle)",
             frozenset(("midfoot", "plate_lag")): "a synchronisation pulse recorded by both the plate and the cameras",
             frozenset(("toe", "plate_lag")): "a synchronisation pulse recorded by both the plate and the cameras, "
                                              "or a marker on the hallux"}


def too_small(name: str, ph: eiv.Physics, models: list) -> str:
    """Why a fitted entry is below what the recording can resolve (empty when it is not): a plate
    lag shorter than one sample of the record is within the record's own timing (its samples, and
    the interpolation of markers and plate onto them), and labs synchronise to a frame."""
    if name == "plate_lag":
        dt = min(float(np.median(np.diff(m.d.t))) for m in models)
        if abs(ph.lag_s) < dt:
            return f"a lag of {1e3 * ph.lag_s:.1f} ms, shorter than one sample of the record ({1e3 * dt:.1f} ms)"
    return ""


# One-number entries, nested at zero of their number (vector name): the smallest size a recording
# resolves is read off the entry's fit (resolution()).
NESTED_AT_ZERO = {"damping_asymmetry": "log_restitution_ratio", "rolling_resistance": "rolling_arm_m",
                  "plate_lag": "plate_lag_s"}


def resolution(name: str, fit: eiv.LocalFit, residual_sd: float, threshold: float) -> str:
    """How far from zero an entry's number must lie for this recording to pass the criterion: its
    standard error at the entry's fit (the corrections free with it) times the residual's standard
    deviation and sqrt(threshold), the curvature of the cost taken as constant. In words; empty for
    entries of more numbers."""
    if name not in NESTED_AT_ZERO:
        return ""
    se = fit.standard_errors().get(NESTED_AT_ZERO[name])
    if se is None or not np.isfinite(se):
        return ""
    delta = se * residual_sd * np.sqrt(threshold)
    if name == "damping_asymmetry":
        top = float(np.exp(eiv.RESTITUTION_UPPER[0]))
        if np.exp(delta) >= top:
            return f"no recovering damping within the catalog's range (up to {top:g}x the compressing one) would have shown"
        return (f"only a recovering damping above {np.exp(delta):.2g}x (or below {np.exp(-delta):.2g}x) the compressing one "
                   "would have shown")
    if name == "rolling_resistance":
        if delta >= eiv.ROLLING_UPPER[0]:
            return f"no rolling arm within the catalog's range (up to {1e3 * eiv.ROLLING_UPPER[0]:g} mm) would have shown"
        return f"only a rolling arm above {1e3 * delta:.1f} mm would have shown"
    return f"only a plate lag beyond +-{1e3 * delta:.1f} ms would have shown"


def _best(fits: list) -> eiv.LocalFit:
    return min(fits, key=lambda f: f.cost)


def _from_starts(models: list, starts: list, locs0: list, quick: eiv.EIVOptions, full: eiv.EIVOptions) -> eiv.LocalFit:
    """Quick refits from each start (the current corrections), the best refined."""
    best = _best([eiv.local_fit(models, quick, st, locs0) for st in starts])
    return eiv.local_fit(models, full, best.physics, best.locals)


def fit_entry(name: str, models: list, current: eiv.LocalFit, opt: eiv.EIVOptions, say) -> tuple[eiv.LocalFit, list]:
    """The entry added to the current model and fitted from its solution: a few quick starts, the
    best refined. Returns the fit and the models it was fitted on (foot_toe has its own)."""
    ph0, locs0 = current.physics, [loc.copy() for loc in current.locals]
    quick = replace(opt, max_nfev=QUICK_NFEV)
    full = replace(opt, max_nfev=opt.stage_nfev[1])
    if name == "midfoot":
        starts = [ph0.with_midfoot(np.exp(eiv.MID_LOWER[0]), (0.5 * (ph0.heel[0] + ph0.meta[0]), ph0.meta[1]))]  # nested
        starts += [ph0.with_midfoot(2e8, ph0.midfoot_under_sole(u, 0.0)) for u in (0.35, 0.5, 0.65)]
        return _from_starts(models, starts, locs0, quick, full), models
    if name == "damping_asymmetry":  # nested (ratio 1) and one start on either side
        starts = [ph0.with_restitution(r) for r in (1.0, 0.4, 2.5)]
        return _from_starts(models, starts, locs0, quick, full), models
    if name == "rolling_resistance":  # nested (no arm) and a centimetre
        starts = [ph0.with_rolling(a) for a in (0.0, 0.01)]
        return _from_starts(models, starts, locs0, quick, full), models
    if name == "plate_lag":
        # From the current solution the corrections have absorbed the lag: a lag started there meets
        # them doubled and returns to zero (measured: a true 11.5 ms lag fitted as 4 ms at a higher
        # cost). So the staged fit starts again from the recorded path, on either side of zero.
        tried = [eiv.local_fit(models, quick, ph0.with_lag(0.0), locs0)]
        tried += [eiv.staged_fit(models, ph0.with_lag(lag), opt) for lag in (-LAG_START_S, LAG_START_S)]
        best = _best(tried)
        return eiv.local_fit(models, full, best.physics, best.locals), models
    if name == "toe":
        # foot_toe's own models (a fourth channel, the toe angle, held by the MTP balance); every start
        # sets the toe angle from the toe's own motion (toe_init). The hindfoot is free: the base
        # moved its metatarsal sphere ahead to catch the push-off COP that the toe carries (measured:
        # 1-3 cm on SYNTHETIC toe truths), and its corrections bent the path to it. So, as for the
        # lag, two kinds of start: from the current solution (the nested toe, which carries under a
        # newton on the softest joint, and soft toes on soft joints), and staged fits from the
        # recorded path (loaded toes on stiffer joints), which ended 2-4 times lower on two of three
        # toe truths and higher on the third. The blocked cross-validation guards against what
        # freeing the hindfoot costs on a single stance.
        toe_opt = replace(opt, model="foot_toe")
        toe_models = [eiv.StanceModel(m.d, toe_opt) for m in models]
        for tm, m in zip(toe_models, models):
            tm.row_weight = m.row_weight
        quick_toe = replace(toe_opt, max_nfev=QUICK_NFEV)
        tried = []
        for st in [ph0.with_toes(np.exp(eiv.TOE_LOWER[0]), np.exp(eiv.TOE_LOWER[1]))] + [ph0.with_toes(*k) for k in TOE_STARTS]:
            locs = [eiv.toe_init(tm, st, np.concatenate([loc, np.zeros(tm.K)])) for tm, loc in zip(toe_models, locs0)]
            tried.append(eiv.local_fit(toe_models, quick_toe, st, locs))
        staged = replace(toe_opt, stage_nfev=(2 * QUICK_NFEV, 2 * QUICK_NFEV))
        tried += [eiv.staged_fit(toe_models, ph0.with_toes(*k), staged) for k in TOE_STAGED_STARTS]
        best = _best(tried)
        return eiv.local_fit(toe_models, replace(full, model="foot_toe"), best.physics, best.locals), toe_models
    raise ValueError(f"no catalog entry {name!r}; the catalog: {[e.name for e in CATALOG]}")


def without_entry(name: str, res: eiv.LocalFit, models: list) -> tuple[eiv.Physics, list]:
    """An entry's solution with the entry taken out (the physics and corrections it ended with)."""
    ph = res.physics
    if name == "midfoot":
        return replace(ph, k_mid=None, mid=None), [loc.copy() for loc in res.locals]
    if name == "plate_lag":
        return replace(ph, lag_s=None), [loc.copy() for loc in res.locals]
    if name == "damping_asymmetry":
        return replace(ph, restitution_ratio=None), [loc.copy() for loc in res.locals]
    if name == "rolling_resistance":
        return replace(ph, rolling_arm=None), [loc.copy() for loc in res.locals]
    if name == "toe":
        return (replace(ph, k_toe=None, k_mtp=None, toe=None),
                [loc[:eiv.HEAD + 3 * m.K].copy() for loc, m in zip(res.locals, models)])
    raise ValueError(name)


def list_catalog() -> str:
    lines = []
    for e in CATALOG:
        params = ", ".join(f"{n} [{lo:g}, {hi:g}] {unit}" for n, lo, hi, unit in e.parameters)
        lines.append(f"{e.name} ({e.kind}): {e.explanation}.\n    signature: {e.signature}.\n    parameters: {params}")
    lines.append("already in the base (never a candidate): the plate's zero offsets (Fx, Fy) and, on a treadmill, the "
                 "belt speed's error are estimated with every fit; an offset of the driving ankle point in the foot is "
                 "taken up exactly by the fitted sphere centres")
    lines.append("not in the catalog yet: bristle (pre-sliding) friction, whose force depends on the slip's history and "
                 "so does not fit the per-sample Jacobian of the errors-in-variables fit")
    return "\n".join(lines)
