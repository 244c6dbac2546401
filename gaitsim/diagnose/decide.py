"""Diagnose the mismatch between a foot model and its recordings: where it is, which physics (or
which measurement error) the model left out, and whether adding it improves the fit on data the
fit did not see.

The base is the errors-in-variables fit of gaitsim.foot.eiv (foot_rigid2, volumetric contact,
Coulomb friction, kinematics estimated with the physics; the plate's zero offsets and a treadmill
belt's speed error are already among its unknowns). Then:

- locate: the base's residuals per channel (normal force, friction force, COP) in five phases of
  the loaded stance and in four regions of the foot (where the recorded COP lies between the
  fitted spheres), with size and sign, in words;
- each catalog entry (CATALOG) is a model transformation the fit can carry: a generated model
  (foot_rigid3's mid-foot sphere, foot_toe's toe segment) or a measurement term (a time lag
  between the plate and the markers). Each is fitted from the base's solution (quick refits from
  a few starts; the base is nested in every entry, so the refit can only lower the cost). An
  entry's gain counts against the base refitted from the entry's solution with the entry taken
  out; when that finds a lower base, the entries are tried again from it, and one that passes
  there is fitted from the first base too and keeps the better fit;
- an entry is accepted only when (1) an information criterion agrees: the cost falls by more than
  k ln(n_eff) / 2 in units of the base's own residual variance, where n_eff counts the plate
  samples divided by their correlation length (filtered signals are correlated over about
  rate / (2 f_c) samples) and the variance is the base's residual per effective sample (at least
  the noise read in swing), so a base that misses for any reason raises the bar; and (2) blocked
  cross-validation over time agrees: the COP of blocks of 40 ms of the loaded stance is held out
  in turn (three interleaved folds; the forces stay, so the corrections there are still held by
  them and not by the markers alone, whose error a stiff contact amplifies tenfold: held out, a
  Coulomb friction force jumps between sticking and sliding, measured 18 % BW), base and entry
  refitted without them from their full fits, and the held-out COP error must fall on average by
  more than its standard error over the blocks (VALIDATION_SE). With several stances of a subject
  each stance is left out in turn instead (stance_out_cv): the physics refitted on the others,
  the left-out stance's corrections refitted under them, its error scored per block by the same
  rule;
- when two entries pass and their criteria differ by less than one parameter's penalty, the data
  cannot tell them apart: both are reported as undetermined, with the measurement that would
  separate them, and neither is added;
- the accepted entry becomes the base and the others are tried again on top of it, until none
  passes.

The decision uses the recording alone: noise from its swing, correlation from its stated filters
(or none), no threshold tuned to a generator.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..foot import eiv
from ..foot.recording import FootRecording
from .catalog import BY_NAME, CATALOG, FIT_ORDER, SEPARATES, fit_entry, resolution, too_small, without_entry
from .locate import errors_of, locate

BLOCK_S = 0.040  # held-out blocks of the blocked cross-validation
FOLDS = 3
CV_NFEV = 40  # a fold's refit starts from the full fit: a few dozen evaluations reach its minimum
# The held-out COP error must fall by more than its own noise: one standard error of the mean drop
# over the held-out blocks (an effect at heel strike or push-off lowers a few blocks a lot and
# leaves the rest alone, so the spread is wide by nature)
VALIDATION_SE = 1.0


@dataclass
class Candidate:
    name: str
    kind: str
    k: int  # parameters added
    statistic: float = float("nan")  # 2 (cost drop) / residual variance
    threshold: float = float("nan")  # k ln(n_eff)
    passes_criterion: bool = False
    validation_before: dict = field(default_factory=dict)  # held-out error of the current model
    validation_after: dict = field(default_factory=dict)
    validation_gain: float = float("nan")  # mean held-out drop per block, in units of its standard error
    passes_validation: bool = False
    accepted: bool = False
    parameters: dict = field(default_factory=dict)
    cost: float = float("nan")
    reference_cost: float = float("nan")  # the model without it: the current one, or refitted from its solution
    fit_s: float = 0.0
    round: int = 1
    note: str = ""
    resolves: str = ""  # the smallest size of it this recording would have passed the criterion with (one-number entries)


@dataclass
class Diagnosis:
    stances: list
    base: str
    n_eff: float
    residual_variance: float
    mismatch: list  # rows: channel, phase, region, mean and RMS error
    findings: list  # the mismatch in words
    candidates: list
    added: list
    undetermined: list
    undetermined_why: str
    base_physics: dict
    final_physics: dict
    base_errors: dict
    final_errors: dict
    remaining: list  # the residual after the last accepted entry, in words
    wall_s: float
    validation: str
    figures: list = field(default_factory=list)
    fits: tuple = field(default=(), repr=False)  # (base LocalFit, final LocalFit, its models): for figures

    def as_dict(self) -> dict:
        from dataclasses import asdict
        out = asdict(replace(self, fits=()))
        out.pop("fits")
        return out

    def text(self) -> str:
        lines = [f"diagnosis of {', '.join(self.stances)} (base {self.base}, kinematics estimated; "
                 f"{self.n_eff:.0f} effective samples, residual variance {self.residual_variance:.2f} x the swing noise)"]
        lines.append("where the base misses:")
        lines += [f"  {s}" for s in self.findings] or ["  nowhere above the noise"]
        lines.append(f"candidates ({self.validation}):")
        for c in self.candidates:
            verdict = "ACCEPTED" if c.accepted else "rejected"
            lines.append(f"  round {c.round} {c.name:10s} ({c.kind}, +{c.k}): criterion {c.statistic:8.1f} vs "
                         f"{c.threshold:5.1f} [{'pass' if c.passes_criterion else 'fail'}], held-out gain "
                         f"{c.validation_gain:5.1f} SE [{'pass' if c.passes_validation else 'fail'}]  {verdict}"
                         + (f"  ({c.note})" if c.note else ""))
        if self.added:
            kinds = {c.name: c.kind for c in self.candidates}
            lines.append("added: " + ", ".join(f"{n} ({kinds[n]})" for n in self.added))
        else:
            lines.append("added: nothing passed both tests")
        blind = [f"{c.name}: {c.resolves}" for c in self.candidates if c.resolves and not c.accepted
                 and not c.passes_criterion and c.round == 1]
        if blind:
            lines.append("what this recording could have shown (at the residual it has):")
            lines += [f"  {b}" for b in blind]
        if self.undetermined:
            lines.append(f"cannot tell apart: {' / '.join(self.undetermined)}: {self.undetermined_why}")
        b, f = self.base_errors, self.final_errors
        lines.append(f"fit: normal {b['normal_rmse_pct_bw']:.2f} -> {f['normal_rmse_pct_bw']:.2f} % BW, friction "
                     f"{b['friction_rmse_pct_bw']:.2f} -> {f['friction_rmse_pct_bw']:.2f} % BW, COP "
                     f"{b['cop_rmse_cm']:.2f} -> {f['cop_rmse_cm']:.2f} cm")
        if self.added and self.remaining:
            lines.append("what remains:")
            lines += [f"  {s}" for s in self.remaining]
        lines.append(f"({self.wall_s:.0f} s)")
        return "\n".join(lines)


def _rows_in_noise(m: eiv.StanceModel) -> float:
    """Effective number of force samples of a stance: its rows divided by their correlation length."""
    return float(_n_force_rows(m) * m.force_w ** 2)


def force_sse(models: list, ph: eiv.Physics, locals_: list) -> float:
    system = eiv.contact_system(ph)
    return float(sum(np.sum(m.force_residual(ph, loc, system)[:_n_force_rows(m)] ** 2) for m, loc in zip(models, locals_)))


def _n_force_rows(m: eiv.StanceModel) -> int:
    n = len(m.d.t)
    return n * (1 + int(m.opt.use_friction) + int(m.opt.use_cop and m.d.cop is not None))


def _blocks(m: eiv.StanceModel) -> np.ndarray:
    """Block index (0, 1, ...) of every recorded sample of the loaded stance, -1 elsewhere (swing
    stays in every fold: it holds the zero offsets)."""
    d = m.d
    idx = np.full(len(d.t), -1)
    loaded = np.flatnonzero(d.fy > eiv.UNLOADED * d.weight_n)
    if len(loaded):
        t0 = d.t[loaded[0]]
        span = slice(loaded[0], loaded[-1] + 1)
        idx[span] = ((d.t[span] - t0) // BLOCK_S).astype(int)
    return idx


def _held_out_sse(models: list, ph: eiv.Physics, locals_: list, masks: list, first_channel: int = 2) -> list:
    """Per held-out block, the scaled residual's sum of squares of the held-out channels: from
    first_channel on of (Fy, Fx, moment); by default the COP's moment (the fit saw the block's forces)."""
    out = {}
    system = eiv.contact_system(ph)
    for si, (m, loc, (blocks, held)) in enumerate(zip(models, locals_, masks)):
        saved = m.row_weight
        m.row_weight = np.ones((3, len(m.d.t)))
        r = m.force_residual(ph, loc, system)[:_n_force_rows(m)].reshape(-1, len(m.d.t))[first_channel:]
        m.row_weight = saved
        for b in np.unique(blocks[held]):
            out[(si, int(b))] = float(np.sum(r[:, blocks == b] ** 2))
    return [out[k] for k in sorted(out)]


def _held_out_errors(models: list, ph: eiv.Physics, locals_: list, held: list) -> dict:
    """The COP RMSE (cm) over the held-out samples."""
    err = []
    for m, loc, h in zip(models, locals_, held):
        rec = m.recorded_cop(loc)
        if rec is None:
            continue
        _, fy, mom, _, _ = m.predict(ph, loc)
        with np.errstate(invalid="ignore", divide="ignore"):
            e = (m.x0 + mom / fy - rec)[h & m.loaded]
        err.append(e[np.isfinite(e)])
    err = np.concatenate(err) if err else np.array([])
    return {"cop_rmse_cm": 100 * float(np.sqrt(np.mean(err ** 2))) if len(err) else float("nan")}


def blocked_cv(models_a: list, fit_a: eiv.LocalFit, models_b: list, fit_b: eiv.LocalFit, opt: eiv.EIVOptions) -> tuple:
    """Held-out error of model a (the current one) and b (with the entry), over FOLDS interleaved
    folds of BLOCK_S blocks of the loaded stance: each refitted without the fold's blocks, from
    its full fit. Returns (errors a, errors b, per-block drop a - b in scaled SSE)."""
    cv = replace(opt, max_nfev=CV_NFEV)
    drops = []
    ea, eb = [], []
    for fold in range(FOLDS):
        masks = []
        for m in models_a:
            blocks = _blocks(m)
            held = (blocks >= 0) & (blocks % FOLDS == fold)
            masks.append((blocks, held))
        results = []
        for models, fit in ((models_a, fit_a), (models_b, fit_b)):
            for m, (_, held) in zip(models, masks):
                m.row_weight = np.vstack([np.ones(len(held)), np.ones(len(held)), ~held]).astype(float)  # the COP held out
            refit = eiv.local_fit(models, _cv_options(cv, fit.physics), fit.physics, [loc.copy() for loc in fit.locals])
            for m in models:
                m.row_weight = np.ones((3, len(m.d.t)))
            results.append((models, refit))
        sse_a = _held_out_sse(results[0][0], results[0][1].physics, results[0][1].locals, masks)
        sse_b = _held_out_sse(results[1][0], results[1][1].physics, results[1][1].locals, masks)
        drops += [a - b for a, b in zip(sse_a, sse_b)]
        held = [h for _, h in masks]
        ea.append(_held_out_errors(results[0][0], results[0][1].physics, results[0][1].locals, held))
        eb.append(_held_out_errors(results[1][0], results[1][1].physics, results[1][1].locals, held))
    pool = lambda rows: {k: float(np.sqrt(np.mean([r[k] ** 2 for r in rows]))) for k in rows[0]}  # noqa: E731
    return pool(ea), pool(eb), np.array(drops)


def _criterion(cost_drop: float, k: int, variance: float, n_eff: float) -> tuple[float, float]:
    """The information criterion: 2 (cost drop) / residual variance, against k ln(n_eff)."""
    return 2 * cost_drop / variance, k * np.log(max(n_eff, 2.0))


def _cv_options(cv: eiv.EIVOptions, ph: eiv.Physics) -> eiv.EIVOptions:
    """A fold's options: with a toe, the hindfoot held (the toe's fit starts from the rigid foot's)."""
    if ph.toes:
        return replace(cv, model="foot_toe", fixed=tuple(set(cv.fixed) | set(eiv.PHYSICS_NAMES)))
    return cv


def stance_out_cv(models_a: list, fit_a: eiv.LocalFit, models_b: list, fit_b: eiv.LocalFit, opt: eiv.EIVOptions) -> tuple:
    """Held-out error of model a (the current one) and b (with the entry), one stance left out at a
    time: the physics refitted on the other stances (from the full fit), then only the held-out
    stance's offsets and corrections refitted under them, to all its signals (the first way of
    gaitsim.foot.eiv.held_out: physics that carry over need smaller corrections and fit better),
    compared per BLOCK_S block of its loaded stance over the three channels. Its COP alone left
    unseen was tried first and failed on a concealed rolling resistance of two stances (-0.5 SE): a
    whole stance's COP unseen leaves its x corrections to the friction of a sticking foot, which
    holds them to no better than the COP error itself. Returns (errors a, errors b, per-block drop
    a - b in scaled SSE)."""
    cv = replace(opt, max_nfev=CV_NFEV)
    drops, ea, eb = [], [], []
    for i in range(len(models_a)):
        blocks = _blocks(models_a[i])
        mask = (blocks, blocks >= 0)
        results = []
        for models, fit in ((models_a, fit_a), (models_b, fit_b)):
            cvo = _cv_options(cv, fit.physics)
            train = [m for j, m in enumerate(models) if j != i]
            refit = eiv.local_fit(train, cvo, fit.physics, [loc.copy() for j, loc in enumerate(fit.locals) if j != i])
            held = models[i]
            alone = eiv.local_fit([held], replace(cvo, fixed=refit.physics.names), refit.physics, [fit.locals[i].copy()])
            results.append(([held], alone))
        sse = [_held_out_sse(ms, r.physics, r.locals, [mask], first_channel=0) for ms, r in results]
        drops += [a - b for a, b in zip(*sse)]
        ea.append(_held_out_errors(results[0][0], results[0][1].physics, results[0][1].locals, [mask[1]]))
        eb.append(_held_out_errors(results[1][0], results[1][1].physics, results[1][1].locals, [mask[1]]))
    pool = lambda rows: {k: float(np.sqrt(np.nanmean([r[k] ** 2 for r in rows]))) for k in rows[0]}  # noqa: E731
    return pool(ea), pool(eb), np.array(drops)


def diagnose(recordings: list[FootRecording], base: str = "foot_rigid2", catalog: tuple | None = None,
             opt: eiv.EIVOptions | None = None, progress=None, candidates_bar=None) -> Diagnosis:
    """Fit the base, locate its mismatch, try the catalog's entries, accept what both tests agree on."""
    if base != "foot_rigid2":
        raise ValueError(f"the diagnosis starts from foot_rigid2 (the base every entry is added to), got {base!r}")
    names = list(catalog or [e.name for e in CATALOG])
    unknown = [n for n in names if n not in BY_NAME]
    if unknown:
        raise ValueError(f"not in the catalog: {unknown}; the catalog: {[e.name for e in CATALOG]}")
    opt = opt or eiv.EIVOptions()
    say = progress or (lambda message: None)
    t0 = time.perf_counter()
    say("fitting the base (foot_rigid2, kinematics estimated) ...")
    fit = eiv.fit_stances(recordings, opt, polish=False)
    models = fit.models
    # The base runs on to convergence first: an entry refitted from a base stopped at its evaluation
    # limit gains what more evaluations would have given the base (measured: three entries passing
    # on a null case, each by the same cost)
    current = eiv.polished(models, fit, opt)
    current_models = models
    # Several stances of a subject: each left out in turn; one stance: blocks of it, over time
    validate = stance_out_cv if len(models) >= 2 else blocked_cv
    n_eff = sum(_rows_in_noise(m) for m in models)
    sse = force_sse(models, current.physics, current.locals)  # of the polished base: the unpolished one may sit in a worse valley
    variance = max(1.0, sse / n_eff)
    say(f"base: cost {current.cost:.1f}, residual variance {variance:.2f} x noise over {n_eff:.0f} effective samples")
    candidates, added, undetermined, why = [], [], [], ""
    best_base = current  # the base as well as we can fit it (an entry's solution may show a better one)
    remaining = list(names)
    round_ = 1
    base_refits, kept, passed_before = 0, {}, set()
    first_base = None  # the current model before it was refitted lower, while no entry has been added since
    while remaining:
        tried = []
        usable = [n for n in FIT_ORDER if n in remaining and not any(a in BY_NAME[n].excludes for a in added)
                  and (round_ == 1 or n in passed_before)]
        iterator = candidates_bar(usable) if candidates_bar else usable
        fits, restart = [], False
        for name in iterator:
            if name in kept and kept[name][1].cost < current.cost - 1.0:  # it found the current model's valley already
                fits.append(kept[name])
                continue
            t1 = time.perf_counter()
            say(f"round {round_}: {name} ...")
            res, res_models = fit_entry(name, current_models, current, opt, say)
            k = len(BY_NAME[name].parameters)
            statistic, threshold = _criterion(current.cost - res.cost, k, variance, n_eff)
            if first_base is not None:
                # Fitted from the base refitted lower, an entry keeps the better of that fit and its fit from
                # the first base: the one of the round before the refit (kept), or, when it passes, one made
                # now. A lower base is no better start for every entry: measured on a SYNTHETIC toe (csu1 seed
                # 1), the base refitted from the damping asymmetry's solution went 541 -> 516, and the toe
                # fitted from it converged at 240.4 in another valley of friction, where from the first base it
                # reaches 143.8; fitted from the lower base only, it failed the held-out test and a mid-foot
                # was named in its place. (Only a passing entry is fitted twice: the others decide nothing.)
                first = kept[name][1:3] if name in kept else None
                if first is None and statistic > threshold:
                    say(f"round {round_}: {name} passes; fitted from the base before its refit too ...")
                    first = fit_entry(name, current_models, first_base, opt, say)
                if first is not None and first[0].cost < res.cost:
                    res, res_models = first
            # An entry's gain counts against the best model without it that we know: the current model
            # refitted from the entry's own solution with the entry taken out. A fit that found a lower
            # valley of the corrections through an entry is the optimizer's gain, not the entry's
            # (measured: a lag on a null case escaped a sticking friction valley, 4x lower cost; on
            # CSU a "lag" of 0.2 ms gained 28).
            # Only an entry that passes against the current model needs it: the null refit can only lower
            # the reference, and so the entry's gain.
            null = None
            statistic, threshold = _criterion(current.cost - res.cost, k, variance, n_eff)
            if statistic > threshold:
                ph_null, locs_null = without_entry(name, res, res_models)
                null = eiv.local_fit(current_models, replace(opt, max_nfev=opt.stage_nfev[1]), ph_null, locs_null)
            row = (name, res, res_models, time.perf_counter() - t1, null)
            fits.append(row)
            kept[name] = row
            if null is not None and base_refits < 1:
                if null.cost < current.cost - 1.0:
                    base_refits += 1
                    say(f"round {round_}: the current model refitted from {name}'s solution without it: cost "
                        f"{current.cost:.1f} -> {null.cost:.1f}; the entries are tried again against it")
                    first_base, current = current, null
                    if not added:
                        best_base = current
                        variance = max(1.0, force_sse(current_models, current.physics, current.locals) / n_eff)
                    restart = True
                    break
        if restart:
            continue
        for name, res, res_models, fit_s, null in fits:
            entry = BY_NAME[name]
            k = len(entry.parameters)
            cand = Candidate(name, entry.kind, k, round=round_, fit_s=fit_s)
            cand.cost = res.cost
            reference = null if null is not None and null.cost < current.cost else current
            cand.reference_cost = reference.cost
            cand.statistic, cand.threshold = _criterion(reference.cost - res.cost, k, variance, n_eff)
            cand.passes_criterion = bool(cand.statistic > cand.threshold)
            cand.resolves = resolution(name, res, float(np.sqrt(variance)), cand.threshold)
            cand.parameters = {key: v for key, v in res.physics.as_dict().items()
                               if key not in current.physics.as_dict() or key == "model"}
            tried.append((cand, res, res_models, reference))
            candidates.append(cand)
        # Cross-validated from the strongest criterion down: the first that passes is the best; after it
        # only those close enough to tie with it (and not addable beside it) need their own
        best, penalty = None, np.log(max(n_eff, 2.0))
        for row in sorted([r for r in tried if r[0].passes_criterion], key=lambda r: -r[0].statistic):
            cand, res, res_models, reference = row
            if best is not None and (best[0].statistic - cand.statistic >= penalty
                                     or cand.name not in BY_NAME[best[0].name].excludes):
                cand.note = f"not cross-validated: {best[0].name} passed first"
                continue
            t1 = time.perf_counter()
            say(f"round {round_}: {cand.name} passes the criterion ({cand.statistic:.1f} > {cand.threshold:.1f}); "
                "held-out validation ...")
            before, after, drops = validate(current_models, reference, res_models, res, opt)
            cand.validation_before, cand.validation_after = before, after
            se = float(np.std(drops, ddof=1) / np.sqrt(len(drops))) if len(drops) > 1 else np.inf
            cand.validation_gain = float(np.mean(drops) / se) if se > 0 else 0.0
            cand.passes_validation = bool(np.mean(drops) > 0 and cand.validation_gain > VALIDATION_SE)
            cand.fit_s += time.perf_counter() - t1
            if not cand.passes_validation:
                continue
            small = too_small(cand.name, res.physics, res_models)
            if small:
                cand.note = f"below resolution: {small}"
                continue
            if best is None:
                best = row
                continue
            undetermined = [best[0].name, cand.name]  # both pass, too close to tell, and not addable together
            why = ("both pass, and their criteria differ by less than one parameter's penalty; what would separate "
                   f"them: {SEPARATES.get(frozenset(undetermined), 'another recording of the same subject')}")
            best[0].note = cand.note = "undetermined"
            break
        if best is None or undetermined:
            break
        best[0].accepted = True
        added.append(best[0].name)
        current, current_models = best[1], best[2]
        # the residual variance stays the base's: a better model does not lower the bar for the next entry
        remaining = [n for n in remaining if n != best[0].name]
        # after an addition only the entries that passed the criterion are tried again: one that did not
        # against the worse model is not expected to against the better (and each try costs a refit)
        passed_before = {c.name for c in candidates if c.passes_criterion}
        round_ += 1
        kept, first_base = {}, None
    rows, findings = locate(models, best_base.physics, best_base.locals)
    base_errors = errors_of(models, best_base.physics, best_base.locals)
    final_errors = errors_of(current_models, current.physics, current.locals)
    _, remaining_words = locate(current_models, current.physics, current.locals) if added else (None, findings)
    return Diagnosis([r.name for r in recordings], base, n_eff, variance, rows, findings, candidates, added,
                     undetermined, why, best_base.physics.as_dict(), current.physics.as_dict(), base_errors, final_errors,
                     remaining_words, time.perf_counter() - t0,
                     "criterion k ln(n_eff) on the base's residual variance, and "
                     + (f"each of the {len(models)} stances left out in turn (the physics of the others, per "
                        f"{1e3 * BLOCK_S:.0f} ms block)"
                        if len(models) >= 2 else
                        f"blocked cross-validation over time ({FOLDS} folds of {1e3 * BLOCK_S:.0f} ms blocks)"),
                     fits=(best_base, current, current_models))
