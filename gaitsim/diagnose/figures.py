"""The diagnosis's figures."""
from __future__ import annotations

import numpy as np

from ..foot.recording import FootRecording
from .decide import Diagnosis
from .locate import PHASES


def figures(d: Diagnosis, recordings: list[FootRecording], out, stem: str) -> list[str]:
    """Two figures: the base's residual by phase (and the region the COP is under), and the
    recording with the base fit and the final fit overlaid. Returns their paths."""
    from pathlib import Path

    from ..plots import save, use_agg

    plt = use_agg()
    out = Path(out)
    paths = []
    channels = [c for c in ("normal force", "friction force", "COP") if any(r["channel"] == c for r in d.mismatch)]
    if channels:
        fig, axes = plt.subplots(1, len(channels), figsize=(4.5 * len(channels), 3.8), squeeze=False)
        names = [p[0] for p in PHASES]
        for ax, channel in zip(axes[0], channels):
            rows = [r for r in d.mismatch if r["channel"] == channel]
            stances = sorted({r["stance"] for r in rows})
            width = 0.8 / max(len(stances), 1)
            for j, st in enumerate(stances):
                by = {r["phase"]: r for r in rows if r["stance"] == st}
                x = np.arange(len(names)) + j * width
                ax.bar(x, [by[n]["mean_error"] if n in by else 0 for n in names], width, label=st if len(stances) > 1 else None)
                ax.errorbar(x, [by[n]["mean_error"] if n in by else 0 for n in names],
                            yerr=[by[n]["rms_error"] if n in by else 0 for n in names], fmt="none", ecolor="k", lw=0.8)
                for xi, n in zip(x, names):
                    if n in by:
                        ax.annotate(by[n]["region"], (xi, 0), rotation=90, fontsize=6, ha="center", va="bottom")
            unit = rows[0]["unit"]
            ax.axhline(rows[0]["noise"], color="0.6", ls=":", lw=0.8)
            ax.axhline(-rows[0]["noise"], color="0.6", ls=":", lw=0.8)
            ax.set_xticks(np.arange(len(names)) + 0.4 - width / 2)
            ax.set_xticklabels(names, rotation=30, fontsize=7)
            ax.set_ylabel(f"{channel}: model - recording ({unit})")
        fig.suptitle("where the base misses: mean error per phase (bars), RMS (whiskers), the region under the COP; "
                     "dotted: noise", fontsize=8)
        path = out / f"diagnose_{stem}_residual.png"
        save(fig, path)
        paths.append(str(path))
    base_fit, final, final_models = d.fits
    fig, axes = plt.subplots(3, len(recordings), figsize=(5 * len(recordings), 8), squeeze=False, sharex="col")
    for j, (rec, mb, lb, mf, lf) in enumerate(zip(recordings, base_fit.models, base_fit.locals, final_models, final.locals)):
        w = mb.d.weight_n
        t = rec.time_s - rec.time_s[0]
        for label, m, ph, loc, style in (("base", mb, base_fit.physics, lb, "b--"),
                                         (f"final ({', '.join(d.added) or 'nothing added'})", mf, final.physics, lf, "r-")):
            fx, fy, mom, _, _ = m.predict(ph, loc)
            with np.errstate(invalid="ignore", divide="ignore"):
                cop = np.where(m.loaded, m.x0 + mom / fy, np.nan)
            axes[0, j].plot(t, fy / w, style, lw=1, label=label)
            axes[1, j].plot(t, fx / w, style, lw=1)
            axes[2, j].plot(t, cop, style, lw=1)
        axes[0, j].plot(t, mb.d.fy / w, "k", lw=0.8, alpha=0.6, label="recorded")
        axes[1, j].plot(t, mb.d.fx / w, "k", lw=0.8, alpha=0.6)
        if mb.recorded_cop(lb) is not None:
            axes[2, j].plot(t, np.where(mb.loaded, mb.recorded_cop(lb), np.nan), "k", lw=0.8, alpha=0.6)
        axes[0, j].set_title(rec.name, fontsize=8)
        axes[2, j].set_xlabel("time (s)")
    axes[0, 0].set_ylabel("normal force (BW)")
    axes[1, 0].set_ylabel("friction force (BW)")
    axes[2, 0].set_ylabel("COP x (m)")
    axes[0, 0].legend(fontsize=7)
    path = out / f"diagnose_{stem}_fits.png"
    save(fig, path)
    paths.append(str(path))
    return paths
