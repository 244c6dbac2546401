"""Where a fit misses: its residual per channel (normal force, friction force, COP) in five
phases of the loaded stance and four regions of the foot (where the recorded COP lies between
the fitted spheres), with size and sign, and in words."""
from __future__ import annotations

import numpy as np

from ..foot import eiv

# Phases of the loaded stance (shares of its duration) and regions of the foot (the recorded COP's
# position in the foot frame, as a share of the way from the heel sphere's centre to the metatarsal's)
PHASES = (("heel strike", 0.0, 0.05), ("loading", 0.05, 0.25), ("mid-stance", 0.25, 0.6), ("push-off", 0.6, 0.95),
          ("toe-off", 0.95, 1.0))
REGIONS = (("heel", -np.inf, 0.3), ("mid-foot", 0.3, 0.75), ("forefoot", 0.75, 1.15), ("toes", 1.15, np.inf))



def locate(models: list, ph: eiv.Physics, locals_: list) -> tuple[list, list]:
    """The residual of the model per channel, phase and region (rows), and the cells above the noise in words."""
    rows, words = [], []
    for m, loc in zip(models, locals_):
        fx, fy, mom, _, s = m.predict(ph, loc)
        d, w = m.d, m.d.weight_n
        loaded = np.flatnonzero(m.loaded)
        if len(loaded) < 5:
            continue
        share = (d.t - d.t[loaded[0]]) / max(d.t[loaded[-1]] - d.t[loaded[0]], 1e-9)
        with np.errstate(invalid="ignore", divide="ignore"):
            cop = m.x0 + mom / fy
        rec_cop = m.recorded_cop(loc)
        # where the recorded COP is along the foot: a share of the way from the heel sphere to the metatarsal
        states = np.column_stack([np.interp(d.t, m.tf, s[:, j]) for j in range(3)])
        c, sn = np.cos(states[:, 2]), np.sin(states[:, 2])
        along = np.full(len(d.t), np.nan)
        if rec_cop is not None:
            local_x = c * (rec_cop - states[:, 0]) + sn * (0.0 - states[:, 1])  # the COP in the foot frame
            along = (local_x - ph.heel[0]) / (ph.meta[0] - ph.heel[0])
        errors = {"normal force": ((fy - d.fy) / w * 100, "% BW", 2 * 100 * m.fsig[1] / w),
                  "friction force": ((fx - d.fx) / w * 100, "% BW", 2 * 100 * m.fsig[0] / w)}
        if rec_cop is not None:
            errors["COP"] = ((cop - rec_cop) * 1000, "mm", 5.0)
        for phase, a, b in PHASES:
            sel = loaded[(share[loaded] >= a) & (share[loaded] <= b)]
            if len(sel) == 0:
                continue
            region = _region(np.nanmedian(along[sel])) if rec_cop is not None else "unknown"
            for channel, (err, unit, floor) in errors.items():
                e = err[sel]
                e = e[np.isfinite(e)]
                if len(e) == 0:
                    continue
                mean, rms = float(np.mean(e)), float(np.sqrt(np.mean(e ** 2)))
                rows.append({"stance": d.name, "channel": channel, "phase": phase, "region": region,
                             "mean_error": mean, "rms_error": rms, "unit": unit, "noise": floor})
                if rms > floor and abs(mean) > 0.5 * floor:
                    sign = ("high" if mean > 0 else "low") if channel != "COP" else ("ahead" if mean > 0 else "behind")
                    words.append(f"{d.name}: {channel} {abs(mean):.1f} {unit} {sign} in {phase} (RMS {rms:.1f}) "
                                 f"while the COP is under the {region}")
    return rows, words


def _region(along: float) -> str:
    if not np.isfinite(along):
        return "unknown"
    return next(name for name, a, b in REGIONS if a <= along < b)


def errors_of(models: list, ph: eiv.Physics, locals_: list) -> dict:
    rows = [eiv.stance_report(m, ph, loc) for m, loc in zip(models, locals_)]
    return {k: eiv.rms_over_stances(rows, k) for k in ("normal_rmse_pct_bw", "friction_rmse_pct_bw", "cop_rmse_cm")}
